// LH tracing against known answers (thesis 4.2, figure 4.4).
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <functional>

#include <gtest/gtest.h>

#include "analysis/lh.hpp"
#include "analysis/lh_histogram.hpp"
#include "analysis/pipeline.hpp"
#include "core/error.hpp"
#include "core/parallel.hpp"
#include "core/phantom.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

Volume field(Dims d, const std::function<double(double, double, double)>& f) { return test::floatField(d, {1, 1, 1}, f); }

double normalCdf(double t) { return 0.5 * std::erfc(-t / std::sqrt(2.0)); }

// Deviation from the streamline invariant of f = X^2 + 2 Y^2 (X, Y relative to the centre): the
// gradient (2X, 4Y) is linear, so central differences and trilinear interpolation reproduce it
// exactly and the only error left is the integrator's. Along an exact gradient line Y / X^2 is
// constant (dY/dX = 2Y/X), and the lines curve strongly near the centre.
double invariantError(Integrator integ, double h) {
  const double c = 32;
  const Volume v = field({65, 65, 3}, [&](double x, double y, double) { return (x - c) * (x - c) + 2 * (y - c) * (y - c); });
  const GradientField g = computeGradient(v, DerivativeOptions{});
  LhOptions o;
  o.integrator = integ;
  o.step = h;
  o.maxLength = 12;
  o.gradientThreshold = 0;
  o.monotonicThreshold = 0;
  o.gradientRiseCriterion = false;
  const LhTrace t = traceVoxel(v, g, o, 34, 33, 1, true);  // X = 2, Y = 1: Y / X^2 = 0.25
  EXPECT_EQ(t.highReason, StopReason::MaxLength);
  const Vec3d e = t.highPath.back().position;
  const double X = e.x - c, Y = e.y - c;
  return std::abs(Y / (X * X) - 0.25) / 0.25;
}

TEST(Lh, IntegratorOrderOfAccuracy) {
  // Halving h divides the error by 2 for Euler (first order, Eq. 4.10) and by 4 for Heun and
  // Ralston (second order, Eq. 4.11, 4.12). The ratio bands leave room for the higher-order terms.
  for (Integrator integ : {Integrator::Euler, Integrator::Ralston, Integrator::Heun}) {
    const double e1 = invariantError(integ, 1.0), e2 = invariantError(integ, 0.5), e3 = invariantError(integ, 0.25);
    const double r1 = e1 / e2, r2 = e2 / e3;
    if (integ == Integrator::Euler) {
      EXPECT_GT(r1, 1.6) << toString(integ);
      EXPECT_LT(r1, 2.6);
      EXPECT_GT(r2, 1.7);
      EXPECT_LT(r2, 2.4);
    } else {
      EXPECT_GT(r1, 3.0) << toString(integ) << " errors " << e1 << " " << e2 << " " << e3;
      EXPECT_LT(r1, 5.5);
      EXPECT_GT(r2, 3.3);
      EXPECT_LT(r2, 5.0);
    }
    EXPECT_LT(e3, e1);
  }
}

// A 1D profile like thesis figure 4.4: a wide, gentle boundary (A = 50, sigma 5, centred at x = 20)
// then a sharp one (B = 100, sigma 1.5, at x = 40). f increases everywhere, so on the L side only the
// second criterion stops the path at the |g| minimum between the boundaries (x ~ 31, f ~ 49.5).
Volume figure44() {
  return field({64, 5, 5}, [](double x, double, double) {
    return 50 * normalCdf((x - 20) / 5) + 100 * normalCdf((x - 40) / 1.5);
  });
}

LhOptions figure44Options() {
  LhOptions o;
  o.maxLength = 64;
  o.monotonicThreshold = 0.0005;  // 0.075 per step: the gentle slope still counts as decreasing
  o.gradientRiseThreshold = 0.001;
  return o;
}

