#include "analysis/lh.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <type_traits>
#include <cstring>

#include "core/memory.hpp"
#include "core/parallel.hpp"

#if defined(__AVX2__)
#include <immintrin.h>
#endif

namespace lhvis {

namespace {

// Four floats in one SIMD register (GCC/Clang vector extension; plain SSE on x86, NEON on ARM).
typedef float V4 __attribute__((vector_size(16)));
typedef int32_t V4i __attribute__((vector_size(16)));

inline V4 lerp(V4 a, V4 b, float t) { return a + (b - a) * t; }
inline float lerp(float a, float b, float t) { return a + (b - a) * t; }
inline V4 load(const GradientSample* p) {
  V4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline float dot3(const V4& a, const V4& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline float magnitudeOf(const V4& g) { return std::sqrt(dot3(g, g)); }

#if defined(__AVX2__)
// W floats / ints in one AVX register: W paths side by side (traceBoxSimd). AVX2: 8 lanes;
// AVX-512: 16.
template <int W>
struct Lanes;
template <>
struct Lanes<8> {
  typedef float F __attribute__((vector_size(32)));
  typedef int32_t I __attribute__((vector_size(32)));
  static F gather(const float* base, I idx) { return (F)_mm256_i32gather_ps(base, (__m256i)idx, 4); }
  // 32-bit words at byte offsets.
  static I gatherBytes(const void* base, I offset) {
    return (I)_mm256_i32gather_epi32(static_cast<const int*>(base), (__m256i)offset, 1);
  }
  static unsigned mask(I m) { return static_cast<unsigned>(_mm256_movemask_ps((__m256)m)); }
  static F sqrt(F x) { return (F)_mm256_sqrt_ps((__m256)x); }
};
#if defined(__AVX512F__)
template <>
struct Lanes<16> {
  typedef float F __attribute__((vector_size(64)));
  typedef int32_t I __attribute__((vector_size(64)));
  static F gather(const float* base, I idx) {
    // The masked form: GCC 12's unmasked one reads an uninitialized register (-Wuninitialized).
    return (F)_mm512_mask_i32gather_ps(_mm512_setzero_ps(), 0xffff, (__m512i)idx, base, 4);
  }
  static I gatherBytes(const void* base, I offset) {
    return (I)_mm512_mask_i32gather_epi32(_mm512_setzero_si512(), 0xffff, (__m512i)offset, base, 1);
  }
  static unsigned mask(I m) { return _mm512_cmplt_epi32_mask((__m512i)m, _mm512_setzero_si512()); }
  static F sqrt(F x) { return (F)_mm512_mask_sqrt_ps((__m512)x, 0xffff, (__m512)x); }
};
#endif
template <class V, class E>
inline V splatOf(E v) {
  V r;
  for (int l = 0; l < static_cast<int>(sizeof(V) / sizeof(E)); ++l) r[l] = v;
  return r;
}
#endif

}  // namespace

#if defined(__AVX512F__)
constexpr int kMaxLanes = 16;
#elif defined(__AVX2__)
constexpr int kMaxLanes = 8;
#else
constexpr int kMaxLanes = 0;
#endif
// The widest the build has: on bonsai (Sapphire Rapids) 16 lanes trace in 0.29 s, 8 in 0.33 s.
std::atomic<int> gVectorLanes{kMaxLanes};

// What every path needs, prepared once per volume. The tracer reads the gradient field and the
// volume in place (no packed copy: on this class of machine fresh memory costs about 1 ms per MB
// in page clearing, more than the copy would save).
struct LhTracer::Impl {
  const GradientSample* gradient = nullptr;
  const void* values = nullptr;
  VoxelType type = VoxelType::UInt8;
  int64_t nx = 0, ny = 0, nz = 0, sy = 0, sz = 0;  // the whole grid's sides; the arrays' strides
  // LhWindow: the arrays hold rows [wy0, wy0 + wny) of slices [wz0, wz0 + wnz); memory index =
  // x + y sy + z sz - memOffset for whole-grid (x, y, z). Without a window wy0 = wz0 = 0.
  int64_t wy0 = 0, wz0 = 0, wny = 0, wnz = 0, memOffset = 0, memCount = 0;
  int64_t ox = 0, oy = 0, oz = 0;  // offsets to the upper corner of a cell (0 on axes of size 1)
  V4 maxP{};                       // largest position on each axis (lane 3: 0)
  V4i maxCell{};                   // largest lower cell corner on each axis
  V4 stepScale{};                  // step length in mm / spacing per axis (lane 3: 0)
  LhThresholds th;
  Integrator integrator = Integrator::Heun;
  bool riseCriterion = true;
  float relative = 0;      // LhOptions::relativeGradientThreshold
  float tailRelative = 0;  // LhOptions::tailRelativeThreshold, where the tails are on
  std::vector<ThinLayer> layers;  // LhOptions::thinLayers, resolved (applyThinLayers)
  Dims dims;

  // The |g| below which a voxel is homogeneous: the tails' threshold where they are on.
  float homogeneousBelow() const { return th.tail > 0 ? th.tail : th.gradient; }
  // Whether a path can end in a faint tail (NaN), so that finishBox has to run.
  bool faintCuts() const { return relative > 0 || tailRelative > 0; }
  // The |g| beyond which a path's seed is in a faint tail (relativeGradientThreshold, and
  // tailRelativeThreshold for a tail voxel: |g| below gradientThreshold); infinity when off.
  float faintLimit(float seedMagnitude) const {
    float limit = relative > 0 ? seedMagnitude / relative : std::numeric_limits<float>::infinity();
    if (tailRelative > 0 && seedMagnitude < th.gradient) limit = std::min(limit, seedMagnitude / tailRelative);
    return limit;
  }

  bool inside(const V4& p) const {
    const V4i ok = (p >= V4{}) & (p <= maxP);
    return ok[0] & ok[1] & ok[2];
  }

  // NaN goes to 0 (a NaN position, from a field with overflowing values, must not index memory).
  V4 clampInside(V4 p) const {
    p = p >= V4{} ? p : V4{};
    return p <= maxP ? p : maxP;
  }

  // A step that would leave the grid is clamped onto its faces, so that voxels on a face whose
  // gradient points slightly outward (noise) still glide along the face; it counts as leaving the
  // volume when less than half of the step remains.
  bool slideAlongFace(const V4& p, V4& next) const {
    const V4 c = clampInside(next);
    const V4 full = next - p, kept = c - p;
    if (dot3(kept, kept) < 0.25f * dot3(full, full)) return false;
    next = c;
    return true;
  }

  // Trilinear interpolation at p (inside the grid) of the gradient (lanes 0-2) and, when kValue,
  // of the density (lane 3, with the same cell weights).
  template <class T, bool kValue>
  V4 sample(const V4& p) const {
    V4i c = __builtin_convertvector(p, V4i);  // p >= 0: truncation is floor
    c = c < maxCell ? c : maxCell;
    const V4 f = p - __builtin_convertvector(c, V4);
    const int64_t base = c[0] + c[1] * sy + c[2] * sz - memOffset;
    const GradientSample* q = gradient + base;
    const float fx = f[0], fy = f[1], fz = f[2];
    const V4 c00 = lerp(load(q), load(q + ox), fx);
    const V4 c10 = lerp(load(q + oy), load(q + oy + ox), fx);
    const V4 c01 = lerp(load(q + oz), load(q + oz + ox), fx);
    const V4 c11 = lerp(load(q + oz + oy), load(q + oz + oy + ox), fx);
    V4 r = lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz);
    if constexpr (kValue) {
      const T* v = static_cast<const T*>(values) + base;
      auto at = [v](int64_t o) { return static_cast<float>(v[o]); };
      const float d00 = lerp(at(0), at(ox), fx), d10 = lerp(at(oy), at(oy + ox), fx);
      const float d01 = lerp(at(oz), at(oz + ox), fx), d11 = lerp(at(oz + oy), at(oz + oy + ox), fx);
      r[3] = lerp(lerp(d00, d10, fy), lerp(d01, d11, fy), fz);
    }
    return r;
  }

  // The seed: the voxel's own gradient and density, no interpolation.
  template <class T>
  V4 atVoxel(int64_t idx) const {
    V4 r = load(gradient + idx);
    r[3] = static_cast<float>(static_cast<const T*>(values)[idx]);
    return r;
  }

  // The step along the normalized gradient in grid units (thesis 4.2.1: "It is important to
  // normalize the gradient"); false where the gradient vanishes. Lane 3 of the result is 0.
  bool direction(const V4& g, float mag, float sign, V4& d) const {
    if (!(mag > 0.0f)) return false;
    d = g * (sign / mag) * stepScale;
    return true;
  }

  // The whole-grid position of the voxel at memory index idx.
  V4 seedOf(int64_t idx) const {
    return V4{static_cast<float>(idx % nx), static_cast<float>((idx / nx) % wny + wy0), static_cast<float>(idx / sz + wz0),
              0.0f};
  }

  // The state of one path between steps (paths advance in lockstep batches; see traceRange).
  struct Path {
    V4 p;    // position (lane 3: 0)
    V4 cur;  // (g, f) at p
    float mag, fPrev, gmMax, gmMin, fAtMin, sign, faint;
    int steps;
    bool falling;
  };

  Path start(const V4& seed, const V4& c, float sign) const {
    Path s;
    s.p = seed;
    s.cur = c;
    s.mag = magnitudeOf(c);
    s.fPrev = c[3];
    s.gmMax = s.gmMin = s.mag;
    s.fAtMin = c[3];
    s.sign = sign;
    s.faint = faintLimit(s.mag);
    s.steps = 0;
    s.falling = false;
    return s;
  }

  // One integration step. Returns false when the path stops, with its LH value in result.
  template <class T, Integrator kIntegrator>
  bool step(Path& s, float& result, StopReason& reason, std::vector<LhPathPoint>* record) const {
    if (s.steps >= th.maxSteps) {
      reason = StopReason::MaxLength;
      result = s.fPrev;
      return false;
    }
    ++s.steps;
    V4 k1;
    if (!direction(s.cur, s.mag, s.sign, k1)) {
      reason = StopReason::NotMonotonic;  // a flat point: the density cannot change along the path
      result = s.fPrev;
      return false;
    }
    V4 next;
    if constexpr (kIntegrator == Integrator::Euler) {
      next = s.p + k1;  // Eq. 4.10
    } else {
      // Heun (Eq. 4.12): k2 at y + h k1, weights 1/2, 1/2. Ralston (Eq. 4.11): k2 at y + 2/3 h k1, 1/4, 3/4.
      constexpr bool kHeun = kIntegrator == Integrator::Heun;
      constexpr float c = kHeun ? 1.0f : 2.0f / 3.0f, w1 = kHeun ? 0.5f : 0.25f, w2 = 1.0f - w1;
      const V4 gm = sample<T, false>(clampInside(s.p + c * k1));
      V4 k2;
      if (!direction(gm, magnitudeOf(gm), s.sign, k2)) k2 = k1;
      next = s.p + w1 * k1 + w2 * k2;
    }
    if (!inside(next) && !slideAlongFace(s.p, next)) {
      reason = StopReason::LeftVolume;
      result = s.fPrev;
      return false;
    }
    const V4 v = sample<T, true>(next);
    const float fNext = v[3];
    // First criterion (checked first, thesis 4.2.2): strictly increasing (H) or decreasing (L).
    if (!(s.sign * (fNext - s.fPrev) > th.monotonic)) {
      reason = StopReason::NotMonotonic;
      result = s.fPrev;
      return false;
    }
    const float mag = magnitudeOf(v);
    if (record) record->push_back({Vec3d{next[0], next[1], next[2]}, fNext, mag});
    // The seed lies in the faint tail of this boundary (relativeGradientThreshold): NaN marks it,
    // and its voxel becomes homogeneous (finishBox).
    if (mag > s.faint) {
      reason = StopReason::FaintTail;
      result = std::numeric_limits<float>::quiet_NaN();
      return false;
    }
    // Second criterion (thesis 4.2.2, figure 4.4): the flag is set once the |g| maximum along the
    // path has been passed (|g| dropped more than the noise threshold below it); after that a rise
    // of more than the threshold above the lowest |g| means a saddle or the next boundary is ahead,
    // and the material's value is where |g| was lowest.
    if (riseCriterion) {
      if (!s.falling) {
        if (mag > s.gmMax) s.gmMax = mag;
        if (mag < s.gmMax - th.rise) {
          s.falling = true;
          s.gmMin = mag;
          s.fAtMin = fNext;
        }
      } else if (mag < s.gmMin) {
        s.gmMin = mag;
        s.fAtMin = fNext;
      } else if (mag > s.gmMin + th.rise) {
        reason = StopReason::GradientRises;
        result = s.fAtMin;
        return false;
      }
    }
    s.p = next;
    s.fPrev = fNext;
    s.cur = v;
    s.mag = mag;
    return true;
  }

  // Calls f.template operator()<T, kIntegrator>() for this tracer's voxel type and integrator.
  template <class F>
  void dispatch(F&& f) const {
    dispatchVoxelType(type, [&](auto tag) {
      using T = decltype(tag);
      switch (integrator) {
        case Integrator::Euler: f.template operator()<T, Integrator::Euler>(); return;
        case Integrator::Ralston: f.template operator()<T, Integrator::Ralston>(); return;
        case Integrator::Heun: f.template operator()<T, Integrator::Heun>(); return;
      }
    });
  }

  // Traces one voxel, recording the paths when asked. Homogeneous voxels get L = H = f.
  template <class T, Integrator kIntegrator>
  LhSample traceOne(int64_t idx, StopReason& rl, StopReason& rh, std::vector<LhPathPoint>* lowPath,
                    std::vector<LhPathPoint>* highPath) const {
    const V4 c = atVoxel<T>(idx);
    if (gradient[idx].magnitude < homogeneousBelow()) {
      rl = rh = StopReason::Homogeneous;
      return {c[3], c[3]};
    }
    float result[2] = {0, 0};
    for (int d = 0; d < 2; ++d) {
      Path s = start(seedOf(idx), c, d == 0 ? +1.0f : -1.0f);
      StopReason& reason = d == 0 ? rh : rl;
      while (step<T, kIntegrator>(s, result[d], reason, d == 0 ? highPath : lowPath)) {
      }
    }
    if (std::isnan(result[0]) || std::isnan(result[1])) return {c[3], c[3]};
    return {result[1], result[0]};
  }


  // The paths of the box [x0, x1) x [y0, y1) x [z0, z1) in order: each voxel on a boundary gives
  // two, its H path (sign +1) and then its L path (-1); homogeneous voxels get L = H = f on the
  // way (thesis 4.2: inside a material).
  // Where LH values go: whole-grid voxel (x, y, z) at data[x + y sy + z sz - base].
  struct OutLayout {
    LhSample* data;
    int64_t sy, sz, base;
  };
  template <class T>
  struct SeedQueue {
    const Impl& t;
    int64_t x0, x1, y0, y1, z1;
    OutLayout out;
    int64_t x, y, z;
    int64_t pendingLow = -1;  // a voxel (memory index) whose L path still has to start
    LhSample* pendingOut = nullptr;

    // The next path: its voxel's memory index, its direction and where its value goes. False when
    // none is left.
    bool next(int64_t& idx, float& sign, float*& dst) {
      if (pendingLow >= 0) {
        idx = pendingLow;
        sign = -1.0f;
        dst = &pendingOut->low;
        pendingLow = -1;
        return true;
      }
      while (z < z1) {
        const int64_t i = x + y * t.sy + z * t.sz - t.memOffset;
        LhSample* o = out.data + (x + y * out.sy + z * out.sz - out.base);
        if (++x == x1) {
          x = x0;
          if (++y == y1) {
            y = y0;
            ++z;
          }
        }
        if (t.gradient[i].magnitude < t.homogeneousBelow()) {
          const float f = static_cast<float>(static_cast<const T*>(t.values)[i]);
          *o = {f, f};
          continue;
        }
        idx = i;
        sign = +1.0f;
        dst = &o->high;
        pendingLow = i;
        pendingOut = o;
        return true;
      }
      return false;
    }
  };

#if defined(__AVX2__)
  // ----- W paths in the lanes of AVX registers (traceAll) -----
  // The same arithmetic as step() and sample(), operation for operation (this file is compiled
  // without floating-point contraction, so no a * b + c becomes an FMA in one and not the other):
  // every lane gives bit for bit the value traceOne() gives, which the tests check. Lanes whose
  // path has stopped still compute (their results are discarded) at position 0, so that every
  // gather stays inside the grid.
  // W lanes: 8 (AVX2) or 16 (AVX-512).
  template <class F, class I>
  static F select(I m, F a, F b) { return m ? a : b; }
  template <class F>
  static F lerp8(F a, F b, F t) { return a + (b - a) * t; }
  template <int W>
  struct State {
    typename Lanes<W>::F px, py, pz, gx, gy, gz, mag, fPrev, gmMax, gmMin, fAtMin, sign, faint;
    typename Lanes<W>::I steps, falling;
  };

  template <int W>
  void setLane(State<W>& L, int l, const V4& seed, const V4& c, float sign) const {
    const Path s = start(seed, c, sign);
    L.px[l] = s.p[0], L.py[l] = s.p[1], L.pz[l] = s.p[2];
    L.gx[l] = c[0], L.gy[l] = c[1], L.gz[l] = c[2];
    L.mag[l] = s.mag, L.fPrev[l] = s.fPrev, L.gmMax[l] = s.gmMax, L.gmMin[l] = s.gmMin, L.fAtMin[l] = s.fAtMin;
    L.sign[l] = sign, L.faint[l] = s.faint, L.steps[l] = 0, L.falling[l] = 0;
  }

  template <class F8>
  static F8 clampX(F8 v, F8 hi) {
    const F8 zero = splatOf<F8>(0.0f);
    v = v >= zero ? v : zero;
    return v <= hi ? v : hi;
  }

  // sample() for eight positions inside the grid: the gradient, and the density when kValue.
  // The density at voxel indices idx and idx + ox (a cell's two corners along x) as float, exactly
  // static_cast<float>(voxel). Float voxels are gathered directly. 8- and 16-bit voxels come from
  // one 32-bit word per lane that holds both corners (its start clamped so that no load passes
  // the last voxel: a cell's lower corner is at most the next-to-last voxel where ox = 1), shifted
  // and masked out. 32-bit integers come from the float copy in dens.
  template <int W, class T>
  void densityPair(typename Lanes<W>::I idx, const float* dens, typename Lanes<W>::F& a, typename Lanes<W>::F& b) const {
    using I8 = typename Lanes<W>::I;
    using F8 = typename Lanes<W>::F;
    const auto ox32 = static_cast<int32_t>(ox);
    if constexpr (std::is_same_v<T, float>) {
      a = Lanes<W>::gather(static_cast<const float*>(values), idx);
      b = Lanes<W>::gather(static_cast<const float*>(values), idx + ox32);
    } else if constexpr (sizeof(T) <= 2) {
      constexpr int32_t kPerWord = 4 / sizeof(T), kBits = 8 * sizeof(T);
      const I8 lastStart = splatOf<I8>(static_cast<int32_t>(memCount - kPerWord));
      const I8 start = idx < lastStart ? idx : lastStart;
      const I8 word = Lanes<W>::gatherBytes(values, start * static_cast<int32_t>(sizeof(T)));
      const I8 mask = splatOf<I8>((1 << kBits) - 1);
      I8 va = (word >> ((idx - start) * kBits)) & mask;
      I8 vb = (word >> ((idx + ox32 - start) * kBits)) & mask;
      if constexpr (std::is_signed_v<T>) {
        va = (va << (32 - kBits)) >> (32 - kBits);
        vb = (vb << (32 - kBits)) >> (32 - kBits);
      }
      a = __builtin_convertvector(va, F8);
      b = __builtin_convertvector(vb, F8);
    } else {
      a = Lanes<W>::gather(dens, idx);
      b = Lanes<W>::gather(dens, idx + ox32);
    }
  }

  template <int W, class T, bool kValue>
  void sample8(typename Lanes<W>::F px, typename Lanes<W>::F py, typename Lanes<W>::F pz, const float* dens,
               typename Lanes<W>::F& gx, typename Lanes<W>::F& gy, typename Lanes<W>::F& gz, typename Lanes<W>::F& f) const {
    using F8 = typename Lanes<W>::F;
    using I8 = typename Lanes<W>::I;
    I8 cx = __builtin_convertvector(px, I8), cy = __builtin_convertvector(py, I8), cz = __builtin_convertvector(pz, I8);
    const I8 mx = splatOf<I8>(maxCell[0]), my = splatOf<I8>(maxCell[1]), mz = splatOf<I8>(maxCell[2]);
    cx = cx < mx ? cx : mx;
    cy = cy < my ? cy : my;
    cz = cz < mz ? cz : mz;
    const F8 fx = px - __builtin_convertvector(cx, F8), fy = py - __builtin_convertvector(cy, F8);
    const F8 fz = pz - __builtin_convertvector(cz, F8);
    const I8 base = cx + (cy - static_cast<int32_t>(wy0)) * splatOf<I8>(static_cast<int32_t>(sy)) +
                    (cz - static_cast<int32_t>(wz0)) * splatOf<I8>(static_cast<int32_t>(sz));
    const auto ox32 = static_cast<int32_t>(ox), oy32 = static_cast<int32_t>(oy), oz32 = static_cast<int32_t>(oz);
    const I8 i000 = base, i100 = base + ox32, i010 = base + oy32, i110 = base + (oy32 + ox32);
    const I8 i001 = base + oz32, i101 = base + (oz32 + ox32), i011 = base + (oz32 + oy32), i111 = base + (oz32 + oy32 + ox32);
    const float* g = reinterpret_cast<const float*>(gradient);
    auto channel = [&](const float* b, I8 scale) {
      const F8 c00 = lerp8(Lanes<W>::gather(b, i000 * scale), Lanes<W>::gather(b, i100 * scale), fx);
      const F8 c10 = lerp8(Lanes<W>::gather(b, i010 * scale), Lanes<W>::gather(b, i110 * scale), fx);
      const F8 c01 = lerp8(Lanes<W>::gather(b, i001 * scale), Lanes<W>::gather(b, i101 * scale), fx);
      const F8 c11 = lerp8(Lanes<W>::gather(b, i011 * scale), Lanes<W>::gather(b, i111 * scale), fx);
      return lerp8(lerp8(c00, c10, fy), lerp8(c01, c11, fy), fz);
    };
    const I8 four = splatOf<I8>(4);
    gx = channel(g, four);
    gy = channel(g + 1, four);
    gz = channel(g + 2, four);
    if constexpr (kValue) {
      F8 a, b;
      densityPair<W, T>(i000, dens, a, b);
      const F8 d00 = lerp8(a, b, fx);
      densityPair<W, T>(i010, dens, a, b);
      const F8 d10 = lerp8(a, b, fx);
      densityPair<W, T>(i001, dens, a, b);
      const F8 d01 = lerp8(a, b, fx);
      densityPair<W, T>(i011, dens, a, b);
      const F8 d11 = lerp8(a, b, fx);
      f = lerp8(lerp8(d00, d10, fy), lerp8(d01, d11, fy), fz);
    }
  }

  // step() for eight paths. Returns the lanes whose path stopped, with their values in result.
  template <int W, class T, Integrator kIntegrator>
  typename Lanes<W>::I step8(State<W>& L, const float* dens, typename Lanes<W>::F& result) const {
    using F8 = typename Lanes<W>::F;
    using I8 = typename Lanes<W>::I;
    const F8 zero = splatOf<F8>(0.0f);
    const F8 maxX = splatOf<F8>(maxP[0]), maxY = splatOf<F8>(maxP[1]), maxZ = splatOf<F8>(maxP[2]);
    const F8 ssx = splatOf<F8>(stepScale[0]), ssy = splatOf<F8>(stepScale[1]), ssz = splatOf<F8>(stepScale[2]);
    I8 stopped = L.steps >= splatOf<I8>(th.maxSteps);
    L.steps += 1;
    stopped |= ~(L.mag > zero);  // a flat point
    // Where stopped lanes sample (their results are discarded): the arrays' first voxel, so that
    // every gather stays inside them (a window's first row and slice are not the grid's 0).
    const F8 restY = splatOf<F8>(static_cast<float>(wy0)), restZ = splatOf<F8>(static_cast<float>(wz0));
    I8 live = ~stopped;
    const F8 t1 = L.sign / L.mag;
    const F8 k1x = L.gx * t1 * ssx, k1y = L.gy * t1 * ssy, k1z = L.gz * t1 * ssz;
    F8 ex, ey, ez;
    if constexpr (kIntegrator == Integrator::Euler) {
      ex = L.px + k1x, ey = L.py + k1y, ez = L.pz + k1z;  // Eq. 4.10
    } else {
      constexpr bool kHeun = kIntegrator == Integrator::Heun;
      constexpr float c = kHeun ? 1.0f : 2.0f / 3.0f, w1 = kHeun ? 0.5f : 0.25f, w2 = 1.0f - w1;
      const F8 qx = select(live, clampX(L.px + c * k1x, maxX), zero);
      const F8 qy = select(live, clampX(L.py + c * k1y, maxY), restY);
      const F8 qz = select(live, clampX(L.pz + c * k1z, maxZ), restZ);
      F8 mx, my, mz, unused;
      sample8<W, T, false>(qx, qy, qz, dens, mx, my, mz, unused);
      const F8 m2 = Lanes<W>::sqrt(mx * mx + my * my + mz * mz);
      const I8 ok2 = m2 > zero;
      const F8 t2 = L.sign / m2;
      const F8 k2x = select(ok2, mx * t2 * ssx, k1x), k2y = select(ok2, my * t2 * ssy, k1y), k2z = select(ok2, mz * t2 * ssz, k1z);
      ex = L.px + w1 * k1x + w2 * k2x;
      ey = L.py + w1 * k1y + w2 * k2y;
      ez = L.pz + w1 * k1z + w2 * k2z;
    }
    const I8 in = (ex >= zero) & (ex <= maxX) & (ey >= zero) & (ey <= maxY) & (ez >= zero) & (ez <= maxZ);
    {
      // slideAlongFace
      const F8 cx = clampX(ex, maxX), cy = clampX(ey, maxY), cz = clampX(ez, maxZ);
      const F8 fx = ex - L.px, fy = ey - L.py, fz = ez - L.pz;
      const F8 kx = cx - L.px, ky = cy - L.py, kz = cz - L.pz;
      const I8 leaves = ~in & ((kx * kx + ky * ky + kz * kz) < 0.25f * (fx * fx + fy * fy + fz * fz));
      stopped |= live & leaves;
      live &= ~leaves;
      ex = select(in, ex, cx), ey = select(in, ey, cy), ez = select(in, ez, cz);
    }
    ex = select(live, ex, zero), ey = select(live, ey, restY), ez = select(live, ez, restZ);
    F8 vx, vy, vz, fNext;
    sample8<W, T, true>(ex, ey, ez, dens, vx, vy, vz, fNext);
    // First criterion.
    const I8 monotonic = L.sign * (fNext - L.fPrev) > splatOf<F8>(th.monotonic);
    stopped |= live & ~monotonic;
    live &= monotonic;
    const F8 mag = Lanes<W>::sqrt(vx * vx + vy * vy + vz * vz);
    result = L.fPrev;
    // A faint tail, as in step().
    const I8 faint = live & (mag > L.faint);
    result = select(faint, splatOf<F8>(std::numeric_limits<float>::quiet_NaN()), result);
    stopped |= faint;
    live &= ~faint;
    if (riseCriterion) {
      // Second criterion, as in step().
      const F8 rise = splatOf<F8>(th.rise);
      const I8 notFalling = ~L.falling;
      const F8 gmMax = select(notFalling & (mag > L.gmMax), mag, L.gmMax);
      const I8 becomes = notFalling & (mag < gmMax - rise);
      const I8 lower = L.falling & (mag < L.gmMin);
      const I8 rises = live & L.falling & ~lower & (mag > L.gmMin + rise);
      result = select(rises, L.fAtMin, result);
      stopped |= rises;
      const I8 newMin = becomes | lower;
      L.gmMax = gmMax;
      L.gmMin = select(newMin, mag, L.gmMin);
      L.fAtMin = select(newMin, fNext, L.fAtMin);
      L.falling |= becomes;
    }
    L.px = ex, L.py = ey, L.pz = ez;
    L.fPrev = fNext;
    L.gx = vx, L.gy = vy, L.gz = vz;
    // A stopped lane stays stopped (|g| 0: flat) until its caller refills it: an idle lane would
    // otherwise start a path of its own from where it rests and wander out of a window.
    L.mag = select(stopped, zero, mag);
    return stopped;
  }

  // traceBox() with W paths in the lanes of one register instead of eight interleaved ones.
  // Flattened: every helper above inlines into the loop (GCC left the per-channel lambda and the
  // sampling out of line, passing the vectors through memory).
  template <int W, class T, Integrator kIntegrator>
  [[gnu::flatten]] void traceBoxSimd(int64_t x0, int64_t x1, int64_t y0, int64_t y1, int64_t z0, int64_t z1, OutLayout out,
                    const float* dens) const {
    State<W> L{};
    float* dst[W] = {};
    unsigned active = 0;
    const V4 rest{0.0f, static_cast<float>(wy0), static_cast<float>(wz0), 0.0f};  // where idle lanes sample
    SeedQueue<T> queue{*this, x0, x1, y0, y1, z1, out, x0, y0, z0};
    auto refill = [&](int l) {
      int64_t idx;
      float sign;
      if (!queue.next(idx, sign, dst[l])) return false;
      setLane(L, l, seedOf(idx), atVoxel<T>(idx), sign);
      return true;
    };
    for (int l = 0; l < W; ++l) {
      if (refill(l)) active |= 1u << l;
      else setLane(L, l, rest, V4{}, 1.0f);
    }
    while (active) {
      typename Lanes<W>::F result;
      unsigned done = Lanes<W>::mask(step8<W, T, kIntegrator>(L, dens, result)) & active;
      while (done) {
        const int l = __builtin_ctz(done);
        done &= done - 1;
        *dst[l] = result[l];
        if (!refill(l)) {
          active &= ~(1u << l);
          setLane(L, l, rest, V4{}, 1.0f);
        }
      }
    }
  }
#endif

  // What a box's LH values need after tracing: a voxel one of whose paths ended in a faint tail
  // (NaN) becomes homogeneous, L = H = f; then the thin layers (LhOptions::thinLayers) apply.
  bool finishesBoxes() const { return faintCuts() || !layers.empty(); }
  template <class T>
  void finishBox(int64_t x0, int64_t x1, int64_t y0, int64_t y1, int64_t z0, int64_t z1, OutLayout out) const {
    for (int64_t z = z0; z < z1; ++z)
      for (int64_t y = y0; y < y1; ++y)
        for (int64_t x = x0; x < x1; ++x) {
          LhSample& o = out.data[x + y * out.sy + z * out.sz - out.base];
          const float f = static_cast<float>(static_cast<const T*>(values)[x + y * sy + z * sz - memOffset]);
          if (std::isnan(o.low) || std::isnan(o.high)) o = {f, f};
          if (!layers.empty()) o = applyThinLayers(o, f, layers);
        }
  }

  // Traces the voxels of the box [x0, x1) x [y0, y1) x [z0, z1), writing LH values to out. Each
  // path is one long chain of dependent operations (sample, normalize, step), so kBatch independent
  // paths advance in lockstep and out-of-order execution overlaps them; a box (tile) keeps the
  // field its paths touch in the L2 cache. Every path's arithmetic is the same as when traced alone
  // (traceOne): the result depends neither on the batching nor on the tiling.
  // The voxels [0, nx) x [y0, y1) x [z0, z1) in tiles, in parallel.
  void traceTiles(int64_t y0, int64_t y1, int64_t z0, int64_t z1, OutLayout out, const TaskContext& ctx) const;

  template <class T, Integrator kIntegrator>
  void traceBox(int64_t x0, int64_t x1, int64_t y0, int64_t y1, int64_t z0, int64_t z1, OutLayout out) const {
    constexpr int kBatch = 8;
    Path slot[kBatch];
    float* dst[kBatch];
    bool active[kBatch] = {};
    SeedQueue<T> queue{*this, x0, x1, y0, y1, z1, out, x0, y0, z0};
    int live = 0;
    auto refill = [&](int s) {
      int64_t idx;
      float sign;
      if (!queue.next(idx, sign, dst[s])) return false;
      slot[s] = start(seedOf(idx), atVoxel<T>(idx), sign);
      return true;
    };
    for (int s = 0; s < kBatch; ++s) {
      active[s] = refill(s);
      live += active[s];
    }
    while (live > 0) {
      for (int s = 0; s < kBatch; ++s) {
        if (!active[s]) continue;
        float result;
        StopReason reason;
        if (!step<T, kIntegrator>(slot[s], result, reason, nullptr)) {
          *dst[s] = result;
          if (!refill(s)) {
            active[s] = false;
            --live;
          }
        }
      }
    }
  }
};

LhTracer::LhTracer(const Volume& v, const GradientField& g, const LhOptions& o, const TaskContext& ctx)
    : LhTracer(v, g, o, LhWindow{v.dims(), 0, 0}, ctx) {}

LhTracer::LhTracer(const Volume& v, const GradientField& g, const LhOptions& o, const LhWindow& w, const TaskContext&)
    : impl_(std::make_unique<Impl>()) {
  validate(o);
  LHVIS_ASSERT(g.dims == v.dims() && g.samples.size() == static_cast<std::size_t>(v.voxelCount()),
               "gradient {}x{}x{} vs volume", g.dims.x, g.dims.y, g.dims.z);
  const Dims& a = v.dims();  // the arrays
  const Dims& d = w.whole;   // the grid
  LHVIS_ASSERT(a.x == d.x && w.y0 >= 0 && w.z0 >= 0 && w.y0 + a.y <= d.y && w.z0 + a.z <= d.z,
               "window {}x{}x{} at y {} z {} of {}x{}x{}", a.x, a.y, a.z, w.y0, w.z0, d.x, d.y, d.z);
  Impl& t = *impl_;
  t.gradient = g.samples.data();
  t.values = v.bytes();
  t.type = v.type();
  t.dims = d;
  t.nx = d.x;
  t.ny = d.y;
  t.nz = d.z;
  t.wy0 = w.y0;
  t.wz0 = w.z0;
  t.wny = a.y;
  t.wnz = a.z;
  t.sy = a.x;
  t.sz = a.x * a.y;
  t.memOffset = w.y0 * t.sy + w.z0 * t.sz;
  t.memCount = a.count();
  // Cell offsets by the whole grid's sides: a window of a grid with more than one slice holds the
  // next slice of every cell its paths reach.
  t.ox = d.x > 1 ? 1 : 0;
  t.oy = d.y > 1 ? t.sy : 0;
  t.oz = d.z > 1 ? t.sz : 0;
  t.maxP = V4{static_cast<float>(d.x - 1), static_cast<float>(d.y - 1), static_cast<float>(d.z - 1), 0.0f};
  t.maxCell = V4i{static_cast<int32_t>(std::max<int64_t>(d.x - 2, 0)), static_cast<int32_t>(std::max<int64_t>(d.y - 2, 0)),
                  static_cast<int32_t>(std::max<int64_t>(d.z - 2, 0)), 0};
  LHVIS_ASSERT(a == d || o.thresholdRange > 0 || v.range().width() == 0, "a windowed tracer needs the whole volume's threshold range");
  t.th = lhThresholds(o, v);
  const Vec3d sp = v.geometry().spacing;
  t.stepScale = V4{static_cast<float>(t.th.stepMm / sp.x), static_cast<float>(t.th.stepMm / sp.y),
                   static_cast<float>(t.th.stepMm / sp.z), 0.0f};
  t.integrator = o.integrator;
  t.riseCriterion = o.gradientRiseCriterion;
  t.relative = static_cast<float>(o.relativeGradientThreshold);
  t.tailRelative = t.th.tail > 0 ? static_cast<float>(o.tailRelativeThreshold) : 0.0f;
  // A windowed tracer does not know the whole volume's range: its caller resolves the layers.
  [[maybe_unused]] const bool resolved = std::all_of(o.thinLayers.begin(), o.thinLayers.end(),
                                    [](const ThinLayer& l) { return l.low && l.high; });
  LHVIS_ASSERT(a == d || resolved, "a windowed tracer needs resolved thin layers");
  t.layers = resolveThinLayers(o.thinLayers, v.range().width());
}

LhTracer::~LhTracer() = default;
LhTracer::LhTracer(LhTracer&&) noexcept = default;
LhTracer& LhTracer::operator=(LhTracer&&) noexcept = default;

const LhThresholds& LhTracer::thresholds() const { return impl_->th; }
const Dims& LhTracer::dims() const { return impl_->dims; }

LhTrace LhTracer::trace(int64_t i, int64_t j, int64_t k, bool recordPaths) const {
  const Impl& t = *impl_;
  LHVIS_ASSERT(t.dims.contains(i, j, k), "voxel ({}, {}, {})", i, j, k);
  LHVIS_ASSERT(t.memOffset == 0 && t.memCount == t.dims.count(), "trace() on a windowed tracer");
  const int64_t idx = t.dims.index(i, j, k);
  LhTrace r;
  t.dispatch([&]<class T, Integrator kIntegrator>() {
    r.value = static_cast<float>(static_cast<const T*>(t.values)[idx]);
    if (recordPaths) {
      r.lowPath.push_back({Vec3d{double(i), double(j), double(k)}, r.value, t.gradient[idx].magnitude});
      r.highPath = r.lowPath;
    }
    const LhSample s = t.traceOne<T, kIntegrator>(idx, r.lowReason, r.highReason, recordPaths ? &r.lowPath : nullptr,
                                                  recordPaths ? &r.highPath : nullptr);
    const LhSample corrected = applyThinLayers(s, r.value, t.layers);
    r.low = corrected.low;
    r.high = corrected.high;
  });
  return r;
}

void LhTracer::Impl::traceTiles(int64_t y0, int64_t y1, int64_t z0, int64_t z1, OutLayout out, const TaskContext& ctx) const {
  const Impl& t = *this;
  const int64_t nxAll = t.nx;
  // Tiles of kTile^3 voxels are the unit of work; any split gives the same values.
  constexpr int64_t kTile = 32;
  const int64_t tx = (nxAll + kTile - 1) / kTile, ty = (y1 - y0 + kTile - 1) / kTile, tz = (z1 - z0 + kTile - 1) / kTile;
  ProgressStage progress(ctx, "lh", static_cast<uint64_t>(tx * ty * tz));
  t.dispatch([&]<class T, Integrator kIntegrator>() {
#if defined(__AVX2__)
    // The AVX path gathers with 32-bit indices (4 per gradient sample): arrays below 2^29 voxels
    // (and of at least one 32-bit word). It reads float, 8- and 16-bit voxels in place, 32-bit
    // integers from a float copy.
    const int lanes = gVectorLanes.load();
    const bool simd = lanes > 0 && t.memCount < (int64_t{1} << 29) - 64 && t.memCount >= 4;
    UninitVector<float> converted;
    const float* dens = nullptr;
    if (simd) {
      if constexpr (std::is_same_v<T, float> || sizeof(T) <= 2) {
        dens = nullptr;
      } else {
        resizeLarge(converted, static_cast<std::size_t>(t.memCount));
        const T* v = static_cast<const T*>(t.values);
        float* c = converted.data();
        parallelFor(0, t.memCount, int64_t{1} << 20, [&](int64_t b, int64_t e) {
          for (int64_t i = b; i < e; ++i) c[i] = static_cast<float>(v[i]);
        });
        dens = c;
      }
    }
#endif
    parallelFor(0, tx * ty * tz, 1, [&](int64_t b0, int64_t b1) {
      for (int64_t b = b0; b < b1; ++b) {
        const int64_t bx = b % tx, by = (b / tx) % ty, bz = b / (tx * ty);
        const int64_t bx0 = bx * kTile, bx1 = std::min(nxAll, (bx + 1) * kTile), by0 = y0 + by * kTile;
        const int64_t by1 = std::min(y1, by0 + kTile), bz0 = z0 + bz * kTile, bz1 = std::min(z1, bz0 + kTile);
        bool traced = false;
#if defined(__AVX2__)
        if (simd) {
#if defined(__AVX512F__)
          if (lanes == 16) {
            t.traceBoxSimd<16, T, kIntegrator>(bx0, bx1, by0, by1, bz0, bz1, out, dens);
            traced = true;
          }
#endif
          if (!traced) t.traceBoxSimd<8, T, kIntegrator>(bx0, bx1, by0, by1, bz0, bz1, out, dens);
          traced = true;
        }
#endif
        if (!traced) t.traceBox<T, kIntegrator>(bx0, bx1, by0, by1, bz0, bz1, out);
        if (t.finishesBoxes()) t.finishBox<T>(bx0, bx1, by0, by1, bz0, bz1, out);
      }
      progress.advance(static_cast<uint64_t>(b1 - b0));
    });
  });
  progress.finish();
}

LhField LhTracer::traceAll(FloatField secondDerivative, const TaskContext& ctx) const {
  const Impl& t = *impl_;
  LHVIS_ASSERT(t.memOffset == 0 && t.memCount == t.dims.count(), "traceAll() on a windowed tracer");
  LhField out;
  out.dims = t.dims;
  resizeLarge(out.values, static_cast<std::size_t>(t.dims.count()));
  out.secondDerivative = std::move(secondDerivative);
  t.traceTiles(0, t.ny, 0, t.nz, Impl::OutLayout{out.values.data(), t.sy, t.sz, 0}, ctx);
  return out;
}

void LhTracer::traceBox(int64_t y0, int64_t y1, int64_t z0, int64_t z1, LhSample* out, const TaskContext& ctx) const {
  const Impl& t = *impl_;
  LHVIS_ASSERT(y0 >= t.wy0 && y1 <= t.wy0 + t.wny && z0 >= t.wz0 && z1 <= t.wz0 + t.wnz && y0 <= y1 && z0 <= z1,
               "box y [{}, {}) z [{}, {}) outside the window", y0, y1, z0, z1);
  if (y0 == y1 || z0 == z1) return;
  const int64_t sy = t.nx, sz = t.nx * (y1 - y0);
  t.traceTiles(y0, y1, z0, z1, Impl::OutLayout{out, sy, sz, y0 * sy + z0 * sz}, ctx);
}

int setLhVectorLanes(int lanes) {
  const int w = lanes >= 16 ? 16 : lanes >= 8 ? 8 : 0;
  gVectorLanes = std::min(w, kMaxLanes);
  return gVectorLanes;
}

int lhVectorLanes() { return gVectorLanes; }
int lhMaxVectorLanes() { return kMaxLanes; }

LhTrace traceVoxel(const Volume& v, const GradientField& g, const LhOptions& o, int64_t i, int64_t j, int64_t k,
                   bool recordPaths) {
  return LhTracer(v, g, o).trace(i, j, k, recordPaths);
}

LhField computeLh(const Volume& v, const GradientField& g, const LhOptions& o, FloatField secondDerivative,
                  const TaskContext& ctx) {
  return LhTracer(v, g, o, ctx).traceAll(std::move(secondDerivative), ctx);
}

}  // namespace lhvis
