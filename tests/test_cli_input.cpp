// The `lhvis` executable itself: `info` on every real data set (text and JSON), every kind of bad
// input (exit status 2, exactly one line on stderr naming the file and the problem, no crash, no
// allocation before the header is checked), and `phantom` output, including that a failure leaves
// no temporary or partial file behind.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <itkGDCMImageIO.h>
#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkImageSeriesWriter.h>
#include <itkMetaDataObject.h>
#include <itkNiftiImageIO.h>
#include <nlohmann/json.hpp>

#include "io/volume_io.hpp"
#include "io/writers.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;
using test::dataPath;
using test::runLhvis;
using test::RunResult;
using test::TempDir;

// Where a giant allocation must fail visibly rather than succeed in virtual memory: 4 GB.
const std::string kNoGiantAllocation = test::noGiantAllocation(4000);

// Exit status 2, nothing on stdout, and exactly one line on stderr: "lhvis: <subject>: <problem>".
// Returns the line without "lhvis: " and the newline.
std::string errorLine(const RunResult& r) {
  EXPECT_EQ(r.exitCode, 2) << "stderr: " << r.err;
  EXPECT_EQ(r.out, "");
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << "stderr: " << r.err;
  EXPECT_TRUE(r.err.ends_with("\n")) << r.err;
  EXPECT_TRUE(r.err.starts_with("lhvis: ")) << r.err;
  std::string line = r.err;
  if (line.starts_with("lhvis: ")) line.erase(0, 7);
  if (line.ends_with("\n")) line.pop_back();
  return line;
}

// The error line is exactly "<file>: <problem>".
void expectError(const RunResult& r, const fs::path& file, const std::string& problem) {
  EXPECT_EQ(errorLine(r), file.string() + ": " + problem);
}

// The error line starts with "<file>: <start>" (where the rest depends on the machine or on zlib).
void expectErrorStart(const RunResult& r, const fs::path& file, const std::string& start) {
  const std::string line = errorLine(r);
  EXPECT_TRUE(line.starts_with(file.string() + ": " + start)) << line;
}

void writeFile(const fs::path& p, const std::string& bytes) { std::ofstream(p, std::ios::binary) << bytes; }

std::string nrrdHeader(const std::string& type, const std::string& sizes, const std::string& encoding,
                       const std::string& spacings = "1 1 1") {
  return "NRRD0004\ntype: " + type + "\ndimension: 3\nsizes: " + sizes + "\nspacings: " + spacings +
         "\nendian: little\nencoding: " + encoding + "\n\n";
}

std::string metaHeader(const std::string& dims, bool compressed, const std::string& spacing = "1 1 1",
                       const std::string& type = "MET_UCHAR") {
  return "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\nCompressedData = " +
         std::string(compressed ? "True" : "False") + "\nElementSpacing = " + spacing + "\nDimSize = " + dims +
         "\nElementType = " + type + "\nElementDataFile = LOCAL\n";
}

// zlib or gzip bytes of data, as the writers produce them (through a file: the writer is public).
std::string compressedBytesOf(const TempDir& tmp, const std::vector<uint8_t>& data, bool gzip) {
  Geometry g;
  g.dims = {static_cast<int64_t>(data.size()), 1, 1};
  Volume v(g, VoxelType::UInt8);
  std::memcpy(v.mutableBytes(), data.data(), data.size());
  const fs::path p = tmp / (gzip ? "payload.nrrd" : "payload.mha");
  if (gzip) writeNrrd(p, nrrdArrayOf(v), true);
  else writeMetaImage(p, v, true);
  std::ifstream in(p, std::ios::binary);
  const std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  fs::remove(p);
  const std::size_t start = gzip ? all.find("\n\n") + 2 : all.find("ElementDataFile = LOCAL\n") + 24;
  return all.substr(start);
}

// 1000 bytes that deflate cannot shrink (a hash of the index), unlike any short-period pattern.
std::vector<uint8_t> noiseBytes() {
  std::vector<uint8_t> data(1000);
  for (std::size_t i = 0; i < data.size(); ++i) {
    uint32_t h = static_cast<uint32_t>(i) * 0x9E3779B1u;
    h ^= h >> 15;
    h *= 0x85EBCA77u;
    h ^= h >> 13;
    data[i] = static_cast<uint8_t>(h);
  }
  return data;
}

