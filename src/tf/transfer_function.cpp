#include "tf/transfer_function.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>

#include <fmt/format.h>

#include "core/error.hpp"

namespace lhvis {
namespace {

bool finite(double v) { return std::isfinite(v); }

void checkColor(const Color4& c, const std::string& subject, const std::string& where) {
  for (float v : {c.r, c.g, c.b, c.a})
    if (!(v >= 0.0f && v <= 1.0f))
      throw InputError(subject, fmt::format("{}: colour and opacity must lie in [0, 1], got ({}, {}, {}, {})", where, c.r,
                                            c.g, c.b, c.a));
}

void checkPolygon(const std::vector<Point2>& vertices, const std::string& subject, const std::string& where) {
  if (vertices.size() < 3)
    throw InputError(subject, fmt::format("{}: a polygon needs at least 3 vertices, got {}", where, vertices.size()));
  for (const Point2& p : vertices)
    if (!finite(p.x) || !finite(p.y)) throw InputError(subject, fmt::format("{}: vertex coordinates must be finite", where));
}

// "Over" compositing of straight colours: top over bottom.
Color4 over(const Color4& top, const Color4& bottom) {
  const float a = top.a + bottom.a * (1.0f - top.a);
  if (a <= 0.0f) return {top.r, top.g, top.b, 0.0f};
  const float wb = bottom.a * (1.0f - top.a);
  return {(top.r * top.a + bottom.r * wb) / a, (top.g * top.a + bottom.g * wb) / a, (top.b * top.a + bottom.b * wb) / a,
          a};
}

void checkGrid(const LhGrid& g, const std::string& subject) {
  if (g.width < 1 || g.height < 1 || g.width > 4096 || g.height > 4096)
    throw InputError(subject, fmt::format("grid: width and height must lie in [1, 4096], got {} x {}", g.width, g.height));
  for (const ValueRange* r : {&g.low, &g.high})
    if (!finite(r->min) || !finite(r->max) || !(r->max > r->min))
      throw InputError(subject, fmt::format("grid: an axis range must be finite with max > min, got [{}, {}]", r->min, r->max));
}

}  // namespace

// --- 1D ---------------------------------------------------------------------------------------

Color4 evaluate(const TransferFunction1D& tf, double v) {
  const auto& p = tf.points;
  if (p.empty()) return {};
  const auto it = std::upper_bound(p.begin(), p.end(), v, [](double x, const TfPoint1D& q) { return x < q.value; });
  if (it == p.begin()) return p.front().color;
  if (it == p.end()) return p.back().color;
  const TfPoint1D& a = *(it - 1);
  const TfPoint1D& b = *it;
  const double t = (v - a.value) / (b.value - a.value);  // b.value > v >= a.value: no division by zero
  return lerp(a.color, b.color, static_cast<float>(t));
}

void validateTf1D(const TransferFunction1D& tf, const std::string& subject) {
  for (std::size_t i = 0; i < tf.points.size(); ++i) {
    const TfPoint1D& p = tf.points[i];
    const std::string where = fmt::format("point {}", i);
    if (!finite(p.value)) throw InputError(subject, where + ": value must be finite");
    checkColor(p.color, subject, where);
    if (i > 0 && p.value < tf.points[i - 1].value)
      throw InputError(subject, fmt::format("{}: values must not decrease ({} after {})", where, p.value, tf.points[i - 1].value));
  }
}

LookupTable rasterize1D(const TransferFunction1D& tf, const ValueRange& domain, int size) {
  LHVIS_ASSERT(size >= 1, "table size {}", size);
  LookupTable t;
  t.width = size;
  t.height = 1;
  t.xLo = static_cast<float>(domain.min);
  t.xHi = static_cast<float>(domain.max);
  t.filter = LutFilter::Linear;
  t.texels.resize(static_cast<std::size_t>(size));
  const double w = (domain.max - domain.min) / size;
  for (int i = 0; i < size; ++i) t.texels[static_cast<std::size_t>(i)] = evaluate(tf, domain.min + (i + 0.5) * w);
  return t;
}

// --- 2D ---------------------------------------------------------------------------------------

bool polygonContains(const std::vector<Point2>& poly, Point2 p) {
  bool inside = false;
  const std::size_t n = poly.size();
  for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
    const Point2& a = poly[i];
    const Point2& b = poly[j];
    if ((a.y > p.y) != (b.y > p.y)) {
      const double xCross = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
      if (p.x < xCross) inside = !inside;
    }
  }
  return inside;
}

