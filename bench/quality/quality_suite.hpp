#pragma once
// The classification quality suite (issue 13): phantoms with a known answer for every voxel (which
// material it lies in, or which boundary it lies on), the methods to compare (the thesis' plain
// mean shift and lhvis' options), and the scores of a method on a case: per true boundary the
// best cluster's purity and coverage, whether it got a cluster of its own, and its share of the
// automatic transfer function's picture. docs/quality.md defines every score.
//
// The bench program bench/quality/lhvis_quality.cpp runs the whole suite; tests/test_quality.cpp
// runs small cases against fixed thresholds.
#include <cstdint>
#include <string>
#include <vector>

#include "analysis/classification.hpp"
#include "analysis/pipeline.hpp"
#include "core/phantom.hpp"
#include "core/volume.hpp"

namespace lhvis {
class Session;
}

namespace lhvis::quality {

struct QualityCase {
  std::string name;
  std::string description;
  PhantomOptions phantom;
  // A sparse bright tail: this fraction of the voxels (chosen by a counter-based hash of the seed
  // and the index) set to values spread evenly up to tailMax, far above the densest material.
  double tailFraction = 0;
  double tailMax = 0;
  // What a user who knows the specimen can tell lhvis and the data cannot (methods with
  // Method::knownLayers): the layers thinner than the blur, by their value (`--thin-layer`,
  // LhOptions::thinLayers). The thin layer's skin; none elsewhere.
  std::vector<ThinLayer> knownLayers;
};

// The suite: nested materials at three noise levels, the container, the thin layer, the junction,
// five materials, anisotropic spacing, and 8-bit, 16-bit and Hounsfield volumes with a bright
// tail. side: voxels per side (the anisotropic case has fewer slices, 2.5 times as thick).
std::vector<QualityCase> suiteCases(int side = 64);
// Cases beyond the list, run by name (lhvis_quality --cases container-tilted), not with the
// suite: the container with its holder tilted by kExtraTilt degrees about y, so that the tube's
// cross-section moves across the slices (the holder test must follow it).
inline constexpr double kExtraTilt = 10;
std::vector<QualityCase> extraCases(int side = 64);
// The one of suiteCases(side) or extraCases(side) with this name; throws InputError for an unknown one.
QualityCase suiteCase(const std::string& name, int side = 64);

// The phantom, with its tail.
Volume makeCaseVolume(const QualityCase& c);

// The known answer per voxel. A voxel lies on the boundary between its own material m (that of the
// sharp geometry at its centre, phantomMaterialAt) and the material m' of the nearest point within
// kTruthRadiusSigmas PSF sigmas (in mm; the PSF's support) whose material differs, searched along
// 128 directions at 10 distances; a voxel with no other material that close is material m. Classes: the materials first
// (0 .. materials - 1), then the boundaries that occur, as unordered pairs, in the order of their first voxel.
inline constexpr double kTruthRadiusSigmas = 3.0;
struct Truth {
  std::vector<uint8_t> label;      // per voxel, x fastest: the class
  std::vector<std::string> names;  // per class: "air", "air|tissue"
  std::vector<int64_t> voxels;     // per class
  int materials = 0;
  int classes() const { return static_cast<int>(names.size()); }
  bool isBoundary(int c) const { return c >= materials; }
};
Truth computeTruth(const PhantomOptions& phantom);

// A method: classification options (what the session clusters and how the automatic transfer
// function is made).
struct Method {
  std::string name;
  AnalysisOptions analysis;
  ClassificationOptions options;
  // The case's QualityCase::knownLayers added to analysis.lh.thinLayers: the user's one parameter.
  bool knownLayers = false;
};
// The thesis' plain method (weighted mean shift on the whole histogram at bandwidth 0.2, thin
// clusters merged, today's automatic transfer function) and lhvis' defaults.
Method thesisMethod();
Method defaultMethod();
// base renamed, with change(Method&) applied: one method of the suite's lists.
template <class Change>
Method variantOf(Method base, std::string name, Change change) {
  base.name = std::move(name);
  change(base);
  return base;
}
// Each improvement of issue 13 alone, on top of the thesis' method.
std::vector<Method> improvementMethods();

struct BoundaryScore {
  std::string name;
  int64_t voxels = 0;
  int bestLabel = 0;  // the voxel label (cluster or object) that matches it best; 0: none
  std::string bestName;
  double purity = 0;      // |best ∩ B| / |best|
  double coverage = 0;    // |best ∩ B| / |B|
  bool own = false;       // no other true boundary has the same best label
  double visibility = 0;  // its share of the picture's accumulated opacity
  // Where its voxels went: the labels holding the most of them (0: "unlabelled"), largest first,
  // with the fraction of its voxels each holds (at most four).
  std::vector<std::pair<std::string, double>> spread;
};

struct CaseResult {
  std::string caseName, method;
  int clusters = 0, boundaryClusters = 0;
  double bandwidth = 0;                // the bandwidth the classification used (fraction of the side)
  int histogramBins = 0;               // the side of the clustered histogram
  double rangeLow = 0, rangeHigh = 0;  // the intensities it spans
  std::vector<BoundaryScore> boundaries;
  double materialVisibility = 0;  // the share of the picture's opacity from material voxels
  bool allOwn() const;
  double minPurity() const;
  double minCoverage() const;
  double minVisibility() const;
};

// The session's volume must be the case's; analyses it (the session keeps the analysis, so further
// methods only re-cluster), then clusters and labels with the method, makes the automatic transfer
// function and scores it.
CaseResult evaluate(Session& session, const QualityCase& c, const Truth& truth, const Method& method);

// The visibility scores alone: the share of the accumulated opacity of axis-aligned rays (one per
// voxel column, front to back along +x, -x, +y, -y, +z, -z, one sample per voxel, the voxel's
// opacity from the transfer function's LH table times its gradient weight) contributed by the
// voxels of each class; the shares of all classes sum to 1 (all 0 when nothing is opaque).
std::vector<double> visibilityShares(Session& session, const Truth& truth);

}  // namespace lhvis::quality
