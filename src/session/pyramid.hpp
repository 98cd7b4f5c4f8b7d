#pragma once
// The multi-resolution pyramid's grids and files (issue 15): what the streamed analysis writes
// for rendering a volume that does not fit (StreamingOptions::pyramid) and `lhvis render
// --pyramid` reads.
#include <cstdint>
#include <filesystem>
#include <vector>

#include "core/volume.hpp"

namespace lhvis {

inline constexpr int64_t kPyramidSmallestVoxels = int64_t{1} << 24;  // 256^3

// The levels of a volume's pyramid: dims of level K = ceil(d / 2^K), K = 1.. until a level holds at
// most kPyramidSmallestVoxels voxels (at least one level).
std::vector<Dims> pyramidLevels(const Dims& d);
// Level K's grid: spacing 2^K times, origin at the centre of the first block.
Geometry pyramidGeometry(const Geometry& g, int level);
// The file of level K in an analysis folder: DIR/pyramid/level_K.nrrd.
std::filesystem::path pyramidFile(const std::filesystem::path& dir, int level);
// The levels an analysis folder's pyramid holds, finest first (empty when it has none).
std::vector<int> pyramidLevelsIn(const std::filesystem::path& dir);

}  // namespace lhvis
