#include <bit>
#include "analysis/pipeline.hpp"
#include "core/stopwatch.hpp"

#include "analysis/edge_width.hpp"
#include "analysis/intensity_histogram.hpp"
#include "analysis/noise.hpp"

#include <chrono>
#include <limits>

#include <fmt/format.h>

#include "core/hash.hpp"
#include "core/memory.hpp"
#include "core/option_check.hpp"
#include "core/parallel.hpp"

namespace lhvis {
namespace {

// Bump when an algorithm changes its output, so that old cache entries are not reused.
constexpr int kAlgorithmVersion = 2;  // 2: LH without FMA contraction (the AVX tracer)

std::string derivativeText(const DerivativeOptions& d) {
  std::string s = std::string(toString(d.kernel));
  if (d.kernel != DerivativeKernel::Gaussian) return s;
  s += fmt::format(" sigma={:.17g} radius={}", d.sigma, d.effectiveRadius());
  if (d.units == KernelUnits::Millimetres) s += " isotropic";
  // Auto with every scale 1 is the kernel in voxels, and shares its cache entries.
  if (d.units == KernelUnits::Auto && !(d.axisScale == Vec3d{1, 1, 1}))
    s += fmt::format(" axis_scale={:.17g},{:.17g},{:.17g}", d.axisScale.x, d.axisScale.y, d.axisScale.z);
  return s;
}

std::string thinLayersText(const std::vector<ThinLayer>& layers) {
  std::string s;
  for (const ThinLayer& l : layers) s += (s.empty() ? " thin_layers=" : ",") + toString(l);
  return s;
}

std::string lhText(const LhOptions& o) {
  return fmt::format("derivatives={} integrator={} step={:.17g} max_length={:.17g} gradient_threshold={:.17g} "
                     "monotonic_threshold={:.17g} rise_criterion={} rise_threshold={:.17g}",
                     derivativeText(o.derivatives), toString(o.integrator), o.step, o.maxLength, o.gradientThreshold,
                     o.monotonicThreshold, o.gradientRiseCriterion, o.gradientRiseThreshold) +
         (o.thresholdRange > 0 ? fmt::format(" threshold_range={:.17g}", o.thresholdRange) : std::string()) +
         (o.relativeGradientThreshold > 0 ? fmt::format(" relative_threshold={:.17g}", o.relativeGradientThreshold)
                                          : std::string()) +
         (o.tails() ? fmt::format(" tail_threshold={:.17g} tail_relative={:.17g}", o.tailGradientThreshold,
                                  o.tailRelativeThreshold)
                    : std::string()) +
         thinLayersText(o.thinLayers);
}

// Loads n elements stored under key into v; allocates only when the entry exists.
template <class T, class A>
bool loadVector(ArtifactStore* store, const std::string& key, std::size_t n, std::vector<T, A>& v) {
  if (!store || !store->contains(key, n * sizeof(T))) return false;
  resizeLarge(v, n);
  if (store->load(key, v.data(), n * sizeof(T))) return true;
  std::vector<T, A>().swap(v);
  return false;
}
template <class T, class A>
void storeVector(ArtifactStore* store, const std::string& key, const std::vector<T, A>& v) {
  if (store) store->store(key, v.data(), v.size() * sizeof(T));
}

std::string artifactKey(const Volume& v, const char* kind, const std::string& params) {
  return fmt::format("{}-{}-{}", kind, toHex(contentHash(v)),
                     toHex(hashString(fmt::format("v{} {} {}", kAlgorithmVersion, kind, params))));
}

}  // namespace

GradientField gradientCached(const Volume& v, const DerivativeOptions& o, ArtifactStore* store, const TaskContext& ctx,
                             bool* hit) {
  const std::string k = artifactKey(v, "gradient", derivativeText(o));
  GradientField g;
  g.dims = v.dims();
  const bool found = loadVector(store, k, static_cast<std::size_t>(v.voxelCount()), g.samples);
  if (hit) *hit = found;
  if (found) return g;
  g = computeGradient(v, o, ctx);
  storeVector(store, k, g.samples);
  return g;
}

std::shared_ptr<const GradientStatistics> gradientStatisticsCached(const Volume& v, const GradientField& g,
                                                                  const DerivativeOptions& o, ArtifactStore* store) {
  // Stored as the maximum's bits, then the bins.
  const std::string k = artifactKey(v, "gradient_stats", derivativeText(o));
  std::vector<uint64_t> stored;
  auto s = std::make_shared<GradientStatistics>();
  if (loadVector(store, k, GradientStatistics::kBins + 1, stored)) {
    s->max = std::bit_cast<double>(stored[0]);
    s->histogram.assign(stored.begin() + 1, stored.end());
    return s;
  }
  *s = gradientStatistics(g);
  stored.assign(1, std::bit_cast<uint64_t>(s->max));
  stored.insert(stored.end(), s->histogram.begin(), s->histogram.end());
  storeVector(store, k, stored);
  return s;
}

FloatField secondDerivativeCached(const Volume& v, const GradientField& g, const LhOptions& o, ArtifactStore* store,
                                          const TaskContext& ctx, bool* hit) {
  const std::string k = artifactKey(v, "d2", derivativeText(o.derivatives) + " " + std::string(toString(o.secondDerivative)));
  FloatField d2;
  const bool found = loadVector(store, k, static_cast<std::size_t>(v.voxelCount()), d2);
  if (hit) *hit = found;
  if (found) return d2;
  d2 = secondDirectionalDerivative(v, g, o.secondDerivative, o.derivatives, ctx);
  storeVector(store, k, d2);
  return d2;
}

std::string describeParameters(const AnalysisOptions& o) {
  std::string s = fmt::format("{} second_derivative={} lh_bins={}", lhText(o.lh), toString(o.lh.secondDerivative), o.lhBins);
  if (o.histogramPercentile > 0) s += fmt::format(" histogram_percentile={}", o.histogramPercentile);
  if (o.tailFromNoise && o.lh.tails()) s += " tail_from_noise=true";
  if (o.despike > 0) s += fmt::format(" despike={}", o.despike);
  if (o.kernelFromSpread) s += " kernel_from_spread=true";
  return s;
}

bool wantsKernelFromSpread(const AnalysisOptions& o, const LhOptions& lh, const Vec3d& spacing) {
  return o.kernelFromSpread && lh.derivatives.kernel == DerivativeKernel::Gaussian && spacing.x == spacing.y &&
         spacing.y == spacing.z;
}

PointSpread analysisPointSpread(const Volume& v, const AnalysisOptions& o, const LhOptions& lh) {
  // The central block (edgeWidthBlock's slices, edgeWidthColumns' columns) as a volume of its own,
  // despiked as the analysis despikes it (AnalysisOptions::despike, the same threshold), so that
  // the isolated voxels of a sparse bright tail are not its strongest edges.
  const auto [z0, z1] = edgeWidthBlock(v.dims());
  const Volume block = edgeBlockVolume(v, z0, z1);
  const double range = lh.thresholdRange > 0 ? lh.thresholdRange : v.range().width();
  if (std::optional<Volume> d = despiked(block, o.despike > 0 ? o.despike * range : 0)) return measurePointSpread(*d, 0, d->dims().z);
  return measurePointSpread(block, 0, block.dims().z);
}

bool applyKernelFromSpread(const PointSpread& s, LhOptions& lh) {
  if (!s.measured()) return false;
  // A layer the user names (--thin-layer) is one the blur joins to its neighbour's edge: the
  // strongest edges' width is then the layer's as much as the point spread's, and a wider kernel
  // blurs the layer further (the thin layer of 2 to 3 voxels with its value given: purity 0.89
  // against 0.96-0.98; docs/quality.md, "Thin layers of other thicknesses"). The kernel stays.
  if (lh.thinLayers.empty()) lh.derivatives.sigma = spreadKernelSigma(s.sigma, lh.derivatives.sigma);
  lh.tailRelativeThreshold = spreadTailCut(s.sigma, lh.tailRelativeThreshold);
  return true;
}

std::string kernelFromSpreadNote(const PointSpread& s, const LhOptions& requested, const LhOptions& applied) {
  const double k0 = requested.derivatives.sigma, k1 = applied.derivatives.sigma;
  const double c0 = requested.tailRelativeThreshold, c1 = applied.tailRelativeThreshold;
  if (!s.measured() || (k0 == k1 && c0 == c1)) return {};
  std::string what;
  if (k1 != k0) what = fmt::format("the derivative kernel's sigma {:.3g} voxels", k1);
  if (c1 != c0 && applied.tails()) what += fmt::format("{}the faint tails' cut {:.3g}", what.empty() ? "" : " and ", c1);
  if (what.empty()) return {};
  return fmt::format("{}, following the measured point spread of {:.2f} voxels (--no-kernel-from-spread: {:.3g} and {:.3g})", what,
                     s.sigma, k0, c0);
}

void applyMatchedKernel(const AnalysisOptions& o, const EdgeWidths& w, const Vec3d& spacing, LhOptions& lh) {
  lh.derivatives = matchedKernel(lh.derivatives, spacing, w);
  if (o.kernelFromSpread) lh.tailRelativeThreshold = matchedTailCut(w, lh.derivatives, lh.tailRelativeThreshold);
}

LhOptions lhOptionsFor(const Volume& v, const AnalysisOptions& o) { return lhOptionsFor(v, o, nullptr); }

LhOptions lhOptionsFor(const Volume& v, const AnalysisOptions& o, NoiseEstimate* noise, std::optional<PointSpread>* spread) {
  LhOptions lh = o.lh;
  if (needsEdgeWidths(lh.derivatives, v.geometry().spacing)) {
    const auto [z0, z1] = edgeWidthBlock(v.dims());
    applyMatchedKernel(o, measureEdgeWidths(v, z0, z1), v.geometry().spacing, lh);
  }
  if (o.histogramPercentile > 0 && lh.thresholdRange <= 0) {
    const ValueRange r = histogramRange(v, o);
    if (r.width() < v.range().width()) lh.thresholdRange = r.width();
  }
  if (wantsKernelFromSpread(o, lh, v.geometry().spacing)) {
    const PointSpread s = analysisPointSpread(v, o, lh);
    applyKernelFromSpread(s, lh);
    if (spread) *spread = s;
  }
  if (o.tailFromNoise && lh.tails()) {
    const NoiseEstimate e = estimateNoise(v);
    lh.tailGradientThreshold =
        noiseTailThreshold(lh, e, lh.thresholdRange > 0 ? lh.thresholdRange : v.range().width(), v.geometry().spacing);
    if (noise) *noise = e;
  }
  // The thresholds are fractions of the original values' range, whatever the despike leaves.
  if (o.despike > 0 && lh.thresholdRange <= 0) lh.thresholdRange = v.range().width();
  // A thin layer's missing sides: from the histogram's range (a sparse bright tail does not widen it).
  if (!lh.thinLayers.empty()) {
    const ValueRange r = histogramRange(v, o);
    lh.thinLayers = resolveThinLayers(std::move(lh.thinLayers), r.width());
  }
  return lh;
}

TailValue tailValue(const Volume& v, const GradientField& g, const LhOptions& traced) {
  if (!traced.tails()) return {};
  const float below = lhThresholds(traced, v).gradient;
  const GradientSample* gs = g.samples.data();
  return dispatchVoxelType(v.type(), [&](auto tag) -> TailValue {
    using T = decltype(tag);
    const T* values = v.data<T>();
    return [values, gs, below](int64_t i) {
      return gs[i].magnitude < below ? static_cast<float>(values[i]) : std::numeric_limits<float>::quiet_NaN();
    };
  });
}

ValueRange histogramRange(const Volume& v, const AnalysisOptions& o) {
  const ValueRange full = v.range();
  if (o.histogramPercentile <= 0 || !(full.max > full.min)) return full;
  // Quantiles of the voxel values to 1/4096 of the range: a tail of a few outliers spreads over
  // many bins, each nearly empty, while the materials fill a few.
  const IntensityHistogram ih = computeIntensityHistogram(v, kRobustRangeBins);
  return robustHistogramRange(full, ih.counts, o.histogramPercentile);
}

ValueRange robustHistogramRange(const ValueRange& full, const std::vector<uint64_t>& counts, double percentile) {
  const int kBins = static_cast<int>(counts.size());
  const double binWidth = (full.max - full.min) / static_cast<double>(kBins);
  uint64_t total = 0;
  for (uint64_t n : counts) total += n;
  auto quantile = [&](double q, bool upper) {
    const double target = q * static_cast<double>(total);
    uint64_t sum = 0;
    for (int b = 0; b < kBins; ++b) {
      sum += counts[static_cast<std::size_t>(b)];
      if (static_cast<double>(sum) >= target && sum > 0) return full.min + (b + (upper ? 1 : 0)) * binWidth;
    }
    return full.max;
  };
  const double lo = quantile(percentile, false), hi = quantile(1.0 - percentile, true);
  const double margin = 0.1 * (hi - lo);
  const ValueRange robust{std::max(full.min, lo - margin), std::min(full.max, hi + margin)};
  if (!(robust.max > robust.min) || robust.width() > 0.5 * full.width()) return full;
  return robust;
}

void validate(const AnalysisOptions& o) {
  validate(o.lh);
  if (o.lhBins != 0) optcheck::integer("AnalysisOptions.lhBins", o.lhBins, 8, 8192, "bins per axis (0: automatic)");
  if (!(o.histogramPercentile >= 0 && o.histogramPercentile < 0.5))
    throw OptionError("AnalysisOptions.histogramPercentile", fmt::format("{} must be a fraction in [0, 0.5)", o.histogramPercentile));
  optcheck::real("AnalysisOptions.despike", o.despike, 0, 1, "(fraction of the range; 0: off)");
}

double despikeThreshold(const AnalysisOptions& o, const LhOptions& traced) {
  return o.despike > 0 ? o.despike * traced.thresholdRange : 0;
}

AnalysedVolume analysedVolume(const Volume& v, const AnalysisOptions& o) {
  AnalysedVolume a;
  a.traced = lhOptionsFor(v, o, &a.noise, &a.pointSpread);
  if (std::optional<Volume> d = despiked(v, despikeThreshold(o, a.traced), &a.spikes))
    a.despiked = std::make_shared<const Volume>(std::move(*d));
  return a;
}

AnalysisResult analyzeVolume(const Volume& v, const AnalysisOptions& options, ArtifactStore* store, const TaskContext& ctx) {
  validate(options);
  if (auto problem = valueScaleProblem(v)) throw InputError("volume", *problem);
  return analyzeVolume(v, analysedVolume(v, options), options, store, ctx);
}

AnalysisResult analyzeVolume(const Volume& raw, const AnalysedVolume& analysed, const AnalysisOptions& options, ArtifactStore* store,
                             const TaskContext& ctx) {
  validate(options);
  // The session checks first, naming the file; every other caller of the library is checked here.
  if (auto problem = valueScaleProblem(raw)) throw InputError("volume", *problem);
  AnalysisOptions o = options;
  AnalysisResult r;
  o.lh = analysed.traced;
  r.noise = analysed.noise;
  r.pointSpread = analysed.pointSpread;
  r.tailRelativeApplied = o.lh.tailRelativeThreshold;
  r.derivatives = o.lh.derivatives;
  r.tailThreshold = o.lh.tails() ? o.lh.tailGradientThreshold : 0;
  r.spikes = analysed.spikes;
  // The ranges, the bins and the thresholds (above) from the original values; everything per voxel
  // from the despiked ones, which the cache keys hash.
  const Volume& v = analysed.of(raw);
  const std::size_t n = static_cast<std::size_t>(v.voxelCount());
  {
    Stopwatch sw;
    bool hit = false;
    r.gradient = gradientCached(v, o.lh.derivatives, store, ctx, &hit);
    r.cacheHits["gradient"] = hit;
    r.gradientStatistics = gradientStatisticsCached(v, r.gradient, o.lh.derivatives, store);
    r.timings["derivatives"] = sw.seconds();
    r.peakResidentMiB["derivatives"] = peakResidentMiB();
  }
  const int bins = o.lhBins > 0 ? o.lhBins : defaultLhBins(raw);
  const std::size_t cells = static_cast<std::size_t>(bins) * bins;
  const std::string lhKey = artifactKey(v, "lh", lhText(o.lh));
  // Both histograms are small (2 x bins^2 counts) and cost a pass over every voxel: cached too.
  const ValueRange range = histogramRange(raw, o);
  std::string histogramText = fmt::format("{} second_derivative={} bins={}", lhText(o.lh), toString(o.lh.secondDerivative), bins);
  // The whole value range is a function of the volume (in the key already); a robust one, or the
  // original's of a despiked volume, is named.
  if (range.min != v.range().min || range.max != v.range().max) histogramText += fmt::format(" range={},{}", range.min, range.max);
  const std::string histogramsKey = artifactKey(v, "histograms", histogramText);
  // f'' is needed to trace and to bin the mirrored histogram; with both cached, only on request.
  const bool needD2 = o.secondDerivativeWhenCached || !store || !store->contains(lhKey, n * sizeof(LhSample)) ||
                      !store->contains(histogramsKey, 2 * cells * sizeof(uint32_t));
  FloatField d2;
  bool haveD2 = false;
  auto loadD2 = [&](FloatField& into) {
    Stopwatch sw;
    bool hit = false;
    into = secondDerivativeCached(v, r.gradient, o.lh, store, ctx, &hit);
    haveD2 = true;
    r.cacheHits["second_derivative"] = hit;
    r.timings["second_derivative"] = sw.seconds();
    r.peakResidentMiB["second_derivative"] = peakResidentMiB();
  };
  if (needD2) loadD2(d2);
  {
    Stopwatch sw;
    const std::string& k = lhKey;
    LhValues values;
    r.cacheHits["lh"] = loadVector(store, k, n, values);
    if (r.cacheHits["lh"]) {
      r.lh.dims = v.dims();
      r.lh.values = std::move(values);
      r.lh.secondDerivative = std::move(d2);
    } else {
      if (!haveD2) loadD2(d2);  // an entry that was there but failed its check
      r.lh = computeLh(v, r.gradient, o.lh, std::move(d2), ctx);
      storeVector(store, k, r.lh.values);
    }
    r.timings["lh"] = sw.seconds();
    r.peakResidentMiB["lh"] = peakResidentMiB();
  }
  {
    Stopwatch sw;
    const std::string& k = histogramsKey;
    std::vector<uint32_t> both;
    r.cacheHits["histogram"] = loadVector(store, k, 2 * cells, both);
    if (r.cacheHits["histogram"]) {
      r.histogram = r.mirroredHistogram = histogramShape(bins, range);
      r.histogram.counts.assign(both.begin(), both.begin() + static_cast<std::ptrdiff_t>(cells));
      r.mirroredHistogram.counts.assign(both.begin() + static_cast<std::ptrdiff_t>(cells), both.end());
    } else {
      if (!haveD2) loadD2(r.lh.secondDerivative);
      LhHistogramPair pair = buildLhHistograms(r.lh, bins, range, ctx, tailValue(v, r.gradient, o.lh));
      r.histogram = std::move(pair.standard);
      r.mirroredHistogram = std::move(pair.mirrored);
      both = r.histogram.counts;
      both.insert(both.end(), r.mirroredHistogram.counts.begin(), r.mirroredHistogram.counts.end());
      storeVector(store, k, both);
    }
    r.timings["histogram"] = sw.seconds();
    r.peakResidentMiB["histogram"] = peakResidentMiB();
  }
  return r;
}

}  // namespace lhvis