TEST(Lh, StoppingCriteriaOnFigure44Profile) {
  const Volume v = figure44();
  const GradientField g = computeGradient(v, DerivativeOptions{});
  LhOptions o = figure44Options();
  const LhTrace t = traceVoxel(v, g, o, 40, 2, 2, true);
  EXPECT_EQ(t.highReason, StopReason::NotMonotonic);  // the plateau of 150
  EXPECT_NEAR(t.high, 150.0, 1.0);
  EXPECT_EQ(t.lowReason, StopReason::GradientRises);
  // The |g| minimum between the boundaries, within one step (f changes by ~1.5 per voxel there).
  EXPECT_NEAR(t.low, 49.5, 2.0);

  // Without the second criterion the L path runs down the gentle slope until it flattens.
  o.gradientRiseCriterion = false;
  const LhTrace u = traceVoxel(v, g, o, 40, 2, 2, true);
  EXPECT_LT(u.low, 10.0);
  EXPECT_GT(u.lowPath.size(), t.lowPath.size() + 10);
  EXPECT_NEAR(u.high, t.high, 1e-6);
}

TEST(Lh, HomogeneousLeftVolumeAndMaxLength) {
  const Volume v = figure44();
  const GradientField g = computeGradient(v, DerivativeOptions{});
  LhOptions o = figure44Options();
  // Deep in the high plateau the gradient vanishes: L = H = f.
  const LhTrace h = traceVoxel(v, g, o, 60, 2, 2);
  EXPECT_EQ(h.lowReason, StopReason::Homogeneous);
  EXPECT_EQ(h.low, h.high);
  EXPECT_EQ(h.low, h.value);
  // A short maximum length stops both paths early.
  o.maxLength = 1;
  const LhTrace m = traceVoxel(v, g, o, 40, 2, 2);
  EXPECT_EQ(m.highReason, StopReason::MaxLength);
  EXPECT_EQ(m.lowReason, StopReason::MaxLength);
  // A ramp that still rises at the volume's edge: the H path leaves the grid.
  const Volume ramp = field({16, 4, 4}, [](double x, double, double) { return 10 * x; });
  const GradientField gr = computeGradient(ramp, DerivativeOptions{});
  const LhTrace e = traceVoxel(ramp, gr, LhOptions{}, 12, 1, 1);
  EXPECT_EQ(e.highReason, StopReason::LeftVolume);
  EXPECT_NEAR(e.high, 150.0, 1e-3);  // the last position inside: x = 15
}

struct PhantomStats {
  double boundaryOk = 0;      // boundary voxels with L and H within tol of the two materials
  double interiorEqual = 0;   // interior voxels with L = H exactly (found homogeneous)
  double interiorNear = 0;    // interior voxels with L and H within tol of their material
};

// Voxels within 0.5 voxel of a sharp interface between exactly two materials count as boundary;
// voxels farther than 4 sigma + 1 from every interface count as interior. Voxels near a junction of
// three materials are left out: the two-material model of LH values does not hold there.
PhantomStats phantomStats(const PhantomOptions& po, const DerivativeOptions& d, double tol, bool tails = false) {
  const Volume v = makePhantom(po);
  const GradientField g = computeGradient(v, d);
  LhOptions o;
  o.derivatives = d;
  if (!tails) o.tailGradientThreshold = 0;  // the thesis' homogeneity threshold alone
  const LhField lh = computeLh(v, g, o);
  const auto mats = phantomMaterials(po);
  const Dims dm = v.dims();
  int64_t boundary = 0, boundaryOk = 0, interior = 0, interiorEqual = 0, interiorNear = 0;
  // The materials other than m seen in the 26 directions at distance r from p (a bit mask).
  auto others = [&](const Vec3d& p, int m, double r) {
    unsigned mask = 0;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          if (!dx && !dy && !dz) continue;
          const int mq = phantomMaterialAt(po, p + normalize(Vec3d{double(dx), double(dy), double(dz)}) * r);
          if (mq != m) mask |= 1u << mq;
        }
    return mask;
  };
  const double far = 4.0 * po.blurSigma + 1.0;
  for (int64_t k = 0; k < dm.z; ++k)
    for (int64_t j = 0; j < dm.y; ++j)
      for (int64_t i = 0; i < dm.x; ++i) {
        const Vec3d p{double(i), double(j), double(k)};
        const int m = phantomMaterialAt(po, p);
        const LhSample s = lh.values[static_cast<std::size_t>(dm.index(i, j, k))];
        const unsigned wide = others(p, m, far);
        if (std::popcount(wide) > 1) continue;  // near a junction of three materials
        const unsigned close = others(p, m, 0.5);
        if (close) {
          const int other = std::countr_zero(close);
          const double lo = std::min(mats[m].value, mats[other].value), hi = std::max(mats[m].value, mats[other].value);
          ++boundary;
          if (std::abs(s.low - lo) <= tol && std::abs(s.high - hi) <= tol) ++boundaryOk;
        } else if (!wide) {
          ++interior;
          if (s.low == s.high) ++interiorEqual;
          if (std::abs(s.low - mats[m].value) <= tol && std::abs(s.high - mats[m].value) <= tol) ++interiorNear;
        }
      }
  EXPECT_GT(boundary, 100);
  EXPECT_GT(interior, 1000);
  return {double(boundaryOk) / boundary, double(interiorEqual) / interior, double(interiorNear) / interior};
}