std::set<std::string> entries(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

// ---------------------------------------------------------------------------------------------
// `lhvis info` on the real data sets.

struct InfoCase {
  std::string name, file, format;
  Dims dims;
  std::string type;
  Vec3d spacing;
  double spacingTol;  // see test_io_readers.cpp: float32 NIfTI, oblique FLAIR, DICOM positions
  std::string spacingText;  // as the text output prints it (6 significant digits)
  double min, max;
};

const std::vector<InfoCase>& infoCases() {
  static const std::vector<InfoCase> kCases = {
      {"tooth", "tooth/tooth.nrrd", "NRRD", {103, 94, 161}, "uint8", {1, 1, 1}, 1e-12, "1 x 1 x 1", 0, 255},
      {"engine", "engine/engine_256x256x128_uint8.nhdr", "NRRD", {256, 256, 128}, "uint8", {1, 1, 1}, 1e-12, "1 x 1 x 1", 0, 255},
      {"bonsai", "bonsai/bonsai_256x256x256_uint8.nhdr", "NRRD", {256, 256, 256}, "uint8", {1, 1, 1}, 1e-12, "1 x 1 x 1", 0, 255},
      {"aneurism", "aneurism/aneurism_256x256x256_uint8.nhdr", "NRRD", {256, 256, 256}, "uint8", {1, 1, 1}, 1e-12,
       "1 x 1 x 1", 0, 255},
      {"headsq", "headsq/headsq_64x64x93_int16.nhdr", "NRRD", {64, 64, 93}, "int16", {3.2, 3.2, 1.5}, 1e-12,
       "3.2 x 3.2 x 1.5", 0, 3926},
      {"flair", "flair_mri/FLAIR.nrrd", "NRRD", {124, 160, 140}, "uint8", {1, 1, 1}, 1e-9, "1 x 1 x 1", 0, 255},
      {"chris_t1", "chris_t1_mri/chris_t1.nii.gz", "NIfTI", {188, 256, 190}, "uint8", {0.88, 0.88, 0.88}, 1e-6,
       "0.88 x 0.88 x 0.88", 0, 255},
      {"lidc2", "lidc2_chest_ct/LIDC2.mha", "MetaImage", {256, 256, 133}, "uint8", {1.40625, 1.40625, 2.5}, 1e-12,
       "1.40625 x 1.40625 x 2.5", 0, 255},
      {"vs_t1_dicom", "vs_t1_mri_dicom/dicom", "DICOM series", {512, 512, 120}, "uint16", {0.41015625, 0.41015625, 1.5},
       1e-4, "0.410156 x 0.410156 x 1.5", 0, 1826},
  };
  return kCases;
}

// gtest prints a parameter in test listings (and ctest names): the data set's name, not its bytes.
void PrintTo(const InfoCase& c, std::ostream* os) { *os << c.name; }

class CliInfo : public ::testing::TestWithParam<InfoCase> {};

TEST_P(CliInfo, TextAndJsonDescribeTheDataSet) {
  LHVIS_REQUIRE_DATA();
  const InfoCase& c = GetParam();
  const fs::path file = dataPath(c.file);

  const RunResult text = runLhvis({"info", file.string(), "--bins", "8"});
  ASSERT_EQ(text.exitCode, 0) << text.err;
  EXPECT_EQ(text.err, "");
  auto expectLine = [&](const std::string& line) {
    EXPECT_NE(text.out.find("\n" + line + "\n"), std::string::npos) << "missing line '" << line << "' in\n" << text.out;
  };
  expectLine("format:       " + c.format);
  expectLine(fmt::format("dimensions:   {} x {} x {}  ({} voxels)", c.dims.x, c.dims.y, c.dims.z, c.dims.count()));
  EXPECT_NE(text.out.find("\nvoxel type:   " + c.type + "  ("), std::string::npos) << text.out;
  expectLine("spacing:      " + c.spacingText + " mm");
  expectLine(fmt::format("value range:  {} .. {}", c.min, c.max));
  EXPECT_NE(text.out.find("histogram (8 bins"), std::string::npos);
  EXPECT_NE(text.out.find("\nedge widths:  "), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("\nkernel:       sigma "), std::string::npos) << text.out;

  const RunResult json = runLhvis({"info", file.string(), "--json", "--bins", "8"});
  ASSERT_EQ(json.exitCode, 0) << json.err;
  EXPECT_EQ(json.err, "");
  const auto j = nlohmann::json::parse(json.out);
  EXPECT_EQ(j["file"], file.string());
  EXPECT_EQ(j["format"], c.format);
  EXPECT_EQ(j["dims"], (std::vector<int64_t>{c.dims.x, c.dims.y, c.dims.z}));
  EXPECT_EQ(j["voxel_type"], c.type);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(j["spacing"][a].get<double>(), c.spacing[a], c.spacingTol) << a;
  EXPECT_EQ(j["range"][0].get<double>(), c.min);
  EXPECT_EQ(j["range"][1].get<double>(), c.max);
  // The histogram counts every voxel once.
  uint64_t total = 0;
  for (const auto& n : j["histogram"]["counts"]) total += n.get<uint64_t>();
  EXPECT_EQ(total, static_cast<uint64_t>(c.dims.count()));
  EXPECT_EQ(j["histogram"]["counts"].size(), 8u);
  EXPECT_EQ(j["edge_widths_voxels"].size(), 3u);
  EXPECT_EQ(j["kernel_sigma_voxels"].size(), 3u);
}

// The resolution per axis and the kernel `lhvis analyze` would use: a point spread of 1 mm on
// slices of 2.5 mm is 1 voxel wide across x and y and 0.4 across z, and the kernel follows it.
TEST(CliInput, InfoMeasuresTheEdgeWidthsPerAxis) {
  test::TempDir tmp;
  const auto thick = (tmp / "t.nrrd").string();
  ASSERT_EQ(runLhvis({"phantom", "--size", "64,64,26", "--spacing", "1,1,2.5", "-o", thick, "-q"}).exitCode, 0);
  const RunResult r = runLhvis({"info", thick, "--json"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_NEAR(j["edge_widths_voxels"][0].get<double>(), 1.0, 0.1);
  EXPECT_NEAR(j["edge_widths_voxels"][2].get<double>(), 0.4, 0.1);
  EXPECT_EQ(j["kernel_sigma_voxels"][0].get<double>(), 1.0);
  EXPECT_LT(j["kernel_sigma_voxels"][2].get<double>(), 0.6);
  const RunResult text = runLhvis({"info", thick});
  EXPECT_NE(text.out.find("\nedge widths:  0.99 x 0.95 x 0.43 voxels"), std::string::npos) << text.out;
}

std::string infoName(const ::testing::TestParamInfo<InfoCase>& info) { return info.param.name; }

INSTANTIATE_TEST_SUITE_P(CliRealData, CliInfo, ::testing::ValuesIn(infoCases()), infoName);

TEST(CliInput, RawThroughTheCommandLine) {
  LHVIS_REQUIRE_DATA();
  const fs::path raw = dataPath("headsq/headsq_64x64x93_int16.raw");
  const RunResult r = runLhvis({"info", raw.string(), "--raw", "64x64x93:int16:little", "--spacing", "3.2,3.2,1.5", "--json"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["format"], "raw");
  EXPECT_EQ(j["dims"], (std::vector<int64_t>{64, 64, 93}));
  EXPECT_EQ(j["spacing"], (std::vector<double>{3.2, 3.2, 1.5}));
  EXPECT_EQ(j["range"], (std::vector<double>{0, 3926}));  // INFO.txt
}

// ---------------------------------------------------------------------------------------------
// Bad input: one test per case.

TEST(CliInput, MissingFile) {
  TempDir tmp;
  expectError(runLhvis({"info", (tmp / "nothere.nrrd").string()}), tmp / "nothere.nrrd", "no such file or folder");
}

TEST(CliInput, NoArguments) {
  const std::string line = errorLine(runLhvis({"info"}));
  EXPECT_NE(line.find("VOLUME is required"), std::string::npos) << line;
}

TEST(CliInput, UnknownFormatTextFile) {
  TempDir tmp;
  writeFile(tmp / "x.foo", "just some text\n");
  expectErrorStart(runLhvis({"info", (tmp / "x.foo").string()}), tmp / "x.foo", "unknown format (lhvis reads NRRD");
}

TEST(CliInput, GarbageNamedNrrd) {
  TempDir tmp;
  std::string garbage;
  for (int i = 0; i < 1000; ++i) garbage += static_cast<char>((i * 7919) % 251);
  writeFile(tmp / "x.nrrd", garbage);
  expectError(runLhvis({"info", (tmp / "x.nrrd").string()}), tmp / "x.nrrd",
              "is not a valid NRRD file (bad or missing NRRD header)");
}

TEST(CliInput, HeaderlessRawWithoutLayout) {
  TempDir tmp;
  writeFile(tmp / "x.raw", std::string(64, '\0'));
  expectErrorStart(runLhvis({"info", (tmp / "x.raw").string()}), tmp / "x.raw", "is headerless raw data: give its layout with --raw");
}

TEST(CliInput, TruncatedRaw) {
  TempDir tmp;
  writeFile(tmp / "engine.raw", std::string(8388607, '\0'));
  expectError(runLhvis({"info", (tmp / "engine.raw").string(), "--raw", "256x256x128:uint8"}), tmp / "engine.raw",
              "8388607 bytes, but 256x256x128 uint8 needs 8388608");
}

TEST(CliInput, OversizedRaw) {
  TempDir tmp;
  writeFile(tmp / "engine.raw", std::string(8388609, '\0'));
  expectError(runLhvis({"info", (tmp / "engine.raw").string(), "--raw", "256x256x128:uint8"}), tmp / "engine.raw",
              "8388609 bytes, but 256x256x128 uint8 needs 8388608");
}

TEST(CliInput, RawZeroDimension) {
  TempDir tmp;
  writeFile(tmp / "x.raw", std::string(100, '\0'));
  expectError(runLhvis({"info", (tmp / "x.raw").string(), "--raw", "0x10x10:uint8"}), tmp / "x.raw",
              "dimensions 0x10x10 must all be at least 1");
}

TEST(CliInput, NrrdZeroSize) {
  TempDir tmp;
  writeFile(tmp / "x.nrrd", nrrdHeader("uint8", "0 10 10", "raw") + std::string(100, '\0'));
  expectError(runLhvis({"info", (tmp / "x.nrrd").string()}), tmp / "x.nrrd", "dimensions 0x10x10 must all be at least 1");
}

TEST(CliInput, MetaImageZeroSize) {
  TempDir tmp;
  writeFile(tmp / "x.mha", metaHeader("10 0 10", false) + std::string(100, '\0'));
  expectError(runLhvis({"info", (tmp / "x.mha").string()}), tmp / "x.mha", "dimensions 10x0x10 must all be at least 1");
}

// 10^15 voxels claimed, a few bytes present: rejected from the header, under an address-space
// limit that a 10^15-byte allocation (or any above 4 GB) could not pass.
TEST(CliInput, AbsurdSizeNrrdRaw) {
  TempDir tmp;
  writeFile(tmp / "x.nrrd", nrrdHeader("uint8", "100000 100000 100000", "raw") + std::string(100, '\0'));
  expectErrorStart(runLhvis({"info", (tmp / "x.nrrd").string()}, kNoGiantAllocation), tmp / "x.nrrd",
                   "dimensions 100000x100000x100000 uint8 need 1e+15 bytes, more than the ");
}

TEST(CliInput, AbsurdSizeNrrdGzip) {
  TempDir tmp;
  writeFile(tmp / "x.nrrd", nrrdHeader("uint8", "100000 100000 100000", "gzip") +
                                compressedBytesOf(tmp, std::vector<uint8_t>(1000, 7), true));
  expectErrorStart(runLhvis({"info", (tmp / "x.nrrd").string()}, kNoGiantAllocation), tmp / "x.nrrd",
                   "dimensions 100000x100000x100000 uint8 need 1e+15 bytes, more than the ");
}

TEST(CliInput, AbsurdSizeMetaImage) {
  TempDir tmp;
  writeFile(tmp / "x.mha", metaHeader("100000 100000 100000", false) + std::string(100, '\0'));
  writeFile(tmp / "z.mha", metaHeader("100000 100000 100000", true) + compressedBytesOf(tmp, std::vector<uint8_t>(1000, 7), false));
  for (const char* name : {"x.mha", "z.mha"})
    expectErrorStart(runLhvis({"info", (tmp / name).string()}, kNoGiantAllocation), tmp / name,
                     "dimensions 100000x100000x100000 uint8 need 1e+15 bytes, more than the ");
}

// A claim that fits the memory allowance (raised to 100 TB here) but not the payload: 4 GB of
// voxels from 100 bytes. The payload check must catch it; an allocation would hit the 4 GB limit.
TEST(CliInput, LyingHeaderWithinMemoryAllowance) {
  TempDir tmp;
  const std::string env = kNoGiantAllocation + " LHVIS_MAX_VOLUME_BYTES=100000000000000";
  const std::string claim = "header claims 2000x2000x1000 uint8 = 4000000000 bytes, but ";
  writeFile(tmp / "raw.nrrd", nrrdHeader("uint8", "2000 2000 1000", "raw") + std::string(100, '\0'));
  expectError(runLhvis({"info", (tmp / "raw.nrrd").string()}, env), tmp / "raw.nrrd",
              claim + "the file holds only 100 bytes after the header");
  const std::string gz = compressedBytesOf(tmp, std::vector<uint8_t>(100, 7), true);
  writeFile(tmp / "gz.nrrd", nrrdHeader("uint8", "2000 2000 1000", "gzip") + gz);
  expectError(runLhvis({"info", (tmp / "gz.nrrd").string()}, env), tmp / "gz.nrrd",
              claim + fmt::format("the gzip data ({} bytes) cannot hold that much (deflate compresses at most 1032:1)", gz.size()));
  writeFile(tmp / "raw.mha", metaHeader("2000 2000 1000", false) + std::string(100, '\0'));
  expectError(runLhvis({"info", (tmp / "raw.mha").string()}, env), tmp / "raw.mha",
              claim + "the file holds only 100 bytes after the header");
  const std::string z = compressedBytesOf(tmp, std::vector<uint8_t>(100, 7), false);
  writeFile(tmp / "z.mha", metaHeader("2000 2000 1000", true) + z);
  expectError(runLhvis({"info", (tmp / "z.mha").string()}, env), tmp / "z.mha",
              claim + fmt::format("the zlib data ({} bytes) cannot hold that much (deflate compresses at most 1032:1)", z.size()));
}

// MetaImage with its slices in several files (ElementDataFile = LIST, or a %d pattern). ITK
// printed "cannot open slice" for a missing one and returned a volume of zeros of the claimed
// size (8 GB for 2000^3, exit status 0). Now each listed file must exist and together hold the
// claim; a pattern may hold one integer conversion only (it goes to snprintf).
TEST(CliInput, MetaImageSliceListsAreChecked) {
  TempDir tmp;
  for (int i = 1; i <= 3; ++i) writeFile(tmp / fmt::format("s{:02d}.raw", i), std::string(400, '\x07'));
  const std::string head = "ObjectType = Image\nNDims = 3\nElementType = MET_UCHAR\n";
  writeFile(tmp / "list.mhd", head + "DimSize = 20 20 3\nElementDataFile = LIST\ns01.raw\ns02.raw\ns03.raw\n");
  writeFile(tmp / "pattern.mhd", head + "DimSize = 20 20 3\nElementDataFile = s%02d.raw 1 3 1\n");
  writeFile(tmp / "missing.mhd", head + "DimSize = 2000 2000 2000\nElementDataFile = LIST\ns01.raw\nnone.raw\n");
  writeFile(tmp / "short.mhd", head + "DimSize = 20 20 30\nElementDataFile = LIST\ns01.raw\ns02.raw\ns03.raw\n");
  writeFile(tmp / "format.mhd", head + "DimSize = 20 20 3\nElementDataFile = s%s%n.raw 1 3 1\n");
  for (const char* good : {"list.mhd", "pattern.mhd"}) {
    const auto r = runLhvis({"info", (tmp / good).string(), "--json"});
    EXPECT_EQ(r.exitCode, 0) << good << ": " << r.err;
    EXPECT_NE(r.out.find("\"dims\""), std::string::npos) << good;
  }
  const std::string env = kNoGiantAllocation + " LHVIS_MAX_VOLUME_BYTES=100000000000000";
  expectError(runLhvis({"info", (tmp / "missing.mhd").string()}, env), tmp / "missing.mhd",
              "its data file " + (tmp / "none.raw").string() + " does not exist");
  expectError(runLhvis({"info", (tmp / "short.mhd").string()}), tmp / "short.mhd",
              "header claims 20x20x30 uint8 = 12000 bytes, but its 3 data files hold only 1200 bytes");
  expectError(runLhvis({"info", (tmp / "format.mhd").string()}), tmp / "format.mhd",
              "data file pattern s%s%n.raw must hold exactly one integer conversion such as %03d");
  // The same check for a NRRD list (teem itself checks the number of names, not their sizes).
  for (int i = 1; i <= 3; ++i) writeFile(tmp / fmt::format("t{}.raw", i), std::string(10, '\x07'));
  writeFile(tmp / "short.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 20 20 3\nencoding: raw\ndata file: LIST\n"
                                "t1.raw\nt2.raw\nt3.raw\n");
  expectError(runLhvis({"info", (tmp / "short.nhdr").string()}), tmp / "short.nhdr",
              "header claims 20x20x3 uint8 = 1200 bytes, but its 3 data files hold only 30 bytes");
}

// bzip2 NRRD: ITK 5.2's NrrdIO cannot decode it, and said so only after allocating the claimed
// size (8 GB and 25 s for a 2000^3 claim). Now it is refused from the header, under the 4 GB
// limit, whatever the claim.
TEST(CliInput, Bzip2NrrdRefusedBeforeAnyAllocation) {
  TempDir tmp;
  const std::string env = kNoGiantAllocation + " LHVIS_MAX_VOLUME_BYTES=100000000000000";
  writeFile(tmp / "small.nrrd", nrrdHeader("uint8", "4 4 4", "bzip2") + std::string(40, 'B'));
  writeFile(tmp / "lying.nrrd", nrrdHeader("uint8", "2000 2000 2000", "bzip2") + std::string(40, 'B'));
  for (const char* name : {"small.nrrd", "lying.nrrd"})
    expectError(runLhvis({"info", (tmp / name).string()}, env), tmp / name,
                "bzip2-encoded NRRD is not supported (ITK's NRRD reader lacks bzip2); re-encode it as raw or gzip");
}

// A compressed payload within deflate's ratio that inflates to less than claimed: counted by
// inflating into a small buffer, not by allocating the claim.
TEST(CliInput, CompressedPayloadShorterThanClaimed) {
  TempDir tmp;
  const std::vector<uint8_t> data = noiseBytes();  // about 1010 bytes compressed: may hold up to 1 MB
  writeFile(tmp / "gz.nrrd", nrrdHeader("uint8", "100 100 50", "gzip") + compressedBytesOf(tmp, data, true));
  expectError(runLhvis({"info", (tmp / "gz.nrrd").string()}), tmp / "gz.nrrd",
              "header claims 100x100x50 uint8 = 500000 bytes, but the gzip data holds only 1000 bytes");
  writeFile(tmp / "z.mha", metaHeader("100 100 50", true) + compressedBytesOf(tmp, data, false));
  expectError(runLhvis({"info", (tmp / "z.mha").string()}), tmp / "z.mha",
              "header claims 100x100x50 uint8 = 500000 bytes, but the zlib data holds only 1000 bytes");
}

TEST(CliInput, NrrdSpacingZero) {
  TempDir tmp;
  writeFile(tmp / "x.nrrd", nrrdHeader("uint8", "2 2 2", "raw", "0 1 1") + std::string(8, '\0'));
  expectError(runLhvis({"info", (tmp / "x.nrrd").string()}), tmp / "x.nrrd", "spacing 0 1 1 must be positive");
}

TEST(CliInput, NrrdSpacingNegative) {
  TempDir tmp;
  writeFile(tmp / "x.nrrd", nrrdHeader("uint8", "2 2 2", "raw", "-1 1 1") + std::string(8, '\0'));
  expectError(runLhvis({"info", (tmp / "x.nrrd").string()}), tmp / "x.nrrd", "spacing -1 1 1 must be positive");
}

TEST(CliInput, MetaImageSpacingZero) {
  TempDir tmp;
  writeFile(tmp / "x.mha", metaHeader("2 2 2", false, "1 0 1") + std::string(8, '\0'));
  expectError(runLhvis({"info", (tmp / "x.mha").string()}), tmp / "x.mha", "spacing 1 0 1 must be positive");
}

TEST(CliInput, RawSpacingZero) {
  TempDir tmp;
  writeFile(tmp / "x.raw", std::string(8, '\0'));
  expectError(runLhvis({"info", (tmp / "x.raw").string(), "--raw", "2x2x2:uint8", "--spacing", "0,1,1"}), tmp / "x.raw",
              "spacing 0 1 1 must be positive");
}

TEST(CliInput, SpacingWithoutRaw) {
  TempDir tmp;
  writeFile(tmp / "x.nrrd", nrrdHeader("uint8", "2 2 2", "raw") + std::string(8, '\0'));
  EXPECT_EQ(errorLine(runLhvis({"info", (tmp / "x.nrrd").string(), "--spacing", "1,1,1"})),
            "--spacing: only applies to headerless raw files (--raw)");
}

TEST(CliInput, NrrdTypeInt64) {
  TempDir tmp;
  const std::string supported = " (supported: uint8 int8 uint16 int16 uint32 int32 float32, float64 is converted to float32)";
  writeFile(tmp / "a.nrrd", nrrdHeader("int64", "2 2 2", "raw") + std::string(64, '\0'));
  writeFile(tmp / "b.nrrd", nrrdHeader("long long", "2 2 2", "raw") + std::string(64, '\0'));
  for (const char* name : {"a.nrrd", "b.nrrd"})
    expectError(runLhvis({"info", (tmp / name).string()}), tmp / name, "unsupported voxel type int64" + supported);
}

TEST(CliInput, NrrdVectorTwoComponents) {
  TempDir tmp;
  writeFile(tmp / "v.nrrd",
            "NRRD0004\ntype: uint8\ndimension: 4\nsizes: 2 3 3 3\nkinds: vector domain domain domain\nencoding: raw\n\n" +
                std::string(54, '\0'));
  expectError(runLhvis({"info", (tmp / "v.nrrd").string()}), tmp / "v.nrrd",
              "has 2 values per voxel (colour or vector data); lhvis needs one scalar per voxel");
}

TEST(CliInput, RawTypeFloat64) {
  TempDir tmp;
  writeFile(tmp / "x.raw", std::string(8000, '\0'));
  expectError(runLhvis({"info", (tmp / "x.raw").string(), "--raw", "10x10x10:float64"}), tmp / "x.raw",
              "--raw 10x10x10:float64: unsupported voxel type 'float64' (supported: uint8 int8 uint16 int16 uint32 int32 "
              "float32)");
}

std::string floats(const std::vector<float>& v) {
  std::string s(v.size() * 4, '\0');
  std::memcpy(s.data(), v.data(), s.size());  // little-endian host, as the header says
  return s;
}

TEST(CliInput, FloatNaN) {
  TempDir tmp;
  writeFile(tmp / "nan.nrrd", nrrdHeader("float", "2 2 2", "raw") + floats({0, 1, 2, std::nanf(""), 4, 5, 6, 7}));
  expectError(runLhvis({"info", (tmp / "nan.nrrd").string()}), tmp / "nan.nrrd",
              "1 float voxel is NaN or infinite (the first at x=1 y=1 z=0)");
}

TEST(CliInput, FloatInfinity) {
  TempDir tmp;
  const float inf = std::numeric_limits<float>::infinity();
  writeFile(tmp / "inf.nrrd", nrrdHeader("float", "2 2 2", "raw") + floats({0, 1, 2, 3, 4, 5, inf, inf}));
  expectError(runLhvis({"info", (tmp / "inf.nrrd").string()}), tmp / "inf.nrrd",
              "2 float voxels are NaN or infinite (the first at x=0 y=1 z=1)");
}

// Finite values whose differences per millimetre overflow float's |g|^2 (a step from 0 to 1e20):
// the gradient statistics used to index their histogram with NaN (a segfault in lhvis analyze).
TEST(CliInput, ValuesTooLargeForFloatGradients) {
  TempDir tmp;
  writeFile(tmp / "big.nrrd", nrrdHeader("float", "2 2 2", "raw") + floats({0, 0, 0, 0, 1e20f, 1e20f, 1e20f, 1e20f}));
  // Reading them is fine (lhvis info); analysing them is not.
  EXPECT_EQ(runLhvis({"info", (tmp / "big.nrrd").string()}).exitCode, 0);
  expectError(runLhvis({"analyze", (tmp / "big.nrrd").string(), "-o", (tmp / "out").string(), "--no-cache", "-q"}),
              tmp / "big.nrrd",
              "values from 0 to 1e+20 over voxels 1 mm apart: gradients of up to 1e+20 per mm would overflow 32-bit "
              "floats (lhvis handles at most 1e+18 per mm; rescale the values)");
  EXPECT_FALSE(fs::exists(tmp / "out" / "report.json"));
  // The same values with 1e6 mm between voxels are 1e14 per mm: analysed.
  writeFile(tmp / "far.nrrd", nrrdHeader("float", "2 2 2", "raw", "1000000 1000000 1000000") +
                                  floats({0, 0, 0, 0, 1e20f, 1e20f, 1e20f, 1e20f}));
  const RunResult far = runLhvis({"analyze", (tmp / "far.nrrd").string(), "-o", (tmp / "far").string(), "--no-cache", "-q"});
  EXPECT_EQ(far.exitCode, 0) << far.err;
}

TEST(CliInput, TruncatedAttachedNrrdRaw) {
  TempDir tmp;
  writeFile(tmp / "x.nrrd", nrrdHeader("uint8", "10 10 10", "raw") + std::string(999, '\0'));
  expectError(runLhvis({"info", (tmp / "x.nrrd").string()}), tmp / "x.nrrd",
              "header claims 10x10x10 uint8 = 1000 bytes, but the file holds only 999 bytes after the header");
}

TEST(CliInput, TruncatedGzipNrrd) {
  TempDir tmp;
  const std::string gz = compressedBytesOf(tmp, noiseBytes(), true);
  writeFile(tmp / "x.nrrd", nrrdHeader("uint8", "10 10 10", "gzip") + gz.substr(0, gz.size() / 2));
  const std::string line = errorLine(runLhvis({"info", (tmp / "x.nrrd").string()}));
  EXPECT_TRUE(line.starts_with((tmp / "x.nrrd").string() + ": header claims 10x10x10 uint8 = 1000 bytes, but the gzip data ends after "))
      << line;
  EXPECT_TRUE(line.ends_with(" bytes (truncated file)")) << line;
}

TEST(CliInput, DetachedHeaderDataFileMissing) {
  TempDir tmp;
  writeFile(tmp / "x.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: nothere.raw\n");
  expectError(runLhvis({"info", (tmp / "x.nhdr").string()}), tmp / "x.nhdr",
              "its data file " + (tmp / "nothere.raw").string() + " does not exist");
}

TEST(CliInput, MetaImageDataFileMissing) {
  TempDir tmp;
  std::string h = metaHeader("2 2 2", false);
  h.replace(h.find("LOCAL"), 5, "nothere.raw");
  writeFile(tmp / "x.mhd", h);
  expectError(runLhvis({"info", (tmp / "x.mhd").string()}), tmp / "x.mhd",
              "its data file " + (tmp / "nothere.raw").string() + " does not exist");
}

// ITK's MetaImage reader prints a warning and carries on with a short payload; lhvis refuses.
TEST(CliInput, TruncatedMetaImage) {
  TempDir tmp;
  Geometry g;
  g.dims = {20, 10, 5};
  Volume v(g, VoxelType::Int16);
  for (int64_t i = 0; i < v.voxelCount(); ++i) v.data<int16_t>()[i] = static_cast<int16_t>(i * 37);
  writeMetaImage(tmp / "u.mha", v, false);
  writeMetaImage(tmp / "z.mha", v, true);
  for (const char* name : {"u.mha", "z.mha"}) fs::resize_file(tmp / name, fs::file_size(tmp / name) - 10);
  expectError(runLhvis({"info", (tmp / "u.mha").string()}), tmp / "u.mha",
              "header claims 20x10x5 int16 = 2000 bytes, but the file holds only 1990 bytes after the header");
  expectErrorStart(runLhvis({"info", (tmp / "z.mha").string()}), tmp / "z.mha", "header says CompressedDataSize = ");
}

// ITK's NIfTI reader accepts a cut .nii.gz without an error and returns zeros; lhvis refuses.
TEST(CliInput, TruncatedNifti) {
  TempDir tmp;
  using Image = itk::Image<uint8_t, 3>;
  auto img = Image::New();
  Image::SizeType size;
  size[0] = 30, size[1] = 20, size[2] = 10;
  img->SetRegions(size);
  img->Allocate();
  for (std::size_t i = 0; i < 6000; ++i) img->GetBufferPointer()[i] = static_cast<uint8_t>((i * 7919) % 256);
  for (const char* name : {"x.nii", "x.nii.gz"}) {
    auto writer = itk::ImageFileWriter<Image>::New();
    writer->SetImageIO(itk::NiftiImageIO::New());
    writer->SetFileName((tmp / name).string());
    writer->SetInput(img);
    writer->Update();
    ASSERT_EQ(runLhvis({"info", (tmp / name).string()}).exitCode, 0) << "the intact file reads";
    fs::resize_file(tmp / name, fs::file_size(tmp / name) * 3 / 4);
  }
  expectErrorStart(runLhvis({"info", (tmp / "x.nii").string()}), tmp / "x.nii",
                   "header claims 30x20x10 uint8 = 6000 bytes, but the file holds only ");
  const std::string line = errorLine(runLhvis({"info", (tmp / "x.nii.gz").string()}));
  EXPECT_TRUE(line.starts_with((tmp / "x.nii.gz").string() + ": header claims 30x20x10 uint8 = 6000 bytes, but the gzip data ends after "))
      << line;
}

TEST(CliInput, RawGivenAFolder) {
  TempDir tmp;
  expectError(runLhvis({"info", tmp.path().string(), "--raw", "2x2x2:uint8"}), tmp.path(),
              "is a folder, but --raw needs a file");
}

// Two series of three 4x4 slices, each with its own SeriesInstanceUID (kept as given).
void writeDicomSeries(const fs::path& dir, const std::string& seriesUid, const std::string& prefix, int16_t base) {
  using Image = itk::Image<int16_t, 3>;
  using Slice = itk::Image<int16_t, 2>;
  auto img = Image::New();
  Image::SizeType size;
  size[0] = 4, size[1] = 4, size[2] = 3;
  img->SetRegions(size);
  img->Allocate();
  for (std::size_t i = 0; i < 48; ++i) img->GetBufferPointer()[i] = static_cast<int16_t>(base + static_cast<int16_t>(i));
  auto io = itk::GDCMImageIO::New();
  io->KeepOriginalUIDOn();
  std::vector<itk::MetaDataDictionary> dicts(3);
  itk::ImageSeriesWriter<Image, Slice>::DictionaryArrayType dictPointers;
  std::vector<std::string> names;
  for (int s = 0; s < 3; ++s) {
    auto& d = dicts[static_cast<std::size_t>(s)];
    itk::EncapsulateMetaData<std::string>(d, "0008|0060", "CT");
    itk::EncapsulateMetaData<std::string>(d, "0028|0004", "MONOCHROME2");
    itk::EncapsulateMetaData<std::string>(d, "0008|0016", "1.2.840.10008.5.1.4.1.1.2");  // CT Image Storage
    itk::EncapsulateMetaData<std::string>(d, "0008|0018", seriesUid + "." + std::to_string(s + 1));
    itk::EncapsulateMetaData<std::string>(d, "0010|0010", "lhvis^test");
    itk::EncapsulateMetaData<std::string>(d, "0020|000d", "1.2.826.0.1.3680043.2.1125.99");
    itk::EncapsulateMetaData<std::string>(d, "0020|000e", seriesUid);
    itk::EncapsulateMetaData<std::string>(d, "0020|0013", std::to_string(s + 1));
    itk::EncapsulateMetaData<std::string>(d, "0020|0032", "0\\0\\" + std::to_string(2 * s));
    itk::EncapsulateMetaData<std::string>(d, "0020|0037", "1\\0\\0\\0\\1\\0");
    itk::EncapsulateMetaData<std::string>(d, "0028|0030", "0.5\\0.5");
    itk::EncapsulateMetaData<std::string>(d, "0018|0050", "2");
    dictPointers.push_back(&d);
    names.push_back((dir / (prefix + std::to_string(s + 1) + ".dcm")).string());
  }
  auto writer = itk::ImageSeriesWriter<Image, Slice>::New();
  writer->SetInput(img);
  writer->SetImageIO(io);
  writer->SetFileNames(names);
  writer->SetMetaDataDictionaryArray(&dictPointers);
  writer->Update();
}

TEST(CliInput, DicomFolderWithTwoSeries) {
  TempDir tmp;
  const std::string a = "1.2.826.0.1.3680043.2.1125.1.1", b = "1.2.826.0.1.3680043.2.1125.1.2";
  writeDicomSeries(tmp.path(), a, "a", 100);
  writeDicomSeries(tmp.path(), b, "b", -100);
  const std::string line = errorLine(runLhvis({"info", tmp.path().string()}));
  EXPECT_TRUE(line.starts_with(tmp.path().string() + ": holds 2 DICOM series (")) << line;
  EXPECT_NE(line.find(a), std::string::npos) << line;
  EXPECT_NE(line.find(b), std::string::npos) << line;
  EXPECT_TRUE(line.ends_with("); pick one with --series UID")) << line;
  // Each series reads on its own, so the folder above failed for the mix alone.
  for (const auto& [uid, base] : {std::pair<std::string, int>{a, 100}, std::pair<std::string, int>{b, -100}}) {
    const RunResult r = runLhvis({"info", tmp.path().string(), "--series", uid, "--json"});
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["dims"], (std::vector<int64_t>{4, 4, 3}));
    EXPECT_EQ(j["range"], (std::vector<double>{double(base), double(base + 47)}));
    EXPECT_NEAR(j["spacing"][2].get<double>(), 2.0, 1e-6);
  }
  expectError(runLhvis({"info", tmp.path().string(), "--series", "1.2.3"}), tmp.path(), "holds no DICOM series 1.2.3");
  // A prefix of both UIDs picks neither.
  const std::string both = "1.2.826.0.1.3680043.2.1125.1";
  const std::string line2 = errorLine(runLhvis({"info", tmp.path().string(), "--series", both}));
  EXPECT_TRUE(line2.starts_with(tmp.path().string() + ": --series " + both + " matches 2 DICOM series (")) << line2;
}

TEST(CliInput, DicomEmptyFolder) {
  TempDir tmp;
  fs::create_directory(tmp / "empty");
  expectError(runLhvis({"info", (tmp / "empty").string()}), tmp / "empty", "holds no DICOM images");
}

TEST(CliInput, DicomFolderWithOnlyText) {
  TempDir tmp;
  fs::create_directory(tmp / "notes");
  writeFile(tmp / "notes" / "readme.txt", "no images here\n");
  expectError(runLhvis({"info", (tmp / "notes").string()}), tmp / "notes", "holds no DICOM images");
}

// ---------------------------------------------------------------------------------------------
// `lhvis phantom`.

TEST(CliPhantom, WritesAFileInfoReads) {
  TempDir tmp;
  for (const char* name : {"p.nrrd", "p.mha", "p.mhd"}) {
    const fs::path out = tmp / name;
    const RunResult w = runLhvis({"phantom", "--kind", "nested", "--size", "32,30,28", "--spacing", "1,1,2", "--noise", "0",
                                  "--type", "int16", "-o", out.string()});
    ASSERT_EQ(w.exitCode, 0) << w.err;
    EXPECT_TRUE(w.err.starts_with("wrote " + out.string() + ": nested phantom 32x30x28 int16, materials air=-1000 "
                                                            "tissue=40 bone=1000"))
        << w.err;
    const RunResult r = runLhvis({"info", out.string(), "--json"});
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["dims"], (std::vector<int64_t>{32, 30, 28}));
    EXPECT_EQ(j["voxel_type"], "int16");
    EXPECT_EQ(j["spacing"], (std::vector<double>{1, 1, 2}));
    // Noise-free: air in the corners, bone in the middle (inner radius 5 sigma and more).
    EXPECT_EQ(j["range"], (std::vector<double>{-1000, 1000}));
  }
  EXPECT_EQ(entries(tmp.path()), (std::set<std::string>{"p.nrrd", "p.mha", "p.mhd", "p.zraw"}));
  const RunResult q = runLhvis({"phantom", "--kind", "balls", "--size", "16", "-q", "-o", (tmp / "q.nrrd").string()});
  EXPECT_EQ(q.exitCode, 0);
  EXPECT_EQ(q.err, "") << "--quiet";
}

TEST(CliPhantom, UnknownKind) {
  TempDir tmp;
  EXPECT_EQ(errorLine(runLhvis({"phantom", "--kind", "cube", "-o", (tmp / "p.nrrd").string()})),
            "--kind cube: unknown phantom (nested, balls, junction, container, thinlayer, five, head)");
  EXPECT_TRUE(entries(tmp.path()).empty());
}

TEST(CliPhantom, MissingOutputFolder) {
  TempDir tmp;
  const fs::path out = tmp / "nowhere" / "p.nrrd";
  expectError(runLhvis({"phantom", "--size", "8", "-o", out.string()}), out,
              "cannot write: folder " + (tmp / "nowhere").string() + " does not exist");
  EXPECT_TRUE(entries(tmp.path()).empty()) << "neither the file nor the folder was created";
}

TEST(CliPhantom, BadOptionsLeaveNoFile) {
  TempDir tmp;
  const std::string out = (tmp / "p.nrrd").string();
  EXPECT_EQ(errorLine(runLhvis({"phantom", "--size", "1", "-o", out})),
            "--size: dimensions 1x1x1 must each be at least 2 and at most 2^40 voxels in all");
  EXPECT_EQ(errorLine(runLhvis({"phantom", "--type", "float64", "-o", out})),
            "--type float64: unsupported voxel type (uint8 int8 uint16 int16 uint32 int32 float32)");
  EXPECT_EQ(errorLine(runLhvis({"phantom", "--blur", "0", "-o", out})), "--blur: 0 is outside (0, 16] voxels");
  expectError(runLhvis({"phantom", "--size", "8", "-o", (tmp / "p.png").string()}), tmp / "p.png",
              "cannot write this format: use .nrrd, .mha or .mhd");
  EXPECT_TRUE(entries(tmp.path()).empty());
}

// A write that fails half way (the file size limit stands in for a full disk): one line, exit 2,
// and neither the target nor the temporary file remains.
TEST(CliPhantom, WriteFailureLeavesNoPartialFile) {
  TempDir tmp;
  const fs::path out = tmp / "p.nrrd";
  // Ignoring SIGXFSZ makes an over-limit write fail with EFBIG instead of killing the process.
  const RunResult r = runLhvis({"phantom", "--size", "48", "-o", out.string()}, "trap '' XFSZ; ulimit -f 8;");
  expectErrorStart(r, out, "write failed: ");
  EXPECT_TRUE(entries(tmp.path()).empty());
}

}  // namespace
}  // namespace lhvis
