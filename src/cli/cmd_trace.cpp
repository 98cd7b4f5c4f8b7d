// `lhvis trace VOLUME X Y Z`: both integration paths of one voxel, as text and as a profile plot
// like thesis figure 4.4 (the thesis' conclusion: checking single paths proved very useful).
#include <cmath>
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>

#include "cli/analysis_options.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#include "io/png.hpp"
#include "session/analysis_folder.hpp"
#include "session/plots.hpp"
#include "session/session.hpp"

namespace lhvis::cli {
namespace {

struct TraceOptions {
  InputOptions input;
  RunOptions run;
  AnalysisCliOptions analysis;
  FlagNames flags;
  std::vector<int64_t> voxel;
  std::string output;
  bool json = false;
};

void runTrace(const TraceOptions& o) {
  applyRunOptions(o.run);
  const AnalysisOptions ao = toAnalysisOptions(o.analysis);
  validate(ao);
  TerminalProgress progress(!o.run.quiet);
  Session session = Session::open(o.input.path, readOptions(o.input), openCache(o.analysis),
                                  TaskContext{&progress, nullptr});
  session.setAnalysisOptions(ao);
  const TaskContext ctx{&progress, nullptr};
  const LhTrace t = session.traceVoxel(o.voxel[0], o.voxel[1], o.voxel[2], true, ctx);
  const std::string out = o.output.empty() ? fmt::format("trace_{}_{}_{}.png", o.voxel[0], o.voxel[1], o.voxel[2]) : o.output;
  const std::string title = fmt::format("{} voxel ({}, {}, {}): L = {:.1f}, H = {:.1f}", std::filesystem::path(o.input.path).filename().string(),
                                        o.voxel[0], o.voxel[1], o.voxel[2], t.low, t.high);
  writePng(out, plotTraceProfile(t, session.secondDerivative(ctx), session.geometry(), title));
  const bool mirrored = t.secondDerivative > 0;
  if (o.json) {
    nlohmann::ordered_json j = traceJson(t, o.voxel[0], o.voxel[1], o.voxel[2]);
    j["plot"] = out;
    std::cout << j.dump(2) << "\n";
    return;
  }
  std::string s = fmt::format("voxel ({}, {}, {}): f = {:.2f}, |grad f| = {:.3f} per mm, f'' = {:.4f}\n", o.voxel[0], o.voxel[1],
                              o.voxel[2], t.value, t.lowPath.front().gradientMagnitude, t.secondDerivative);
  if (t.lowReason == StopReason::Homogeneous) {
    s += fmt::format("homogeneous (|grad f| below {:.3f} per mm): L = H = f = {:.2f}\n", session.lhThresholds().gradient, t.value);
  } else {
    s += fmt::format("H = {:.2f}: {} after {} steps\n", t.high, toString(t.highReason), t.highPath.size() - 1);
    s += fmt::format("L = {:.2f}: {} after {} steps\n", t.low, toString(t.lowReason), t.lowPath.size() - 1);
    s += fmt::format("mirrored LH: ({:.2f}, {:.2f}){}\n", mirrored ? t.high : t.low, mirrored ? t.low : t.high,
                     mirrored ? " (f'' > 0: swapped, below the diagonal)" : "");
    auto table = [&](const char* name, const std::vector<LhPathPoint>& p) {
      s += fmt::format("path to {}:\n  {:>4} {:>9} {:>9} {:>9} {:>10} {:>10}\n", name, "step", "x", "y", "z", "f", "|grad f|");
      for (std::size_t i = 0; i < p.size(); ++i)
        s += fmt::format("  {:>4} {:>9.3f} {:>9.3f} {:>9.3f} {:>10.3f} {:>10.3f}\n", i, p[i].position.x, p[i].position.y,
                         p[i].position.z, p[i].density, p[i].gradientMagnitude);
    };
    table("H", t.highPath);
    table("L", t.lowPath);
  }
  s += "profile plot: " + out + "\n";
  std::cout << s;
}

}  // namespace

void addTraceCommand(CLI::App& app) {
  auto o = std::make_shared<TraceOptions>();
  CLI::App* cmd = app.add_subcommand("trace", "Show both LH integration paths of one voxel and plot its profile (thesis fig. 4.4)");
  addInputOptions(cmd, o->input);
  cmd->add_option("X Y Z", o->voxel, "Voxel indices")->expected(3)->required();
  cmd->add_option("-o,--output", o->output, "Profile plot (PNG; default trace_X_Y_Z.png)");
  cmd->add_flag("--json", o->json, "Print JSON");
  addAnalysisOptions(cmd, o->analysis, o->flags);
  addRunOptions(cmd, o->run);
  cmd->callback([o] { runWithFlagNames(o->flags, [&] { runTrace(*o); }); });
}

}  // namespace lhvis::cli
