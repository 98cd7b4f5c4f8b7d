#pragma once
// The viewer's commands: every user action is one of these, applied to the viewer's state between
// frames. The mouse, the keyboard, the panels and `lhvis view --script` all issue the same
// commands, so a scripted test walks the user's own path (STYLE.md, "The viewer").
//
// Each command has one script line (parseCommand / toScriptLine):
//   open PATH                         a volume file or DICOM folder
//   wait                              until the analysis (and a pending labelling) is done
//   cancel                            cancels the running analysis
//   click X Y Z | shift-click X Y Z   the one click on voxel (X, Y, Z) (in the axial view: X, Y of slice Z)
//   clear-selection
//   bandwidth B | kernel epanechnikov|normal | mirrored on|off | split on|off | holders on|off
//   thin-layer VALUE [X Y Z]          a layer of this value thinner than the blur (LhOptions::thinLayers),
//                                     between the L and H traced at voxel (X, Y, Z) when given; re-analyses
//   clear-thin-layers
//   orbit AZIMUTH ELEVATION           the camera's angles in degrees (absolute)
//   rotate DAZIMUTH DELEVATION        relative (what a mouse drag issues)
//   pan DX DY                         fractions of the view's height
//   zoom F                            multiplies the magnification
//   reset-camera
//   mode dvr|mip | shading on|off | step S
//   slice axial|coronal|sagittal N    slice position (voxel index)
//   window W L                        window width and level of the slice views
//   overlay OPACITY                   the label overlay's opacity in [0, 1] (0 hides it)
//   lh-view standard|mirrored         which LH histogram the histogram panel shows
//   tf FILE | save-tf FILE            load (lhvis-tf JSON or ParaView preset) / save the current function
//   tf-mode lh|1d|2d                  which function the 3D view uses
//   tf1d-add V R G B A | tf1d-move I V A | tf1d-color I R G B A | tf1d-delete I
//   tf2d-add R G B A X1 Y1 X2 Y2 X3 Y3 [...] | tf2d-move P V X Y | tf2d-color P R G B A | tf2d-delete P
//   cluster ID visible on|off | cluster ID opacity A | cluster ID color R G B
//   merge FROM INTO | dilation N | gradient-weighting on|off
//   screenshot window|3d|axial|coronal|sagittal|lh FILE
//   state FILE                        the viewer's state as JSON
//   save-session FILE | load-session FILE
//   export-labels DIR                 the Slicer-ready files `lhvis analyze` writes for the labels
//   size W H                          the window's size in pixels
//   quit
// Blank lines and lines starting with # are skipped.
#include <array>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "analysis/mean_shift.hpp"
#include "render/frame.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis::app {

enum class Panel { Window, View3D, Axial, Coronal, Sagittal, Lh };
// The slice views; the value is the axis the slice is normal to (x: sagittal, y: coronal, z: axial).
enum class SliceAxis { Sagittal = 0, Coronal = 1, Axial = 2 };
enum class TfMode { Lh, Intensity1D, Intensity2D };

namespace cmd {
struct Open { std::string path; };
struct Wait {};
struct Cancel {};
struct Click { int64_t x = 0, y = 0, z = 0; bool add = false; };  // add: shift-click
struct ClearSelection {};
struct Bandwidth { double value = 0.2; };
struct Kernel { MeanShiftKernel kernel = MeanShiftKernel::Epanechnikov; };
struct Mirrored { bool on = false; };
struct Split { bool on = false; };
struct HoldersApart { bool on = true; };
struct ThinLayer {
  double value = 0;
  std::optional<std::array<int64_t, 3>> voxel;  // the sides from its traced L and H; none: ThinLayer's margins
  bool operator==(const ThinLayer&) const = default;
};
struct ClearThinLayers {};
struct Orbit { double azimuth = 0, elevation = 0; };
struct Rotate { double dAzimuth = 0, dElevation = 0; };
struct Pan { double dx = 0, dy = 0; };
struct Zoom { double factor = 1; };
struct ResetCamera {};
struct Mode { CompositingMode mode = CompositingMode::FrontToBack; };
struct Shading { bool on = true; };
struct Step { double step = 0.5; };
struct Slice { SliceAxis axis = SliceAxis::Axial; int64_t position = 0; };
struct Window { double width = 1, level = 0; };
struct Overlay { float opacity = 0.5f; };
struct LhView { bool mirrored = false; };
struct LoadTf { std::string path; };
struct SaveTf { std::string path; };
struct SetTfMode { TfMode mode = TfMode::Lh; };
struct Tf1DAdd { double value = 0; Color4 color; };
struct Tf1DMove { int index = 0; double value = 0; float opacity = 0; };
struct Tf1DColor { int index = 0; Color4 color; };
struct Tf1DDelete { int index = 0; };
struct Tf2DAdd { Color4 color; std::vector<Point2> vertices; };
struct Tf2DMove { int polygon = 0, vertex = 0; Point2 to; };
struct Tf2DColor { int polygon = 0; Color4 color; };
struct Tf2DDelete { int polygon = 0; };
struct ClusterVisible { int cluster = 0; bool visible = true; };
struct ClusterOpacity { int cluster = 0; float opacity = 0.5f; };
struct ClusterColor { int cluster = 0; float r = 1, g = 1, b = 1; };
struct Merge { int from = 0, into = 0; };
struct Dilation { int size = 3; };
struct GradientWeighting { bool on = true; };
struct Screenshot { Panel panel = Panel::Window; std::string path; };
struct State { std::string path; };
struct SaveSession { std::string path; };
struct LoadSession { std::string path; };
struct ExportLabels { std::string dir; };
struct Size { int width = 1280, height = 800; };
struct Quit {};
}  // namespace cmd

using Command = std::variant<cmd::Open, cmd::Wait, cmd::Cancel, cmd::Click, cmd::ClearSelection, cmd::Bandwidth, cmd::Kernel,
                             cmd::Mirrored, cmd::Split, cmd::HoldersApart, cmd::ThinLayer, cmd::ClearThinLayers, cmd::Orbit, cmd::Rotate, cmd::Pan, cmd::Zoom, cmd::ResetCamera,
                             cmd::Mode, cmd::Shading, cmd::Step, cmd::Slice, cmd::Window, cmd::Overlay, cmd::LhView,
                             cmd::LoadTf, cmd::SaveTf, cmd::SetTfMode, cmd::Tf1DAdd, cmd::Tf1DMove, cmd::Tf1DColor,
                             cmd::Tf1DDelete, cmd::Tf2DAdd, cmd::Tf2DMove, cmd::Tf2DColor, cmd::Tf2DDelete,
                             cmd::ClusterVisible, cmd::ClusterOpacity, cmd::ClusterColor, cmd::Merge, cmd::Dilation,
                             cmd::GradientWeighting, cmd::Screenshot, cmd::State, cmd::SaveSession, cmd::LoadSession,
                             cmd::ExportLabels, cmd::Size, cmd::Quit>;

// A script line that is not a command: what() says what is wrong with it (without the line number,
// which the script player adds).
class ScriptError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The command of one script line; nullopt for a blank line or a comment. Throws ScriptError for
// an unknown command, a wrong number of arguments or a value that does not parse. Values are
// checked for form here and for range where they are applied (the library's options).
std::optional<Command> parseCommand(std::string_view line);
// The script line of a command (parseCommand(toScriptLine(c)) gives c back).
std::string toScriptLine(const Command& c);

std::string_view toString(Panel p);
std::string_view toString(SliceAxis a);
std::string_view toString(TfMode m);

}  // namespace lhvis::app
