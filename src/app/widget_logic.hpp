#pragma once
// The pure parts of the viewer's editing widgets (gui/widgets.hpp): the mapping between data and
// pixels, hit testing, the values a new point or polygon gets, the choices a widget offers and the
// file dialog's folder listing. Kept apart from ImGui and GL so that the tests can check them
// without a display; the widgets only draw and call these.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "analysis/intensity_histogram.hpp"
#include "core/volume.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis::app {

// ---------------------------------------------------------------------------------------------
// Data <-> pixels

// A position on the screen in pixels (x right, y down), as ImGui gives it.
struct Pixel {
  float x = 0, y = 0;
};

// The linear map between a data rectangle [x0, x1] x [y0, y1] (y upward) and a pixel rectangle
// (left, top) - (right, bottom) (y downward): data y0 is the bottom edge. An empty data interval
// (x0 == x1) maps to the middle of its pixel interval and back to x0, so that a constant volume
// does not divide by zero.
struct PlotMapping {
  double x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  float left = 0, top = 0, right = 1, bottom = 1;

  float toPixelX(double x) const;
  float toPixelY(double y) const;
  double toDataX(float px) const;
  double toDataY(float py) const;
  Pixel toPixel(Point2 p) const { return {toPixelX(p.x), toPixelY(p.y)}; }
  Point2 toData(Pixel p) const { return {toDataX(p.x), toDataY(p.y)}; }
};

// Up to about maxTicks "nice" values (1, 2 or 5 times a power of ten apart) strictly inside
// (lo, hi), for grid lines between the axis' end labels. Empty when hi <= lo or maxTicks < 1.
std::vector<double> niceTicks(double lo, double hi, int maxTicks);

// A value for a label or tooltip: up to 6 significant digits, no trailing zeros ("-1000", "0.25").
std::string formatValue(double v);

// ---------------------------------------------------------------------------------------------
// 1D editor

// The histogram as bar heights in [0, 1] for `columns` equal columns over range: each column takes
// the largest count of the bins it overlaps (so a narrow peak is not averaged away when there are
// more bins than columns), scaled by log(1 + count) / log(1 + largest count in range), since CT
// histograms span several orders of magnitude (air and background dwarf the tissues). Bins outside
// range are ignored. All zeros for an empty histogram; empty for columns < 1.
std::vector<float> histogramBars(const IntensityHistogram& histogram, ValueRange range, int columns);

// The control point nearest to the mouse whose square handle (half side `radius` pixels) contains
// it; ties go to the later point (drawn on top). -1 when no handle is hit.
int hitPoint1D(const TransferFunction1D& tf, const PlotMapping& map, Pixel mouse, float radius);

// A point's value and opacity clamped to the plot: value to range, opacity to [0, 1].
struct ValueOpacity {
  double value = 0;
  float opacity = 0;
};
ValueOpacity clampToPlot1D(double value, double opacity, ValueRange range);

// The colour of a point added at value with the given opacity: the curve's colour there, so that
// adding a point does not change the colours around it; white when the function has no points.
Color4 newPointColor(const TransferFunction1D& tf, double value, float opacity);

// Where the viewer puts the points it is asked to add and move, so that the editor can follow a
// point it just added or that a drag carried past a neighbour. The rule: a new point goes after
// the points of equal value (std::upper_bound); after a move the points are re-sorted by value
// with std::stable_sort. The viewer applies Tf1DAdd and Tf1DMove with these two functions (or by
// the same rule).
int insertionIndex1D(const TransferFunction1D& tf, double value);
// The index of point `index` once its value is `value` and the points are re-sorted. Expects
// 0 <= index < tf.points.size().
int indexAfterMove1D(const TransferFunction1D& tf, int index, double value);
// Applies an add or a move by that rule and returns the point's index afterwards. applyMove1D
// expects a valid index; both clamp nothing (the editor clamps).
int applyAdd1D(TransferFunction1D& tf, double value, const Color4& color);
int applyMove1D(TransferFunction1D& tf, int index, double value, float opacity);

// ---------------------------------------------------------------------------------------------
// 2D editor

