// The phantom generator against its own definition: materials deep inside each region, the exact
// Gaussian blur of the sharp geometry (checked by numerical integration and by the values a blurred
// step must take), noise of the stated size, determinism across thread counts, two separate balls,
// and spheres that stay round in millimetres on anisotropic grids.
//
// The test measures the sharp geometry (sphere radii, ball centres, junction planes) through
// phantomMaterialAt by bisection, so it does not copy the generator's layout constants.
#include <cmath>
#include <cstring>
#include <numbers>
#include <vector>

#include <gtest/gtest.h>

#include "core/error.hpp"
#include "core/parallel.hpp"
#include "core/phantom.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

constexpr PhantomKind kKinds[] = {PhantomKind::NestedSpheres, PhantomKind::TwoBalls, PhantomKind::Junction};

PhantomOptions options(PhantomKind kind, VoxelType type = VoxelType::UInt8, Dims dims = {48, 48, 48}) {
  PhantomOptions o;
  o.kind = kind;
  o.type = type;
  o.dims = dims;
  o.noiseFraction = 0;
  return o;
}

Vec3d centreVoxel(const PhantomOptions& o) {
  return {(o.dims.x - 1) * 0.5, (o.dims.y - 1) * 0.5, (o.dims.z - 1) * 0.5};
}

// The point between a and b (voxel coordinates) where the sharp material changes; a and b must
// lie on either side of exactly one boundary. 80 halvings reach double precision.
Vec3d boundaryBetween(const PhantomOptions& o, Vec3d a, Vec3d b) {
  const int ma = phantomMaterialAt(o, a);
  EXPECT_NE(ma, phantomMaterialAt(o, b)) << "no boundary between the two points";
  for (int i = 0; i < 80; ++i) {
    const Vec3d m = (a + b) * 0.5;
    (phantomMaterialAt(o, m) == ma ? a : b) = m;
  }
  return (a + b) * 0.5;
}

// Millimetres between two voxel positions.
double mm(const PhantomOptions& o, const Vec3d& a, const Vec3d& b) { return length(mul(o.spacing, a - b)); }

// The sharp geometry, measured along the x axis through the centre.
struct Shape {
  Vec3d centre;                  // voxel coordinates of the grid centre
  std::vector<Vec3d> ballCentres;  // nested: the centre; balls: the two ball centres (voxels)
  std::vector<double> radii;     // mm; nested: outer and inner; balls: the radius
};

Shape measure(const PhantomOptions& o) {
  Shape s;
  s.centre = centreVoxel(o);
  const Vec3d c = s.centre;
  if (o.kind == PhantomKind::NestedSpheres) {
    // Sample along +x to find the two material changes, then refine each by bisection.
    std::vector<Vec3d> changes;
    const double step = 0.25;
    for (double x = c.x; x + step < o.dims.x - 1; x += step) {
      const Vec3d a{x, c.y, c.z}, b{x + step, c.y, c.z};
      if (phantomMaterialAt(o, a) != phantomMaterialAt(o, b)) changes.push_back(boundaryBetween(o, a, b));
    }
    EXPECT_EQ(changes.size(), 2u) << "nested: inner and outer sphere along +x";
    s.ballCentres = {c};
    for (auto it = changes.rbegin(); it != changes.rend(); ++it) s.radii.push_back(mm(o, *it, c));
  } else if (o.kind == PhantomKind::TwoBalls) {
    std::vector<Vec3d> changes;
    const double step = 0.25;
    for (double x = 0; x + step < o.dims.x - 1; x += step) {
      const Vec3d a{x, c.y, c.z}, b{x + step, c.y, c.z};
      if (phantomMaterialAt(o, a) != phantomMaterialAt(o, b)) changes.push_back(boundaryBetween(o, a, b));
    }
    EXPECT_EQ(changes.size(), 4u) << "balls: in and out of each ball along x";
    if (changes.size() == 4) {
      s.ballCentres = {(changes[0] + changes[1]) * 0.5, (changes[2] + changes[3]) * 0.5};
      s.radii = {mm(o, changes[0], changes[1]) * 0.5};
      EXPECT_NEAR(mm(o, changes[2], changes[3]) * 0.5, s.radii[0], 1e-9) << "equal balls";
    }
  }
  return s;
}

