#pragma once
// Statistics of the gradient magnitude over all voxels: its maximum and a histogram of 4096 equal
// bins over [0, max], from which percentiles are read (the LH function's gradient weighting
// normalises by one). Integer counts summed in chunk order: the same for any thread count.
//
// The analysis computes them once with the gradient and caches them beside it, so that a render
// from a warm cache does not read every gradient texel twice for two numbers.
#include <algorithm>
#include <cstdint>
#include <vector>

#include "analysis/derivatives.hpp"
#include "core/parallel.hpp"

namespace lhvis {

struct GradientStatistics {
  static constexpr int kBins = 4096;
  double max = 0;                   // the largest |g| (a float's value)
  std::vector<uint64_t> histogram;  // kBins counts: bin i holds |g| in [i, i + 1) * max / kBins
  // The p-th percentile (p in (0, 100]) to 1/kBins of the maximum: the upper edge of the bin where
  // the cumulative count reaches p% of all voxels.
  double percentile(double p) const;
};

// The statistics of magnitudeAt(i) for i in [0, count): two passes (the maximum, then the bins).
template <class MagnitudeAt>
GradientStatistics magnitudeStatistics(int64_t count, const MagnitudeAt& magnitudeAt) {
  constexpr int64_t kGrain = 1 << 18;
  const int64_t chunks = chunkCount(0, count, kGrain);
  std::vector<float> partialMax(static_cast<std::size_t>(chunks), 0.0f);
  parallelForChunks(0, count, kGrain, [&](int64_t c, int64_t b, int64_t e) {
    float m = 0;
    for (int64_t i = b; i < e; ++i) m = std::max(m, magnitudeAt(i));
    partialMax[static_cast<std::size_t>(c)] = m;
  });
  float mx = 0;
  for (float m : partialMax) mx = std::max(mx, m);
  GradientStatistics s;
  s.max = mx;
  constexpr int kBins = GradientStatistics::kBins;
  std::vector<std::vector<uint64_t>> partial(static_cast<std::size_t>(chunks));
  parallelForChunks(0, count, kGrain, [&](int64_t c, int64_t b, int64_t e) {
    std::vector<uint64_t> h(kBins, 0);
    const float scale = mx > 0 ? kBins / mx : 0.0f;
    for (int64_t i = b; i < e; ++i) {
      // Bins from the float product, clamped before the conversion (an infinite or NaN |g|, from a
      // volume made in memory, must not become an index: NaN and below 0 count in bin 0).
      const float x = magnitudeAt(i) * scale;
      const int bin = x >= static_cast<float>(kBins - 1) ? kBins - 1 : x > 0 ? static_cast<int>(x) : 0;
      ++h[static_cast<std::size_t>(bin)];
    }
    partial[static_cast<std::size_t>(c)] = std::move(h);
  });
  s.histogram.assign(kBins, 0);
  for (const auto& h : partial)
    for (int i = 0; i < kBins; ++i) s.histogram[static_cast<std::size_t>(i)] += h[static_cast<std::size_t>(i)];
  return s;
}

// Of a precomputed gradient field's |g|.
GradientStatistics gradientStatistics(const GradientField& g);

}  // namespace lhvis
