// `lhvis sweep VOLUME`: the number of clusters for bandwidths from 5% to 50%, printed and plotted,
// to pick a stable bandwidth (thesis 5.1: the result depends mainly on this one parameter).
#include <chrono>
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>

#include "analysis/classification.hpp"
#include "analysis/pipeline.hpp"
#include "cli/analysis_options.hpp"
#include "cli/classify_outputs.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#include "core/canvas.hpp"
#include "io/png.hpp"

namespace lhvis::cli {
namespace {

struct SweepOptions {
  InputOptions input;
  RunOptions run;
  AnalysisCliOptions analysis;
  ClassifyCliOptions classify;
  double from = 0.05, to = 0.5, step = 0.025;
  std::string output = "sweep.png";
  bool json = false;
};

struct SweepPoint {
  double bandwidth;
  int clusters, boundaries;
  double seconds;
};

Image8 plotSweep(const std::vector<SweepPoint>& pts, const std::string& title) {
  Canvas c(720, 420, Rgb8{24, 24, 28});
  PlotArea a;
  a.left = 80;
  a.right = 700;
  a.top = 40;
  a.bottom = 360;
  a.xmin = 0;
  a.xmax = pts.back().bandwidth * 100 * 1.02;
  int maxClusters = 1;
  for (const auto& p : pts) maxClusters = std::max(maxClusters, p.clusters);
  a.ymin = 0;
  a.ymax = maxClusters + 1;
  const Rgb8 fg{220, 220, 220}, all{255, 200, 80}, bnd{90, 170, 255};
  drawAxes(c, a, "bandwidth (% of the histogram side)", "clusters", fg);
  auto series = [&](int SweepPoint::*field, Rgb8 col) {
    for (std::size_t i = 1; i < pts.size(); ++i)
      c.line(a.px(pts[i - 1].bandwidth * 100), a.py(pts[i - 1].*field), a.px(pts[i].bandwidth * 100), a.py(pts[i].*field), col, 2);
    for (const auto& p : pts) c.fillRect(a.px(p.bandwidth * 100) - 3, a.py(p.*field) - 3, a.px(p.bandwidth * 100) + 3, a.py(p.*field) + 3, col);
  };
  series(&SweepPoint::clusters, all);
  series(&SweepPoint::boundaries, bnd);
  c.text(a.left, 14, title, fg);
  c.fillRect(a.right - 190, a.top + 6, a.right - 180, a.top + 16, all);
  c.text(a.right - 172, a.top + 8, "all clusters", fg);
  c.fillRect(a.right - 190, a.top + 22, a.right - 180, a.top + 32, bnd);
  c.text(a.right - 172, a.top + 24, "boundaries", fg);
  return std::move(c.image());
}

void runSweep(const SweepOptions& o) {
  applyRunOptions(o.run);
  if (!(o.from > 0 && o.to >= o.from && o.to <= 1 && o.step > 0)) throw InputError("--from/--to/--by", "need 0 < from <= to <= 1 and by > 0");
  const AnalysisOptions ao = toAnalysisOptions(o.analysis);
  const Volume v = loadInput(o.input);
  auto cache = openCache(o.analysis);
  TerminalProgress progress(!o.run.quiet);
  const AnalysisResult r = analyzeVolume(v, ao, cache.get(), TaskContext{&progress, nullptr});
  const WeightedGrid2D grid = toGrid(r.clusterHistogram);
  std::vector<SweepPoint> pts;
  for (double b = o.from; b <= o.to + 1e-9; b += o.step) {
    ClassifyCliOptions cc = o.classify;
    cc.bandwidth = b;
    const ClassificationOptions co = toClassificationOptions(cc, ao.clusterMirrored, v.voxelCount(), r.clusterHistogram.bins);
    const auto t0 = std::chrono::steady_clock::now();
    const MeanShiftResult m = meanShift(grid, co.meanShift);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    int boundaries = 0;
    for (const auto& cl : m.clusters) {
      const double lo = r.clusterHistogram.center(cl.mode.x - 0.5), hi = r.clusterHistogram.center(cl.mode.y - 0.5);
      boundaries += std::abs(hi - lo) > ClassificationOptions{}.diagonalFraction * v.range().width();
    }
    pts.push_back({b, static_cast<int>(m.clusters.size()), boundaries, s});
  }
  const std::string name = std::filesystem::path(o.input.path).filename().string();
  writePng(o.output, plotSweep(pts, "clusters vs bandwidth - " + name));
  if (o.json) {
    nlohmann::ordered_json j = nlohmann::json::array();
    for (const auto& p : pts) j.push_back({{"bandwidth", p.bandwidth}, {"clusters", p.clusters}, {"boundaries", p.boundaries}, {"seconds", p.seconds}});
    std::cout << j.dump(2) << "\n";
    return;
  }
  std::string s = fmt::format("{}: mean shift ({}) on the {}x{} LH histogram\n  bandwidth  clusters  boundaries   ms\n", name,
                              o.classify.kernel, r.clusterHistogram.bins, r.clusterHistogram.bins);
  for (const auto& p : pts) s += fmt::format("  {:>8.1f}%  {:>8}  {:>10}  {:>5.1f}\n", p.bandwidth * 100, p.clusters, p.boundaries, p.seconds * 1000);
  s += "plot: " + o.output + "\n";
  std::cout << s;
}

}  // namespace

void addSweepCommand(CLI::App& app) {
  auto o = std::make_shared<SweepOptions>();
  CLI::App* cmd = app.add_subcommand("sweep", "Cluster counts for bandwidths from 5% to 50% (printed and plotted)");
  addInputOptions(cmd, o->input);
  cmd->add_option("--from", o->from, "First bandwidth (fraction of the histogram side)")->capture_default_str();
  cmd->add_option("--to", o->to, "Last bandwidth (fraction)")->capture_default_str();
  cmd->add_option("--by", o->step, "Bandwidth increment (fraction)")->capture_default_str();
  cmd->add_option("-o,--output", o->output, "Plot (PNG)")->capture_default_str();
  cmd->add_flag("--json", o->json, "Print JSON");
  addAnalysisOptions(cmd, o->analysis);
  addClassifyOptions(cmd, o->classify);
  addRunOptions(cmd, o->run);
  cmd->callback([o] { runSweep(*o); });
}

}  // namespace lhvis::cli
