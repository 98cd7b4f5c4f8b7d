// Every reader on the real data sets in ../shared/data, against what each folder's INFO.txt states
// (dimensions, voxel type, spacing, value range, mean), and the headerless raw path against the
// detached NRRD headers that describe the same .raw files.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <itkGDCMImageIO.h>
#include <zlib.h>

#include "io/volume_io.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;
using test::dataPath;

struct DataSet {
  std::string name;    // test name suffix
  std::string file;    // relative to ../shared/data
  std::string format;  // ReadReport::format
  Dims dims;
  VoxelType type;
  Vec3d spacing;
  // Spacing tolerance: exact decimal values in a text header parse to the same double (1e-12), but
  // NIfTI stores float32 (0.88f differs from 0.88 by 5e-9), FLAIR's spacing is the length of
  // oblique unit vectors printed to 17 digits, and DICOM's slice spacing is a difference of
  // positions printed to about 10 digits.
  double spacingTol;
  ValueRange range;
  double mean;     // INFO.txt's mean; NaN where INFO.txt gives none
  double meanTol;  // one unit in the last digit INFO.txt prints (it rounds, and LIDC2's is 0.006 off)
  std::string rawSpec;  // for the .raw files with a detached .nhdr: the same layout as --raw
};

constexpr double kNoMean = std::numeric_limits<double>::quiet_NaN();

const std::vector<DataSet>& dataSets() {
  static const std::vector<DataSet> kSets = {
      {"tooth", "tooth/tooth.nrrd", "NRRD", {103, 94, 161}, VoxelType::UInt8, {1, 1, 1}, 1e-12, {0, 255}, 103.2, 0.1, ""},
      {"engine", "engine/engine_256x256x128_uint8.nhdr", "NRRD", {256, 256, 128}, VoxelType::UInt8, {1, 1, 1}, 1e-12,
       {0, 255}, 22.35, 0.01, "256x256x128:uint8"},
      {"bonsai", "bonsai/bonsai_256x256x256_uint8.nhdr", "NRRD", {256, 256, 256}, VoxelType::UInt8, {1, 1, 1}, 1e-12,
       {0, 255}, 13.71, 0.01, "256x256x256:uint8"},
      {"aneurism", "aneurism/aneurism_256x256x256_uint8.nhdr", "NRRD", {256, 256, 256}, VoxelType::UInt8, {1, 1, 1}, 1e-12,
       {0, 255}, 1.07, 0.01, "256x256x256:uint8"},
      {"headsq", "headsq/headsq_64x64x93_int16.nhdr", "NRRD", {64, 64, 93}, VoxelType::Int16, {3.2, 3.2, 1.5}, 1e-12,
       {0, 3926}, 507.7, 0.1, "64x64x93:int16:little"},
      {"flair", "flair_mri/FLAIR.nrrd", "NRRD", {124, 160, 140}, VoxelType::UInt8, {1, 1, 1}, 1e-9, {0, 255}, 41.5, 0.1, ""},
      {"chris_t1", "chris_t1_mri/chris_t1.nii.gz", "NIfTI", {188, 256, 190}, VoxelType::UInt8, {0.88, 0.88, 0.88}, 1e-6,
       {0, 255}, kNoMean, 0, ""},
      {"lidc2", "lidc2_chest_ct/LIDC2.mha", "MetaImage", {256, 256, 133}, VoxelType::UInt8, {1.40625, 1.40625, 2.5}, 1e-12,
       {0, 255}, 7.06, 0.01, ""},
      {"vs_t1_dicom", "vs_t1_mri_dicom/dicom", "DICOM series", {512, 512, 120}, VoxelType::UInt16,
       {0.41015625, 0.41015625, 1.5}, 1e-4, {0, 1826}, kNoMean, 0, ""},
  };
  return kSets;
}

std::string text(const Dims& d) { return std::to_string(d.x) + "x" + std::to_string(d.y) + "x" + std::to_string(d.z); }

double meanOf(const Volume& v) {
  return dispatchVoxelType(v.type(), [&](auto t) {
    using T = decltype(t);
    const T* d = v.data<T>();
    double sum = 0;
    for (int64_t i = 0; i < v.voxelCount(); ++i) sum += static_cast<double>(d[i]);
    return sum / static_cast<double>(v.voxelCount());
  });
}

// gtest prints a parameter in test listings (and ctest names): the data set's name, not its bytes.
void PrintTo(const DataSet& c, std::ostream* os) { *os << c.name; }

class IoReaders : public ::testing::TestWithParam<DataSet> {};

