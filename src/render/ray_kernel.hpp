#pragma once
// The per-ray march: sampling, classification through the transfer-function tables, shading and
// compositing, written once over plain structs. The CPU ray caster (renderer.cpp) calls it for
// every pixel; the OpenGL ray caster mirrors it line for line in GLSL, so this header is the
// reference for both and depends only on core and the lookup/shading headers (no containers, no
// allocation, no virtual calls).
//
// Conventions (docs/rendering.md):
// - Index space: voxel (i, j, k) sits at (i, j, k); the volume box is [0, n-1] on each axis, the
//   hull of the voxel centres. Rays are given in index space with t in millimetres.
// - Samples lie at t_k = tNear + k * step, k = 0 .. K-1 with K = ceil((tFar - tNear) / step); sample k
//   stands for the segment [t_k, t_k+1], the last one for the partial rest, whose opacity is
//   corrected for that shorter length. Empty-space skipping and the clip to the occupied box move
//   along this lattice, so they skip samples but never move them.
// - Opacity correction (notes.md): alpha' = 1 - (1 - alpha)^(length / reference step).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "core/vec.hpp"
#include "render/camera.hpp"
#include "render/shading.hpp"
#include "tf/tf_lookup.hpp"

namespace lhvis {

enum class CompositingMode : uint8_t {
  FrontToBack,       // thesis Eq. 1.2, with early ray termination
  BackToFront,       // thesis Eq. 1.3
  MaximumIntensity,  // thesis Eq. 1.4: the sample of highest intensity, classified by the TF
};

struct GridDims {
  int nx = 0, ny = 0, nz = 0;  // each >= 2
  int64_t sy = 0, sz = 0;      // strides of y and z in voxels
};

// The volume's "textures". T is the voxel type (any arithmetic type, read as float).
template <class T>
struct KernelVolume {
  const T* values = nullptr;        // one value per voxel, x fastest
  const float* gradient = nullptr;  // 4 floats per voxel: gx, gy, gz (per mm, grid frame), |g|; nullptr: on the fly
  const float* lh = nullptr;        // 2 floats per voxel: F_L, F_H (the LH transfer function only)
  GridDims dims;
  Vec3f halfInvSpacing;  // 1 / (2 spacing): central differences in value per mm
};

// The min-max brick grid (Kruger and Westermann, thesis 1.3.4) turned into a distance map for the
// current transfer function: brick b covers the cells whose lower corner lies in
// [b B, (b + 1) B - 1] on each axis (B = 1 << shift), i.e. the voxels [b B, b B + B].
struct KernelBricks {
  const uint8_t* distance = nullptr;  // Chebyshev distance in bricks to the nearest brick that may contribute (0: this one may)
  const float* valueMax = nullptr;    // per brick maximum value, for MIP
  // Per brick that may contribute, one bit per cell (local x fastest, cellWords 64-bit words): the
  // cell's eight voxels can give opacity. A sample in a cell whose bit is clear is transparent and
  // is skipped without a fetch or a lookup. Null: no cell test.
  const uint64_t* cellMask = nullptr;
  int cellWords = 1;
  int nx = 0, ny = 0, nz = 0, shift = 3;
  Vec3f occupiedLo, occupiedHi;  // index-space box around the bricks that may contribute (lo > hi: none)
};

struct MarchSettings {
  CompositingMode mode = CompositingMode::FrontToBack;
  float step = 0.5f;       // mm between samples
  float invStep = 2.0f;    // 1 / step
  float stepRatio = 0.5f;  // step / reference step: the opacity correction exponent
  bool shading = true;
  bool earlyTermination = true;
  bool emptySpaceSkipping = true;
  float terminationOpacity = 0.998f;
  float minGradient2 = 0;       // shading: below this |g|^2 a sample has no normal
  float gradientWeightInv = 0;  // LH: 1 / reference |g| (thesis 4.5.3); 0: no gradient weighting
  Material material;
  LutView1D lut1D;  // TfKind::Intensity1D
  LutView2D lut2D;  // TfKind::IntensityGradient2D (x: value, y: |g|) and TfKind::Lh (x: F_L, y: F_H)
};

struct KernelRay {
  Vec3f origin, dir;   // index space; p(t) = origin + t dir with t in mm
  Vec3f invDir;        // 1 / dir per component (infinite where dir is 0; only read where it is not)
  float tNear = 0, tFar = 0;
  ShadingFrame shade;  // grid frame
};

// 3x3 matrix by rows, for the per-ray transforms.
struct Mat3f {
  Vec3f row[3];
  Vec3f operator*(const Vec3f& v) const { return {dot(row[0], v), dot(row[1], v), dot(row[2], v)}; }
};

// What turns a pixel into a KernelRay: the camera, world -> index space (S^-1 D^-1, about the
// world origin of voxel 0), world -> grid frame for directions (D^-1), the light in the grid frame.
struct RaySetup {
  CameraFrame camera;
  Mat3f worldToIndex;
  Vec3f worldOrigin;
  Mat3f worldToGrid;
  Vec3f toLight;
  Vec3f boxHi;  // (nx - 1, ny - 1, nz - 1)
};

// Work counters of one ray.
struct RayStats {
  int64_t samples = 0;  // samples classified (TF lookups)
  int64_t skipped = 0;  // lattice samples passed over by empty-space skipping (empty bricks and cells)
  int64_t leaps = 0;    // empty-space leaps (each passes at least one empty brick)
  int64_t terminated = 0;  // 1 when early ray termination stopped the ray
};

// Premultiplied colour and opacity accumulated along a ray (not yet over the background).
struct RayColor {
  float r = 0, g = 0, b = 0, a = 0;
};

// --- geometry ------------------------------------------------------------------------------------

// The ray's parameter interval [t0, t1] inside the axis-aligned box [lo, hi], t0 >= tMin; false when
// the ray misses it. Slab method; a ray parallel to a slab misses unless its origin lies inside it.
inline bool intersectBox(const Vec3f& o, const Vec3f& d, const Vec3f& invD, const Vec3f& lo, const Vec3f& hi, float tMin,
                         float& t0, float& t1) {
  t0 = tMin;
  t1 = std::numeric_limits<float>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0f) {
      if (o[a] < lo[a] || o[a] > hi[a]) return false;
      continue;
    }
    const float inv = invD[a];
    float ta = (lo[a] - o[a]) * inv, tb = (hi[a] - o[a]) * inv;
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return t0 < t1;
}

