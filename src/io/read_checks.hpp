#pragma once
// Checks shared by every reader (private to io/).
#include <filesystem>

#include "core/volume.hpp"

namespace lhvis::detail {

// Throws InputError unless every side is >= 1, the voxel count fits the index type and the payload
// fits maxVolumeBytes().
void checkDims(const std::filesystem::path& file, const Dims& dims, VoxelType type);
// Throws InputError unless every spacing is finite and > 0.
void checkSpacing(const std::filesystem::path& file, const Vec3d& spacing);
// Throws InputError if a float volume holds NaN or infinite voxels.
void checkFinite(const std::filesystem::path& file, const Volume& v);
// "256x256x128"
std::string dimsText(const Dims& d);

}  // namespace lhvis::detail