// Millimetres from p to the nearest boundary between two materials of the sharp geometry.
double boundaryDistance(const PhantomOptions& o, const Shape& s, const Vec3d& p) {
  switch (o.kind) {
    case PhantomKind::NestedSpheres: {
      const double r = mm(o, p, s.centre);
      return std::min(std::abs(r - s.radii[0]), std::abs(r - s.radii[1]));
    }
    case PhantomKind::TwoBalls:
      return std::min(std::abs(mm(o, p, s.ballCentres[0]) - s.radii[0]), std::abs(mm(o, p, s.ballCentres[1]) - s.radii[0]));
    // Not used: the container has its own test below; the thin layer, the five materials and the head are
    // measured against their analytic volumes by the quality suite's truth (test_quality.cpp).
    case PhantomKind::Container:
    case PhantomKind::ThinLayer:
    case PhantomKind::FiveMaterials:
    case PhantomKind::Head: return 0;
    case PhantomKind::Junction: {
      // The plane x = centre (air | the rest) and the half plane y = centre on the x > centre side.
      const double dx = (p.x - s.centre.x) * o.spacing.x, dy = (p.y - s.centre.y) * o.spacing.y;
      return std::min(std::abs(dx), dx >= 0 ? std::abs(dy) : std::hypot(dx, dy));
    }
  }
  return 0;
}

double sigmaMm(const PhantomOptions& o) { return o.blurSigma * std::min({o.spacing.x, o.spacing.y, o.spacing.z}); }

TEST(Phantom, MaterialValuesDeepInsideEachRegion) {
  for (PhantomKind kind : kKinds) {
    for (VoxelType type : kAllVoxelTypes) {
      const PhantomOptions o = options(kind, type);
      const Shape s = measure(o);
      const Volume v = makePhantom(o);
      const auto materials = phantomMaterials(o);
      // Beyond 4 sigma from every boundary the blur leaves at most Phi(-4) = 3.2e-5 of the
      // contrast (2000 at most): 0.07, well below the 0.5 that rounding to the material needs.
      std::vector<int64_t> checked(materials.size(), 0);
      for (int64_t k = 0; k < o.dims.z; ++k)
        for (int64_t j = 0; j < o.dims.y; ++j)
          for (int64_t i = 0; i < o.dims.x; ++i) {
            const Vec3d p{double(i), double(j), double(k)};
            if (boundaryDistance(o, s, p) <= 4 * sigmaMm(o)) continue;
            const int m = phantomMaterialAt(o, p);
            ASSERT_GE(m, 0);
            ASSERT_LT(m, static_cast<int>(materials.size()));
            ++checked[static_cast<std::size_t>(m)];
            ASSERT_EQ(std::round(v.valueAt(i, j, k)), materials[static_cast<std::size_t>(m)].value)
                << toString(kind) << " " << toString(type) << " voxel " << i << "," << j << "," << k;
          }
      for (std::size_t m = 0; m < materials.size(); ++m)
        EXPECT_GE(checked[m], 50) << toString(kind) << ": too few voxels deep inside " << materials[m].name;
    }
  }
}

TEST(Phantom, MaterialTable) {
  // The documented values (phantom.hpp).
  auto values = [](PhantomKind kind, VoxelType type) {
    std::vector<double> out;
    for (const auto& m : phantomMaterials(options(kind, type))) out.push_back(m.value);
    return out;
  };
  EXPECT_EQ(values(PhantomKind::NestedSpheres, VoxelType::UInt8), (std::vector<double>{20, 100, 200}));
  EXPECT_EQ(values(PhantomKind::Junction, VoxelType::Int8), (std::vector<double>{-100, 0, 100}));
  EXPECT_EQ(values(PhantomKind::NestedSpheres, VoxelType::Int16), (std::vector<double>{-1000, 40, 1000}));
  EXPECT_EQ(values(PhantomKind::NestedSpheres, VoxelType::Float32), (std::vector<double>{-1000, 40, 1000}));
  EXPECT_EQ(values(PhantomKind::Junction, VoxelType::UInt16), (std::vector<double>{24, 1064, 2024}));
  EXPECT_EQ(values(PhantomKind::TwoBalls, VoxelType::UInt32), (std::vector<double>{24, 2024}));
  for (PhantomKind k : kKinds) EXPECT_EQ(parsePhantomKind(toString(k)), k);
  EXPECT_FALSE(parsePhantomKind("cube").has_value());
}