// Number of lattice samples on a segment of length len (see the conventions above).
inline int sampleCount(float len, float invStep) {
  return len > 0.0f ? std::max(1, static_cast<int>(std::ceil(len * invStep))) : 0;
}

// v / |v| with one division (v must not be zero).
inline Vec3f unit(const Vec3f& v) { return v * (1.0f / std::sqrt(dot(v, v))); }

inline float correctOpacity(float alpha, float exponent) {
  alpha = std::clamp(alpha, 0.0f, 1.0f);
  return exponent == 1.0f ? alpha : 1.0f - std::pow(1.0f - alpha, exponent);
}

// The ray through pixel (px, py) in index space, clipped to the volume box (thesis 4.5.2: entry
// and exit points). False when it misses the box.
inline bool setupRay(const RaySetup& r, int px, int py, KernelRay& ray) {
  Vec3f ow, dw;
  primaryRay(r.camera, px, py, ow, dw);
  ray.origin = r.worldToIndex * (ow - r.worldOrigin);
  ray.dir = r.worldToIndex * dw;
  ray.invDir = {1.0f / ray.dir.x, 1.0f / ray.dir.y, 1.0f / ray.dir.z};
  if (!intersectBox(ray.origin, ray.dir, ray.invDir, {0, 0, 0}, r.boxHi, 0.0f, ray.tNear, ray.tFar)) return false;
  const Vec3f toEye = unit(r.worldToGrid * (-dw));
  ray.shade = {r.toLight, toEye, unit(r.toLight + toEye)};
  return true;
}

// --- sampling ------------------------------------------------------------------------------------

// The cell containing p (clamped into the volume) and the position inside it.
struct Cell {
  int i, j, k;
  int64_t base;
  float fx, fy, fz;
};

