#pragma once
// Writing derived volumes and arrays (NRRD, MetaImage), atomically.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/progress.hpp"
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
  const void* data = nullptr;  // native little-endian, product(sizes) elements of voxelSize(type) bytes
  // Bytes from one element to the next in data; 0: packed (voxelSize(type)). A larger stride writes
  // one channel of an interleaved array (|g| of the gradient texels) without copying it out.
  std::size_t stride = 0;
  std::optional<Vec3d> spaceOrigin;
  std::vector<std::pair<std::string, std::string>> keyValues;  // "key:=value" lines
  std::string content;
};

// How a NRRD payload is stored. Raw is the fastest to write and to read and costs the full size;
// gzip is one standard gzip stream (large payloads: blocks compressed in parallel and joined, as
// pigz does), which 3D Slicer, ITK, teem and Python's gzip module read.
enum class NrrdEncoding { Raw, Gzip };
std::string_view toString(NrrdEncoding e);                          // "raw", "gzip"
std::optional<NrrdEncoding> parseNrrdEncoding(std::string_view s);  // the same names

struct NrrdWriteOptions {
  NrrdEncoding encoding = NrrdEncoding::Gzip;
  // Advanced by nrrdWriteSteps(array) in all while the payload is written (may be null); its
  // cancellation is checked at each step.
  ProgressStage* progress = nullptr;
};
// The progress steps writeNrrd reports for an array: one per 4 MiB block of payload, at least one.
uint64_t nrrdWriteSteps(const NrrdArray& array);

// The header writeNrrd writes for this array and encoding, up to and with the blank line that
// ends it (array.data is not used).
std::string nrrdHeaderText(const NrrdArray& array, NrrdEncoding encoding);
// Writes a NRRD file (attached header). Atomic. Throws InputError when the file cannot be written,
// CancelledError when the progress stage's token is set.
void writeNrrd(const std::filesystem::path& path, const NrrdArray& array, const NrrdWriteOptions& options);
// The same, gzip-encoded when gzip is true.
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
