#include "analysis/lh.hpp"

#include <algorithm>
#include <cmath>

#include "core/parallel.hpp"

namespace lhvis {

std::string_view toString(Integrator i) {
  switch (i) {
    case Integrator::Euler: return "euler";
    case Integrator::Ralston: return "rk2";
    case Integrator::Heun: return "heun";
  }
  return "heun";
}

std::optional<Integrator> parseIntegrator(std::string_view s) {
  if (s == "euler") return Integrator::Euler;
  if (s == "rk2" || s == "ralston" || s == "runge-kutta") return Integrator::Ralston;
  if (s == "heun") return Integrator::Heun;
  return std::nullopt;
}

std::string_view toString(StopReason r) {
  switch (r) {
    case StopReason::Homogeneous: return "homogeneous";
    case StopReason::NotMonotonic: return "not-monotonic";
    case StopReason::GradientRises: return "gradient-rises";
    case StopReason::LeftVolume: return "left-volume";
    case StopReason::MaxLength: return "max-length";
  }
  return "homogeneous";
}

LhSample LhField::mirrored(int64_t index) const {
  const LhSample s = values[static_cast<std::size_t>(index)];
  if (!secondDerivative.empty() && secondDerivative[static_cast<std::size_t>(index)] > 0.0f) return {s.high, s.low};
  return s;
}

LhThresholds lhThresholds(const LhOptions& o, const Volume& v) {
  const Vec3d sp = v.geometry().spacing;
  const double voxelMm = std::min({sp.x, sp.y, sp.z});
  const double width = v.range().width();
  LhThresholds t;
  t.gradient = static_cast<float>(o.gradientThreshold * width / voxelMm);
  t.monotonic = static_cast<float>(o.monotonicThreshold * width);
  t.rise = static_cast<float>(o.gradientRiseThreshold * width / voxelMm);
  t.stepMm = o.step * voxelMm;
  t.maxSteps = std::max(1, static_cast<int>(std::floor(o.maxLength / o.step + 1e-9)));
  return t;
}

namespace {

// Four floats in one SIMD register (GCC/Clang vector extension; plain SSE on x86, NEON on ARM).
typedef float V4 __attribute__((vector_size(16)));

inline V4 lerp(V4 a, V4 b, float t) { return a + (b - a) * t; }

void validate(const LhOptions& o) {
  if (!(o.step > 0) || !std::isfinite(o.step)) throw InputError("--step", "the integration step must be positive");
  if (!(o.maxLength >= o.step)) throw InputError("--max-length", "the maximum path length must be at least one step");
  if (!(o.gradientThreshold >= 0)) throw InputError("--gradient-threshold", "must not be negative");
  if (!(o.monotonicThreshold >= 0)) throw InputError("--monotonic-threshold", "must not be negative");
  if (!(o.gradientRiseThreshold >= 0)) throw InputError("--rise-threshold", "must not be negative");
}

}  // namespace

struct LhTracer::Impl {
  // Per voxel (gx, gy, gz, f): the physical gradient per mm and the density.
  std::vector<V4> field;
  std::vector<float> magnitude;  // |g| at the voxels (the homogeneity test reads only this)
  int64_t nx = 0, ny = 0, nz = 0, sy = 0, sz = 0;
  float maxX = 0, maxY = 0, maxZ = 0;
  float stepScale[3] = {1, 1, 1};  // step length in mm / spacing: grid units per unit physical direction
  LhThresholds th;
  Integrator integrator = Integrator::Heun;
  bool riseCriterion = true;
  Dims dims;

  bool inside(const float p[3]) const {
    return p[0] >= 0.0f && p[1] >= 0.0f && p[2] >= 0.0f && p[0] <= maxX && p[1] <= maxY && p[2] <= maxZ;
  }

  void clampInside(float p[3]) const {
    p[0] = std::clamp(p[0], 0.0f, maxX);
    p[1] = std::clamp(p[1], 0.0f, maxY);
    p[2] = std::clamp(p[2], 0.0f, maxZ);
  }

  // A step that would leave the grid is clamped onto its faces, so that voxels on a face whose
  // gradient points slightly outward (noise) still glide along the face; it counts as leaving the
  // volume when less than half of the step remains.
  bool slideAlongFace(const float p[3], float next[3]) const {
    float full = 0, kept = 0;
    float c[3] = {next[0], next[1], next[2]};
    clampInside(c);
    for (int a = 0; a < 3; ++a) {
      full += (next[a] - p[a]) * (next[a] - p[a]);
      kept += (c[a] - p[a]) * (c[a] - p[a]);
    }
    if (kept < 0.25f * full) return false;
    std::copy(c, c + 3, next);
    return true;
  }