TEST(Lh, NestedSpheresPhantomBoundariesAndInteriors) {
  // uint8 nested spheres: air 20, tissue 100, bone 200, PSF sigma 1 voxel, noise 1.5% of the
  // contrast (2.7 units). Tolerance 10% of the 180-unit contrast (18 units): the paths stop at the
  // plateau's noise level, a few units short of the true value. At least 95% of the voxels next to
  // an interface must meet it (the rest sit where noise bends a path).
  PhantomOptions po;
  po.dims = {64, 64, 64};
  for (DerivativeKernel k : {DerivativeKernel::CentralDifference, DerivativeKernel::Gaussian}) {
    DerivativeOptions d;
    d.kernel = k;
    const PhantomStats s = phantomStats(po, d, 18.0);
    EXPECT_GE(s.boundaryOk, 0.95) << toString(k);
    // Interior voxels: with the default Gaussian kernel at least 99% are found homogeneous
    // (L = H = f exactly). Central differences pass 7x more noise into the gradient, so about a
    // quarter of them exceed the 2% threshold and get traced; their short paths stay within the
    // noise of their material (within 18 units for at least 99%).
    if (k == DerivativeKernel::Gaussian) EXPECT_GE(s.interiorEqual, 0.99);
    else EXPECT_GE(s.interiorEqual, 0.6);
    EXPECT_GE(s.interiorNear, 0.99) << toString(k);
  }
}

TEST(Lh, JunctionPhantomThreeBoundaries) {
  // The three two-material interfaces of the junction (air|tissue, air|bone, tissue|bone), away from
  // the junction line; same tolerances as the nested spheres.
  PhantomOptions po;
  po.kind = PhantomKind::Junction;
  po.dims = {48, 48, 24};
  const PhantomStats s = phantomStats(po, DerivativeOptions{}, 18.0);
  EXPECT_GE(s.boundaryOk, 0.95);
  EXPECT_GE(s.interiorEqual, 0.99);
}

TEST(Lh, MirroredHistogramBelowDiagonalExactlyWhereSecondDerivativePositive) {
  PhantomOptions po;
  po.dims = {48, 48, 48};
  const Volume v = makePhantom(po);
  const GradientField g = computeGradient(v, DerivativeOptions{});
  auto d2 = secondDirectionalDerivative(v, g, SecondDerivativeMethod::GradientOfMagnitude, DerivativeOptions{});
  const LhField lh = computeLh(v, g, LhOptions{}, d2);
  const LhHistogram plain = buildLhHistogram(lh, false, 256, {0, 255});
  const LhHistogram mir = buildLhHistogram(lh, true, 256, {0, 255});
  uint64_t below = 0, aboveMir = 0, expectBelow = 0;
  for (int h = 0; h < 256; ++h)
    for (int l = 0; l < 256; ++l) {
      if (l > h) {
        below += mir.at(l, h);
        EXPECT_EQ(plain.at(l, h), 0u);  // the standard histogram never goes below
      }
      if (l < h) aboveMir += mir.at(l, h);
    }
  uint64_t expectAbove = 0;
  for (std::size_t i = 0; i < lh.values.size(); ++i) {
    const int bl = plain.binOf(lh.values[i].low), bh = plain.binOf(lh.values[i].high);
    if (bl == bh) continue;
    if (d2[i] > 0) ++expectBelow;
    else ++expectAbove;
  }
  EXPECT_GT(expectBelow, 1000u);
  EXPECT_EQ(below, expectBelow);
  EXPECT_EQ(aboveMir, expectAbove);
  EXPECT_EQ(mir.total(), plain.total());
}

