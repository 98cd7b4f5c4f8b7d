#pragma once
// The preprocessing pipeline of thesis figure 4.1 up to the LH histograms: derivatives, second
// directional derivatives, LH values, histograms. Each derived array is taken from the artifact
// store when the same input and parameters were seen before, else computed and stored.
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "analysis/gradient_stats.hpp"
#include "analysis/derivatives.hpp"
#include "analysis/lh.hpp"
#include "analysis/lh_histogram.hpp"
#include "analysis/despike.hpp"
#include "analysis/edge_width.hpp"
#include "analysis/noise.hpp"
#include "core/artifact_store.hpp"
#include "core/progress.hpp"
#include "core/volume.hpp"

namespace lhvis {

// Every parameter of the analysis (what is traced and counted); the defaults are the command
// line's. The clustering's parameters are ClassificationOptions (classification.hpp): changing
// them never traces again.
struct AnalysisOptions {
  LhOptions lh;
  int lhBins = 0;  // full-resolution bins per axis, 0 or in [8, 8192]; 0: defaultLhBins(volume)
  // A robust histogram range for data with a sparse bright (or dark) tail (issue 13): in (0, 0.5),
  // the LH histograms span the histogramPercentile- to (1 - histogramPercentile)-quantile of the
  // voxel values, widened by a tenth of that span on each side, when that keeps at most half of
  // the value range (histogramRange); values outside count in the first or last bin. 0: the whole
  // value range (the thesis, `--method thesis`). The default won on the quality suite's tails
  // (docs/quality.md); where the range does not narrow, every output is that of 0.
  double histogramPercentile = 0.001;
  // The faint tails' threshold from the noise (issue 13, analysis/noise.hpp): lh.tailGradientThreshold
  // lowered to the 0.999-quantile of the |g| that the values' measured noise gives through the
  // kernel, down to half of it; where the tails are off or the noise is not measured, nothing
  // changes. On by default: with the despike (below) it wins the five materials on the quality
  // suite at 64 voxels a side and loses no case at 48 or 96 (docs/quality.md). false: the
  // threshold as given.
  bool tailFromNoise = true;
  // Isolated voxels replaced before the derivatives (issue 13, analysis/despike.hpp): a voxel
  // beyond every one of its 26 neighbours by more than this fraction of the range the thresholds
  // are fractions of (the robust one where it narrowed) takes their median; the LH values, the
  // histograms and the labels are those of the despiked values, the ranges and the thresholds
  // those of the original. 0: off (the thesis). Where no voxel is a spike every output is that of 0.
  double despike = 0.25;
  // The derivative kernel and the faint tails' cut following the data's measured point spread
  // (issue 13, docs/quality.md "Other point spreads"): on equal spacing with the Gaussian kernel,
  // where measurePointSpread (edge_width.hpp) measures a spread s, lh.derivatives.sigma becomes
  // spreadKernelSigma(s, sigma) (widened to a blurrier spread, never narrowed) and
  // lh.tailRelativeThreshold spreadTailCut(s, cut) (raised for a sharper one); where it does not
  // (thin walls, too few edges) the options stay as given. On by default: on the quality suite it
  // meets 6 of 11 at a spread of 0.75 and 8 at 1.25 where the options as given meet 0 and 6, and
  // changes only the thin layer at 1; the real scans keep their clusters. false: as given (the
  // thesis, `--method thesis`).
  bool kernelFromSpread = true;
  // The thin layers the classification points at, applied (issue 13; docs/quality.md "Thin layer
  // hints"): where lh.thinLayers is empty, the frontends (`lhvis analyze`, `render`, `sweep`, the viewer,
  // python's analyze, the quality suite) call Session::applyThinLayerHints, which analyses again
  // with each hint's layer, as `--thin-layer` would. It is read by that call alone: the analysis
  // itself, its cache and sameOptions do not see it. On by default: on the quality suite it
  // parts the head's scalp (and changes no other case); of the nine real scans only headsq has a
  // hint. false: hints are notes (`--no-thin-layer-hints`, `--method thesis`).
  bool thinLayerHints = true;
  // false: when the LH values and the histograms both come from the store, f'' is not loaded
  // (lh.secondDerivative stays empty, no "second_derivative" timing or cache hit) for a caller
  // that loads it when it needs it (the Session: mirrored LH values, traces). Changes no result.
  bool secondDerivativeWhenCached = true;
};

struct AnalysisResult {
  // The kernel as applied: the options' with axisScale matched to the volume (lhOptionsFor).
  DerivativeOptions derivatives;
  // The faint tails' threshold as applied (AnalysisOptions::tailFromNoise; 0: no tails) and the
  // noise it came from (sigma 0, cubes 0: not measured).
  double tailThreshold = 0;
  NoiseEstimate noise;
  // AnalysisOptions::kernelFromSpread's measurement where it was asked for and applies (measured
  // or not); empty otherwise.
  std::optional<PointSpread> pointSpread;
  double tailRelativeApplied = 0;  // the faint tails' relative cut as applied (kernelFromSpread may raise it)
  int64_t spikes = 0;  // the voxels despiked (AnalysisOptions::despike)
  GradientField gradient;
  // Of gradient's |g| (the renderer's gradient weighting reads a percentile); cached with it.
  std::shared_ptr<const GradientStatistics> gradientStatistics;
  LhField lh;                    // with f'' per voxel
  LhHistogram histogram;         // full resolution, standard
  LhHistogram mirroredHistogram; // full resolution, mirrored (thesis 4.4.2)
  std::map<std::string, double> timings;  // seconds per stage: derivatives, second_derivative, lh, histogram
  std::map<std::string, bool> cacheHits;  // gradient, second_derivative, lh
  std::map<std::string, double> peakResidentMiB;  // the process' peak at the end of each stage
};

// The full-resolution histogram of the standard or the mirrored LH values.
inline const LhHistogram& fullHistogram(const AnalysisResult& r, bool mirrored) {
  return mirrored ? r.mirroredHistogram : r.histogram;
}

// The intensities the LH histograms span: the volume's value range, or its robust part
// (AnalysisOptions::histogramPercentile).
ValueRange histogramRange(const Volume& v, const AnalysisOptions& o);
// The robust range from the value range and its kRobustRangeBins-bin intensity counts
// (addIntensityCounts over full): what histogramRange returns, for a volume seen slab by slab.
inline constexpr int kRobustRangeBins = 4096;
ValueRange robustHistogramRange(const ValueRange& full, const std::vector<uint64_t>& counts, double percentile);

// AnalysisOptions::kernelFromSpread, in pieces the streamed analysis shares: whether it applies
// (asked for, the Gaussian kernel, equal spacing); the spread of v's central block (edgeWidthBlock,
// edgeWidthColumns; despiked first as the analysis despikes, with lh's threshold range); the
// kernel's sigma and the tails' cut it gives (false, lh untouched, where it was not measured; the
// kernel kept where lh names thin layers);
// and the user's note on what was applied.
bool wantsKernelFromSpread(const AnalysisOptions& o, const LhOptions& lh, const Vec3d& spacing);
PointSpread analysisPointSpread(const Volume& v, const AnalysisOptions& o, const LhOptions& lh);
bool applyKernelFromSpread(const PointSpread& s, LhOptions& lh);
// The note is empty where nothing changed (not measured, or the spread within the rule's margins).
std::string kernelFromSpreadNote(const PointSpread& s, const LhOptions& requested, const LhOptions& applied);
// The matched kernel for widths w measured on edgeWidthBlock's slices (needsEdgeWidths) and, with
// AnalysisOptions::kernelFromSpread, the tails' cut it gives (matchedTailCut): lhOptionsFor's
// first step, which the streamed analysis shares.
void applyMatchedKernel(const AnalysisOptions& o, const EdgeWidths& w, const Vec3d& spacing, LhOptions& lh);

// The tracing options the analysis uses: o.lh, with the kernel matched to the volume's edges
// (KernelUnits::Auto, edge_width.hpp's matchedKernel) and thresholdRange set to the robust
// histogram range's width when AnalysisOptions::histogramPercentile narrows the range.
// AnalysisOptions::tailFromNoise lowers lh.tailGradientThreshold to the measured noise's
// (noise.hpp's noiseTailThreshold); the second form also returns the estimate (untouched where
// the noise was not measured: tails off or tailFromNoise false) and the point spread that
// AnalysisOptions::kernelFromSpread measured (empty where it does not apply).
LhOptions lhOptionsFor(const Volume& v, const AnalysisOptions& o);
LhOptions lhOptionsFor(const Volume& v, const AnalysisOptions& o, NoiseEstimate* noise, std::optional<PointSpread>* spread = nullptr);

// The faint tails' rule for the histograms (lh_histogram.hpp's TailValue) of a volume traced with
// these options (lhOptionsFor's) and this gradient: the voxels whose |g| is below the gradient
// threshold; empty when the tails are off. Keeps pointers to v and g.
TailValue tailValue(const Volume& v, const GradientField& g, const LhOptions& traced);

// A canonical text of every parameter that affects the arrays (for the report): histogramPercentile
// only when it is not 0 (the report names it only where it narrowed the range).
std::string describeParameters(const AnalysisOptions& o);

// Throws OptionError naming the field when an option is out of range (lhBins, the Gaussian's
// sigma; LhTracer checks the tracing options).
void validate(const AnalysisOptions& o);

// The gradient (from the store when there, else computed and stored); hit reports which.
GradientField gradientCached(const Volume& v, const DerivativeOptions& o, ArtifactStore* store, const TaskContext& ctx,
                             bool* hit = nullptr);
// f'' along the gradient per voxel, likewise cached.
FloatField secondDerivativeCached(const Volume& v, const GradientField& g, const LhOptions& o, ArtifactStore* store,
                                          const TaskContext& ctx, bool* hit = nullptr);

// Runs the pipeline. store may be null (no cache). Throws OptionError for bad options,
// CancelledError when ctx's token is set.
AnalysisResult analyzeVolume(const Volume& v, const AnalysisOptions& o, ArtifactStore* store, const TaskContext& ctx = {});

// What the analysis of v with options o computes on, resolved once: the tracing options
// (lhOptionsFor, with the noise it measured) and the despiked volume (AnalysisOptions::despike),
// null where no voxel was replaced (or despike is 0): the analysis then computes on v itself.
struct AnalysedVolume {
  LhOptions traced;
  NoiseEstimate noise;
  std::optional<PointSpread> pointSpread;
  std::shared_ptr<const Volume> despiked;
  int64_t spikes = 0;
  const Volume& of(const Volume& v) const { return despiked ? *despiked : v; }
};
// The despike's threshold in intensity units for these resolved tracing options (lhOptionsFor's,
// or the streamed analysis' own, whose thresholdRange is set wherever the despike is on):
// AnalysisOptions::despike of the thresholds' range; 0 when off.
double despikeThreshold(const AnalysisOptions& o, const LhOptions& traced);
AnalysedVolume analysedVolume(const Volume& v, const AnalysisOptions& o);
// analyzeVolume with its analysedVolume(v, o) already made: the session's, which traces single
// voxels on the same values with the same options.
AnalysisResult analyzeVolume(const Volume& v, const AnalysedVolume& analysed, const AnalysisOptions& o, ArtifactStore* store,
                             const TaskContext& ctx = {});

}  // namespace lhvis