void validateTf2D(const TransferFunction2D& tf, const std::string& subject) {
  for (std::size_t i = 0; i < tf.widgets.size(); ++i) {
    const std::string where = fmt::format("widget {}", i);
    checkPolygon(tf.widgets[i].vertices, subject, where);
    checkColor(tf.widgets[i].color, subject, where);
  }
}

LookupTable rasterize2D(const TransferFunction2D& tf, const ValueRange& intensity, double gradientMax, int width,
                        int height) {
  LHVIS_ASSERT(width >= 1 && height >= 1 && gradientMax > 0, "table {}x{}, gradient max {}", width, height, gradientMax);
  LookupTable t;
  t.width = width;
  t.height = height;
  t.xLo = static_cast<float>(intensity.min);
  t.xHi = static_cast<float>(intensity.max);
  t.yLo = 0.0f;
  t.yHi = static_cast<float>(gradientMax);
  t.filter = LutFilter::Linear;
  t.texels.assign(static_cast<std::size_t>(width) * height, Color4{});
  const double wx = (intensity.max - intensity.min) / width, wy = gradientMax / height;
  for (const PolygonWidget& w : tf.widgets) {
    // Only the texels inside the widget's bounding box can change.
    double x0 = w.vertices.front().x, x1 = x0, y0 = w.vertices.front().y, y1 = y0;
    for (const Point2& v : w.vertices) x0 = std::min(x0, v.x), x1 = std::max(x1, v.x), y0 = std::min(y0, v.y), y1 = std::max(y1, v.y);
    const int i0 = wx > 0 ? std::max(0, static_cast<int>(std::floor((x0 - intensity.min) / wx - 0.5))) : 0;
    const int i1 = wx > 0 ? std::min(width - 1, static_cast<int>(std::ceil((x1 - intensity.min) / wx - 0.5))) : width - 1;
    const int j0 = std::max(0, static_cast<int>(std::floor(y0 / wy - 0.5)));
    const int j1 = std::min(height - 1, static_cast<int>(std::ceil(y1 / wy - 0.5)));
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) {
        const Point2 c{intensity.min + (i + 0.5) * wx, (j + 0.5) * wy};
        if (!polygonContains(w.vertices, c)) continue;
        Color4& dst = t.texels[static_cast<std::size_t>(i + width * j)];
        dst = over(w.color, dst);
      }
  }
  return t;
}

// --- LH ---------------------------------------------------------------------------------------

