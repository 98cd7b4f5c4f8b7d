#include "app/widget_logic.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>

#include <fmt/format.h>

namespace lhvis::app {
namespace fs = std::filesystem;

namespace {

float mapLinear(double v, double d0, double d1, float p0, float p1) {
  if (d1 == d0) return 0.5f * (p0 + p1);
  return static_cast<float>(p0 + (v - d0) / (d1 - d0) * (p1 - p0));
}

double unmapLinear(float p, double d0, double d1, float p0, float p1) {
  if (p1 == p0) return d0;
  return d0 + (static_cast<double>(p) - p0) / (static_cast<double>(p1) - p0) * (d1 - d0);
}

// Square handles: a hit is within `radius` on both axes (the Chebyshev distance); among hits the
// Euclidean distance picks the nearest.
bool handleContains(Pixel handle, Pixel mouse, float radius, float& distance2) {
  const float dx = mouse.x - handle.x, dy = mouse.y - handle.y;
  if (std::abs(dx) > radius || std::abs(dy) > radius) return false;
  distance2 = dx * dx + dy * dy;
  return true;
}

std::string lowerCase(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Without the trailing separator lexically_normal keeps ("/a/b/" -> "/a/b"), so that parent_path
// goes up one level.
fs::path withoutTrailingSeparator(fs::path p) {
  if (p.has_relative_path() && p.filename().empty()) p = p.parent_path();
  return p;
}

}  // namespace

float PlotMapping::toPixelX(double x) const { return mapLinear(x, x0, x1, left, right); }
float PlotMapping::toPixelY(double y) const { return mapLinear(y, y0, y1, bottom, top); }
double PlotMapping::toDataX(float px) const { return unmapLinear(px, x0, x1, left, right); }
double PlotMapping::toDataY(float py) const { return unmapLinear(py, y0, y1, bottom, top); }

std::vector<double> niceTicks(double lo, double hi, int maxTicks) {
  std::vector<double> ticks;
  if (!(hi > lo) || maxTicks < 1 || !std::isfinite(lo) || !std::isfinite(hi)) return ticks;
  const double raw = (hi - lo) / (maxTicks + 1);
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  double step = 10 * magnitude;
  for (const double m : {1.0, 2.0, 5.0}) {
    if (m * magnitude >= raw) {
      step = m * magnitude;
      break;
    }
  }
  // Multiples of step, computed as k * step (not by repeated addition) so that 0 is exactly 0.
  for (double k = std::floor(lo / step) + 1; k * step < hi; ++k) {
    const double t = k * step;
    // Ticks within a millionth of a step of an end are that end, which has its own label.
    if (t - lo > 1e-6 * step && hi - t > 1e-6 * step) ticks.push_back(t);
  }
  return ticks;
}

std::string formatValue(double v) {
  if (v == 0) v = 0;  // no "-0"
  return fmt::format("{:.6g}", v);
}

std::vector<float> histogramBars(const IntensityHistogram& histogram, ValueRange range, int columns) {
  if (columns < 1) return {};
  std::vector<float> bars(static_cast<std::size_t>(columns), 0.0f);
  const double w = histogram.binWidth();
  const auto bins = static_cast<int64_t>(histogram.counts.size());
  if (bins == 0 || !(w > 0) || !(range.max > range.min)) return bars;
  const double columnWidth = range.width() / columns;
  std::vector<uint64_t> peak(bars.size(), 0);
  uint64_t largest = 0;
  for (int c = 0; c < columns; ++c) {
    const double a = range.min + c * columnWidth, b = a + columnWidth;
    // The bins overlapping [a, b); the small slack keeps a column that ends exactly on a bin edge
    // from taking the next bin through rounding.
    const auto i0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor((a - histogram.min) / w + 1e-9)));
    const auto i1 = std::min<int64_t>(bins - 1, static_cast<int64_t>(std::ceil((b - histogram.min) / w - 1e-9)) - 1);
    for (int64_t i = i0; i <= i1; ++i) peak[c] = std::max(peak[c], histogram.counts[static_cast<std::size_t>(i)]);
    largest = std::max(largest, peak[c]);
  }
  if (largest == 0) return bars;
  const double scale = 1.0 / std::log1p(static_cast<double>(largest));
  for (std::size_t c = 0; c < bars.size(); ++c)
    bars[c] = static_cast<float>(std::log1p(static_cast<double>(peak[c])) * scale);
  return bars;
}