// P(|X - c| < R) for X ~ N(p, s^2 I), |p - c| = r, by Simpson's rule over spherical shells of the
// ball: a shell of radius q contributes q / (r s sqrt(2 pi)) [exp(-(q-r)^2/2s^2) - exp(-(q+r)^2/2s^2)]
// (the Gaussian averaged over the shell), sqrt(2/pi) q^2/s^3 exp(-q^2/2s^2) at r = 0. The bracket
// is written exp(-(q-r)^2/2s^2) (1 - exp(-2qr/s^2)) with expm1, which keeps its digits for tiny r.
double ballIntegral(double r, double radius, double s) {
  auto shell = [&](double q) {
    if (r == 0) return std::sqrt(2 / std::numbers::pi) * q * q / (s * s * s) * std::exp(-q * q / (2 * s * s));
    return q / (r * s * std::sqrt(2 * std::numbers::pi)) * std::exp(-(q - r) * (q - r) / (2 * s * s)) *
           -std::expm1(-2 * q * r / (s * s));
  };
  const int n = 20000;  // even; step radius/n <= 0.002 s here, Simpson's error ~ h^4: below 1e-10
  const double h = radius / n;
  double sum = shell(0) + shell(radius);
  for (int i = 1; i < n; ++i) sum += (i % 2 ? 4 : 2) * shell(i * h);
  return sum * h / 3;
}

TEST(Phantom, IntensityIsTheExactlyBlurredGeometry) {
  // Nested spheres: air + (tissue - air) * ball(outer) + (bone - tissue) * ball(inner). With sigma
  // 1 voxel the radii are 9 and 17 sigma and the closed form's exponential terms vanish; sigma 5
  // voxels (radii 1.7 and 3.5 sigma) makes every term, and the r -> 0 limit, count.
  for (double blur : {1.0, 5.0}) {
    PhantomOptions o = options(PhantomKind::NestedSpheres, VoxelType::Float32);
    o.blurSigma = blur;
    const Shape sh = measure(o);
    const auto m = phantomMaterials(o);
    const double s = sigmaMm(o);
    const Vec3d dir = normalize(Vec3d{1, 2, 2});
    // Radii from the centre through both boundaries and out toward the corner, including the
    // r -> 0 limit (the generator switches formulas below 1e-6 sigma).
    for (double r : {0.0, 1e-9 * s, 5e-7 * s, 2e-6 * s, 1e-3, 0.5, 3.0, sh.radii[1] - 1, sh.radii[1], sh.radii[1] + 0.3,
                     14.0, sh.radii[0] - 0.5, sh.radii[0], sh.radii[0] + 1.5, 24.0}) {
      const Vec3d p = sh.centre + dir * r;  // spacing 1: voxels are millimetres
      const double expected = m[0].value + (m[1].value - m[0].value) * ballIntegral(r, sh.radii[0], s) +
                              (m[2].value - m[1].value) * ballIntegral(r, sh.radii[1], s);
      // The integration is good to 1e-10 of the contrast, the closed form to about 1e-10 where
      // cancellation costs it digits (r just above 1e-6 sigma): 1e-6 HU of a 2000 HU contrast.
      EXPECT_NEAR(phantomIntensityAt(o, p), expected, 1e-6) << "blur " << blur << " r = " << r;
    }
    // Continuity where the r -> 0 limit hands over to the general formula: f(r) - f(0) is O(r^2),
    // 1e-12 sigma^2 here, and the general formula's cancellation error there is about 1e-10
    // relative (0.2 microHU); a wrong limit shows as a step of milli-HU or more.
    const double f0 = phantomIntensityAt(o, sh.centre);
    for (double r : {0.9e-6 * s, 1.1e-6 * s}) EXPECT_NEAR(phantomIntensityAt(o, sh.centre + dir * r), f0, 1e-6) << r;
    // Far outside: the corner voxel is air (beyond 30 sigma the tail underflows).
    if (blur == 1.0) {
      EXPECT_DOUBLE_EQ(phantomIntensityAt(o, {0, 0, 0}), m[0].value);
    }
  }
  // Two balls: each is the blurred ball; far away only air.
  {
    const PhantomOptions o = options(PhantomKind::TwoBalls, VoxelType::Float32);
    const Shape sh = measure(o);
    const auto m = phantomMaterials(o);
    const double s = sigmaMm(o);
    for (const Vec3d& bc : sh.ballCentres)
      for (double r : {0.0, 1e-7, 2e-6, 1.0, sh.radii[0], sh.radii[0] + 1.0}) {
        const Vec3d p = bc + Vec3d{0, 0, r};
        // The other ball is more than 10 sigma away at these points (its term is below 1e-20).
        EXPECT_NEAR(phantomIntensityAt(o, p), m[0].value + (m[1].value - m[0].value) * ballIntegral(r, sh.radii[0], s), 1e-7)
            << "r = " << r;
      }
    EXPECT_DOUBLE_EQ(phantomIntensityAt(o, {0, 0, 0}), m[0].value);
  }
  // Junction: a blurred planar step is the mean of its two sides on the plane and odd about it.
  {
    const PhantomOptions o = options(PhantomKind::Junction, VoxelType::Float32);
    const auto m = phantomMaterials(o);
    const double air = m[0].value, tissue = m[1].value, bone = m[2].value;
    const Vec3d c = centreVoxel(o);
    // Each plane is where the sharp material changes: check that, so the points below are on it.
    EXPECT_NEAR(boundaryBetween(o, {c.x - 5, 2, c.z}, {c.x + 5, 2, c.z}).x, c.x, 1e-9);
    EXPECT_NEAR(boundaryBetween(o, {c.x + 15, c.y - 5, c.z}, {c.x + 15, c.y + 5, c.z}).y, c.y, 1e-9);
    const double far = 20;  // voxels = mm = 20 sigma: Phi(-20) = 3e-89, nothing of the other side
    // Values exact to rounding (1e-9 of a 2000 HU contrast).
    EXPECT_NEAR(phantomIntensityAt(o, {c.x, c.y - far, c.z}), (air + tissue) / 2, 1e-9);
    EXPECT_NEAR(phantomIntensityAt(o, {c.x, c.y + far, c.z}), (air + bone) / 2, 1e-9);
    EXPECT_NEAR(phantomIntensityAt(o, {c.x + far, c.y, c.z}), (tissue + bone) / 2, 1e-9);
    EXPECT_NEAR(phantomIntensityAt(o, {c.x, c.y, c.z}), air + (tissue - air) / 2 + (bone - tissue) / 4, 1e-9);
    for (double d : {0.3, 1.0, 2.5})
      EXPECT_NEAR(phantomIntensityAt(o, {c.x + d, c.y - far, c.z}) + phantomIntensityAt(o, {c.x - d, c.y - far, c.z}),
                  air + tissue, 1e-9)
          << d;
    EXPECT_DOUBLE_EQ(phantomIntensityAt(o, {0, c.y, c.z}), air);
    EXPECT_DOUBLE_EQ(phantomIntensityAt(o, {o.dims.x - 1.0, 0, 0}), tissue);
  }
}

