// `lhvis trace VOLUME X Y Z`: both integration paths of one voxel, as text and as a profile plot
// like thesis figure 4.4 (the thesis' conclusion: checking single paths proved very useful).
#include <cmath>
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>

#include "analysis/pipeline.hpp"
#include "cli/analysis_options.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#include "core/canvas.hpp"
#include "core/sampling.hpp"
#include "io/png.hpp"

namespace lhvis::cli {
namespace {

struct TraceOptions {
  InputOptions input;
  RunOptions run;
  AnalysisCliOptions analysis;
  std::vector<int64_t> voxel;
  std::string output;
  bool json = false;
};

struct ProfilePoint {
  double s;  // signed arc length in voxels: L side negative, H side positive
  float f, gm, d2;
};

std::vector<ProfilePoint> profile(const LhTrace& t, const std::vector<float>& d2, const Dims& dims, const Vec3d& spacing) {
  const double voxel = std::min({spacing.x, spacing.y, spacing.z});
  const GridView<float> d2v{d2.data(), dims};
  auto d2At = [&](const Vec3d& p) {
    return sampleTrilinear(d2v, static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z));
  };
  std::vector<ProfilePoint> pts;
  auto walk = [&](const std::vector<LhPathPoint>& path, double sign) {
    double s = 0;
    std::vector<ProfilePoint> out;
    for (std::size_t i = 0; i < path.size(); ++i) {
      if (i > 0) s += length(mul(path[i].position - path[i - 1].position, spacing)) / voxel;
      out.push_back({sign * s, path[i].density, path[i].gradientMagnitude, d2At(path[i].position)});
    }
    return out;
  };
  auto low = walk(t.lowPath, -1);
  auto high = walk(t.highPath, +1);
  for (auto it = low.rbegin(); it != low.rend(); ++it) pts.push_back(*it);
  pts.insert(pts.end(), high.begin() + 1, high.end());
  return pts;
}

void drawPanel(Canvas& c, const PlotArea& a, const std::vector<ProfilePoint>& pts, float ProfilePoint::*field, Rgb8 color,
               const std::string& label, double xL, double xH) {
  const Rgb8 fg{220, 220, 220}, guide{90, 90, 100};
  drawAxes(c, a, "", label, fg);
  if (a.ymin < 0 && a.ymax > 0) c.line(a.left, a.py(0), a.right, a.py(0), guide);
  for (double x : {xL, 0.0, xH}) c.line(a.px(x), a.top, a.px(x), a.bottom, guide);
  for (std::size_t i = 1; i < pts.size(); ++i)
    c.line(a.px(pts[i - 1].s), a.py(pts[i - 1].*field), a.px(pts[i].s), a.py(pts[i].*field), color, 2);
  for (const auto& p : pts) c.fillRect(a.px(p.s) - 2, a.py(p.*field) - 2, a.px(p.s) + 2, a.py(p.*field) + 2, color);
}

Image8 plotProfile(const std::vector<ProfilePoint>& pts, const LhTrace& t, const std::string& title) {
  const int w = 720, panelH = 150, left = 80, right = 20, top = 36, gap = 40;
  Canvas c(w, top + 3 * panelH + 2 * gap + 50, Rgb8{24, 24, 28});
  double smin = 0, smax = 0;
  for (const auto& p : pts) {
    smin = std::min(smin, p.s);
    smax = std::max(smax, p.s);
  }
  if (smax - smin < 1) smin -= 0.5, smax += 0.5;
  const double xL = pts.front().s, xH = pts.back().s;
  struct Panel {
    float ProfilePoint::*field;
    Rgb8 color;
    const char* label;
  } panels[3] = {{&ProfilePoint::f, {240, 240, 240}, "f"}, {&ProfilePoint::gm, {235, 80, 70}, "grad magnitude"},
                 {&ProfilePoint::d2, {90, 150, 255}, "f''"}};
  for (int k = 0; k < 3; ++k) {
    PlotArea a;
    a.left = left;
    a.right = w - right;
    a.top = top + k * (panelH + gap);
    a.bottom = a.top + panelH;
    a.xmin = smin - 0.25;
    a.xmax = smax + 0.25;
    double lo = 1e30, hi = -1e30;
    for (const auto& p : pts) {
      lo = std::min<double>(lo, p.*(panels[k].field));
      hi = std::max<double>(hi, p.*(panels[k].field));
    }
    if (k > 0) lo = std::min(lo, 0.0), hi = std::max(hi, 0.0);
    const double pad = std::max(1e-6, 0.08 * (hi - lo));
    a.ymin = lo - pad;
    a.ymax = hi + pad;
    drawPanel(c, a, pts, panels[k].field, panels[k].color, panels[k].label, xL, xH);
    if (k == 0) {
      c.text(a.px(xL) + 3, a.top + 2, fmt::format("x_L: L={:.1f}", t.low), Rgb8{120, 200, 255});
      c.text(a.px(0) + 3, a.top + 14, "x_S", Rgb8{200, 200, 200});
      c.text(std::max(a.left, a.px(xH) - 6 * 13), a.top + 26, fmt::format("x_H: H={:.1f}", t.high), Rgb8{255, 170, 120});
    }
  }
  c.text(left, 12, title, Rgb8{230, 230, 230});
  c.text((w - Canvas::textWidth("path length (voxels), L side negative")) / 2, c.height() - 18,
         "path length (voxels), L side negative", Rgb8{230, 230, 230});
  return std::move(c.image());
}

void runTrace(const TraceOptions& o) {
  applyRunOptions(o.run);
  const AnalysisOptions ao = toAnalysisOptions(o.analysis);
  const Volume v = loadInput(o.input);
  const Dims d = v.dims();
  if (!d.contains(o.voxel[0], o.voxel[1], o.voxel[2]))
    throw InputError(fmt::format("voxel {} {} {}", o.voxel[0], o.voxel[1], o.voxel[2]),
                     fmt::format("outside the volume ({}x{}x{})", d.x, d.y, d.z));
  auto cache = openCache(o.analysis);
  TerminalProgress progress(!o.run.quiet);
  const TaskContext ctx{&progress, nullptr};
  const GradientField g = gradientCached(v, ao.lh.derivatives, cache.get(), ctx);
  const std::vector<float> d2 = secondDerivativeCached(v, g, ao.lh, cache.get(), ctx);
  const LhTracer tracer(v, g, ao.lh, ctx);
  LhTrace t = tracer.trace(o.voxel[0], o.voxel[1], o.voxel[2], true);
  t.secondDerivative = d2[static_cast<std::size_t>(d.index(o.voxel[0], o.voxel[1], o.voxel[2]))];
  const auto pts = profile(t, d2, d, v.geometry().spacing);
  const std::string out = o.output.empty() ? fmt::format("trace_{}_{}_{}.png", o.voxel[0], o.voxel[1], o.voxel[2]) : o.output;
  const std::string title = fmt::format("{} voxel ({}, {}, {}): L = {:.1f}, H = {:.1f}", std::filesystem::path(o.input.path).filename().string(),
                                        o.voxel[0], o.voxel[1], o.voxel[2], t.low, t.high);
  writePng(out, plotProfile(pts, t, title));
  const bool mirrored = t.secondDerivative > 0;
  if (o.json) {
    nlohmann::ordered_json j;
    j["voxel"] = o.voxel;
    j["value"] = t.value;
    j["low"] = t.low;
    j["high"] = t.high;
    j["second_derivative"] = t.secondDerivative;
    j["mirrored"] = {mirrored ? t.high : t.low, mirrored ? t.low : t.high};
    j["low_stop"] = std::string(toString(t.lowReason));
    j["high_stop"] = std::string(toString(t.highReason));
    auto path = [](const std::vector<LhPathPoint>& p) {
      nlohmann::json a = nlohmann::json::array();
      for (const auto& q : p) a.push_back({{"position", {q.position.x, q.position.y, q.position.z}}, {"f", q.density}, {"gm", q.gradientMagnitude}});
      return a;
    };
    j["low_path"] = path(t.lowPath);
    j["high_path"] = path(t.highPath);
    j["plot"] = out;
    std::cout << j.dump(2) << "\n";
    return;
  }
  std::string s = fmt::format("voxel ({}, {}, {}): f = {:.2f}, |grad f| = {:.3f} per mm, f'' = {:.4f}\n", o.voxel[0], o.voxel[1],
                              o.voxel[2], t.value, t.lowPath.front().gradientMagnitude, t.secondDerivative);
  if (t.lowReason == StopReason::Homogeneous) {
    s += fmt::format("homogeneous (|grad f| below {:.3f} per mm): L = H = f = {:.2f}\n", tracer.thresholds().gradient, t.value);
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
  addAnalysisOptions(cmd, o->analysis);
  addRunOptions(cmd, o->run);
  cmd->callback([o] { runTrace(*o); });
}

}  // namespace lhvis::cli
