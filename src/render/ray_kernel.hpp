#pragma once
// The per-ray march: sampling, classification through the transfer-function tables, shading and
// compositing, written once over the frame's plain parameters (FrameParams, frame.hpp) and a
// sampler that fetches the data (RaySampler below; the CPU's is CpuSampler in cpu_sampler.hpp).
// The CPU ray caster (renderer.cpp) calls it for every pixel; the OpenGL ray caster mirrors it
// line for line in GLSL, with FrameParams as its uniform block and texture fetches as its sampler,
// so this header is the reference for both and depends only on core and the frame, lookup and
// shading headers (no containers, no allocation, no virtual calls; the sampler is a template
// parameter, inlined like the rest).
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
#include <concepts>
#include <cstdint>
#include <limits>

#include "core/vec.hpp"
#include "render/camera.hpp"
#include "render/frame.hpp"
#include "render/ray_constants.h"
#include "render/shading.hpp"
#include "tf/tf_lookup.hpp"

namespace lhvis {

// The seam where the data access is plugged in: everything the march reads besides FrameParams.
// The CPU's (CpuSampler, cpu_sampler.hpp) reads arrays; the GLSL one reads textures. The march
// calls these and nothing else, so its logic (lattice, leaps, classification, opacity correction,
// compositing, early termination) is written once. Cell is where locate puts a position: the
// march reads only its lower corner (i, j, k) for the brick and cell tests and hands it back to
// the fetches, which may keep what else they need in it (the CPU its array offset and weights).
template <class S>
concept RaySampler = requires(const S& s, const typename S::Cell& c, const Vec3f& p, int64_t index, Vec3f& g, float& m,
                              float& x, uint32_t label) {
  { s.locate(p) } -> std::same_as<typename S::Cell>;
  { c.i } -> std::convertible_to<int>;
  { c.j } -> std::convertible_to<int>;
  { c.k } -> std::convertible_to<int>;
  { s.value(c) } -> std::same_as<float>;                   // the interpolated value at the located position
  { s.gradient(c, p, g, m) } -> std::same_as<void>;        // gradient (per mm, grid frame) and |g| at p in c
  { s.lh(c, m, x) } -> std::same_as<void>;                 // interpolated F_L, F_H
  { s.lookup1D(m) } -> std::same_as<Color4>;               // the 1D table, linear filtering
  { s.lookup2DLinear(m, x) } -> std::same_as<Color4>;      // the 2D table, bilinear
  { s.lookup2DNearest(m, x) } -> std::same_as<Color4>;     // the 2D table, nearest (the LH table)
  { s.brickDistance(index) } -> std::convertible_to<int>;  // Chebyshev distance map of the bricks
  { s.brickValueMax(index) } -> std::same_as<float>;       // per brick maximum value (MIP)
  { s.cellMaskWord(index) } -> std::same_as<uint32_t>;     // word `index` of the cell masks
  // The label of the voxel nearest to the located position, by the nearest-voxel rule below.
  { s.label(c) } -> std::same_as<uint32_t>;
  { s.labelStyle(label) } -> std::same_as<Color4>;  // its style texel (lookupLabelStyle: neutral beyond the table)
};
// The nearest-voxel rule (labels are discrete, so they are not interpolated), the same in C++
// and GLSL: with the position x clamped into the volume box, c its cell's lower corner
// (min(floor(x), n - 2)) and x - c the position in the cell, the nearest voxel is c + 1 on each
// axis where x - c >= 0.5 (a tie goes up), else c. x - c is exact for floats c <= x <= c + 1, so
// the rule never misrounds, where floor(x + 0.5) would (nextafter(0.5f, 0) + 0.5f rounds to 1).
// GLSL: ivec3 c = min(ivec3(x), n - 2); v = c + ivec3(greaterThanEqual(x - vec3(c), vec3(0.5)));
// then texelFetch(labels, v, 0) (not texture(), whose nearest filter rounds its own way).

struct KernelRay {
  Vec3f origin, dir;  // index space; p(t) = origin + t dir with t in mm
  Vec3f invDir;       // 1 / dir per component (infinite where dir is 0; only read where it is not)
  float tNear = 0, tFar = 0;
  ShadingFrame shade;  // grid frame
};

// Work counters of one ray.
struct RayStats {
  int64_t samples = 0;     // samples classified (TF lookups)
  int64_t skipped = 0;     // lattice samples passed over by empty-space skipping (empty bricks and cells)
  int64_t leaps = 0;       // empty-space leaps (each passes at least one empty brick)
  int64_t terminated = 0;  // 1 when early ray termination stopped the ray
};

// Premultiplied colour and opacity accumulated along a ray (not yet over the background).
struct RayColor {
  float r = 0, g = 0, b = 0, a = 0;
};

// --- geometry ------------------------------------------------------------------------------------

// The ray's parameter interval [t0, t1] inside the axis-aligned box [lo, hi], t0 >= tMin; false when
// the ray misses it. Slab method; a ray parallel to a slab misses unless its origin lies inside it.
inline bool intersectBox(const Vec3f& o, const Vec3f& d, const Vec3f& invD, const Vec3f& lo, const Vec3f& hi,
                         float tMin, float& t0, float& t1) {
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

// True when pixel (px, py) lies in the frame's rectangle of pixels that can meet what may contribute.
inline bool pixelMayContribute(const FrameParams& f, int px, int py) {
  return px >= f.rectX0 && px < f.rectX1 && py >= f.rectY0 && py < f.rectY1;
}

// The ray through pixel (px, py) in index space, clipped to the volume box (thesis 4.5.2: entry
// and exit points). False when the pixel lies outside the frame's rectangle or its ray misses the
// box; such a pixel shows the background.
inline bool setupRay(const FrameParams& f, int px, int py, KernelRay& ray) {
  if (!pixelMayContribute(f, px, py)) return false;
  Vec3f ow, dw;
  primaryRay(f.camera, px, py, ow, dw);
  ray.origin = f.worldToIndex * (ow - f.worldOrigin);
  ray.dir = f.worldToIndex * dw;
  ray.invDir = {1.0f / ray.dir.x, 1.0f / ray.dir.y, 1.0f / ray.dir.z};
  if (!intersectBox(ray.origin, ray.dir, ray.invDir, {0, 0, 0}, f.boxHi, 0.0f, ray.tNear, ray.tFar)) return false;
  const Vec3f toEye = unit(f.worldToGrid * (-dw));
  ray.shade = {f.toLight, toEye, unit(f.toLight + toEye)};
  return true;
}

// The pixel: the ray's premultiplied colour over the frame's background, returned with straight
// alpha, each channel clamped to [0, 1].
inline Color4 overBackground(const FrameParams& f, const RayColor& c) {
  const Color4 bg = f.background;
  const float rem = 1.0f - c.a;
  const float r = c.r + rem * bg.r, g = c.g + rem * bg.g, b = c.b + rem * bg.b, al = c.a + rem * bg.a;
  const float inv = al >= 1.0f ? 1.0f : (al > 0 ? 1.0f / al : 0.0f);
  return {std::clamp(r * inv, 0.0f, 1.0f), std::clamp(g * inv, 0.0f, 1.0f), std::clamp(b * inv, 0.0f, 1.0f),
          std::clamp(al, 0.0f, 1.0f)};
}

// --- classification ------------------------------------------------------------------------------

// The style of a label on a classified sample (docs/rendering.md, "Labels"): its factor on the
// opacity, then its colour in place of the sample's when it overrides (r >= 0). The neutral style
// (factor 1, r < 0) leaves every bit of c as it was.
inline void applyLabelStyle(const Color4& style, Color4& c) {
  c.a *= style.a;
  if (style.r >= 0.0f) c.r = style.r, c.g = style.g, c.b = style.b;
}

// Colour and opacity (uncorrected) of the sample at p (in `cell`, from locate), and the gradient
// when shading needs it.
// Returns false for a fully transparent sample (then c and g are unspecified), so that the caller
// skips shading and compositing. Kind selects the transfer function at compile time. With labels
// on (f.labels) the transfer function's result is then styled by the label of the nearest voxel;
// a hidden label (factor 0) ends the sample before its gradient is fetched, and the factor is
// applied after the gradient weighting, so an LH sample's opacity is (a w) factor in this order.
// Labels = false compiles the label step out, for frames known to have none (f.labels == 0): the
// CPU renderer instantiates both, so that a frame without labels runs the loop it ran before
// labels existed (the GLSL version just tests f.labels, uniform across the frame). Every
// function below passes it on.
template <TfKind Kind, bool Labels = true, RaySampler S>
inline bool classify(const FrameParams& f, const S& s, const Vec3f& p, const typename S::Cell& cell, bool needGradient,
                     Color4& c, Vec3f& g) {
  float magnitude = 0;
  Color4 style;
  // Each kind's table has one filter (linear for 1D and 2D, nearest for LH; the rasterizers set
  // it), known here at compile time.
  if constexpr (Kind == TfKind::Intensity1D) {
    c = s.lookup1D(s.value(cell));
    if (!(c.a > 0.0f)) return false;
    if (Labels && f.labels) {
      style = s.labelStyle(s.label(cell));
      if (!(style.a > 0.0f)) return false;
    }
    if (needGradient) s.gradient(cell, p, g, magnitude);
  } else if constexpr (Kind == TfKind::IntensityGradient2D) {
    s.gradient(cell, p, g, magnitude);
    c = s.lookup2DLinear(s.value(cell), magnitude);
    if (!(c.a > 0.0f)) return false;
    if (Labels && f.labels) {
      style = s.labelStyle(s.label(cell));
      if (!(style.a > 0.0f)) return false;
    }
  } else {
    float low, high;
    s.lh(cell, low, high);
    c = s.lookup2DNearest(low, high);
    if (!(c.a > 0.0f)) return false;
    if (Labels && f.labels) {
      style = s.labelStyle(s.label(cell));
      if (!(style.a > 0.0f)) return false;
    }
    if (needGradient || f.gradientWeightInv > 0.0f) s.gradient(cell, p, g, magnitude);
    // Thesis 4.5.3, figure 4.10: boundaries (high |g|) keep their opacity, interiors fade.
    if (f.gradientWeightInv > 0.0f) c.a *= std::min(1.0f, magnitude * f.gradientWeightInv);
    if (!(c.a > 0.0f)) return false;
  }
  if (Labels && f.labels) {
    applyLabelStyle(style, c);
    if (!(c.a > 0.0f)) return false;  // a small factor on a small opacity may underflow
  }
  return true;
}

// --- empty-space skipping ------------------------------------------------------------------------

struct BrickRef {
  int bx, by, bz;
  int64_t index;
};

template <class Cell>
inline BrickRef brickOf(const FrameParams& f, const Cell& c) {
  const int bx = c.i >> f.brickShift, by = c.j >> f.brickShift, bz = c.k >> f.brickShift;
  return {bx, by, bz, bx + static_cast<int64_t>(f.bricksX) * (by + static_cast<int64_t>(f.bricksY) * bz)};
}

// False when the cell's bit says it cannot contribute (the brick itself may). Bits run local x
// fastest within the brick.
template <RaySampler S>
inline bool cellMayContribute(const FrameParams& f, const S& s, const BrickRef& r, const typename S::Cell& c) {
  if (!f.cellMasks) return true;
  const int m = (1 << f.brickShift) - 1;
  const int bit = (c.i & m) | ((c.j & m) << f.brickShift) | ((c.k & m) << (2 * f.brickShift));
  const uint32_t word = s.cellMaskWord(r.index * f.cellWords + (bit >> LHVIS_CELL_WORD_SHIFT));
  return (word >> (bit & (LHVIS_CELL_WORD_BITS - 1))) & 1u;
}

// The box of cells within Chebyshev distance dist - 1 bricks of brick r, in index space: all empty
// when r.distance == dist (a leap may go to its exit).
inline void brickBox(const FrameParams& f, const BrickRef& r, int dist, Vec3f& lo, Vec3f& hi) {
  const float size = static_cast<float>(1 << f.brickShift);
  lo = {static_cast<float>(r.bx - dist + 1) * size, static_cast<float>(r.by - dist + 1) * size,
        static_cast<float>(r.bz - dist + 1) * size};
  hi = {static_cast<float>(r.bx + dist) * size, static_cast<float>(r.by + dist) * size,
        static_cast<float>(r.bz + dist) * size};
}

// Where the ray leaves / enters the box [lo, hi] going forward (t along dir).
inline float boxExit(const KernelRay& ray, const Vec3f& lo, const Vec3f& hi) {
  float t = std::numeric_limits<float>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (ray.dir[a] > 0.0f)
      t = std::min(t, (hi[a] - ray.origin[a]) * ray.invDir[a]);
    else if (ray.dir[a] < 0.0f)
      t = std::min(t, (lo[a] - ray.origin[a]) * ray.invDir[a]);
  }
  return t;
}
inline float boxEntry(const KernelRay& ray, const Vec3f& lo, const Vec3f& hi) {
  float t = -std::numeric_limits<float>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (ray.dir[a] > 0.0f)
      t = std::max(t, (lo[a] - ray.origin[a]) * ray.invDir[a]);
    else if (ray.dir[a] < 0.0f)
      t = std::max(t, (hi[a] - ray.origin[a]) * ray.invDir[a]);
  }
  return t;
}

