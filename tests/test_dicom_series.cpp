// DICOM series: the reader (slices scanned and parsed in parallel) against the reference, ITK's own
// serial path as lhvis used it before (itk::GDCMSeriesFileNames to group and order the files,
// itk::ImageSeriesReader to read them), bit for bit: the same dimensions, voxel type, spacing,
// origin, direction and voxels, or the same error. On the real series in ../shared/data and on
// synthetic folders that exercise every ordering rule (position, instance number, file name), the
// geometry rules (oblique, a missing slice, all slices at one position), value conversions (rescale,
// mixed pixel types) and hostile folders (stray files, a cut file, a different slice size).
#include <algorithm>
#include <cstring>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <itkGDCMImageIO.h>
#include <itkGDCMSeriesFileNames.h>
#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkImageSeriesReader.h>
#include <itkImageSeriesWriter.h>
#include <itkMetaDataObject.h>

#include "core/parallel.hpp"
#include "core/progress.hpp"
#include "io/volume_io.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;
using test::TempDir;

// What a read gave: a volume, or the error's problem text.
struct Outcome {
  std::optional<Volume> volume;
  std::string error;
};

// The reference: lhvis' DICOM series reader before the parallel one, step by step, with ITK's
// classes alone. Errors are ITK's own texts; only whether both fail, and the problem lhvis
// reports, are compared for them (see expectSame).
template <class T>
Volume referenceTyped(const std::vector<std::string>& files, VoxelType type) {
  using Image = itk::Image<T, 3>;
  auto reader = itk::ImageSeriesReader<Image>::New();
  reader->SetImageIO(itk::GDCMImageIO::New());
  reader->SetFileNames(files);
  reader->Update();
  Image* img = reader->GetOutput();
  const auto size = img->GetLargestPossibleRegion().GetSize();
  Geometry g;
  g.dims = {static_cast<int64_t>(size[0]), static_cast<int64_t>(size[1]), static_cast<int64_t>(size[2])};
  for (unsigned i = 0; i < 3; ++i) {
    g.spacing[static_cast<int>(i)] = img->GetSpacing()[i];
    g.origin[static_cast<int>(i)] = img->GetOrigin()[i];
    for (unsigned r = 0; r < 3; ++r) g.direction.m[r][i] = img->GetDirection()[r][i];
  }
  Volume v(g, type);
  std::memcpy(v.mutableBytes(), img->GetBufferPointer(), v.byteSize());
  return v;
}

Outcome reference(const fs::path& folder, const std::string& series = "") {
  Outcome o;
  try {
    auto names = itk::GDCMSeriesFileNames::New();
    names->SetUseSeriesDetails(true);
    names->SetDirectory(folder.string());
    const auto& uids = names->GetSeriesUIDs();
    if (uids.empty()) throw std::runtime_error("holds no DICOM images");
    if (uids.size() > 1 && series.empty()) throw std::runtime_error("several series");
    const auto files = names->GetFileNames(series.empty() ? uids.front() : series);
    auto io = itk::GDCMImageIO::New();
    io->SetFileName(files.front());
    io->ReadImageInformation();
    const auto comp = io->GetComponentType();
    const VoxelType type = comp == itk::IOComponentEnum::SHORT    ? VoxelType::Int16
                           : comp == itk::IOComponentEnum::USHORT ? VoxelType::UInt16
                           : comp == itk::IOComponentEnum::UCHAR  ? VoxelType::UInt8
                           : comp == itk::IOComponentEnum::CHAR   ? VoxelType::Int8
                           : comp == itk::IOComponentEnum::INT    ? VoxelType::Int32
                           : comp == itk::IOComponentEnum::UINT   ? VoxelType::UInt32
                                                                  : VoxelType::Float32;
    o.volume = dispatchVoxelType(type, [&](auto t) { return referenceTyped<decltype(t)>(files, type); });
  } catch (const std::exception& e) {
    o.error = e.what();
  }
  return o;
}

Outcome lhvisRead(const fs::path& folder, const std::string& series = "") {
  Outcome o;
  try {
    ReadOptions ro;
    ro.dicomSeries = series;
    o.volume = readVolume(folder, ro);
  } catch (const InputError& e) {
    o.error = e.problem();
  }
  return o;
}

