#pragma once
// ITK-backed readers (private to io/; nothing outside io includes ITK).
#include <filesystem>
#include <string>

#include "core/progress.hpp"
#include "core/volume.hpp"
#include "io/header_checks.hpp"
#include "io/volume_io.hpp"

namespace lhvis::detail {

// NRRD (.nrrd, .nhdr), MetaImage (.mha, .mhd), NIfTI (.nii, .nii.gz) or a single DICOM file.
// Reports the stage "read" to ctx where the payload is inflated by lhvis (a unit per 4 MiB of
// compressed data); throws CancelledError when ctx is cancelled.
Volume readWithItk(const std::filesystem::path& path, ReadReport& report, const TaskContext& ctx = {});
// What a NRRD, MetaImage, NIfTI or DICOM file's header says, checked as readWithItk checks it before
// it reads the voxels (the same InputErrors), except that the payload is not bounded by memory;
// no voxel is read. payload says where lhvis can read the voxels in slabs itself (io/slab_source):
// nullopt, with whyNot, for anything else (NIfTI, DICOM, float64 converted to float32, NRRD
// skips, several data files, ...). Fills report.format as readWithItk does.
struct VolumeProbe {
  Geometry geometry;
  VoxelType type = VoxelType::UInt8;
  ByteOrder byteOrder = ByteOrder::Little;  // of the payload's voxels
  std::optional<PayloadLocation> payload;
  std::string whyNot;
};
VolumeProbe probeVolume(const std::filesystem::path& path, ReadReport& report);
// A NRRD, MetaImage or NIfTI file with `components` float32 values per voxel (readVectorVolume).
VectorVolume readVectorWithItk(const std::filesystem::path& path, int components);
// A folder of DICOM slices, ordered by position, rescale slope and intercept applied: the volume
// ITK's series reader (itk::GDCMSeriesFileNames, itk::ImageSeriesReader) gives, bit for bit, with
// the files scanned and parsed on the worker threads. Reports the stage "read" to ctx (one unit per
// file scanned and per slice read); throws CancelledError when ctx is cancelled, InputError naming
// the folder for anything wrong with it.
Volume readDicomSeries(const std::filesystem::path& folder, const std::string& seriesUid, const TaskContext& ctx = {});

// The same series read slice by slice (issue 15: a series larger than memory): openDicomSeries
// scans the folder, picks the series and works out its grid and type exactly as readDicomSeries
// does (the same checks, without the memory bound), reading no pixels; readDicomSlices then reads
// files [z0, z1) into out, the bytes readDicomSeries' volume holds there (rescale applied, float
// voxels checked to be finite).
struct DicomSeriesLayout {
  std::filesystem::path folder;
  std::vector<std::string> files;  // in slice order
  Geometry geometry;
  VoxelType type = VoxelType::UInt8;
  unsigned stackingAxis = 2;       // ImageSeriesReader's moving dimension
  int64_t largest[3] = {0, 0, 0};  // the largest region's size
};
DicomSeriesLayout openDicomSeries(const std::filesystem::path& folder, const std::string& seriesUid, const TaskContext& ctx = {});
void readDicomSlices(const DicomSeriesLayout& layout, int64_t z0, int64_t z1, void* out, const TaskContext& ctx = {});

}  // namespace lhvis::detail