// Samples within 1% of a step of a box face are classified rather than skipped (ray_constants.h).
inline constexpr float kLatticeMargin = static_cast<float>(LHVIS_LATTICE_MARGIN);
inline constexpr float kLatticeIndexMax = static_cast<float>(LHVIS_LATTICE_INDEX_MAX);
static_assert(kLatticeMargin == 0.01f && kLatticeIndexMax == 2.0e9f, "the constants convert exactly");

// The first lattice index at or after t (minus the margin), and the last at or before t (plus it).
inline int latticeAfter(float t, float tNear, float invStep) {
  const float k = std::ceil((t - tNear) * invStep - kLatticeMargin);
  return k > kLatticeIndexMax ? LHVIS_LATTICE_INDEX_MAX : static_cast<int>(std::max(k, -1.0f));
}
inline int latticeBefore(float t, float tNear, float invStep) {
  const float k = std::floor((t - tNear) * invStep + kLatticeMargin);
  return k < -1.0f ? -1 : static_cast<int>(std::min(k, kLatticeIndexMax));
}

// The lattice range [k0, k1) of the samples inside the box of bricks that may contribute.
inline void clipToOccupied(const FrameParams& f, const KernelRay& ray, int count, int& k0, int& k1) {
  float t0, t1;
  if (f.occupiedLo.x > f.occupiedHi.x ||
      !intersectBox(ray.origin, ray.dir, ray.invDir, f.occupiedLo, f.occupiedHi, ray.tNear, t0, t1)) {
    k0 = k1 = 0;
    return;
  }
  k0 = std::clamp(latticeAfter(t0, ray.tNear, f.invStep), 0, count);
  k1 = std::clamp(latticeBefore(t1, ray.tNear, f.invStep) + 1, k0, count);
}