// Bit for bit: dims, type, every geometry double, every voxel byte.
void expectSameVolume(const Volume& got, const Volume& want, const std::string& what) {
  ASSERT_EQ(got.dims(), want.dims()) << what;
  ASSERT_EQ(got.type(), want.type()) << what;
  const Geometry &a = got.geometry(), &b = want.geometry();
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(a.spacing[i], b.spacing[i]) << what << " spacing " << i;
    EXPECT_EQ(a.origin[i], b.origin[i]) << what << " origin " << i;
    for (int r = 0; r < 3; ++r) EXPECT_EQ(a.direction.m[r][i], b.direction.m[r][i]) << what << " direction " << r << i;
  }
  EXPECT_EQ(std::memcmp(got.bytes(), want.bytes(), got.byteSize()), 0) << what << ": voxels differ";
}

// Both read the same volume, or both fail (lhvis with `error` when given).
void expectSame(const fs::path& folder, const std::string& what, const std::string& error = "") {
  const Outcome ref = reference(folder);
  for (int threads : {1, 2, 0}) {
    setThreadCount(threads);
    const Outcome got = lhvisRead(folder);
    const std::string label = what + " (" + std::to_string(threads) + " threads)";
    if (ref.volume) {
      ASSERT_TRUE(got.volume) << label << ": lhvis failed: " << got.error;
      expectSameVolume(*got.volume, *ref.volume, label);
    } else {
      EXPECT_FALSE(got.volume) << label << ": the reference failed (" << ref.error << "), lhvis read a volume";
      if (!error.empty()) {
        EXPECT_EQ(got.error, error) << label;
      }
    }
  }
  setThreadCount(0);
}

// One slice file of a synthetic series.
struct SliceSpec {
  std::string file;
  double z = 0;        // ImagePositionPatient along the normal of iop
  int instance = 1;    // InstanceNumber
  int width = 8, height = 6;
  bool unsignedPixels = false;  // uint16 instead of int16
  std::string iop = "1\\0\\0\\0\\1\\0";
  std::string slope, intercept;  // RescaleSlope, RescaleIntercept ("": none)
  int16_t base = 0;              // the first voxel's value; the others count up
  int frames = 1;                // a multi-frame file when above 1
};

constexpr const char* kStudyUid = "1.2.826.0.1.3680043.2.1125.99";
constexpr const char* kSeriesUid = "1.2.826.0.1.3680043.2.1125.7.1";

// A slice through ITK's own DICOM writer (GDCM), as test_cli_input.cpp writes its series. The
// position is z along the normal of the orientation, so an oblique series stays a stack.
template <class T>
void writeSliceTyped(const fs::path& dir, const SliceSpec& s) {
  using Image = itk::Image<T, 3>;
  using Slice = itk::Image<T, 2>;
  auto img = Image::New();
  typename Image::SizeType size;
  size[0] = static_cast<itk::SizeValueType>(s.width), size[1] = static_cast<itk::SizeValueType>(s.height), size[2] = static_cast<itk::SizeValueType>(s.frames);
  img->SetRegions(size);
  img->Allocate();
  const double spacing[3] = {0.5, 0.75, 2};
  img->SetSpacing(spacing);
  for (int i = 0; i < s.width * s.height * s.frames; ++i) img->GetBufferPointer()[i] = static_cast<T>(s.base + i * 7 % 301);
  double c[6];
  std::sscanf(s.iop.c_str(), "%lf\\%lf\\%lf\\%lf\\%lf\\%lf", &c[0], &c[1], &c[2], &c[3], &c[4], &c[5]);
  const double n[3] = {c[1] * c[5] - c[2] * c[4], c[2] * c[3] - c[0] * c[5], c[0] * c[4] - c[1] * c[3]};
  auto io = itk::GDCMImageIO::New();
  io->KeepOriginalUIDOn();
  itk::MetaDataDictionary d;
  itk::EncapsulateMetaData<std::string>(d, "0008|0060", "CT");
  itk::EncapsulateMetaData<std::string>(d, "0028|0004", "MONOCHROME2");
  itk::EncapsulateMetaData<std::string>(d, "0008|0016", "1.2.840.10008.5.1.4.1.1.2");
  itk::EncapsulateMetaData<std::string>(d, "0008|0018", std::string(kSeriesUid) + "." + std::to_string(s.instance) + "." +
                                                            std::to_string(static_cast<int>(s.z * 1000 + 100000)));
  itk::EncapsulateMetaData<std::string>(d, "0010|0010", "lhvis^test");
  itk::EncapsulateMetaData<std::string>(d, "0020|000d", kStudyUid);
  itk::EncapsulateMetaData<std::string>(d, "0020|000e", kSeriesUid);
  itk::EncapsulateMetaData<std::string>(d, "0020|0013", std::to_string(s.instance));
  itk::EncapsulateMetaData<std::string>(
      d, "0020|0032", fmt::format("{:.6f}\\{:.6f}\\{:.6f}", 10 + s.z * n[0], -20 + s.z * n[1], 30 + s.z * n[2]));
  itk::EncapsulateMetaData<std::string>(d, "0020|0037", s.iop);
  itk::EncapsulateMetaData<std::string>(d, "0028|0030", "0.5\\0.75");
  itk::EncapsulateMetaData<std::string>(d, "0018|0050", "2");
  if (!s.slope.empty()) {
    itk::EncapsulateMetaData<std::string>(d, "0028|1053", s.slope);
    itk::EncapsulateMetaData<std::string>(d, "0028|1052", s.intercept);
  }
  if (s.frames > 1) {
    // CT Image Storage has one frame per file: GDCM picks a multi-frame class itself.
    d.Erase("0008|0016");
    d.Erase("0008|0060");
    itk::EncapsulateMetaData<std::string>(d, "0028|0008", std::to_string(s.frames));
    img->SetMetaDataDictionary(d);  // the file writer hands the image's dictionary to the IO
    auto writer = itk::ImageFileWriter<Image>::New();
    writer->SetInput(img);
    writer->SetImageIO(io);
    writer->SetFileName((dir / s.file).string());
    writer->Update();
    return;
  }
  typename itk::ImageSeriesWriter<Image, Slice>::DictionaryArrayType dicts{&d};
  auto writer = itk::ImageSeriesWriter<Image, Slice>::New();
  writer->SetInput(img);
  writer->SetImageIO(io);
  writer->SetFileNames({(dir / s.file).string()});
  writer->SetMetaDataDictionaryArray(&dicts);
  writer->Update();
}