int hitPoint1D(const TransferFunction1D& tf, const PlotMapping& map, Pixel mouse, float radius) {
  int best = -1;
  float bestDistance2 = 0;
  for (std::size_t i = 0; i < tf.points.size(); ++i) {
    const TfPoint1D& p = tf.points[i];
    float d2 = 0;
    if (handleContains(map.toPixel({p.value, p.color.a}), mouse, radius, d2) && (best < 0 || d2 <= bestDistance2)) {
      best = static_cast<int>(i);
      bestDistance2 = d2;
    }
  }
  return best;
}

ValueOpacity clampToPlot1D(double value, double opacity, ValueRange range) {
  return {std::clamp(value, std::min(range.min, range.max), std::max(range.min, range.max)),
          static_cast<float>(std::clamp(opacity, 0.0, 1.0))};
}

Color4 newPointColor(const TransferFunction1D& tf, double value, float opacity) {
  Color4 c{1, 1, 1, opacity};
  if (!tf.points.empty()) {
    c = evaluate(tf, value);
    c.a = opacity;
  }
  return c;
}

int insertionIndex1D(const TransferFunction1D& tf, double value) {
  const auto it = std::upper_bound(tf.points.begin(), tf.points.end(), value,
                                   [](double v, const TfPoint1D& p) { return v < p.value; });
  return static_cast<int>(it - tf.points.begin());
}

int indexAfterMove1D(const TransferFunction1D& tf, int index, double value) {
  // std::stable_sort puts the point after every other point of smaller value and after the points
  // of equal value that came before it.
  int k = 0;
  for (int j = 0; j < static_cast<int>(tf.points.size()); ++j) {
    if (j == index) continue;
    const double v = tf.points[static_cast<std::size_t>(j)].value;
    if (v < value || (v == value && j < index)) ++k;
  }
  return k;
}

int applyAdd1D(TransferFunction1D& tf, double value, const Color4& color) {
  const int k = insertionIndex1D(tf, value);
  tf.points.insert(tf.points.begin() + k, TfPoint1D{value, color});
  return k;
}

int applyMove1D(TransferFunction1D& tf, int index, double value, float opacity) {
  // The other points stay sorted, so taking the point out and putting it back at its new index is
  // the stable re-sort.
  const int k = indexAfterMove1D(tf, index, value);
  TfPoint1D p = tf.points[static_cast<std::size_t>(index)];
  p.value = value;
  p.color.a = opacity;
  tf.points.erase(tf.points.begin() + index);
  tf.points.insert(tf.points.begin() + k, p);
  return k;
}

VertexHit hitVertex2D(const TransferFunction2D& tf, const PlotMapping& map, Pixel mouse, float radius) {
  VertexHit best;
  float bestDistance2 = 0;
  for (std::size_t i = 0; i < tf.widgets.size(); ++i) {
    const std::vector<Point2>& vertices = tf.widgets[i].vertices;
    for (std::size_t j = 0; j < vertices.size(); ++j) {
      float d2 = 0;
      if (handleContains(map.toPixel(vertices[j]), mouse, radius, d2) && (best.polygon < 0 || d2 <= bestDistance2)) {
        best = {static_cast<int>(i), static_cast<int>(j)};
        bestDistance2 = d2;
      }
    }
  }
  return best;
}

