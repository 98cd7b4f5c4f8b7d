#include "analysis/derivatives.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>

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

int DerivativeOptions::effectiveRadius() const {
  if (kernel != DerivativeKernel::Gaussian) return 1;
  return std::max(radius, static_cast<int>(std::ceil(4.0 * sigma)));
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

template <class T>
void applySeparableTyped(const T* data, const Dims& d, std::vector<SeparableOutput>& outputs, const TaskContext& ctx,
                         const char* stage) {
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
  ProgressStage progress(ctx, stage, static_cast<uint64_t>(nz));
  parallelFor(0, nz, 1, [&](int64_t z0, int64_t z1) {
    std::vector<std::vector<float>> zslab(zKernels.size(), std::vector<float>(static_cast<std::size_t>(slice)));
    const std::size_t rowLen = static_cast<std::size_t>(nx + 2 * rx);
    std::vector<std::vector<float>> rows(yzPairs.size(), std::vector<float>(rowLen));
    for (int64_t z = z0; z < z1; ++z) {
      // z pass
      for (std::size_t zi = 0; zi < zKernels.size(); ++zi) {
        float* out = zslab[zi].data();
        std::fill(out, out + slice, 0.0f);
        for (const auto& [idx, w] : effectiveTaps(z, nz, zKernels[zi])) {
          const T* in = data + idx * slice;
          for (int64_t j = 0; j < slice; ++j) out[j] += w * static_cast<float>(in[j]);
        }
      }
      for (int64_t y = 0; y < ny; ++y) {
        // y pass into padded rows
        for (std::size_t pi = 0; pi < yzPairs.size(); ++pi) {
          float* row = rows[pi].data() + rx;
          std::fill(row, row + nx, 0.0f);
          const float* slab = zslab[static_cast<std::size_t>(yzPairs[pi].first)].data();
          for (const auto& [idx, w] : effectiveTaps(y, ny, yzPairs[pi].second)) {
            const float* in = slab + idx * nx;
            for (int64_t x = 0; x < nx; ++x) row[x] += w * in[x];
          }
          padRow(row, nx, rx);
        }
        // x pass
        const int64_t base = z * slice + y * nx;
        for (std::size_t oi = 0; oi < outputs.size(); ++oi) {
          const SeparableOutput& o = outputs[oi];
          const float* row = rows[static_cast<std::size_t>(outPair[oi])].data() + rx;
          const int r = o.kx.radius;
          const float* k = o.kx.taps.data() + r;
          float* out = o.out + base * o.stride;
          const int stride = o.stride;
          for (int64_t x = 0; x < nx; ++x) {
            float s = 0;
            for (int t = -r; t <= r; ++t) s += k[t] * row[x + t];
            out[x * stride] = o.scale * s;
          }
        }
      }
    }
    progress.advance(static_cast<uint64_t>(z1 - z0));
  });
  progress.finish();
}

}  // namespace

void applySeparable(const Volume& v, std::vector<SeparableOutput>& outputs, const TaskContext& ctx, const char* stage) {
  dispatchVoxelType(v.type(), [&](auto t) {
    using T = decltype(t);
    applySeparableTyped(v.data<T>(), v.dims(), outputs, ctx, stage);
  });
}

void applySeparable(const float* data, const Dims& dims, std::vector<SeparableOutput>& outputs, const TaskContext& ctx,
                    const char* stage) {
  applySeparableTyped(data, dims, outputs, ctx, stage);
}

namespace {

std::vector<SeparableOutput> gradientOutputs(const DerivativeOptions& o, const Vec3d& spacing, GradientSample* out) {
  const Kernel1D s = derivativeKernel(o, 0), dk = derivativeKernel(o, 1);
  std::vector<SeparableOutput> outs(3);
  outs[0] = {dk, s, s, static_cast<float>(1.0 / spacing.x), &out->gx, 4};
  outs[1] = {s, dk, s, static_cast<float>(1.0 / spacing.y), &out->gy, 4};
  outs[2] = {s, s, dk, static_cast<float>(1.0 / spacing.z), &out->gz, 4};
  return outs;
}

void fillMagnitude(GradientField& g) {
  GradientSample* s = g.samples.data();
  parallelFor(0, static_cast<int64_t>(g.samples.size()), 1 << 16, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) s[i].magnitude = std::sqrt(s[i].gx * s[i].gx + s[i].gy * s[i].gy + s[i].gz * s[i].gz);
  });
}

}  // namespace

