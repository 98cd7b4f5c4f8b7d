#include "analysis/derivatives.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>

#include "core/memory.hpp"
#include "core/option_check.hpp"
#include "core/parallel.hpp"

namespace lhvis {

std::string_view toString(DerivativeKernel k) {
  switch (k) {
    case DerivativeKernel::CentralDifference: return "central";
    case DerivativeKernel::Sobel: return "sobel";
    case DerivativeKernel::Gaussian: return "gaussian";
  }
  return "central";
}

std::optional<DerivativeKernel> parseDerivativeKernel(std::string_view s) {
  if (s == "central" || s == "central-difference") return DerivativeKernel::CentralDifference;
  if (s == "sobel") return DerivativeKernel::Sobel;
  if (s == "gaussian" || s == "gauss") return DerivativeKernel::Gaussian;
  return std::nullopt;
}

std::string_view toString(SecondDerivativeMethod m) {
  return m == SecondDerivativeMethod::Hessian ? "hessian" : "gradmag";
}

std::optional<SecondDerivativeMethod> parseSecondDerivativeMethod(std::string_view s) {
  if (s == "gradmag" || s == "gradient-of-magnitude") return SecondDerivativeMethod::GradientOfMagnitude;
  if (s == "hessian") return SecondDerivativeMethod::Hessian;
  return std::nullopt;
}

void validate(const DerivativeOptions& o) {
  optcheck::real("DerivativeOptions.sigma", o.sigma, kMinSigma, kMaxSigma, "voxels");
  for (int a = 0; a < 3; ++a)
    if (!(o.axisScale[a] > 0 && o.axisScale[a] <= 1))
      throw OptionError("DerivativeOptions.axisScale", fmt::format("{} must be in (0, 1]", o.axisScale[a]));
  optcheck::integer("DerivativeOptions.radius", o.radius, 0, kMaxKernelRadius, "voxels (0: ceil(4 sigma))");
}

int DerivativeOptions::effectiveRadius() const {
  if (kernel != DerivativeKernel::Gaussian) return 1;
  return std::max(radius, static_cast<int>(std::ceil(4.0 * sigma)));
}

DerivativeOptions DerivativeOptions::forAxis(const Vec3d& spacing, int axis) const {
  if (kernel != DerivativeKernel::Gaussian || units == KernelUnits::Voxels) return *this;
  double factor = axisScale[axis];
  if (units == KernelUnits::Millimetres) {
    const double smallest = std::min({spacing.x, spacing.y, spacing.z});
    factor = smallest / spacing[axis];
  }
  DerivativeOptions o = *this;
  o.units = KernelUnits::Voxels;
  o.axisScale = {1, 1, 1};
  if (factor == 1) return o;
  o.sigma = std::max(kMinSigma, sigma * factor);
  o.radius = 0;
  // Never wider than the unscaled kernel (the halo and the cache key use that radius).
  if (o.effectiveRadius() > effectiveRadius()) o.radius = effectiveRadius();
  return o;
}

std::optional<DerivativeOptions> shadingKernel(const DerivativeOptions& o, const Vec3d& spacing) {
  if (o.kernel != DerivativeKernel::Gaussian) return std::nullopt;
  bool narrowed = false;
  for (int a = 0; a < 3; ++a) narrowed = narrowed || o.forAxis(spacing, a).sigma < o.sigma;
  if (!narrowed) return std::nullopt;
  DerivativeOptions smooth = o;
  smooth.units = KernelUnits::Voxels;
  smooth.axisScale = {1, 1, 1};
  return smooth;
}

std::string_view toString(KernelUnits u) {
  switch (u) {
    case KernelUnits::Voxels: return "voxels";
    case KernelUnits::Millimetres: return "mm";
    case KernelUnits::Auto: break;
  }
  return "auto";
}

std::optional<KernelUnits> parseKernelUnits(std::string_view s) {
  if (s == "voxels") return KernelUnits::Voxels;
  if (s == "mm") return KernelUnits::Millimetres;
  if (s == "auto") return KernelUnits::Auto;
  return std::nullopt;
}

Kernel1D identityKernel() { return {0, {1.0f}}; }

Kernel1D derivativeKernel(const DerivativeOptions& o, int order) {
  LHVIS_ASSERT(order >= 0 && order <= 2, "order {}", order);
  switch (o.kernel) {
    case DerivativeKernel::CentralDifference:
      if (order == 0) return identityKernel();
      if (order == 1) return {1, {-0.5f, 0.0f, 0.5f}};
      return {1, {1.0f, -2.0f, 1.0f}};
    case DerivativeKernel::Sobel:
      if (order == 0) return {1, {0.25f, 0.5f, 0.25f}};
      if (order == 1) return {1, {-0.5f, 0.0f, 0.5f}};
      return {1, {1.0f, -2.0f, 1.0f}};
    case DerivativeKernel::Gaussian: break;
  }
  // Sampled Gaussian (thesis Eq. 4.4, 4.5), normalized so that each kernel is exact on the
  // polynomials it should be: order 0 keeps constants, order 1 gives slope 1 on x, order 2 gives 2 on x^2.
  const int r = o.effectiveRadius();
  const double s2 = o.sigma * o.sigma;
  std::vector<double> g(static_cast<std::size_t>(2 * r + 1));
  for (int k = -r; k <= r; ++k) g[static_cast<std::size_t>(k + r)] = std::exp(-0.5 * k * k / s2);
  std::vector<double> w(g.size());
  if (order == 0) {
    double sum = 0;
    for (double x : g) sum += x;
    for (std::size_t i = 0; i < g.size(); ++i) w[i] = g[i] / sum;
  } else if (order == 1) {
    double m2 = 0;
    for (int k = -r; k <= r; ++k) m2 += double(k) * k * g[static_cast<std::size_t>(k + r)];
    for (int k = -r; k <= r; ++k) w[static_cast<std::size_t>(k + r)] = k * g[static_cast<std::size_t>(k + r)] / m2;
  } else {
    double sum = 0, m2 = 0, m4 = 0;
    for (int k = -r; k <= r; ++k) {
      const double gk = g[static_cast<std::size_t>(k + r)];
      sum += gk;
      m2 += double(k) * k * gk;
      m4 += double(k) * k * k * k * gk;
    }
    const double c = m2 / sum;              // makes the taps sum to zero
    const double a = 2.0 / (m4 - c * m2);   // makes sum k^2 w = 2
    for (int k = -r; k <= r; ++k) w[static_cast<std::size_t>(k + r)] = a * (double(k) * k - c) * g[static_cast<std::size_t>(k + r)];
  }
  Kernel1D kern{r, {}};
  for (double x : w) kern.taps.push_back(static_cast<float>(x));
  return kern;
}

namespace {

// Index of position p (possibly outside [0, n)) under point reflection, as weights on real indices:
// f(p) for p < 0 is 2 f(0) - f(-p); for p >= n it is 2 f(n-1) - f(2(n-1) - p).
void addReflected(int64_t p, int64_t n, float w, std::vector<std::pair<int64_t, float>>& out) {
  auto add = [&](int64_t i, float x) {
    i = std::clamp<int64_t>(i, 0, n - 1);
    for (auto& e : out)
      if (e.first == i) {
        e.second += x;
        return;
      }
    out.emplace_back(i, x);
  };
  if (p < 0) {
    add(0, 2 * w);
    add(-p, -w);
  } else if (p >= n) {
    add(n - 1, 2 * w);
    add(2 * (n - 1) - p, -w);
  } else {
    add(p, w);
  }
}

std::vector<std::pair<int64_t, float>> effectiveTaps(int64_t p, int64_t n, const Kernel1D& k) {
  std::vector<std::pair<int64_t, float>> taps;
  for (int t = -k.radius; t <= k.radius; ++t) {
    const float w = k.taps[static_cast<std::size_t>(t + k.radius)];
    if (w != 0.0f) addReflected(p + t, n, w, taps);
  }
  return taps;
}

// Fills row[-r .. -1] and row[n .. n+r-1] by point reflection (row points at element 0).
void padRow(float* row, int64_t n, int r) {
  for (int k = 1; k <= r; ++k) {
    const int64_t lo = std::min<int64_t>(k, n - 1), hi = std::max<int64_t>(n - 1 - k, 0);
    row[-k] = 2 * row[0] - row[lo];
    row[n - 1 + k] = 2 * row[n - 1] - row[hi];
  }
}

// +1 for a symmetric kernel (w[-k] = w[k]), -1 for an antisymmetric one (w[-k] = -w[k], w[0] = 0),
// 0 otherwise.
int symmetry(const Kernel1D& k) {
  bool sym = true, anti = k.taps[static_cast<std::size_t>(k.radius)] == 0.0f;
  for (int t = 1; t <= k.radius; ++t) {
    const float a = k.taps[static_cast<std::size_t>(k.radius - t)], b = k.taps[static_cast<std::size_t>(k.radius + t)];
    sym = sym && a == b;
    anti = anti && a == -b;
  }
  return sym ? 1 : (anti ? -1 : 0);
}

// Effective taps of kernel k at every position of an axis of length n (reflection folded in).
std::vector<std::vector<std::pair<int64_t, float>>> tapTable(int64_t n, const Kernel1D& k) {
  std::vector<std::vector<std::pair<int64_t, float>>> t(static_cast<std::size_t>(n));
  for (int64_t p = 0; p < n; ++p) t[static_cast<std::size_t>(p)] = effectiveTaps(p, n, k);
  return t;
}

template <class T>
void applySeparableTyped(const T* data, const Dims& d, std::vector<SeparableOutput>& outputs, const TaskContext& ctx,
                         const char* stage, const RowEpilogue& epilogue) {
  // Unique z kernels, unique (y, z) pairs: each output refers to one pair.
  std::vector<Kernel1D> zKernels;
  std::vector<std::pair<int, Kernel1D>> yzPairs;  // (z kernel index, y kernel)
  std::vector<int> outPair;
  int rx = 0;
  for (const auto& o : outputs) {
    int zi = static_cast<int>(std::find(zKernels.begin(), zKernels.end(), o.kz) - zKernels.begin());
    if (zi == static_cast<int>(zKernels.size())) zKernels.push_back(o.kz);
    const std::pair<int, Kernel1D> key{zi, o.ky};
    int pi = static_cast<int>(std::find(yzPairs.begin(), yzPairs.end(), key) - yzPairs.begin());
    if (pi == static_cast<int>(yzPairs.size())) yzPairs.push_back(key);
    outPair.push_back(pi);
    rx = std::max(rx, o.kx.radius);
  }
  const int64_t nx = d.x, ny = d.y, nz = d.z, slice = nx * ny;
  std::vector<std::vector<std::vector<std::pair<int64_t, float>>>> zTaps, yTaps;
  for (const auto& k : zKernels) zTaps.push_back(tapTable(nz, k));
  for (const auto& p : yzPairs) yTaps.push_back(tapTable(ny, p.second));
  ProgressStage progress(ctx, stage, static_cast<uint64_t>(nz));
  // A few large chunks of slices: each allocates its scratch once. The result of a voxel does not
  // depend on the chunking, so any split gives the same output.
  const int64_t grain = std::max<int64_t>(1, nz / 16);
  parallelFor(0, nz, grain, [&](int64_t z0, int64_t z1) {
    std::vector<std::vector<float>> zslab(zKernels.size(), std::vector<float>(static_cast<std::size_t>(slice)));
    const std::size_t rowLen = static_cast<std::size_t>(nx + 2 * rx);
    std::vector<std::vector<float>> rows(yzPairs.size(), std::vector<float>(rowLen));
    std::vector<std::vector<float>> acc(outputs.size(), std::vector<float>(static_cast<std::size_t>(nx)));
    std::vector<const float*> accPtr;
    for (const auto& a : acc) accPtr.push_back(a.data());
    for (int64_t z = z0; z < z1; ++z) {
      // z pass: weighted sums of whole slices (contiguous, vectorized); away from the faces a
      // symmetric or antisymmetric kernel folds its halves
      for (std::size_t zi = 0; zi < zKernels.size(); ++zi) {
        float* out = zslab[zi].data();
        const Kernel1D& kz = zKernels[zi];
        const int sym = symmetry(kz);
        if (sym != 0 && z >= kz.radius && z + kz.radius < nz) {
          const float* k = kz.taps.data() + kz.radius;
          const T* c = data + z * slice;
          for (int64_t j = 0; j < slice; ++j) out[j] = k[0] * static_cast<float>(c[j]);
          for (int t = 1; t <= kz.radius; ++t) {
            if (k[t] == 0.0f) continue;
            const T* hi = c + t * slice;
            const T* lo = c - t * slice;
            const float w = k[t];
            if (sym > 0)
              for (int64_t j = 0; j < slice; ++j) out[j] += w * (static_cast<float>(hi[j]) + static_cast<float>(lo[j]));
            else
              for (int64_t j = 0; j < slice; ++j) out[j] += w * (static_cast<float>(hi[j]) - static_cast<float>(lo[j]));
          }
          continue;
        }
        bool first = true;
        for (const auto& [idx, w] : zTaps[zi][static_cast<std::size_t>(z)]) {
          const T* in = data + idx * slice;
          if (first) {
            for (int64_t j = 0; j < slice; ++j) out[j] = w * static_cast<float>(in[j]);
            first = false;
          } else {
            for (int64_t j = 0; j < slice; ++j) out[j] += w * static_cast<float>(in[j]);
          }
        }
      }
      for (int64_t y = 0; y < ny; ++y) {
        // y pass into padded rows
        for (std::size_t pi = 0; pi < yzPairs.size(); ++pi) {
          float* row = rows[pi].data() + rx;
          const float* slab = zslab[static_cast<std::size_t>(yzPairs[pi].first)].data();
          const Kernel1D& ky = yzPairs[pi].second;
          const int sym = symmetry(ky);
          if (sym != 0 && y >= ky.radius && y + ky.radius < ny) {
            const float* k = ky.taps.data() + ky.radius;
            const float* c = slab + y * nx;
            for (int64_t x = 0; x < nx; ++x) row[x] = k[0] * c[x];
            for (int t = 1; t <= ky.radius; ++t) {
              if (k[t] == 0.0f) continue;
              const float* hi = c + t * nx;
              const float* lo = c - t * nx;
              const float w = k[t];
              if (sym > 0)
                for (int64_t x = 0; x < nx; ++x) row[x] += w * (hi[x] + lo[x]);
              else
                for (int64_t x = 0; x < nx; ++x) row[x] += w * (hi[x] - lo[x]);
            }
          } else {
            std::fill(row, row + nx, 0.0f);
            for (const auto& [idx, w] : yTaps[pi][static_cast<std::size_t>(y)]) {
              const float* in = slab + idx * nx;
              for (int64_t x = 0; x < nx; ++x) row[x] += w * in[x];
            }
          }
          padRow(row, nx, rx);
        }
        // x pass: accumulate tap by tap over the contiguous row (symmetric and antisymmetric
        // kernels fold their two halves: half the multiplies), then store with the output's stride
        const int64_t base = z * slice + y * nx;
        for (std::size_t oi = 0; oi < outputs.size(); ++oi) {
          const SeparableOutput& o = outputs[oi];
          const float* row = rows[static_cast<std::size_t>(outPair[oi])].data() + rx;
          const int r = o.kx.radius;
          const float* k = o.kx.taps.data() + r;
          float* a = acc[oi].data();
          const float c0 = k[0] * o.scale;
          for (int64_t x = 0; x < nx; ++x) a[x] = c0 * row[x];
          const int sym = symmetry(o.kx);
          for (int t = 1; t <= r; ++t) {
            if (sym != 0) {
              const float w = k[t] * o.scale;
              if (w == 0.0f) continue;
              const float* lo = row - t;
              const float* hi = row + t;
              if (sym > 0)
                for (int64_t x = 0; x < nx; ++x) a[x] += w * (hi[x] + lo[x]);
              else
                for (int64_t x = 0; x < nx; ++x) a[x] += w * (hi[x] - lo[x]);
            } else {
              for (int tt : {-t, t}) {
                const float w = k[tt] * o.scale;
                if (w == 0.0f) continue;
                const float* src = row + tt;
                for (int64_t x = 0; x < nx; ++x) a[x] += w * src[x];
              }
            }
          }
          if (o.out) {
            float* out = o.out + base * o.stride;
            const int stride = o.stride;
            for (int64_t x = 0; x < nx; ++x) out[x * stride] = a[x];
          }
        }
        if (epilogue) epilogue(base, nx, accPtr.data());
      }
    }
    progress.advance(static_cast<uint64_t>(z1 - z0));
  });
  progress.finish();
}

// Central differences in one fused pass (thesis Eq. 4.1): each voxel reads its six neighbours and
// writes (gx, gy, gz, |g|) once. Borders: the point-reflected neighbour makes the one-sided difference.
template <class T>
void centralGradient(const T* f, const Dims& d, const Vec3d& spacing, GradientSample* out, const TaskContext& ctx) {
  const int64_t nx = d.x, ny = d.y, nz = d.z, sy = nx, sz = nx * ny;
  const float hx = static_cast<float>(0.5 / spacing.x), hy = static_cast<float>(0.5 / spacing.y),
              hz = static_cast<float>(0.5 / spacing.z);
  ProgressStage progress(ctx, "gradient", static_cast<uint64_t>(nz));
  const int64_t grain = std::max<int64_t>(1, nz / 16);
  parallelFor(0, nz, grain, [&](int64_t z0, int64_t z1) {
    std::vector<float> gx(static_cast<std::size_t>(nx)), gy(static_cast<std::size_t>(nx)), gz(static_cast<std::size_t>(nx));
    for (int64_t z = z0; z < z1; ++z) {
      // One-sided at the faces: the reflected neighbour 2 f(0) - f(1) turns (f(1) - f(-1)) / 2 into f(1) - f(0).
      const int64_t zm = z > 0 ? -sz : 0, zp = z < nz - 1 ? sz : 0;
      const float cz = (z > 0 && z < nz - 1) || nz == 1 ? hz : 2 * hz;
      for (int64_t y = 0; y < ny; ++y) {
        const int64_t ym = y > 0 ? -sy : 0, yp = y < ny - 1 ? sy : 0;
        const float cy = (y > 0 && y < ny - 1) || ny == 1 ? hy : 2 * hy;
        const T* p = f + z * sz + y * sy;
        for (int64_t x = 0; x < nx; ++x) {
          gy[static_cast<std::size_t>(x)] = cy * (static_cast<float>(p[x + yp]) - static_cast<float>(p[x + ym]));
          gz[static_cast<std::size_t>(x)] = cz * (static_cast<float>(p[x + zp]) - static_cast<float>(p[x + zm]));
        }
        for (int64_t x = 1; x + 1 < nx; ++x)
          gx[static_cast<std::size_t>(x)] = hx * (static_cast<float>(p[x + 1]) - static_cast<float>(p[x - 1]));
        if (nx > 1) {
          gx[0] = 2 * hx * (static_cast<float>(p[1]) - static_cast<float>(p[0]));
          gx[static_cast<std::size_t>(nx - 1)] = 2 * hx * (static_cast<float>(p[nx - 1]) - static_cast<float>(p[nx - 2]));
        } else {
          gx[0] = 0;
        }
        GradientSample* o = out + z * sz + y * sy;
        for (int64_t x = 0; x < nx; ++x) {
          const float a = gx[static_cast<std::size_t>(x)], b = gy[static_cast<std::size_t>(x)], c = gz[static_cast<std::size_t>(x)];
          o[x] = {a, b, c, std::sqrt(a * a + b * b + c * c)};
        }
      }
    }
    progress.advance(static_cast<uint64_t>(z1 - z0));
  });
  progress.finish();
}

}  // namespace

void applySeparable(const Volume& v, std::vector<SeparableOutput>& outputs, const TaskContext& ctx, const char* stage,
                    const RowEpilogue& epilogue) {
  dispatchVoxelType(v.type(), [&](auto t) {
    using T = decltype(t);
    applySeparableTyped(v.data<T>(), v.dims(), outputs, ctx, stage, epilogue);
  });
}

void applySeparable(const float* data, const Dims& dims, std::vector<SeparableOutput>& outputs, const TaskContext& ctx,
                    const char* stage, const RowEpilogue& epilogue) {
  applySeparableTyped(data, dims, outputs, ctx, stage, epilogue);
}

namespace {

std::vector<SeparableOutput> gradientOutputs(const DerivativeOptions& o, const Vec3d& spacing, GradientSample* out) {
  Kernel1D s[3], dk[3];
  for (int a = 0; a < 3; ++a) {
    s[a] = derivativeKernel(o.forAxis(spacing, a), 0);
    dk[a] = derivativeKernel(o.forAxis(spacing, a), 1);
  }
  std::vector<SeparableOutput> outs(3);
  outs[0] = {dk[0], s[1], s[2], static_cast<float>(1.0 / spacing.x), out ? &out->gx : nullptr, 4};
  outs[1] = {s[0], dk[1], s[2], static_cast<float>(1.0 / spacing.y), out ? &out->gy : nullptr, 4};
  outs[2] = {s[0], s[1], dk[2], static_cast<float>(1.0 / spacing.z), out ? &out->gz : nullptr, 4};
  return outs;
}

// Interleaves the three derivative rows into (gx, gy, gz, |g|) samples in one pass.
RowEpilogue gradientEpilogue(GradientSample* s) {
  return [s](int64_t base, int64_t n, const float* const* rows) {
    const float *gx = rows[0], *gy = rows[1], *gz = rows[2];
    GradientSample* o = s + base;
    for (int64_t i = 0; i < n; ++i) o[i] = {gx[i], gy[i], gz[i], std::sqrt(gx[i] * gx[i] + gy[i] * gy[i] + gz[i] * gz[i])};
  };
}

}  // namespace

void computeGradient(const Volume& v, const DerivativeOptions& o, GradientField& g, const TaskContext& ctx) {
  g.dims = v.dims();
  resizeLarge(g.samples, static_cast<std::size_t>(v.voxelCount()));
  if (o.kernel == DerivativeKernel::CentralDifference) {
    dispatchVoxelType(v.type(), [&](auto t) {
      using T = decltype(t);
      centralGradient(v.data<T>(), v.dims(), v.geometry().spacing, g.samples.data(), ctx);
    });
    return;
  }
  auto outs = gradientOutputs(o, v.geometry().spacing, nullptr);
  applySeparable(v, outs, ctx, "gradient", gradientEpilogue(g.samples.data()));
}

GradientField computeGradient(const Volume& v, const DerivativeOptions& o, const TaskContext& ctx) {
  GradientField g;
  computeGradient(v, o, g, ctx);
  return g;
}

Volume gradientMagnitudeVolume(const GradientField& g, const Geometry& geometry) {
  Volume out(geometry, VoxelType::Float32);
  float* d = out.data<float>();
  parallelFor(0, g.dims.count(), 1 << 16, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) d[i] = g.samples[static_cast<std::size_t>(i)].magnitude;
  });
  return out;
}