// A polygon vertex: polygon index in tf.widgets and vertex index in its vertices; -1, -1: none.
struct VertexHit {
  int polygon = -1, vertex = -1;
  bool operator==(const VertexHit&) const = default;
};
// The vertex nearest to the mouse whose square handle (half side `radius` pixels) contains it;
// ties go to the later polygon (drawn on top).
VertexHit hitVertex2D(const TransferFunction2D& tf, const PlotMapping& map, Pixel mouse, float radius);
// The topmost (last) polygon that contains p (data coordinates); -1 when none does.
int hitPolygon2D(const TransferFunction2D& tf, Point2 p);

// Where the horizontal line at pixel row y is inside the polygon by the even-odd rule (the rule
// polygonContains and the rasterizer use): sorted, disjoint [x0, x1) intervals. ImGui fills only
// convex polygons; filling these spans row by row draws any polygon, concave or crossing itself,
// as the transfer function sees it, and never blends a pixel twice.
struct Span {
  float x0 = 0, x1 = 0;
  bool operator==(const Span&) const = default;
};
std::vector<Span> evenOddSpans(const std::vector<Pixel>& polygon, float y);

// p clamped to the 2D function's domain [range.min, range.max] x [0, gradientMax].
Point2 clampToDomain2D(Point2 p, ValueRange range, double gradientMax);
// The part of `delta` that keeps every vertex inside the domain when all of them move by it, per
// axis (a polygon dragged against an edge slides along it and keeps its shape). Expects vertices
// inside the domain.
Point2 clampTranslation2D(const std::vector<Point2>& vertices, Point2 delta, ValueRange range, double gradientMax);

// The triangle the "add" button places: centred in the domain, a fifth of each axis wide and
// tall, apex up.
std::vector<Point2> defaultTriangle(ValueRange range, double gradientMax);
// The colour of the n-th new polygon: a short palette in turn, so that new triangles differ;
// opacity 0.4 (per reference step: visible, not opaque).
Color4 defaultPolygonColor(int n);

// ---------------------------------------------------------------------------------------------
// LH cluster list

// The dilation sizes offered: 1, 3, 5, 7, 9, and `current` too (in order) when it is another
// valid size, so that a loaded function with a larger element still shows its own.
std::vector<int> dilationChoices(int current);

// Indices into tf.clusters of the clusters `fromId` can be merged into: all others, in list order.
std::vector<int> mergeTargets(const LhTransferFunction& tf, int fromId);

// A voxel count with thousands separators ("1,234,567"); rounded to an integer.
std::string formatCount(double count);

// ---------------------------------------------------------------------------------------------
// File dialog

struct DirEntry {
  std::string name;  // file name only
  bool folder = false;
  std::uintmax_t size = 0;  // bytes, files only
};

struct DirListing {
  std::filesystem::path folder;   // as listed
  std::vector<DirEntry> entries;  // folders first, then files; each group by name, case-insensitive
  std::string error;              // why the folder could not be read; empty when it could
};

// True when the file name ends with one of the extensions, case-insensitively (so ".nii.gz" and
// ".DCM" work); extensions are given with their dot. True for every name when extensions is empty.
bool matchesExtension(const std::filesystem::path& file, const std::vector<std::string>& extensions);

// The folder's entries: every folder (DICOM series are folders without an extension) and the
// files that match the extensions. Names starting with '.' are left out unless showHidden. Never
// throws: an unreadable folder gives an empty list and the error; an entry whose type cannot be
// read (a dangling link) is left out.
DirListing listDirectory(const std::filesystem::path& folder, const std::vector<std::string>& extensions,
                         bool showHidden = false);

// The path the user means by `name` typed in `folder`: name itself when it is absolute, else
// folder / name, normalized ("a/../b" -> "b"); folder itself when name is empty.
std::filesystem::path resolveName(const std::filesystem::path& folder, const std::string& name);

// `folder` made absolute (against the current directory) and normalized, without a trailing
// separator: the form the dialog shows and compares.
std::filesystem::path normalizedFolder(const std::filesystem::path& folder);

// The folder above `folder` (normalizedFolder first); the root stays the root.
std::filesystem::path parentFolder(const std::filesystem::path& folder);

// The name a save dialog writes: name with the first extension appended when it has none of them
// ("head" -> "head.json"); name unchanged when it is empty, already matches, or extensions is empty.
std::string withDefaultExtension(const std::string& name, const std::vector<std::string>& extensions);

// A file size for the listing: "512 B", "12.3 kB", "4.0 MB", "1.2 GB" (powers of 1000).
std::string formatSize(std::uintmax_t bytes);

}  // namespace lhvis::app