inline Cell locate(const GridDims& d, const Vec3f& p) {
  const float x = std::clamp(p.x, 0.0f, static_cast<float>(d.nx - 1));
  const float y = std::clamp(p.y, 0.0f, static_cast<float>(d.ny - 1));
  const float z = std::clamp(p.z, 0.0f, static_cast<float>(d.nz - 1));
  const int i = std::min(static_cast<int>(x), d.nx - 2);
  const int j = std::min(static_cast<int>(y), d.ny - 2);
  const int k = std::min(static_cast<int>(z), d.nz - 2);
  return {i, j, k, i + j * d.sy + k * d.sz, x - static_cast<float>(i), y - static_cast<float>(j), z - static_cast<float>(k)};
}

// Trilinear interpolation of one scalar per voxel (the same weights as core/sampling.hpp).
template <class T>
inline float fetchScalar(const T* a, const GridDims& d, const Cell& c) {
  const T* p = a + c.base;
  const int64_t sy = d.sy, sz = d.sz;
  const float v000 = static_cast<float>(p[0]), v100 = static_cast<float>(p[1]);
  const float v010 = static_cast<float>(p[sy]), v110 = static_cast<float>(p[sy + 1]);
  const float v001 = static_cast<float>(p[sz]), v101 = static_cast<float>(p[sz + 1]);
  const float v011 = static_cast<float>(p[sz + sy]), v111 = static_cast<float>(p[sz + sy + 1]);
  const float c00 = v000 + c.fx * (v100 - v000), c10 = v010 + c.fx * (v110 - v010);
  const float c01 = v001 + c.fx * (v101 - v001), c11 = v011 + c.fx * (v111 - v011);
  const float c0 = c00 + c.fy * (c10 - c00), c1 = c01 + c.fy * (c11 - c01);
  return c0 + c.fz * (c1 - c0);
}

// Trilinear interpolation of N floats per voxel (N = 4: gradient texels, N = 2: LH texels).
template <int N>
inline void fetchVector(const float* a, const GridDims& d, const Cell& c, float* out) {
#if defined(__GNUC__)
  if constexpr (N == 4) {
    // The four channels at once (one 16-byte load per corner); the same arithmetic per channel.
    using F4 = float __attribute__((vector_size(16)));
    const float* p = a + c.base * 4;
    const int64_t sy = d.sy * 4, sz = d.sz * 4;
    auto at = [&](int64_t o) {
      F4 v;
      std::memcpy(&v, p + o, sizeof v);
      return v;
    };
    const F4 v000 = at(0), v100 = at(4), v010 = at(sy), v110 = at(sy + 4);
    const F4 v001 = at(sz), v101 = at(sz + 4), v011 = at(sz + sy), v111 = at(sz + sy + 4);
    const F4 c00 = v000 + c.fx * (v100 - v000), c10 = v010 + c.fx * (v110 - v010);
    const F4 c01 = v001 + c.fx * (v101 - v001), c11 = v011 + c.fx * (v111 - v011);
    const F4 c0 = c00 + c.fy * (c10 - c00), c1 = c01 + c.fy * (c11 - c01);
    const F4 r = c0 + c.fz * (c1 - c0);
    std::memcpy(out, &r, sizeof r);
    return;
  }
#endif
  const float* p = a + c.base * N;
  const int64_t sx = N, sy = d.sy * N, sz = d.sz * N;
  for (int n = 0; n < N; ++n) {
    const float c00 = p[n] + c.fx * (p[sx + n] - p[n]);
    const float c10 = p[sy + n] + c.fx * (p[sy + sx + n] - p[sy + n]);
    const float c01 = p[sz + n] + c.fx * (p[sz + sx + n] - p[sz + n]);
    const float c11 = p[sz + sy + n] + c.fx * (p[sz + sy + sx + n] - p[sz + sy + n]);
    const float c0 = c00 + c.fy * (c10 - c00), c1 = c01 + c.fy * (c11 - c01);
    out[n] = c0 + c.fz * (c1 - c0);
  }
}

template <class T>
inline float sampleValue(const KernelVolume<T>& v, const Vec3f& p) {
  return fetchScalar(v.values, v.dims, locate(v.dims, p));
}