UninitVector<float> secondDirectionalDerivative(const Volume& v, const GradientField& g, SecondDerivativeMethod m,
                                               const DerivativeOptions& o, const TaskContext& ctx) {
  UninitVector<float> result;
  secondDirectionalDerivative(v, g, m, o, result, ctx);
  return result;
}

void secondDirectionalDerivative(const Volume& v, const GradientField& g, SecondDerivativeMethod m, const DerivativeOptions& o,
                                 UninitVector<float>& result, const TaskContext& ctx) {
  const int64_t n = v.voxelCount();
  const Vec3d sp = v.geometry().spacing;
  resizeLarge(result, static_cast<std::size_t>(n));
  // Below this magnitude the direction is noise; report 0 (no preferred side).
  constexpr float kTiny = 1e-12f;
  if (m == SecondDerivativeMethod::GradientOfMagnitude) {
    // Thesis Eq. 4.6: (1/|g|) grad(|g|) . g, with grad(|g|) by central differences of |g| (one-sided
    // at the faces) in one fused pass: |g| is already as smooth as the chosen derivative kernel made
    // it, and a second run of that kernel would cost as much as the gradient itself.
    const Dims d = v.dims();
    const int64_t sy = d.x, sz = d.x * d.y;
    const float hx = static_cast<float>(0.5 / sp.x), hy = static_cast<float>(0.5 / sp.y), hz = static_cast<float>(0.5 / sp.z);
    const GradientSample* gs = g.samples.data();
    ProgressStage progress(ctx, "f''", static_cast<uint64_t>(d.z));
    parallelFor(0, d.z, std::max<int64_t>(1, d.z / 16), [&](int64_t z0, int64_t z1) {
      for (int64_t z = z0; z < z1; ++z) {
        const int64_t zm = z > 0 ? -sz : 0, zp = z < d.z - 1 ? sz : 0;
        const float cz = (z > 0 && z < d.z - 1) || d.z == 1 ? hz : 2 * hz;
        for (int64_t y = 0; y < d.y; ++y) {
          const int64_t ym = y > 0 ? -sy : 0, yp = y < d.y - 1 ? sy : 0;
          const float cy = (y > 0 && y < d.y - 1) || d.y == 1 ? hy : 2 * hy;
          const int64_t row = z * sz + y * sy;
          for (int64_t x = 0; x < d.x; ++x) {
            const int64_t i = row + x;
            const GradientSample& a = gs[i];
            if (!(a.magnitude > kTiny)) {
              result[static_cast<std::size_t>(i)] = 0.0f;  // the array is not zeroed
              continue;
            }
            const int64_t xm = x > 0 ? -1 : 0, xp = x < d.x - 1 ? 1 : 0;
            const float cx = (x > 0 && x < d.x - 1) || d.x == 1 ? hx : 2 * hx;
            const float mx = cx * (gs[i + xp].magnitude - gs[i + xm].magnitude);
            const float my = cy * (gs[i + yp].magnitude - gs[i + ym].magnitude);
            const float mz = cz * (gs[i + zp].magnitude - gs[i + zm].magnitude);
            result[static_cast<std::size_t>(i)] = (a.gx * mx + a.gy * my + a.gz * mz) / a.magnitude;
          }
        }
        progress.advance(1);
      }
    });
    progress.finish();
    return;
  }
  // Thesis Eq. 4.7: g^T H g / |g|^2, the Hessian from separable second and mixed derivatives.
  Kernel1D sk[3], d1k[3], d2k[3];
  for (int a = 0; a < 3; ++a) {
    const DerivativeOptions oa = o.forAxis(sp, a);
    sk[a] = derivativeKernel(oa, 0);
    d1k[a] = derivativeKernel(oa, 1);
    d2k[a] = derivativeKernel(oa, 2);
  }
  struct H6 {
    float xx, yy, zz, xy, xz, yz;
  };
  std::vector<H6> h = makeLarge<H6>(static_cast<std::size_t>(n));
  H6* hp = h.data();
  std::vector<SeparableOutput> outs = {
      {d2k[0], sk[1], sk[2], static_cast<float>(1.0 / (sp.x * sp.x)), &hp->xx, 6},
      {sk[0], d2k[1], sk[2], static_cast<float>(1.0 / (sp.y * sp.y)), &hp->yy, 6},
      {sk[0], sk[1], d2k[2], static_cast<float>(1.0 / (sp.z * sp.z)), &hp->zz, 6},
      {d1k[0], d1k[1], sk[2], static_cast<float>(1.0 / (sp.x * sp.y)), &hp->xy, 6},
      {d1k[0], sk[1], d1k[2], static_cast<float>(1.0 / (sp.x * sp.z)), &hp->xz, 6},
      {sk[0], d1k[1], d1k[2], static_cast<float>(1.0 / (sp.y * sp.z)), &hp->yz, 6},
  };
  applySeparable(v, outs, ctx, "f''");
  parallelFor(0, n, 1 << 16, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      const auto& a = g.samples[static_cast<std::size_t>(i)];
      const H6& q = h[static_cast<std::size_t>(i)];
      const float m2 = a.magnitude * a.magnitude;
      if (m2 <= kTiny) {
        result[static_cast<std::size_t>(i)] = 0.0f;  // no preferred side (the array is not zeroed)
        continue;
      }
      const float hx = q.xx * a.gx + q.xy * a.gy + q.xz * a.gz;
      const float hy = q.xy * a.gx + q.yy * a.gy + q.yz * a.gz;
      const float hz = q.xz * a.gx + q.yz * a.gy + q.zz * a.gz;
      result[static_cast<std::size_t>(i)] = (a.gx * hx + a.gy * hy + a.gz * hz) / m2;
    }
  });
}

}  // namespace lhvis
