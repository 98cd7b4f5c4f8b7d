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
#include "core/image.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis::app::gui {

// The 1D editor over the intensity histogram (log-scaled bars): the function's opacity curve with
// its control points, drawn in their colours. A click on empty space adds a point (Tf1DAdd, its
// colour interpolated from the curve), dragging a point moves it in value and opacity (Tf1DMove),
// a right click or Delete removes it (Tf1DDelete), the selected point gets a colour picker
// (Tf1DColor). range is the volume's value range (the x axis). width x height: the plot's size in
// pixels (0: the window's content width, 160 pixels).
void tf1DEditor(const TransferFunction1D& tf, const IntensityHistogram& histogram, ValueRange range, std::vector<Command>& out,
                float width = 0, float height = 160);

// The 2D editor over the intensity x gradient-magnitude histogram: texture is an ImGui texture id
// (an OpenGL texture name cast to void*) of that histogram's picture, x = intensity over range, y =
// |grad f| over [0, gradientMax] (upward). Each polygon widget is drawn filled in its colour; its
// vertices can be dragged (Tf2DMove); a button adds a new triangle at the view's centre
// (Tf2DAdd), a selected polygon gets a colour picker (Tf2DColor) and a delete button (Tf2DDelete).
void tf2DEditor(const TransferFunction2D& tf, void* texture, ValueRange range, double gradientMax, std::vector<Command>& out,
                float width = 0, float height = 200);

// The LH editor: the cluster list of the LH function (one row per cluster style: colour swatch
// with a picker, the name, voxel count, a visibility checkbox, an opacity slider, and a "merge
// into" combo of the other clusters), then the dilation size (odd, 1..9) and the gradient-magnitude
// weighting switch. Selected clusters (the one click) are highlighted. Issues ClusterColor,
// ClusterVisible, ClusterOpacity, Merge, Dilation, GradientWeighting.
void lhClusterList(const LhTransferFunction& tf, const std::set<int>& selected, std::vector<Command>& out);

// An ImGui file dialog (no extra toolkit): a modal window with the current folder, its entries
// (folders first), an editable path, and Open / Cancel (or Save / Cancel). A DICOM folder can be
// opened as a whole (its entry or the current folder). Call every frame while open.
struct FileDialog {
  bool open = false;
  bool save = false;           // a save dialog: the file name may not exist yet
  std::string title = "Open";
  std::filesystem::path folder;  // the folder shown (starts at the current directory)
  std::string name;              // the chosen or typed name
  std::vector<std::string> extensions;  // shown files (lower case, with the dot); empty: all
};
// Draws the dialog when d.open. Returns true (and closes it) when the user chose a path, which is
// put in chosen.
bool fileDialog(FileDialog& d, std::filesystem::path& chosen);

}  // namespace lhvis::app::gui
