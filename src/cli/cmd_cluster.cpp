// `lhvis cluster DIR`: re-cluster the LH values of an earlier `lhvis analyze DIR` with other
// clustering parameters, without tracing again (LH values from DIR/lh.nrrd, or from the cache).
#include <cstdio>

#include "cli/analysis_options.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#include "session/session.hpp"

namespace lhvis::cli {
namespace {
namespace fs = std::filesystem;

struct ClusterOptions {
  std::string dir;
  ClassifyCliOptions classify;
  RunOptions run;
  FlagNames flags;
  int histogramSize = 0;
  bool mirrored = false;
  bool standard = false;
  bool noCache = false;
  std::string cacheDir;
};

void runCluster(const ClusterOptions& o) {
  applyRunOptions(o.run);
  ClassificationOptions co = toClassificationOptions(o.classify);
  TerminalProgress progress(!o.run.quiet);
  const TaskContext ctx{&progress, nullptr};
  Session session = Session::openAnalysisFolder(o.dir, openCache(o.noCache, o.cacheDir), ctx);
  // The folder's histogram side and kind unless the flags say otherwise.
  // 0 (the default) means the folder's; anything else is validated as given.
  co.histogramSize = o.histogramSize != 0 ? o.histogramSize : session.classificationOptions().histogramSize;
  co.mirrored = o.mirrored || (session.classificationOptions().mirrored && !o.standard);
  session.setClassificationOptions(co);
  const Classification& c = session.labelVoxels(ctx);
  session.writeClassificationFiles(o.dir, ctx);
  if (!o.run.quiet) {
    int boundaries = 0;
    for (const auto& ci : c.clusters) boundaries += ci.boundary;
    const double seconds = session.timings().at("mean_shift") + session.timings().at("labels");
    std::fprintf(stderr, "clustered %s (LH values from %s): %zu clusters (%d boundaries), %zu labels, in %.3f s\n",
                 o.dir.c_str(), session.lhSource().c_str(), c.clusters.size(), boundaries, c.labelInfo.size(), seconds);
  }
}

}  // namespace

void addClusterCommand(CLI::App& app) {
  auto o = std::make_shared<ClusterOptions>();
  CLI::App* cmd = app.add_subcommand("cluster", "Re-cluster the LH values in DIR (from lhvis analyze) with new parameters");
  cmd->add_option("DIR", o->dir, "Output folder of lhvis analyze")->required();
  addClassifyOptions(cmd, o->classify, o->flags, false);
  cmd->add_option("--histogram-size", o->histogramSize, "Side of the downsampled histogram, 8..256 (0, the default: as analyzed)")->group("Clustering");
  auto* m = cmd->add_flag("--mirrored", o->mirrored, "Cluster the mirrored LH histogram")->group("Clustering");
  cmd->add_flag("--standard", o->standard, "Cluster the standard LH histogram")->group("Clustering")->excludes(m);
  cmd->add_flag("--no-cache", o->noCache, "Do not use the cache")->group("Analysis");
  cmd->add_option("--cache-dir", o->cacheDir, "Cache folder")->group("Analysis");
  addRunOptions(cmd, o->run);
  o->flags.add("ClassificationOptions.histogramSize", "--histogram-size");
  o->flags.add("ClassificationOptions.mirrored", "--mirrored");
  cmd->callback([o] { runWithFlagNames(o->flags, [&] { runCluster(*o); }); });
}

}  // namespace lhvis::cli
