#pragma once
// Mean shift clustering of a weighted 2D grid: the (downsampled) LH histogram (thesis 3.3, 4.3).
//
// Coordinates: "bin coordinates" are continuous, bin (i, j) spans [i, i+1) x [j, j+1) and its
// centre is (i + 0.5, j + 0.5), so a value maps to bin floor(u) as in IntensityHistogram. Every
// point, mode and distance below is in these units; x is the F_L axis, y the F_H axis.
//
// Every non-empty bin is one data point weighted by its voxel count (thesis 4.3: g is evaluated
// once per bin and multiplied by the count), and gradient ascent by mean shift (Eq. 4.13) starts
// from every non-empty bin's centre. How the fast method stays exact is described at the top of
// mean_shift.cpp (and, in detail, of mean_shift_windows.cpp and mean_shift_ascent.cpp).
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include "analysis/palette.hpp"

namespace lhvis {

// The input: width x height bins, x (F_L bin) fastest, y (F_H bin); weight = voxel count of the bin.
struct WeightedGrid2D {
  int width = 0, height = 0;
  std::vector<double> weights;
};

enum class MeanShiftKernel {
  Epanechnikov,  // k(x) = 1 - x, g = 1 inside the window: weighted mean of the bins within h (Eq. 4.15, 4.16)
  Normal,        // k(x) = exp(-x/2), g proportional to exp(-x/2): Gaussian weights, no cut-off (Eq. 4.17, 4.18)
};
std::string_view toString(MeanShiftKernel k);
// "epanechnikov" (or "flat"), "normal" (or "gaussian"); nullopt for anything else.
std::optional<MeanShiftKernel> parseMeanShiftKernel(std::string_view s);

// How lengths given as options are read: as a fraction of the grid side max(width, height) (the
// thesis' "% of the histogram size") or directly in bins.
enum class LengthUnit { FractionOfSide, Bins };

struct MeanShiftOptions {
  MeanShiftKernel kernel = MeanShiftKernel::Epanechnikov;
  // The window radius h (Eq. 4.13): 0.2 of the side is the thesis' best value (5.0).
  double bandwidth = 0.2;
  // The unit of bandwidth.
  LengthUnit lengthUnit = LengthUnit::FractionOfSide;
  // An ascent has converged when one mean shift step moves less than this (bins).
  double convergenceTolerance = 1e-3;
  // At most this many mean shift steps per ascent (normal kernel: per continuous finish; its
  // lattice walk always ends, the lattice being finite). The Gaussian converges linearly.
  int maxIterations = 1000;
  // The thesis' path memo: an ascent that reaches a state whose mode is known stops there. It never
  // changes a result (the rest of an ascent is a function of its state; see mean_shift_ascent.cpp),
  // only the time.
  bool pathMemo = true;
  // Modes closer than this (bins) are one mode: separate ascents to one density maximum stop
  // within the convergence tolerance of each other, and a flat window can settle on neighbouring
  // fixed points on a plateau. The classification's default is 2 (ClassificationOptions::
  // kModeMergeDistance); 1 is the thesis' and this plain mean shift's.
  double modeMergeDistance = 1.0;
  // Thin-cluster merging (thesis 4.3, figure 4.5): a cluster whose bounding box' shortest side is
  // below this many bins merges into the cluster with the nearest mode, if that mode lies within
  // the bandwidth of its own; the lightest such cluster first, until none is left. Always in bins
  // (lengthUnit is the bandwidth's only). 0: off, the plain mean shift. The flat kernel's slivers
  // are one or two bins wide (test ThinClustersMerge...), so 3 removes them and leaves compact
  // clusters alone.
  double minClusterSide = 3.0;
  // A cluster holding less than this fraction of the grid's total weight (for the LH histogram:
  // of the voxels) merges the same way (nearest mode within the bandwidth), e.g. to fold sparse
  // noise bins into their neighbours. In [0, 1); 0: off.
  double minClusterFraction = 0.0;
  bool operator==(const MeanShiftOptions&) const = default;
};

// Throws OptionError naming the field when an option is out of range (see meanShift).
void validate(const MeanShiftOptions& options);

// The bandwidth h in bins for this grid: options.bandwidth, times max(width, height) for
// FractionOfSide. Expects a grid with positive sides.
double bandwidthInBins(const MeanShiftOptions& options, const WeightedGrid2D& grid);

struct BinPoint {
  double x = 0, y = 0;
  constexpr bool operator==(const BinPoint&) const = default;
};

// Inclusive bin index ranges.
struct BinBox {
  int minX = 0, minY = 0, maxX = -1, maxY = -1;
  int sizeX() const { return maxX - minX + 1; }
  int sizeY() const { return maxY - minY + 1; }
  constexpr bool operator==(const BinBox&) const = default;
};

struct MeanShiftCluster {
  int id = 0;              // index into MeanShiftResult::clusters
  BinPoint mode;           // the density maximum the cluster's ascents reach, in bin coordinates
  double weight = 0;       // voxels: sum of the weights of its bins
  int64_t binCount = 0;    // non-empty bins
  BinBox box;              // bounding box of its non-empty bins
  Rgb8 color;              // paletteColor(id)
  bool operator==(const MeanShiftCluster&) const = default;
};

// What the run did, for benchmarks and tuning; not part of the clustering.
struct MeanShiftStats {
  int64_t windowSums = 0;   // window sums (Eq. 4.13) evaluated at single positions, all ascents together
  int64_t terminals = 0;    // distinct places where the ascents of non-empty bins ended
  int64_t refineSteps = 0;  // normal kernel: continuous steps from the lattice terminals to the modes
};

// A distinct mode that ascents reached, and the cluster it belongs to (after merging).
struct MeanShiftMode {
  BinPoint position;
  int cluster = -1;
  bool operator==(const MeanShiftMode&) const = default;
};

struct MeanShiftResult {
  int width = 0, height = 0;
  double bandwidthBins = 0;
  // Ordered by decreasing weight, ties by mode (y, then x): the same input gives the same order.
  std::vector<MeanShiftCluster> clusters;
  // Per bin, x fastest: the cluster of each non-empty bin; -1 for empty bins.
  std::vector<int32_t> binCluster;
  // Every distinct mode reached, sorted by position (x, then y); several can form one cluster.
  std::vector<MeanShiftMode> modes;
  MeanShiftStats stats;