TEST(Lh, OneVoxelEqualsWholeVolumeAndThreadsAgree) {
  PhantomOptions po;
  po.dims = {40, 40, 40};
  const Volume v = makePhantom(po);
  const GradientField g = computeGradient(v, DerivativeOptions{});
  for (Integrator integ : {Integrator::Euler, Integrator::Ralston, Integrator::Heun}) {
    LhOptions o;
    o.integrator = integ;
    const auto [a, b] = test::onOneThreadAndMany([&] { return computeLh(v, g, o); }, 2);
    ASSERT_EQ(0, std::memcmp(a.values.data(), b.values.data(), a.values.size() * sizeof(LhSample))) << toString(integ);
    // The click (one voxel traced alone, paths recorded) gives exactly the batch result.
    const LhTracer tracer(v, g, o);
    for (int64_t idx = 0; idx < v.voxelCount(); idx += 97) {
      const Dims d = v.dims();
      const LhTrace t = tracer.trace(idx % d.x, (idx / d.x) % d.y, idx / (d.x * d.y), true);
      ASSERT_EQ(t.low, a.values[static_cast<std::size_t>(idx)].low) << idx;
      ASSERT_EQ(t.high, a.values[static_cast<std::size_t>(idx)].high) << idx;
    }
  }
}

// The whole-volume trace (16 or 8 paths in the lanes of AVX registers where the CPU has them) and the
// one-voxel trace give the same bits for every voxel: every phantom, every voxel type (read in place
// as float, as 8- and 16-bit words, or through a float copy for 32-bit integers), anisotropic
// spacing, a step of 0.5, every integrator, with and without the second criterion.
TEST(Lh, EveryVoxelOfTheBatchEqualsItsOneVoxelTrace) {
  struct Case {
    PhantomKind kind;
    VoxelType type;
    Vec3d spacing;
    double step;
    bool rise;
    Dims dims = {33, 30, 27};  // not multiples of the 32^3 tiles or of the lanes
    double relative = 0;       // LhOptions::relativeGradientThreshold
    double tail = LhOptions{}.tailGradientThreshold;  // the faint tails (on by default)
  } cases[] = {{PhantomKind::NestedSpheres, VoxelType::UInt8, {1, 1, 1}, 1.0, true},
               {PhantomKind::Junction, VoxelType::Float32, {1, 1, 1}, 1.0, true},
               {PhantomKind::TwoBalls, VoxelType::Int16, {1.6, 1.6, 0.75}, 0.5, true},
               {PhantomKind::NestedSpheres, VoxelType::Float32, {1, 1, 2}, 1.0, false},
               {PhantomKind::NestedSpheres, VoxelType::Int8, {1, 1, 1}, 1.0, true},
               {PhantomKind::Junction, VoxelType::UInt16, {1, 1, 1}, 1.0, true},
               {PhantomKind::TwoBalls, VoxelType::Int32, {1, 1, 1}, 1.0, true},
               {PhantomKind::NestedSpheres, VoxelType::UInt32, {1, 1, 1}, 1.0, true},
               // Axes of size 1 (no upper cell corner there) and a volume of a few words.
               {PhantomKind::NestedSpheres, VoxelType::UInt8, {1, 1, 1}, 1.0, true, {40, 36, 1}},
               {PhantomKind::Junction, VoxelType::Int16, {1, 1, 1}, 1.0, true, {1, 30, 27}},
               {PhantomKind::Junction, VoxelType::UInt8, {1, 1, 1}, 1.0, true, {5, 3, 2}},
               // The faint-tail threshold: stopped lanes mark their voxel, which becomes homogeneous.
               {PhantomKind::NestedSpheres, VoxelType::UInt8, {1, 1, 1}, 1.0, true, {33, 30, 27}, 0.1},
               {PhantomKind::Junction, VoxelType::Float32, {1, 1, 2}, 0.5, false, {33, 30, 27}, 0.2},
               // The thesis' threshold alone (no tails).
               {PhantomKind::NestedSpheres, VoxelType::Int16, {1, 1, 1}, 1.0, true, {33, 30, 27}, 0, 0}};
  for (const Case& c : cases) {
    PhantomOptions po;
    po.kind = c.kind;
    po.type = c.type;
    po.spacing = c.spacing;
    // The phantom needs two voxels per axis; an axis of size 1 is the first layer of one.
    po.dims = {std::max<int64_t>(c.dims.x, 2), std::max<int64_t>(c.dims.y, 2), std::max<int64_t>(c.dims.z, 2)};
    const Volume full = makePhantom(po);
    Geometry geo = full.geometry();
    geo.dims = c.dims;
    Volume v(geo, c.type);
    const std::size_t vs = voxelSize(c.type);
    for (int64_t k = 0; k < c.dims.z; ++k)
      for (int64_t j = 0; j < c.dims.y; ++j)
        for (int64_t i = 0; i < c.dims.x; ++i)
          std::memcpy(v.mutableBytes() + static_cast<std::size_t>(c.dims.index(i, j, k)) * vs,
                      full.bytes() + static_cast<std::size_t>(po.dims.index(i, j, k)) * vs, vs);
    const GradientField g = computeGradient(v, DerivativeOptions{});
    for (Integrator integ : {Integrator::Euler, Integrator::Ralston, Integrator::Heun}) {
      LhOptions o;
      o.integrator = integ;
      o.step = c.step;
      o.gradientRiseCriterion = c.rise;
      o.relativeGradientThreshold = c.relative;
      o.tailGradientThreshold = c.tail;
      const LhField all = computeLh(v, g, o);
      // Every other width the build has (16 and 8 lanes, the scalar paths) gives the same bits.
      const int standard = lhVectorLanes();
      for (int lanes : {16, 8, 0}) {
        if (lanes == standard || lanes > lhMaxVectorLanes()) continue;
        ASSERT_EQ(setLhVectorLanes(lanes), lanes);
        const LhField other = computeLh(v, g, o);
        ASSERT_EQ(0, std::memcmp(all.values.data(), other.values.data(), all.values.size() * sizeof(LhSample)))
            << toString(integ) << ": " << standard << " lanes and " << lanes << " differ";
      }
      setLhVectorLanes(standard);
      const LhTracer tracer(v, g, o);
      const Dims d = v.dims();
      int64_t traced = 0;
      for (int64_t idx = 0; idx < v.voxelCount(); ++idx) {
        const LhTrace t = tracer.trace(idx % d.x, (idx / d.x) % d.y, idx / (d.x * d.y));
        traced += t.lowReason != StopReason::Homogeneous;
        ASSERT_EQ(std::bit_cast<uint32_t>(t.low), std::bit_cast<uint32_t>(all.values[static_cast<std::size_t>(idx)].low))
            << toString(integ) << " voxel " << idx;
        ASSERT_EQ(std::bit_cast<uint32_t>(t.high), std::bit_cast<uint32_t>(all.values[static_cast<std::size_t>(idx)].high))
            << toString(integ) << " voxel " << idx;
      }
      EXPECT_GT(traced, std::min<int64_t>(500, v.voxelCount() / 10));  // the boundaries are traced, not just skipped
    }
  }
}

