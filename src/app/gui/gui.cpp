#include "app/gui/gui.hpp"

#include <epoxy/gl.h>
// epoxy first: it provides the GL declarations GLFW would otherwise look for.
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>
#include <imgui.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cmath>
#include <cstdio>
#include <optional>
#include <vector>

#include <fmt/format.h>

#include "app/gui/widgets.hpp"
#include "app/script_player.hpp"
#include "app/slice_geometry.hpp"
#include "app/viewer.hpp"
#include "core/error.hpp"
#include "io/png.hpp"
#include "render/camera.hpp"
#if LHVIS_HAVE_GL
#include "render/gl/gl_context.hpp"
#include "render/gl/gl_ray_caster.hpp"
#endif

namespace lhvis::app::gui {
namespace {
namespace fs = std::filesystem;

// An RGBA texture that follows a PanelImage (uploaded only when its version changes).
class Texture {
 public:
  ~Texture() {
    if (id_) glDeleteTextures(1, &id_);
  }
  void follow(const PanelImage& p, bool smooth) {
    if (p.version == version_ && id_) return;
    version_ = p.version;
    if (!id_) glGenTextures(1, &id_);
    glBindTexture(GL_TEXTURE_2D, id_);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, smooth ? GL_LINEAR : GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, smooth ? GL_LINEAR : GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    width_ = p.image.width, height_ = p.image.height;
    if (width_ > 0 && height_ > 0)
      glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA8, width_, height_, 0, GL_RGBA, GL_UNSIGNED_BYTE, p.image.pixels.data());
  }
  ImTextureID id() const { return reinterpret_cast<ImTextureID>(static_cast<intptr_t>(id_)); }
  bool empty() const { return width_ <= 0 || height_ <= 0; }

 private:
  GLuint id_ = 0;
  uint64_t version_ = ~uint64_t{0};
  int width_ = 0, height_ = 0;
};

struct Rect {
  ImVec2 min, max;
  float width() const { return max.x - min.x; }
  float height() const { return max.y - min.y; }
};

// Fits an image of aspect w:h into r, centred.
Rect fit(const Rect& r, double w, double h) {
  if (!(w > 0 && h > 0)) return r;
  const float s = static_cast<float>(std::min(r.width() / w, r.height() / h));
  const float iw = static_cast<float>(w) * s, ih = static_cast<float>(h) * s;
  const ImVec2 c{(r.min.x + r.max.x) / 2, (r.min.y + r.max.y) / 2};
  return {{c.x - iw / 2, c.y - ih / 2}, {c.x + iw / 2, c.y + ih / 2}};
}

// A draggable bar between two panels; returns the drag in pixels along its axis.
float splitter(const char* id, bool vertical, float length, float thickness = 6) {
  ImGui::InvisibleButton(id, vertical ? ImVec2(thickness, length) : ImVec2(length, thickness));
  const bool active = ImGui::IsItemActive(), hovered = ImGui::IsItemHovered();
  if (hovered || active) ImGui::SetMouseCursor(vertical ? ImGuiMouseCursor_ResizeEW : ImGuiMouseCursor_ResizeNS);
  const ImVec2 a = ImGui::GetItemRectMin(), b = ImGui::GetItemRectMax();
  ImGui::GetWindowDrawList()->AddRectFilled(a, b, ImGui::GetColorU32(active ? ImGuiCol_SeparatorActive
                                                                            : hovered ? ImGuiCol_SeparatorHovered
                                                                                      : ImGuiCol_Separator));
  return active ? (vertical ? ImGui::GetIO().MouseDelta.x : ImGui::GetIO().MouseDelta.y) : 0.0f;
}

class Gui {
 public:
  Gui(GLFWwindow* window, Viewer& viewer) : window_(window), viewer_(viewer) {}

  void frame(std::vector<Command>& out);
  // The panel's rectangle in framebuffer pixels, from the top left (for screenshots).
  std::optional<Rect> panelRect(Panel p) const;

 private:
  void menuBar(std::vector<Command>& out);
  void slicePanel(SliceAxis axis, std::vector<Command>& out);
  void view3DPanel(std::vector<Command>& out);
  void lhPanel(std::vector<Command>& out);
  void editorPanel(std::vector<Command>& out);
  void statusBar(std::vector<Command>& out);
  void dialogs(std::vector<Command>& out);

