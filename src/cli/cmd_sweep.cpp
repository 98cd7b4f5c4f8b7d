// `lhvis sweep VOLUME`: the number of clusters for bandwidths from 5% to 50%, printed and plotted,
// to pick a stable bandwidth (thesis 5.1: the result depends mainly on this one parameter).
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>

#include "cli/analysis_options.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#include "io/png.hpp"
#include "session/plots.hpp"
#include "session/session.hpp"

namespace lhvis::cli {
namespace {

struct SweepOptions {
  InputOptions input;
  RunOptions run;
  AnalysisCliOptions analysis;
  ClassifyCliOptions classify;
  FlagNames flags;
  BandwidthSweep sweep;
  std::string output = "sweep.png";
  bool json = false;
};

void runSweep(const SweepOptions& o) {
  applyRunOptions(o.run);
  validate(o.sweep);
  const AnalysisOptions ao = toAnalysisOptions(o.analysis);
  const ClassificationOptions co = toClassificationOptions(o.classify, o.analysis.method);
  validate(ao);
  TerminalProgress progress(!o.run.quiet);
  Session session = Session::open(o.input.path, readOptions(o.input), openCache(o.analysis),
                                  TaskContext{&progress, nullptr});
  session.setAnalysisOptions(ao);
  session.setClassificationOptions(co);
  // The LH values `lhvis analyze` clusters: with the thin layer the clusters point at (at the
  // classification options given) parted.
  for (const std::string& note : session.applyThinLayerHints(TaskContext{&progress, nullptr}))
    if (!o.run.quiet) std::fprintf(stderr, "note: %s\n", note.c_str());
  const std::vector<SweepPoint> pts = session.sweepBandwidth(o.sweep, TaskContext{&progress, nullptr});
  const std::string name = std::filesystem::path(o.input.path).filename().string();
  writePng(o.output, plotBandwidthSweep(pts, "clusters vs bandwidth - " + name));
  if (o.json) {
    nlohmann::ordered_json j = nlohmann::json::array();
    for (const auto& p : pts) j.push_back({{"bandwidth", p.bandwidth}, {"clusters", p.clusters}, {"boundaries", p.boundaries}, {"seconds", p.seconds}});
    std::cout << j.dump(2) << "\n";
    return;
  }
  const int side = session.cluster().histogram.bins;
  std::string s = fmt::format("{}: mean shift ({}) on the {}x{} LH histogram\n  bandwidth  clusters  boundaries   ms\n", name,
                              o.classify.kernel, side, side);
  for (const auto& p : pts) s += fmt::format("  {:>8.1f}%  {:>8}  {:>10}  {:>5.1f}\n", p.bandwidth * 100, p.clusters, p.boundaries, p.seconds * 1000);
  s += "plot: " + o.output + "\n";
  std::cout << s;
}

}  // namespace

void addSweepCommand(CLI::App& app) {
  auto o = std::make_shared<SweepOptions>();
  CLI::App* cmd = app.add_subcommand("sweep", "Cluster counts for bandwidths from 5% to 50% (printed and plotted)");
  addInputOptions(cmd, o->input);
  cmd->add_option("--from", o->sweep.from, "First bandwidth (fraction of the histogram side)")->capture_default_str();
  cmd->add_option("--to", o->sweep.to, "Last bandwidth (fraction)")->capture_default_str();
  cmd->add_option("--by", o->sweep.by, "Bandwidth increment (fraction)")->capture_default_str();
  cmd->add_option("-o,--output", o->output, "Plot (PNG)")->capture_default_str();
  cmd->add_flag("--json", o->json, "Print JSON");
  addAnalysisOptions(cmd, o->analysis, o->flags);
  addClassifyOptions(cmd, o->classify, o->flags);
  addRunOptions(cmd, o->run);
  o->flags.add("BandwidthSweep.from", "--from");
  o->flags.add("BandwidthSweep.to", "--to");
  o->flags.add("BandwidthSweep.by", "--by");
  cmd->callback([o] { runWithFlagNames(o->flags, [&] { runSweep(*o); }); });
}

}  // namespace lhvis::cli
