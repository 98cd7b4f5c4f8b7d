#include "analysis/intensity_histogram.hpp"

#include <algorithm>
#include <cmath>

#include "core/parallel.hpp"

namespace lhvis {

namespace {

// Counts v's voxels into counts.size() bins over r (the last bin holds r.max), and returns the sum
// of the values; integer counts, and sums per fixed chunk: the same for any thread count.
double countInto(const Volume& v, const ValueRange& r, std::vector<uint64_t>& counts) {
  const int bins = static_cast<int>(counts.size());
  LHVIS_ASSERT(bins >= 1, "bins {}", bins);
  const int64_t n = v.voxelCount();
  constexpr int64_t kGrain = 1 << 20;
  const auto chunks = static_cast<std::size_t>(chunkCount(0, n, kGrain));
  std::vector<std::vector<uint64_t>> partial(chunks);
  std::vector<double> sums(chunks, 0.0);
  const double scale = r.width() > 0 ? bins / r.width() : 0.0;
  dispatchVoxelType(v.type(), [&](auto t) {
    using T = decltype(t);
    const T* d = v.data<T>();
    parallelForChunks(0, n, kGrain, [&](int64_t c, int64_t b, int64_t e) {
      auto& local = partial[static_cast<std::size_t>(c)];
      local.assign(static_cast<std::size_t>(bins), 0);
      double s = 0;
      for (int64_t i = b; i < e; ++i) {
        const double x = static_cast<double>(d[i]);
        s += x;
        const int bin = std::min(bins - 1, static_cast<int>((x - r.min) * scale));
        ++local[static_cast<std::size_t>(bin)];
      }
      sums[static_cast<std::size_t>(c)] = s;
    });
  });
  double total = 0;
  for (std::size_t c = 0; c < chunks; ++c) {
    for (int b = 0; b < bins; ++b) counts[static_cast<std::size_t>(b)] += partial[c][static_cast<std::size_t>(b)];
    total += sums[c];
  }
  return total;
}

}  // namespace

IntensityHistogram computeIntensityHistogram(const Volume& v, int bins) {
  LHVIS_ASSERT(bins >= 1, "bins {}", bins);
  IntensityHistogram h;
  const ValueRange r = v.range();
  h.min = r.min;
  h.max = r.max;
  h.counts.assign(static_cast<std::size_t>(bins), 0);
  const double total = countInto(v, r, h.counts);
  const int64_t n = v.voxelCount();
  h.mean = n > 0 ? total / static_cast<double>(n) : 0.0;
  return h;
}

void addIntensityCounts(const Volume& v, const ValueRange& r, std::vector<uint64_t>& counts) { countInto(v, r, counts); }

}  // namespace lhvis