int hitPolygon2D(const TransferFunction2D& tf, Point2 p) {
  for (int i = static_cast<int>(tf.widgets.size()) - 1; i >= 0; --i) {
    if (polygonContains(tf.widgets[static_cast<std::size_t>(i)].vertices, p)) return i;
  }
  return -1;
}

std::vector<Span> evenOddSpans(const std::vector<Pixel>& polygon, float y) {
  std::vector<float> crossings;
  for (std::size_t i = 0, n = polygon.size(); i < n; ++i) {
    const Pixel a = polygon[i], b = polygon[(i + 1) % n];
    // Half-open in y, so that a vertex exactly on the row counts once for the two edges it joins.
    if ((a.y > y) != (b.y > y)) crossings.push_back(a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y));
  }
  std::sort(crossings.begin(), crossings.end());
  std::vector<Span> spans;
  for (std::size_t i = 0; i + 1 < crossings.size(); i += 2) {
    if (crossings[i + 1] > crossings[i]) spans.push_back({crossings[i], crossings[i + 1]});
  }
  return spans;
}

Point2 clampToDomain2D(Point2 p, ValueRange range, double gradientMax) {
  return {std::clamp(p.x, std::min(range.min, range.max), std::max(range.min, range.max)),
          std::clamp(p.y, 0.0, std::max(0.0, gradientMax))};
}

Point2 clampTranslation2D(const std::vector<Point2>& vertices, Point2 delta, ValueRange range, double gradientMax) {
  if (vertices.empty()) return delta;
  double xLo = vertices[0].x, xHi = xLo, yLo = vertices[0].y, yHi = yLo;
  for (const Point2& v : vertices) {
    xLo = std::min(xLo, v.x), xHi = std::max(xHi, v.x);
    yLo = std::min(yLo, v.y), yHi = std::max(yHi, v.y);
  }
  // A polygon wider than the domain (only possible from a hand-edited file) does not move on that axis.
  const auto clampAxis = [](double d, double lo, double hi) { return lo <= hi ? std::clamp(d, lo, hi) : 0.0; };
  return {clampAxis(delta.x, range.min - xLo, range.max - xHi), clampAxis(delta.y, 0.0 - yLo, gradientMax - yHi)};
}

std::vector<Point2> defaultTriangle(ValueRange range, double gradientMax) {
  const double cx = 0.5 * (range.min + range.max), cy = 0.5 * gradientMax;
  const double hw = 0.1 * range.width(), hh = 0.1 * gradientMax;
  return {{cx - hw, cy - hh}, {cx + hw, cy - hh}, {cx, cy + hh}};
}

Color4 defaultPolygonColor(int n) {
  static constexpr std::array<Color4, 6> kPalette{{{1.0f, 0.6f, 0.2f, 0.4f},
                                                   {0.2f, 0.75f, 1.0f, 0.4f},
                                                   {0.45f, 0.9f, 0.3f, 0.4f},
                                                   {0.9f, 0.35f, 0.85f, 0.4f},
                                                   {1.0f, 0.9f, 0.25f, 0.4f},
                                                   {1.0f, 0.3f, 0.3f, 0.4f}}};
  const int k = ((n % 6) + 6) % 6;
  return kPalette[static_cast<std::size_t>(k)];
}

std::vector<int> dilationChoices(int current) {
  std::vector<int> choices{1, 3, 5, 7, 9};
  if (current >= 1 && current % 2 == 1 && std::find(choices.begin(), choices.end(), current) == choices.end()) {
    choices.insert(std::upper_bound(choices.begin(), choices.end(), current), current);
  }
  return choices;
}

std::vector<int> mergeTargets(const LhTransferFunction& tf, int fromId) {
  std::vector<int> targets;
  for (std::size_t i = 0; i < tf.clusters.size(); ++i) {
    if (tf.clusters[i].id != fromId) targets.push_back(static_cast<int>(i));
  }
  return targets;
}