TEST(Lh, AnisotropicSpacingFollowsPhysicalGradient) {
  // A step along z on 1 x 1 x 3 mm voxels: the path must run along z, and a 1-voxel step is 1 mm
  // (the smallest spacing), i.e. a third of a z voxel.
  Geometry geo;
  geo.dims = {8, 8, 24};
  geo.spacing = {1, 1, 3};
  Volume v(geo, VoxelType::Float32);
  float* p = v.data<float>();
  for (int64_t k = 0; k < 24; ++k)
    for (int64_t j = 0; j < 8; ++j)
      for (int64_t i = 0; i < 8; ++i) p[geo.dims.index(i, j, k)] = static_cast<float>(100 * normalCdf((k * 3.0 - 36) / 4.0));
  const GradientField g = computeGradient(v, DerivativeOptions{});
  const LhTrace t = traceVoxel(v, g, LhOptions{}, 4, 4, 12, true);
  ASSERT_GE(t.highPath.size(), 2u);
  const Vec3d d = t.highPath[1].position - t.highPath[0].position;
  EXPECT_NEAR(d.x, 0.0, 1e-6);
  EXPECT_NEAR(d.y, 0.0, 1e-6);
  EXPECT_NEAR(d.z, 1.0 / 3.0, 1e-5);
  EXPECT_NEAR(t.high, 100.0, 2.0);
  EXPECT_NEAR(t.low, 0.0, 2.0);
}

