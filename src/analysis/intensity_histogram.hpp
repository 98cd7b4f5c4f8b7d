#pragma once
// The 1D histogram of voxel intensities, as `lhvis info` prints it and the 1D TF editor shows it.
#include <cstdint>
#include <vector>

#include "core/volume.hpp"

namespace lhvis {

struct IntensityHistogram {
  double min = 0, max = 0;        // range covered; bin b spans [min + b w, min + (b+1) w)
  std::vector<uint64_t> counts;   // the last bin includes max
  double mean = 0;
  double binWidth() const { return counts.empty() ? 0 : (max - min) / static_cast<double>(counts.size()); }
};

// bins >= 1. Deterministic for any thread count (integer counts; the mean is summed per fixed chunk).
IntensityHistogram computeIntensityHistogram(const Volume& v, int bins);
// Adds v's voxels to counts.size() bins over range (computeIntensityHistogram's binning with
// range instead of v's own): a volume seen slab by slab gets the whole one's counts.
void addIntensityCounts(const Volume& v, const ValueRange& range, std::vector<uint64_t>& counts);

}  // namespace lhvis