GradientField computeGradient(const Volume& v, const DerivativeOptions& o, const TaskContext& ctx) {
  GradientField g;
  g.dims = v.dims();
  g.samples.resize(static_cast<std::size_t>(v.voxelCount()));
  auto outs = gradientOutputs(o, v.geometry().spacing, g.samples.data());
  applySeparable(v, outs, ctx, "gradient");
  fillMagnitude(g);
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

std::vector<float> secondDirectionalDerivative(const Volume& v, const GradientField& g, SecondDerivativeMethod m,
                                               const DerivativeOptions& o, const TaskContext& ctx) {
  const int64_t n = v.voxelCount();
  const Vec3d sp = v.geometry().spacing;
  std::vector<float> result(static_cast<std::size_t>(n), 0.0f);
  // Below this magnitude the direction is noise; report 0 (no preferred side).
  constexpr float kTiny = 1e-12f;
  if (m == SecondDerivativeMethod::GradientOfMagnitude) {
    // Thesis Eq. 4.6: (1/|g|) grad(|g|) . g
    std::vector<float> mag(static_cast<std::size_t>(n));
    parallelFor(0, n, 1 << 16, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) mag[static_cast<std::size_t>(i)] = g.samples[static_cast<std::size_t>(i)].magnitude;
    });
    std::vector<GradientSample> gg(static_cast<std::size_t>(n));
    auto outs = gradientOutputs(o, sp, gg.data());
    applySeparable(mag.data(), v.dims(), outs, ctx, "f''");
    parallelFor(0, n, 1 << 16, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        const auto& a = g.samples[static_cast<std::size_t>(i)];
        const auto& c = gg[static_cast<std::size_t>(i)];
        result[static_cast<std::size_t>(i)] = a.magnitude > kTiny ? (a.gx * c.gx + a.gy * c.gy + a.gz * c.gz) / a.magnitude : 0.0f;
      }
    });
    return result;
  }
  // Thesis Eq. 4.7: g^T H g / |g|^2, the Hessian from separable second and mixed derivatives.
  const Kernel1D s = derivativeKernel(o, 0), d1 = derivativeKernel(o, 1), d2 = derivativeKernel(o, 2);
  struct H6 {
    float xx, yy, zz, xy, xz, yz;
  };
  std::vector<H6> h(static_cast<std::size_t>(n));
  H6* hp = h.data();
  std::vector<SeparableOutput> outs = {
      {d2, s, s, static_cast<float>(1.0 / (sp.x * sp.x)), &hp->xx, 6},
      {s, d2, s, static_cast<float>(1.0 / (sp.y * sp.y)), &hp->yy, 6},
      {s, s, d2, static_cast<float>(1.0 / (sp.z * sp.z)), &hp->zz, 6},
      {d1, d1, s, static_cast<float>(1.0 / (sp.x * sp.y)), &hp->xy, 6},
      {d1, s, d1, static_cast<float>(1.0 / (sp.x * sp.z)), &hp->xz, 6},
      {s, d1, d1, static_cast<float>(1.0 / (sp.y * sp.z)), &hp->yz, 6},
  };
  applySeparable(v, outs, ctx, "f''");
  parallelFor(0, n, 1 << 16, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      const auto& a = g.samples[static_cast<std::size_t>(i)];
      const H6& q = h[static_cast<std::size_t>(i)];
      const float m2 = a.magnitude * a.magnitude;
      if (m2 <= kTiny) continue;
      const float hx = q.xx * a.gx + q.xy * a.gy + q.xz * a.gz;
      const float hy = q.xy * a.gx + q.yy * a.gy + q.yz * a.gz;
      const float hz = q.xz * a.gx + q.yz * a.gy + q.zz * a.gz;
      result[static_cast<std::size_t>(i)] = (a.gx * hx + a.gy * hy + a.gz * hz) / m2;
    }
  });
  return result;
}

}  // namespace lhvis
