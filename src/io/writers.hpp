#pragma once
// Writing derived volumes and arrays (NRRD, MetaImage), atomically.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/volume.hpp"

namespace lhvis {

// One axis of an n-dimensional NRRD array.
struct NrrdAxis {
  int64_t size = 1;
  std::string kind = "domain";          // "domain", "space", "vector", ...
  std::optional<Vec3d> spaceDirection;  // world direction * spacing (space axes only)
  std::optional<double> min, max;       // "axis mins/maxs"
  std::string centering;                // "cell", "node" or empty
  std::string label;
};

// A general NRRD array (first axis fastest). space is "left-posterior-superior" when any axis has a
// space direction.
struct NrrdArray {
  VoxelType type = VoxelType::UInt8;
  std::vector<NrrdAxis> axes;
  const void* data = nullptr;  // native little-endian, product(sizes) * voxelSize(type) bytes
  std::optional<Vec3d> spaceOrigin;
  std::vector<std::pair<std::string, std::string>> keyValues;  // "key:=value" lines
  std::string content;
};

// Writes a NRRD file (attached header), gzip-encoded when gzip is true. Atomic.
void writeNrrd(const std::filesystem::path& path, const NrrdArray& array, bool gzip = true);
// Describes voxels of this type on this grid as a NRRD array (three space axes with spacing and
// direction); data must hold geometry.dims.count() voxels and outlive the array.
NrrdArray nrrdArrayOf(const Geometry& geometry, VoxelType type, const void* data);
// The same for a volume.
NrrdArray nrrdArrayOf(const Volume& v);

// Writes a MetaImage (.mha: data attached; .mhd: data in a .raw/.zraw next to it), zlib-compressed
// when compress is true. Atomic.
void writeMetaImage(const std::filesystem::path& path, const Volume& v, bool compress = true);

// Writes by extension: .nrrd (gzip), .nhdr is not supported for writing, .mha/.mhd (compressed).
void writeVolume(const std::filesystem::path& path, const Volume& v);

}  // namespace lhvis
