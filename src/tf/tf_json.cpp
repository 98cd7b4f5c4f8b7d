#include "tf/tf_json.hpp"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <initializer_list>
#include <sstream>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/user_file.hpp"
#include "io/atomic_file.hpp"
#include "tf/paraview_preset.hpp"
#include "tf/tf_json_util.hpp"

namespace lhvis {

using nlohmann::json;
using nlohmann::ordered_json;
using namespace tfjson;

namespace {

// --- writing ----------------------------------------------------------------------------------

ordered_json pointJson(const Point2& p) { return ordered_json::array({p.x, p.y}); }

void putColor(ordered_json& o, const Color4& c) {
  o["color"] = ordered_json::array({shortFloat(c.r), shortFloat(c.g), shortFloat(c.b)});
  o["opacity"] = shortFloat(c.a);
}

ordered_json header(TfKind kind, const std::string& name) {
  ordered_json j;
  j["format"] = "lhvis-tf";
  j["version"] = kTfFormatVersion;
  j["kind"] = toString(kind);
  if (!name.empty()) j["name"] = name;
  return j;
}

ordered_json toJson1D(const TransferFunction1D& tf) {
  ordered_json j = header(TfKind::Intensity1D, tf.name);
  j["points"] = ordered_json::array();
  for (const TfPoint1D& p : tf.points) {
    ordered_json o;
    o["value"] = p.value;
    putColor(o, p.color);
    j["points"].push_back(o);
  }
  return j;
}

ordered_json toJson2D(const TransferFunction2D& tf) {
  ordered_json j = header(TfKind::IntensityGradient2D, tf.name);
  j["widgets"] = ordered_json::array();
  for (const PolygonWidget& w : tf.widgets) {
    ordered_json o;
    if (!w.name.empty()) o["name"] = w.name;
    putColor(o, w.color);
    o["polygon"] = ordered_json::array();
    for (const Point2& p : w.vertices) o["polygon"].push_back(pointJson(p));
    j["widgets"].push_back(o);
  }
  return j;
}

ordered_json toJsonLh(const LhTransferFunction& tf) {
  ordered_json j = header(TfKind::Lh, tf.name);
  j["grid"] = {{"width", tf.grid.width},
               {"height", tf.grid.height},
               {"low_range", ordered_json::array({tf.grid.low.min, tf.grid.low.max})},
               {"high_range", ordered_json::array({tf.grid.high.min, tf.grid.high.max})}};
  j["histogram"] = tf.histogram == LhHistogramKind::Mirrored ? "mirrored" : "standard";
  // Run-length code of the map, x (F_L) fastest: [id, count, id, count, ...]. Cluster maps are
  // large uniform regions, so a 256 x 256 map takes a few hundred numbers instead of 65536.
  ordered_json runs = ordered_json::array();
  for (std::size_t i = 0; i < tf.binCluster.size();) {
    std::size_t e = i;
    while (e < tf.binCluster.size() && tf.binCluster[e] == tf.binCluster[i]) ++e;
    runs.push_back(tf.binCluster[i]);
    runs.push_back(e - i);
    i = e;
  }
  j["bins"] = {{"encoding", "rle"}, {"runs", runs}};
  j["clusters"] = ordered_json::array();
  for (const ClusterStyle& c : tf.clusters) {
    ordered_json o;
    o["id"] = c.id;
    if (!c.name.empty()) o["name"] = c.name;
    putColor(o, c.color);
    o["visible"] = c.visible;
    if (c.mode) o["mode"] = pointJson(*c.mode);
    if (c.weight) o["weight"] = *c.weight;
    j["clusters"].push_back(o);
  }
  j["dilation"] = tf.dilation;
  j["gradient_weighting"] = {{"enabled", tf.gradientWeighting.enabled},
                             {"percentile", tf.gradientWeighting.percentile},
                             {"reference", tf.gradientWeighting.reference}};
  j["edits"] = ordered_json::array();
  for (const LhEdit& e : tf.edits) {
    ordered_json o;
    o["shape"] = e.shape == LhEditShape::Rectangle ? "rectangle" : "polygon";
    ordered_json pts = ordered_json::array();
    for (const Point2& p : e.vertices) pts.push_back(pointJson(p));
    o[e.shape == LhEditShape::Rectangle ? "corners" : "vertices"] = pts;
    putColor(o, e.color);
    j["edits"].push_back(o);
  }
  return j;
}

// --- reading ----------------------------------------------------------------------------------

TransferFunction1D fromJson1D(const Reader& r, const json& j) {
  r.allowKeys(j, "", {"format", "version", "kind", "name", "metadata", "points"});
  TransferFunction1D tf;
  tf.name = r.optString(j, "", "name");
  const json& pts = r.array(r.at(j, "", "points"), "/points");
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const std::string p = fmt::format("/points/{}", i);
    const json& o = r.object(pts[i], p);
    r.allowKeys(o, p, {"value", "color", "opacity"});
    TfPoint1D q;
    q.value = r.number(r.at(o, p, "value"), p + "/value");
    q.color = r.color(o, p);
    tf.points.push_back(q);
  }
  validateTf1D(tf, r.subject());
  return tf;
}

TransferFunction2D fromJson2D(const Reader& r, const json& j) {
  r.allowKeys(j, "", {"format", "version", "kind", "name", "metadata", "widgets"});
  TransferFunction2D tf;
  tf.name = r.optString(j, "", "name");
  const json& ws = r.array(r.at(j, "", "widgets"), "/widgets");
  for (std::size_t i = 0; i < ws.size(); ++i) {
    const std::string p = fmt::format("/widgets/{}", i);
    const json& o = r.object(ws[i], p);
    r.allowKeys(o, p, {"name", "color", "opacity", "polygon"});
    PolygonWidget w;
    w.name = r.optString(o, p, "name");
    w.color = r.color(o, p);
    w.vertices = r.points(r.at(o, p, "polygon"), p + "/polygon");
    tf.widgets.push_back(w);
  }
  validateTf2D(tf, r.subject());
  return tf;
}

LhTransferFunction fromJsonLh(const Reader& r, const json& j) {
  r.allowKeys(j, "", {"format", "version", "kind", "name", "metadata", "grid", "histogram", "bins", "clusters", "dilation",
                      "gradient_weighting", "edits"});
  LhTransferFunction tf;
  tf.name = r.optString(j, "", "name");
  const json& g = r.object(r.at(j, "", "grid"), "/grid");
  r.allowKeys(g, "/grid", {"width", "height", "low_range", "high_range"});
  tf.grid.width = r.integer(r.at(g, "/grid", "width"), "/grid/width", 1, 4096);
  tf.grid.height = r.integer(r.at(g, "/grid", "height"), "/grid/height", 1, 4096);
  const Point2 lo = r.point(r.at(g, "/grid", "low_range"), "/grid/low_range");
  const Point2 hi = r.point(r.at(g, "/grid", "high_range"), "/grid/high_range");
  tf.grid.low = {lo.x, lo.y};
  tf.grid.high = {hi.x, hi.y};
  if (j.contains("histogram")) {
    const std::string h = r.string(j["histogram"], "/histogram");
    if (h == "standard") tf.histogram = LhHistogramKind::Standard;
    else if (h == "mirrored") tf.histogram = LhHistogramKind::Mirrored;
    else r.fail("/histogram", fmt::format("must be \"standard\" or \"mirrored\", got \"{}\"", h));
  }

  const json& bins = r.object(r.at(j, "", "bins"), "/bins");
  r.allowKeys(bins, "/bins", {"encoding", "runs"});
  const std::string enc = r.string(r.at(bins, "/bins", "encoding"), "/bins/encoding");
  if (enc != "rle") r.fail("/bins/encoding", fmt::format("must be \"rle\", got \"{}\"", enc));
  const json& runs = r.array(r.at(bins, "/bins", "runs"), "/bins/runs");
  if (runs.size() % 2 != 0) r.fail("/bins/runs", "must hold pairs [cluster id, count, ...]; its length is odd");
  const int64_t total = int64_t{tf.grid.width} * tf.grid.height;
  int64_t filled = 0;
  tf.binCluster.reserve(static_cast<std::size_t>(total));
  for (std::size_t i = 0; i < runs.size(); i += 2) {
    const int id = r.integer(runs[i], fmt::format("/bins/runs/{}", i), -1, 1 << 30);
    const int count = r.integer(runs[i + 1], fmt::format("/bins/runs/{}", i + 1), 1, 4096 * 4096);
    if (filled + count > total)
      r.fail("/bins/runs", fmt::format("the runs cover more than the {} x {} = {} bins", tf.grid.width, tf.grid.height, total));
    tf.binCluster.insert(tf.binCluster.end(), static_cast<std::size_t>(count), id);
    filled += count;
  }
  if (filled != total)
    r.fail("/bins/runs", fmt::format("the runs cover {} bins, but the {} x {} grid has {}", filled, tf.grid.width,
                                     tf.grid.height, total));

  const json& cs = r.array(r.at(j, "", "clusters"), "/clusters");
  for (std::size_t i = 0; i < cs.size(); ++i) {
    const std::string p = fmt::format("/clusters/{}", i);
    const json& o = r.object(cs[i], p);
    r.allowKeys(o, p, {"id", "name", "color", "opacity", "visible", "mode", "weight"});
    ClusterStyle c;
    c.id = r.integer(r.at(o, p, "id"), p + "/id", 0, 1 << 30);
    c.name = r.optString(o, p, "name");
    c.color = r.color(o, p);
    c.visible = o.contains("visible") ? r.boolean(o["visible"], p + "/visible") : true;
    if (o.contains("mode")) c.mode = r.point(o["mode"], p + "/mode");
    if (o.contains("weight")) c.weight = r.number(o["weight"], p + "/weight");
    tf.clusters.push_back(c);
  }
  if (j.contains("dilation")) tf.dilation = r.integer(j["dilation"], "/dilation", 1, 63);
  if (j.contains("gradient_weighting")) {
    const json& o = r.object(j["gradient_weighting"], "/gradient_weighting");
    r.allowKeys(o, "/gradient_weighting", {"enabled", "percentile", "reference"});
    if (o.contains("enabled")) tf.gradientWeighting.enabled = r.boolean(o["enabled"], "/gradient_weighting/enabled");
    if (o.contains("percentile")) tf.gradientWeighting.percentile = r.number(o["percentile"], "/gradient_weighting/percentile");
    if (o.contains("reference")) tf.gradientWeighting.reference = r.number(o["reference"], "/gradient_weighting/reference");
  }
  if (j.contains("edits")) {
    const json& es = r.array(j["edits"], "/edits");
    for (std::size_t i = 0; i < es.size(); ++i) {
      const std::string p = fmt::format("/edits/{}", i);
      const json& o = r.object(es[i], p);
      LhEdit e;
      const std::string shape = r.string(r.at(o, p, "shape"), p + "/shape");
      if (shape == "rectangle") {
        r.allowKeys(o, p, {"shape", "corners", "color", "opacity"});
        e.shape = LhEditShape::Rectangle;
        e.vertices = r.points(r.at(o, p, "corners"), p + "/corners");
        if (e.vertices.size() != 2) r.fail(p + "/corners", "a rectangle needs exactly two corners [[L, H], [L, H]]");
      } else if (shape == "polygon") {
        r.allowKeys(o, p, {"shape", "vertices", "color", "opacity"});
        e.shape = LhEditShape::Polygon;
        e.vertices = r.points(r.at(o, p, "vertices"), p + "/vertices");
      } else {
        r.fail(p + "/shape", fmt::format("must be \"rectangle\" or \"polygon\", got \"{}\"", shape));
      }
      e.color = r.color(o, p);
      tf.edits.push_back(e);
    }
  }
  validateTfLh(tf, r.subject());
  return tf;
}

std::string readFile(const std::filesystem::path& path) { return readUserFile(path, "transfer function file"); }

}  // namespace