TEST(Phantom, VoxelsAreTheIntensityAtVoxelCentres) {
  for (PhantomKind kind : kKinds) {
    const PhantomOptions o = options(kind, VoxelType::Float32, {20, 18, 16});
    const Volume v = makePhantom(o);
    for (int64_t k = 0; k < o.dims.z; ++k)
      for (int64_t j = 0; j < o.dims.y; ++j)
        for (int64_t i = 0; i < o.dims.x; ++i)
          ASSERT_EQ(v.valueAt(i, j, k), static_cast<float>(phantomIntensityAt(o, {double(i), double(j), double(k)})))
              << toString(kind) << " " << i << "," << j << "," << k;
  }
}

TEST(Phantom, SameSeedSameVolumeForAnyThreadCount) {
  PhantomOptions o = options(PhantomKind::NestedSpheres, VoxelType::Float32, {40, 36, 32});
  o.noiseFraction = 0.05;
  o.seed = 7;
  const auto [one, two] = test::onOneThreadAndMany([&] { return makePhantom(o); }, 2);
  const Volume all = makePhantom(o);
  EXPECT_EQ(std::memcmp(one.bytes(), two.bytes(), one.byteSize()), 0) << "1 vs 2 threads";
  EXPECT_EQ(std::memcmp(one.bytes(), all.bytes(), one.byteSize()), 0) << "1 vs all threads";
  o.seed = 8;
  const Volume other = makePhantom(o);
  EXPECT_NE(std::memcmp(one.bytes(), other.bytes(), one.byteSize()), 0) << "the seed must matter";
}