TEST_P(IoReaders, MatchesInfoTxt) {
  LHVIS_REQUIRE_DATA();
  const DataSet& ds = GetParam();
  ReadReport report;
  const Volume v = readVolume(dataPath(ds.file), {}, &report);
  EXPECT_EQ(report.format, ds.format);
  EXPECT_EQ(v.dims(), ds.dims) << text(v.dims());
  EXPECT_EQ(v.type(), ds.type) << toString(v.type());
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(v.geometry().spacing[a], ds.spacing[a], ds.spacingTol) << "axis " << a;
  // Integer voxels: the range is exact.
  EXPECT_EQ(v.range().min, ds.range.min);
  EXPECT_EQ(v.range().max, ds.range.max);
  if (!std::isnan(ds.mean)) {
    EXPECT_NEAR(meanOf(v), ds.mean, ds.meanTol);
  }

  if (ds.rawSpec.empty()) return;
  // The same bytes through --raw: the .nhdr's "data file" next to it, with the .nhdr's spacing.
  fs::path raw = dataPath(ds.file);
  raw.replace_extension(".raw");
  ReadOptions ro;
  ro.raw = parseRawSpec(ds.rawSpec);
  ro.spacing = ds.spacing;
  ReadReport rawReport;
  const Volume r = readVolume(raw, ro, &rawReport);
  EXPECT_EQ(rawReport.format, "raw");
  EXPECT_EQ(r.dims(), v.dims());
  EXPECT_EQ(r.type(), v.type());
  EXPECT_EQ(r.geometry().spacing, v.geometry().spacing);
  ASSERT_EQ(r.byteSize(), v.byteSize());
  EXPECT_EQ(std::memcmp(r.bytes(), v.bytes(), v.byteSize()), 0) << "raw and NRRD voxels differ";
}

std::string paramName(const ::testing::TestParamInfo<DataSet>& info) { return info.param.name; }

INSTANTIATE_TEST_SUITE_P(IoRealData, IoReaders, ::testing::ValuesIn(dataSets()), paramName);

// FLAIR's header gives oblique space directions and an origin; the reader keeps both (LPS).
TEST(IoReadersGeometry, FlairObliqueSpaceDirections) {
  LHVIS_REQUIRE_DATA();
  const Volume v = readVolume(dataPath("flair_mri/FLAIR.nrrd"));
  const Geometry& g = v.geometry();
  // The header's numbers, as printed there (17 significant digits).
  const Vec3d dir[3] = {{-0.99359200921208746, 0.04970492721885441, -0.10151029228632795},
                        {-0.016005020190061219, -0.95093665139041228, -0.30897139733494045},
                        {-0.11188725988575336, -0.30536684015686016, 0.94563858529983524}};
  const Vec3d origin{64.898239135742202, 110.4311447143555, -27.92553901672364};
  // The spacing is the length of each printed vector and the direction that vector over its
  // length: both within 1e-9 of the printed unit vectors (their lengths are 1 to 1e-10).
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(g.direction.m[r][c], dir[c][r], 1e-9) << "row " << r << " col " << c;
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(g.origin[a], origin[a], 1e-9);
  EXPECT_TRUE(isOblique(g.direction));
}

// LIDC2.mha's TransformMatrix is 1 0 0 / 0 -1 0 / 0 0 -1 (y and z flipped) with Offset 0 360 332.5.
TEST(IoReadersGeometry, Lidc2FlippedDirectionMatrix) {
  LHVIS_REQUIRE_DATA();
  const Volume v = readVolume(dataPath("lidc2_chest_ct/LIDC2.mha"));
  const Geometry& g = v.geometry();
  const double expected[3][3] = {{1, 0, 0}, {0, -1, 0}, {0, 0, -1}};
  // The file holds 1e-15 rounding residue off the diagonal, hence 1e-12.
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(g.direction.m[r][c], expected[r][c], 1e-12) << r << "," << c;
  EXPECT_NEAR(g.origin.x, 0, 1e-12);
  EXPECT_NEAR(g.origin.y, 360, 1e-9);  // printed as 359.99999999999994
  EXPECT_NEAR(g.origin.z, 332.5, 1e-9);
  EXPECT_EQ(axisCodes(g.direction), "LAI");
}

