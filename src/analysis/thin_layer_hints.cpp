#include "analysis/thin_layer_hints.hpp"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <numbers>

#include <fmt/format.h>

#include "core/parallel.hpp"
#include "core/voxel_type.hpp"

namespace lhvis {

namespace {

// phi(Phi^-1(u)) for u in [0, 1] at kDensitySteps + 1 points (phi, Phi: the standard normal's
// density and distribution): across a Gaussian step of sigma s from L to H, a voxel of value
// L + (H - L) u has slope (H - L) phi(Phi^-1(u)) / s.
constexpr int kDensitySteps = 1024;
const std::vector<double>& densityAtQuantile() {
  static const std::vector<double> table = [] {
    std::vector<double> t(kDensitySteps + 1, 0.0);
    for (int i = 1; i < kDensitySteps; ++i) {
      const double u = static_cast<double>(i) / kDensitySteps;
      double lo = -10, hi = 10;  // Phi(x) = u by bisection
      for (int k = 0; k < 60; ++k) {
        const double mid = 0.5 * (lo + hi);
        (0.5 * std::erfc(-mid / std::numbers::sqrt2) < u ? lo : hi) = mid;
      }
      const double x = 0.5 * (lo + hi);
      t[static_cast<std::size_t>(i)] = std::exp(-0.5 * x * x) / std::sqrt(2 * std::numbers::pi);
    }
    return t;
  }();
  return table;
}

}  // namespace

int edgeWidthLevel(double value, const LhSample& s, float magnitude, double unit) {
  const double rise = static_cast<double>(s.high) - static_cast<double>(s.low), m = magnitude;
  if (!(rise > 0) || !(m > 0)) return 0;
  const double u = (value - s.low) / rise;
  if (!(u >= kWidthQuantiles[0] && u <= kWidthQuantiles[1])) return 0;
  const std::vector<double>& density = densityAtQuantile();
  const double at = u * kDensitySteps;
  const auto k = std::min<std::size_t>(static_cast<std::size_t>(at), kDensitySteps - 1);
  const double d = density[k] + (at - static_cast<double>(k)) * (density[k + 1] - density[k]);
  const double w = rise * d / m;
  if (!(w > 0)) return 0;
  const double level = std::floor((std::log2(w / unit) - kWidthLowestOctave) * kWidthLevelsPerOctave);
  return static_cast<int>(std::clamp(level, 0.0, static_cast<double>(kWidthLevels - 1))) + 1;
}

double medianEdgeWidth(const uint64_t* counts, double unit) {
  uint64_t n = 0;
  for (int l = 1; l <= kWidthLevels; ++l) n += counts[l];
  if (n < static_cast<uint64_t>(kMinWidthVoxels)) return 0;
  const uint64_t k = n / 2;  // the upper median's index
  uint64_t before = 0;
  for (int l = 1; l <= kWidthLevels; ++l) {
    if (k < before + counts[l]) {
      const double within = (static_cast<double>(k - before) + 0.5) / static_cast<double>(counts[l]);
      return unit * std::exp2(kWidthLowestOctave + (static_cast<double>(l - 1) + within) / kWidthLevelsPerOctave);
    }
    before += counts[l];
  }
  return 0;
}

double edgeWidthUnit(const Vec3d& spacing) { return std::min({spacing.x, spacing.y, spacing.z}); }

namespace {

// Each cluster's median from its row of counts.
std::vector<double> mediansOf(const std::vector<uint64_t>& counts, std::size_t clusters, double unit) {
  std::vector<double> widths(clusters, 0.0);
  for (std::size_t id = 0; id < clusters; ++id) widths[id] = medianEdgeWidth(counts.data() + id * kWidthRow, unit);
  return widths;
}

}  // namespace

std::vector<double> boundaryEdgeWidths(const Classification& c, const Volume& v, const GradientField& g, const LhField& lh) {
  if (!c.labelled || c.labels.empty()) return std::vector<double>(c.clusters.size(), 0.0);
  std::vector<uint64_t> counts(c.clusters.size() * kWidthRow, 0);
  const double unit = edgeWidthUnit(v.geometry().spacing);
  std::mutex merging;
  dispatchVoxelType(v.type(), [&](auto tag) {
    using T = decltype(tag);
    const T* values = v.data<T>();
    // Each block counts apart and adds its counts once (integer sums: the same for any threads).
    parallelFor(0, static_cast<int64_t>(c.labels.size()), 1 << 16, [&](int64_t b, int64_t e) {
      std::vector<uint64_t> local(counts.size(), 0);
      for (auto i = static_cast<std::size_t>(b); i < static_cast<std::size_t>(e); ++i) {
        // Label l is labelInfo[l - 1] (the holders apart and the split have labels of their own).
        const uint16_t l = c.labels[i];
        const int id = l >= 1 && l <= c.labelInfo.size() ? c.labelInfo[l - 1u].cluster : -1;
        if (id < 0 || !c.clusters[static_cast<std::size_t>(id)].boundary) continue;
        if (const int level = edgeWidthLevel(static_cast<double>(values[i]), lh.values[i], g.samples[i].magnitude, unit))
          ++local[static_cast<std::size_t>(id) * kWidthRow + static_cast<std::size_t>(level)];
      }
      std::lock_guard lock(merging);
      for (std::size_t k = 0; k < counts.size(); ++k) counts[k] += local[k];
    });
  });
  return mediansOf(counts, c.clusters.size(), unit);
}

std::vector<double> edgeWidthsFromCellCounts(const Classification& c, const std::vector<uint64_t>& cellCounts, double unit) {
  std::vector<uint64_t> counts(c.clusters.size() * kWidthRow, 0);
  for (std::size_t cell = 0; cell < c.voxelCluster.size() && (cell + 1) * kWidthRow <= cellCounts.size(); ++cell) {
    const int id = c.voxelCluster[cell];
    if (id < 0 || !c.clusters[static_cast<std::size_t>(id)].boundary) continue;
    for (std::size_t l = 1; l < kWidthRow; ++l) counts[static_cast<std::size_t>(id) * kWidthRow + l] += cellCounts[cell * kWidthRow + l];
  }
  return mediansOf(counts, c.clusters.size(), unit);
}

namespace {

// A value to a hundredth of the range: whole numbers from a range of 100 up.
double roundedToRange(double x, double range) {
  const int decimals = range > 0 ? std::clamp(static_cast<int>(std::ceil(-std::log10(range / 100))), 0, 12) : 6;
  const double scale = std::pow(10.0, decimals);
  return std::round(x * scale) / scale;
}

// thinLayerCandidates' rule; widths null: not measured.
std::vector<ThinLayerHint> candidatesOf(const Classification& c, const std::vector<double>* widths) {
  std::vector<ThinLayerHint> hints;
  const double margin = kThinLayerMargin * c.valueRange;
  auto width = [&](int id) {
    if (!widths) return 1.0;
    return id >= 0 && static_cast<std::size_t>(id) < widths->size() ? (*widths)[static_cast<std::size_t>(id)] : 0.0;
  };
  for (const ClusterInfo& wide : c.clusters) {
    if (!wide.boundary || !(width(wide.id) > 0)) continue;
    const std::optional<double> b = materialBetween(c, wide.modeLow, wide.modeHigh);
    if (!b) continue;
    // The heaviest boundary ending at B from below, and the heaviest starting at B going up.
    int below = -1, above = -1;
    for (const ClusterInfo& s : c.clusters) {
      if (!s.boundary || s.id == wide.id || !(width(s.id) > 0)) continue;
      const auto heavier = [&](int current) { return current < 0 || s.histogramWeight > c.clusters[static_cast<std::size_t>(current)].histogramWeight; };
      // A|B from A|C's low material to B, B|C from B to its high one.
      if (std::abs(s.modeHigh - *b) <= margin && std::abs(s.modeLow - wide.modeLow) <= margin && heavier(below)) below = s.id;
      if (std::abs(s.modeLow - *b) <= margin && std::abs(s.modeHigh - wide.modeHigh) <= margin && heavier(above)) above = s.id;
    }
    if (below < 0 || above < 0) continue;
    const double lighter = std::min(c.clusters[static_cast<std::size_t>(below)].histogramWeight,
                                    c.clusters[static_cast<std::size_t>(above)].histogramWeight);
    if (!(wide.histogramWeight >= kMinHintWeight * lighter)) continue;
    const double sides = widths ? 0.5 * (width(below) + width(above)) : 0.0;
    ThinLayerHint h{wide.id, below, above, *b, wide.modeLow, wide.modeHigh, widths ? width(wide.id) : 0.0, sides, {}};
    h.layer.value = roundedToRange(h.value, c.valueRange);
    h.layer.low = roundedToRange(h.low, c.valueRange);
    h.layer.high = roundedToRange(h.high, c.valueRange);
    hints.push_back(h);
  }
  return hints;
}

std::string hintReason(const Classification& c, const ThinLayerHint& h) {
  const auto name = [&](int id) { return c.clusters[static_cast<std::size_t>(id)].name; };
  return fmt::format("{} is {:.1f} times as wide as {} and {} ({:.2g} mm against {:.2g}) and runs past the value of material {}",
                     name(h.cluster), h.width / h.sidesWidth, name(h.lowSide), name(h.highSide), h.width, h.sidesWidth,
                     roundedToRange(h.value, c.valueRange));
}

}  // namespace

bool passesWidthTest(const ThinLayerHint& h) {
  return h.width >= kThinLayerWidthRatio * h.sidesWidth && h.width < kThinLayerMaxWidthRatio * h.sidesWidth;
}

std::vector<ThinLayerHint> thinLayerHints(const Classification& c, const std::vector<double>& widths) {
  std::vector<ThinLayerHint> hints = candidatesOf(c, &widths);
  std::erase_if(hints, [](const ThinLayerHint& h) { return !passesWidthTest(h); });
  return hints;
}

std::vector<ThinLayerHint> thinLayerCandidates(const Classification& c, const std::vector<double>* widths) {
  return candidatesOf(c, widths);
}

std::string thinLayerHintNote(const Classification& c, const ThinLayerHint& h) {
  return fmt::format("{}: a layer thinner than the blur? --thin-layer {} would part it", hintReason(c, h), toString(h.layer));
}

std::string appliedThinLayerNote(const Classification& c, const ThinLayerHint& h) {
  return fmt::format("{}: a layer thinner than the blur, parted as --thin-layer {} parts it (--no-thin-layer-hints: one boundary)",
                     hintReason(c, h), toString(h.layer));
}

}  // namespace lhvis
