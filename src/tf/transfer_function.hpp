#pragma once
// Transfer functions (thesis 4.4.3-4.4.5): the editable descriptions and their rasterization into
// the lookup tables of tf_lookup.hpp.
//
// Opacity convention for every kind: an opacity is the fraction of light absorbed over one
// reference step of one voxel (of the smallest spacing). The renderer corrects it for its actual
// step length (alpha' = 1 - (1 - alpha)^(step / reference step), see docs/rendering.md).
#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "core/image.hpp"
#include "core/volume.hpp"
#include "tf/tf_lookup.hpp"

namespace lhvis {

// An owning lookup table: the texels and their domain. view1D/view2D give the plain structs the
// ray kernels read.
struct LookupTable {
  std::vector<Color4> texels;  // width * height, x fastest
  int width = 0, height = 1;
  float xLo = 0, xHi = 1, yLo = 0, yHi = 1;
  LutFilter filter = LutFilter::Linear;

  LutView1D view1D() const { return {texels.data(), width, xLo, xHi, filter, lutScale(xLo, xHi, width)}; }
  LutView2D view2D() const {
    return {texels.data(), width, height, xLo, xHi, yLo, yHi, filter, lutScale(xLo, xHi, width), lutScale(yLo, yHi, height)};
  }
  const Color4& at(int i, int j = 0) const { return texels[static_cast<std::size_t>(i + width * j)]; }
};

// ---------------------------------------------------------------------------------------------
// 1D: intensity -> RGBA

struct TfPoint1D {
  double value = 0;  // intensity in the volume's units
  Color4 color;      // colour and opacity at that intensity
  bool operator==(const TfPoint1D&) const = default;
};

struct TransferFunction1D {
  std::string name;
  std::vector<TfPoint1D> points;  // sorted by value (equal values allowed: a jump)
  bool operator==(const TransferFunction1D&) const = default;
};

// The function at v: linear between the two points around v, the end points' colour beyond them,
// transparent black when there are no points. At a jump (two points with the same value) the
// right-hand point wins. Expects sorted points (validateTf1D).
Color4 evaluate(const TransferFunction1D& tf, double v);

// Throws InputError(subject, ...) when the points are not sorted by value, a value is not finite
// or a colour or opacity is outside [0, 1].
void validateTf1D(const TransferFunction1D& tf, const std::string& subject);

// Samples the function at the centres of `size` texels over [domain.min, domain.max] (the volume's
// value range), linear filtering. Expects size >= 1.
LookupTable rasterize1D(const TransferFunction1D& tf, const ValueRange& domain, int size = 1024);

// ---------------------------------------------------------------------------------------------
// 2D: intensity x gradient magnitude -> RGBA (polygon widgets)

struct Point2 {
  double x = 0, y = 0;
  bool operator==(const Point2&) const = default;
};

// A closed polygon (even-odd rule; vertices in order, the last joins the first) with one colour
// and opacity over its whole inside.
struct PolygonWidget {
  std::string name;
  std::vector<Point2> vertices;  // (intensity, gradient magnitude per mm) for the 2D TF
  Color4 color;
  bool operator==(const PolygonWidget&) const = default;
};

// True when p is inside the polygon (even-odd rule); points exactly on an edge may go either way.
bool polygonContains(const std::vector<Point2>& polygon, Point2 p);

struct TransferFunction2D {
  std::string name;
  std::vector<PolygonWidget> widgets;  // later widgets are composited over earlier ones
  bool operator==(const TransferFunction2D&) const = default;
};

// Throws InputError(subject, ...) for a widget with fewer than three vertices, a non-finite
// coordinate, or a colour or opacity outside [0, 1].
void validateTf2D(const TransferFunction2D& tf, const std::string& subject);

// Rasterizes over [intensity.min, intensity.max] x [0, gradientMax] at width x height texels: each
// texel centre takes the widgets that contain it, later ones composited over earlier ones with the
// "over" operator. Linear filtering. Expects width, height >= 1 and gradientMax > 0.
LookupTable rasterize2D(const TransferFunction2D& tf, const ValueRange& intensity, double gradientMax, int width = 256,
                        int height = 256);

// ---------------------------------------------------------------------------------------------
// LH: (F_L, F_H) -> RGBA from the clustering of the LH histogram plus manual edits

// The histogram grid the clustering ran on: width bins over F_L (x) and height bins over F_H (y);
// bin (i, j) covers [low.min + i wL, low.min + (i + 1) wL) x [high.min + j wH, ...).
struct LhGrid {
  int width = 0, height = 0;
  ValueRange low, high;
  bool operator==(const LhGrid& o) const {
    return width == o.width && height == o.height && low.min == o.low.min && low.max == o.low.max &&
           high.min == o.high.min && high.max == o.high.max;
  }
};

// How a cluster is drawn.
struct ClusterStyle {
  int id = 0;
  std::string name;
  Color4 color;  // a = opacity
  bool visible = true;
  // What the clustering found (informational, for the viewer's cluster list; not used to render).
  std::optional<Point2> mode;    // the cluster's mode (F_L, F_H)
  std::optional<double> weight;  // its voxel count
  bool operator==(const ClusterStyle&) const = default;
};

enum class LhEditShape : uint8_t { Rectangle, Polygon };

// A manual region in LH space (data units: x = F_L, y = F_H) whose bins take its colour and opacity,
// replacing the automatic assignment (opacity 0 hides a region).
struct LhEdit {
  LhEditShape shape = LhEditShape::Rectangle;
  std::vector<Point2> vertices;  // Rectangle: two opposite corners; Polygon: >= 3 vertices
  Color4 color;
  bool operator==(const LhEdit&) const = default;
};

// Which LH values the cluster map was computed on (thesis 4.4.2).
enum class LhHistogramKind : uint8_t { Standard, Mirrored };

// The sample's opacity is multiplied by w = min(1, |g| / reference) (thesis 4.5.3, figure 4.10),
// so boundaries show and homogeneous interiors fade. The reference is the given value, or when it
// is 0 the `percentile` of the volume's gradient magnitude (a high percentile rather than the
// maximum, so that a few noisy voxels do not dim everything).
struct GradientWeighting {
  bool enabled = true;
  double percentile = 99.0;  // in (0, 100]
  double reference = 0;      // |g| per mm; 0: use the percentile
  bool operator==(const GradientWeighting&) const = default;
};

struct LhTransferFunction {
  std::string name;
  LhGrid grid;
  LhHistogramKind histogram = LhHistogramKind::Standard;
  std::vector<int32_t> binCluster;     // width * height cluster ids, x (F_L) fastest; -1: no cluster
  std::vector<ClusterStyle> clusters;  // one per id used in binCluster (ids need not be contiguous)
  int dilation = 1;                    // n x n structuring element (odd n >= 1; 1: none), figure 4.9
  std::vector<LhEdit> edits;           // applied in order after the automatic assignment
  GradientWeighting gradientWeighting;
  bool operator==(const LhTransferFunction&) const = default;
};

// Throws InputError(subject, ...) for a bad grid (sides < 1 or > 4096, empty or reversed ranges),
// a map of the wrong size, a cluster id without a style, duplicate style ids, an even or
// non-positive dilation, a bad edit, or colours outside [0, 1].
void validateTfLh(const LhTransferFunction& tf, const std::string& subject);

// Bin -> cluster map after dilation by an n x n structuring element (thesis 4.4.5, figure 4.9):
// every bin without a cluster that lies within the element centred on a bin with a cluster takes
// that cluster (the nearest such bin in Chebyshev, then Euclidean distance; ties to the lower id).
// Bins that have a cluster keep it. Invisible clusters dilate too, so that a visible neighbour does
// not claim the cracks of an invisible one. n = 1 returns the map unchanged.
std::vector<int32_t> dilateClusterMap(const LhTransferFunction& tf);

// The LH table on the cluster grid (nearest filtering): each bin gets its (dilated) cluster's
// colour and opacity if the cluster is visible, transparent otherwise; then each edit replaces the
// bins whose centres it contains. Expects a valid tf.
LookupTable rasterizeLh(const LhTransferFunction& tf);

// What the clustering knows about a cluster, for the automatic transfer function: its mode, size,
// and what the classification decided (boundary or material, by its one rule; name; colour).
struct LhClusterSummary {
  int id = 0;
  double modeLow = 0, modeHigh = 0;  // the cluster's mode (L, H) in intensity units
  double weight = 0;                 // its voxel count (or any measure of size)
  bool boundary = false;             // a boundary between two materials (else a material on the diagonal)
  std::string name;
  Rgb8 color;                        // its colour in the classification's pictures
};

struct AutoLhOptions {
  // Opacity per reference step, before the gradient weighting: the boundary with the densest upper
  // material gets boundaryOpacity, the one with the least dense upper material minBoundaryOpacity,
  // the others in proportion to their upper intensity. Denser is more opaque, as in the usual CT
  // presets: skin and an engine's housing stay translucent over bone and the cylinders inside.
  // A lone boundary gets boundaryOpacity; materials get it too, but are hidden.
  float boundaryOpacity = 0.6f;
  float minBoundaryOpacity = 0.06f;
  int dilation = 3;
  // Opacity by size instead (issue 13), when > 0: boundary i of w_i voxels gets boundaryOpacity *
  // (w_min / w_i)^sizeExponent, at least minBoundaryOpacity, w_min the smallest boundary's; a large
  // boundary (the outermost skin, a holder) is seen over a large area, so it is made thinner in
  // proportion, and a small inner one is not hidden behind it. 0: by upper intensity (above).
  double sizeExponent = 0;
};

// The automatic LH transfer function (thesis 4.4.5) that `lhvis analyze` writes: every cluster in
// its colour and with its name; boundary clusters visible, with an opacity that grows with the
// boundary's upper intensity; material clusters kept but invisible (switching one on shows it).
// Throws InputError("clusters", ...) when a map id has no summary or the grid is bad.
LhTransferFunction makeAutomaticLhTf(const LhGrid& grid, std::vector<int32_t> binCluster,
                                     const std::vector<LhClusterSummary>& clusters, const AutoLhOptions& options = {});

// ---------------------------------------------------------------------------------------------

using TransferFunction = std::variant<TransferFunction1D, TransferFunction2D, LhTransferFunction>;

TfKind kindOf(const TransferFunction& tf);
// "1d", "2d", "lh" (the JSON names).
const char* toString(TfKind k);

}  // namespace lhvis