void writeSlices(const fs::path& dir, const std::vector<SliceSpec>& slices) {
  fs::create_directories(dir);
  for (const auto& s : slices) {
    if (s.unsignedPixels) writeSliceTyped<uint16_t>(dir, s);
    else writeSliceTyped<int16_t>(dir, s);
  }
}

// Replaces the first occurrence of from by to (the same length) in a file.
void patchBytes(const fs::path& file, const std::string& from, const std::string& to) {
  std::ifstream in(file, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  in.close();
  const auto at = bytes.find(from);
  ASSERT_NE(at, std::string::npos) << file;
  bytes.replace(at, from.size(), to);
  std::ofstream(file, std::ios::binary) << bytes;
}

// n slices 2 mm apart, files named in the reverse of their order in space and instance numbers
// in neither order, so that the order by position is the only right one.
std::vector<SliceSpec> shuffledStack(int n) {
  std::vector<SliceSpec> s;
  for (int i = 0; i < n; ++i) {
    SliceSpec c;
    c.file = fmt::format("s{:03d}.dcm", n - 1 - i);
    c.z = 2.0 * i;
    c.instance = (i * 7) % n + 1;
    c.base = static_cast<int16_t>(100 * i);
    s.push_back(c);
  }
  return s;
}

TEST(DicomSeries, RealSeriesBitForBit) {
  LHVIS_REQUIRE_DATA();
  expectSame(test::dataPath("vs_t1_mri_dicom/dicom"), "vs_t1_mri_dicom");
}

TEST(DicomSeries, OrderedByPositionNotNameOrInstance) {
  TempDir tmp;
  writeSlices(tmp / "s", shuffledStack(40));
  expectSame(tmp / "s", "shuffled stack");
  const Volume v = readVolume(tmp / "s");
  EXPECT_EQ(v.dims(), (Dims{8, 6, 40}));
  EXPECT_EQ(v.data<int16_t>()[0], 0) << "the slice at the lowest position comes first";
  EXPECT_EQ(v.data<int16_t>()[8 * 6 * 39], 3900);
}

TEST(DicomSeries, ObliqueOrientation) {
  TempDir tmp;
  auto s = shuffledStack(9);
  for (auto& c : s) c.iop = "0.8660254\\0.5\\0\\-0.5\\0.8660254\\0";
  writeSlices(tmp / "s", s);
  expectSame(tmp / "s", "oblique");
}

// A missing slice: ITK spreads the first-to-last distance evenly (and only warns); so must lhvis.
TEST(DicomSeries, MissingSliceKeepsItksSpacing) {
  TempDir tmp;
  auto s = shuffledStack(6);
  s.erase(s.begin() + 3);
  writeSlices(tmp / "s", s);
  expectSame(tmp / "s", "missing slice");
}

// All slices at one position: no order by position, so by InstanceNumber; without distinct
// instance numbers, by file name. The slice spacing is then ITK's default (1).
TEST(DicomSeries, SamePositionFallsBackToInstanceThenFileName) {
  TempDir tmp;
  auto s = shuffledStack(5);
  for (auto& c : s) c.z = 4;
  writeSlices(tmp / "instance", s);
  expectSame(tmp / "instance", "by instance number");
  for (auto& c : s) c.instance = 3;
  writeSlices(tmp / "name", s);
  expectSame(tmp / "name", "by file name");
}

TEST(DicomSeries, RescaleAndMixedPixelTypes) {
  TempDir tmp;
  auto s = shuffledStack(5);
  for (auto& c : s) c.unsignedPixels = true, c.slope = "1", c.intercept = "-1024";
  writeSlices(tmp / "rescaled", s);
  expectSame(tmp / "rescaled", "rescale intercept");
  // GDCM writes integer rescales only; a fractional intercept is patched into the files (same
  // length, so every offset stays).
  writeSlices(tmp / "fractional", s);
  for (const auto& c : s) patchBytes(tmp / "fractional" / c.file, "-1024 ", "0.5   ");
  expectSame(tmp / "fractional", "fractional rescale (float voxels)");
  auto m = shuffledStack(5);
  m[2].unsignedPixels = true;
  m[2].base = 30000;
  writeSlices(tmp / "mixed", m);
  expectSame(tmp / "mixed", "one uint16 slice among int16 ones");
}

TEST(DicomSeries, SingleFile) {
  TempDir tmp;
  writeSlices(tmp / "s", {shuffledStack(1)});
  expectSame(tmp / "s", "one file");
}

TEST(DicomSeries, StrayFilesAreIgnored) {
  TempDir tmp;
  writeSlices(tmp / "s", shuffledStack(7));
  std::ofstream(tmp / "s" / "notes.txt") << "not an image\n";
  std::ofstream(tmp / "s" / "empty.dcm");
  fs::create_directory(tmp / "s" / "sub");
  expectSame(tmp / "s", "stray files");
}

// A slice cut in its pixel data, and one of another size that still groups with the others
// (the size is part of the series id, so such a file makes a series of its own).
TEST(DicomSeries, HostileSlices) {
  TempDir tmp;
  for (int cut : {100, 1, 40}) {
    const fs::path dir = tmp / ("cut" + std::to_string(cut));
    writeSlices(dir, shuffledStack(6));
    const fs::path victim = dir / "s002.dcm";
    fs::resize_file(victim, fs::file_size(victim) - static_cast<uintmax_t>(cut));
    // ITK's reader reads the cut slice (its missing pixels as whatever GDCM leaves); lhvis refuses
    // it, naming the file (issue 12).
    for (int threads : {1, 2, 0}) {
      setThreadCount(threads);
      const Outcome got = lhvisRead(dir);
      EXPECT_FALSE(got.volume) << "a slice cut by " << cut << " bytes";
      EXPECT_NE(got.error.find("s002.dcm"), std::string::npos) << got.error;
      EXPECT_NE(got.error.find("truncated file"), std::string::npos) << got.error;
    }
    setThreadCount(0);
  }
  auto s = shuffledStack(6);
  s[4].width = 10;
  writeSlices(tmp / "size", s);
  const Outcome got = lhvisRead(tmp / "size");
  EXPECT_FALSE(got.volume);
  EXPECT_TRUE(got.error.starts_with("holds 2 DICOM series (")) << got.error;
}

// The photometric interpretation: MONOCHROME1 (inverted grey scale) is read as ITK reads it;
// text that is neither grey-scale term is refused before GDCM, which would match "MONOCHROME" by
// prefix as MONOCHROME1 and, for signed 12-bit pixels, abort in its inversion (a fuzz finding).
TEST(DicomSeries, PhotometricInterpretation) {
  TempDir tmp;
  auto s = shuffledStack(4);
  for (auto& c : s) c.unsignedPixels = true;
  writeSlices(tmp / "mono1", s);
  for (const auto& c : s) patchBytes(tmp / "mono1" / c.file, "MONOCHROME2", "MONOCHROME1");
  expectSame(tmp / "mono1", "MONOCHROME1");
  writeSlices(tmp / "prefix", s);
  patchBytes(tmp / "prefix" / "s001.dcm", "MONOCHROME2", std::string("MONOCHROME\0", 11));
  Outcome got = lhvisRead(tmp / "prefix");
  EXPECT_FALSE(got.volume);
  EXPECT_NE(got.error.find("s001.dcm"), std::string::npos) << got.error;
  EXPECT_NE(got.error.find("PhotometricInterpretation (0028,0004) \"MONOCHROME\"; lhvis reads grey-scale"),
            std::string::npos)
      << got.error;
  writeSlices(tmp / "palette", s);
  patchBytes(tmp / "palette" / "s002.dcm", "MONOCHROME2", "RGB        ");
  got = lhvisRead(tmp / "palette");
  EXPECT_FALSE(got.volume);
  EXPECT_NE(got.error.find("\"RGB\""), std::string::npos) << got.error;
  // Signed pixels, 12 of 16 bits stored, MONOCHROME1: GDCM's inversion would abort.
  auto signedStack = shuffledStack(3);
  writeSlices(tmp / "signed12", signedStack);
  // (0028,0101) BitsStored = 16 as GDCM writes it (implicit VR little endian: tag, 4-byte length).
  const std::string bitsStored16("\x28\x00\x01\x01\x02\x00\x00\x00\x10\x00", 10);
  const std::string bitsStored12("\x28\x00\x01\x01\x02\x00\x00\x00\x0c\x00", 10);
  for (const auto& c : signedStack) {
    patchBytes(tmp / "signed12" / c.file, "MONOCHROME2", "MONOCHROME1");
    patchBytes(tmp / "signed12" / c.file, bitsStored16, bitsStored12);
  }
  got = lhvisRead(tmp / "signed12");
  EXPECT_FALSE(got.volume);
  EXPECT_NE(got.error.find("signed 12-bit MONOCHROME1"), std::string::npos) << got.error;
}

// A multi-frame file groups with single-frame slices of its series but cannot be stacked with
// them: ITK's series reader refuses it ("Size mismatch"), wherever it lies in the order.
TEST(DicomSeries, MultiFrameFileAmongSlices) {
  TempDir tmp;
  for (int at : {0, 3}) {
    const fs::path dir = tmp / ("at" + std::to_string(at));
    auto s = shuffledStack(6);
    s[static_cast<std::size_t>(at)].frames = 3;
    s[static_cast<std::size_t>(at)].unsignedPixels = true;  // GDCM writes multi-frame words unsigned only
    writeSlices(dir, s);
    const Outcome ref = reference(dir);
    ASSERT_FALSE(ref.volume);
    const auto from = ref.error.find("Size mismatch!");
    ASSERT_NE(from, std::string::npos) << ref.error;
    const std::string itkText = ref.error.substr(from, ref.error.find('\n', from) - from);
    expectSame(dir, "a 3-frame file at " + std::to_string(at), itkText);
  }
}

// The series id lhvis names and takes with --series is the id ITK's scanner gives.
TEST(DicomSeries, SeriesIdsAreItks) {
  TempDir tmp;
  auto a = shuffledStack(3), b = shuffledStack(4);
  for (auto& c : b) c.width = 10, c.file = "b" + c.file;
  writeSlices(tmp / "s", a);
  writeSlices(tmp / "s", b);
  auto names = itk::GDCMSeriesFileNames::New();
  names->SetUseSeriesDetails(true);
  names->SetDirectory((tmp / "s").string());
  const std::vector<std::string> uids = names->GetSeriesUIDs();
  ASSERT_EQ(uids.size(), 2u);
  const Outcome both = lhvisRead(tmp / "s");
  EXPECT_EQ(both.error, fmt::format("holds 2 DICOM series ({}, {}); pick one with --series UID", uids[0], uids[1]));
  for (const auto& uid : uids) {
    const Outcome ref = reference(tmp / "s", uid);
    const Outcome got = lhvisRead(tmp / "s", uid);
    ASSERT_TRUE(ref.volume && got.volume) << uid << ": " << ref.error << got.error;
    expectSameVolume(*got.volume, *ref.volume, uid);
  }
}

// Reading reports one unit per file scanned and per slice read, and stops when cancelled.

TEST(DicomSeries, ProgressAndCancel) {
  TempDir tmp;
  writeSlices(tmp / "s", shuffledStack(12));
  test::RecordingSink sink;
  (void)readVolume(tmp / "s", {}, nullptr, TaskContext{&sink, nullptr});
  ASSERT_EQ(sink.names, std::vector<std::string>{"read"});
  EXPECT_EQ(sink.totals.front(), 24u) << "12 files scanned, 12 slices read";
  EXPECT_EQ(sink.last, 24u);
  EXPECT_EQ(sink.completions, std::vector<bool>{true});
  CancelToken cancel;
  cancel.cancel();
  EXPECT_THROW((void)readVolume(tmp / "s", {}, nullptr, TaskContext{nullptr, &cancel}), CancelledError);
}

}  // namespace
}  // namespace lhvis
