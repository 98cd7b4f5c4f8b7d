#include "core/phantom.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "core/option_check.hpp"
#include "core/normal.hpp"
#include "core/parallel.hpp"

namespace lhvis {
namespace {

// Fraction of a ball of radius R (centre at distance r) seen through an isotropic 3D Gaussian of
// standard deviation s: P(|X| < R) for X ~ N(r e, s^2 I), the non-central chi CDF with 3 degrees of
// freedom:  Phi((R-r)/s) + Phi((R+r)/s) - 1 - s/(r sqrt(2 pi)) [exp(-(R-r)^2/2s^2) - exp(-(R+r)^2/2s^2)].
double blurredBall(double r, double R, double s) {
  const double inv = 1.0 / std::sqrt(2.0 * std::numbers::pi);
  if (r < 1e-6 * s) {  // limit r -> 0
    const double a = R / s;
    return std::erf(a / std::numbers::sqrt2) - 2.0 * a * inv * std::exp(-0.5 * a * a);
  }
  const double a = (R - r) / s, b = (R + r) / s;
  return normalCdf(a) + normalCdf(b) - 1.0 - (s / r) * inv * (std::exp(-0.5 * a * a) - std::exp(-0.5 * b * b));
}

struct Layout {
  Vec3d centre;      // mm
  double extent;     // smallest side in mm
  double sigma;      // mm
};

Layout layoutOf(const PhantomOptions& o) {
  Layout l;
  l.centre = mul(o.spacing, Vec3d{(o.dims.x - 1) * 0.5, (o.dims.y - 1) * 0.5, (o.dims.z - 1) * 0.5});
  l.extent = std::min({o.dims.x * o.spacing.x, o.dims.y * o.spacing.y, o.dims.z * o.spacing.z});
  l.sigma = o.blurSigma * std::min({o.spacing.x, o.spacing.y, o.spacing.z});
  return l;
}

// Shape parameters, as fractions of the smallest side.
constexpr double kOuterRadius = 0.36, kInnerRadius = 0.18;
// Balls at centre -/+ offset along x; the gap between them (0.2 of the side) keeps their blurred
// boundary shells apart too, so they are separate objects for every label, not only the interior.
constexpr double kBallRadius = 0.15, kBallOffset = 0.25;

// The container (fractions of the smallest side, about the centre): the holder's square tube has
// outer half-width kTubeOuter and walls kWall thick, its floor spans z in [kFloorZ, kFloorZ +
// kWall]; the object sits kObjectGap above the floor, a shell ball of radius kShellRadius around a
// core of radius kCoreRadius. The object stays 0.2 of the side clear of the walls, so its blurred
// boundary never touches the holder's.
constexpr double kTubeOuter = 0.46, kWall = 0.04, kFloorZ = -0.32, kObjectGap = 0.12, kShellRadius = 0.2,
                 kCoreRadius = 0.1;

struct ContainerShape {
  double tubeOuter, tubeInner, floor0, floor1, shellRadius, coreRadius;
  Vec3d objectCentre;
};
// The tilted container's tube (PhantomOptions::tiltDegrees) is this much narrower per unit of tan(tilt).
constexpr double kTiltNarrowing = 0.5;
constexpr double kMaxTiltDegrees = 12;
double tiltRadians(const PhantomOptions& o) { return o.tiltDegrees * std::numbers::pi / 180; }
ContainerShape containerShape(double extent, double tilt) {
  ContainerShape c;
  const double narrowing = tilt == 0 ? 0 : kTiltNarrowing * std::tan(tilt);
  c.tubeOuter = (kTubeOuter - narrowing) * extent;
  c.tubeInner = (kTubeOuter - narrowing - kWall) * extent;
  c.floor0 = kFloorZ * extent;
  c.floor1 = (kFloorZ + kWall) * extent;
  c.shellRadius = kShellRadius * extent;
  c.coreRadius = kCoreRadius * extent;
  c.objectCentre = {0, 0, c.floor1 + (kObjectGap + kShellRadius) * extent};
  return c;
}

// A position about the centre in the tilted container's own frame (turned back about y by tilt).
Vec3d containerFrame(const Vec3d& p, double tilt) {
  if (tilt == 0) return p;
  const double c = std::cos(tilt), s = std::sin(tilt);
  return {c * p.x - s * p.z, p.y, s * p.x + c * p.z};
}

// The thin layer: a bone ball of radius kLayerBallRadius (fraction of the smallest side) under a
// skin PhantomOptions::layerVoxels voxels (of the smallest spacing) thick.
constexpr double kLayerBallRadius = 0.3;

// Five materials (fractions of the smallest side, about the centre): a ball of a, radius kFiveA;
// inside it a ball of b (radius kFiveB, centre kFiveBX along x) around a ball of c (kFiveC, same
// centre), and a tiny ball of d (kFiveD at kFiveDX). Every blurred boundary stays at least 0.1 of
// the side clear of the others.
constexpr double kFiveA = 0.44, kFiveB = 0.22, kFiveBX = -0.12, kFiveC = 0.08, kFiveD = 0.045, kFiveDX = 0.27;

// The head (fractions of the smallest side, about the centre): a skull of radius kHeadSkull
// around a brain of radius kHeadBrain, under a scalp whose ball is kHeadDrop lower along z, with
// radius kHeadSkull + kHeadDrop + the top's thickness: the scalp is layerVoxels thick on top and
// 2 kHeadDrop thicker at the bottom. The bottom stays 0.05 of the side clear of the border.
constexpr double kHeadSkull = 0.28, kHeadBrain = 0.2, kHeadDrop = 0.05;

double layerThickness(const PhantomOptions& o) { return o.layerVoxels * std::min({o.spacing.x, o.spacing.y, o.spacing.z}); }

// The interval |x| < a seen through a 1D Gaussian of standard deviation s.
double blurredInterval(double x, double a, double s) { return normalCdf((a - x) / s) - normalCdf((-a - x) / s); }

uint64_t splitmix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

void validate(const PhantomOptions& o) {
  constexpr int64_t kMaxVoxels = int64_t{1} << 40;  // streamed phantoms (.nhdr) need not fit in memory
  const bool sidesOk = o.dims.x >= 2 && o.dims.y >= 2 && o.dims.z >= 2 && o.dims.x <= kMaxVoxels && o.dims.y <= kMaxVoxels &&
                       o.dims.z <= kMaxVoxels;
  // The product only once each side is bounded (three sides of 2^31 still fit in 2^93 > int64: divide).
  if (!sidesOk || o.dims.x > kMaxVoxels / o.dims.y / o.dims.z)
    throw OptionError("PhantomOptions.dims", fmt::format("dimensions {}x{}x{} must each be at least 2 and at most 2^40 voxels in all",
                                                         o.dims.x, o.dims.y, o.dims.z));
  for (double s : {o.spacing.x, o.spacing.y, o.spacing.z}) optcheck::real("PhantomOptions.spacing", s, 0, 1e6, "mm", true);
  optcheck::real("PhantomOptions.blurSigma", o.blurSigma, 0, 16, "voxels", true);
  optcheck::real("PhantomOptions.noiseFraction", o.noiseFraction, 0, 10, "(fraction of the air-bone contrast)");
  optcheck::real("PhantomOptions.tiltDegrees", o.tiltDegrees, 0, kMaxTiltDegrees, "degrees");
  if (o.tiltDegrees != 0 && o.kind != PhantomKind::Container)
    throw OptionError("PhantomOptions.tiltDegrees", "only the container's holder can be tilted");
  optcheck::real("PhantomOptions.layerVoxels", o.layerVoxels, 1, 16, "voxels");
  if (o.layerVoxels != PhantomOptions{}.layerVoxels && o.kind != PhantomKind::ThinLayer && o.kind != PhantomKind::Head)
    throw OptionError("PhantomOptions.layerVoxels", "only the thin layer and the head have a skin");
}

}  // namespace

double gaussianNoise(uint64_t seed, uint64_t index) {
  const uint64_t a = splitmix(seed * 0x632be59bd9b4e019ull + index * 2);
  const uint64_t b = splitmix(seed * 0x632be59bd9b4e019ull + index * 2 + 1);
  const double u1 = (static_cast<double>(a >> 11) + 0.5) * (1.0 / 9007199254740992.0);
  const double u2 = static_cast<double>(b >> 11) * (1.0 / 9007199254740992.0);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

std::string_view toString(PhantomKind k) {
  switch (k) {
    case PhantomKind::NestedSpheres: return "nested";
    case PhantomKind::TwoBalls: return "balls";
    case PhantomKind::Junction: return "junction";
    case PhantomKind::Container: return "container";
    case PhantomKind::ThinLayer: return "thinlayer";
    case PhantomKind::FiveMaterials: return "five";
    case PhantomKind::Head: return "head";
  }
  return "nested";
}

std::optional<PhantomKind> parsePhantomKind(std::string_view name) {
  for (PhantomKind k : {PhantomKind::NestedSpheres, PhantomKind::TwoBalls, PhantomKind::Junction, PhantomKind::Container,
                        PhantomKind::ThinLayer, PhantomKind::FiveMaterials, PhantomKind::Head})
    if (name == toString(k)) return k;
  return std::nullopt;
}

std::vector<PhantomMaterial> phantomMaterials(const PhantomOptions& o) {
  double air = -1000, tissue = 40, bone = 1000;
  switch (o.type) {
    case VoxelType::UInt8: air = 20, tissue = 100, bone = 200; break;
    case VoxelType::Int8: air = -100, tissue = 0, bone = 100; break;
    case VoxelType::UInt16:
    case VoxelType::UInt32: air += 1024, tissue += 1024, bone += 1024; break;
    default: break;
  }
  switch (o.kind) {
    case PhantomKind::TwoBalls: return {{"air", air}, {"bone", bone}};
    case PhantomKind::Container: {
      double core = tissue, shell = 700, holder = bone;
      switch (o.type) {
        case VoxelType::UInt8: shell = 180, holder = 220; break;
        case VoxelType::Int8: shell = 60; break;
        case VoxelType::UInt16:
        case VoxelType::UInt32: shell += 1024; break;
        default: break;
      }
      return {{"air", air}, {"core", core}, {"shell", shell}, {"holder", holder}};
    }
    case PhantomKind::ThinLayer: return {{"air", air}, {"skin", tissue}, {"bone", bone}};
    case PhantomKind::FiveMaterials: {
      double v[5] = {-1000, -500, 0, 500, 1000};
      switch (o.type) {
        case VoxelType::UInt8: v[0] = 20, v[1] = 70, v[2] = 120, v[3] = 170, v[4] = 230; break;
        case VoxelType::Int8: v[0] = -100, v[1] = -50, v[2] = 0, v[3] = 50, v[4] = 100; break;
        case VoxelType::UInt16:
        case VoxelType::UInt32:
          for (double& x : v) x += 1024;
          break;
        default: break;
      }
      return {{"air", v[0]}, {"a", v[1]}, {"b", v[2]}, {"c", v[3]}, {"d", v[4]}};
    }
    default: return {{"air", air}, {"tissue", tissue}, {"bone", bone}};
  }
}

int phantomMaterialAt(const PhantomOptions& o, const Vec3d& voxel) {
  const Layout l = layoutOf(o);
  const Vec3d p = mul(o.spacing, voxel) - l.centre;
  switch (o.kind) {
    case PhantomKind::NestedSpheres: {
      const double r = length(p);
      return r < kInnerRadius * l.extent ? 2 : (r < kOuterRadius * l.extent ? 1 : 0);
    }
    case PhantomKind::TwoBalls: {
      const Vec3d off{kBallOffset * l.extent, 0, 0};
      const double R = kBallRadius * l.extent;
      return (length(p - off) < R || length(p + off) < R) ? 1 : 0;
    }
    case PhantomKind::Junction: return p.x < 0 ? 0 : (p.y < 0 ? 1 : 2);
    case PhantomKind::Container: {
      const ContainerShape c = containerShape(l.extent, tiltRadians(o));
      const Vec3d q = containerFrame(p, tiltRadians(o));
      const double r = length(q - c.objectCentre);
      if (r < c.coreRadius) return 1;
      if (r < c.shellRadius) return 2;
      const bool inOuter = std::abs(q.x) < c.tubeOuter && std::abs(q.y) < c.tubeOuter;
      const bool inInner = std::abs(q.x) < c.tubeInner && std::abs(q.y) < c.tubeInner;
      if (inOuter && !inInner) return 3;
      if (inInner && q.z > c.floor0 && q.z < c.floor1) return 3;
      return 0;
    }
    case PhantomKind::ThinLayer: {
      const double r = length(p), R = kLayerBallRadius * l.extent;
      return r < R ? 2 : (r < R + layerThickness(o) ? 1 : 0);
    }
    case PhantomKind::FiveMaterials: {
      const Vec3d b{kFiveBX * l.extent, 0, 0}, d{kFiveDX * l.extent, 0, 0};
      if (length(p - b) < kFiveC * l.extent) return 3;
      if (length(p - b) < kFiveB * l.extent) return 2;
      if (length(p - d) < kFiveD * l.extent) return 4;
      return length(p) < kFiveA * l.extent ? 1 : 0;
    }
    case PhantomKind::Head: {
      const double r = length(p), e = l.extent;
      if (r < kHeadBrain * e) return 1;
      if (r < kHeadSkull * e) return 2;
      const Vec3d scalp{0, 0, -kHeadDrop * e};
      return length(p - scalp) < (kHeadSkull + kHeadDrop) * e + layerThickness(o) ? 1 : 0;
    }
  }
  return 0;
}

double phantomIntensityAt(const PhantomOptions& o, const Vec3d& voxel) {
  const Layout l = layoutOf(o);
  const auto m = phantomMaterials(o);
  const Vec3d p = mul(o.spacing, voxel) - l.centre;
  const double s = l.sigma;
  switch (o.kind) {
    case PhantomKind::NestedSpheres: {
      const double r = length(p);
      return m[0].value + (m[1].value - m[0].value) * blurredBall(r, kOuterRadius * l.extent, s) +
             (m[2].value - m[1].value) * blurredBall(r, kInnerRadius * l.extent, s);
    }
    case PhantomKind::TwoBalls: {
      const Vec3d off{kBallOffset * l.extent, 0, 0};
      const double R = kBallRadius * l.extent;
      return m[0].value + (m[1].value - m[0].value) * (blurredBall(length(p - off), R, s) + blurredBall(length(p + off), R, s));
    }
    case PhantomKind::Junction: {
      // The indicator of each region is a product of 1D steps, and the isotropic Gaussian is
      // separable, so each blurred region is a product of blurred steps (normal CDFs).
      const double sx = normalCdf(p.x / s), sy = normalCdf(p.y / s);
      return m[0].value + (m[1].value - m[0].value) * sx + (m[2].value - m[1].value) * sx * sy;
    }
    case PhantomKind::Container: {
      // The regions do not overlap, so the blurred picture is the sum of the blurred indicators:
      // the balls in closed form, the tube and the floor as products of blurred 1D intervals.
      // The PSF is isotropic, so the tilted container blurs as the upright one in its own frame.
      const ContainerShape c = containerShape(l.extent, tiltRadians(o));
      const Vec3d q = containerFrame(p, tiltRadians(o));
      const double r = length(q - c.objectCentre);
      const double outerXY = blurredInterval(q.x, c.tubeOuter, s) * blurredInterval(q.y, c.tubeOuter, s);
      const double innerXY = blurredInterval(q.x, c.tubeInner, s) * blurredInterval(q.y, c.tubeInner, s);
      const double floorZ = normalCdf((c.floor1 - q.z) / s) - normalCdf((c.floor0 - q.z) / s);
      const double holder = outerXY - innerXY + innerXY * floorZ;
      return m[0].value + (m[2].value - m[0].value) * blurredBall(r, c.shellRadius, s) +
             (m[1].value - m[2].value) * blurredBall(r, c.coreRadius, s) + (m[3].value - m[0].value) * holder;
    }
    case PhantomKind::ThinLayer: {
      const double r = length(p), R = kLayerBallRadius * l.extent;
      return m[0].value + (m[1].value - m[0].value) * blurredBall(r, R + layerThickness(o), s) +
             (m[2].value - m[1].value) * blurredBall(r, R, s);
    }
    case PhantomKind::FiveMaterials: {
      // Nested and disjoint balls: the sum of their blurred indicators, each weighted by the step
      // in value it makes over the material around it.
      const Vec3d b{kFiveBX * l.extent, 0, 0}, d{kFiveDX * l.extent, 0, 0};
      return m[0].value + (m[1].value - m[0].value) * blurredBall(length(p), kFiveA * l.extent, s) +
             (m[2].value - m[1].value) * blurredBall(length(p - b), kFiveB * l.extent, s) +
             (m[3].value - m[2].value) * blurredBall(length(p - b), kFiveC * l.extent, s) +
             (m[4].value - m[1].value) * blurredBall(length(p - d), kFiveD * l.extent, s);
    }
    case PhantomKind::Head: {
      // Nested balls (the skull's inside the scalp's, the brain's inside the skull's): the sum of
      // their blurred indicators, each weighted by its step in value.
      const double r = length(p), e = l.extent;
      const Vec3d scalp{0, 0, -kHeadDrop * e};
      return m[0].value + (m[1].value - m[0].value) * blurredBall(length(p - scalp), (kHeadSkull + kHeadDrop) * e + layerThickness(o), s) +
             (m[2].value - m[1].value) * blurredBall(r, kHeadSkull * e, s) + (m[1].value - m[2].value) * blurredBall(r, kHeadBrain * e, s);
    }
  }
  return 0;
}

void makePhantomSlices(const PhantomOptions& o, int64_t z0, int64_t z1, void* out) {
  validate(o);
  if (z0 < 0 || z1 < z0 || z1 > o.dims.z)
    throw std::out_of_range(fmt::format("phantom slices [{}, {}) outside 0..{}", z0, z1, o.dims.z));
  const auto m = phantomMaterials(o);
  const double noise = o.noiseFraction * std::abs(m.back().value - m.front().value);
  dispatchVoxelType(o.type, [&](auto t) {
    using T = decltype(t);
    T* d = static_cast<T*>(out);
    const int64_t first = o.dims.index(0, 0, z0);
    const double lo = static_cast<double>(std::numeric_limits<T>::lowest());
    const double hi = static_cast<double>(std::numeric_limits<T>::max());
    parallelFor(z0, z1, 1, [&](int64_t b0, int64_t b1) {
      for (int64_t z = b0; z < b1; ++z)
        for (int64_t y = 0; y < o.dims.y; ++y)
          for (int64_t x = 0; x < o.dims.x; ++x) {
            const int64_t idx = o.dims.index(x, y, z);
            double val = phantomIntensityAt(o, Vec3d{double(x), double(y), double(z)});
            if (noise > 0) val += noise * gaussianNoise(o.seed, static_cast<uint64_t>(idx));
            if constexpr (std::is_floating_point_v<T>)
              d[idx - first] = static_cast<T>(val);
            else
              d[idx - first] = static_cast<T>(std::clamp(std::round(val), lo, hi));
          }
    });
  });
}

Volume makePhantom(const PhantomOptions& o) {
  validate(o);
  Geometry g;
  g.dims = o.dims;
  g.spacing = o.spacing;
  Volume v(g, o.type);
  makePhantomSlices(o, 0, o.dims.z, v.mutableBytes());
  return v;
}

}  // namespace lhvis