  GLFWwindow* window_;
  Viewer& viewer_;
  Texture frame3D_, slices_[3], lh_, histogram2D_;
  // The layout, as fractions of the window.
  float leftFraction_ = 0.27f, rightFraction_ = 0.30f, lhFraction_ = 0.45f;
  float sliceFraction_[2] = {1.0f / 3, 2.0f / 3};
  Rect panels_[6];
  bool panelSeen_[6] = {};
  FileDialog openDialog_, sessionOpenDialog_, sessionSaveDialog_, tfOpenDialog_, tfSaveDialog_, screenshotDialog_, labelsDialog_;
  int dragButton_ = -1;
  float thinLayerValue_ = 0;  // the "thin layer" field: the clicked voxel's value until the user edits it
  std::optional<std::array<int64_t, 3>> thinLayerVoxel_;  // the voxel the field was filled from
};

const char* sliceName(SliceAxis a) {
  switch (a) {
    case SliceAxis::Axial: return "Axial";
    case SliceAxis::Coronal: return "Coronal";
    case SliceAxis::Sagittal: return "Sagittal";
  }
  return "";
}

Panel panelOf(SliceAxis a) {
  switch (a) {
    case SliceAxis::Axial: return Panel::Axial;
    case SliceAxis::Coronal: return Panel::Coronal;
    case SliceAxis::Sagittal: return Panel::Sagittal;
  }
  return Panel::Axial;
}

void Gui::frame(std::vector<Command>& out) {
  const ImGuiIO& io = ImGui::GetIO();
  menuBar(out);
  const float menuHeight = ImGui::GetFrameHeight(), statusHeight = ImGui::GetFrameHeight() + 8;
  ImGui::SetNextWindowPos({0, menuHeight});
  ImGui::SetNextWindowSize({io.DisplaySize.x, io.DisplaySize.y - menuHeight - statusHeight});
  ImGui::PushStyleVar(ImGuiStyleVar_WindowPadding, {4, 4});
  ImGui::PushStyleVar(ImGuiStyleVar_ItemSpacing, {0, 0});
  ImGui::Begin("##main", nullptr,
               ImGuiWindowFlags_NoDecoration | ImGuiWindowFlags_NoMove | ImGuiWindowFlags_NoBringToFrontOnFocus |
                   ImGuiWindowFlags_NoSavedSettings | ImGuiWindowFlags_NoScrollbar);
  const ImVec2 avail = ImGui::GetContentRegionAvail();
  const float bar = 6;
  const float leftW = std::max(120.0f, avail.x * leftFraction_), rightW = std::max(200.0f, avail.x * rightFraction_);
  const float centreW = std::max(120.0f, avail.x - leftW - rightW - 2 * bar);
  // Left: the three slice views.
  ImGui::BeginGroup();
  const float h = avail.y;
  const float h0 = std::max(60.0f, h * sliceFraction_[0] - bar / 2), h1 = std::max(60.0f, h * (sliceFraction_[1] - sliceFraction_[0]) - bar);
  const float h2 = std::max(60.0f, h - h0 - h1 - 2 * bar);
  const SliceAxis order[3] = {SliceAxis::Axial, SliceAxis::Coronal, SliceAxis::Sagittal};
  const float heights[3] = {h0, h1, h2};
  for (int i = 0; i < 3; ++i) {
    ImGui::PushStyleVar(ImGuiStyleVar_ItemSpacing, {4, 3});
    ImGui::BeginChild(sliceName(order[i]), {leftW, heights[i]}, true, ImGuiWindowFlags_NoScrollbar | ImGuiWindowFlags_NoScrollWithMouse);
    slicePanel(order[i], out);
    ImGui::EndChild();
    ImGui::PopStyleVar();
    if (i < 2) {
      const float d = splitter(i == 0 ? "##split_s0" : "##split_s1", false, leftW, bar);
      sliceFraction_[i] = std::clamp(sliceFraction_[i] + d / h, i == 0 ? 0.1f : sliceFraction_[0] + 0.1f, i == 0 ? sliceFraction_[1] - 0.1f : 0.9f);
    }
  }
  ImGui::EndGroup();
  ImGui::SameLine();
  leftFraction_ = std::clamp(leftFraction_ + splitter("##split_l", true, avail.y, bar) / avail.x, 0.1f, 0.5f);
  ImGui::SameLine();
  ImGui::PushStyleVar(ImGuiStyleVar_ItemSpacing, {4, 3});
  ImGui::BeginChild("3D view", {centreW, avail.y}, true, ImGuiWindowFlags_NoScrollbar | ImGuiWindowFlags_NoScrollWithMouse);
  view3DPanel(out);
  ImGui::EndChild();
  ImGui::PopStyleVar();
  ImGui::SameLine();
  rightFraction_ = std::clamp(rightFraction_ - splitter("##split_r", true, avail.y, bar) / avail.x, 0.15f, 0.5f);
  ImGui::SameLine();
  ImGui::BeginGroup();
  const float lhH = std::max(120.0f, avail.y * lhFraction_);
  ImGui::PushStyleVar(ImGuiStyleVar_ItemSpacing, {4, 3});
  ImGui::BeginChild("LH histogram", {rightW, lhH}, true, ImGuiWindowFlags_NoScrollbar | ImGuiWindowFlags_NoScrollWithMouse);
  lhPanel(out);
  ImGui::EndChild();
  ImGui::PopStyleVar();
  lhFraction_ = std::clamp(lhFraction_ + splitter("##split_lh", false, rightW, bar) / avail.y, 0.2f, 0.75f);
  ImGui::PushStyleVar(ImGuiStyleVar_ItemSpacing, {6, 4});
  ImGui::BeginChild("Editors", {rightW, std::max(80.0f, avail.y - lhH - bar)}, true);
  editorPanel(out);
  ImGui::EndChild();
  ImGui::PopStyleVar();
  ImGui::EndGroup();
  ImGui::End();
  ImGui::PopStyleVar(2);
  panels_[static_cast<int>(Panel::Window)] = {{0, 0}, io.DisplaySize};
  panelSeen_[static_cast<int>(Panel::Window)] = true;
  statusBar(out);
  dialogs(out);
}

std::optional<Rect> Gui::panelRect(Panel p) const {
  if (!panelSeen_[static_cast<int>(p)]) return std::nullopt;
  const ImVec2 s = ImGui::GetIO().DisplayFramebufferScale;
  const Rect r = panels_[static_cast<int>(p)];
  return Rect{{r.min.x * s.x, r.min.y * s.y}, {r.max.x * s.x, r.max.y * s.y}};
}

void Gui::menuBar(std::vector<Command>& out) {
  if (!ImGui::BeginMainMenuBar()) return;
  if (ImGui::BeginMenu("File")) {
    if (ImGui::MenuItem("Open volume...", "Ctrl+O")) openDialog_.open = true, openDialog_.title = "Open a volume";
    ImGui::Separator();
    if (ImGui::MenuItem("Load session...")) sessionOpenDialog_.open = true, sessionOpenDialog_.title = "Load a session";
    if (ImGui::MenuItem("Save session...")) sessionSaveDialog_.open = sessionSaveDialog_.save = true, sessionSaveDialog_.title = "Save the session";
    ImGui::Separator();
    if (ImGui::MenuItem("Load transfer function...")) tfOpenDialog_.open = true, tfOpenDialog_.title = "Load a transfer function";
    if (ImGui::MenuItem("Save transfer function...")) tfSaveDialog_.open = tfSaveDialog_.save = true, tfSaveDialog_.title = "Save the transfer function";
    if (ImGui::MenuItem("Export labels...")) labelsDialog_.open = labelsDialog_.save = true, labelsDialog_.title = "Export the labels (a folder)";
    if (ImGui::MenuItem("Screenshot...")) screenshotDialog_.open = screenshotDialog_.save = true, screenshotDialog_.title = "Save a screenshot (PNG)";
    ImGui::Separator();
    if (ImGui::MenuItem("Quit", "Ctrl+Q")) out.push_back(cmd::Quit{});
    ImGui::EndMenu();
  }
  if (ImGui::BeginMenu("View")) {
    if (ImGui::MenuItem("Reset camera")) out.push_back(cmd::ResetCamera{});
    if (ImGui::MenuItem("Clear selection")) out.push_back(cmd::ClearSelection{});
    ImGui::EndMenu();
  }
  ImGui::EndMainMenuBar();
  const ImGuiIO& io = ImGui::GetIO();
  // The GLFW backend of ImGui 1.86 indexes keys by GLFW's key codes.
  if (io.KeyCtrl && ImGui::IsKeyPressed(GLFW_KEY_O)) openDialog_.open = true, openDialog_.title = "Open a volume";
  if (io.KeyCtrl && ImGui::IsKeyPressed(GLFW_KEY_Q)) out.push_back(cmd::Quit{});
}

void Gui::dialogs(std::vector<Command>& out) {
  fs::path chosen;
  if (fileDialog(openDialog_, chosen)) out.push_back(cmd::Open{chosen.string()});
  if (fileDialog(sessionOpenDialog_, chosen)) out.push_back(cmd::LoadSession{chosen.string()});
  if (fileDialog(sessionSaveDialog_, chosen)) out.push_back(cmd::SaveSession{chosen.string()});
  if (fileDialog(tfOpenDialog_, chosen)) out.push_back(cmd::LoadTf{chosen.string()});
  if (fileDialog(tfSaveDialog_, chosen)) out.push_back(cmd::SaveTf{chosen.string()});
  if (fileDialog(labelsDialog_, chosen)) out.push_back(cmd::ExportLabels{chosen.string()});
  if (fileDialog(screenshotDialog_, chosen)) out.push_back(cmd::Screenshot{Panel::Window, chosen.string()});
}

void Gui::slicePanel(SliceAxis axis, std::vector<Command>& out) {
  const ViewerState& s = viewer_.state();
  const int a = static_cast<int>(axis);
  const Volume* vol = viewer_.volume();
  ImGui::TextUnformatted(sliceName(axis));
  if (!vol) {
    ImGui::TextDisabled("no volume");
    return;
  }
  const Geometry& g = vol->geometry();
  const int64_t n = a == 0 ? g.dims.x : a == 1 ? g.dims.y : g.dims.z;
  ImGui::SameLine(80);
  ImGui::SetNextItemWidth(ImGui::GetContentRegionAvail().x);
  int pos = static_cast<int>(s.slice[a]);
  if (ImGui::SliderInt((std::string("##slice") + sliceName(axis)).c_str(), &pos, 0, static_cast<int>(n - 1)))
    out.push_back(cmd::Slice{axis, pos});
  Texture& tex = slices_[a];
  tex.follow(viewer_.slice(axis), false);
  const ImVec2 p0 = ImGui::GetCursorScreenPos(), size = ImGui::GetContentRegionAvail();
  const SliceExtent e = sliceExtent(g, axis);
  const Rect r = fit({p0, {p0.x + size.x, p0.y + size.y}}, e.widthMm, e.heightMm);
  ImGui::InvisibleButton((std::string("##sliceview") + sliceName(axis)).c_str(), {std::max(1.0f, size.x), std::max(1.0f, size.y)},
                         ImGuiButtonFlags_MouseButtonLeft | ImGuiButtonFlags_MouseButtonRight | ImGuiButtonFlags_MouseButtonMiddle);
  ImDrawList* dl = ImGui::GetWindowDrawList();
  if (!tex.empty()) dl->AddImage(tex.id(), r.min, r.max);
  panels_[static_cast<int>(panelOf(axis))] = r;
  panelSeen_[static_cast<int>(panelOf(axis))] = true;
  // The crosshair: the other two views' slices.
  auto toScreen = [&](double u, double v) {
    return ImVec2{r.min.x + static_cast<float>((u + 0.5) / e.width) * r.width(), r.min.y + static_cast<float>((v + 0.5) / e.height) * r.height()};
  };
  {
    int64_t u = 0, v = 0;
    slicePixel(g, axis, {s.slice[0], s.slice[1], s.slice[2]}, u, v);
    const ImU32 col = IM_COL32(255, 220, 60, 110);
    const ImVec2 c = toScreen(double(u), double(v));
    dl->AddLine({c.x, r.min.y}, {c.x, r.max.y}, col);
    dl->AddLine({r.min.x, c.y}, {r.max.x, c.y}, col);
  }
  // Clicked voxels on this slice.
  for (const ClickedVoxel& cv : s.selection) {
    int64_t u = 0, v = 0;
    slicePixel(g, axis, {cv.x, cv.y, cv.z}, u, v);
    const int64_t depth = a == 0 ? cv.x : a == 1 ? cv.y : cv.z;
    if (depth != s.slice[a]) continue;
    const ImVec2 c = toScreen(double(u), double(v));
    dl->AddCircle(c, 6, IM_COL32(255, 255, 255, 230), 12, 2);
  }
  if (!ImGui::IsItemHovered() && !ImGui::IsItemActive()) return;
  const ImGuiIO& io = ImGui::GetIO();
  const ImVec2 m = io.MousePos;
  if (m.x < r.min.x || m.y < r.min.y || m.x >= r.max.x || m.y >= r.max.y) return;
  const int64_t u = std::clamp<int64_t>(static_cast<int64_t>((m.x - r.min.x) / r.width() * e.width), 0, e.width - 1);
  const int64_t v = std::clamp<int64_t>(static_cast<int64_t>((m.y - r.min.y) / r.height() * e.height), 0, e.height - 1);
  const VoxelIndex p = sliceVoxel(g, axis, s.slice[a], u, v);
  const VoxelInfo info = viewer_.voxelInfo(p.x, p.y, p.z);
  ImGui::BeginTooltip();
  ImGui::Text("voxel (%lld, %lld, %lld)  value %.5g", static_cast<long long>(p.x), static_cast<long long>(p.y),
              static_cast<long long>(p.z), info.value);
  if (info.hasLh) ImGui::Text("L %.5g  H %.5g", info.low, info.high);
  if (info.cluster >= 0) ImGui::Text("cluster %d: %s%s", info.cluster, info.clusterName.c_str(), info.label ? fmt::format(" (object {})", info.label).c_str() : "");
  ImGui::TextDisabled("click: select this boundary, shift: add; ctrl-click: move the crosshair; wheel: slice; right-drag: window");
  ImGui::EndTooltip();
  if (ImGui::IsItemClicked(ImGuiMouseButton_Left)) {
    if (io.KeyCtrl) {
      out.push_back(cmd::Slice{SliceAxis::Sagittal, p.x});
      out.push_back(cmd::Slice{SliceAxis::Coronal, p.y});
      out.push_back(cmd::Slice{SliceAxis::Axial, p.z});
    } else {
      out.push_back(cmd::Click{p.x, p.y, p.z, io.KeyShift});
    }
  }
  if (ImGui::IsItemClicked(ImGuiMouseButton_Middle)) {
    out.push_back(cmd::Slice{SliceAxis::Sagittal, p.x});
    out.push_back(cmd::Slice{SliceAxis::Coronal, p.y});
    out.push_back(cmd::Slice{SliceAxis::Axial, p.z});
  }
  if (io.MouseWheel != 0) {
    const int64_t step = (io.KeyShift ? 10 : 1) * (io.MouseWheel > 0 ? 1 : -1);
    out.push_back(cmd::Slice{axis, std::clamp<int64_t>(s.slice[a] + step, 0, n - 1)});
  }
  if (ImGui::IsMouseDragging(ImGuiMouseButton_Right) && (io.MouseDelta.x != 0 || io.MouseDelta.y != 0)) {
    const double range = std::max(1e-9, vol->range().width());
    const double w = std::clamp(s.windowWidth * std::exp(io.MouseDelta.x * 0.01), range * 1e-4, range * 4);
    out.push_back(cmd::Window{w, s.windowLevel - io.MouseDelta.y * range / 400});
  }
}

void Gui::view3DPanel(std::vector<Command>& out) {
  const ViewerState& s = viewer_.state();
  ImGui::TextUnformatted("3D");
  ImGui::SameLine(40);
  ImGui::TextDisabled("drag: orbit   right-drag / shift-drag: pan   wheel: zoom");
  if (!s.error.empty()) {
    ImGui::PushStyleColor(ImGuiCol_Text, IM_COL32(255, 110, 100, 255));
    ImGui::TextWrapped("%s", s.error.c_str());
    ImGui::PopStyleColor();
  }
  if (!s.message.empty()) ImGui::TextWrapped("%s", s.message.c_str());
  const ImVec2 p0 = ImGui::GetCursorScreenPos(), size = ImGui::GetContentRegionAvail();
  const int w = std::max(16, static_cast<int>(size.x)), h = std::max(16, static_cast<int>(size.y));
  const ImVec2 scale = ImGui::GetIO().DisplayFramebufferScale;
  viewer_.setViewSize(static_cast<int>(w * scale.x), static_cast<int>(h * scale.y));
  ImGui::InvisibleButton("##view3d", {static_cast<float>(w), static_cast<float>(h)},
                         ImGuiButtonFlags_MouseButtonLeft | ImGuiButtonFlags_MouseButtonRight);
  const Rect r{p0, {p0.x + w, p0.y + h}};
  frame3D_.follow(viewer_.frame3D(), true);
  ImDrawList* dl = ImGui::GetWindowDrawList();
  dl->AddRectFilled(r.min, r.max, IM_COL32(18, 18, 20, 255));
  if (!frame3D_.empty()) dl->AddImage(frame3D_.id(), r.min, r.max);
  if (!viewer_.frame3DFull() && !frame3D_.empty()) dl->AddText({r.min.x + 6, r.max.y - 20}, IM_COL32(200, 200, 200, 160), "refining ...");
  panels_[static_cast<int>(Panel::View3D)] = r;
  panelSeen_[static_cast<int>(Panel::View3D)] = true;
  // The crosshair of the slice views: the voxel where the three slices meet, projected.
  if (const Volume* vol = viewer_.volume()) {
    try {
      const CameraFrame cam = resolveCamera(s.camera, vol->geometry(), w, h);
      const Vec3d p = vol->geometry().indexToWorld(Vec3d{double(s.slice[0]), double(s.slice[1]), double(s.slice[2])});
      const Vec3d d = p - Vec3d{cam.eye.x, cam.eye.y, cam.eye.z};
      const Vec3d fw{cam.forward.x, cam.forward.y, cam.forward.z}, rt{cam.right.x, cam.right.y, cam.right.z},
          up{cam.up.x, cam.up.y, cam.up.z};
      double sx = 0, sy = 0;
      bool visible = true;
      if (cam.orthographic) {
        sx = dot(d, rt) / cam.halfWidth, sy = dot(d, up) / cam.halfHeight;
      } else {
        const double z = dot(d, fw);
        visible = z > 1e-6;
        if (visible) sx = dot(d, rt) / (z * cam.tanHalfX), sy = dot(d, up) / (z * cam.tanHalfY);
      }
      if (visible && std::abs(sx) <= 1 && std::abs(sy) <= 1) {
        const ImVec2 c{r.min.x + static_cast<float>((sx + 1) / 2) * w, r.min.y + static_cast<float>((1 - sy) / 2) * h};
        const ImU32 col = IM_COL32(255, 220, 60, 170);
        dl->AddLine({c.x - 9, c.y}, {c.x - 3, c.y}, col, 1.5f);
        dl->AddLine({c.x + 3, c.y}, {c.x + 9, c.y}, col, 1.5f);
        dl->AddLine({c.x, c.y - 9}, {c.x, c.y - 3}, col, 1.5f);
        dl->AddLine({c.x, c.y + 3}, {c.x, c.y + 9}, col, 1.5f);
      }
    } catch (const std::exception&) {
      // A camera the library refuses draws no crosshair; the view shows the error.
    }
  }
  const ImGuiIO& io = ImGui::GetIO();
  if (ImGui::IsItemActive() && (io.MouseDelta.x != 0 || io.MouseDelta.y != 0)) {
    const bool pan = ImGui::IsMouseDown(ImGuiMouseButton_Right) || io.KeyShift;
    if (pan) out.push_back(cmd::Pan{io.MouseDelta.x / h, io.MouseDelta.y / h});
    else out.push_back(cmd::Rotate{-io.MouseDelta.x * 0.4, io.MouseDelta.y * 0.4});
  }
  if (ImGui::IsItemHovered() && io.MouseWheel != 0) out.push_back(cmd::Zoom{std::pow(1.1, io.MouseWheel)});
}

void Gui::lhPanel(std::vector<Command>& out) {
  const ViewerState& s = viewer_.state();
  ImGui::TextUnformatted(s.lhMirrored ? "LH histogram (mirrored)" : "LH histogram");
  ImGui::SameLine();
  bool mirrored = s.lhMirrored;
  if (ImGui::Checkbox("mirrored##lhview", &mirrored)) out.push_back(cmd::LhView{mirrored});
  const LhHistogram* hist = viewer_.shownHistogram();
  lh_.follow(viewer_.lhHistogram(), false);
  const ImVec2 p0 = ImGui::GetCursorScreenPos(), size = ImGui::GetContentRegionAvail();
  const float axis = 34;  // room for the axis labels
  const Rect area{{p0.x + axis, p0.y}, {p0.x + size.x, p0.y + size.y - 16}};
  const Rect r = fit(area, 1, 1);
  ImGui::InvisibleButton("##lhview", {std::max(1.0f, size.x), std::max(1.0f, size.y)});
  ImDrawList* dl = ImGui::GetWindowDrawList();
  dl->AddRectFilled(r.min, r.max, IM_COL32(0, 0, 0, 255));
  if (!hist || lh_.empty()) {
    dl->AddText({r.min.x + 8, r.min.y + 8}, IM_COL32(160, 160, 160, 255), s.analysis == JobState::Running ? "analysing ..." : "no analysis");
    panels_[static_cast<int>(Panel::Lh)] = r;
    panelSeen_[static_cast<int>(Panel::Lh)] = true;
    return;
  }
  dl->AddImage(lh_.id(), r.min, r.max);
  dl->AddRect(r.min, r.max, IM_COL32(110, 110, 120, 255));
  const ValueRange e = hist->extent();
  const ImU32 fg = IM_COL32(200, 200, 200, 255);
  dl->AddText({r.min.x, r.max.y + 2}, fg, fmt::format("{:.4g}", e.min).c_str());
  const std::string maxText = fmt::format("{:.4g}", e.max);
  dl->AddText({r.max.x - ImGui::CalcTextSize(maxText.c_str()).x, r.max.y + 2}, fg, maxText.c_str());
  dl->AddText({(r.min.x + r.max.x) / 2 - 12, r.max.y + 2}, fg, "F_L");
  dl->AddText({r.min.x - axis, r.min.y}, fg, maxText.c_str());
  dl->AddText({r.min.x - axis, (r.min.y + r.max.y) / 2}, fg, "F_H");
  panels_[static_cast<int>(Panel::Lh)] = r;
  panelSeen_[static_cast<int>(Panel::Lh)] = true;
  const ImVec2 m = ImGui::GetIO().MousePos;
  if (!ImGui::IsItemHovered() || m.x < r.min.x || m.y < r.min.y || m.x >= r.max.x || m.y >= r.max.y) return;
  const int n = hist->bins;
  const int l = std::clamp(static_cast<int>((m.x - r.min.x) / r.width() * n), 0, n - 1);
  const int hb = std::clamp(n - 1 - static_cast<int>((m.y - r.min.y) / r.height() * n), 0, n - 1);
  const int cl = viewer_.clusterOfHistogramBin(l, hb);
  ImGui::BeginTooltip();
  ImGui::Text("L %.5g  H %.5g  count %u", hist->center(l), hist->center(hb), hist->at(l, hb));
  if (cl >= 0 && viewer_.classification())
    ImGui::Text("cluster %d: %s", cl, viewer_.classification()->clusters[static_cast<std::size_t>(cl)].name.c_str());
  ImGui::EndTooltip();
}

void Gui::editorPanel(std::vector<Command>& out) {
  const ViewerState& s = viewer_.state();
  if (!ImGui::BeginTabBar("##editors")) return;
  if (ImGui::BeginTabItem("Classify")) {
    float bw = static_cast<float>(s.classification.meanShift.bandwidth);
    ImGui::SetNextItemWidth(-90);
    if (ImGui::SliderFloat("bandwidth", &bw, 0.02f, 0.5f, "%.3f")) out.push_back(cmd::Bandwidth{bw});
    int kernel = s.classification.meanShift.kernel == MeanShiftKernel::Normal ? 1 : 0;
    ImGui::SetNextItemWidth(-90);
    if (ImGui::Combo("kernel", &kernel, "epanechnikov\0normal\0"))
      out.push_back(cmd::Kernel{kernel ? MeanShiftKernel::Normal : MeanShiftKernel::Epanechnikov});
    bool mirrored = s.classification.mirrored, split = s.classification.splitConnected;
    if (ImGui::Checkbox("mirrored LH", &mirrored)) out.push_back(cmd::Mirrored{mirrored});
    ImGui::SameLine();
    if (ImGui::Checkbox("split connected objects", &split)) out.push_back(cmd::Split{split});
    bool holders = s.classification.holdersApart;
    if (ImGui::Checkbox("holders apart (faint)", &holders)) out.push_back(cmd::HoldersApart{holders});
    if (!s.selection.empty()) {
      ImGui::SameLine();
      if (ImGui::SmallButton("clear selection")) out.push_back(cmd::ClearSelection{});
      // A layer thinner than the blur on the clicked boundary (cmd::ThinLayer): its value, the
      // material between the boundary's ends where there is one (ViewerState::thinLayerSuggestion),
      // else the clicked voxel's own, until edited; the boundary's sides are the voxel's L and H.
      const ClickedVoxel& v = s.selection.back();
      const std::array<int64_t, 3> at{v.x, v.y, v.z};
      if (thinLayerVoxel_ != at) {
        thinLayerVoxel_ = at;
        thinLayerValue_ = static_cast<float>(s.thinLayerSuggestion.value_or(viewer_.voxelInfo(v.x, v.y, v.z).value));
      }
      ImGui::SetNextItemWidth(120);
      ImGui::InputFloat("##thinlayer", &thinLayerValue_, 0, 0, "%.5g");
      ImGui::SameLine();
      if (ImGui::Button("thin layer at this value"))
        out.push_back(cmd::ThinLayer{static_cast<double>(thinLayerValue_), at});
      if (ImGui::IsItemHovered())
        ImGui::SetTooltip("A layer of this value hides in the clicked boundary (a skin one or two voxels thick over bone):\n"
                          "its voxels get the layer's value as their H or L, and the boundary becomes two (analyses again)");
    }
    if (!s.analysisOptions.lh.thinLayers.empty()) {
      ImGui::Text("thin layers: %zu", s.analysisOptions.lh.thinLayers.size());
      ImGui::SameLine();
      if (ImGui::SmallButton("clear thin layers")) out.push_back(cmd::ClearThinLayers{});
    }
    ImGui::Separator();
    if (const LhTransferFunction* tf = viewer_.lhTransferFunction()) {
      if (s.tfMode != TfMode::Lh && ImGui::Button("use the LH function")) out.push_back(cmd::SetTfMode{TfMode::Lh});
      lhClusterList(*tf, viewer_.selectedClusters(), out);
    } else {
      ImGui::TextDisabled(s.analysis == JobState::Running ? "the clusters come when the analysis is done" : "no clusters");
    }
    ImGui::EndTabItem();
  }
  if (ImGui::BeginTabItem("1D")) {
    if (s.tfMode != TfMode::Intensity1D && ImGui::Button("use the 1D function")) out.push_back(cmd::SetTfMode{TfMode::Intensity1D});
    if (const Volume* v = viewer_.volume()) tf1DEditor(s.tf1D, viewer_.intensityHistogram(), v->range(), out);
    ImGui::EndTabItem();
  }
  if (ImGui::BeginTabItem("2D")) {
    if (s.tfMode != TfMode::Intensity2D && ImGui::Button("use the 2D function")) out.push_back(cmd::SetTfMode{TfMode::Intensity2D});
    histogram2D_.follow(viewer_.histogram2D(), false);
    if (const Volume* v = viewer_.volume(); v && !histogram2D_.empty())
      tf2DEditor(s.tf2D, histogram2D_.id(), v->range(), viewer_.gradientMax(), out);
    else
      ImGui::TextDisabled("the intensity x gradient-magnitude histogram comes with the analysis");
    ImGui::EndTabItem();
  }
  if (ImGui::BeginTabItem("View")) {
    int mode = s.mode == CompositingMode::MaximumIntensity ? 1 : 0;
    if (ImGui::RadioButton("DVR", &mode, 0)) out.push_back(cmd::Mode{CompositingMode::FrontToBack});
    ImGui::SameLine();
    if (ImGui::RadioButton("MIP", &mode, 1)) out.push_back(cmd::Mode{CompositingMode::MaximumIntensity});
    bool shading = s.shading;
    if (ImGui::Checkbox("shading", &shading)) out.push_back(cmd::Shading{shading});
    float step = static_cast<float>(s.step);
    ImGui::SetNextItemWidth(-120);
    if (ImGui::SliderFloat("sample step", &step, 0.1f, 2.0f, "%.2f voxels")) out.push_back(cmd::Step{step});
    ImGui::Separator();
    float ww = static_cast<float>(s.windowWidth), wl = static_cast<float>(s.windowLevel);
    if (const Volume* v = viewer_.volume()) {
      const float lo = static_cast<float>(v->range().min), hi = static_cast<float>(v->range().max);
      ImGui::SetNextItemWidth(-120);
      const bool a = ImGui::SliderFloat("window", &ww, std::max(1e-6f, (hi - lo) / 1000), std::max(1e-5f, 2 * (hi - lo)));
      ImGui::SetNextItemWidth(-120);
      const bool b = ImGui::SliderFloat("level", &wl, lo, hi);
      if (a || b) out.push_back(cmd::Window{ww, wl});
    }
    float overlay = s.overlayOpacity;
    ImGui::SetNextItemWidth(-120);
    if (ImGui::SliderFloat("label overlay", &overlay, 0, 1)) out.push_back(cmd::Overlay{overlay});
    ImGui::EndTabItem();
  }
  ImGui::EndTabBar();
}

void Gui::statusBar(std::vector<Command>& out) {
  const ImGuiIO& io = ImGui::GetIO();
  const float hgt = ImGui::GetFrameHeight() + 8;
  ImGui::SetNextWindowPos({0, io.DisplaySize.y - hgt});
  ImGui::SetNextWindowSize({io.DisplaySize.x, hgt});
  ImGui::Begin("##status", nullptr, ImGuiWindowFlags_NoDecoration | ImGuiWindowFlags_NoMove | ImGuiWindowFlags_NoSavedSettings);
  const ViewerState& s = viewer_.state();
  if (s.analysis == JobState::Running) {
    const JobProgress& p = s.progress;
    const float f = p.total ? static_cast<float>(double(p.done) / double(p.total)) : 0.0f;
    ImGui::ProgressBar(f, {220, 0}, fmt::format("{} {:.0f}%", p.stage.empty() ? "starting" : p.stage, f * 100).c_str());
    ImGui::SameLine();
    if (ImGui::SmallButton("cancel")) out.push_back(cmd::Cancel{});
    ImGui::SameLine();
  }
  ImGui::TextUnformatted(s.status.c_str());
  if (!s.error.empty()) {
    ImGui::SameLine();
    ImGui::TextColored({1.0f, 0.45f, 0.4f, 1.0f}, "  %s", s.error.c_str());
  }
  const std::string renderer = viewer_.rendererDescription();
  if (!renderer.empty()) {
    ImGui::SameLine();
    ImGui::TextDisabled("  3D: %s", renderer.c_str());
  }
  ImGui::End();
}

void writeScreenshot(const Rect& r, int framebufferHeight, const fs::path& path) {
  const int x = static_cast<int>(std::floor(r.min.x)), y = static_cast<int>(std::floor(r.min.y));
  const int w = std::max(1, static_cast<int>(std::ceil(r.max.x)) - x), h = std::max(1, static_cast<int>(std::ceil(r.max.y)) - y);
  std::vector<uint8_t> rows(static_cast<std::size_t>(w) * h * 4);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadBuffer(GL_BACK);
  glReadPixels(x, framebufferHeight - y - h, w, h, GL_RGBA, GL_UNSIGNED_BYTE, rows.data());
  Image8 img(w, h, 4);
  for (int j = 0; j < h; ++j)  // GL's rows run bottom to top
    std::copy_n(rows.data() + static_cast<std::size_t>(h - 1 - j) * w * 4, static_cast<std::size_t>(w) * 4, img.at(0, j));
  for (std::size_t i = 3; i < img.pixels.size(); i += 4) img.pixels[i] = 255;
  writePng(path, img);
}

void dropCallback(GLFWwindow* window, int count, const char** paths) {
  auto* pending = static_cast<std::vector<Command>*>(glfwGetWindowUserPointer(window));
  if (pending && count > 0) pending->push_back(cmd::Open{paths[0]});
}

// Input since the last drawn frame (GLFW's callbacks, chained before ImGui's).
bool gInput = true;
void onCursor(GLFWwindow*, double, double) { gInput = true; }
void onButton(GLFWwindow*, int, int, int) { gInput = true; }
void onScroll(GLFWwindow*, double, double) { gInput = true; }
void onKey(GLFWwindow*, int, int, int, int) { gInput = true; }
void onChar(GLFWwindow*, unsigned) { gInput = true; }
void onSize(GLFWwindow*, int, int) { gInput = true; }
void onFocus(GLFWwindow*, int) { gInput = true; }

void glfwError(int code, const char* text) { std::fprintf(stderr, "lhvis view: GLFW error %d: %s\n", code, text); }

}  // namespace

