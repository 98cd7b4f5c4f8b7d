#pragma once
// Thin layers the automatic classification can point at without a click (issue 13,
// docs/quality.md "Thin layer hints"). A layer thinner than the blur between materials A and C
// (headsq's skin, one voxel of 3.2 mm between air and bone) leaves no LH value of its own: the
// paths run from A straight to C, one boundary cluster A|C. But where the same scan also holds
// the layer's material B in bulk, with boundaries A|B and B|C of its own, two things tell the
// thin layer from a boundary that really runs from A to C (engine's air|cylinder, past the
// housing's value): B's value lies between A|C's L and H (materialBetween), and A|C's edge is wider
// than B's two boundaries, since two edges closer than the blur read as one of about
// sigma exp(t^2 / (8 sigma^2)) for a layer of t (the midway value; 1.65 sigma at the resolution
// limit t = 2 sigma). The hint is what `--thin-layer B:L:H` would say; Session::applyThinLayerHints
// applies it (on by default: AnalysisOptions::thinLayerHints).
#include <optional>
#include <string>
#include <vector>

#include "analysis/classification.hpp"
#include "analysis/derivatives.hpp"
#include "analysis/lh.hpp"
#include "core/volume.hpp"

namespace lhvis {

// A boundary's edge width over the widths of the boundaries to the material between: at or
// above this, a thin layer. The nine real scans' boundaries that run past a material with both
// its sides: headsq's air|bone 1.77 (the skin), engine's air|cylinder 1.11, tooth's
// background|enamel 0.93; the junction phantom's air|bone 1.00.
inline constexpr double kThinLayerWidthRatio = 1.5;
// ... and below this: two edges closer than the blur read as one at most about twice as wide as
// either (the midway value's sigma exp(t^2 / (8 sigma^2)) is 1.65 sigma at t = 2 sigma, where
// they begin to resolve), so a boundary far wider is no blurred step at all: the five materials'
// ball of d at 48 voxels a side, two voxels across, whose paths stop short of d's value (68|180,
// "10.7 times as wide" as a|b and b|c).
inline constexpr double kThinLayerMaxWidthRatio = 3;
// Too few voxels measured: a cluster's width is not measured.
inline constexpr int64_t kMinWidthVoxels = 20;
// The voxels measured: those whose own value f lies this far up their own rise from F_L to F_H
// (u = (f - F_L) / (F_H - F_L); within 0.84 sigma of the edge's middle, where the noise weighs
// least against the slope).
inline constexpr double kWidthQuantiles[2] = {0.2, 0.8};
// A boundary much lighter than its sides (a few stray paths from A to C) gives no hint: its
// voxels at least this fraction of the lighter side's.
inline constexpr double kMinHintWeight = 0.1;

// The widths are counted by level, so that the analysis in slabs, which keeps no label map, takes
// the same medians from counts per histogram cell: kWidthLevels levels, kWidthLevelsPerOctave to
// an octave, from 1/8 of the unit (the smallest spacing, mm) up; samples beyond either end count
// in the end levels.
inline constexpr int kWidthLevels = 128;
inline constexpr int kWidthLevelsPerOctave = 16;
inline constexpr int kWidthLowestOctave = -3;
// One cluster's (or histogram cell's) counts: levels 1 to kWidthLevels, index 0 unused.
inline constexpr std::size_t kWidthRow = kWidthLevels + 1;
// One voxel's sample (boundaryEdgeWidths' rule): its level, 1 to kWidthLevels, or 0 for none (no
// rise, no gradient, or its value outside kWidthQuantiles of its rise). value: the voxel's own
// value in the volume as read (not despiked); magnitude: the analysis' |g| (per mm).
int edgeWidthLevel(double value, const LhSample& s, float magnitude, double unit);
// The median of counts[1..kWidthLevels] (counts[0] unused), interpolated within its level on the
// log scale (the grouped median of the sample at index n / 2); 0 below kMinWidthVoxels samples.
double medianEdgeWidth(const uint64_t* counts, double unit);
// The smallest spacing: the widths' unit.
double edgeWidthUnit(const Vec3d& spacing);

// Each boundary cluster's edge width in mm (0: a material, or not measured): the median over its
// voxels of the sigma of the Gaussian-blurred step (thesis 2.3's boundary model) from F_L to F_H
// that has the voxel's value with its slope: (F_H - F_L) phi(Phi^-1(u)) / |g|, u as above (at the
// middle, u = 1/2: (F_H - F_L) / (sqrt(2 pi) |g|)). Exact for every voxel of such a step wherever
// the samples fall on it (to the levels' interpolation, well under 1%). Needs c.labels
// (labelVoxels). Deterministic.
std::vector<double> boundaryEdgeWidths(const Classification& c, const Volume& v, const GradientField& g, const LhField& lh);
// The same from counts per clustered histogram cell (side^2 cells of kWidthLevels + 1 counts each,
// a voxel counted in its cell as labelVoxels bins it): each cluster's the sum of its cells'
// (c.voxelCluster), so the analysis in slabs gets boundaryEdgeWidths' numbers.
std::vector<double> edgeWidthsFromCellCounts(const Classification& c, const std::vector<uint64_t>& cellCounts, double unit);

struct ThinLayerHint {
  int cluster = -1;             // the wide boundary A|C
  int lowSide = -1, highSide = -1;  // the boundaries A|B and B|C
  double value = 0;             // B: the material's value
  double low = 0, high = 0;     // A|C's mode: the layer's sides
  double width = 0, sidesWidth = 0;  // mm: A|C's edge width, the mean of its two sides'
  // What `--thin-layer` would say: value, low and high to a hundredth of the value range (whole
  // numbers on headsq's 0-3926, the same text the notes show).
  ThinLayer layer;
};

// The hints of one classification, given boundaryEdgeWidths: a boundary cluster whose L and H a
// material B lies between (materialBetween), with boundary clusters A|B and B|C (modes whose ends
// lie within kThinLayerMargin of the range of A|C's low value and B's, and of B's and A|C's high
// value; the heaviest of each), itself at least kMinHintWeight of the lighter one's voxels, and an
// edge kThinLayerWidthRatio times as wide as their mean or more, but less than
// kThinLayerMaxWidthRatio times. In cluster order.
std::vector<ThinLayerHint> thinLayerHints(const Classification& c, const std::vector<double>& widths);
// The same rule without the width test: the boundaries that could give a hint. Without widths (no
// labels needed) width and sidesWidth are 0, and empty means thinLayerHints is empty whatever the
// widths; with them, the measured ones with their widths (thinLayerHints: those that pass).
std::vector<ThinLayerHint> thinLayerCandidates(const Classification& c, const std::vector<double>* widths = nullptr);
// The width test: kThinLayerWidthRatio to kThinLayerMaxWidthRatio times as wide as its sides.
bool passesWidthTest(const ThinLayerHint& h);

// One line for the user ("boundary 176|2164 is 1.9 times as wide as the boundaries beside it and
// runs past material 1106: a layer thinner than the blur? --thin-layer 1106:176:2164 parts it").
std::string thinLayerHintNote(const Classification& c, const ThinLayerHint& h);
// The same for a hint applied (AnalysisOptions::thinLayerHints): "... runs past the value of
// material 1106: a layer thinner than the blur, parted as --thin-layer 1106:176:2164 parts it
// (--no-thin-layer-hints: one boundary)".
std::string appliedThinLayerNote(const Classification& c, const ThinLayerHint& h);

}  // namespace lhvis
