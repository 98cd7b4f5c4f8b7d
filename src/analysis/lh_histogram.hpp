#pragma once
// The LH histogram (thesis 4.4.1): counts of voxels over (F_L, F_H), its mirrored variant (4.4.2),
// the downsampled copy that mean shift clusters, and its picture.
#include <cmath>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "analysis/lh.hpp"
#include "core/canvas.hpp"
#include "core/image.hpp"

namespace lhvis {

// std::round(x) clamped to [0, bins - 1] (NaN to 0), exactly, without std::round's library call:
// this runs twice per voxel when histograms and labels are made.
inline int nearestBinClamped(double x, int bins) {
  if (!(x > 0)) return 0;
  double f = std::floor(x);
  if (x - f >= 0.5) f += 1;  // x - f is exact for x < 2^52
  return f >= bins - 1 ? bins - 1 : static_cast<int>(f);
}

// A square histogram over intensity; bin b is centred at min + b * binWidth() on both axes.
struct LhHistogram {
  int bins = 0;
  double min = 0, max = 0;        // centres of the first and last bin
  std::vector<uint32_t> counts;   // bins * bins, F_L fastest (x), F_H slower (y)

  double binWidth() const { return bins > 1 ? (max - min) / (bins - 1) : 1.0; }
  // The intensity at bin index b (fractional b allowed): bin b is centred at b. Mean shift's bin
  // coordinates put bin b's centre at b + 0.5 instead (mean_shift.hpp); intensityAt converts those.
  double center(double b) const { return min + b * binWidth(); }
  double intensityAt(double binCoordinate) const { return center(binCoordinate - 0.5); }
  // The intensities the bins cover: [min - w/2, max + w/2], bin b spanning a cell of width w (the
  // axis extent of the histogram NRRD, the LH transfer function's grid and the pictures).
  ValueRange extent() const { return {min - 0.5 * binWidth(), max + 0.5 * binWidth()}; }
  // The bin whose centre is nearest to the intensity v, clamped to the histogram (the one
  // buildLhHistogram counts v in).
  int binOf(double v) const { return nearestBinClamped((v - min) * (1.0 / binWidth()), bins); }
  uint32_t at(int l, int h) const { return counts[static_cast<std::size_t>(h) * bins + l]; }
  uint64_t total() const;
};

// One bin per intensity level for integer data with at most 1024 levels (the thesis' choice for
// 8-bit data); otherwise 1024 bins (the thesis scaled 16-bit data to 12 bits; --lh-bins overrides).
int defaultLhBins(const Volume& v);
int defaultLhBins(VoxelType type, const ValueRange& range);

// The faint tails' rule (LhOptions::tailGradientThreshold): the histograms count a tail voxel, one
// traced although its |g| is below gradientThreshold, as homogeneous, at (f, f), where the
// thresholds without tails would have put it; so the clusters are those of gradientThreshold, and
// the tails only get labels. TailValue(i): f of voxel i (index into lh.values) where it is such a
// voxel, NaN elsewhere; empty: no tails.
using TailValue = std::function<float(int64_t)>;

// The histogram buildLhHistogram counts into, without counts: bins x bins bins whose centres run
// from range.min to range.max (to range.min + 1 for a range of one value).
LhHistogram histogramShape(int bins, ValueRange range);

// Counts every voxel's (L, H) (or the mirrored pair) into bins x bins bins spanning range.
// Deterministic. Expects bins >= 2.
LhHistogram buildLhHistogram(const LhField& lh, bool mirrored, int bins, ValueRange range, const TaskContext& ctx = {},
                             const TailValue& tail = {});

// Both histograms at once, standard and mirrored (thesis 4.4.1, 4.4.2), in one pass over the
// voxels: each voxel's two bins are found once and counted in each. Equal to two
// buildLhHistogram calls; without lh.secondDerivative the mirrored one equals the standard one.
struct LhHistogramPair {
  LhHistogram standard, mirrored;
};
LhHistogramPair buildLhHistograms(const LhField& lh, int bins, ValueRange range, const TaskContext& ctx = {},
                                  const TailValue& tail = {});

// The bin index of each value, as buildLhHistogram counts it (binOf's rule), for a tight loop.
class LhBinner {
 public:
  explicit LhBinner(const LhHistogram& h) : min_(h.min), inv_(1.0 / h.binWidth()), bins_(h.bins) {}
  int operator()(float v) const { return nearestBinClamped((v - min_) * inv_, bins_); }

 private:
  double min_, inv_;
  int bins_;
};

// Merges bins: full bin b goes to floor(b * size / bins) (thesis 4.4: cluster a downsampled copy).
// Expects 2 <= size <= full.bins. The result's min/max are the centres of its first/last bins.
LhHistogram downsampleHistogram(const LhHistogram& full, int size);
// The downsampled bin of full bin b.
inline int downsampledBin(int b, int fullBins, int size) {
  return static_cast<int>(static_cast<int64_t>(b) * size / fullBins);
}

enum class HistogramColors { Gray, Viridis };

struct HistogramImageOptions {
  HistogramColors colors = HistogramColors::Viridis;
  std::string title;
  // Optional per-bin overlay colour (for clusters): called with (l, h) bin indices; nullopt keeps
  // the plain colour map. The log-count still modulates the brightness.
  std::function<std::optional<Rgb8>(int, int)> overlay;
  int maxPixels = 512;  // the image side is at most this (bins are merged or repeated to fit)
};

// The histogram as an image with log-scaled counts (thesis 4.4.1 "LH Histogram Image") and axes
// labelled by intensity: F_L to the right, F_H upward, so boundaries lie above the diagonal.
Image8 renderHistogramImage(const LhHistogram& h, const HistogramImageOptions& o);

}  // namespace lhvis