std::string formatCount(double count) {
  const long long n = std::llround(count);
  std::string digits = std::to_string(n < 0 ? -n : n);
  std::string out;
  for (std::size_t i = 0; i < digits.size(); ++i) {
    if (i > 0 && (digits.size() - i) % 3 == 0) out += ',';
    out += digits[i];
  }
  return n < 0 ? "-" + out : out;
}

bool matchesExtension(const fs::path& file, const std::vector<std::string>& extensions) {
  if (extensions.empty()) return true;
  const std::string name = lowerCase(file.filename().string());
  for (const std::string& e : extensions) {
    std::string ext = lowerCase(e);
    if (!ext.empty() && ext[0] != '.') ext.insert(ext.begin(), '.');
    if (name.size() > ext.size() && name.ends_with(ext)) return true;
  }
  return false;
}

DirListing listDirectory(const fs::path& folder, const std::vector<std::string>& extensions, bool showHidden) {
  DirListing listing;
  listing.folder = folder;
  std::error_code ec;
  fs::directory_iterator it(folder, fs::directory_options::skip_permission_denied, ec);
  if (ec) {
    listing.error = fmt::format("cannot read {}: {}", folder.string(), ec.message());
    return listing;
  }
  for (const fs::directory_iterator end{}; it != end;) {
    const fs::directory_entry& e = *it;
    const std::string name = e.path().filename().string();
    if (showHidden || name.empty() || name[0] != '.') {
      std::error_code typeError;
      if (e.is_directory(typeError)) {
        listing.entries.push_back({name, true, 0});
      } else if (!typeError && e.is_regular_file(typeError) && matchesExtension(name, extensions)) {
        std::error_code sizeError;
        const std::uintmax_t size = e.file_size(sizeError);
        listing.entries.push_back({name, false, sizeError ? 0 : size});
      }
    }
    it.increment(ec);
    if (ec) {  // the entries read so far stay listed
      listing.error = fmt::format("cannot read all of {}: {}", folder.string(), ec.message());
      break;
    }
  }
  std::sort(listing.entries.begin(), listing.entries.end(), [](const DirEntry& a, const DirEntry& b) {
    if (a.folder != b.folder) return a.folder;
    const std::string la = lowerCase(a.name), lb = lowerCase(b.name);
    return la != lb ? la < lb : a.name < b.name;
  });
  return listing;
}

fs::path resolveName(const fs::path& folder, const std::string& name) {
  if (name.empty()) return folder;
  const fs::path p(name);
  return withoutTrailingSeparator((p.is_absolute() ? p : folder / p).lexically_normal());
}

fs::path normalizedFolder(const fs::path& folder) {
  std::error_code ec;
  fs::path p = fs::absolute(folder, ec);
  if (ec) p = folder;  // no current directory: keep what we have
  return withoutTrailingSeparator(p.lexically_normal());
}

fs::path parentFolder(const fs::path& folder) {
  const fs::path p = normalizedFolder(folder);
  if (p == p.root_path() || !p.has_parent_path()) return p;
  return p.parent_path();
}

std::string withDefaultExtension(const std::string& name, const std::vector<std::string>& extensions) {
  if (name.empty() || extensions.empty() || matchesExtension(name, extensions)) return name;
  const std::string& ext = extensions.front();
  return name + (ext.empty() || ext[0] == '.' ? ext : "." + ext);
}

std::string formatSize(std::uintmax_t bytes) {
  if (bytes < 1000) return fmt::format("{} B", bytes);
  static constexpr std::array<const char*, 5> kUnits{"kB", "MB", "GB", "TB", "PB"};
  double v = static_cast<double>(bytes) / 1000;
  std::size_t u = 0;
  // 999.95 kB would print as "1000.0 kB": move to the next unit first.
  while (v >= 999.95 && u + 1 < kUnits.size()) v /= 1000, ++u;
  return fmt::format("{:.1f} {}", v, kUnits[u]);
}

}  // namespace lhvis::app