// --- compositing ---------------------------------------------------------------------------------

// Shaded colour and step-corrected opacity of a classified sample.
inline void finishSample(const FrameParams& f, const KernelRay& ray, float exponent, Color4& c, const Vec3f& g) {
  c.a = correctOpacity(c.a, exponent);
  if (f.shading) {
    const Vec3f rgb = shadeBlinnPhong({c.r, c.g, c.b}, g, ray.shade, f.material, f.minGradient2);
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

inline void beginFrontToBack(const FrameParams& f, const KernelRay& ray, FrontToBackRay& r) {
  r.ray = ray;
  const float len = ray.tFar - ray.tNear;
  r.count = sampleCount(len, f.invStep);
  r.lastExponent = f.stepRatio * (len * f.invStep - static_cast<float>(r.count - 1));
  r.k = 0;
  r.kEnd = r.count;
  r.acc = {};
  r.stats = {};
  r.clipped = 0;
  if (f.emptySpaceSkipping) {
    clipToOccupied(f, ray, r.count, r.k, r.kEnd);
    r.clipped = r.count - (r.kEnd - r.k);
    r.stats.skipped = r.clipped;
  }
  r.kStart = r.k;
}

template <TfKind Kind, bool Labels = true, RaySampler S>
inline bool stepFrontToBack(const FrameParams& f, const S& s, FrontToBackRay& r) {
  if (r.k >= r.kEnd) return false;
  const KernelRay& ray = r.ray;
  const Vec3f p = ray.origin + ray.dir * (ray.tNear + static_cast<float>(r.k) * f.step);
  const typename S::Cell cell = s.locate(p);
  if (f.emptySpaceSkipping) {
    const BrickRef br = brickOf(f, cell);
    const int dist = s.brickDistance(br.index);
    if (dist > 0) {
      Vec3f lo, hi;
      brickBox(f, br, dist, lo, hi);
      const int next = std::clamp(latticeAfter(boxExit(ray, lo, hi), ray.tNear, f.invStep), r.k + 1, r.kEnd);
      r.stats.skipped += next - r.k;
      ++r.stats.leaps;
      r.k = next;
      return r.k < r.kEnd;
    }
    if (!cellMayContribute(f, s, br, cell)) {
      ++r.stats.skipped;
      ++r.k;
      return r.k < r.kEnd;
    }
  }
  Color4 c;
  Vec3f g;
  if (classify<Kind, Labels>(f, s, p, cell, f.shading, c, g)) {
    finishSample(f, ray, r.k == r.count - 1 ? r.lastExponent : f.stepRatio, c, g);
    const float w = (1.0f - r.acc.a) * c.a;
    r.acc.r += w * c.r, r.acc.g += w * c.g, r.acc.b += w * c.b, r.acc.a += w;
    if (f.earlyTermination && r.acc.a >= f.terminationOpacity) {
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

template <TfKind Kind, bool Labels = true, RaySampler S>
inline RayColor marchFrontToBack(const FrameParams& f, const S& s, const KernelRay& ray, RayStats& st) {
  FrontToBackRay r;
  beginFrontToBack(f, ray, r);
  while (stepFrontToBack<Kind, Labels>(f, s, r)) {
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
template <TfKind Kind, bool Labels = true, RaySampler S>
inline RayColor marchBackToFront(const FrameParams& f, const S& s, const KernelRay& ray, RayStats& st) {
  const float len = ray.tFar - ray.tNear;
  const int count = sampleCount(len, f.invStep);
  const float lastExponent = f.stepRatio * (len * f.invStep - static_cast<float>(count - 1));
  int kBegin = 0, kEnd = count;
  if (f.emptySpaceSkipping) {
    clipToOccupied(f, ray, count, kBegin, kEnd);
    st.skipped += count - (kEnd - kBegin);
  }
  RayColor acc;
  int k = kEnd - 1;
  while (k >= kBegin) {
    const Vec3f p = ray.origin + ray.dir * (ray.tNear + static_cast<float>(k) * f.step);
    const typename S::Cell cell = s.locate(p);
    if (f.emptySpaceSkipping) {
      const BrickRef r = brickOf(f, cell);
      const int dist = s.brickDistance(r.index);
      if (dist > 0) {
        Vec3f lo, hi;
        brickBox(f, r, dist, lo, hi);
        const int next = std::clamp(latticeBefore(boxEntry(ray, lo, hi), ray.tNear, f.invStep), kBegin - 1, k - 1);
        st.skipped += k - next;
        ++st.leaps;
        k = next;
        continue;
      }
      if (!cellMayContribute(f, s, r, cell)) {
        ++st.skipped;
        --k;
        continue;
      }
    }
    ++st.samples;
    Color4 c;
    Vec3f g;
    if (classify<Kind, Labels>(f, s, p, cell, f.shading, c, g)) {
      finishSample(f, ray, k == count - 1 ? lastExponent : f.stepRatio, c, g);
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
template <TfKind Kind, bool Labels = true, RaySampler S>
inline RayColor marchMaximum(const FrameParams& f, const S& s, const KernelRay& ray, RayStats& st) {
  const float len = ray.tFar - ray.tNear;
  const int count = sampleCount(len, f.invStep);
  RayColor out;
  if (count == 0) return out;
  float best = -std::numeric_limits<float>::infinity(), bestT = ray.tNear;
  int k = 0;
  while (k <= count) {  // k == count stands for the exit point
    const float t = k < count ? ray.tNear + static_cast<float>(k) * f.step : ray.tFar;
    const Vec3f p = ray.origin + ray.dir * t;
    const typename S::Cell cell = s.locate(p);
    if (f.emptySpaceSkipping && k < count) {
      const BrickRef r = brickOf(f, cell);
      if (s.brickValueMax(r.index) <= best) {
        Vec3f lo, hi;
        brickBox(f, r, 1, lo, hi);
        const int next = std::clamp(latticeAfter(boxExit(ray, lo, hi), ray.tNear, f.invStep), k + 1, count);
        st.skipped += next - k;
        ++st.leaps;
        k = next;
        continue;
      }
    }
    ++st.samples;
    const float value = s.value(cell);
    if (value > best) best = value, bestT = t;
    ++k;
  }
  Color4 c;
  Vec3f g;
  const Vec3f pBest = ray.origin + ray.dir * bestT;
  if (!classify<Kind, Labels>(f, s, pBest, s.locate(pBest), false, c, g)) return out;
  out.r = c.a * c.r, out.g = c.a * c.g, out.b = c.a * c.b, out.a = c.a;
  return out;
}

// One ray with the frame's compositing mode.
template <TfKind Kind, bool Labels = true, RaySampler S>
inline RayColor marchRay(const FrameParams& f, const S& s, const KernelRay& ray, RayStats& st) {
  switch (f.mode) {
    case LHVIS_MODE_BACK_TO_FRONT:
      return marchBackToFront<Kind, Labels>(f, s, ray, st);
    case LHVIS_MODE_MAXIMUM_INTENSITY:
      return marchMaximum<Kind, Labels>(f, s, ray, st);
    default:
      return marchFrontToBack<Kind, Labels>(f, s, ray, st);
  }
}

}  // namespace lhvis
