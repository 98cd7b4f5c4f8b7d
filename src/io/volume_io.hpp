#pragma once
// Reading volumes (headerless raw; NRRD, MetaImage, NIfTI and DICOM series through ITK); writing them
// is io/writers.hpp. Every reader checks a header's claims (dimensions, type, spacing, payload size,
// memory) before it allocates, and throws InputError naming the file.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/progress.hpp"
#include "core/volume.hpp"

namespace lhvis {

enum class ByteOrder { Little, Big };

// A headerless raw file's layout: "--raw 256x256x113:uint16:big:skip=512".
struct RawSpec {
  Dims dims;
  VoxelType type = VoxelType::UInt8;
  ByteOrder order = ByteOrder::Little;
  uint64_t headerBytes = 0;  // bytes to skip at the start
};

// Parses DIMS:TYPE[:little|big][:skip=BYTES] (DIMS is XxYxZ). Throws InputError naming "--raw".
RawSpec parseRawSpec(std::string_view text);

struct ReadOptions {
  std::optional<RawSpec> raw;           // read the file as headerless raw
  std::optional<Vec3d> spacing;         // raw only: voxel spacing (default 1 1 1)
  std::string dicomSeries;              // DICOM folder with several series: the SeriesInstanceUID to read
};

// What a reader found out besides the voxels.
struct ReadReport {
  std::string format;              // "NRRD", "MetaImage", "NIfTI", "DICOM", "DICOM series", "raw"
  std::vector<std::string> notes;  // e.g. "float64 voxels converted to float32"
};

// Reads a volume. path may be a file or a DICOM folder. Reports the stage "read" to ctx (DICOM: a
// unit per file scanned and per slice read; payloads: a unit per block). Throws InputError for
// anything wrong with the input (missing, unknown format, truncated, lying header, unsupported type,
// NaN voxels, ...), CancelledError when ctx's token is set.
Volume readVolume(const std::filesystem::path& path, const ReadOptions& options = {}, ReadReport* report = nullptr,
                  const TaskContext& ctx = {});

// A float volume with several values per voxel (e.g. lh.nrrd: L and H), interleaved.
struct VectorVolume {
  Geometry geometry;
  int components = 0;
  std::vector<float> data;  // dims.count() * components floats, components fastest
};
// Reads a NRRD/MetaImage/NIfTI file with `components` float values per voxel (any numeric type is
// converted to float). Throws InputError naming the file when it is not such a file.
VectorVolume readVectorVolume(const std::filesystem::path& path, int components);

// The counts of a side x side uint32 NRRD as lhvis writes its LH histograms (writeHistogramNrrd:
// dimension 2, little endian, raw or gzip); nullopt when the file is not one of that side.
std::optional<std::vector<uint32_t>> readHistogramCounts(const std::filesystem::path& path, int side);

// The largest payload a reader accepts, in bytes: the machine's physical memory (override with the
// environment variable LHVIS_MAX_VOLUME_BYTES).
uint64_t maxVolumeBytes();

}  // namespace lhvis