// Sample mean and standard deviation of the voxels deep inside material m.
struct Sample {
  double mean = 0, sd = 0;
  int64_t n = 0;
};
Sample sampleMaterial(const PhantomOptions& o, const Volume& v, int material) {
  const Shape s = measure(o);
  double sum = 0, sum2 = 0;
  int64_t n = 0;
  for (int64_t k = 0; k < o.dims.z; ++k)
    for (int64_t j = 0; j < o.dims.y; ++j)
      for (int64_t i = 0; i < o.dims.x; ++i) {
        const Vec3d p{double(i), double(j), double(k)};
        if (phantomMaterialAt(o, p) != material || boundaryDistance(o, s, p) <= 4 * sigmaMm(o)) continue;
        const double x = v.valueAt(i, j, k);
        sum += x, sum2 += x * x, ++n;
      }
  Sample r;
  r.n = n;
  r.mean = sum / static_cast<double>(n);
  r.sd = std::sqrt((sum2 - sum * r.mean) / static_cast<double>(n - 1));
  return r;
}

TEST(Phantom, NoiseStandardDeviation) {
  // float32 (no rounding): the sample SD of the air region estimates noiseFraction * (bone - air).
  {
    PhantomOptions o = options(PhantomKind::NestedSpheres, VoxelType::Float32, {64, 64, 64});
    o.noiseFraction = 0.015;
    const auto m = phantomMaterials(o);
    const double sigma = o.noiseFraction * (m[2].value - m[0].value);  // 30 HU
    const Sample s = sampleMaterial(o, makePhantom(o), 0);
    ASSERT_GT(s.n, 100000);
    // Relative standard error of a sample SD is 1/sqrt(2(n-1)) = 0.17% here; 1% is 6 of those
    // (the seed is fixed, so this is not a flaky bound but a margin against a wrong scale).
    EXPECT_NEAR(s.sd, sigma, 0.01 * sigma);
    // The mean: standard error sigma/sqrt(n) = 0.07 HU; the blur tail adds below 0.07 HU.
    EXPECT_NEAR(s.mean, m[0].value, 0.5);
  }
  // uint8: rounding adds a uniform error of variance 1/12 (Sheppard), so the SD is sqrt(s^2 + 1/12).
  {
    PhantomOptions o = options(PhantomKind::Junction, VoxelType::UInt8, {48, 48, 48});
    o.noiseFraction = 0.02;
    const auto m = phantomMaterials(o);
    const double sigma = o.noiseFraction * (m[2].value - m[0].value);  // 3.6, no clipping at 0 or 255
    for (int material : {0, 1, 2}) {
      const Sample s = sampleMaterial(o, makePhantom(o), material);
      ASSERT_GT(s.n, 10000) << material;
      // n >= 10000: relative standard error below 0.7%; 3% tolerance, and the 1/12 term is 0.3%.
      EXPECT_NEAR(s.sd, std::sqrt(sigma * sigma + 1.0 / 12), 0.03 * sigma) << m[static_cast<std::size_t>(material)].name;
      EXPECT_NEAR(s.mean, m[static_cast<std::size_t>(material)].value, 0.2) << m[static_cast<std::size_t>(material)].name;
    }
  }
}

// 26-connected components of the voxels for which inside(i, j, k) holds; returns their sizes.
template <class F>
std::vector<int64_t> components(const Dims& d, F inside) {
  std::vector<int> label(static_cast<std::size_t>(d.count()), -1);
  std::vector<int64_t> sizes;
  std::vector<int64_t> stack;
  for (int64_t start = 0; start < d.count(); ++start) {
    const int64_t si = start % d.x, sj = (start / d.x) % d.y, sk = start / (d.x * d.y);
    if (label[static_cast<std::size_t>(start)] >= 0 || !inside(si, sj, sk)) continue;
    const int id = static_cast<int>(sizes.size());
    sizes.push_back(0);
    stack = {start};
    label[static_cast<std::size_t>(start)] = id;
    while (!stack.empty()) {
      const int64_t idx = stack.back();
      stack.pop_back();
      ++sizes.back();
      const int64_t i = idx % d.x, j = (idx / d.x) % d.y, k = idx / (d.x * d.y);
      for (int64_t dk = -1; dk <= 1; ++dk)
        for (int64_t dj = -1; dj <= 1; ++dj)
          for (int64_t di = -1; di <= 1; ++di) {
            const int64_t a = i + di, b = j + dj, c = k + dk;
            if (!d.contains(a, b, c)) continue;
            const int64_t n = d.index(a, b, c);
            if (label[static_cast<std::size_t>(n)] >= 0 || !inside(a, b, c)) continue;
            label[static_cast<std::size_t>(n)] = id;
            stack.push_back(n);
          }
    }
  }
  return sizes;
}

