#include "app/commands.hpp"

#include <charconv>
#include <cmath>
#include <sstream>

#include <fmt/format.h>

namespace lhvis::app {
namespace {

std::vector<std::string> splitWords(std::string_view line) {
  std::vector<std::string> words;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    if (i >= line.size()) break;
    std::string w;
    if (line[i] == '"') {  // a quoted word (paths with spaces)
      ++i;
      while (i < line.size() && line[i] != '"') w += line[i++];
      if (i >= line.size()) throw ScriptError("a quote is not closed");
      ++i;
    } else {
      while (i < line.size() && line[i] != ' ' && line[i] != '\t' && line[i] != '\r') w += line[i++];
    }
    words.push_back(std::move(w));
  }
  return words;
}

class Args {
 public:
  explicit Args(std::vector<std::string> w) : w_(std::move(w)) {}
  const std::string& name() const { return w_[0]; }
  std::size_t count() const { return w_.size() - 1; }
  void expect(std::size_t n, const char* usage) const {
    if (count() != n) throw ScriptError(fmt::format("{} takes {} argument{}: {}", name(), n, n == 1 ? "" : "s", usage));
  }
  void expectAtLeast(std::size_t n, const char* usage) const {
    if (count() < n) throw ScriptError(fmt::format("{} takes at least {} arguments: {}", name(), n, usage));
  }
  const std::string& word(std::size_t i) const { return w_[i + 1]; }
  double number(std::size_t i) const {
    const std::string& s = word(i);
    double v = 0;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    if (r.ec != std::errc() || r.ptr != s.data() + s.size() || !std::isfinite(v))
      throw ScriptError(fmt::format("{}: '{}' is not a number", name(), s));
    return v;
  }
  int64_t integer(std::size_t i) const {
    const std::string& s = word(i);
    int64_t v = 0;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    if (r.ec != std::errc() || r.ptr != s.data() + s.size())
      throw ScriptError(fmt::format("{}: '{}' is not a whole number", name(), s));
    return v;
  }
  int smallInteger(std::size_t i) const {
    const int64_t v = integer(i);
    if (v < -(int64_t{1} << 30) || v > (int64_t{1} << 30)) throw ScriptError(fmt::format("{}: {} is out of range", name(), v));
    return static_cast<int>(v);
  }
  bool onOff(std::size_t i) const {
    if (word(i) == "on") return true;
    if (word(i) == "off") return false;
    throw ScriptError(fmt::format("{}: expected on or off, got '{}'", name(), word(i)));
  }
  Color4 color(std::size_t i) const {
    return {static_cast<float>(number(i)), static_cast<float>(number(i + 1)), static_cast<float>(number(i + 2)),
            static_cast<float>(number(i + 3))};
  }

 private:
  std::vector<std::string> w_;
};

Panel parsePanel(const std::string& s) {
  for (Panel p : {Panel::Window, Panel::View3D, Panel::Axial, Panel::Coronal, Panel::Sagittal, Panel::Lh})
    if (s == toString(p)) return p;
  throw ScriptError(fmt::format("screenshot: unknown panel '{}' (window, 3d, axial, coronal, sagittal, lh)", s));
}

SliceAxis parseAxis(const std::string& s) {
  for (SliceAxis a : {SliceAxis::Axial, SliceAxis::Coronal, SliceAxis::Sagittal})
    if (s == toString(a)) return a;
  throw ScriptError(fmt::format("slice: unknown view '{}' (axial, coronal, sagittal)", s));
}

std::string quoted(const std::string& s) {
  return s.find_first_of(" \t") == std::string::npos && !s.empty() ? s : "\"" + s + "\"";
}
std::string num(double v) { return fmt::format("{}", v); }
std::string num(float v) { return fmt::format("{}", v); }  // the shortest text that reads back as this float
std::string colorText(const Color4& c) { return fmt::format("{} {} {} {}", c.r, c.g, c.b, c.a); }
const char* onOff(bool b) { return b ? "on" : "off"; }

}  // namespace

