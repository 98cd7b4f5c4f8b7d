// Mean shift on LH-like histograms (128^2 and 256^2, bandwidths 0.1 / 0.2 / 0.3 of the side, both
// kernels), with the plain reference and a thesis-style loop (continuous ascent, O(h^2) window loop,
// the thesis' bin memo) as peers measured in the same run; connected components on a 256^3
// label volume; and the automatic function's balanced visibility on a full 64^3 probe (the
// largest, that of any volume above 64^3) with a hidden inner boundary to lift, next to one
// measurement of the picture's shares (what each of its iterations costs).
//
//   ./build/release/bench/bench_mean_shift --benchmark_min_time=0.2 --benchmark_repetitions=5
//   (add --benchmark_report_aggregates_only=true for the statistics alone)
//
// The machine is shared: compare the "_min" rows, and ratios within one run.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#include "../tests/lh_like_histogram.hpp"
#include "../tests/reference_mean_shift.hpp"
#include "analysis/components.hpp"
#include "analysis/mean_shift.hpp"
#include "core/parallel.hpp"
#include "tf/visibility_balance.hpp"

namespace lhvis {
namespace {

const WeightedGrid2D& histogram(int size) {
  static const WeightedGrid2D h128 = test::makeLhLikeHistogram({128, 4e6});
  static const WeightedGrid2D h256 = test::makeLhLikeHistogram({256, 1.6e7});
  return size == 128 ? h128 : h256;
}

double minimum(const std::vector<double>& v) { return *std::min_element(v.begin(), v.end()); }

// Args: side, bandwidth in percent of the side, kernel (0 Epanechnikov, 1 normal).
void BM_MeanShift(benchmark::State& state) {
  const WeightedGrid2D& g = histogram(static_cast<int>(state.range(0)));
  MeanShiftOptions o;
  o.minClusterSide = 0;  // plain mean shift, as measured in docs/performance.md
  o.bandwidth = static_cast<double>(state.range(1)) / 100.0;
  o.kernel = state.range(2) == 0 ? MeanShiftKernel::Epanechnikov : MeanShiftKernel::Normal;
  MeanShiftResult r;
  for (auto _ : state) {
    r = meanShift(g, o);
    benchmark::DoNotOptimize(r.clusters.data());
  }
  state.counters["clusters"] = static_cast<double>(r.clusters.size());
  state.counters["windowSums"] = static_cast<double>(r.stats.windowSums);
  // Window sums per non-empty bin: what the memo leaves of the ascents (the first step of every
  // bin comes from the sweep and is not counted).
  const auto bins = static_cast<double>(std::count_if(g.weights.begin(), g.weights.end(), [](double w) { return w > 0; }));
  state.counters["sumsPerBin"] = static_cast<double>(r.stats.windowSums) / bins;
  state.SetLabel(std::string(toString(o.kernel)));
}
BENCHMARK(BM_MeanShift)
    ->ArgsProduct({{128, 256}, {10, 20, 30}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->ComputeStatistics("min", minimum);

void BM_ReferenceMeanShift(benchmark::State& state) {
  const WeightedGrid2D& g = histogram(128);
  const auto kernel = state.range(0) == 0 ? MeanShiftKernel::Epanechnikov : MeanShiftKernel::Normal;
  for (auto _ : state) {
    auto r = test::referenceMeanShift(g, kernel, 0.2 * 128);
    benchmark::DoNotOptimize(r.modes.data());
  }
  state.SetLabel(std::string(toString(kernel)) + ", 128^2, bandwidth 0.2");
}
BENCHMARK(BM_ReferenceMeanShift)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

// The thesis' method as written (4.3): a continuous ascent per non-empty bin, each step a loop over
// the bins of the window's bounding square, stopped early when it enters a bin that an earlier
// ascent passed through (whose mode it then takes). Epanechnikov only.
void BM_ThesisStyleMemo(benchmark::State& state) {
  const WeightedGrid2D& g = histogram(static_cast<int>(state.range(0)));
  const int w = g.width, h = g.height;
  const double hb = 0.2 * std::max(w, h), h2 = hb * hb;
  for (auto _ : state) {
    std::vector<int> modeOf(g.weights.size(), -1), path;
    std::vector<std::pair<double, double>> modes;
    for (int b = 0; b < w * h; ++b) {
      if (!(g.weights[static_cast<std::size_t>(b)] > 0) || modeOf[static_cast<std::size_t>(b)] >= 0) continue;
      double x = b % w, y = b / w;
      path.clear();
      int found = -1;
      for (int it = 0; it < 1000; ++it) {
        const int cell = static_cast<int>(std::lround(y)) * w + static_cast<int>(std::lround(x));
        if (modeOf[static_cast<std::size_t>(cell)] >= 0) {
          found = modeOf[static_cast<std::size_t>(cell)];
          break;
        }
        path.push_back(cell);
        double s0 = 0, sx = 0, sy = 0;
        for (int j = std::max(0, static_cast<int>(std::ceil(y - hb))); j <= std::min(h - 1, static_cast<int>(std::floor(y + hb))); ++j)
          for (int i = std::max(0, static_cast<int>(std::ceil(x - hb))); i <= std::min(w - 1, static_cast<int>(std::floor(x + hb))); ++i) {
            const double v = g.weights[static_cast<std::size_t>(j) * w + i];
            if (v > 0 && (i - x) * (i - x) + (j - y) * (j - y) <= h2) {
              s0 += v;
              sx += v * i;
              sy += v * j;
            }
          }
        const double mx = sx / s0, my = sy / s0, step = std::hypot(mx - x, my - y);
        x = mx;
        y = my;
        if (step < 1e-3) break;
      }
      if (found < 0) {
        found = static_cast<int>(modes.size());
        modes.emplace_back(x, y);
      }
      for (int c : path) modeOf[static_cast<std::size_t>(c)] = found;
    }
    benchmark::DoNotOptimize(modes.data());
  }
  state.SetLabel("epanechnikov, bandwidth 0.2");
}
BENCHMARK(BM_ThesisStyleMemo)->Arg(128)->Arg(256)->Unit(benchmark::kMillisecond)->UseRealTime()->ComputeStatistics("min", minimum);

// A 256^3 label volume like a classified CT: three labels in balls and shells, two balls of one
// label apart in space, and about 0.5% of voxels as scattered single-voxel fragments.
const std::vector<uint16_t>& labelVolume() {
  static const std::vector<uint16_t> v = [] {
    const Dims d{256, 256, 256};
    std::vector<uint16_t> l(static_cast<std::size_t>(d.count()), 0);
    for (int64_t z = 0; z < d.z; ++z)
      for (int64_t y = 0; y < d.y; ++y)
        for (int64_t x = 0; x < d.x; ++x) {
          auto r = [&](double cx, double cy, double cz) { return std::hypot(x - cx, y - cy, z - cz); };
          uint16_t v0 = 0;
          const double rc = r(128, 128, 128);
          if (rc < 100 && rc > 90) v0 = 1;                 // a shell
          if (r(80, 128, 128) < 30 || r(176, 128, 128) < 30) v0 = 2;  // two balls of one label
          if (r(128, 60, 128) < 20) v0 = 3;
          const std::size_t i = static_cast<std::size_t>(d.index(x, y, z));
          if (test::hashUniform(9, i) < 0.005) v0 = static_cast<uint16_t>(1 + (i % 3));
          l[i] = v0;
        }
    return l;
  }();
  return v;
}

void BM_Components256(benchmark::State& state) {
  const auto& l = labelVolume();
  ComponentOptions o;
  o.minVoxels = state.range(0);
  ComponentLabels r;
  for (auto _ : state) {
    r = splitComponents({256, 256, 256}, l, o);
    benchmark::DoNotOptimize(r.labels.data());
  }
  state.counters["labels"] = static_cast<double>(r.sourceLabel.size() - 1);
  state.SetLabel("256^3, min voxels " + std::to_string(state.range(0)));
}
BENCHMARK(BM_Components256)->Arg(8)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime()->ComputeStatistics("min", minimum);

// A 64^3 probe: a large outer shell (cluster 0), a middle shell (1) and a small inner ball (2)
// behind both, as skin, bone and a small structure inside.
const VisibilityProbe& probe64(std::vector<double>& voxels) {
  static std::vector<double> counts(3, 0);
  static const VisibilityProbe p = [] {
    VisibilityProbe q;
    q.dims = {64, 64, 64};
    const auto n = static_cast<std::size_t>(q.dims.count());
    q.cluster.assign(n, -1);
    q.weight.assign(n, 1.0f);
    for (int64_t z = 0; z < 64; ++z)
      for (int64_t y = 0; y < 64; ++y)
        for (int64_t x = 0; x < 64; ++x) {
          const double r = std::hypot(x - 31.5, y - 31.5, z - 31.5);
          const int c = r >= 26 && r < 30 ? 0 : r >= 14 && r < 17 ? 1 : r < 4 ? 2 : -1;
          if (c < 0) continue;
          const auto i = static_cast<std::size_t>(q.dims.index(x, y, z));
          q.cluster[i] = c;
          q.weight[i] = static_cast<float>(0.5 + 0.5 * test::hashUniform(3, i));  // gradient weights
          ++counts[static_cast<std::size_t>(c)];
        }
    return q;
  }();
  voxels = counts;
  return p;
}

void BM_VisibilityShares64(benchmark::State& state) {
  std::vector<double> voxels;
  const VisibilityProbe& p = probe64(voxels);
  for (auto _ : state) benchmark::DoNotOptimize(visibilityShares(p, {0.06f, 0.6f, 0.06f}).data());
  state.SetLabel("64^3 probe, 3 clusters");
}
BENCHMARK(BM_VisibilityShares64)->Unit(benchmark::kMillisecond)->UseRealTime()->ComputeStatistics("min", minimum);

void BM_BalanceVisibility64(benchmark::State& state) {
  std::vector<double> voxels;
  const VisibilityProbe& p = probe64(voxels);
  std::vector<float> opacity;
  for (auto _ : state) {
    opacity = {0.06f, 0.6f, 0.06f};
    balanceVisibility(p, voxels, {true, true, true}, opacity);
    benchmark::DoNotOptimize(opacity.data());
  }
  state.counters["inner_opacity"] = opacity[2];
  state.SetLabel("64^3 probe, 3 clusters, the inner one lifted");
}
BENCHMARK(BM_BalanceVisibility64)->Unit(benchmark::kMillisecond)->UseRealTime()->ComputeStatistics("min", minimum);

}  // namespace
}  // namespace lhvis

// --threads=N limits the worker threads (default: all). With --threads=1 the CPU column is the
// whole work, which a loaded machine distorts less than the wall time.
int main(int argc, char** argv) {
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--threads=", 0) == 0) lhvis::setThreadCount(std::stoi(a.substr(10)));
    else args.push_back(argv[i]);
  }
  int n = static_cast<int>(args.size());
  benchmark::Initialize(&n, args.data());
  if (benchmark::ReportUnrecognizedArguments(n, args.data())) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
