#include "analysis/gradient_stats.hpp"

#include "core/error.hpp"

namespace lhvis {

double GradientStatistics::percentile(double p) const {
  LHVIS_ASSERT(p > 0 && p <= 100, "percentile {}", p);
  uint64_t total = 0;
  for (uint64_t c : histogram) total += c;
  const double target = p / 100.0 * static_cast<double>(total);
  uint64_t cumulative = 0;
  for (int i = 0; i < static_cast<int>(histogram.size()); ++i) {
    cumulative += histogram[static_cast<std::size_t>(i)];
    if (static_cast<double>(cumulative) >= target) return max * (i + 1) / kBins;
  }
  return max;
}

GradientStatistics gradientStatistics(const GradientField& g) {
  const GradientSample* s = g.samples.data();
  return magnitudeStatistics(static_cast<int64_t>(g.samples.size()), [s](int64_t i) { return s[i].magnitude; });
}

}  // namespace lhvis