  // Trilinear interpolation of all four channels at p (inside the grid).
  V4 sample(const float p[3]) const {
    const int64_t i = std::min<int64_t>(static_cast<int64_t>(p[0]), std::max<int64_t>(nx - 2, 0));
    const int64_t j = std::min<int64_t>(static_cast<int64_t>(p[1]), std::max<int64_t>(ny - 2, 0));
    const int64_t k = std::min<int64_t>(static_cast<int64_t>(p[2]), std::max<int64_t>(nz - 2, 0));
    const float fx = p[0] - static_cast<float>(i), fy = p[1] - static_cast<float>(j), fz = p[2] - static_cast<float>(k);
    const int64_t ox = nx > 1 ? 1 : 0, oy = ny > 1 ? sy : 0, oz = nz > 1 ? sz : 0;
    const V4* q = field.data() + i + j * sy + k * sz;
    const V4 c00 = lerp(q[0], q[ox], fx);
    const V4 c10 = lerp(q[oy], q[oy + ox], fx);
    const V4 c01 = lerp(q[oz], q[oz + ox], fx);
    const V4 c11 = lerp(q[oz + oy], q[oz + oy + ox], fx);
    return lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz);
  }

  static float magnitudeOf(const V4& g) { return std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]); }

  // The step along the normalized gradient in grid units (thesis 4.2.1: "It is important to
  // normalize the gradient"); false where the gradient vanishes.
  bool direction(const V4& g, float mag, float sign, float d[3]) const {
    if (!(mag > 0.0f)) return false;
    const float s = sign / mag;
    for (int a = 0; a < 3; ++a) d[a] = g[a] * s * stepScale[a];
    return true;
  }

  // The state of one path between steps (paths advance in lockstep batches; see traceAll).
  struct Path {
    float p[3];
    V4 cur;  // (g, f) at p
    float mag, fPrev, gmMax, gmMin, fAtMin, sign;
    int steps;
    bool falling;
  };

  Path start(const float seed[3], const V4& c, float sign) const {
    Path s;
    std::copy(seed, seed + 3, s.p);
    s.cur = c;
    s.mag = magnitudeOf(c);
    s.fPrev = c[3];
    s.gmMax = s.gmMin = s.mag;
    s.fAtMin = c[3];
    s.sign = sign;
    s.steps = 0;
    s.falling = false;
    return s;
  }

  // One integration step. Returns false when the path stops, with its LH value in result.
  template <Integrator kIntegrator>
  bool step(Path& s, float& result, StopReason& reason, std::vector<LhPathPoint>* record) const {
    if (s.steps >= th.maxSteps) {
      reason = StopReason::MaxLength;
      result = s.fPrev;
      return false;
    }
    ++s.steps;
    float k1[3];
    if (!direction(s.cur, s.mag, s.sign, k1)) {
      reason = StopReason::NotMonotonic;  // a flat point: the density cannot change along the path
      result = s.fPrev;
      return false;
    }
    float next[3];
    if constexpr (kIntegrator == Integrator::Euler) {
      for (int a = 0; a < 3; ++a) next[a] = s.p[a] + k1[a];  // Eq. 4.10
    } else {
      // Heun (Eq. 4.12): k2 at y + h k1, weights 1/2, 1/2. Ralston (Eq. 4.11): k2 at y + 2/3 h k1, 1/4, 3/4.
      constexpr bool kHeun = kIntegrator == Integrator::Heun;
      constexpr float c = kHeun ? 1.0f : 2.0f / 3.0f, w1 = kHeun ? 0.5f : 0.25f, w2 = 1.0f - w1;
      float mid[3];
      for (int a = 0; a < 3; ++a) mid[a] = s.p[a] + c * k1[a];
      clampInside(mid);
      const V4 gm = sample(mid);
      float k2[3];
      if (!direction(gm, magnitudeOf(gm), s.sign, k2)) std::copy(k1, k1 + 3, k2);
      for (int a = 0; a < 3; ++a) next[a] = s.p[a] + w1 * k1[a] + w2 * k2[a];
    }
    if (!inside(next) && !slideAlongFace(s.p, next)) {
      reason = StopReason::LeftVolume;
      result = s.fPrev;
      return false;
    }
    const V4 v = sample(next);
    const float fNext = v[3];
    // First criterion (checked first, thesis 4.2.2): strictly increasing (H) or decreasing (L).
    if (!(s.sign * (fNext - s.fPrev) > th.monotonic)) {
      reason = StopReason::NotMonotonic;
      result = s.fPrev;
      return false;
    }
    const float mag = magnitudeOf(v);
    if (record) record->push_back({Vec3d{next[0], next[1], next[2]}, fNext, mag});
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
    std::copy(next, next + 3, s.p);
    s.fPrev = fNext;
    s.cur = v;
    s.mag = mag;
    return true;
  }

  template <Integrator kIntegrator>
  float follow(const float seed[3], const V4& c, float sign, StopReason& reason, std::vector<LhPathPoint>* record) const {
    Path s = start(seed, c, sign);
    float result = 0;
    while (step<kIntegrator>(s, result, reason, record)) {
    }
    return result;
  }

  float followAny(const float seed[3], const V4& c, float sign, StopReason& reason, std::vector<LhPathPoint>* record) const {
    switch (integrator) {
      case Integrator::Euler: return follow<Integrator::Euler>(seed, c, sign, reason, record);
      case Integrator::Ralston: return follow<Integrator::Ralston>(seed, c, sign, reason, record);
      case Integrator::Heun: break;
    }
    return follow<Integrator::Heun>(seed, c, sign, reason, record);
  }

  // Traces voxels [begin, end) (x-fastest indices), writing LH values to out. Each path is one
  // long chain of dependent operations (sample, normalize, step), so a single path leaves the core
  // waiting on latency; kBatch independent paths advance in lockstep so that out-of-order execution
  // overlaps them. Every path's arithmetic is the same as when traced alone: the result does not
  // depend on the batching.
  template <Integrator kIntegrator>
  void traceRange(int64_t begin, int64_t end, LhSample* out) const {
    constexpr int kBatch = 8;
    Path slot[kBatch];
    float* dst[kBatch];
    bool active[kBatch] = {};
    int64_t cursor = begin;
    bool pendingLow = false;  // the L path of voxel cursor - 1 still has to start
    int live = 0;
    auto refill = [&](int s) {
      while (true) {
        if (pendingLow) {
          const int64_t idx = cursor - 1;
          const float seed[3] = {static_cast<float>(idx % nx), static_cast<float>((idx / nx) % ny), static_cast<float>(idx / sz)};
          slot[s] = start(seed, field[static_cast<std::size_t>(idx)], -1.0f);
          dst[s] = &out[idx].low;
          pendingLow = false;
          return true;
        }
        if (cursor >= end) return false;
        const int64_t idx = cursor++;
        const V4 c = field[static_cast<std::size_t>(idx)];
        if (magnitude[static_cast<std::size_t>(idx)] < th.gradient) {  // inside a material: on the diagonal
          out[idx] = {c[3], c[3]};
          continue;
        }
        const float seed[3] = {static_cast<float>(idx % nx), static_cast<float>((idx / nx) % ny), static_cast<float>(idx / sz)};
        slot[s] = start(seed, c, +1.0f);
        dst[s] = &out[idx].high;
        pendingLow = true;
        return true;
      }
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
        if (!step<kIntegrator>(slot[s], result, reason, nullptr)) {
          *dst[s] = result;
          if (!refill(s)) {
            active[s] = false;
            --live;
          }
        }
      }
    }
  }

  void traceRangeAny(int64_t begin, int64_t end, LhSample* out) const {
    switch (integrator) {
      case Integrator::Euler: return traceRange<Integrator::Euler>(begin, end, out);
      case Integrator::Ralston: return traceRange<Integrator::Ralston>(begin, end, out);
      case Integrator::Heun: break;
    }
    traceRange<Integrator::Heun>(begin, end, out);
  }

  // Traces voxel idx at (i, j, k). Homogeneous voxels (|g| below the threshold) get L = H = f.
  LhSample traceOne(int64_t idx, int64_t i, int64_t j, int64_t k, StopReason& rl, StopReason& rh,
                    std::vector<LhPathPoint>* lowPath, std::vector<LhPathPoint>* highPath) const {
    const V4 c = field[static_cast<std::size_t>(idx)];
    if (magnitude[static_cast<std::size_t>(idx)] < th.gradient) {
      rl = rh = StopReason::Homogeneous;
      return {c[3], c[3]};
    }
    const float seed[3] = {static_cast<float>(i), static_cast<float>(j), static_cast<float>(k)};
    const float high = followAny(seed, c, +1.0f, rh, highPath);
    const float low = followAny(seed, c, -1.0f, rl, lowPath);
    return {low, high};
  }
};