// Central differences of the interpolated field one voxel either side, per mm (on the fly, thesis
// 4.5.3's second option). At voxel centres this equals the central-difference GradientField inside.
template <class T>
inline Vec3f gradientOnTheFly(const KernelVolume<T>& v, const Vec3f& p) {
  const float dx = sampleValue(v, {p.x + 1, p.y, p.z}) - sampleValue(v, {p.x - 1, p.y, p.z});
  const float dy = sampleValue(v, {p.x, p.y + 1, p.z}) - sampleValue(v, {p.x, p.y - 1, p.z});
  const float dz = sampleValue(v, {p.x, p.y, p.z + 1}) - sampleValue(v, {p.x, p.y, p.z - 1});
  return {dx * v.halfInvSpacing.x, dy * v.halfInvSpacing.y, dz * v.halfInvSpacing.z};
}

// The gradient (per mm, grid frame) and its magnitude at p: interpolated from the precomputed
// field when there is one (the magnitude channel is interpolated too, as a GPU texture would),
// else on the fly.
template <class T>
inline void gradientAt(const KernelVolume<T>& v, const Cell& c, const Vec3f& p, Vec3f& g, float& magnitude) {
  if (v.gradient) {
    float t[4];
    fetchVector<4>(v.gradient, v.dims, c, t);
    g = {t[0], t[1], t[2]};
    magnitude = t[3];
  } else {
    g = gradientOnTheFly(v, p);
    magnitude = length(g);
  }
}

// --- classification ------------------------------------------------------------------------------

// Colour and opacity (uncorrected) of the sample at p (in `cell`, from locate), and the gradient
// when shading needs it.
// Returns false for a fully transparent sample (then c and g are unspecified), so that the caller
// skips shading and compositing. Kind selects the transfer function at compile time.
template <TfKind Kind, class T>
inline bool classify(const KernelVolume<T>& v, const MarchSettings& s, const Vec3f& p, const Cell& cell, bool needGradient,
                     Color4& c, Vec3f& g) {
  float magnitude = 0;
  // Each kind's table has one filter (linear for 1D and 2D, nearest for LH; the rasterizers set
  // it), known here at compile time.
  if constexpr (Kind == TfKind::Intensity1D) {
    c = lookup1DLinear(s.lut1D, fetchScalar(v.values, v.dims, cell));
    if (!(c.a > 0.0f)) return false;
    if (needGradient) gradientAt(v, cell, p, g, magnitude);
  } else if constexpr (Kind == TfKind::IntensityGradient2D) {
    gradientAt(v, cell, p, g, magnitude);
    c = lookup2DLinear(s.lut2D, fetchScalar(v.values, v.dims, cell), magnitude);
    if (!(c.a > 0.0f)) return false;
  } else {
    float lh[2];
    fetchVector<2>(v.lh, v.dims, cell, lh);
    c = lookup2DNearest(s.lut2D, lh[0], lh[1]);
    if (!(c.a > 0.0f)) return false;
    if (needGradient || s.gradientWeightInv > 0.0f) gradientAt(v, cell, p, g, magnitude);
    // Thesis 4.5.3, figure 4.10: boundaries (high |g|) keep their opacity, interiors fade.
    if (s.gradientWeightInv > 0.0f) c.a *= std::min(1.0f, magnitude * s.gradientWeightInv);
    if (!(c.a > 0.0f)) return false;
  }
  return true;
}

// --- empty-space skipping ------------------------------------------------------------------------

struct BrickRef {
  int bx, by, bz;
  int64_t index;
};

inline BrickRef brickOf(const KernelBricks& b, const Cell& c) {
  const int bx = c.i >> b.shift, by = c.j >> b.shift, bz = c.k >> b.shift;
  return {bx, by, bz, bx + static_cast<int64_t>(b.nx) * (by + static_cast<int64_t>(b.ny) * bz)};
}

// False when the cell's bit says it cannot contribute (the brick itself may).
inline bool cellMayContribute(const KernelBricks& b, const BrickRef& r, const Cell& c) {
  if (!b.cellMask) return true;
  const int m = (1 << b.shift) - 1;
  const int bit = (c.i & m) | ((c.j & m) << b.shift) | ((c.k & m) << (2 * b.shift));
  return (b.cellMask[r.index * b.cellWords + (bit >> 6)] >> (bit & 63)) & 1u;
}

