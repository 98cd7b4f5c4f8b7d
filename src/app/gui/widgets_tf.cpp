// The transfer-function editors of gui/widgets.hpp: the 1D editor, the 2D polygon editor and the LH
// cluster list. They draw with ImGui's draw list over one InvisibleButton each (which gives them a
// stable id, hover and press state) and append commands; the geometry lives in app/widget_logic.
#include <algorithm>
#include <cfloat>
#include <cmath>
#include <string>

#include <imgui.h>

#include "app/gui/widgets.hpp"

namespace lhvis::app::gui {
namespace {

// Handle half sides in pixels: drawn and hit. The hit area is larger than the square so that a
// point is easy to catch without looking at it closely.
constexpr float kHandle = 4.0f;
constexpr float kHandleSelected = 5.0f;
constexpr float kHitRadius = 7.0f;
// The colour strip under the 1D plot and the gap between the plot and its labels.
constexpr float kStripHeight = 8.0f;
constexpr float kGap = 3.0f;

// Which editor the Delete key belongs to: the one the user last pressed in this window.
constexpr int kEditor1D = 1, kEditor2D = 2;
ImGuiID lastEditorKey() { return ImGui::GetID("##lhvis.lastEditor"); }

ImU32 toU32(const Color4& c, float alpha) { return ImGui::ColorConvertFloat4ToU32(ImVec4(c.r, c.g, c.b, alpha)); }
ImVec2 toVec(Pixel p) { return {p.x, p.y}; }
Pixel toPixel(ImVec2 v) { return {v.x, v.y}; }

// The plot's colours, fixed rather than taken from the style, so that the data reads the same in
// any theme: a dark field, grey histogram bars, faint grid lines.
constexpr ImU32 kPlotBackground = IM_COL32(24, 24, 28, 255);
constexpr ImU32 kPlotBorder = IM_COL32(90, 90, 100, 255);
constexpr ImU32 kGrid = IM_COL32(255, 255, 255, 28);
constexpr ImU32 kHistogramBar = IM_COL32(135, 135, 135, 90);
constexpr ImU32 kCurve = IM_COL32(235, 235, 235, 255);
// Light borders: a black (or dark) point on the dark plot still shows.
constexpr ImU32 kHandleBorder = IM_COL32(190, 190, 190, 255);
constexpr ImU32 kHandleSelectedBorder = IM_COL32(255, 255, 255, 255);
constexpr ImU32 kSelectedRow = IM_COL32(70, 110, 175, 120);

// A quad with a colour per corner (ImDrawList has only convex polygons of one colour and
// rectangles with corner colours): here a trapezoid under a curve segment.
void addQuadMultiColor(ImDrawList* dl, ImVec2 a, ImVec2 b, ImVec2 c, ImVec2 d, ImU32 ca, ImU32 cb, ImU32 cc, ImU32 cd) {
  const ImVec2 uv = ImGui::GetFontTexUvWhitePixel();
  dl->PrimReserve(6, 4);
  const auto i = static_cast<ImDrawIdx>(dl->_VtxCurrentIdx);
  dl->PrimWriteIdx(i);
  dl->PrimWriteIdx(static_cast<ImDrawIdx>(i + 1));
  dl->PrimWriteIdx(static_cast<ImDrawIdx>(i + 2));
  dl->PrimWriteIdx(i);
  dl->PrimWriteIdx(static_cast<ImDrawIdx>(i + 2));
  dl->PrimWriteIdx(static_cast<ImDrawIdx>(i + 3));
  dl->PrimWriteVtx(a, uv, ca);
  dl->PrimWriteVtx(b, uv, cb);
  dl->PrimWriteVtx(c, uv, cc);
  dl->PrimWriteVtx(d, uv, cd);
}

// The plot's rectangle inside the widget: a left margin for the y labels, the labels of the x axis
// below, and kHitRadius around it where the mouse still acts on the plot, so that points on its
// edges (opacity 0 or 1, the range's ends: the usual places) can be grabbed from every side.
struct PlotLayout {
  ImVec2 origin;  // the widget's top left
  ImVec2 p0, p1;  // the plot
  ImVec2 q0, q1;  // the area that takes the mouse: the plot and kHitRadius around it
  float fullWidth = 0;
};

PlotLayout layOut(float width, float height, const std::string& yTop, const std::string& yBottom) {
  PlotLayout l;
  l.origin = ImGui::GetCursorScreenPos();
  l.fullWidth = width > 0 ? width : ImGui::GetContentRegionAvail().x;
  const float margin = std::max(ImGui::CalcTextSize(yTop.c_str()).x, ImGui::CalcTextSize(yBottom.c_str()).x) + 6.0f;
  const float pad = kHitRadius;
  l.p0 = ImVec2(l.origin.x + std::max(margin, pad), l.origin.y + pad);
  l.p1 =
      ImVec2(l.origin.x + std::max(l.p0.x - l.origin.x + 40.0f, l.fullWidth - pad), l.p0.y + std::max(40.0f, height));
  l.q0 = ImVec2(l.p0.x - pad, l.p0.y - pad);
  l.q1 = ImVec2(l.p1.x + pad, l.p1.y + pad);
  return l;
}

// The y labels left of the plot (right-aligned, centred on their height) and the x labels under it
// at `labelY`: both ends always, interior ticks where they do not collide with the ends or each
// other.
void drawYLabel(ImDrawList* dl, const PlotLayout& l, float y, const std::string& text, ImU32 color) {
  const ImVec2 size = ImGui::CalcTextSize(text.c_str());
  const float top = std::clamp(y - 0.5f * size.y, l.p0.y, l.p1.y - size.y);
  dl->AddText(ImVec2(l.p0.x - 4.0f - size.x, top), color, text.c_str());
}

void drawXLabels(ImDrawList* dl, const PlotLayout& l, const PlotMapping& map, float labelY) {
  const ImU32 strong = ImGui::GetColorU32(ImGuiCol_Text), faint = ImGui::GetColorU32(ImGuiCol_TextDisabled);
  const std::string lo = formatValue(map.x0), hi = formatValue(map.x1);
  const float loRight = l.p0.x + ImGui::CalcTextSize(lo.c_str()).x;
  const float hiWidth = ImGui::CalcTextSize(hi.c_str()).x;
  const float hiLeft = std::max(loRight + 8.0f, l.p1.x - hiWidth);
  dl->AddText(ImVec2(l.p0.x, labelY), strong, lo.c_str());
  dl->AddText(ImVec2(hiLeft, labelY), strong, hi.c_str());
  const int maxTicks = std::max(1, static_cast<int>((l.p1.x - l.p0.x) / 90.0f));
  float lastRight = loRight;
  for (const double t : niceTicks(map.x0, map.x1, maxTicks)) {
    const std::string s = formatValue(t);
    const float w = ImGui::CalcTextSize(s.c_str()).x, x = map.toPixelX(t) - 0.5f * w;
    if (x < lastRight + 10.0f || x + w > hiLeft - 10.0f) continue;
    dl->AddText(ImVec2(x, labelY), faint, s.c_str());
    lastRight = x + w;
  }
}

// The y axis' name in the plot's top left corner, on a dark plate so that it reads over the data.
void drawCaption(ImDrawList* dl, const PlotLayout& l, const char* name) {
  const ImVec2 s = ImGui::CalcTextSize(name), at(l.p0.x + 5, l.p0.y + 3);
  dl->AddRectFilled(ImVec2(at.x - 3, at.y - 1), ImVec2(at.x + s.x + 3, at.y + s.y + 1), IM_COL32(0, 0, 0, 150));
  dl->AddText(at, ImGui::GetColorU32(ImGuiCol_Text), name);
}

void drawVerticalGrid(ImDrawList* dl, const PlotLayout& l, const PlotMapping& map) {
  const int maxTicks = std::max(1, static_cast<int>((l.p1.x - l.p0.x) / 90.0f));
  for (const double t : niceTicks(map.x0, map.x1, maxTicks)) {
    const float x = std::round(map.toPixelX(t)) + 0.5f;
    dl->AddLine(ImVec2(x, l.p0.y), ImVec2(x, l.p1.y), kGrid);
  }
}

void drawHandle(ImDrawList* dl, Pixel p, const Color4& c, bool selected, bool hovered) {
  const float h = selected ? kHandleSelected : kHandle;
  const ImVec2 a(std::round(p.x) - h, std::round(p.y) - h), b(std::round(p.x) + h + 1, std::round(p.y) + h + 1);
  dl->AddRectFilled(a, b, toU32(c, 1.0f));
  const ImU32 border = selected || hovered ? kHandleSelectedBorder : kHandleBorder;
  dl->AddRect(a, b, border, 0.0f, 0, selected ? 2.0f : 1.0f);
}

// One widget's view state in the window's ImGui storage (ints and floats), keyed by names hashed
// into the widget's id scope, so that two windows keep their own.
struct ViewState {
  ImGuiStorage* storage = ImGui::GetStateStorage();
  int getInt(const char* name, int fallback) const { return storage->GetInt(ImGui::GetID(name), fallback); }
  void setInt(const char* name, int v) const { storage->SetInt(ImGui::GetID(name), v); }
  float getFloat(const char* name, float fallback = 0) const { return storage->GetFloat(ImGui::GetID(name), fallback); }
  void setFloat(const char* name, float v) const { storage->SetFloat(ImGui::GetID(name), v); }
};

}  // namespace

// ---------------------------------------------------------------------------------------------

void tf1DEditor(const TransferFunction1D& tf, const IntensityHistogram& histogram, ValueRange range,
                std::vector<Command>& out, float width, float height) {
  ImGui::PushID("##tf1d");
  const ViewState view;
  const int count = static_cast<int>(tf.points.size());
  int selected = view.getInt("selected", -1);
  if (selected >= count) selected = -1;  // deleted (or the function replaced) since the last frame
  int dragged = view.getInt("dragged", -1);

  const PlotLayout l = layOut(width, height, "0.5", "0");
  const PlotMapping map{range.min, range.max, 0, 1, l.p0.x, l.p0.y, l.p1.x, l.p1.y};
  ImGuiIO& io = ImGui::GetIO();
  ImDrawList* dl = ImGui::GetWindowDrawList();

  // Input first, drawing after, so that the handles show this frame's selection.
  ImGui::SetCursorScreenPos(l.q0);
  ImGui::InvisibleButton("plot", ImVec2(l.q1.x - l.q0.x, l.q1.y - l.q0.y),
                         ImGuiButtonFlags_MouseButtonLeft | ImGuiButtonFlags_MouseButtonRight);
  const bool hovered = ImGui::IsItemHovered(), active = ImGui::IsItemActive();
  const Pixel mouse = toPixel(io.MousePos);
  const int hit = hovered || active ? hitPoint1D(tf, map, mouse, kHitRadius) : -1;
  ImGuiStorage* storage = ImGui::GetStateStorage();

  if (ImGui::IsItemActivated()) storage->SetInt(lastEditorKey(), kEditor1D);
  if (ImGui::IsItemActivated() && ImGui::IsMouseClicked(ImGuiMouseButton_Left)) {
    if (hit >= 0) {
      dragged = selected = hit;
      const TfPoint1D& p = tf.points[static_cast<std::size_t>(hit)];
      const Pixel at = map.toPixel({p.value, p.color.a});
      // Keep the offset between the mouse and the point's centre, so the point does not jump.
      view.setFloat("grabX", at.x - mouse.x);
      view.setFloat("grabY", at.y - mouse.y);
      view.setFloat("expected", static_cast<float>(p.value));
    } else {
      const ValueOpacity v = clampToPlot1D(map.toDataX(mouse.x), map.toDataY(mouse.y), range);
      out.push_back(cmd::Tf1DAdd{v.value, newPointColor(tf, v.value, v.opacity)});
      // The new point can be dragged on at once: it will be at this index next frame.
      dragged = selected = insertionIndex1D(tf, v.value);
      view.setFloat("grabX", 0);
      view.setFloat("grabY", 0);
      view.setFloat("expected", static_cast<float>(v.value));
    }
  }
  if (dragged >= 0 && !(active && ImGui::IsMouseDown(ImGuiMouseButton_Left))) dragged = -1;
  if (dragged >= 0 && dragged < count && (io.MouseDelta.x != 0 || io.MouseDelta.y != 0)) {
    // Move only the point that the last command put at this index: if the viewer has not applied
    // it yet, wait rather than move a neighbour.
    const double expected = view.getFloat("expected");
    const double tolerance = 1e-5 * std::max({range.width(), std::abs(expected), 1e-12});
    if (std::abs(tf.points[static_cast<std::size_t>(dragged)].value - expected) <= tolerance) {
      const Pixel target{mouse.x + view.getFloat("grabX"), mouse.y + view.getFloat("grabY")};
      const ValueOpacity v = clampToPlot1D(map.toDataX(target.x), map.toDataY(target.y), range);
      out.push_back(cmd::Tf1DMove{dragged, v.value, v.opacity});
      dragged = selected = indexAfterMove1D(tf, dragged, v.value);
      view.setFloat("expected", static_cast<float>(v.value));
    }
  }
  int deleted = -1;
  if (hovered && ImGui::IsMouseClicked(ImGuiMouseButton_Right) && hit >= 0) deleted = hit;
  if (selected >= 0 && dragged < 0 && storage->GetInt(lastEditorKey()) == kEditor1D && !io.WantTextInput &&
      ImGui::IsWindowFocused() && ImGui::IsKeyPressed(ImGui::GetKeyIndex(ImGuiKey_Delete), false)) {
    deleted = selected;
  }

  // The plot: background, histogram, grid, the area under the curve in the function's colours,
  // the curve, the handles.
  dl->PushClipRect(l.p0, l.p1, true);
  dl->AddRectFilled(l.p0, l.p1, kPlotBackground);
  const int columns = static_cast<int>(l.p1.x - l.p0.x);
  const std::vector<float> bars = histogramBars(histogram, range, columns);
  const float plotHeight = l.p1.y - l.p0.y;
  for (int c = 0; c < columns; ++c) {
    const float h = bars[static_cast<std::size_t>(c)] * plotHeight;
    if (h > 0) dl->AddRectFilled(ImVec2(l.p0.x + c, l.p1.y - h), ImVec2(l.p0.x + c + 1, l.p1.y), kHistogramBar);
  }
  drawVerticalGrid(dl, l, map);
  for (const double o : {0.25, 0.5, 0.75}) {
    const float y = std::round(map.toPixelY(o)) + 0.5f;
    dl->AddLine(ImVec2(l.p0.x, y), ImVec2(l.p1.x, y), kGrid);
  }
  // The curve runs flat from the plot's edges to the end points (evaluate holds the ends).
  std::vector<ImVec2> curve;
  std::vector<Color4> colors;
  if (count > 0) {
    curve.push_back(ImVec2(l.p0.x, map.toPixelY(tf.points.front().color.a)));
    colors.push_back(tf.points.front().color);
    for (const TfPoint1D& p : tf.points) {
      curve.push_back(toVec(map.toPixel({p.value, p.color.a})));
      colors.push_back(p.color);
    }
    curve.push_back(ImVec2(l.p1.x, map.toPixelY(tf.points.back().color.a)));
    colors.push_back(tf.points.back().color);
    constexpr float kFillAlpha = 0.3f;
    for (std::size_t i = 0; i + 1 < curve.size(); ++i) {
      const ImU32 ca = toU32(colors[i], kFillAlpha), cb = toU32(colors[i + 1], kFillAlpha);
      addQuadMultiColor(dl, ImVec2(curve[i].x, l.p1.y), curve[i], curve[i + 1], ImVec2(curve[i + 1].x, l.p1.y), ca, ca,
                        cb, cb);
    }
    dl->AddPolyline(curve.data(), static_cast<int>(curve.size()), kCurve, 0, 1.5f);
  }
  if (count == 0) {
    const char* hint = "click to add a point";
    const ImVec2 s = ImGui::CalcTextSize(hint);
    dl->AddText(ImVec2(0.5f * (l.p0.x + l.p1.x - s.x), 0.5f * (l.p0.y + l.p1.y - s.y)),
                ImGui::GetColorU32(ImGuiCol_TextDisabled), hint);
  }
  dl->PopClipRect();
  dl->AddRect(l.p0, l.p1, kPlotBorder);
  // The handles may stand over the plot's edges: a point at opacity 0 shows whole.
  dl->PushClipRect(l.q0, l.q1, true);
  for (int i = 0; i < count; ++i) {
    const TfPoint1D& p = tf.points[static_cast<std::size_t>(i)];
    if (i != selected) drawHandle(dl, map.toPixel({p.value, p.color.a}), p.color, false, i == hit);
  }
  if (selected >= 0 && selected < count) {  // on top of the others (a point just added is not there yet)
    const TfPoint1D& p = tf.points[static_cast<std::size_t>(selected)];
    drawHandle(dl, map.toPixel({p.value, p.color.a}), p.color, true, false);
  }
  dl->PopClipRect();

  // The colour strip: the function's colours at full opacity, the way a colour bar reads.
  const float stripTop = l.p1.y + kGap, stripBottom = stripTop + kStripHeight;
  if (count > 0) {
    for (std::size_t i = 0; i + 1 < curve.size(); ++i) {
      const ImU32 ca = toU32(colors[i], 1.0f), cb = toU32(colors[i + 1], 1.0f);
      if (curve[i + 1].x > curve[i].x) {
        dl->AddRectFilledMultiColor(ImVec2(curve[i].x, stripTop), ImVec2(curve[i + 1].x, stripBottom), ca, cb, cb, ca);
      }
    }
  } else {
    dl->AddRectFilled(ImVec2(l.p0.x, stripTop), ImVec2(l.p1.x, stripBottom), kPlotBackground);
  }
  dl->AddRect(ImVec2(l.p0.x, stripTop), ImVec2(l.p1.x, stripBottom), kPlotBorder);

  const ImU32 labelColor = ImGui::GetColorU32(ImGuiCol_Text);
  drawYLabel(dl, l, map.toPixelY(1), "1", labelColor);
  drawYLabel(dl, l, map.toPixelY(0.5), "0.5", ImGui::GetColorU32(ImGuiCol_TextDisabled));
  drawYLabel(dl, l, map.toPixelY(0), "0", labelColor);
  drawCaption(dl, l, "opacity");
  const float labelY = stripBottom + kGap;
  drawXLabels(dl, l, map, labelY);

  // Tooltip: the point under the mouse, or the one being dragged.
  const int shown = dragged >= 0 && dragged < count ? dragged : hit;
  if (shown >= 0 && (hovered || active)) {
    const TfPoint1D& p = tf.points[static_cast<std::size_t>(shown)];
    ImGui::BeginTooltip();
    ImGui::Text("point %d", shown);
    ImGui::Text("value    %s", formatValue(p.value).c_str());
    ImGui::Text("opacity  %.3f", p.color.a);
    ImGui::EndTooltip();
  }

  // The row under the plot: the selected point's colour, value, opacity and a delete button, or
  // how to use the plot. Same height either way, so that the layout does not jump.
  ImGui::SetCursorScreenPos(ImVec2(l.origin.x, labelY + ImGui::GetTextLineHeight() + ImGui::GetStyle().ItemSpacing.y));
  if (selected >= 0 && selected < count && deleted < 0) {
    const TfPoint1D& p = tf.points[static_cast<std::size_t>(selected)];
    float rgba[4] = {p.color.r, p.color.g, p.color.b, p.color.a};
    if (ImGui::ColorEdit4(
            "##color", rgba,
            ImGuiColorEditFlags_NoInputs | ImGuiColorEditFlags_AlphaBar | ImGuiColorEditFlags_AlphaPreviewHalf)) {
      out.push_back(cmd::Tf1DColor{selected, {rgba[0], rgba[1], rgba[2], rgba[3]}});
    }
    ImGui::SameLine();
    ImGui::AlignTextToFramePadding();
    ImGui::Text("point %d", selected);
    ImGui::SameLine();
    double value = p.value;
    float opacity = p.color.a;
    const double lo = range.min, hi = range.max;
    ImGui::SetNextItemWidth(ImGui::CalcTextSize("-000000.0").x + 2 * ImGui::GetStyle().FramePadding.x);
    const bool valueChanged = ImGui::DragScalar("value", ImGuiDataType_Double, &value,
                                                static_cast<float>(std::max(range.width(), 1e-12) / 1000), &lo, &hi,
                                                "%.6g", ImGuiSliderFlags_AlwaysClamp);
    ImGui::SameLine();
    ImGui::SetNextItemWidth(ImGui::CalcTextSize("0.000").x * 3);
    const bool opacityChanged = ImGui::SliderFloat("opacity", &opacity, 0, 1, "%.3f", ImGuiSliderFlags_AlwaysClamp);
    if (valueChanged || opacityChanged) {
      const ValueOpacity v = clampToPlot1D(value, opacity, range);
      out.push_back(cmd::Tf1DMove{selected, v.value, v.opacity});
      selected = indexAfterMove1D(tf, selected, v.value);
    }
    ImGui::SameLine();
    if (ImGui::Button("Delete")) deleted = selected;
  } else {
    ImGui::AlignTextToFramePadding();
    ImGui::TextDisabled("click: add   drag: move   right click: delete");
  }
  if (deleted >= 0) {
    out.push_back(cmd::Tf1DDelete{deleted});
    selected = selected == deleted ? -1 : selected > deleted ? selected - 1 : selected;
    dragged = -1;
  }
  // Keep the widget's width in the layout even when the row above is narrower.
  ImGui::SameLine(0, 0);
  ImGui::Dummy(ImVec2(std::max(0.0f, l.origin.x + l.fullWidth - ImGui::GetCursorScreenPos().x), 0));

  view.setInt("selected", selected);
  view.setInt("dragged", dragged);
  ImGui::PopID();
}

// ---------------------------------------------------------------------------------------------

void tf2DEditor(const TransferFunction2D& tf, void* texture, ValueRange range, double gradientMax,
                std::vector<Command>& out, float width, float height) {
  ImGui::PushID("##tf2d");
  const ViewState view;
  const int count = static_cast<int>(tf.widgets.size());
  int selected = view.getInt("selected", -1);
  if (selected >= count) selected = -1;
  int dragPolygon = view.getInt("dragPolygon", -1);
  int dragVertex = view.getInt("dragVertex", -1);  // -1 with a polygon: the whole polygon

  const std::string top = formatValue(gradientMax);
  const PlotLayout l = layOut(width, height, top, "0");
  const PlotMapping map{range.min, range.max, 0, gradientMax, l.p0.x, l.p0.y, l.p1.x, l.p1.y};
  ImGuiIO& io = ImGui::GetIO();
  ImDrawList* dl = ImGui::GetWindowDrawList();
  ImGuiStorage* storage = ImGui::GetStateStorage();

  ImGui::SetCursorScreenPos(l.q0);
  ImGui::InvisibleButton("plot", ImVec2(l.q1.x - l.q0.x, l.q1.y - l.q0.y), ImGuiButtonFlags_MouseButtonLeft);
  const bool hovered = ImGui::IsItemHovered(), active = ImGui::IsItemActive();
  const Pixel mouse = toPixel(io.MousePos);
  const VertexHit hit = hovered || active ? hitVertex2D(tf, map, mouse, kHitRadius) : VertexHit{};
  const int inside = hovered && hit.polygon < 0 ? hitPolygon2D(tf, map.toData(mouse)) : -1;

  if (ImGui::IsItemActivated()) {
    storage->SetInt(lastEditorKey(), kEditor2D);
    if (hit.polygon >= 0) {
      selected = dragPolygon = hit.polygon;
      dragVertex = hit.vertex;
      const Pixel at =
          map.toPixel(tf.widgets[static_cast<std::size_t>(hit.polygon)].vertices[static_cast<std::size_t>(hit.vertex)]);
      view.setFloat("grabX", at.x - mouse.x);
      view.setFloat("grabY", at.y - mouse.y);
    } else if (inside >= 0) {
      selected = dragPolygon = inside;
      dragVertex = -1;
      view.setFloat("anchorX", mouse.x);
      view.setFloat("anchorY", mouse.y);
    } else {
      selected = dragPolygon = -1;
    }
  }
  if (dragPolygon >= 0 && !(active && ImGui::IsMouseDown(ImGuiMouseButton_Left))) dragPolygon = -1;
  if (dragPolygon >= count) dragPolygon = -1;
  if (dragPolygon >= 0 && (io.MouseDelta.x != 0 || io.MouseDelta.y != 0)) {
    const PolygonWidget& w = tf.widgets[static_cast<std::size_t>(dragPolygon)];
    if (dragVertex >= 0 && dragVertex < static_cast<int>(w.vertices.size())) {
      const Pixel target{mouse.x + view.getFloat("grabX"), mouse.y + view.getFloat("grabY")};
      out.push_back(cmd::Tf2DMove{dragPolygon, dragVertex, clampToDomain2D(map.toData(target), range, gradientMax)});
    } else if (dragVertex < 0) {
      // The whole polygon, by the mouse's motion since the anchor; against an edge it slides, and
      // the anchor moves only as far as the polygon did, so it stays under the mouse.
      const Pixel anchor{view.getFloat("anchorX"), view.getFloat("anchorY")};
      const Point2 from = map.toData(anchor), to = map.toData(mouse);
      const Point2 d = clampTranslation2D(w.vertices, {to.x - from.x, to.y - from.y}, range, gradientMax);
      if (d.x != 0 || d.y != 0) {
        for (std::size_t v = 0; v < w.vertices.size(); ++v) {
          const Point2 p{w.vertices[v].x + d.x, w.vertices[v].y + d.y};
          out.push_back(cmd::Tf2DMove{dragPolygon, static_cast<int>(v), clampToDomain2D(p, range, gradientMax)});
        }
        const Pixel moved = map.toPixel({from.x + d.x, from.y + d.y});
        view.setFloat("anchorX", moved.x);
        view.setFloat("anchorY", moved.y);
      }
    }
  }
  int deleted = -1;
  if (selected >= 0 && dragPolygon < 0 && storage->GetInt(lastEditorKey()) == kEditor2D && !io.WantTextInput &&
      ImGui::IsWindowFocused() && ImGui::IsKeyPressed(ImGui::GetKeyIndex(ImGuiKey_Delete), false)) {
    deleted = selected;
  }

  // The histogram picture, then each polygon filled row by row (even-odd, as the function sees it)
  // and outlined, then the handles; the selected polygon on top.
  dl->PushClipRect(l.p0, l.p1, true);
  dl->AddRectFilled(l.p0, l.p1, kPlotBackground);
  if (texture != nullptr) {
    dl->AddImage(texture, l.p0, l.p1, ImVec2(0, 0), ImVec2(1, 1));
  } else {
    const char* hint = "no histogram yet";
    const ImVec2 s = ImGui::CalcTextSize(hint);
    dl->AddText(ImVec2(0.5f * (l.p0.x + l.p1.x - s.x), 0.5f * (l.p0.y + l.p1.y - s.y)),
                ImGui::GetColorU32(ImGuiCol_TextDisabled), hint);
  }
  drawVerticalGrid(dl, l, map);
  const auto drawPolygon = [&](int i) {
    const PolygonWidget& w = tf.widgets[static_cast<std::size_t>(i)];
    std::vector<Pixel> pixels;
    std::vector<ImVec2> outline;
    for (const Point2& v : w.vertices) {
      pixels.push_back(map.toPixel(v));
      outline.push_back(toVec(pixels.back()));
    }
    // The fill shows the colour at a fixed translucency, whatever the opacity, so that the
    // histogram stays visible under every polygon; the opacity is in the picker and tooltip.
    const ImU32 fill = toU32(w.color, i == selected ? 0.45f : 0.3f);
    float yTop = pixels[0].y, yBottom = yTop;
    for (const Pixel& p : pixels) yTop = std::min(yTop, p.y), yBottom = std::max(yBottom, p.y);
    yTop = std::max(l.p0.y, std::floor(yTop));
    yBottom = std::min(l.p1.y, std::ceil(yBottom));
    for (float y = yTop; y < yBottom; ++y) {
      for (const Span& s : evenOddSpans(pixels, y + 0.5f)) {
        dl->AddRectFilled(ImVec2(std::round(s.x0), y), ImVec2(std::round(s.x1), y + 1), fill);
      }
    }
    const bool emphasised = i == selected || i == inside || i == hit.polygon;
    dl->AddPolyline(outline.data(), static_cast<int>(outline.size()), toU32(w.color, 1.0f), ImDrawFlags_Closed,
                    emphasised ? 2.5f : 1.5f);
    // The handles may stand over the plot's edges, so that a vertex on the domain's edge shows whole.
    dl->PushClipRect(l.q0, l.q1, false);
    for (std::size_t v = 0; v < w.vertices.size(); ++v) {
      const bool hot = hit.polygon == i && hit.vertex == static_cast<int>(v);
      drawHandle(dl, pixels[v], {w.color.r, w.color.g, w.color.b, 1}, i == selected, hot);
    }
    dl->PopClipRect();
  };
  for (int i = 0; i < count; ++i) {
    if (i != selected && !tf.widgets[static_cast<std::size_t>(i)].vertices.empty()) drawPolygon(i);
  }
  if (selected >= 0 && !tf.widgets[static_cast<std::size_t>(selected)].vertices.empty()) drawPolygon(selected);
  dl->PopClipRect();
  dl->AddRect(l.p0, l.p1, kPlotBorder);

  const ImU32 labelColor = ImGui::GetColorU32(ImGuiCol_Text);
  drawYLabel(dl, l, l.p0.y, top, labelColor);
  drawYLabel(dl, l, l.p1.y, "0", labelColor);
  drawCaption(dl, l, "|grad f|");
  const float labelY = l.p1.y + kGap;
  drawXLabels(dl, l, map, labelY);

  if (hovered || active) {
    if (hit.polygon >= 0 || (dragPolygon >= 0 && dragVertex >= 0)) {
      const VertexHit h = dragPolygon >= 0 ? VertexHit{dragPolygon, dragVertex} : hit;
      const PolygonWidget& w = tf.widgets[static_cast<std::size_t>(h.polygon)];
      if (h.vertex < static_cast<int>(w.vertices.size())) {
        const Point2 p = w.vertices[static_cast<std::size_t>(h.vertex)];
        ImGui::BeginTooltip();
        ImGui::Text("%s, vertex %d", w.name.empty() ? ("polygon " + std::to_string(h.polygon)).c_str() : w.name.c_str(),
                    h.vertex);
        ImGui::Text("intensity  %s", formatValue(p.x).c_str());
        ImGui::Text("|grad f|   %s", formatValue(p.y).c_str());
        ImGui::EndTooltip();
      }
    } else if (inside >= 0 && dragPolygon < 0) {
      const PolygonWidget& w = tf.widgets[static_cast<std::size_t>(inside)];
      ImGui::BeginTooltip();
      ImGui::Text("%s", w.name.empty() ? ("polygon " + std::to_string(inside)).c_str() : w.name.c_str());
      ImGui::Text("opacity  %.3f", w.color.a);
      ImGui::EndTooltip();
    }
  }

  ImGui::SetCursorScreenPos(ImVec2(l.origin.x, labelY + ImGui::GetTextLineHeight() + ImGui::GetStyle().ItemSpacing.y));
  if (ImGui::Button("Add triangle")) {
    out.push_back(cmd::Tf2DAdd{defaultPolygonColor(count), defaultTriangle(range, gradientMax)});
    selected = count;  // the viewer appends it
  }
  ImGui::SameLine();
  if (selected >= 0 && selected < count && deleted < 0) {
    const PolygonWidget& w = tf.widgets[static_cast<std::size_t>(selected)];
    float rgba[4] = {w.color.r, w.color.g, w.color.b, w.color.a};
    if (ImGui::ColorEdit4(
            "##color", rgba,
            ImGuiColorEditFlags_NoInputs | ImGuiColorEditFlags_AlphaBar | ImGuiColorEditFlags_AlphaPreviewHalf)) {
      out.push_back(cmd::Tf2DColor{selected, {rgba[0], rgba[1], rgba[2], rgba[3]}});
    }
    ImGui::SameLine();
    ImGui::AlignTextToFramePadding();
    ImGui::Text("%s  (opacity %.2f)", w.name.empty() ? ("polygon " + std::to_string(selected)).c_str() : w.name.c_str(),
                w.color.a);
    ImGui::SameLine();
    if (ImGui::Button("Delete")) deleted = selected;
  } else {
    ImGui::AlignTextToFramePadding();
    ImGui::TextDisabled("click: select   drag: move a vertex or all");
  }
  if (deleted >= 0) {
    out.push_back(cmd::Tf2DDelete{deleted});
    selected = -1;
    dragPolygon = -1;
  }
  ImGui::SameLine(0, 0);
  ImGui::Dummy(ImVec2(std::max(0.0f, l.origin.x + l.fullWidth - ImGui::GetCursorScreenPos().x), 0));

  view.setInt("selected", selected);
  view.setInt("dragPolygon", dragPolygon);
  view.setInt("dragVertex", dragVertex);
  ImGui::PopID();
}

// ---------------------------------------------------------------------------------------------

void lhClusterList(const LhTransferFunction& tf, const std::set<int>& selected, std::vector<Command>& out) {
  ImGui::PushID("##lhclusters");
  const ImGuiStyle& style = ImGui::GetStyle();
  if (tf.clusters.empty()) {
    ImGui::TextDisabled("No clusters yet: the analysis has not run.");
  } else {
    // At most a dozen rows before the list scrolls (with the header frozen), so that the dilation
    // and weighting controls below stay in sight.
    const float rowHeight = ImGui::GetFrameHeight() + 2 * style.CellPadding.y;
    const int rows = std::min<int>(static_cast<int>(tf.clusters.size()), 12);
    const float tableHeight = rowHeight * static_cast<float>(rows + 1) + 2;
    const ImGuiTableFlags flags = ImGuiTableFlags_RowBg | ImGuiTableFlags_BordersOuter | ImGuiTableFlags_BordersInnerV |
                                  ImGuiTableFlags_ScrollY | ImGuiTableFlags_SizingFixedFit;
    // The count column as wide as its widest entry (a 512^3 scan has nine-digit counts).
    float voxelsWidth = ImGui::CalcTextSize("Voxels").x;
    for (const ClusterStyle& c : tf.clusters) {
      if (c.weight) voxelsWidth = std::max(voxelsWidth, ImGui::CalcTextSize(formatCount(*c.weight).c_str()).x);
    }
    if (ImGui::BeginTable("clusters", 6, flags, ImVec2(0, tableHeight))) {
      ImGui::TableSetupScrollFreeze(0, 1);
      ImGui::TableSetupColumn("##color", ImGuiTableColumnFlags_WidthFixed, ImGui::GetFrameHeight());
      // The name, the slider and the combo share the width that the fixed columns leave (the name
      // most), so that in a narrow panel no column shrinks to nothing.
      ImGui::TableSetupColumn("Cluster", ImGuiTableColumnFlags_WidthStretch, 1.7f);
      ImGui::TableSetupColumn("Voxels", ImGuiTableColumnFlags_WidthFixed, voxelsWidth);
      ImGui::TableSetupColumn("Show", ImGuiTableColumnFlags_WidthFixed);
      ImGui::TableSetupColumn("Opacity", ImGuiTableColumnFlags_WidthStretch, 1.0f);
      ImGui::TableSetupColumn("Merge into", ImGuiTableColumnFlags_WidthStretch, 1.0f);
      ImGui::TableHeadersRow();
      for (const ClusterStyle& c : tf.clusters) {
        ImGui::PushID(c.id);
        ImGui::TableNextRow();
        if (selected.contains(c.id)) ImGui::TableSetBgColor(ImGuiTableBgTarget_RowBg1, kSelectedRow);
        const std::string name = c.name.empty() ? "cluster " + std::to_string(c.id) : c.name;

        ImGui::TableNextColumn();
        float rgb[3] = {c.color.r, c.color.g, c.color.b};
        if (ImGui::ColorEdit3("##color", rgb, ImGuiColorEditFlags_NoInputs | ImGuiColorEditFlags_NoLabel)) {
          out.push_back(cmd::ClusterColor{c.id, rgb[0], rgb[1], rgb[2]});
        }

        ImGui::TableNextColumn();
        ImGui::AlignTextToFramePadding();
        // A hidden cluster's name is dimmed: what is switched off reads as off at a glance.
        if (c.visible) {
          ImGui::TextUnformatted(name.c_str());
        } else {
          ImGui::TextDisabled("%s", name.c_str());
        }
        if (ImGui::IsItemHovered()) {
          ImGui::BeginTooltip();
          ImGui::Text("%s (cluster id %d)", name.c_str(), c.id);
          if (c.mode)
            ImGui::Text("mode (F_L, F_H) = (%s, %s)", formatValue(c.mode->x).c_str(), formatValue(c.mode->y).c_str());
          ImGui::EndTooltip();
        }

        ImGui::TableNextColumn();
        const std::string voxels = c.weight ? formatCount(*c.weight) : "-";
        ImGui::SetCursorPosX(ImGui::GetCursorPosX() + ImGui::GetColumnWidth() - ImGui::CalcTextSize(voxels.c_str()).x);
        ImGui::AlignTextToFramePadding();
        ImGui::TextUnformatted(voxels.c_str());

        ImGui::TableNextColumn();
        bool visible = c.visible;
        if (ImGui::Checkbox("##visible", &visible)) out.push_back(cmd::ClusterVisible{c.id, visible});

        ImGui::TableNextColumn();
        float opacity = c.color.a;
        ImGui::SetNextItemWidth(-FLT_MIN);
        if (ImGui::SliderFloat("##opacity", &opacity, 0, 1, "%.3f", ImGuiSliderFlags_AlwaysClamp)) {
          out.push_back(cmd::ClusterOpacity{c.id, opacity});
        }

        ImGui::TableNextColumn();
        ImGui::SetNextItemWidth(-FLT_MIN);
        if (ImGui::BeginCombo("##merge", "-")) {
          for (const int t : mergeTargets(tf, c.id)) {
            const ClusterStyle& into = tf.clusters[static_cast<std::size_t>(t)];
            ImGui::PushID(into.id);
            ImGui::ColorButton("##swatch", ImVec4(into.color.r, into.color.g, into.color.b, 1.0f),
                               ImGuiColorEditFlags_NoTooltip,
                               ImVec2(ImGui::GetTextLineHeight(), ImGui::GetTextLineHeight()));
            ImGui::SameLine();
            const std::string label = into.name.empty() ? "cluster " + std::to_string(into.id) : into.name;
            if (ImGui::Selectable(label.c_str())) out.push_back(cmd::Merge{c.id, into.id});
            ImGui::PopID();
          }
          ImGui::EndCombo();
        }
        ImGui::PopID();
      }
      ImGui::EndTable();
    }
  }

  // The dilation grows clusters into empty bins between them (thesis 4.4.5, figure 4.9): n x n.
  ImGui::AlignTextToFramePadding();
  ImGui::TextUnformatted("Dilation");
  if (ImGui::IsItemHovered()) {
    ImGui::SetTooltip("Grow each cluster into the empty LH bins within an n x n neighbourhood\n(1 x 1: no dilation).");
  }
  for (const int n : dilationChoices(tf.dilation)) {
    ImGui::SameLine();
    const std::string label = std::to_string(n) + " x " + std::to_string(n);
    if (ImGui::RadioButton(label.c_str(), tf.dilation == n) && tf.dilation != n) out.push_back(cmd::Dilation{n});
  }
  bool weighting = tf.gradientWeighting.enabled;
  if (ImGui::Checkbox("Gradient weighting", &weighting)) out.push_back(cmd::GradientWeighting{weighting});
  if (ImGui::IsItemHovered()) {
    ImGui::SetTooltip(
        "Multiply each sample's opacity by min(1, |grad f| / reference) (thesis 4.5.3):\n"
        "boundaries show, homogeneous interiors fade.");
  }
  ImGui::PopID();
}

}  // namespace lhvis::app::gui
