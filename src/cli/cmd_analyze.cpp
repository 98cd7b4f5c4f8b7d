// `lhvis analyze VOLUME -o DIR`: derivatives, LH values, LH histograms (and their pictures), the
// report; everything a later `cluster` or `render --tf auto` reuses.
#include <chrono>
#include <cstdio>
#include <fstream>

#include <nlohmann/json.hpp>

#include "analysis/pipeline.hpp"
#include "cli/analysis_options.hpp"
#include "cli/analyze_outputs.hpp"
#include "cli/classify_outputs.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#include "io/atomic_file.hpp"
#include "io/png.hpp"

namespace lhvis::cli {
namespace {

struct AnalyzeOptions {
  InputOptions input;
  RunOptions run;
  AnalysisCliOptions analysis;
  ClassifyCliOptions classify;
  std::string outDir;
};

double since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void runAnalyze(const AnalyzeOptions& o) {
  applyRunOptions(o.run);
  const AnalysisOptions ao = toAnalysisOptions(o.analysis);
  const std::filesystem::path dir = o.outDir;
  auto t0 = std::chrono::steady_clock::now();
  ReadReport report;
  const Volume v = loadInput(o.input, &report);
  const double readSeconds = since(t0);
  ensureDirectory(dir);
  auto cache = openCache(o.analysis);
  TerminalProgress progress(!o.run.quiet);
  TaskContext ctx{&progress, nullptr};
  AnalysisResult r = analyzeVolume(v, ao, cache.get(), ctx);
  t0 = std::chrono::steady_clock::now();
  const Classification c = classifyAnalysis(o.classify, ao, v, r, ctx);
  r.timings["clustering"] = since(t0);
  t0 = std::chrono::steady_clock::now();
  {
    ProgressStage writing(ctx, "write", kAnalysisOutputFiles + 1);
    writeAnalysisOutputs(dir, v, r, o.input.path, &writing);
    writeClassificationOutputs(dir, v.geometry(), clusteredHistogram(ao, r), c, o.input.path);
    writing.finish();
  }
  r.timings["write"] = since(t0);
  r.timings["read"] = readSeconds;
  writeReport(dir / "report.json", o.input.path, report.format, v, ao, r);
  if (!o.run.quiet) {
    int boundaries = 0;
    for (const auto& ci : c.clusters) boundaries += ci.boundary;
    std::fprintf(stderr, "analyzed %s: %lldx%lldx%lld, LH %.2f s (%s), %zu clusters (%d boundaries), wrote %s\n",
                 o.input.path.c_str(), static_cast<long long>(v.dims().x), static_cast<long long>(v.dims().y),
                 static_cast<long long>(v.dims().z), r.timings["lh"], r.cacheHits["lh"] ? "from cache" : "computed",
                 c.clusters.size(), boundaries, dir.c_str());
  }
}

}  // namespace

void addAnalyzeCommand(CLI::App& app) {
  auto o = std::make_shared<AnalyzeOptions>();
  CLI::App* cmd = app.add_subcommand("analyze", "Derivatives, LH values, LH histograms, mean shift clusters, labels and the automatic TF, written to DIR");
  addInputOptions(cmd, o->input);
  cmd->add_option("-o,--output", o->outDir, "Output folder")->required();
  addAnalysisOptions(cmd, o->analysis);
  addClassifyOptions(cmd, o->classify);
  addRunOptions(cmd, o->run);
  cmd->callback([o] { runAnalyze(*o); });
}

}  // namespace lhvis::cli