void validateTfLh(const LhTransferFunction& tf, const std::string& subject) {
  checkGrid(tf.grid, subject);
  const std::size_t bins = static_cast<std::size_t>(tf.grid.width) * tf.grid.height;
  if (tf.binCluster.size() != bins)
    throw InputError(subject, fmt::format("bins: the map has {} entries, but the {} x {} grid has {}", tf.binCluster.size(),
                                          tf.grid.width, tf.grid.height, bins));
  std::set<int> ids;
  for (const ClusterStyle& c : tf.clusters) {
    if (c.id < 0) throw InputError(subject, fmt::format("cluster {}: ids must not be negative", c.id));
    if (!ids.insert(c.id).second) throw InputError(subject, fmt::format("cluster {}: the id appears twice", c.id));
    checkColor(c.color, subject, fmt::format("cluster {}", c.id));
  }
  for (int32_t id : tf.binCluster) {
    if (id < -1) throw InputError(subject, fmt::format("bins: cluster id {} is invalid (-1 means no cluster)", id));
    if (id >= 0 && !ids.count(id)) throw InputError(subject, fmt::format("bins: cluster {} has no style in \"clusters\"", id));
  }
  if (tf.dilation < 1 || tf.dilation % 2 == 0 || tf.dilation > 63)
    throw InputError(subject, fmt::format("dilation: the structuring element must be odd and in [1, 63], got {}", tf.dilation));
  for (std::size_t i = 0; i < tf.edits.size(); ++i) {
    const LhEdit& e = tf.edits[i];
    const std::string where = fmt::format("edit {}", i);
    if (e.shape == LhEditShape::Rectangle) {
      if (e.vertices.size() != 2) throw InputError(subject, where + ": a rectangle needs two corners");
      for (const Point2& p : e.vertices)
        if (!finite(p.x) || !finite(p.y)) throw InputError(subject, where + ": corners must be finite");
    } else {
      checkPolygon(e.vertices, subject, where);
    }
    checkColor(e.color, subject, where);
  }
  const GradientWeighting& gw = tf.gradientWeighting;
  if (!(gw.percentile > 0 && gw.percentile <= 100))
    throw InputError(subject, fmt::format("gradient_weighting: percentile must lie in (0, 100], got {}", gw.percentile));
  if (!(gw.reference >= 0) || !finite(gw.reference))
    throw InputError(subject, fmt::format("gradient_weighting: reference must be finite and >= 0, got {}", gw.reference));
}

std::vector<int32_t> dilateClusterMap(const LhTransferFunction& tf) {
  const int w = tf.grid.width, h = tf.grid.height, r = tf.dilation / 2;
  LHVIS_ASSERT(tf.binCluster.size() == static_cast<std::size_t>(w) * h, "map {} for {}x{}", tf.binCluster.size(), w, h);
  std::vector<int32_t> out = tf.binCluster;
  if (r == 0) return out;
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      if (tf.binCluster[static_cast<std::size_t>(i + w * j)] >= 0) continue;
      int best = -1, bestCheb = std::numeric_limits<int>::max(), bestEuc = std::numeric_limits<int>::max();
      for (int dj = -r; dj <= r; ++dj)
        for (int di = -r; di <= r; ++di) {
          const int x = i + di, y = j + dj;
          if (x < 0 || y < 0 || x >= w || y >= h) continue;
          const int id = tf.binCluster[static_cast<std::size_t>(x + w * y)];
          if (id < 0) continue;
          const int cheb = std::max(std::abs(di), std::abs(dj)), euc = di * di + dj * dj;
          if (cheb < bestCheb || (cheb == bestCheb && (euc < bestEuc || (euc == bestEuc && id < best)))) {
            best = id, bestCheb = cheb, bestEuc = euc;
          }
        }
      out[static_cast<std::size_t>(i + w * j)] = best;
    }
  return out;
}