ordered_json toJson(const TransferFunction& tf) {
  switch (kindOf(tf)) {
    case TfKind::Intensity1D: return toJson1D(std::get<TransferFunction1D>(tf));
    case TfKind::IntensityGradient2D: return toJson2D(std::get<TransferFunction2D>(tf));
    case TfKind::Lh: return toJsonLh(std::get<LhTransferFunction>(tf));
  }
  return {};
}

namespace {
TransferFunction fromJsonDocument(const json& j, const std::string& subject) {
  const Reader r(subject);
  if (!j.is_object()) r.fail("", "a transfer function must be a JSON object {\"format\": \"lhvis-tf\", ...}");
  if (!j.contains("format") || !j["format"].is_string() || j["format"].get<std::string>() != "lhvis-tf")
    r.fail("/format", "must be \"lhvis-tf\" (is this a transfer function file?)");
  const int version = r.integer(r.at(j, "", "version"), "/version", std::numeric_limits<int>::min(), std::numeric_limits<int>::max());
  if (version != kTfFormatVersion)
    r.fail("/version", fmt::format("version {} is not supported (this lhvis reads version {})", version, kTfFormatVersion));
  const std::string kind = r.string(r.at(j, "", "kind"), "/kind");
  if (kind == "1d") return fromJson1D(r, j);
  if (kind == "2d") return fromJson2D(r, j);
  if (kind == "lh") return fromJsonLh(r, j);
  r.fail("/kind", fmt::format("unknown kind \"{}\" (expected \"1d\", \"2d\" or \"lh\")", kind));
}
}  // namespace

TransferFunction transferFunctionFromJson(const json& j, const std::string& subject) {
  return readingJson(subject, [&] { return fromJsonDocument(j, subject); });
}

std::string transferFunctionToString(const TransferFunction& tf) { return toJson(tf).dump(2) + "\n"; }

TransferFunction transferFunctionFromString(std::string_view text, const std::string& subject) {
  return transferFunctionFromJson(parseJsonText(text, subject), subject);
}

TransferFunction loadTransferFunction(const std::filesystem::path& path, const std::string& presetName) {
  const std::string subject = path.string();
  const json j = parseJsonText(readFile(path), subject);
  if (looksLikeParaViewPreset(j)) {
    ParaViewImportOptions o;
    o.name = presetName;
    return readingJson(subject, [&] { return importParaViewPreset(j, subject, o); });
  }
  return transferFunctionFromJson(j, subject);
}

void saveTransferFunction(const std::filesystem::path& path, const TransferFunction& tf) {
  writeFileAtomically(path, transferFunctionToString(tf));
}

}  // namespace lhvis