// The box of cells within Chebyshev distance dist - 1 bricks of brick r, in index space: all empty
// when r.distance == dist (a leap may go to its exit).
inline void brickBox(const KernelBricks& b, const BrickRef& r, int dist, Vec3f& lo, Vec3f& hi) {
  const float size = static_cast<float>(1 << b.shift);
  lo = {static_cast<float>(r.bx - dist + 1) * size, static_cast<float>(r.by - dist + 1) * size,
        static_cast<float>(r.bz - dist + 1) * size};
  hi = {static_cast<float>(r.bx + dist) * size, static_cast<float>(r.by + dist) * size, static_cast<float>(r.bz + dist) * size};
}

// Where the ray leaves / enters the box [lo, hi] going forward (t along dir).
inline float boxExit(const KernelRay& ray, const Vec3f& lo, const Vec3f& hi) {
  float t = std::numeric_limits<float>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (ray.dir[a] > 0.0f) t = std::min(t, (hi[a] - ray.origin[a]) * ray.invDir[a]);
    else if (ray.dir[a] < 0.0f) t = std::min(t, (lo[a] - ray.origin[a]) * ray.invDir[a]);
  }
  return t;
}
inline float boxEntry(const KernelRay& ray, const Vec3f& lo, const Vec3f& hi) {
  float t = -std::numeric_limits<float>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (ray.dir[a] > 0.0f) t = std::max(t, (lo[a] - ray.origin[a]) * ray.invDir[a]);
    else if (ray.dir[a] < 0.0f) t = std::max(t, (hi[a] - ray.origin[a]) * ray.invDir[a]);
  }
  return t;
}

// Samples within 1% of a step of a box face are classified rather than skipped, so rounding in
// p = origin + t dir can never skip a sample that lies just outside the empty box.
inline constexpr float kLatticeMargin = 0.01f;

// The first lattice index at or after t (minus the margin), and the last at or before t (plus it).
inline int latticeAfter(float t, float tNear, float invStep) {
  const float k = std::ceil((t - tNear) * invStep - kLatticeMargin);
  return k > 2.0e9f ? 2000000000 : static_cast<int>(std::max(k, -1.0f));
}
inline int latticeBefore(float t, float tNear, float invStep) {
  const float k = std::floor((t - tNear) * invStep + kLatticeMargin);
  return k < -1.0f ? -1 : static_cast<int>(std::min(k, 2.0e9f));
}

// The lattice range [k0, k1) of the samples inside the box of bricks that may contribute.
inline void clipToOccupied(const KernelBricks& b, const KernelRay& ray, float invStep, int count, int& k0, int& k1) {
  float t0, t1;
  if (b.occupiedLo.x > b.occupiedHi.x ||
      !intersectBox(ray.origin, ray.dir, ray.invDir, b.occupiedLo, b.occupiedHi, ray.tNear, t0, t1)) {
    k0 = k1 = 0;
    return;
  }
  k0 = std::clamp(latticeAfter(t0, ray.tNear, invStep), 0, count);
  k1 = std::clamp(latticeBefore(t1, ray.tNear, invStep) + 1, k0, count);
}

// --- compositing ---------------------------------------------------------------------------------

// Shaded colour and step-corrected opacity of a classified sample.
inline void finishSample(const MarchSettings& s, const KernelRay& ray, float exponent, Color4& c, const Vec3f& g) {
  c.a = correctOpacity(c.a, exponent);
  if (s.shading) {
    const Vec3f rgb = shadeBlinnPhong({c.r, c.g, c.b}, g, ray.shade, s.material, s.minGradient2);
    c.r = rgb.x, c.g = rgb.y, c.b = rgb.z;
  }
}

// Front-to-back compositing (thesis Eq. 1.2) with early ray termination and empty-space leaps,
// as a small state machine: beginFrontToBack, then stepFrontToBack until it returns false. A
// step is one leap over empty bricks or one classified sample. marchFrontToBack runs one ray; the
// CPU renderer interleaves the steps of several rays (independent work for the out-of-order core
// while one ray waits on a load or a division), which changes nothing in any ray's arithmetic.
struct FrontToBackRay {
  KernelRay ray;
  int k = 0, kEnd = 0, count = 0;
  int kStart = 0;       // the first lattice index inside the occupied box
  int64_t clipped = 0;  // lattice samples outside it
  float lastExponent = 1;
  RayColor acc;
  RayStats stats;
};