TEST(Phantom, TwoBallsAreTwoSeparateObjects) {
  const PhantomOptions o = options(PhantomKind::TwoBalls, VoxelType::UInt8, {64, 48, 48});
  const Volume v = makePhantom(o);
  const auto m = phantomMaterials(o);
  // The sharp geometry: two 26-connected components of bone, mirror images (equal sizes).
  const auto sharp =
      components(o.dims, [&](int64_t i, int64_t j, int64_t k) { return phantomMaterialAt(o, {double(i), double(j), double(k)}) == 1; });
  ASSERT_EQ(sharp.size(), 2u);
  EXPECT_EQ(sharp[0], sharp[1]);
  // Each holds about 4/3 pi R^3 voxels (a voxelized ball of radius ~7 differs by a few percent).
  const double r = measure(o).radii[0];
  EXPECT_NEAR(static_cast<double>(sharp[0]), 4.0 / 3 * std::numbers::pi * r * r * r, 0.05 * 4.0 / 3 * std::numbers::pi * r * r * r);
  // The blurred volume thresholded half way between air and bone: still two, and the same voxels.
  const double half = (m[0].value + m[1].value) / 2;
  const auto blurred = components(o.dims, [&](int64_t i, int64_t j, int64_t k) { return v.valueAt(i, j, k) > half; });
  EXPECT_EQ(blurred.size(), 2u);
}

TEST(Phantom, AnisotropicSpacingKeepsSpheresRoundInMillimetres) {
  // Spacing 0.8 x 1 x 2.5 mm; the smallest side is 64 mm as for the isotropic 0.8 mm reference,
  // and the blur sigma (in units of the smallest spacing) is 0.8 mm for both.
  PhantomOptions a = options(PhantomKind::NestedSpheres, VoxelType::Float32, {80, 64, 26});
  a.spacing = {0.8, 1.0, 2.5};
  PhantomOptions iso = options(PhantomKind::NestedSpheres, VoxelType::Float32, {80, 80, 80});
  iso.spacing = {0.8, 0.8, 0.8};
  const Vec3d ca = centreVoxel(a), ci = centreVoxel(iso);
  const double outer = measure(iso).radii[0], inner = measure(iso).radii[1];
  // The sharp sphere boundaries along each axis, in mm from the centre: the same radius.
  for (int axis = 0; axis < 3; ++axis) {
    Vec3d step{0, 0, 0};
    step[axis] = 1.0 / a.spacing[axis];  // one millimetre along the axis, in voxels
    const Vec3d outerHit = boundaryBetween(a, ca + step * (outer - 1), ca + step * (outer + 1));
    const Vec3d innerHit = boundaryBetween(a, ca + step * (inner - 1), ca + step * (inner + 1));
    // Bisection to double precision on coordinates near 40: 1e-9 mm.
    EXPECT_NEAR(mm(a, outerHit, ca), outer, 1e-9) << "axis " << axis;
    EXPECT_NEAR(mm(a, innerHit, ca), inner, 1e-9) << "axis " << axis;
    // The blurred intensity at the same physical offsets matches the isotropic phantom's (the same
    // closed form at the same distance in mm: equal to rounding).
    for (double r : {0.0, 5.0, inner, 15.0, outer, outer + 2.0}) {
      Vec3d stepIso{0, 0, 0};
      stepIso[axis] = 1.0 / iso.spacing[axis];
      EXPECT_NEAR(phantomIntensityAt(a, ca + step * r), phantomIntensityAt(iso, ci + stepIso * r), 1e-9)
          << "axis " << axis << " r " << r;
    }
  }
  // The voxelized volumes agree in mm^3: tissue and bone voxels times the voxel volume (the
  // 2.5 mm slices voxelize the sphere coarsely: 3%).
  auto volumeMm3 = [](const PhantomOptions& o, int material) {
    int64_t n = 0;
    for (int64_t k = 0; k < o.dims.z; ++k)
      for (int64_t j = 0; j < o.dims.y; ++j)
        for (int64_t i = 0; i < o.dims.x; ++i) n += phantomMaterialAt(o, {double(i), double(j), double(k)}) == material;
    return static_cast<double>(n) * o.spacing.x * o.spacing.y * o.spacing.z;
  };
  for (int material : {1, 2}) EXPECT_NEAR(volumeMm3(a, material), volumeMm3(iso, material), 0.03 * volumeMm3(iso, material));
}