// The histogram's bin rounding is std::round clamped to the bins, exactly: halves (up, as round
// does), the values next to them, negatives, NaN, far beyond the last bin.
TEST(LhHistogram, NearestBinIsRoundClamped) {
  std::vector<double> xs = {-1e9, -2.5, -0.5, -0.0, 0.0, 0.25, 0.5, 1.5, 2.5, 253.5, 254.49999999999997, 254.5, 255.0, 1e300};
  for (int k = 0; k < 4096; ++k) {
    const double x = k / 16.0 - 8.0;
    xs.push_back(x);
    xs.push_back(std::nextafter(x, -1e9));
    xs.push_back(std::nextafter(x, 1e9));
  }
  for (const double x : xs) {
    const double r = std::clamp(std::round(x), 0.0, 255.0);
    EXPECT_EQ(nearestBinClamped(x, 256), static_cast<int>(r)) << x;
  }
  EXPECT_EQ(nearestBinClamped(std::nan(""), 256), 0);
  LhHistogram h;
  h.bins = 256, h.min = 0, h.max = 255;
  EXPECT_EQ(h.binOf(99.5), 100);
  EXPECT_EQ(h.binOf(99.49), 99);
  EXPECT_EQ(h.binOf(-3), 0);
  EXPECT_EQ(h.binOf(300), 255);
}

// The faint-tail threshold (LhOptions::relativeGradientThreshold) on a blurred step along x, the
// edge at x = 32, |g| a Gaussian of sigma s around it: a voxel whose |g| is below r times the peak
// its H or L path climbs to is homogeneous (L = H = f), one above it keeps its boundary's LH value;
// without the threshold both are traced. gradientThreshold is 0, so only the new rule decides.
TEST(Lh, FaintTailVoxelsAreHomogeneous) {
  const double s = 2.0;
  const Volume v = field({64, 3, 3}, [&](double x, double, double) { return 1000 * normalCdf((x - 32) / s); });
  const GradientField g = computeGradient(v, DerivativeOptions{});
  LhOptions o;
  o.gradientThreshold = 0;
  const LhTracer plain(v, g, o);
  o.relativeGradientThreshold = 0.1;
  const LhTracer faint(v, g, o);
  // The blurred profile's |g| falls to 10% of its peak at about 2.15 sigma_e of the edge
  // (sigma_e = sqrt(s^2 + 1), the derivative kernel's sigma 1 added): 4.8 voxels.
  for (int x : {26, 38}) {  // 6 voxels out: in the tail (8 out, f barely changes and no path starts)
    const LhTrace t = faint.trace(x, 1, 1);
    EXPECT_EQ(t.low, t.high) << "x = " << x;
    EXPECT_EQ(t.low, t.value) << "x = " << x;
    const LhTrace p = plain.trace(x, 1, 1);
    EXPECT_LT(p.low + 100, p.high) << "x = " << x;  // traced across the edge without the rule
  }
  for (int x : {29, 31, 33, 35}) {  // within 3 voxels: on the boundary
    const LhTrace t = faint.trace(x, 1, 1);
    EXPECT_LT(t.low, 50) << "x = " << x;
    EXPECT_GT(t.high, 950) << "x = " << x;
  }
  LhOptions bad;
  bad.relativeGradientThreshold = 1.5;
  test::expectOptionError([&] { validate(bad); }, "LhOptions.relativeGradientThreshold");
}

