#pragma once
// Reading a volume slice range by slice range, without holding it whole (issue 15: `lhvis analyze`
// of volumes larger than memory). Every slab holds exactly the bytes readVolume's volume holds
// there; tests/test_slab_io.cpp checks it for every format that streams.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

#include "core/progress.hpp"
#include "core/volume.hpp"
#include "io/volume_io.hpp"

namespace lhvis {

// A volume readable slice range by slice range.
class SlabSource {
 public:
  virtual ~SlabSource() = default;
  // Exactly what readVolume(path).geometry() gives.
  virtual const Geometry& geometry() const = 0;
  // Exactly readVolume's type.
  virtual VoxelType type() const = 0;
  // Reads slices [z0, z1) (whole slices, x fastest, native byte order: the bytes readVolume's
  // volume holds there) into out, which holds dims.x * dims.y * (z1 - z0) * voxelSize bytes.
  // Expects 0 <= z0 <= z1 <= dims.z (throws std::out_of_range otherwise). Calls may come in any
  // order; a compressed source inflates sequentially and keeps its position between calls, so
  // increasing, non-overlapping slabs cost one pass in all, a slab after a gap inflates the gap
  // into a scratch buffer, and a slab before the position restarts from the payload's start.
  // Not thread-safe (one caller at a time). Throws InputError naming the file when the payload is
  // truncated, corrupt or holds NaN or infinite float voxels (readVolume refuses those; here a
  // slab that holds one), CancelledError when ctx's token or the process' token is set.
  virtual void read(int64_t z0, int64_t z1, void* out, const TaskContext& ctx = {}) = 0;
  // How the voxels are read: "raw payload at offset 352 of big.raw", "gzip stream at offset 420 of
  // x.nrrd", "in memory".
  virtual std::string describe() const = 0;

  // Bytes of one slice.
  std::size_t sliceBytes() const {
    return static_cast<std::size_t>(geometry().dims.x * geometry().dims.y) * voxelSize(type());
  }
};

// Serves an in-memory volume (tests, and files that cannot be streamed). v must not be null.
std::unique_ptr<SlabSource> volumeSlabSource(std::shared_ptr<const Volume> v);

// Opens path for slab reading: NRRD (.nrrd attached or .nhdr detached, raw or gzip encoding, one
// data file, no byte or line skip), MetaImage (.mha/.mhd, raw or zlib-compressed, one data file,
// HeaderSize >= 0), headerless raw (options.raw), either byte order, and DICOM series (a folder:
// scanned and sorted as readVolume does, then read file by file). The header is parsed and
// checked as readVolume checks it (the same InputErrors, through the same code), except that the
// payload is not bounded by memory; a compressed MetaImage payload is inflated once here to check
// its size, as readVolume does. Layouts that cannot be streamed (NIfTI, single DICOM files, NRRD skips or
// several data files, float64 converted to float32, ...) return nullptr and set *whyNot (may be
// null) to the reason, so the caller can say "cannot be streamed: REASON" and read it whole.
// Fills report (may be null) as readVolume does. Throws InputError for a missing or invalid file.
std::unique_ptr<SlabSource> openSlabSource(const std::filesystem::path& path, const ReadOptions& options,
                                           std::string* whyNot, ReadReport* report = nullptr);

}  // namespace lhvis