std::string_view toString(Panel p) {
  switch (p) {
    case Panel::Window: return "window";
    case Panel::View3D: return "3d";
    case Panel::Axial: return "axial";
    case Panel::Coronal: return "coronal";
    case Panel::Sagittal: return "sagittal";
    case Panel::Lh: return "lh";
  }
  return "window";
}

std::string_view toString(SliceAxis a) {
  switch (a) {
    case SliceAxis::Axial: return "axial";
    case SliceAxis::Coronal: return "coronal";
    case SliceAxis::Sagittal: return "sagittal";
  }
  return "axial";
}

std::string_view toString(TfMode m) {
  switch (m) {
    case TfMode::Lh: return "lh";
    case TfMode::Intensity1D: return "1d";
    case TfMode::Intensity2D: return "2d";
  }
  return "lh";
}

std::optional<Command> parseCommand(std::string_view line) {
  std::vector<std::string> words = splitWords(line);
  if (words.empty() || words[0][0] == '#') return std::nullopt;
  const Args a(std::move(words));
  const std::string& n = a.name();
  if (n == "open") return a.expect(1, "open PATH"), Command{cmd::Open{a.word(0)}};
  if (n == "wait") return a.expect(0, "wait"), Command{cmd::Wait{}};
  if (n == "cancel") return a.expect(0, "cancel"), Command{cmd::Cancel{}};
  if (n == "click" || n == "shift-click") {
    a.expect(3, "click X Y Z");
    return cmd::Click{a.integer(0), a.integer(1), a.integer(2), n == "shift-click"};
  }
  if (n == "clear-selection") return a.expect(0, "clear-selection"), Command{cmd::ClearSelection{}};
  if (n == "bandwidth") return a.expect(1, "bandwidth B"), Command{cmd::Bandwidth{a.number(0)}};
  if (n == "kernel") {
    a.expect(1, "kernel epanechnikov|normal");
    const auto k = parseMeanShiftKernel(a.word(0));
    if (!k) throw ScriptError(fmt::format("kernel: unknown kernel '{}' (epanechnikov, normal)", a.word(0)));
    return cmd::Kernel{*k};
  }
  if (n == "mirrored") return a.expect(1, "mirrored on|off"), Command{cmd::Mirrored{a.onOff(0)}};
  if (n == "split") return a.expect(1, "split on|off"), Command{cmd::Split{a.onOff(0)}};
  if (n == "holders") return a.expect(1, "holders on|off"), Command{cmd::HoldersApart{a.onOff(0)}};
  if (n == "thin-layer") {
    if (a.count() != 1 && a.count() != 4) throw ScriptError("thin-layer takes 1 or 4 arguments: thin-layer VALUE [X Y Z]");
    cmd::ThinLayer t{a.number(0), std::nullopt};
    if (a.count() == 4) t.voxel = std::array<int64_t, 3>{a.integer(1), a.integer(2), a.integer(3)};
    return t;
  }
  if (n == "clear-thin-layers") return a.expect(0, "clear-thin-layers"), Command{cmd::ClearThinLayers{}};
  if (n == "orbit") return a.expect(2, "orbit AZIMUTH ELEVATION"), Command{cmd::Orbit{a.number(0), a.number(1)}};
  if (n == "rotate") return a.expect(2, "rotate DAZIMUTH DELEVATION"), Command{cmd::Rotate{a.number(0), a.number(1)}};
  if (n == "pan") return a.expect(2, "pan DX DY"), Command{cmd::Pan{a.number(0), a.number(1)}};
  if (n == "zoom") return a.expect(1, "zoom F"), Command{cmd::Zoom{a.number(0)}};
  if (n == "reset-camera") return a.expect(0, "reset-camera"), Command{cmd::ResetCamera{}};
  if (n == "mode") {
    a.expect(1, "mode dvr|mip");
    if (a.word(0) == "dvr") return cmd::Mode{CompositingMode::FrontToBack};
    if (a.word(0) == "mip") return cmd::Mode{CompositingMode::MaximumIntensity};
    throw ScriptError(fmt::format("mode: unknown mode '{}' (dvr, mip)", a.word(0)));
  }
  if (n == "shading") return a.expect(1, "shading on|off"), Command{cmd::Shading{a.onOff(0)}};
  if (n == "step") return a.expect(1, "step S"), Command{cmd::Step{a.number(0)}};
  if (n == "slice") return a.expect(2, "slice axial|coronal|sagittal N"), Command{cmd::Slice{parseAxis(a.word(0)), a.integer(1)}};
  if (n == "window") return a.expect(2, "window WIDTH LEVEL"), Command{cmd::Window{a.number(0), a.number(1)}};
  if (n == "overlay") return a.expect(1, "overlay OPACITY"), Command{cmd::Overlay{static_cast<float>(a.number(0))}};
  if (n == "lh-view") {
    a.expect(1, "lh-view standard|mirrored");
    if (a.word(0) != "standard" && a.word(0) != "mirrored")
      throw ScriptError(fmt::format("lh-view: expected standard or mirrored, got '{}'", a.word(0)));
    return cmd::LhView{a.word(0) == "mirrored"};
  }
  if (n == "tf") return a.expect(1, "tf FILE"), Command{cmd::LoadTf{a.word(0)}};
  if (n == "save-tf") return a.expect(1, "save-tf FILE"), Command{cmd::SaveTf{a.word(0)}};
  if (n == "tf-mode") {
    a.expect(1, "tf-mode lh|1d|2d");
    for (TfMode m : {TfMode::Lh, TfMode::Intensity1D, TfMode::Intensity2D})
      if (a.word(0) == toString(m)) return cmd::SetTfMode{m};
    throw ScriptError(fmt::format("tf-mode: unknown mode '{}' (lh, 1d, 2d)", a.word(0)));
  }
  if (n == "tf1d-add") return a.expect(5, "tf1d-add VALUE R G B A"), Command{cmd::Tf1DAdd{a.number(0), a.color(1)}};
  if (n == "tf1d-move") {
    a.expect(3, "tf1d-move INDEX VALUE OPACITY");
    return cmd::Tf1DMove{a.smallInteger(0), a.number(1), static_cast<float>(a.number(2))};
  }
  if (n == "tf1d-color") return a.expect(5, "tf1d-color INDEX R G B A"), Command{cmd::Tf1DColor{a.smallInteger(0), a.color(1)}};
  if (n == "tf1d-delete") return a.expect(1, "tf1d-delete INDEX"), Command{cmd::Tf1DDelete{a.smallInteger(0)}};
  if (n == "tf2d-add") {
    a.expectAtLeast(10, "tf2d-add R G B A X1 Y1 X2 Y2 X3 Y3 [X Y ...]");
    if ((a.count() - 4) % 2 != 0) throw ScriptError("tf2d-add: the vertices come in X Y pairs");
    cmd::Tf2DAdd c{a.color(0), {}};
    for (std::size_t i = 4; i < a.count(); i += 2) c.vertices.push_back({a.number(i), a.number(i + 1)});
    return c;
  }
  if (n == "tf2d-move") {
    a.expect(4, "tf2d-move POLYGON VERTEX X Y");
    return cmd::Tf2DMove{a.smallInteger(0), a.smallInteger(1), {a.number(2), a.number(3)}};
  }
  if (n == "tf2d-color") return a.expect(5, "tf2d-color POLYGON R G B A"), Command{cmd::Tf2DColor{a.smallInteger(0), a.color(1)}};
  if (n == "tf2d-delete") return a.expect(1, "tf2d-delete POLYGON"), Command{cmd::Tf2DDelete{a.smallInteger(0)}};
  if (n == "cluster") {
    a.expectAtLeast(2, "cluster ID visible on|off | opacity A | color R G B");
    const int id = a.smallInteger(0);
    const std::string& what = a.word(1);
    if (what == "visible") return a.expect(3, "cluster ID visible on|off"), Command{cmd::ClusterVisible{id, a.onOff(2)}};
    if (what == "opacity")
      return a.expect(3, "cluster ID opacity A"), Command{cmd::ClusterOpacity{id, static_cast<float>(a.number(2))}};
    if (what == "color") {
      a.expect(5, "cluster ID color R G B");
      return cmd::ClusterColor{id, static_cast<float>(a.number(2)), static_cast<float>(a.number(3)),
                               static_cast<float>(a.number(4))};
    }
    throw ScriptError(fmt::format("cluster: unknown property '{}' (visible, opacity, color)", what));
  }
  if (n == "merge") return a.expect(2, "merge FROM INTO"), Command{cmd::Merge{a.smallInteger(0), a.smallInteger(1)}};
  if (n == "dilation") return a.expect(1, "dilation N"), Command{cmd::Dilation{a.smallInteger(0)}};
  if (n == "gradient-weighting") return a.expect(1, "gradient-weighting on|off"), Command{cmd::GradientWeighting{a.onOff(0)}};
  if (n == "screenshot") {
    a.expect(2, "screenshot window|3d|axial|coronal|sagittal|lh FILE");
    return cmd::Screenshot{parsePanel(a.word(0)), a.word(1)};
  }
  if (n == "state") return a.expect(1, "state FILE"), Command{cmd::State{a.word(0)}};
  if (n == "save-session") return a.expect(1, "save-session FILE"), Command{cmd::SaveSession{a.word(0)}};
  if (n == "load-session") return a.expect(1, "load-session FILE"), Command{cmd::LoadSession{a.word(0)}};
  if (n == "export-labels") return a.expect(1, "export-labels DIR"), Command{cmd::ExportLabels{a.word(0)}};
  if (n == "size") return a.expect(2, "size WIDTH HEIGHT"), Command{cmd::Size{a.smallInteger(0), a.smallInteger(1)}};
  if (n == "quit") return a.expect(0, "quit"), Command{cmd::Quit{}};
  throw ScriptError(fmt::format("unknown command '{}'", n));
}