// The faint tails (LhOptions::tailGradientThreshold): voxels with |g| between the two thresholds
// are traced, the others keep the thesis' LH values bit for bit, and the histograms count the
// tails as homogeneous, so they equal the thesis' histograms.
TEST(Lh, FaintTailsAreTracedButTheHistogramsAreTheThesisOnes) {
  PhantomOptions po;
  po.dims = {48, 48, 48};
  const Volume v = makePhantom(po);
  const GradientField g = computeGradient(v, DerivativeOptions{});
  LhOptions thesis;
  thesis.tailGradientThreshold = 0;
  const LhOptions tails;  // the defaults: 0.01, cut at 0.1 of the boundary's peak
  ASSERT_TRUE(tails.tails());
  const LhField a = computeLh(v, g, thesis), b = computeLh(v, g, tails);
  const float below = lhThresholds(tails, v).gradient, floor = lhThresholds(tails, v).tail;
  int64_t traced = 0, tailVoxels = 0;
  for (std::size_t i = 0; i < a.values.size(); ++i) {
    const float m = g.samples[i].magnitude;
    if (m >= below) {
      ASSERT_EQ(a.values[i].low, b.values[i].low) << i;
      ASSERT_EQ(a.values[i].high, b.values[i].high) << i;
    } else {
      ASSERT_EQ(a.values[i].low, a.values[i].high) << i;  // homogeneous for the thesis
      if (m < floor) {
        ASSERT_EQ(b.values[i].low, b.values[i].high) << i;
      }
      tailVoxels += m >= floor;
      traced += b.values[i].low < b.values[i].high;
    }
  }
  // The tails reach a shell of about one voxel more around each sphere: thousands of voxels; most
  // of them are traced (the rest meet a |g| above ten times their own).
  EXPECT_GT(tailVoxels, 2000);
  EXPECT_GT(traced, tailVoxels / 2);
  const ValueRange range = v.range();
  const LhHistogramPair ha = buildLhHistograms(a, 181, range), hb = buildLhHistograms(b, 181, range, {}, tailValue(v, g, tails));
  EXPECT_EQ(ha.standard.counts, hb.standard.counts);
  EXPECT_EQ(ha.mirrored.counts, hb.mirrored.counts);
  // Without the rule the tails would move counts off the diagonal.
  EXPECT_NE(ha.standard.counts, buildLhHistograms(b, 181, range).standard.counts);
  LhOptions bad;
  bad.tailRelativeThreshold = 1;
  EXPECT_THROW(validate(bad), OptionError);
  bad = LhOptions{};
  bad.tailGradientThreshold = 0.05;  // above the gradient threshold: no tails
  EXPECT_FALSE(bad.tails());
}

// --thin-layer's text: a value, or value:low:high ("min" and "max" for a side not given), and
// back; anything else is refused.
TEST(ThinLayers, ParseAndPrintTheirText) {
  const std::optional<ThinLayer> plain = parseThinLayer("100");
  ASSERT_TRUE(plain);
  EXPECT_EQ(plain->value, 100);
  EXPECT_FALSE(plain->low);
  EXPECT_FALSE(plain->high);
  EXPECT_EQ(toString(*plain), "100");
  const std::optional<ThinLayer> sided = parseThinLayer("-40.5:-1000:1000");
  ASSERT_TRUE(sided);
  EXPECT_EQ(sided->value, -40.5);
  EXPECT_EQ(sided->low, -1000);
  EXPECT_EQ(sided->high, 1000);
  EXPECT_EQ(toString(*sided), "-40.5:-1000:1000");
  const std::optional<ThinLayer> half = parseThinLayer("100:min:200");
  ASSERT_TRUE(half);
  EXPECT_FALSE(half->low);
  EXPECT_EQ(half->high, 200);
  EXPECT_EQ(parseThinLayer(toString(*half)), half);
  for (const char* bad : {"", "skin", "100:20", "1:2:3:4", "100:nan:200", "100:20:inf", "100 ", ":20:200", "100::200"})
    EXPECT_FALSE(parseThinLayer(bad)) << bad;
}