LhTracer::LhTracer(const Volume& v, const GradientField& g, const LhOptions& o, const TaskContext& ctx)
    : impl_(std::make_unique<Impl>()) {
  validate(o);
  LHVIS_ASSERT(g.dims == v.dims(), "gradient {}x{}x{} vs volume", g.dims.x, g.dims.y, g.dims.z);
  Impl& t = *impl_;
  const Dims& d = v.dims();
  t.dims = d;
  t.nx = d.x;
  t.ny = d.y;
  t.nz = d.z;
  t.sy = d.x;
  t.sz = d.x * d.y;
  t.maxX = static_cast<float>(d.x - 1);
  t.maxY = static_cast<float>(d.y - 1);
  t.maxZ = static_cast<float>(d.z - 1);
  t.th = lhThresholds(o, v);
  const Vec3d sp = v.geometry().spacing;
  for (int a = 0; a < 3; ++a) t.stepScale[a] = static_cast<float>(t.th.stepMm / sp[a]);
  t.integrator = o.integrator;
  t.riseCriterion = o.gradientRiseCriterion;
  const auto n = static_cast<std::size_t>(v.voxelCount());
  t.field.resize(n);
  t.magnitude.resize(n);
  ProgressStage progress(ctx, "lh setup", n);
  dispatchVoxelType(v.type(), [&](auto tag) {
    using T = decltype(tag);
    const T* f = v.data<T>();
    parallelFor(0, static_cast<int64_t>(n), 1 << 16, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        const GradientSample& s = g.samples[static_cast<std::size_t>(i)];
        t.field[static_cast<std::size_t>(i)] = V4{s.gx, s.gy, s.gz, static_cast<float>(f[i])};
        t.magnitude[static_cast<std::size_t>(i)] = s.magnitude;
      }
      progress.advance(static_cast<uint64_t>(e - b));
    });
  });
  progress.finish();
}

