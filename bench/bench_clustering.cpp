// Clustering benchmark (the mean shift issue): mean shift on the downsampled LH histograms of
// tooth, engine and bonsai at 10%, 20% and 30% bandwidth, next to the thesis' figure 5.14 values,
// and in the same run scikit-learn's MeanShift (bin_seeding=True) on the same LH points: all voxels
// of tooth, a random sample of engine. Both sets of cluster centres are listed.
//
// usage: bench_clustering [--data DIR] [--repeats N] [--threads N] [--no-sklearn] [--engine-sample N]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "analysis/classification.hpp"
#include "analysis/pipeline.hpp"
#include "core/parallel.hpp"
#include "bench_support.hpp"
#include "io/volume_io.hpp"

using namespace lhvis;
namespace fs = std::filesystem;

namespace {

double best(int repeats, const std::function<void()>& f) {
  double t = 1e30;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    t = std::min(t, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return t;
}

nlohmann::json runSklearn(const std::vector<float>& points, double bandwidth, int jobs) {
  const fs::path file = fs::temp_directory_path() / "lhvis_bench_lh_points.f32";
  {
    std::ofstream out(file, std::ios::binary);
    out.write(reinterpret_cast<const char*>(points.data()), static_cast<std::streamsize>(points.size() * sizeof(float)));
  }
  const std::string cmd = fmt::format("/usr/bin/python3 {}/bench/peers/sklearn_meanshift.py {} {} {}", LHVIS_SOURCE_DIR,
                                      file.string(), bandwidth, jobs);
  const std::string text = bench::commandOutput(cmd);
  fs::remove(file);
  try {
    return nlohmann::json::parse(text);
  } catch (...) {
    return nlohmann::json::object();
  }
}

}  // namespace

int main(int argc, char** argv) {
  fs::path data = fs::path(LHVIS_SOURCE_DIR) / ".." / "shared" / "data";
  int repeats = 20, threads = 0;
  bool sklearn = true;
  int64_t engineSample = 3000000;  // about a minute of scikit-learn here (200k points took 3.5 s)
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
    if (a == "--data") data = next();
    else if (a == "--repeats") repeats = std::atoi(next().c_str());
    else if (a == "--threads") threads = std::atoi(next().c_str());
    else if (a == "--no-sklearn") sklearn = false;
    else if (a == "--engine-sample") engineSample = std::atoll(next().c_str());
    else {
      std::fprintf(stderr, "unknown argument %s\n", a.c_str());
      return 2;
    }
  }
  if (!fs::is_directory(data)) {
    std::fprintf(stderr, "bench_clustering: %s not found; the benchmark runs on the real scans in ../shared/data\n", data.c_str());
    return 0;
  }
  setThreadCount(threads);
  std::printf("lhvis mean shift benchmark: %d threads, minimum of %d runs (Epanechnikov kernel, path memo on)\n", threadCount(),
              repeats);
  std::printf("thesis figure 5.14 (128x128, AMD Athlon64 X2): about 0.7 s at 10%%, 2.6 s at 30%% bandwidth on average\n\n");
  struct Set {
    const char* name;
    const char* file;
  } sets[] = {{"tooth", "tooth/tooth.nrrd"}, {"engine", "engine/engine_256x256x128_uint8.nhdr"}, {"bonsai", "bonsai/bonsai_256x256x256_uint8.nhdr"}};
  std::printf("%-8s %-6s %10s %10s %10s %10s %9s %22s\n", "data", "size", "10% ms", "20% ms", "30% ms", "clusters", "bins>0",
              "window sums/bin>0");
  for (const auto& s : sets) {
    const Volume v = readVolume(data / s.file);
    AnalysisResult r = analyzeVolume(v, AnalysisOptions{}, nullptr);
    for (int size : {128, 256}) {
      const LhHistogram h = downsampleHistogram(r.histogram, std::min(size, r.histogram.bins));
      const WeightedGrid2D grid = toGrid(h);
      double ms[3];
      std::string counts, sums;
      int64_t nonEmpty = 0;
      for (const double w : grid.weights) nonEmpty += w > 0;
      for (int k = 0; k < 3; ++k) {
        MeanShiftOptions o;
        o.minClusterSide = 0;  // plain mean shift, as measured in docs/performance.md
        o.bandwidth = 0.1 * (k + 1);
        MeanShiftResult res;
        ms[k] = 1000 * best(repeats, [&] { res = meanShift(grid, o); });
        counts += fmt::format("{}{}", k ? "/" : "", res.clusters.size());
        sums += fmt::format("{}{:.2f}", k ? "/" : "", static_cast<double>(res.stats.windowSums) / static_cast<double>(nonEmpty));
      }
      std::printf("%-8s %-6s %10.2f %10.2f %10.2f %10s %9lld %22s\n", s.name, fmt::format("{}^2", h.bins).c_str(), ms[0], ms[1],
                  ms[2], counts.c_str(), static_cast<long long>(nonEmpty), sums.c_str());
    }
    {
      // The one click (thesis 4.4.5): with the analysis and the clustering done, a voxel is traced
      // alone, its bin found and mean shift followed to its cluster. 2000 voxels with a gradient
      // above the homogeneous threshold (the boundary voxels a user clicks on), fixed seed.
      const AnalysisOptions ao;
      const Classification c = classify(r.lh, r.histogram, v.dims(), v.range().width(), ClassificationOptions{});
      const LhTracer tracer(v, r.gradient, ao.lh);
      const float gMin = lhThresholds(ao.lh, v).gradient;
      std::mt19937_64 rng(7);
      std::uniform_int_distribution<int64_t> ui(0, v.dims().x - 1), uj(0, v.dims().y - 1), uk(0, v.dims().z - 1);
      std::vector<double> us;
      while (us.size() < 2000) {
        const int64_t i = ui(rng), j = uj(rng), k = uk(rng);
        if (r.gradient.at(i, j, k).magnitude < gMin) continue;
        const auto t0 = std::chrono::steady_clock::now();
        const int cl = clusterOfVoxel(c, r.histogram, tracer, r.lh.secondDerivative, i, j, k);
        us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
        if (cl < -1) std::printf("?");  // keeps the call
      }
      std::sort(us.begin(), us.end());
      std::printf("  %s one click (trace + bin + mean shift to the cluster), 2000 boundary voxels: median %.1f us, "
                  "99th percentile %.1f us, max %.1f us\n",
                  s.name, us[us.size() / 2], us[us.size() * 99 / 100], us.back());
    }
    if (!sklearn || std::string(s.name) == "bonsai") continue;
    // scikit-learn on the same LH points, at the 20% bandwidth in intensity units.
    std::vector<float> points;
    const std::size_t n = r.lh.values.size();
    std::vector<std::size_t> pick;
    if (std::string(s.name) == "tooth" || engineSample >= static_cast<int64_t>(n)) {
      for (std::size_t i = 0; i < n; ++i) pick.push_back(i);
    } else {
      std::mt19937_64 rng(1);
      std::uniform_int_distribution<std::size_t> u(0, n - 1);
      for (int64_t i = 0; i < engineSample; ++i) pick.push_back(u(rng));
    }
    for (std::size_t i : pick) {
      points.push_back(r.lh.values[i].low);
      points.push_back(r.lh.values[i].high);
    }
    const LhHistogram h = downsampleHistogram(r.histogram, std::min(ClassificationOptions{}.histogramSize, r.histogram.bins));
    MeanShiftOptions o;
    o.minClusterSide = 0;  // plain mean shift, as measured in docs/performance.md
    const MeanShiftResult ours = meanShift(toGrid(h), o);
    const double bwIntensity = ours.bandwidthBins * h.binWidth();
    const double oursMs = 1000 * best(repeats, [&] { meanShift(toGrid(h), o); });
    const nlohmann::json sk = runSklearn(points, bwIntensity, threadCount());
    std::printf("\n  %s, 20%% bandwidth = %.1f intensity units: lhvis %.2f ms on the 128^2 histogram of all %zu voxels;\n",
                s.name, bwIntensity, oursMs, n);
    if (sk.contains("seconds")) {
      std::printf("  scikit-learn MeanShift(bin_seeding=True, n_jobs=%d) %.1f s on %lld points: lhvis is %.0fx faster\n",
                  threadCount(), sk["seconds"].get<double>(), sk["points"].get<long long>(),
                  sk["seconds"].get<double>() * 1000 / oursMs);
    } else {
      std::printf("  scikit-learn unavailable (install python3-sklearn)\n");
    }
    std::printf("  lhvis modes (L, H):");
    for (const auto& c : ours.clusters) std::printf(" (%.0f, %.0f)", h.center(c.mode.x - 0.5), h.center(c.mode.y - 0.5));
    std::printf("\n  sklearn centres (L, H):");
    if (sk.contains("centers"))
      for (const auto& c : sk["centers"]) std::printf(" (%.0f, %.0f)", c[0].get<double>(), c[1].get<double>());
    std::printf("\n\n");
  }
  return 0;
}