// ThinLayer's rule on known samples: air 20, a skin of 100, bone 200. A path from air to bone
// takes the layer's value as H below it and as L from it on; a boundary ending at the layer's own
// value (air|skin, skin|bone) and a homogeneous voxel stay as they are. Sides not given lie a
// fifth of the range from the value (the rule: past it by a tenth).
TEST(ThinLayers, RuleOnKnownSamples) {
  const std::vector<ThinLayer> skin = {ThinLayer{100, 20.0, 200.0}};
  auto at = [&](float l, float h, float f) { return applyThinLayers(LhSample{l, h}, f, skin); };
  auto same = [](LhSample a, float l, float h) { return a.low == l && a.high == h; };
  EXPECT_TRUE(same(at(18, 201, 60), 18, 100));
  EXPECT_TRUE(same(at(18, 201, 150), 100, 201));
  EXPECT_TRUE(same(at(18, 201, 100), 100, 201));
  EXPECT_TRUE(same(at(60, 150, 90), 60, 100));     // exactly at both midpoints: applies
  EXPECT_TRUE(same(at(18, 149, 90), 18, 149));     // H short of the midpoint 150: air|skin
  EXPECT_TRUE(same(at(61, 201, 150), 61, 201));    // L past the midpoint 60: skin|bone
  EXPECT_TRUE(same(at(120, 120, 120), 120, 120));  // homogeneous
  const std::vector<ThinLayer> resolved = resolveThinLayers({ThinLayer{100, std::nullopt, 180.0}}, 200);
  EXPECT_EQ(resolved[0].low, 60);
  EXPECT_EQ(resolved[0].high, 180);
  // Two layers in order: the second one splits what the first one left between 20 and 100.
  const std::vector<ThinLayer> two = {ThinLayer{100, 20.0, 200.0}, ThinLayer{50, 20.0, 100.0}};
  const LhSample s = applyThinLayers(LhSample{18, 201}, 40, two);
  EXPECT_TRUE(same(s, 18, 50));
}

TEST(ThinLayers, ValidateNamesTheField) {
  LhOptions o;
  o.thinLayers = {ThinLayer{100, 120.0, 200.0}};
  test::expectOptionError([&] { validate(o); }, "LhOptions.thinLayers", "between its sides");
  o.thinLayers = {ThinLayer{std::nan(""), std::nullopt, std::nullopt}};
  test::expectOptionError([&] { validate(o); }, "LhOptions.thinLayers", "finite");
  o.thinLayers.assign(kMaxThinLayers + 1, ThinLayer{100, std::nullopt, std::nullopt});
  test::expectOptionError([&] { validate(o); }, "LhOptions.thinLayers", "at most 16");
  o.thinLayers.assign(kMaxThinLayers, ThinLayer{100, std::nullopt, std::nullopt});
  EXPECT_NO_THROW(validate(o));
}

// The tracer applies the layers to every voxel it traces: the whole volume equals the traced values
// without layers put through applyThinLayers voxel by voxel (with the volume's own range for the
// sides), for 1 and 2 threads, and the one click gives the same values. On the thin layer phantom
// most of the skin's band changes; nothing else does.
TEST(ThinLayers, TracerAppliesThemToEveryVoxelAlike) {
  PhantomOptions po;
  po.kind = PhantomKind::ThinLayer;
  po.dims = {40, 40, 40};
  const Volume v = makePhantom(po);
  const GradientField g = computeGradient(v, DerivativeOptions{});
  LhOptions plain;
  LhOptions layered = plain;
  layered.thinLayers = {ThinLayer{100, std::nullopt, std::nullopt}};
  const LhField a = computeLh(v, g, plain);
  const auto [one, two] = test::onOneThreadAndMany([&] { return computeLh(v, g, layered); }, 2);
  ASSERT_EQ(0, std::memcmp(one.values.data(), two.values.data(), one.values.size() * sizeof(LhSample)));
  const std::vector<ThinLayer> resolved = resolveThinLayers(layered.thinLayers, v.range().width());
  const uint8_t* f = v.data<uint8_t>();
  int64_t changed = 0;
  for (int64_t i = 0; i < v.voxelCount(); ++i) {
    const LhSample e = applyThinLayers(a.values[static_cast<std::size_t>(i)], f[i], resolved);
    const LhSample got = one.values[static_cast<std::size_t>(i)];
    ASSERT_EQ(e.low, got.low) << i;
    ASSERT_EQ(e.high, got.high) << i;
    changed += got.low == 100.0f || got.high == 100.0f;
  }
  EXPECT_GT(changed, 2000);
  const LhTracer tracer(v, g, layered);
  const Dims d = v.dims();
  for (int64_t idx = 0; idx < v.voxelCount(); idx += 37) {
    const LhTrace t = tracer.trace(idx % d.x, (idx / d.x) % d.y, idx / (d.x * d.y));
    ASSERT_EQ(t.low, one.values[static_cast<std::size_t>(idx)].low) << idx;
    ASSERT_EQ(t.high, one.values[static_cast<std::size_t>(idx)].high) << idx;
  }
}

}  // namespace
}  // namespace lhvis