inline void beginFrontToBack(const KernelBricks& b, const MarchSettings& s, const KernelRay& ray, FrontToBackRay& r) {
  r.ray = ray;
  const float len = ray.tFar - ray.tNear;
  r.count = sampleCount(len, s.invStep);
  r.lastExponent = s.stepRatio * (len * s.invStep - static_cast<float>(r.count - 1));
  r.k = 0;
  r.kEnd = r.count;
  r.acc = {};
  r.stats = {};
  r.clipped = 0;
  if (s.emptySpaceSkipping) {
    clipToOccupied(b, ray, s.invStep, r.count, r.k, r.kEnd);
    r.clipped = r.count - (r.kEnd - r.k);
    r.stats.skipped = r.clipped;
  }
  r.kStart = r.k;
}

template <TfKind Kind, class T>
inline bool stepFrontToBack(const KernelVolume<T>& v, const KernelBricks& b, const MarchSettings& s, FrontToBackRay& r) {
  if (r.k >= r.kEnd) return false;
  const KernelRay& ray = r.ray;
  const Vec3f p = ray.origin + ray.dir * (ray.tNear + static_cast<float>(r.k) * s.step);
  const Cell cell = locate(v.dims, p);
  if (s.emptySpaceSkipping) {
    const BrickRef br = brickOf(b, cell);
    const int dist = b.distance[br.index];
    if (dist > 0) {
      Vec3f lo, hi;
      brickBox(b, br, dist, lo, hi);
      const int next = std::clamp(latticeAfter(boxExit(ray, lo, hi), ray.tNear, s.invStep), r.k + 1, r.kEnd);
      r.stats.skipped += next - r.k;
      ++r.stats.leaps;
      r.k = next;
      return r.k < r.kEnd;
    }
    if (!cellMayContribute(b, br, cell)) {
      ++r.stats.skipped;
      ++r.k;
      return r.k < r.kEnd;
    }
  }
  Color4 c;
  Vec3f g;
  if (classify<Kind>(v, s, p, cell, s.shading, c, g)) {
    finishSample(s, ray, r.k == r.count - 1 ? r.lastExponent : s.stepRatio, c, g);
    const float w = (1.0f - r.acc.a) * c.a;
    r.acc.r += w * c.r, r.acc.g += w * c.g, r.acc.b += w * c.b, r.acc.a += w;
    if (s.earlyTermination && r.acc.a >= s.terminationOpacity) {
      r.stats.terminated = 1;
      ++r.k;
      r.kEnd = r.k;  // ends the march; endFrontToBack counts the samples up to here
      return false;
    }
  }
  ++r.k;
  return r.k < r.kEnd;
}

// Completes the ray's counters: every lattice index from the first to the last one reached was
// either classified or skipped (counting samples here keeps a memory increment out of the loop).
inline void endFrontToBack(FrontToBackRay& r) {
  r.stats.samples = static_cast<int64_t>(r.kEnd - r.kStart) - (r.stats.skipped - r.clipped);
}

template <TfKind Kind, class T>
inline RayColor marchFrontToBack(const KernelVolume<T>& v, const KernelBricks& b, const MarchSettings& s,
                                 const KernelRay& ray, RayStats& st) {
  FrontToBackRay r;
  beginFrontToBack(b, s, ray, r);
  while (stepFrontToBack<Kind>(v, b, s, r)) {
  }
  endFrontToBack(r);
  st.samples += r.stats.samples;
  st.skipped += r.stats.skipped;
  st.leaps += r.stats.leaps;
  st.terminated += r.stats.terminated;
  return r.acc;
}

