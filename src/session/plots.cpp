#include "session/plots.hpp"

#include <algorithm>

#include <fmt/format.h>

#include "core/canvas.hpp"
#include "core/sampling.hpp"

namespace lhvis {

Image8 plotBandwidthSweep(const std::vector<SweepPoint>& pts, const std::string& title) {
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

namespace {

struct ProfilePoint {
  double s;  // signed arc length in voxels: L side negative, H side positive
  float f, gm, d2;
};

std::vector<ProfilePoint> profile(const LhTrace& t, const FloatField& d2, const Dims& dims, const Vec3d& spacing) {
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

}  // namespace

Image8 plotTraceProfile(const LhTrace& t, const FloatField& d2, const Geometry& geometry, const std::string& title) {
  const std::vector<ProfilePoint> pts = profile(t, d2, geometry.dims, geometry.spacing);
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

}  // namespace lhvis