#if LHVIS_HAVE_GL
// The OpenGL ray caster for the 3D view, on the render worker's thread: a headless EGL context
// of its own there (the window's context belongs to the frame loop's thread), frames read back
// into the images the 3D panel shows as it shows the CPU's.
class GlBackend final : public FrameBackend {
 public:
  explicit GlBackend(std::unique_ptr<GlContext> c) : context_(std::move(c)), renderer_(context_->info()) {}
  RenderResult render(const FrameInputs& in, const OrbitCamera& camera, const RenderOptions& options) override {
    RenderResult r = renderer_.render(in, camera, options);
    if (!renderer_.note().empty() && renderer_.note() != reported_) {
      reported_ = renderer_.note();
      std::fprintf(stderr, "lhvis view: %s\n", reported_.c_str());
    }
    return r;
  }
  std::string description() const override {
    const GlInfo& i = context_->info();
    return renderer_.level() > 0 ? fmt::format("GPU: {} (level {})", i.renderer, renderer_.level()) : "GPU: " + i.renderer;
  }

 private:
  std::unique_ptr<GlContext> context_;  // declared first: destroyed last, after the renderer's GL objects
  GlFrameRenderer renderer_;
  std::string reported_;
};
#endif

// --renderer: cpu (no backend), gpu (any OpenGL 4.5, llvmpipe included), auto (a hardware GPU).
FrameBackendFactory backendFor(const std::string& renderer) {
#if LHVIS_HAVE_GL
  if (renderer == "cpu") return {};
  const GlContext::Prefer prefer = renderer == "gpu" ? GlContext::Prefer::Any : GlContext::Prefer::Hardware;
  return [prefer]() -> std::unique_ptr<FrameBackend> {
    return std::make_unique<GlBackend>(GlContext::createHeadless(prefer));
  };
#else
  (void)renderer;
  return {};
#endif
}