// Back-to-front compositing (thesis Eq. 1.3): c = (1 - alpha) c + alpha c(x), from the far end.
// The opacity is accumulated alongside (A = alpha + (1 - alpha) A) for the RGBA output.
template <TfKind Kind, class T>
inline RayColor marchBackToFront(const KernelVolume<T>& v, const KernelBricks& b, const MarchSettings& s,
                                 const KernelRay& ray, RayStats& st) {
  const float len = ray.tFar - ray.tNear;
  const int count = sampleCount(len, s.invStep);
  const float lastExponent = s.stepRatio * (len * s.invStep - static_cast<float>(count - 1));
  int kBegin = 0, kEnd = count;
  if (s.emptySpaceSkipping) {
    clipToOccupied(b, ray, s.invStep, count, kBegin, kEnd);
    st.skipped += count - (kEnd - kBegin);
  }
  RayColor acc;
  int k = kEnd - 1;
  while (k >= kBegin) {
    const Vec3f p = ray.origin + ray.dir * (ray.tNear + static_cast<float>(k) * s.step);
    const Cell cell = locate(v.dims, p);
    if (s.emptySpaceSkipping) {
      const BrickRef r = brickOf(b, cell);
      const int dist = b.distance[r.index];
      if (dist > 0) {
        Vec3f lo, hi;
        brickBox(b, r, dist, lo, hi);
        const int next = std::clamp(latticeBefore(boxEntry(ray, lo, hi), ray.tNear, s.invStep), kBegin - 1, k - 1);
        st.skipped += k - next;
        ++st.leaps;
        k = next;
        continue;
      }
      if (!cellMayContribute(b, r, cell)) {
        ++st.skipped;
        --k;
        continue;
      }
    }
    ++st.samples;
    Color4 c;
    Vec3f g;
    if (classify<Kind>(v, s, p, cell, s.shading, c, g)) {
      finishSample(s, ray, k == count - 1 ? lastExponent : s.stepRatio, c, g);
      acc.r = (1.0f - c.a) * acc.r + c.a * c.r;
      acc.g = (1.0f - c.a) * acc.g + c.a * c.g;
      acc.b = (1.0f - c.a) * acc.b + c.a * c.b;
      acc.a = (1.0f - c.a) * acc.a + c.a;
    }
    --k;
  }
  return acc;
}

// Maximum intensity projection (thesis Eq. 1.4): the lattice samples and the exit point; the
// sample of highest value (the first one on ties) is classified by the transfer function, without
// shading or opacity correction. Bricks whose maximum cannot beat the current one are skipped.
template <TfKind Kind, class T>
inline RayColor marchMaximum(const KernelVolume<T>& v, const KernelBricks& b, const MarchSettings& s,
                             const KernelRay& ray, RayStats& st) {
  const float len = ray.tFar - ray.tNear;
  const int count = sampleCount(len, s.invStep);
  RayColor out;
  if (count == 0) return out;
  float best = -std::numeric_limits<float>::infinity(), bestT = ray.tNear;
  int k = 0;
  while (k <= count) {  // k == count stands for the exit point
    const float t = k < count ? ray.tNear + static_cast<float>(k) * s.step : ray.tFar;
    const Vec3f p = ray.origin + ray.dir * t;
    const Cell cell = locate(v.dims, p);
    if (s.emptySpaceSkipping && k < count) {
      const BrickRef r = brickOf(b, cell);
      if (b.valueMax[r.index] <= best) {
        Vec3f lo, hi;
        brickBox(b, r, 1, lo, hi);
        const int next = std::clamp(latticeAfter(boxExit(ray, lo, hi), ray.tNear, s.invStep), k + 1, count);
        st.skipped += next - k;
        ++st.leaps;
        k = next;
        continue;
      }
    }
    ++st.samples;
    const float value = fetchScalar(v.values, v.dims, cell);
    if (value > best) best = value, bestT = t;
    ++k;
  }
  Color4 c;
  Vec3f g;
  const Vec3f pBest = ray.origin + ray.dir * bestT;
  if (!classify<Kind>(v, s, pBest, locate(v.dims, pBest), false, c, g)) return out;
  out.r = c.a * c.r, out.g = c.a * c.g, out.b = c.a * c.b, out.a = c.a;
  return out;
}

template <TfKind Kind, class T>
inline RayColor marchRay(const KernelVolume<T>& v, const KernelBricks& b, const MarchSettings& s, const KernelRay& ray,
                         RayStats& st) {
  switch (s.mode) {
    case CompositingMode::BackToFront: return marchBackToFront<Kind>(v, b, s, ray, st);
    case CompositingMode::MaximumIntensity: return marchMaximum<Kind>(v, b, s, ray, st);
    default: return marchFrontToBack<Kind>(v, b, s, ray, st);
  }
}

}  // namespace lhvis
