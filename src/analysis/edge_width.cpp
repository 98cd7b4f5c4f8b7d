#include "analysis/edge_width.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <optional>
#include <vector>

#include <fmt/format.h>

#include "analysis/derivatives.hpp"
#include "analysis/lh.hpp"
#include "core/memory.hpp"
#include "core/normal.hpp"
#include "core/parallel.hpp"

namespace lhvis {
namespace {

// w of a Gaussian step of sigma s (voxels), centred between two samples (edge_width.hpp).
double stepWidthRatio(double s) {
  return 1.0 / (std::sqrt(2 * std::numbers::pi) * (2 * normalCdf(1 / (2 * s)) - 1));
}

constexpr double kSmallestSigma = 0.02;  // stepWidthRatio is a sharp step's to 1e-300 below
constexpr int kThresholdBins = 4096;

// The first bin of counts' top `wanted` entries (bins from the top down until they hold that many).
int firstBinOfTop(const std::vector<uint64_t>& counts, double wanted) {
  int first = static_cast<int>(counts.size()) - 1;
  for (uint64_t above = counts.back(); first > 0 && static_cast<double>(above) < wanted;)
    above += counts[static_cast<std::size_t>(--first)];
  return first;
}

// The lower median: a value of the multiset, whatever order the threads left it in. v non-empty.
double lowerMedian(std::vector<double>& v) {
  auto mid = v.begin() + static_cast<std::ptrdiff_t>((v.size() - 1) / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// One axis' w samples: the strongest edges across it (edge_width.hpp's rule), in the block of
// dims d at f (strides 1, sy, sz), whose differences are at most `largest` (its value range).
template <class T>
std::vector<double> edgeSamples(const T* f, const Dims& d, int64_t sy, int64_t sz, double largest, const Vec3d& spacing,
                                int axis) {
  const int64_t n[3] = {d.x, d.y, d.z};
  const int64_t stride[3] = {1, sy, sz};
  const int64_t na = n[axis], sa = stride[axis];
  std::vector<double> out;
  if (na < 4 || !(largest > 0) || !std::isfinite(largest)) return out;
  auto value = [&](int64_t i) { return static_cast<double>(f[i]); };
  // Calls body(state, p, i, difference) for every forward difference along the axis, slices
  // (z) in fixed chunks, each with a State of its own; returns the states in chunk order.
  auto forEachDifference = [&]<class State>(State init, auto&& body) {
    std::vector<State> states(static_cast<std::size_t>(chunkCount(0, d.z, 1)), init);
    parallelForChunks(0, d.z, 1, [&](int64_t c, int64_t z0, int64_t z1) {
      State& st = states[static_cast<std::size_t>(c)];
      const int64_t x1 = axis == 0 ? d.x - 1 : d.x, y1 = axis == 1 ? d.y - 1 : d.y;
      for (int64_t z = z0; z < (axis == 2 ? std::min(z1, d.z - 1) : z1); ++z)
        for (int64_t y = 0; y < y1; ++y) {
          const int64_t row = y * sy + z * sz;
          for (int64_t x = 0; x < x1; ++x) {
            const int64_t p[3] = {x, y, z};
            body(st, p, row + x, value(row + x + sa) - value(row + x));
          }
        }
    });
    return states;
  };
  // The threshold: the top kEdgeQuantile of |differences|, to 1/kThresholdBins of the range.
  std::vector<uint64_t> counts(kThresholdBins, 0);
  const double toBin = kThresholdBins / largest;
  for (const std::vector<uint64_t>& c :
       forEachDifference(std::vector<uint64_t>(), [&](std::vector<uint64_t>& h, const int64_t*, int64_t, double diff) {
         if (h.empty()) h.assign(kThresholdBins, 0);
         const double a = std::abs(diff);
         if (!(a <= largest)) return;  // not a number (the readers refuse those; the library may not)
         ++h[static_cast<std::size_t>(std::min(kThresholdBins - 1, static_cast<int>(a * toBin)))];
       }))
    for (std::size_t b = 0; b < c.size(); ++b) counts[b] += c[b];
  uint64_t total = 0;
  for (uint64_t c : counts) total += c;
  const int first = firstBinOfTop(counts, kEdgeQuantile * static_cast<double>(total));
  const double threshold = std::max(largest * first / kThresholdBins, std::numeric_limits<double>::min());

  const double norm = std::sqrt(2 * std::numbers::pi);
  const auto samples = forEachDifference(std::vector<double>(), [&](std::vector<double>& found, const int64_t* p, int64_t i,
                                                                     double diff) {
    const double peak = std::abs(diff);
    const int64_t j = p[axis];
    if (!(peak >= threshold && peak <= largest) || j < 1 || j + 2 >= na) return;
    // A local maximum along the axis.
    if (std::abs(value(i) - value(i - sa)) > peak || std::abs(value(i + 2 * sa) - value(i + sa)) >= peak) return;
    // Across this axis: the gradient's other components (per mm) are small beside this one, so
    // that the edge's profile along the axis is not widened by its tilt.
    for (int b = 0; b < 3; ++b) {
      if (b == axis) continue;
      if (p[b] < 1 || p[b] + 1 >= n[b]) return;
      if (std::abs(value(i + stride[b]) - value(i - stride[b])) / (2 * spacing[b]) >= kEdgeDominance * peak / spacing[axis])
        return;
    }
    // The monotone run around the peak, down to a tenth of it on each side.
    const double sign = diff > 0 ? 1 : -1;
    auto part = [&](int64_t k) { return sign * (value(i + (k + 1) * sa) - value(i + k * sa)) >= 0.1 * peak; };
    int64_t lo = -1, steps = 0;  // offsets from i, in differences
    while (j + lo >= 0 && part(lo)) {
      if (++steps > kEdgeRunSteps) return;
      --lo;
    }
    if (j + lo < 0) return;  // the run reaches the border
    int64_t hi = 1;
    steps = 0;
    while (j + hi + 1 < na && part(hi)) {
      if (++steps > kEdgeRunSteps) return;
      ++hi;
    }
    if (j + hi + 1 >= na) return;
    const double rise = std::abs(value(i + hi * sa) - value(i + (lo + 1) * sa));
    if (!std::isfinite(rise)) return;
    found.push_back(rise / (peak * norm));
  });
  for (const std::vector<double>& found : samples) out.insert(out.end(), found.begin(), found.end());
  return out;
}

}  // namespace

double edgeWidthSigma(double w) {
  if (!(w > stepWidthRatio(kSmallestSigma))) return 0;
  double lo = kSmallestSigma, hi = 16;
  if (w >= stepWidthRatio(hi)) return hi;
  for (int k = 0; k < 60; ++k) {
    const double mid = 0.5 * (lo + hi);
    (stepWidthRatio(mid) < w ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

std::pair<int64_t, int64_t> edgeWidthBlock(const Dims& d) {
  const int64_t slice = std::max<int64_t>(1, d.x * d.y);
  const int64_t slices = std::min(d.z, std::clamp<int64_t>((int64_t{1} << 22) / slice, 24, 64));
  const int64_t z0 = (d.z - slices) / 2;
  return {z0, z0 + slices};
}

EdgeColumns edgeWidthColumns(const Dims& d) {
  EdgeColumns c;
  c.nx = std::min(d.x, kEdgeBlockSide), c.ny = std::min(d.y, kEdgeBlockSide);
  c.x0 = (d.x - c.nx) / 2, c.y0 = (d.y - c.ny) / 2;
  return c;
}

EdgeWidths measureEdgeWidths(const Volume& v, int64_t z0, int64_t z1) {
  EdgeWidths w;
  const Dims& whole = v.dims();
  z0 = std::clamp<int64_t>(z0, 0, whole.z), z1 = std::clamp<int64_t>(z1, z0, whole.z);
  const EdgeColumns c = edgeWidthColumns(whole);
  const int64_t cx = c.nx, cy = c.ny, x0 = c.x0, y0 = c.y0;
  const Dims block{cx, cy, z1 - z0};
  if (block.count() == 0) return w;
  const int64_t sy = whole.x, sz = whole.x * whole.y;
  dispatchVoxelType(v.type(), [&](auto tag) {
    using T = decltype(tag);
    const T* f = v.data<T>() + z0 * sz + y0 * sy + x0;
    // The block's value range, which bounds every difference in it.
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (int64_t z = 0; z < block.z; ++z)
      for (int64_t y = 0; y < block.y; ++y)
        for (int64_t x = 0; x < block.x; ++x) {
          const double value = static_cast<double>(f[z * sz + y * sy + x]);
          lo = std::min(lo, value), hi = std::max(hi, value);
        }
    for (int a = 0; a < 3; ++a) {
      std::vector<double> s = edgeSamples(f, block, sy, sz, hi - lo, v.geometry().spacing, a);
      w.edges[static_cast<std::size_t>(a)] = static_cast<int64_t>(s.size());
      if (s.empty()) continue;
      w.sigma[static_cast<std::size_t>(a)] = edgeWidthSigma(lowerMedian(s));
    }
  });
  return w;
}

bool needsEdgeWidths(const DerivativeOptions& o, const Vec3d& spacing) {
  const double lo = std::min({spacing.x, spacing.y, spacing.z}), hi = std::max({spacing.x, spacing.y, spacing.z});
  return o.kernel == DerivativeKernel::Gaussian && o.units == KernelUnits::Auto && hi > lo * (1 + 1e-6);
}

DerivativeOptions matchedKernel(const DerivativeOptions& o, const Vec3d& spacing, const EdgeWidths& w) {
  if (!needsEdgeWidths(o, spacing)) return o;
  DerivativeOptions m = o;
  m.axisScale = matchedAxisScale(w, spacing);
  return m;
}

DerivativeOptions matchedKernel(const Volume& v, const DerivativeOptions& o) {
  if (!needsEdgeWidths(o, v.geometry().spacing)) return o;
  const auto [z0, z1] = edgeWidthBlock(v.dims());
  return matchedKernel(o, v.geometry().spacing, measureEdgeWidths(v, z0, z1));
}

bool axisMeasured(const EdgeWidths& w, int axis) {
  const auto a = static_cast<std::size_t>(axis);
  return w.edges[a] >= kMinEdgeSamples && w.sigma[a] >= kMeasurableSigma;
}

bool axisSharp(const EdgeWidths& w, int axis) {
  const auto a = static_cast<std::size_t>(axis);
  return w.edges[a] >= kMinEdgeSamples && w.sigma[a] < kMeasurableSigma;
}

Vec3d matchedAxisScale(const EdgeWidths& w, const Vec3d& spacing) {
  const Vec3d none{1, 1, 1};
  double widest = 0;
  for (int a = 0; a < 3; ++a) {
    if (!axisMeasured(w, a) && !axisSharp(w, a)) return none;
    if (axisMeasured(w, a)) widest = std::max(widest, w.sigma[static_cast<std::size_t>(a)]);
  }
  if (widest < kResolvedSigma) return none;
  const double smallest = std::min({spacing.x, spacing.y, spacing.z});
  Vec3d scale = none;
  for (int a = 0; a < 3; ++a) {
    // A sharp axis beside a resolved one counts as width 0: the kernel in mm along it.
    const double sigma = axisMeasured(w, a) ? w.sigma[static_cast<std::size_t>(a)] : 0.0;
    const double f = std::clamp(sigma / widest, smallest / spacing[a], 1.0);
    scale[a] = f > kScaleTolerance ? 1.0 : f;
  }
  return scale;
}

double matchedTailCut(const EdgeWidths& w, const DerivativeOptions& matched, double requested) {
  std::optional<double> sharpest;
  for (int a = 0; a < 3; ++a) {
    if (matched.axisScale[a] == 1.0) continue;
    const double sigma = axisMeasured(w, a) ? w.sigma[static_cast<std::size_t>(a)] : 0.0;  // sharp: 0
    sharpest = sharpest ? std::min(*sharpest, sigma) : sigma;
  }
  return sharpest ? spreadTailCut(*sharpest, requested) : requested;
}

std::string matchedTailNote(const LhOptions& applied, double requested) {
  if (!applied.tails() || applied.tailRelativeThreshold == requested) return {};
  return fmt::format("the faint tails' cut {:.3g}, following the edges' width across the slices the matched kernel narrowed "
                     "(--no-kernel-from-spread: {:.3g})",
                     applied.tailRelativeThreshold, requested);
}

std::string matchedKernelNote(const DerivativeOptions& applied, const Vec3d& spacing) {
  if (applied.kernel != DerivativeKernel::Gaussian || applied.units != KernelUnits::Auto || applied.axisScale == Vec3d{1, 1, 1})
    return {};
  return fmt::format("the derivative kernel's sigma per axis: {:.3g}, {:.3g}, {:.3g} voxels, matched to the edges' widths "
                     "(--kernel-units voxels: {:.3g} on every axis)",
                     applied.forAxis(spacing, 0).sigma, applied.forAxis(spacing, 1).sigma, applied.forAxis(spacing, 2).sigma,
                     applied.sigma);
}

namespace {
constexpr int64_t kThinWallSteps = 3;
constexpr double kThinWallFraction = 0.3;
constexpr double kStairRise = 0.1;  // above the noise of the derivative (0.03 of the peak at the suite's loudest)
PointSpread pointSpreadOfBlock(const Volume& block);
}  // namespace

PointSpread measurePointSpread(const Volume& v, int64_t z0, int64_t z1) {
  const Dims& whole = v.dims();
  z0 = std::clamp<int64_t>(z0, 0, whole.z), z1 = std::clamp<int64_t>(z1, z0, whole.z);
  const EdgeColumns c = edgeWidthColumns(whole);
  if (c.nx < 4 || c.ny < 4 || z1 - z0 < 4) return {};
  if (z0 == 0 && z1 == whole.z && c.nx == whole.x && c.ny == whole.y) return pointSpreadOfBlock(v);
  return pointSpreadOfBlock(edgeBlockVolume(v, z0, z1));
}

Volume edgeBlockVolume(const Volume& v, int64_t z0, int64_t z1) {
  const Dims& whole = v.dims();
  z0 = std::clamp<int64_t>(z0, 0, whole.z), z1 = std::clamp<int64_t>(z1, z0, whole.z);
  const EdgeColumns c = edgeWidthColumns(whole);
  Geometry bg = v.geometry();
  bg.dims = Dims{std::max<int64_t>(c.nx, 1), std::max<int64_t>(c.ny, 1), std::max<int64_t>(z1 - z0, 1)};
  Volume block(bg, v.type());
  const std::size_t tb = voxelSize(v.type());
  for (int64_t z = z0; z < z1; ++z)
    for (int64_t y = 0; y < c.ny; ++y)
      std::memcpy(block.mutableBytes() + static_cast<std::size_t>(((z - z0) * c.ny + y) * c.nx) * tb,
                  v.bytes() + static_cast<std::size_t>(whole.index(c.x0, c.y0 + y, z)) * tb, static_cast<std::size_t>(c.nx) * tb);
  return block;
}

namespace {

PointSpread pointSpreadOfBlock(const Volume& v) {
  PointSpread out;
  const Dims d = v.dims();
  const int64_t n = d.count();
  // Differentiated by the Gaussian of kSpreadKernelSigma (the smoothed values' rise over a run is
  // the sum of these derivatives along it).
  DerivativeOptions k;
  k.kernel = DerivativeKernel::Gaussian, k.sigma = kSpreadKernelSigma, k.units = KernelUnits::Voxels;
  const Kernel1D s0 = derivativeKernel(k, 0), s1 = derivativeKernel(k, 1);
  UninitVector<float> dx, dy, dz;
  resizeLarge(dx, static_cast<std::size_t>(n)), resizeLarge(dy, static_cast<std::size_t>(n)), resizeLarge(dz, static_cast<std::size_t>(n));
  std::vector<SeparableOutput> outputs{{s1, s0, s0, 1.0f, dx.data(), 1}, {s0, s1, s0, 1.0f, dy.data(), 1},
                                       {s0, s0, s1, 1.0f, dz.data(), 1}};
  applySeparable(v, outputs, TaskContext{}, "point spread");
  const float* der[3] = {dx.data(), dy.data(), dz.data()};
  const int64_t len[3] = {d.x, d.y, d.z}, stride[3] = {1, d.x, d.x * d.y};
  const double norm = std::sqrt(2 * std::numbers::pi);
  // sigma_e without the kernel, in quadrature.
  auto withoutKernel = [](double se) { return std::sqrt(std::max(se * se - kSpreadKernelSigma * kSpreadKernelSigma, 0.0)); };
  std::vector<double> pooled;
  for (int a = 0; a < 3; ++a) {
    const float* da = der[a];
    const int64_t na = len[a], sa = stride[a];
    if (na < 4) continue;
    // The threshold: the top kEdgeQuantile of |d| along this axis (at least kSpreadMinCandidates),
    // to 1/kThresholdBins of the largest |d|, from per-chunk counts (deterministic).
    double largest = 0;
    for (int64_t i = 0; i < n; ++i) largest = std::max(largest, static_cast<double>(std::abs(da[i])));
    if (!(largest > 0) || !std::isfinite(largest)) continue;
    const double toBin = kThresholdBins / largest;
    std::vector<std::vector<uint64_t>> parts(static_cast<std::size_t>(chunkCount(0, d.z, 1)));
    parallelForChunks(0, d.z, 1, [&](int64_t chunk, int64_t za, int64_t zb) {
      std::vector<uint64_t>& h = parts[static_cast<std::size_t>(chunk)];
      h.assign(kThresholdBins, 0);
      for (int64_t i = za * d.x * d.y; i < zb * d.x * d.y; ++i) {
        const double m = std::abs(da[i]);
        if (m <= largest) ++h[static_cast<std::size_t>(std::min(kThresholdBins - 1, static_cast<int>(m * toBin)))];  // not NaN
      }
    });
    std::vector<uint64_t> counts(kThresholdBins, 0);
    for (const std::vector<uint64_t>& h : parts)
      for (std::size_t b = 0; b < h.size(); ++b) counts[b] += h[b];
    const int first =
        firstBinOfTop(counts, std::max(kEdgeQuantile * static_cast<double>(n), static_cast<double>(kSpreadMinCandidates)));
    const float threshold = std::max(static_cast<float>(largest * first / kThresholdBins), std::numeric_limits<float>::min());
    std::vector<std::vector<double>> found(static_cast<std::size_t>(chunkCount(0, d.z, 1)));
    parallelForChunks(0, d.z, 1, [&](int64_t chunk, int64_t za, int64_t zb) {
      std::vector<double>& ratios = found[static_cast<std::size_t>(chunk)];
      for (int64_t z = za; z < zb; ++z)
        for (int64_t y = 0; y < d.y; ++y)
          for (int64_t x = 0; x < d.x; ++x) {
            const int64_t i = (z * d.y + y) * d.x + x;
            const double peak = std::abs(da[i]);
            if (!(peak >= threshold)) continue;
            const int64_t p[3] = {x, y, z};
            const int64_t j = p[a];
            if (j < 1 || j + 1 >= na) continue;
            const double before = std::abs(da[i - sa]), after = std::abs(da[i + sa]);
            if (before > peak || after > peak) continue;  // a local maximum along the axis
            double others = 0;
            for (int b = 0; b < 3; ++b)
              if (b != a) others += static_cast<double>(der[b][i]) * der[b][i];
            if (!(std::sqrt(others) < kEdgeDominance * peak)) continue;
            // The run down to a tenth of the peak on each side. One that rises again, by more than
            // kStairRise of the peak over the least derivative of the same sign on the way, holds
            // a second edge of the same sign (a layer a few voxels thick: two steps up, which the
            // run would read as one wide edge) and is left out.
            const double sign = da[i] > 0 ? 1 : -1;
            bool stair = false;
            auto runEnd = [&](int64_t step) {
              int64_t t = step;
              double least = peak;
              for (; j + t > 0 && j + t < na - 1 && std::abs(t) < kSpreadRunSteps && std::abs(da[i + t * sa]) >= 0.1 * peak; t += step) {
                const double m = sign * da[i + t * sa];
                if (m >= 0.1 * peak && m > least + kStairRise * peak) stair = true;  // of the same sign
                least = std::min(least, m);
              }
              return t;
            };
            const int64_t lo = runEnd(-1), hi = runEnd(1);
            if (stair) continue;
            if (lo <= -kSpreadRunSteps || hi >= kSpreadRunSteps || j + lo <= 0 || j + hi >= na - 1) continue;
            if (!(before > 0 && after > 0)) continue;
            // A thin wall: the derivative of the opposite sign within kThinWallSteps past either
            // end of the run, above kThinWallFraction of the peak (the wall's other edge).
            {
              bool wall = false;
              for (int64_t t = 0; t < kThinWallSteps && !wall; ++t) {
                if (j + lo - t >= 0 && -sign * da[i + (lo - t) * sa] > kThinWallFraction * peak) wall = true;
                if (j + hi + t < na && -sign * da[i + (hi + t) * sa] > kThinWallFraction * peak) wall = true;
              }
              if (wall) continue;
            }
            const double curvature = std::log(before) + std::log(after) - 2 * std::log(peak);
            if (!(curvature < 0)) continue;
            const double s2 = -1 / curvature;
            const double centre = 0.5 * (std::log(after) - std::log(before)) * s2;
            const double truePeak = peak * std::exp(centre * centre / (2 * s2));
            double rise = 0;  // the trapezoids of the derivative over the run
            for (int64_t t = lo; t < hi; ++t) rise += 0.5 * (static_cast<double>(da[i + t * sa]) + da[i + (t + 1) * sa]);
            rise = std::abs(rise);
            const double r = rise / (norm * truePeak);
            if (std::isfinite(r)) ratios.push_back(r);
          }
    });
    std::vector<double> all;
    for (const std::vector<double>& f : found) all.insert(all.end(), f.begin(), f.end());
    pooled.insert(pooled.end(), all.begin(), all.end());
    out.edges[static_cast<std::size_t>(a)] = static_cast<int64_t>(all.size());
    if (static_cast<int64_t>(all.size()) >= kMinEdgeSamples) out.axis[static_cast<std::size_t>(a)] = withoutKernel(lowerMedian(all));
  }
  if (static_cast<int64_t>(pooled.size()) < kMinEdgeSamples) return out;
  const double m = withoutKernel(lowerMedian(pooled));
  out.sigma = m >= kMeasurableSpread ? m : 0;
  return out;
}

}  // namespace

double spreadKernelSigma(double s, double requested) {
  return s > kSpreadTolerance * requested ? std::min(s, kSpreadLargestSigma) : requested;
}

double spreadTailCut(double s, double requested) {
  if (s >= kSpreadSharp) return requested;
  const double f = std::clamp((kSpreadSharp - s) / (kSpreadSharp - kSpreadSharpest), 0.0, 1.0);
  return std::max(requested, requested + f * (kSpreadSharpestCut - requested));
}

}  // namespace lhvis
