#pragma once
// The viewer's editing widgets (Dear ImGui): each draws into the current ImGui window, reads the
// state it is given and appends the commands of what the user did to `out`; none of them changes
// anything itself (STYLE.md: panels only draw the state and issue commands). Every widget uses
// stable ids ("##..."), so two of them can share a window.
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include "analysis/classification.hpp"
#include "analysis/intensity_histogram.hpp"
#include "app/commands.hpp"
#include "app/widget_logic.hpp"
#include "core/image.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis::app::gui {

// The 1D editor over the intensity histogram (log-scaled bars): the function's opacity curve with
// its control points, drawn in their colours. A click on empty space adds a point (Tf1DAdd, its
// colour interpolated from the curve, its opacity where the click was), dragging a point moves it
// in value and opacity (Tf1DMove, every frame the mouse moves, clamped to range and [0, 1]), a
// right click or Delete removes it (Tf1DDelete), the selected point gets a colour picker
// (Tf1DColor) and value and opacity fields. range is the volume's value range (the x axis).
// width: the widget's width in pixels (0: the content region's); height: the plot's.
//
// Points are named by their index in tf as given this frame. The editor follows a point it added
// or dragged past a neighbour by the rule of insertionIndex1D / indexAfterMove1D
// (app/widget_logic.hpp), which the viewer applies the commands by (applyAdd1D, applyMove1D),
// between frames. It moves a point only once tf shows it where the last command put it, so a late
// update never moves the wrong point. Which point is selected and dragged is view state, kept in
// ImGui's state storage under the widget's id.
void tf1DEditor(const TransferFunction1D& tf, const IntensityHistogram& histogram, ValueRange range,
                std::vector<Command>& out, float width = 0, float height = 160);

// The 2D editor over the intensity x gradient-magnitude histogram: texture is an ImGui texture id
// (an OpenGL texture name cast to void*) of that histogram's picture with rows top to bottom as
// in Image8 (the top row is gradientMax), or null before there is one; x = intensity over range,
// y = |grad f| over [0, gradientMax] (upward). Each polygon widget is drawn filled in its colour
// (even-odd rule, as the function sees it) and outlined; dragging a vertex moves it (Tf2DMove in
// data coordinates, clamped to the domain), dragging inside a polygon moves all its vertices. A
// button adds a new triangle at the domain's centre (Tf2DAdd; the viewer appends it, and it is
// then selected); the selected polygon (a click on it) gets a colour picker (Tf2DColor) and a
// delete button, as does the Delete key (Tf2DDelete). width as for tf1DEditor; height: the plot's.
void tf2DEditor(const TransferFunction2D& tf, void* texture, ValueRange range, double gradientMax,
                std::vector<Command>& out, float width = 0, float height = 200);

// The LH editor: the cluster list of the LH function (one row per cluster style: colour swatch
// with a picker, the name, voxel count, a visibility checkbox, an opacity slider, and a "merge
// into" combo of the other clusters), then the dilation size (odd, 1..9) and the gradient-magnitude
// weighting switch. Rows of selected cluster ids (the one click) are highlighted. Issues
// ClusterColor, ClusterVisible, ClusterOpacity (every frame while the slider is dragged), Merge,
// Dilation, GradientWeighting; clusters are named by their id, not their row.
void lhClusterList(const LhTransferFunction& tf, const std::set<int>& selected, std::vector<Command>& out);

// An ImGui file dialog (no extra toolkit): a modal window with the current folder, its entries
// (folders first, then the files with the given extensions), an editable name or path, and
// Open / Cancel (or Save / Cancel). A DICOM folder can be opened as a whole with "Open folder"
// (the folder named in the name field, else the current one). Set open = true to show it and call
// fileDialog every frame; the fields below `extensions` are the dialog's own view state.
struct FileDialog {
  bool open = false;
  bool save = false;  // a save dialog: the file name may not exist yet
  std::string title = "Open";
  std::filesystem::path folder;         // the folder shown (empty: the current directory)
  std::string name;                     // the chosen or typed name
  std::vector<std::string> extensions;  // shown files (lower case, with the dot); empty: all

  bool showHidden = false;
  DirListing listing;   // of `folder`, re-read when the folder changes, the dialog opens, or on Refresh
  std::string message;  // why the last Open did nothing ("no such file"), shown until the next action
};
// Draws the dialog when d.open. Returns true (and closes it) once, when the user chose a path,
// which is put in chosen (absolute, normalized). An unreadable folder shows its error in the
// dialog; nothing here throws for the file system.
bool fileDialog(FileDialog& d, std::filesystem::path& chosen);

}  // namespace lhvis::app::gui