  // The cluster of bin (x, y), -1 if it is empty or outside the grid.
  int clusterOfBin(int x, int y) const;
};

// Mean shift clustering of the grid (thesis 4.3). Every ascent is deterministic, so the result is
// identical for any thread count and with or without the memo. Returns no clusters for a grid of
// zero total weight. Time: about O(bins h) (see mean_shift_windows.cpp); memory: a few tables of
// width x height doubles (normal kernel: about ten of them, 5 MiB at 256^2).
// Throws InputError when width or height is not in [1, 1024], weights.size() != width * height, a
// weight is negative or not finite; OptionError naming the field when an option is out of range
// (bandwidth <= 0 or a fraction above 1, tolerance <= 0, maxIterations < 1, a negative distance or
// side, a weight fraction outside [0, 1)).
MeanShiftResult meanShift(const WeightedGrid2D& grid, const MeanShiftOptions& options);

// The cluster of a point in bin coordinates (the one click of thesis 4.4.5): the cluster of the
// bin the point lies in; if that bin has none (empty or outside the grid), mean shift runs from
// the point itself, as it does from a bin, and the cluster of the distinct mode (result.modes)
// within the merge distance of where it ends is returned. That run rebuilds the window tables
// (milliseconds at 256^2). Expects the grid and options that made result (asserted on the sizes);
// returns -1 when the ascent reaches no known mode or finds no weight in its window.
// Throws InputError for a point that is not finite.
int clusterAt(const WeightedGrid2D& grid, const MeanShiftOptions& options, const MeanShiftResult& result,
              BinPoint point);

}  // namespace lhvis
