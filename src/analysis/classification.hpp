#pragma once
// The automatic classification (thesis 4.3, 4.4.3-4.4.5): mean shift on the downsampled LH
// histogram, clusters described in intensity units, a label for every voxel, optionally split into
// connected objects (thesis chapter 6), and the one click that finds a voxel's cluster.
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "analysis/components.hpp"
#include "analysis/lh.hpp"
#include "analysis/lh_histogram.hpp"
#include "analysis/mean_shift.hpp"
#include "core/progress.hpp"

namespace lhvis {

// Every parameter of the classification; the defaults are the command line's (`lhvis analyze`).
struct ClassificationOptions {
  // Mean shift's own options, except that modes closer than kModeMergeDistance bins (2, where the
  // plain mean shift's and the thesis' are 1) are one mode: the flat window of the Epanechnikov
  // kernel settles on neighbouring fixed points of one density maximum as far as 1.1 to 1.8 bins
  // apart on a plateau (aneurism's small vessels 1|165 and 1|167, headsq's skin 146|1099 and
  // 188|1088, the five materials' air|a at another noise draw), while distinct boundaries' modes
  // lie 3.9 bins apart or more on the real scans (docs/quality.md, "Modes within 2 bins").
  // `--mode-merge-distance`.
  static constexpr double kModeMergeDistance = 2.0;
  MeanShiftOptions meanShift{.modeMergeDistance = kModeMergeDistance};
  // The side of the downsampled histogram that is clustered (thesis 4.4: a 128^2 copy of the full
  // histogram), in [8, 256]; a histogram with fewer bins is clustered at its own size.
  int histogramSize = 128;
  bool mirrored = false;              // classify by the mirrored LH values (thesis 4.4.2)
  bool splitConnected = false;        // split each cluster's voxels into 26-connected objects
  int64_t minComponentVoxels = 1000;  // smaller fragments join the neighbour they touch most
  // The one rule for boundaries and materials (isBoundaryMode): a cluster whose mode has
  // |L - H| at most this fraction of the value range is a homogeneous material on the diagonal;
  // the others are boundaries between two materials.
  double diagonalFraction = 0.04;
  // The automatic transfer function's opacity by boundary size (AutoLhOptions::sizeExponent):
  // boundary i of w_i voxels is drawn with the maximal opacity times (w_min / w_i)^this. 0: by
  // the upper material's intensity (the thesis' method as lhvis first made it).
  double opacitySizeExponent = 0;
  // Balanced visibility (issue 13, tf/visibility_balance.hpp): the automatic transfer function's
  // boundary opacities are chosen so that boundary i's share of the picture's accumulated opacity
  // (axis-aligned rays through a probe of the volume, gradient weighting included) is proportional
  // to its voxel count to this power: 0.5 gives a boundary of 1% of the voxels beside one of 65%
  // about 11% of the picture. Needs the voxels (the Session and the streamed analysis have them).
  // 0: off, the opacities by intensity or size above (the thesis). The default won on the quality
  // suite (docs/quality.md).
  double visibilityExponent = 0.25;
  // Holders (issue 13, thesis chapter 6): a 26-connected object that runs through the volume (a
  // tube, a table or a plate, where a specimen lies inside; markHolders' rule in
  // classification.cpp) is a holder; the automatic picture draws holders with this factor of
  // their opacity (a label style). 1: off.
  double holderOpacity = 0.15;
  // Holders apart (issue 13), without splitConnected: every cluster keeps one label, except that
  // the holders among a boundary cluster's objects get labels of their own (after the clusters'),
  // so that a specimen's boundary with air and its holder's, one cluster by their L and H, are two
  // labels and the holder can be drawn faint (holderOpacity). A boundary cluster that is one holder
  // throughout keeps its label, marked as a holder. Materials are left alone (the automatic picture
  // does not show them), and so is a volume where every boundary runs through it (less than
  // minComponentVoxels of boundary voxels outside holders: nothing would be shown). Where no
  // boundary object runs through the volume the labels are exactly the clusters'. false: the
  // clusters' labels (the thesis).
  bool holdersApart = true;
  // Holders split at their necks (issue 13), with holdersApart or splitConnected: a specimen that
  // rests on its holder makes one 26-connected object with it where their blurred boundaries
  // touch (the container phantom at 48 voxels a side), which the holder test takes for a holder
  // throughout. A holder object whose one-voxel erosion falls into pieces of at least
  // minComponentVoxels is split among them (analysis/components.hpp's splitAtNecks), and each
  // piece is tested alone. false: the objects as connectivity gives them.
  bool splitHolderNecks = true;
  // The bandwidth chosen per data set (issue 13): mean shift runs at kStableBandwidths (fractions of
  // the side), and the bandwidth used is the middle of the widest run of consecutive ones that give
  // the same number of clusters and of boundaries and the same partition of the boundary bins (at
  // least kStablePartitionAgreement of their weight put alike as at the run's first bandwidth), of
  // those with two boundaries or more (the most stable partition; ties: the wider bandwidths; none: 0.2). Classification::chosenBandwidth and options.meanShift.bandwidth report it.
  // meanShift.bandwidth is then ignored; it needs lengthUnit FractionOfSide. false: meanShift.bandwidth.
  bool stableBandwidth = false;
  // The diagonal apart (issue 13): the bins within diagonalFraction of the diagonal (the bin
  // centre's (L, H) by isBoundaryMode's rule: the materials) are clustered alone, and the other
  // bins (the boundaries; above and below the diagonal apart, for mirrored histograms) alone, so
  // that a material's peak cannot absorb a boundary next to it. The clusters of the parts are
  // ordered together by decreasing voxel count (ties: mode y, then x), as mean shift orders its
  // own. false: the whole histogram at once (the thesis).
  bool separateDiagonal = false;
  // With separateDiagonal: the weight of each boundary bin in its mean shift run, a function of its
  // voxel count n: n (None), sqrt(n) (Sqrt) or log(1 + n) (Log), so that small boundaries are not
  // absorbed by large ones. Cluster weights (ClusterInfo::histogramWeight) stay voxel counts.
  enum class BoundaryWeighting { None, Sqrt, Log };
  BoundaryWeighting boundaryWeighting = BoundaryWeighting::None;
  // Boundary bins reclaimed (issue 13): on the whole histogram a heavy material's basin can reach
  // past a lighter boundary's mode (a material of 40% of the voxels beside a boundary of 5%: the
  // boundary's bins between its mode and the diagonal ascend to the material). A bin off the
  // diagonal (isBoundaryMode's rule at its centre) that mean shift gave to a material goes to the
  // boundary cluster whose mode is nearest to it, when that mode is nearer than the material's
  // (ties: the lower id). The modes stay, and so does every bin near the diagonal; the clusters'
  // weights, bins and boxes follow their bins. Not with separateDiagonal (its parts never mix).
  // false: mean shift's basins (the thesis).
  bool reclaimBoundaryBins = true;
  // Misplaced modes merged (issue 13): with the flat kernel's window reaching a heavy material's
  // peak, mean shift can settle between that peak and a boundary beside it, on a mode where the
  // histogram holds almost nothing, and give the boundary's near side to it (the five materials'
  // "boundary 19|31", whose voxels lie at L 18, H 66-69, under air|a's mode at 18|70). A boundary
  // cluster whose voxels' centre (its bins' centres weighted by their counts, after the reclaimed
  // bins) lies at most half as far from another boundary cluster's mode as from its own merges into
  // that cluster (the nearest such; chains followed to their end, a cycle left apart): its voxels
  // are that boundary's. The modes of the clusters that stay stay; the others are renumbered in
  // their order. Not with separateDiagonal. false: mean shift's clusters (the thesis).
  bool mergeMisplacedModes = true;
  // Material halos folded (issue 13): the larger the scan, the more of a material's own voxels
  // (L = H, at one side of its peak by the noise) mean shift gives to a cluster of their own whose
  // mode lies just off the diagonal, among the material's noise halo; named a boundary, it is
  // drawn as speckle through the material (the five materials at 128 voxels a side: "boundary
  // 57|70", 78,000 voxels inside a, 11% of the automatic picture). A boundary cluster at least
  // kHaloDiagonalShare of whose voxels lie in diagonal bins (isBoundaryMode false at the bin's
  // centre), whose voxels' centre lies within the bandwidth of a material cluster's mode, merges
  // into the nearest such material. The MRI's tissue clusters, diagonal for up to 0.68 of their
  // voxels, lie far from any material of the histogram and stay. Runs after the misplaced modes'
  // merge. Not with separateDiagonal. false: the halos stay boundaries.
  bool foldMaterialHalos = true;
  // Absorbed boundaries recovered (issue 13): the weights of the whole histogram grow with a
  // material's volume and a boundary's with its area, so the larger the scan, the more a heavy
  // material's basin reaches past a boundary beside it, until the boundary has no mode at all (the
  // five materials at 96 voxels a side: a|b and b|c inside a's and b's basins at bandwidth 0.2).
  // Mean shift then runs on each boundary part alone too (separateDiagonal's parts, counts as
  // weights); a cluster of a part whose mode lies off the diagonal by the bandwidth or more, in a
  // material's basin of the whole histogram, and between two of the whole histogram's materials
  // (its L and H each within diagonalFraction of the value range of a different material's mode)
  // becomes a boundary cluster of its own (after mean shift's), with the bins of its part's basin
  // that the whole histogram gave to materials. Runs
  // before the reclaimed bins and the merge. Not with separateDiagonal. false: mean shift's
  // clusters on the whole histogram alone (the thesis).
  bool recoverBoundaries = true;
  // With the balanced visibility (visibilityExponent > 0), two ways past its bound (issue 13;
  // tf/visibility_balance.hpp): a cluster in front of lifted ones fades below half of its
  // opacity by the largest share of a lifted cluster's opacity it absorbs (fadeOccluders: the
  // shell around a small inner boundary, not a boundary beside it), and a lifted cluster at the
  // largest opacity still short of its floor gets room, the clusters not lifted going down
  // together within their bounds (roomForCapped). false: the bound at half for every cluster, and
  // floors not reached where the opacity is at its largest.
  bool fadeOccluders = true;
  bool roomForCapped = true;
  // Every field: a session re-classifies when any of them changes.
  bool operator==(const ClassificationOptions&) const = default;
};

std::string_view toString(ClassificationOptions::BoundaryWeighting w);
// "none", "sqrt", "log"; nullopt for anything else.
std::optional<ClassificationOptions::BoundaryWeighting> parseBoundaryWeighting(std::string_view s);

// The bandwidths ClassificationOptions::stableBandwidth tries: 0.05, 0.075, ..., 0.3.
inline constexpr double kStableBandwidthFrom = 0.05, kStableBandwidthTo = 0.3, kStableBandwidthStep = 0.025;
// The share of the boundary bins' weight that must keep its cluster along a run (partitionAgreement).
// Of the nine real scans' runs of equal counts it parts one: headsq's 0.175 and 0.2 (agreement
// 0.889: the same numbers of clusters, another partition); the next lowest is bonsai's 0.25 and
// 0.275 (0.923).
inline constexpr double kStablePartitionAgreement = 0.9;

// How much of the histogram two clusterings of one grid put alike (the stable bandwidth's test of an
// unchanged partition): the clusters of a and b paired one to one, greedily by the weight they
// share (largest first; ties by the lower ids), and the weight of the bins in a pair's overlap over
// the weight of all bins. Bins without a cluster (-1) in either pair with nothing. 1: the same
// partition up to the clusters' numbering; 1 also for an empty or weightless grid.
double partitionAgreement(const std::vector<int32_t>& a, const std::vector<int32_t>& b, const std::vector<double>& weights);

// mergeMisplacedModes' choice for a clustering r of grid, boundary[k] whether cluster k is a
// boundary: per cluster the cluster it merges into (itself when it stays).
std::vector<int> misplacedModeTargets(const MeanShiftResult& r, const WeightedGrid2D& grid, const std::vector<bool>& boundary);

// foldMaterialHalos' choice for a clustering r of grid (the histogram h, its values spanning
// valueRange): per cluster the material cluster it folds into (itself when it stays).
inline constexpr double kHaloDiagonalShare = 0.75;
std::vector<int> materialHaloTargets(const MeanShiftResult& r, const WeightedGrid2D& grid, const LhHistogram& h,
                                     double valueRange, double diagonalFraction);

// The thesis' plain method (4.3, 4.4): weighted mean shift on the whole downsampled histogram at
// bandwidth 0.2 of its side, thin clusters merged, the automatic transfer function of 4.4.5 as
// lhvis first made it (no balanced visibility). `--method thesis`; the quality suite's baseline.
ClassificationOptions thesisClassificationOptions();

// Throws OptionError naming the field when an option is out of range (histogramSize outside
// [8, 256], a negative minComponentVoxels, diagonalFraction outside [0, 1), and every check of
// meanShift's options, validate(MeanShiftOptions); a boundaryWeighting other than None without
// separateDiagonal).
void validate(const ClassificationOptions& options);

// The boundary rule (thesis 4.4.3): the mode (L, H), in intensity units, lies off the diagonal by
// more than diagonalFraction of the value range. The classification, the automatic transfer
// function and the bandwidth sweep all decide by this.
inline bool isBoundaryMode(double modeLow, double modeHigh, double valueRange, double diagonalFraction) {
  return std::abs(modeHigh - modeLow) > diagonalFraction * valueRange;
}

struct ClusterInfo {
  int id = 0;                     // index in the mean shift result
  uint16_t label = 0;             // its voxels' label (id + 1) when not split
  std::string name;               // "boundary 20|100" or "material 100"
  bool boundary = false;
  double modeLow = 0, modeHigh = 0;  // the mode in intensity units (F_L, F_H)
  BinPoint modeBins;              // the mode in bin coordinates of the clustered histogram
  double histogramWeight = 0;     // voxels in its bins
  int64_t bins = 0;
  BinBox box;                     // in bins of the clustered histogram
  double lowMin = 0, lowMax = 0, highMin = 0, highMax = 0;  // the box in intensity units
  Rgb8 color;
};

// A labelled object of the voxel label map (one per cluster, or one per connected component).
struct LabelInfo {
  uint16_t label = 0;
  int cluster = -1;     // the cluster its voxels belong to
  int64_t voxels = 0;
  int64_t extent[6] = {0, -1, 0, -1, 0, -1};  // i0 i1 j0 j1 k0 k1 (inclusive), for Slicer
  std::string name;
  Rgb8 color;
  bool holder = false;  // touches two opposite faces of the volume (ClassificationOptions::holderOpacity)
};

struct Classification {
  ClassificationOptions options;  // what made it (mirrored: which LH values it classifies)
  LhHistogram histogram;          // the downsampled histogram that was clustered
  WeightedGrid2D grid;            // the same, as mean shift's input
  MeanShiftResult result;
  // The cluster of each clustered bin for a voxel: result.binCluster where the bin has one, else
  // that of the nearest bin that has one (8-neighbour steps; ties to the bin reached first in
  // index order). Only voxels the histogram does not count (the faint tails, lh_histogram.hpp)
  // land in bins without a cluster; -1 only when no bin has one.
  std::vector<int32_t> voxelCluster;
  double chosenBandwidth = 0;     // the bandwidth mean shift ran at (options.meanShift's unit)
  std::vector<ClusterInfo> clusters;
  std::vector<uint16_t> labels;      // per voxel, x fastest; 0 = no cluster (empty until labelVoxels)
  std::vector<LabelInfo> labelInfo;  // per label value >= 1, in label order
  bool labelled = false;             // labels and labelInfo are filled
  bool split = false;                // labels are 26-connected objects (options.splitConnected)
  bool holdersApart = false;         // the holders have labels of their own (options.holdersApart)
  // options.separateDiagonal: each part's grid (its bins' weights, the others' 0), mean shift
  // result and the cluster ids of its clusters (result's ids by the part's own); empty otherwise.
  // result is their union; the one click follows mean shift in the part of the clicked bin.
  struct Part {
    WeightedGrid2D grid;
    MeanShiftResult result;
    std::vector<int> clusterId;
  };
  std::vector<Part> parts;
  // options.recoverBoundaries: the boundary parts' mean shift (parts 1 and 2; part 0 empty), their
  // clusters' ids in result (-1: not recovered); empty where no boundary was recovered.
  std::vector<Part> recovered;
  double valueRange = 0;  // classifyHistogram's (the unit of options.diagonalFraction)
};

// options.recoverBoundaries: the clusters recovered (in id order; none where nothing was), and one
// line for the user naming them ("2 boundaries that materials' basins absorbed recovered: boundary
// 68|121, boundary 118|171 (--no-recover-boundaries: ...)"), empty where none was.
std::vector<int> recoveredClusters(const Classification& c);
std::string recoveredBoundariesNote(const Classification& c);

// A thin layer the data may hide between low and high (the one click's suggestion for
// LhOptions::thinLayers): the material cluster with the most voxels whose value (its mode's mean)
// lies between them by kThinLayerMargin of c.valueRange or more on both sides; none when no
// material does. headsq's air|bone paths (176 to 2164) pass the soft tissue (1106); an air|tissue
// boundary has none between. Only a suggestion: a boundary may run straight from low to high
// (engine's air|cylinder, past the housing's value).
std::optional<double> materialBetween(const Classification& c, double low, double high);

// Classification::voxelCluster's rule for a side x side map of cluster ids (-1: none).
std::vector<int32_t> nearestClusterFill(const std::vector<int32_t>& binCluster, int side);

// The weighted grid of a histogram (counts as weights).
WeightedGrid2D toGrid(const LhHistogram& h);

// Clusters the full-resolution histogram (the mirrored one when options.mirrored), downsampled to
// options.histogramSize, and describes the clusters in intensity units, without labelling voxels:
// all a transfer function needs. valueRange is the width of the volume's value range (the unit of
// diagonalFraction). Throws OptionError for bad options.
Classification classifyHistogram(const LhHistogram& full, double valueRange, const ClassificationOptions& options);

// Labels every voxel of lh by the cluster of its bin (full as given to classifyHistogram), and
// splits the clusters into 26-connected objects when the options say so. Throws InputError when
// mirrored LH values lack the second derivative, CancelledError when ctx's token is set.
void labelVoxels(Classification& c, const LhField& lh, const LhHistogram& full, const Dims& dims, const TaskContext& ctx = {});

// labelVoxels' parts for labels made slab by slab (issue 15): the label infos of the clusters (one
// label per cluster, no voxels yet), and the voxel counts and extents of slices [z0, z1) of a grid
// of dims d added to info (labels: those slices' labels, x fastest; the same sums as one pass).
std::vector<LabelInfo> clusterLabelInfo(const Classification& c);
void addLabelStats(const uint16_t* labels, const Dims& d, int64_t z0, int64_t z1, std::vector<LabelInfo>& info);
// ClassificationOptions::holdersApart on a whole volume's cluster labels (labelVoxels' rule; the
// streamed analysis calls it on the labels of its pass 3): labels and info (clusterLabelInfo's,
// with their counts) become the holders-apart ones, counts and extents included; the holders'
// labels follow the clusters' in the order of their objects' first voxels. False, leaving both
// alone, when no boundary object runs through the volume.
bool separateHolders(const Classification& c, const Dims& dims, std::span<uint16_t> labels, std::vector<LabelInfo>& info,
                     const TaskContext& ctx = {});
// Whether separateHolders can part anything, from the clusters' label infos alone (counts and
// extents): a boundary cluster spans the volume along an axis. False: it would return false.
bool mayHaveHolders(const Classification& c, const Dims& dims, const std::vector<LabelInfo>& info);

// classifyHistogram, then labelVoxels.
Classification classify(const LhField& lh, const LhHistogram& full, const Dims& dims, double valueRange,
                        const ClassificationOptions& options, const TaskContext& ctx = {});

// The clustered bin index (h * side + l) of the full-resolution bin pair (l, h) of full.
inline int clusteredBinIndex(const Classification& c, const LhHistogram& full, int l, int h) {
  return downsampledBin(h, full.bins, c.histogram.bins) * c.histogram.bins + downsampledBin(l, full.bins, c.histogram.bins);
}

// The full-resolution bin pair -> downsampled bin of an (L, H) sample.
inline int classifiedBin(const Classification& c, const LhHistogram& full, LhSample s) {
  return clusteredBinIndex(c, full, full.binOf(s.low), full.binOf(s.high));
}


// The one click (thesis 4.4.5): trace voxel (i, j, k), find its bin, follow mean shift to its
// cluster. Returns the cluster id or -1; fills trace when given.
int clusterOfVoxel(const Classification& c, const LhHistogram& full, const LhTracer& tracer, const FloatField& d2,
                   int64_t i, int64_t j, int64_t k, LhTrace* trace = nullptr);

}  // namespace lhvis