TEST(Phantom, RejectsBadOptions) {
  auto bad = [](auto change) {
    PhantomOptions o = options(PhantomKind::NestedSpheres);
    change(o);
    EXPECT_THROW(makePhantom(o), InputError);
  };
  bad([](PhantomOptions& o) { o.dims = {1, 8, 8}; });
  bad([](PhantomOptions& o) { o.dims = {8, 0, 8}; });
  bad([](PhantomOptions& o) { o.spacing = {1, 0, 1}; });
  bad([](PhantomOptions& o) { o.spacing = {1, 1, -2}; });
  bad([](PhantomOptions& o) { o.spacing = {1, 1, std::nan("")}; });
  bad([](PhantomOptions& o) { o.blurSigma = 0; });
  bad([](PhantomOptions& o) { o.noiseFraction = -0.1; });
}

}  // namespace
}  // namespace lhvis

namespace lhvis {
namespace {

// The container: the sharp geometry (measured by bisection through phantomMaterialAt), material
// values deep inside each part, and the property it exists for: the object's and the holder's
// boundaries with air fall into one LH cluster at the default bandwidth, and only the connected
// split tells them apart (one object touches the volume's border, the other does not).
TEST(Phantom, ContainerHoldsAnObjectOfTwoMaterialsInADenserHolder) {
  PhantomOptions o = options(PhantomKind::Container, VoxelType::Float32, {200, 200, 200});
  const auto m = phantomMaterials(o);
  ASSERT_EQ(m.size(), 4u);
  EXPECT_EQ(m[0].name, "air");
  EXPECT_EQ(m[3].name, "holder");
  std::vector<double> u8;
  for (const auto& mat : phantomMaterials(options(PhantomKind::Container))) u8.push_back(mat.value);
  EXPECT_EQ(u8, (std::vector<double>{20, 100, 180, 220}));
  const Vec3d c = centreVoxel(o);
  // Walk +x from the centre plane's middle at z = centre: air inside the tube, then the wall, then air.
  std::vector<double> changes;
  int last = phantomMaterialAt(o, {c.x, c.y, c.z + 60});
  for (double x = c.x; x < o.dims.x; x += 0.25) {
    const int now = phantomMaterialAt(o, {x, c.y, c.z + 60});
    if (now != last) changes.push_back(x), last = now;
  }
  ASSERT_EQ(changes.size(), 2u) << "the wall, once";
  const double wall = changes[1] - changes[0];
  EXPECT_GT(wall, 4.0);  // 0.04 of 200 voxels: 8 voxels here, thin (2.6 voxels) at 64
  EXPECT_LT(changes[1], o.dims.x - 1.0);
  // The tube runs through the whole volume along z: the wall is there at the first and last slice.
  const double wallX = 0.5 * (changes[0] + changes[1]);
  EXPECT_EQ(phantomMaterialAt(o, {wallX, c.y, 0}), 3);
  EXPECT_EQ(phantomMaterialAt(o, {wallX, c.y, o.dims.z - 1.0}), 3);
  // Deep inside the wall (4 sigma from both faces) the value is the holder's.
  EXPECT_NEAR(phantomIntensityAt(o, {wallX, c.y, c.z + 60}), m[3].value, 1e-3 * (m[3].value - m[0].value));
  // The object: find its centre on the axis (core), the shell around it.
  double coreZ0 = -1, coreZ1 = -1;
  for (double z = 0; z < o.dims.z; z += 0.25)
    if (phantomMaterialAt(o, {c.x, c.y, z}) == 1) (coreZ0 < 0 ? coreZ0 : coreZ1) = z, coreZ1 = z;
  ASSERT_GT(coreZ0, 0);
  const double objectZ = 0.5 * (coreZ0 + coreZ1);
  EXPECT_NEAR(phantomIntensityAt(o, {c.x, c.y, objectZ}), m[1].value, 1e-3 * (m[3].value - m[0].value));
  EXPECT_EQ(phantomMaterialAt(o, {c.x, c.y, coreZ1 + 5}), 2);
  // Under the object the floor (holder), then air below it.
  bool floor = false;
  for (double z = coreZ0; z > 0; z -= 0.25) floor = floor || phantomMaterialAt(o, {c.x, c.y, z}) == 3;
  EXPECT_TRUE(floor);
  EXPECT_EQ(phantomMaterialAt(o, {c.x, c.y, 1}), 0);
}

}  // namespace
}  // namespace lhvis

