// `lhvis cluster DIR`: re-cluster the LH values of an earlier `lhvis analyze DIR` with other
// clustering parameters, without tracing again (LH values from DIR/lh.nrrd, or from the cache).
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>

#include <nlohmann/json.hpp>

#include "cli/analysis_options.hpp"
#include "cli/analyze_outputs.hpp"
#include "cli/classify_outputs.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#include "io/disk_cache.hpp"

namespace lhvis::cli {
namespace {
namespace fs = std::filesystem;

struct ClusterOptions {
  std::string dir;
  ClassifyCliOptions classify;
  RunOptions run;
  int histogramSize = 0;
  bool mirrored = false;
  bool standard = false;
  bool noCache = false;
  std::string cacheDir;
};

void runCluster(const ClusterOptions& o) {
  applyRunOptions(o.run);
  const fs::path dir = o.dir;
  if (!fs::is_directory(dir)) throw InputError(dir, "no such folder (give the output folder of lhvis analyze)");
  const fs::path reportPath = dir / "report.json";
  AnalysisOptions ao = analysisOptionsFromReport(reportPath);
  if (o.histogramSize > 0) ao.histogramSize = o.histogramSize;
  if (o.mirrored) ao.clusterMirrored = true;
  if (o.standard) ao.clusterMirrored = false;
  TerminalProgress progress(!o.run.quiet);
  const TaskContext ctx{&progress, nullptr};
  // The LH values: DIR/lh.nrrd, else the cache through the input volume.
  LhField lh;
  Geometry geometry;
  ValueRange range;
  const std::string input = reportInputPath(reportPath);
  std::unique_ptr<Volume> volume;
  auto loadVolume = [&]() -> const Volume& {
    if (!volume) {
      if (!fs::exists(input)) throw InputError(input, "the input volume of this analysis is gone; it is needed here");
      volume = std::make_unique<Volume>(readVolume(input));
    }
    return *volume;
  };
  AnalysisCliOptions cacheOpts;
  cacheOpts.noCache = o.noCache;
  cacheOpts.cacheDir = o.cacheDir;
  auto cache = openCache(cacheOpts);
  const char* source = "lh.nrrd";
  if (fs::exists(dir / "lh.nrrd")) {
    VectorVolume vv = readVectorVolume(dir / "lh.nrrd", 2);
    geometry = vv.geometry;
    lh.dims = geometry.dims;
    lh.values.resize(static_cast<std::size_t>(geometry.dims.count()));
    std::memcpy(lh.values.data(), vv.data.data(), vv.data.size() * sizeof(float));
  } else {
    const Volume& v = loadVolume();
    AnalysisResult r = analyzeVolume(v, ao, cache.get(), ctx);
    source = r.cacheHits["lh"] ? "the cache" : "a new trace (not in the cache)";
    geometry = v.geometry();
    lh = std::move(r.lh);
  }
  {
    // The value range of the input, as the analysis saw it (histogram bins span it).
    std::ifstream in(reportPath);
    const auto j = nlohmann::json::parse(in);
    range = {j.at("input").at("range").at(0).get<double>(), j.at("input").at("range").at(1).get<double>()};
  }
  if (ao.clusterMirrored && lh.secondDerivative.empty()) {
    const Volume& v = loadVolume();
    const GradientField g = gradientCached(v, ao.lh.derivatives, cache.get(), ctx);
    lh.secondDerivative = secondDerivativeCached(v, g, ao.lh, cache.get(), ctx);
  }
  const int bins = ao.lhBins;
  const LhHistogram full = buildLhHistogram(lh, ao.clusterMirrored, bins, range, ctx);
  const LhHistogram down = downsampleHistogram(full, std::min(ao.histogramSize, bins));
  const auto t0 = std::chrono::steady_clock::now();
  const ClassificationOptions co = toClassificationOptions(o.classify, ao.clusterMirrored, geometry.dims.count(), down.bins);
  const Classification c = classify(lh, full, down, geometry.dims, range.width(), co, ctx);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  writeClassificationOutputs(dir, geometry, full, c, input);
  if (!o.run.quiet) {
    int boundaries = 0;
    for (const auto& ci : c.clusters) boundaries += ci.boundary;
    std::fprintf(stderr, "clustered %s (LH values from %s): %zu clusters (%d boundaries), %zu labels, in %.3f s\n",
                 dir.c_str(), source, c.clusters.size(), boundaries, c.labelInfo.size(), seconds);
  }
}

}  // namespace

void addClusterCommand(CLI::App& app) {
  auto o = std::make_shared<ClusterOptions>();
  CLI::App* cmd = app.add_subcommand("cluster", "Re-cluster the LH values in DIR (from lhvis analyze) with new parameters");
  cmd->add_option("DIR", o->dir, "Output folder of lhvis analyze")->required();
  addClassifyOptions(cmd, o->classify);
  cmd->add_option("--histogram-size", o->histogramSize, "Side of the downsampled histogram (default: as analyzed)")->group("Clustering");
  auto* m = cmd->add_flag("--mirrored", o->mirrored, "Cluster the mirrored LH histogram")->group("Clustering");
  cmd->add_flag("--standard", o->standard, "Cluster the standard LH histogram")->group("Clustering")->excludes(m);
  cmd->add_flag("--no-cache", o->noCache, "Do not use the cache")->group("Analysis");
  cmd->add_option("--cache-dir", o->cacheDir, "Cache folder")->group("Analysis");
  addRunOptions(cmd, o->run);
  cmd->callback([o] { runCluster(*o); });
}

}  // namespace lhvis::cli