std::string toScriptLine(const Command& c) {
  struct Printer {
    std::string operator()(const cmd::Open& o) const { return "open " + quoted(o.path); }
    std::string operator()(const cmd::Wait&) const { return "wait"; }
    std::string operator()(const cmd::Cancel&) const { return "cancel"; }
    std::string operator()(const cmd::Click& o) const {
      return fmt::format("{} {} {} {}", o.add ? "shift-click" : "click", o.x, o.y, o.z);
    }
    std::string operator()(const cmd::ClearSelection&) const { return "clear-selection"; }
    std::string operator()(const cmd::Bandwidth& o) const { return "bandwidth " + num(o.value); }
    std::string operator()(const cmd::Kernel& o) const { return "kernel " + std::string(toString(o.kernel)); }
    std::string operator()(const cmd::Mirrored& o) const { return std::string("mirrored ") + onOff(o.on); }
    std::string operator()(const cmd::Split& o) const { return std::string("split ") + onOff(o.on); }
    std::string operator()(const cmd::HoldersApart& o) const { return std::string("holders ") + onOff(o.on); }
    std::string operator()(const cmd::ThinLayer& o) const {
      return "thin-layer " + num(o.value) + (o.voxel ? fmt::format(" {} {} {}", (*o.voxel)[0], (*o.voxel)[1], (*o.voxel)[2]) : "");
    }
    std::string operator()(const cmd::ClearThinLayers&) const { return "clear-thin-layers"; }
    std::string operator()(const cmd::Orbit& o) const { return "orbit " + num(o.azimuth) + " " + num(o.elevation); }
    std::string operator()(const cmd::Rotate& o) const { return "rotate " + num(o.dAzimuth) + " " + num(o.dElevation); }
    std::string operator()(const cmd::Pan& o) const { return "pan " + num(o.dx) + " " + num(o.dy); }
    std::string operator()(const cmd::Zoom& o) const { return "zoom " + num(o.factor); }
    std::string operator()(const cmd::ResetCamera&) const { return "reset-camera"; }
    std::string operator()(const cmd::Mode& o) const {
      return o.mode == CompositingMode::MaximumIntensity ? "mode mip" : "mode dvr";
    }
    std::string operator()(const cmd::Shading& o) const { return std::string("shading ") + onOff(o.on); }
    std::string operator()(const cmd::Step& o) const { return "step " + num(o.step); }
    std::string operator()(const cmd::Slice& o) const { return fmt::format("slice {} {}", toString(o.axis), o.position); }
    std::string operator()(const cmd::Window& o) const { return "window " + num(o.width) + " " + num(o.level); }
    std::string operator()(const cmd::Overlay& o) const { return "overlay " + num(o.opacity); }
    std::string operator()(const cmd::LhView& o) const { return o.mirrored ? "lh-view mirrored" : "lh-view standard"; }
    std::string operator()(const cmd::LoadTf& o) const { return "tf " + quoted(o.path); }
    std::string operator()(const cmd::SaveTf& o) const { return "save-tf " + quoted(o.path); }
    std::string operator()(const cmd::SetTfMode& o) const { return "tf-mode " + std::string(toString(o.mode)); }
    std::string operator()(const cmd::Tf1DAdd& o) const { return "tf1d-add " + num(o.value) + " " + colorText(o.color); }
    std::string operator()(const cmd::Tf1DMove& o) const {
      return fmt::format("tf1d-move {} {} {}", o.index, num(o.value), num(o.opacity));
    }
    std::string operator()(const cmd::Tf1DColor& o) const { return fmt::format("tf1d-color {} {}", o.index, colorText(o.color)); }
    std::string operator()(const cmd::Tf1DDelete& o) const { return fmt::format("tf1d-delete {}", o.index); }
    std::string operator()(const cmd::Tf2DAdd& o) const {
      std::string s = "tf2d-add " + colorText(o.color);
      for (const Point2& p : o.vertices) s += " " + num(p.x) + " " + num(p.y);
      return s;
    }
    std::string operator()(const cmd::Tf2DMove& o) const {
      return fmt::format("tf2d-move {} {} {} {}", o.polygon, o.vertex, num(o.to.x), num(o.to.y));
    }
    std::string operator()(const cmd::Tf2DColor& o) const { return fmt::format("tf2d-color {} {}", o.polygon, colorText(o.color)); }
    std::string operator()(const cmd::Tf2DDelete& o) const { return fmt::format("tf2d-delete {}", o.polygon); }
    std::string operator()(const cmd::ClusterVisible& o) const { return fmt::format("cluster {} visible {}", o.cluster, onOff(o.visible)); }
    std::string operator()(const cmd::ClusterOpacity& o) const { return fmt::format("cluster {} opacity {}", o.cluster, num(o.opacity)); }
    std::string operator()(const cmd::ClusterColor& o) const {
      return fmt::format("cluster {} color {} {} {}", o.cluster, num(o.r), num(o.g), num(o.b));
    }
    std::string operator()(const cmd::Merge& o) const { return fmt::format("merge {} {}", o.from, o.into); }
    std::string operator()(const cmd::Dilation& o) const { return fmt::format("dilation {}", o.size); }
    std::string operator()(const cmd::GradientWeighting& o) const { return std::string("gradient-weighting ") + onOff(o.on); }
    std::string operator()(const cmd::Screenshot& o) const { return fmt::format("screenshot {} {}", toString(o.panel), quoted(o.path)); }
    std::string operator()(const cmd::State& o) const { return "state " + quoted(o.path); }
    std::string operator()(const cmd::SaveSession& o) const { return "save-session " + quoted(o.path); }
    std::string operator()(const cmd::LoadSession& o) const { return "load-session " + quoted(o.path); }
    std::string operator()(const cmd::ExportLabels& o) const { return "export-labels " + quoted(o.dir); }
    std::string operator()(const cmd::Size& o) const { return fmt::format("size {} {}", o.width, o.height); }
    std::string operator()(const cmd::Quit&) const { return "quit"; }
  };
  return std::visit(Printer{}, c);
}

}  // namespace lhvis::app