LookupTable rasterizeLh(const LhTransferFunction& tf) {
  const LhGrid& g = tf.grid;
  LookupTable t;
  t.width = g.width;
  t.height = g.height;
  t.xLo = static_cast<float>(g.low.min);
  t.xHi = static_cast<float>(g.low.max);
  t.yLo = static_cast<float>(g.high.min);
  t.yHi = static_cast<float>(g.high.max);
  t.filter = LutFilter::Nearest;
  t.texels.assign(static_cast<std::size_t>(g.width) * g.height, Color4{});
  std::map<int, const ClusterStyle*> style;
  for (const ClusterStyle& c : tf.clusters) style[c.id] = &c;
  const std::vector<int32_t> map = dilateClusterMap(tf);
  for (std::size_t b = 0; b < map.size(); ++b) {
    if (map[b] < 0) continue;
    const auto it = style.find(map[b]);
    LHVIS_ASSERT(it != style.end(), "cluster {} without a style", map[b]);
    if (it->second->visible) t.texels[b] = it->second->color;
  }
  const double wl = g.low.width() / g.width, wh = g.high.width() / g.height;
  for (const LhEdit& e : tf.edits) {
    double x0 = e.vertices.front().x, x1 = x0, y0 = e.vertices.front().y, y1 = y0;
    for (const Point2& v : e.vertices) x0 = std::min(x0, v.x), x1 = std::max(x1, v.x), y0 = std::min(y0, v.y), y1 = std::max(y1, v.y);
    for (int j = 0; j < g.height; ++j) {
      const double y = g.high.min + (j + 0.5) * wh;
      if (y < y0 || y > y1) continue;
      for (int i = 0; i < g.width; ++i) {
        const double x = g.low.min + (i + 0.5) * wl;
        if (x < x0 || x > x1) continue;
        if (e.shape == LhEditShape::Polygon && !polygonContains(e.vertices, {x, y})) continue;
        t.texels[static_cast<std::size_t>(i + g.width * j)] = e.color;
      }
    }
  }
  return t;
}

LhTransferFunction makeAutomaticLhTf(const LhGrid& grid, std::vector<int32_t> binCluster,
                                     const std::vector<LhClusterSummary>& clusters, const AutoLhOptions& options) {
  checkGrid(grid, "clusters");
  LhTransferFunction tf;
  tf.name = "automatic";
  tf.grid = grid;
  tf.binCluster = std::move(binCluster);
  tf.dilation = options.dilation;
  double lowestUpper = std::numeric_limits<double>::infinity(), highestUpper = -lowestUpper;
  double lightest = std::numeric_limits<double>::infinity();
  for (const LhClusterSummary& c : clusters)
    if (c.boundary) {
      if (c.weight > 0) lightest = std::min(lightest, c.weight);
      lowestUpper = std::min(lowestUpper, std::max(c.modeLow, c.modeHigh));
      highestUpper = std::max(highestUpper, std::max(c.modeLow, c.modeHigh));
    }
  for (const LhClusterSummary& c : clusters) {
    ClusterStyle s;
    s.id = c.id;
    s.name = c.name;
    s.mode = Point2{c.modeLow, c.modeHigh};
    s.weight = c.weight;
    s.color = {c.color.r / 255.0f, c.color.g / 255.0f, c.color.b / 255.0f, options.boundaryOpacity};
    s.visible = c.boundary;
    if (c.boundary) {
      const double upper = std::max(c.modeLow, c.modeHigh);
      const double t = highestUpper > lowestUpper ? (upper - lowestUpper) / (highestUpper - lowestUpper) : 1.0;
      s.color.a = static_cast<float>(options.minBoundaryOpacity + t * (options.boundaryOpacity - options.minBoundaryOpacity));
      if (options.sizeExponent > 0) {
        const double ratio = c.weight > 0 && std::isfinite(lightest) ? lightest / c.weight : 1.0;
        s.color.a = std::max(options.minBoundaryOpacity,
                             static_cast<float>(options.boundaryOpacity * std::pow(ratio, options.sizeExponent)));
      }
    }
    tf.clusters.push_back(s);
  }
  std::sort(tf.clusters.begin(), tf.clusters.end(), [](const ClusterStyle& a, const ClusterStyle& b) { return a.id < b.id; });
  validateTfLh(tf, "clusters");
  return tf;
}

TfKind kindOf(const TransferFunction& tf) {
  switch (tf.index()) {
    case 0: return TfKind::Intensity1D;
    case 1: return TfKind::IntensityGradient2D;
    default: return TfKind::Lh;
  }
}

const char* toString(TfKind k) {
  switch (k) {
    case TfKind::Intensity1D: return "1d";
    case TfKind::IntensityGradient2D: return "2d";
    case TfKind::Lh: return "lh";
  }
  return "1d";
}

}  // namespace lhvis