namespace lhvis {
namespace {

// The tilted container (PhantomOptions::tiltDegrees): the upright one turned about y, its tube
// narrowed so that it leaves through the z faces alone. Measured through phantomMaterialAt: the
// wall's middle, found by walking +x at the top and the bottom slices, moves along x by the
// height times tan(tilt), the wall keeps its thickness across x up to 1 / cos(tilt), and the wall
// at the top does not lie where the bottom's does (the shift, 35 voxels here, is more than the
// wall's 8). The value deep in the wall is the holder's (the PSF is isotropic, so the blur turns
// with the geometry). Out-of-range tilts, and a tilt of any other phantom, are refused.
TEST(Phantom, TiltedContainerIsTheUprightOneTurnedAboutY) {
  PhantomOptions o = options(PhantomKind::Container, VoxelType::Float32, {200, 200, 200});
  o.tiltDegrees = 10;
  const double t = 10 * std::numbers::pi / 180;
  const auto m = phantomMaterials(o);
  const Vec3d c = centreVoxel(o);
  struct Wall {
    double middle, thickness;
  };
  // The first wall met walking +x from the tube's axis at this slice (the axis' x there: centre + dz tan t).
  auto wallAt = [&](double z) {
    std::vector<double> changes;
    const double x0 = c.x + (z - c.z) * std::tan(t);
    int last = phantomMaterialAt(o, {x0, c.y, z});
    EXPECT_EQ(last, 0) << "air on the tube's axis at z " << z;
    for (double x = x0; x < o.dims.x && changes.size() < 2; x += 0.05) {
      const int now = phantomMaterialAt(o, {x, c.y, z});
      if (now != last) changes.push_back(x), last = now;
    }
    EXPECT_EQ(changes.size(), 2u) << z;
    return changes.size() == 2 ? Wall{0.5 * (changes[0] + changes[1]), changes[1] - changes[0]} : Wall{0, 0};
  };
  const double top = o.dims.z - 1.0, bottom = 0;
  const Wall up = wallAt(top), down = wallAt(bottom);
  EXPECT_NEAR(up.middle - down.middle, (top - bottom) * std::tan(t), 0.1);
  EXPECT_NEAR(up.thickness, 0.04 * 200 / std::cos(t), 0.1);
  EXPECT_NEAR(down.thickness, up.thickness, 0.1);
  EXPECT_GT(up.middle - down.middle, 4 * up.thickness);
  EXPECT_EQ(phantomMaterialAt(o, {down.middle, c.y, top}), 0);
  EXPECT_EQ(phantomMaterialAt(o, {up.middle, c.y, top}), 3);
  // The tube leaves through the z faces: air at the x faces all the way up.
  for (double z = 0; z < o.dims.z; z += 1) {
    EXPECT_EQ(phantomMaterialAt(o, {0, c.y, z}), 0) << z;
    EXPECT_EQ(phantomMaterialAt(o, {o.dims.x - 1.0, c.y, z}), 0) << z;
  }
  EXPECT_NEAR(phantomIntensityAt(o, {up.middle, c.y, top}), m[3].value, 1e-3 * (m[3].value - m[0].value));
  for (double bad : {-1.0, 12.5, std::nan("")}) {
    PhantomOptions b = options(PhantomKind::Container);
    b.tiltDegrees = bad;
    EXPECT_THROW(makePhantom(b), OptionError) << bad;
  }
  PhantomOptions nested = options(PhantomKind::NestedSpheres);
  nested.tiltDegrees = 5;
  test::expectOptionError([&] { makePhantom(nested); }, "PhantomOptions.tiltDegrees");
}

}  // namespace
}  // namespace lhvis