// The DICOM series comes out sorted by slice position: slice k lies at origin + k * 1.5 mm along
// +z, every file's ImagePositionPatient is one of those slices, and the first and last slices hold
// the voxels of the files at the lowest and highest z.
TEST(IoReadersGeometry, DicomSeriesSortedByIncreasingZ) {
  LHVIS_REQUIRE_DATA();
  const fs::path folder = dataPath("vs_t1_mri_dicom/dicom");
  const Volume v = readVolume(folder);
  const Geometry& g = v.geometry();
  ASSERT_EQ(v.dims().z, 120);
  // INFO.txt: z from -92.0 to 86.5 mm; the files print positions to 0.001 mm or finer.
  EXPECT_NEAR(g.origin.z, -92.0, 0.01);
  const Vec3d k = g.direction.column(2);
  EXPECT_NEAR(k.z, 1.0, 1e-6) << "slices must run toward +z (superior)";
  EXPECT_NEAR(g.spacing.z, 1.5, 1e-4);

  struct Slice {
    double z;
    fs::path file;
  };
  std::vector<Slice> slices;
  for (const auto& e : fs::directory_iterator(folder)) {
    if (e.path().extension() != ".dcm") continue;
    auto io = itk::GDCMImageIO::New();
    io->SetFileName(e.path().string());
    io->ReadImageInformation();
    slices.push_back({io->GetOrigin(2), e.path()});
  }
  ASSERT_EQ(slices.size(), 120u);
  std::sort(slices.begin(), slices.end(), [](const Slice& a, const Slice& b) { return a.z < b.z; });
  for (std::size_t i = 0; i < slices.size(); ++i) {
    const double z = g.indexToWorld({0, 0, static_cast<double>(i)}).z;
    // Positions are printed with about 10 digits; the spacing ITK derives is their mean gap.
    EXPECT_NEAR(slices[i].z, z, 1e-3) << slices[i].file;
  }
  // Voxels: the slice read on its own (the single-file DICOM path) equals the volume's slice.
  const std::size_t sliceBytes = static_cast<std::size_t>(v.dims().x * v.dims().y) * voxelSize(v.type());
  for (const auto& [index, s] : {std::pair<int64_t, Slice>{0, slices.front()}, std::pair<int64_t, Slice>{119, slices.back()}}) {
    const Volume one = readVolume(s.file);
    ASSERT_EQ(one.dims(), (Dims{512, 512, 1})) << s.file;
    EXPECT_NEAR(one.geometry().origin.z, s.z, 1e-9);
    EXPECT_EQ(std::memcmp(one.bytes(), v.bytes() + static_cast<std::size_t>(index) * sliceBytes, sliceBytes), 0)
        << "slice " << index << " is not " << s.file;
  }
}

// A NIfTI-1 file of 4x3x2 uint8 voxels 0..23 with scl_slope 2 and scl_inter 1: ITK hands out the
// rescaled values as float32, while the file holds 24 bytes. The payload check must count the
// bytes on disk, not ITK's float32 size (it once rejected such files as truncated).
TEST(IoReadersNifti, RescaledVoxelsReadAsFloat) {
  test::TempDir tmp;
  const std::string bytes = test::tinyNifti(2.0f, 1.0f);
  std::ofstream(tmp / "r.nii", std::ios::binary) << bytes;
  gzFile gz = gzopen((tmp / "r.nii.gz").c_str(), "wb");
  ASSERT_NE(gz, nullptr);
  ASSERT_EQ(gzwrite(gz, bytes.data(), static_cast<unsigned>(bytes.size())), static_cast<int>(bytes.size()));
  ASSERT_EQ(gzclose(gz), Z_OK);
  for (const char* name : {"r.nii", "r.nii.gz"}) {
    ReadReport report;
    const Volume v = readVolume(tmp / name, {}, &report);
    EXPECT_EQ(report.format, "NIfTI");
    ASSERT_EQ(v.dims(), (Dims{4, 3, 2})) << name;
    ASSERT_EQ(v.type(), VoxelType::Float32) << name;
    for (int i = 0; i < 24; ++i) EXPECT_EQ(v.data<float>()[i], 2.0f * static_cast<float>(i) + 1.0f) << name << " voxel " << i;
  }
  // Cut by one voxel byte, both are refused with the file's own type and size.
  std::ofstream(tmp / "cut.nii", std::ios::binary) << bytes.substr(0, bytes.size() - 1);
  try {
    (void)readVolume(tmp / "cut.nii");
    ADD_FAILURE() << "a cut NIfTI was read";
  } catch (const InputError& e) {
    EXPECT_EQ(e.problem(), "header claims 4x3x2 uint8 = 24 bytes, but the file holds only 23 bytes after the header");
  }
}

}  // namespace
}  // namespace lhvis