int runViewer(const ViewArguments& args) {
  std::optional<ScriptPlayer> player;
  try {
    if (!args.script.empty()) player.emplace(args.script);
  } catch (const InputError& e) {
    std::fprintf(stderr, "lhvis: %s\n", e.what());
    return 2;
  }
  glfwSetErrorCallback(glfwError);
  if (!glfwInit()) {
    std::fprintf(stderr, "lhvis view: cannot open a window (no display? run it under a desktop, or xvfb-run for scripts)\n");
    return 1;
  }
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 4);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 5);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  GLFWwindow* window = glfwCreateWindow(args.width, args.height, "lhvis", nullptr, nullptr);
  if (!window) {
    glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 3);
    glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 3);
    window = glfwCreateWindow(args.width, args.height, "lhvis", nullptr, nullptr);
  }
  if (!window) {
    std::fprintf(stderr, "lhvis view: cannot create an OpenGL 3.3 window\n");
    glfwTerminate();
    return 1;
  }
  glfwMakeContextCurrent(window);
  glfwSwapInterval(0);  // no waiting for a vertical blank: the frame loop paces itself (Xvfb has none)
  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  ImGuiIO& io = ImGui::GetIO();
  io.IniFilename = nullptr;  // the layout is the program's, the same on every start (scripts rely on it)
  ImGui::StyleColorsDark();
  glfwSetCursorPosCallback(window, onCursor);
  glfwSetMouseButtonCallback(window, onButton);
  glfwSetScrollCallback(window, onScroll);
  glfwSetKeyCallback(window, onKey);
  glfwSetCharCallback(window, onChar);
  glfwSetFramebufferSizeCallback(window, onSize);
  glfwSetWindowFocusCallback(window, onFocus);
  ImGui_ImplGlfw_InitForOpenGL(window, true);  // installs its callbacks and calls the ones above
  ImGui_ImplOpenGL3_Init("#version 330");

  int status = 0;
  {
    Viewer viewer(args.store, backendFor(args.renderer));
    Gui gui(window, viewer);
    std::vector<Command> dropped;
    glfwSetWindowUserPointer(window, &dropped);
    glfwSetDropCallback(window, dropCallback);
    auto applyAll = [&](std::vector<Command>& cmds) {
      for (const Command& c : cmds) {
        try {
          viewer.apply(c);
        } catch (const std::exception& e) {
          // A bad file or value shows in the window; the viewer keeps what it had.
          viewer.reportError(e.what());
        }
      }
      cmds.clear();
    };
    if (!args.volume.empty()) {
      std::vector<Command> first{cmd::Open{args.volume}};
      applyAll(first);
    }
    std::optional<std::pair<Panel, fs::path>> capture;
    int lastW = args.width, lastH = args.height;
    uint64_t drawnVersion = ~uint64_t{0};
    int settleFrames = 3;
    bool finished = false;
    // LHVIS_VIEW_PROFILE=1 prints every frame that takes longer than 40 ms, by phase.
    const bool profile = std::getenv("LHVIS_VIEW_PROFILE") != nullptr;
    using Clock = std::chrono::steady_clock;
    while (!glfwWindowShouldClose(window) && !viewer.state().quit && !finished) {
      const auto t0 = Clock::now();
      // Idle frames wait for input (a frame at least every 50 ms keeps progress moving); busy ones
      // run as fast as they draw. (Waiting up to 1/30 s between busy frames too gave the CPU ray
      // caster a little more of a 2-core machine, but doubled the longest gap between frames.)
      if (viewer.busy() || player) glfwPollEvents();
      else glfwWaitEventsTimeout(0.05);
      const auto t1 = Clock::now();
      viewer.update();
      const auto t2 = Clock::now();
      applyAll(dropped);
      if (player) {
        try {
          const auto st = player->step(viewer, [&](Panel p, const fs::path& f) { capture = {p, f}; });
          if (st == ScriptPlayer::Step::Finished && !capture) finished = true;
        } catch (const InputError& e) {
          std::fprintf(stderr, "lhvis: %s\n", e.what());
          status = 2;
          break;
        }
      }
      const ViewerState& s = viewer.state();
      if (s.windowWidthPx != lastW || s.windowHeightPx != lastH) {
        glfwSetWindowSize(window, s.windowWidthPx, s.windowHeightPx);
        lastW = s.windowWidthPx, lastH = s.windowHeightPx;
      }
      const auto t3 = Clock::now();
      // A frame is drawn when something it shows changed, on input, or for a screenshot; the
      // software OpenGL of a machine without a GPU spends tens of milliseconds on one, which the
      // background work needs more when nothing on screen changes. ImGui settles its layout in
      // the first frames after input, hence a few more.
      if (gInput) settleFrames = 3;
      if (viewer.drawVersion() == drawnVersion && settleFrames == 0 && !capture) {
        glfwWaitEventsTimeout(0.004);
        continue;
      }
      gInput = false;
      if (settleFrames > 0) --settleFrames;
      drawnVersion = viewer.drawVersion();
      ImGui_ImplOpenGL3_NewFrame();
      ImGui_ImplGlfw_NewFrame();
      ImGui::NewFrame();
      std::vector<Command> cmds;
      gui.frame(cmds);
      ImGui::Render();
      const auto t4 = Clock::now();
      int fbW = 0, fbH = 0;
      glfwGetFramebufferSize(window, &fbW, &fbH);
      glViewport(0, 0, fbW, fbH);
      glClearColor(0.1f, 0.1f, 0.11f, 1);
      glClear(GL_COLOR_BUFFER_BIT);
      ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());
      if (capture) {
        try {
          const auto r = gui.panelRect(capture->first);
          if (!r) throw InputError(std::string(toString(capture->first)), "this panel is not on screen");
          writeScreenshot(*r, fbH, capture->second);
        } catch (const std::exception& e) {
          std::fprintf(stderr, "lhvis: screenshot %s: %s\n", capture->second.c_str(), e.what());
          if (player) {
            status = 2;
            break;
          }
        }
        capture.reset();
        if (player) player->screenshotTaken();
      }
      const auto t5 = Clock::now();
      glfwSwapBuffers(window);
      const auto t6 = Clock::now();
      applyAll(cmds);
      const auto t7 = Clock::now();
      auto ms = [](Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
      if (profile && ms(t0, t7) > 40)
        std::fprintf(stderr, "frame %.1f ms: events %.1f, update %.1f, script %.1f, panels %.1f, draw %.1f, swap %.1f, commands %.1f\n",
                     ms(t0, t7), ms(t0, t1), ms(t1, t2), ms(t2, t3), ms(t3, t4), ms(t4, t5), ms(t5, t6), ms(t6, t7));
    }
  }
  ImGui_ImplOpenGL3_Shutdown();
  ImGui_ImplGlfw_Shutdown();
  ImGui::DestroyContext();
  glfwDestroyWindow(window);
  glfwTerminate();
  return status;
}

}  // namespace lhvis::app::gui
