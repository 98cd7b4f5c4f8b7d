#pragma once
// Checks shared by every reader (private to io/).
#include <filesystem>

#include "core/volume.hpp"
#include "io/volume_io.hpp"

namespace lhvis::detail {

// Throws InputError unless every side is >= 1, the voxel count fits the index type and (when
// boundByMemory: a reader that holds the volume whole) the payload fits maxVolumeBytes().
void checkDims(const std::filesystem::path& file, const Dims& dims, VoxelType type, bool boundByMemory = true);
// Throws InputError unless every spacing is finite and > 0.
void checkSpacing(const std::filesystem::path& file, const Vec3d& spacing);
// Throws InputError if a float volume holds NaN or infinite voxels.
void checkFinite(const std::filesystem::path& file, const Volume& v);
// The same for count float32 voxels of a grid of dims, the first of them voxel firstIndex (a slab
// of slices): the message names the first bad voxel's x, y, z in the whole grid.
void checkFinite(const std::filesystem::path& file, const float* data, int64_t count, const Dims& dims,
                 int64_t firstIndex);
// What readVolume checks of its path and options before it reads anything (the path exists; --raw
// names a file, --spacing only with --raw; a file is regular and readable), and what it then
// reads. Throws InputError as readVolume does (volume_io.cpp).
enum class InputKind { Raw, DicomFolder, File };
InputKind checkReadInput(const std::filesystem::path& path, const ReadOptions& options);
// readVolume's checks of a headerless raw file (volume_io.cpp): dims (against memory when
// boundByMemory), spacing, and a file size of exactly the skip plus the payload.
void checkRawFile(const std::filesystem::path& path, const RawSpec& spec, const Vec3d& spacing, bool boundByMemory);
// Reverses the bytes of each of count voxels of voxelBytes bytes (2 or 4; 1: nothing), in parallel:
// big-endian payloads into native order (volume_io.cpp).
void swapBytes(void* data, int64_t count, std::size_t voxelBytes);
// "256x256x128"
std::string dimsText(const Dims& d);

}  // namespace lhvis::detail