LhTracer::~LhTracer() = default;
LhTracer::LhTracer(LhTracer&&) noexcept = default;
LhTracer& LhTracer::operator=(LhTracer&&) noexcept = default;

const LhThresholds& LhTracer::thresholds() const { return impl_->th; }

LhTrace LhTracer::trace(int64_t i, int64_t j, int64_t k, bool recordPaths) const {
  const Impl& t = *impl_;
  LHVIS_ASSERT(t.dims.contains(i, j, k), "voxel ({}, {}, {})", i, j, k);
  const int64_t idx = t.dims.index(i, j, k);
  LhTrace r;
  r.value = t.field[static_cast<std::size_t>(idx)][3];
  if (recordPaths) {
    r.lowPath.push_back({Vec3d{double(i), double(j), double(k)}, r.value, t.magnitude[static_cast<std::size_t>(idx)]});
    r.highPath = r.lowPath;
  }
  const LhSample s = t.traceOne(idx, i, j, k, r.lowReason, r.highReason, recordPaths ? &r.lowPath : nullptr,
                                recordPaths ? &r.highPath : nullptr);
  r.low = s.low;
  r.high = s.high;
  return r;
}

LhField LhTracer::traceAll(std::vector<float> secondDerivative, const TaskContext& ctx) const {
  const Impl& t = *impl_;
  LhField out;
  out.dims = t.dims;
  out.values.resize(static_cast<std::size_t>(t.dims.count()));
  out.secondDerivative = std::move(secondDerivative);
  const Dims d = t.dims;
  ProgressStage progress(ctx, "lh", static_cast<uint64_t>(d.z * d.y));
  // Rows of voxels are the unit of work: fixed chunks keep the result independent of threads.
  parallelFor(0, d.z * d.y, 4, [&](int64_t r0, int64_t r1) {
    t.traceRangeAny(r0 * d.x, r1 * d.x, out.values.data());
    progress.advance(static_cast<uint64_t>(r1 - r0));
  });
  progress.finish();
  return out;
}

LhTrace traceVoxel(const Volume& v, const GradientField& g, const LhOptions& o, int64_t i, int64_t j, int64_t k,
                   bool recordPaths) {
  return LhTracer(v, g, o).trace(i, j, k, recordPaths);
}

LhField computeLh(const Volume& v, const GradientField& g, const LhOptions& o, std::vector<float> secondDerivative,
                  const TaskContext& ctx) {
  return LhTracer(v, g, o, ctx).traceAll(std::move(secondDerivative), ctx);
}

}  // namespace lhvis
