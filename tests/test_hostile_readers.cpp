#include <algorithm>
// Hostile files through every reader entry point (issue 12): each is built here byte by byte (DICOM
// through ITK's own writer, then corrupted), read by the real executable (`lhvis info`) under a
// time limit and, where the header claims gigabytes, a 2 GB address-space limit. Every one must
// end with exit status 2 and exactly one line on stderr that names the file: no crash inside a
// library, no hang, no lie accepted, no allocation of a claim the file cannot hold, no library
// text beside lhvis' line.
#include <sys/stat.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <itkGDCMImageIO.h>
#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkMetaDataObject.h>
#include <itkRGBPixel.h>

#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

struct Hostile {
  int exitCode = -1;
  std::string err;
  double seconds = 0;
};

// `lhvis info file` with a 20 s limit (exit 124 when it hangs) and no allocation beyond 2 GB.
Hostile readHostile(const fs::path& file) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto r = test::runLhvis({"info", file.string()}, test::noGiantAllocation(2000) + " timeout -s KILL 20");
  Hostile h;
  h.exitCode = r.exitCode;
  h.err = r.err;
  h.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return h;
}

// The hostile file is refused cleanly: exit 2, one line naming subject, in bounded time. Returns
// the line for further checks.
std::string expectRefused(const fs::path& file, const std::string& subject = "") {
  const Hostile h = readHostile(file);
  const std::string name = subject.empty() ? file.string() : subject;
  EXPECT_EQ(h.exitCode, 2) << file << "\nstderr:\n" << h.err;
  EXPECT_LT(h.seconds, 15.0) << file;
  EXPECT_FALSE(h.err.empty()) << file;
  if (!h.err.empty()) {
    EXPECT_EQ(h.err.back(), '\n') << h.err;
    EXPECT_EQ(std::count(h.err.begin(), h.err.end(), '\n'), 1) << "more than one line on stderr:\n" << h.err;
  }
  EXPECT_NE(h.err.find(name), std::string::npos) << "the line does not name " << name << ":\n" << h.err;
  EXPECT_TRUE(h.err.starts_with("lhvis: ")) << h.err;
  return h.err;
}

void writeBytes(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string readBytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

using test::deflated;

void setLe32(std::string& s, std::size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) s[at + static_cast<std::size_t>(i)] = static_cast<char>((v >> (8 * i)) & 0xff);
}

// ---------------------------------------------------------------------------------------------
// NIfTI-1 bytes: a 348-byte header, 4 bytes of extension flags, then payloadBytes of voxels.
struct NiftiSpec {
  int16_t dims[3] = {4, 4, 4};
  int16_t datatype = 2;  // uint8
  int16_t bitpix = 8;
  float pixdim[3] = {1, 1, 1};
  int32_t sizeofHdr = 348;
  std::string magic = std::string("n+1\0", 4);
  float voxOffset = 352;
};

std::string niftiHeader(const NiftiSpec& s) {
  std::string h(352, '\0');
  auto put = [&](std::size_t at, const void* v, std::size_t n) { std::memcpy(h.data() + at, v, n); };
  put(0, &s.sizeofHdr, 4);
  const int16_t dim[8] = {3, s.dims[0], s.dims[1], s.dims[2], 1, 1, 1, 1};
  put(40, dim, sizeof dim);
  put(70, &s.datatype, 2);
  put(72, &s.bitpix, 2);
  const float pixdim[8] = {1, s.pixdim[0], s.pixdim[1], s.pixdim[2], 1, 1, 1, 1};
  put(76, pixdim, sizeof pixdim);
  put(108, &s.voxOffset, 4);
  const float slope = 1;
  put(112, &slope, 4);
  put(344, s.magic.data(), 4);
  return h;
}

// The same header in the other byte order (big-endian on this machine): every field's bytes reversed.
std::string niftiHeaderSwapped(const NiftiSpec& s) {
  std::string h = niftiHeader(s);
  auto reverse = [&](std::size_t at, std::size_t size, std::size_t count) {
    for (std::size_t i = 0; i < count; ++i) std::reverse(h.begin() + static_cast<std::ptrdiff_t>(at + i * size),
                                                         h.begin() + static_cast<std::ptrdiff_t>(at + (i + 1) * size));
  };
  reverse(0, 4, 1);    // sizeof_hdr
  reverse(40, 2, 8);   // dim
  reverse(70, 2, 2);   // datatype, bitpix
  reverse(76, 4, 8);   // pixdim
  reverse(108, 4, 2);  // vox_offset, scl_slope
  return h;
}

std::string niftiFile(const NiftiSpec& s, std::size_t payloadBytes) {
  return niftiHeader(s) + std::string(payloadBytes, '\x05');
}

const std::string kMetaStart = "ObjectType = Image\nNDims = 3\n";

// ---------------------------------------------------------------------------------------------
// DICOM slices through ITK's GDCM writer (as test_dicom_series.cpp writes them).
void writeDicomSlice(const fs::path& file, int z = 0, int width = 16, int height = 16) {
  using Image = itk::Image<uint16_t, 3>;
  auto img = Image::New();
  Image::SizeType size;
  size[0] = static_cast<itk::SizeValueType>(width), size[1] = static_cast<itk::SizeValueType>(height), size[2] = 1;
  img->SetRegions(size);
  img->Allocate();
  const double spacing[3] = {0.5, 0.75, 2};
  img->SetSpacing(spacing);
  for (int i = 0; i < width * height; ++i) img->GetBufferPointer()[i] = static_cast<uint16_t>(i * 7 % 301);
  itk::MetaDataDictionary d;
  itk::EncapsulateMetaData<std::string>(d, "0008|0060", "CT");
  itk::EncapsulateMetaData<std::string>(d, "0008|0016", "1.2.840.10008.5.1.4.1.1.2");
  itk::EncapsulateMetaData<std::string>(d, "0020|000d", "1.2.826.0.1.3680043.2.1125.98");
  itk::EncapsulateMetaData<std::string>(d, "0020|000e", "1.2.826.0.1.3680043.2.1125.8.1");
  itk::EncapsulateMetaData<std::string>(d, "0020|0013", std::to_string(z + 1));
  itk::EncapsulateMetaData<std::string>(d, "0020|0032", "0\\0\\" + std::to_string(2 * z));
  itk::EncapsulateMetaData<std::string>(d, "0020|0037", "1\\0\\0\\0\\1\\0");
  itk::EncapsulateMetaData<std::string>(d, "0028|0030", "0.5\\0.75");
  img->SetMetaDataDictionary(d);
  auto io = itk::GDCMImageIO::New();
  io->KeepOriginalUIDOn();
  auto writer = itk::ImageFileWriter<Image>::New();
  writer->SetInput(img);
  writer->SetImageIO(io);
  writer->SetFileName(file.string());
  writer->Update();
}

// The offset of an element's value in a slice ITK's writer wrote (implicit VR little endian after
// the meta group), or npos.
std::size_t dicomValueAt(const std::string& f, uint16_t group, uint16_t element) {
  std::string tag(4, '\0');
  tag[0] = static_cast<char>(group & 0xff), tag[1] = static_cast<char>(group >> 8);
  tag[2] = static_cast<char>(element & 0xff), tag[3] = static_cast<char>(element >> 8);
  const auto at = f.find(tag, 132);
  return at == std::string::npos ? at : at + 8;
}

// =============================================================================================
// 1. Crashes inside libraries before lhvis' checks.

TEST(HostileReaders, DataFilePatternsWithWideFieldsOrOverflowingRangesAreRefused) {
  test::TempDir tmp;
  writeBytes(tmp / "f001.raw", std::string(8, '\1'));
  const std::string nrrd = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n";
  const std::vector<std::string> patterns = {
      "f%0999999d.raw 1 2 1 2",  // heap corruption inside teem
      "f%999d.raw 1 2 1 2",
      "f%d.raw -9223372036854775808 0 -1 2",  // (hi - lo) / step overflows: SIGFPE
      "f%d.raw 9223372036854775807 -9223372036854775808 -1 2",
      "f%d.raw 1 2000000000 1 2",  // two billion files
      "f%d.raw 1 99999999999999999999 1 2",
  };
  int i = 0;
  for (const auto& p : patterns) {
    const fs::path nhdr = tmp / ("p" + std::to_string(i) + ".nhdr");
    writeBytes(nhdr, nrrd + "data file: " + p + "\n\n");
    expectRefused(nhdr);
    const fs::path mhd = tmp / ("p" + std::to_string(i++) + ".mhd");
    const std::string mpattern = p.substr(0, p.rfind(' '));  // MetaImage has no sub-dimension
    writeBytes(mhd, kMetaStart + "DimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = " + mpattern + "\n");
    expectRefused(mhd);
  }
}

TEST(HostileReaders, DicomPreambleOnlyIsRefused) {
  test::TempDir tmp;
  writeBytes(tmp / "pre.dcm", std::string(128, '\0') + "DICM");
  expectRefused(tmp / "pre.dcm");
  // The same file among real slices of a folder.
  fs::create_directories(tmp / "series");
  writeDicomSlice(tmp / "series" / "a.dcm", 0);
  writeDicomSlice(tmp / "series" / "b.dcm", 1);
  writeBytes(tmp / "series" / "c.dcm", std::string(128, '\0') + "DICM");
  expectRefused(tmp / "series", (tmp / "series").string());
}

TEST(HostileReaders, DicomRowsAndColumnsLargerThanThePixelDataAreRefused) {
  test::TempDir tmp;
  writeDicomSlice(tmp / "ok.dcm");
  const std::string ok = readBytes(tmp / "ok.dcm");
  const auto rows = dicomValueAt(ok, 0x0028, 0x0010), cols = dicomValueAt(ok, 0x0028, 0x0011);
  ASSERT_NE(rows, std::string::npos);
  ASSERT_NE(cols, std::string::npos);
  std::string bad = ok;
  bad[rows] = bad[cols] = '\0', bad[rows + 1] = bad[cols + 1] = '\x10';  // 4096 x 4096
  writeBytes(tmp / "lie.dcm", bad);
  const std::string line = expectRefused(tmp / "lie.dcm");
  EXPECT_NE(line.find("4096"), std::string::npos) << line;
  fs::create_directories(tmp / "series");
  writeDicomSlice(tmp / "series" / "a.dcm", 0);
  writeBytes(tmp / "series" / "b.dcm", bad);
  expectRefused(tmp / "series", (tmp / "series").string());
  // Valid slices still read.
  EXPECT_EQ(test::runLhvis({"info", (tmp / "ok.dcm").string()}).exitCode, 0);
}

// =============================================================================================
// 2. Hangs.

TEST(HostileReaders, MetaImageNDimsNegativeOrHugeIsRefused) {
  test::TempDir tmp;
  for (const std::string nd : {"-1", "-2147483648", "1000000000", "3.5", "x"}) {
    const fs::path f = tmp / ("nd" + std::to_string(std::hash<std::string>()(nd) % 1000) + ".mha");
    writeBytes(f, "ObjectType = Image\nNDims = " + nd +
                      "\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n" + std::string(8, '\0'));
    const std::string line = expectRefused(f);
    EXPECT_NE(line.find("NDims"), std::string::npos) << line;
  }
  // DimSize: as written, never wrapped.
  writeBytes(tmp / "neg.mha",
             kMetaStart + "DimSize = -4 4 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n" + std::string(64, '\0'));
  const std::string line = expectRefused(tmp / "neg.mha");
  EXPECT_NE(line.find("-4"), std::string::npos) << line;
  EXPECT_EQ(line.find("4294967292"), std::string::npos) << line;
  writeBytes(tmp / "few.mha",
             kMetaStart + "DimSize = 4 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n" + std::string(64, '\0'));
  expectRefused(tmp / "few.mha");
}

TEST(HostileReaders, FifosAndDevicesAreRefusedWithoutBlocking) {
  test::TempDir tmp;
  ASSERT_EQ(::mkfifo((tmp / "in.nrrd").c_str(), 0600), 0);
  expectRefused(tmp / "in.nrrd");
  ASSERT_EQ(::mkfifo((tmp / "pipe.raw").c_str(), 0600), 0);
  writeBytes(tmp / "d.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: pipe.raw\n\n");
  std::string line = expectRefused(tmp / "d.nhdr");
  EXPECT_NE(line.find("pipe.raw"), std::string::npos) << line;
  writeBytes(tmp / "d.mhd", kMetaStart + "DimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = pipe.raw\n");
  line = expectRefused(tmp / "d.mhd");
  EXPECT_NE(line.find("pipe.raw"), std::string::npos) << line;
  // A data file list naming the pipe.
  writeBytes(tmp / "l.nhdr",
             "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: LIST\npipe.raw\npipe.raw\n");
  expectRefused(tmp / "l.nhdr");
  // A pipe among DICOM slices.
  fs::create_directories(tmp / "series");
  writeDicomSlice(tmp / "series" / "a.dcm", 0);
  ASSERT_EQ(::mkfifo((tmp / "series" / "b.dcm").c_str(), 0600), 0);
  line = expectRefused(tmp / "series", (tmp / "series").string());
  EXPECT_NE(line.find("b.dcm"), std::string::npos) << line;
  // Devices.
  expectRefused("/dev/zero");
  fs::create_symlink("/dev/zero", tmp / "zero.nrrd");
  expectRefused(tmp / "zero.nrrd");
  writeBytes(tmp / "z.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: /dev/zero\n\n");
  expectRefused(tmp / "z.nhdr");
}

// =============================================================================================
// 3. Lies accepted with exit 0.

TEST(HostileReaders, NiftiWithOddBitpixOrSizeofHdrOrShortPairsIsRefused) {
  test::TempDir tmp;
  NiftiSpec s;
  s.dims[0] = s.dims[1] = s.dims[2] = 40;  // 64000 bytes claimed
  // Valid: reads.
  writeBytes(tmp / "ok.nii", niftiFile(s, 64000));
  EXPECT_EQ(test::runLhvis({"info", (tmp / "ok.nii").string()}).exitCode, 0);
  for (int16_t bitpix : {int16_t{7}, int16_t{0}, int16_t{-8}, int16_t{12}}) {
    NiftiSpec b = s;
    b.bitpix = bitpix;
    const fs::path f = tmp / ("bitpix" + std::to_string(bitpix + 100) + ".nii");
    writeBytes(f, niftiFile(b, 100));
    expectRefused(f);
  }
  for (int32_t size : {349, 0, -348, 540}) {
    NiftiSpec b = s;
    b.sizeofHdr = size;
    const fs::path f = tmp / ("sizeof" + std::to_string(size + 1000) + ".nii");
    writeBytes(f, niftiFile(b, 100));
    expectRefused(f);
  }
  // A .hdr/.img pair whose image file is short.
  NiftiSpec pair = s;
  pair.magic = std::string("ni1\0", 4);
  pair.voxOffset = 0;
  writeBytes(tmp / "pair.hdr", niftiHeader(pair).substr(0, 348));
  writeBytes(tmp / "pair.img", std::string(100, '\1'));
  const std::string line = expectRefused(tmp / "pair.hdr");
  EXPECT_NE(line.find("pair.img"), std::string::npos) << line;
  writeBytes(tmp / "pair.img", std::string(64000, '\1'));
  EXPECT_EQ(test::runLhvis({"info", (tmp / "pair.hdr").string()}).exitCode, 0);
  // Big-endian: the checks read the header's floats by their bytes (a fractional spacing and
  // vox_offset 352 were once byte-swapped as integer values and refused).
  NiftiSpec big = s;
  big.pixdim[0] = 0.5f;
  writeBytes(tmp / "big.nii", niftiHeaderSwapped(big) + std::string(64000, '\x05'));
  const test::RunResult r = test::runLhvis({"info", (tmp / "big.nii").string()});
  EXPECT_EQ(r.exitCode, 0) << r.err;
  EXPECT_NE(r.out.find("0.5"), std::string::npos) << r.out;
  big.bitpix = 7;
  writeBytes(tmp / "big_bitpix.nii", niftiHeaderSwapped(big) + std::string(100, '\x05'));
  expectRefused(tmp / "big_bitpix.nii");
}

TEST(HostileReaders, NiftiGzipWithForgedTrailerIsRefusedFast) {
  test::TempDir tmp;
  NiftiSpec s;
  s.dims[0] = 2000, s.dims[1] = 1000, s.dims[2] = 1000;  // 2 GB claimed
  std::string gz = deflated(niftiFile(s, 1000), true);
  setLe32(gz, gz.size() - 4, static_cast<uint32_t>(352 + uint64_t{2000} * 1000 * 1000));
  writeBytes(tmp / "forged.nii.gz", gz);
  expectRefused(tmp / "forged.nii.gz");
  // A trailer that matches a claim the stream could hold, over a short stream.
  NiftiSpec small = s;
  small.dims[0] = small.dims[1] = small.dims[2] = 40;
  std::string data = niftiFile(small, 64000);
  for (std::size_t i = 352; i < data.size(); ++i) data[i] = static_cast<char>(i * 2654435761u >> 24);
  gz = deflated(data.substr(0, 352 + 30000), true);
  setLe32(gz, gz.size() - 4, 352 + 64000);
  writeBytes(tmp / "short.nii.gz", gz);
  expectRefused(tmp / "short.nii.gz");
}

TEST(HostileReaders, MetaImageLiesAboutItsPayloadAreRefused) {
  test::TempDir tmp;
  const std::string head = kMetaStart + "DimSize = 40 40 40\nElementType = MET_UCHAR\n";  // 64000 bytes
  std::string data(64000, '\0');
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = static_cast<char>(i * 2654435761u >> 24);
  const std::string z = deflated(data, false);
  // Valid files read.
  writeBytes(tmp / "ok.mha", head + "CompressedData = True\nCompressedDataSize = " + std::to_string(z.size()) +
                                 "\nElementDataFile = LOCAL\n" + z);
  ASSERT_EQ(test::runLhvis({"info", (tmp / "ok.mha").string()}).exitCode, 0);
  writeBytes(tmp / "end.mha", head + "HeaderSize = -1\nElementDataFile = LOCAL\n" + data);
  EXPECT_EQ(test::runLhvis({"info", (tmp / "end.mha").string()}).exitCode, 0);

  const std::string local = head + "ElementDataFile = LOCAL\n";
  // MetaIO counts a positive HeaderSize from the start of the file, LOCAL data included.
  char hs[16];
  std::snprintf(hs, sizeof hs, "%05zu", local.size() + 19 + 100);  // "HeaderSize = 00nnn\n" is 19 characters
  writeBytes(tmp / "skip.mha", head + "HeaderSize = " + hs + "\n" + "ElementDataFile = LOCAL\n" +
                                   std::string(100, '\0') + data);
  EXPECT_EQ(test::runLhvis({"info", (tmp / "skip.mha").string()}).exitCode, 0);
  writeBytes(tmp / "skipfar.mha", head + "HeaderSize = 30000\nElementDataFile = LOCAL\n" + data);
  expectRefused(tmp / "skipfar.mha");
  writeBytes(tmp / "endshort.mha", head + "HeaderSize = -1\nElementDataFile = LOCAL\n" + data.substr(0, 1000));
  expectRefused(tmp / "endshort.mha");
  writeBytes(tmp / "hs.mha", head + "HeaderSize = -7\nElementDataFile = LOCAL\n" + data);
  expectRefused(tmp / "hs.mha");
  // CompressedDataSize smaller than the stream: MetaIO inflates only that much.
  writeBytes(tmp / "smaller.mha", head + "CompressedData = True\nCompressedDataSize = " + std::to_string(z.size() / 2) +
                                      "\nElementDataFile = LOCAL\n" + z);
  expectRefused(tmp / "smaller.mha");
  // Missing CompressedDataSize, over a short stream.
  writeBytes(tmp / "missing.mha",
             head + "CompressedData = True\nElementDataFile = LOCAL\n" + deflated(data.substr(0, 30000), false));
  expectRefused(tmp / "missing.mha");
  // Duplicated keys.
  writeBytes(tmp / "dupsize.mha", head + "CompressedData = True\nCompressedDataSize = " + std::to_string(z.size()) +
                                      "\nCompressedDataSize = 10\nElementDataFile = LOCAL\n" + z);
  expectRefused(tmp / "dupsize.mha");
  writeBytes(tmp / "dupcomp.mha", head + "CompressedData = False\nCompressedData = True\nCompressedDataSize = " +
                                      std::to_string(z.size()) + "\nElementDataFile = LOCAL\n" + z);
  expectRefused(tmp / "dupcomp.mha");
  // CompressedDataSize without CompressedData.
  writeBytes(tmp / "nocomp.mha", head + "CompressedDataSize = " + std::to_string(z.size()) +
                                     "\nElementDataFile = LOCAL\n" + z);
  expectRefused(tmp / "nocomp.mha");
}

TEST(HostileReaders, DicomCutInsideItsPixelDataIsRefused) {
  test::TempDir tmp;
  writeDicomSlice(tmp / "ok.dcm");
  const std::string ok = readBytes(tmp / "ok.dcm");
  writeBytes(tmp / "cut.dcm", ok.substr(0, ok.size() - 100));
  expectRefused(tmp / "cut.dcm");
  fs::create_directories(tmp / "series");
  writeDicomSlice(tmp / "series" / "a.dcm", 0);
  writeBytes(tmp / "series" / "b.dcm", ok.substr(0, ok.size() - 100));
  expectRefused(tmp / "series", (tmp / "series").string());
}

TEST(HostileReaders, ZeroNegativeOrNanSpacingIsAnErrorNamingTheField) {
  test::TempDir tmp;
  for (float bad : {0.0f, std::nanf(""), HUGE_VALF}) {
    NiftiSpec s;
    s.pixdim[1] = bad;
    const fs::path f = tmp / ("pixdim" + std::string(bad == 0 ? "zero" : std::isnan(bad) ? "nan" : "inf") + ".nii");
    writeBytes(f, niftiFile(s, 64));
    const std::string line = expectRefused(f);
    EXPECT_NE(line.find("pixdim"), std::string::npos) << line;
  }
  writeDicomSlice(tmp / "ok.dcm");
  const std::string ok = readBytes(tmp / "ok.dcm");
  const auto at = ok.find(".75\\.5");  // PixelSpacing: row spacing (y), then column spacing (x)
  ASSERT_NE(at, std::string::npos);
  for (const std::string v : {"0.0\\.5", "-.7\\.5", ".75\\0 "}) {
    std::string bad = ok;
    bad.replace(at, 6, v);
    const fs::path f = tmp / ("sp" + std::to_string(std::hash<std::string>()(v) % 1000) + ".dcm");
    writeBytes(f, bad);
    const std::string line = expectRefused(f);
    EXPECT_NE(line.find("PixelSpacing"), std::string::npos) << line;
    fs::create_directories(tmp / f.stem());
    writeDicomSlice(tmp / f.stem() / "a.dcm", 0);
    writeBytes(tmp / f.stem() / "b.dcm", bad);
    expectRefused(tmp / f.stem(), (tmp / f.stem()).string());
  }
}

TEST(HostileReaders, FractionalOrNonNumericSizesAreRefused) {
  test::TempDir tmp;
  for (const std::string sizes : {"10.5 2 2", "10 2 2x", "1e1 2 2", "10 2 +2"}) {
    const fs::path f = tmp / ("s" + std::to_string(std::hash<std::string>()(sizes) % 1000) + ".nrrd");
    writeBytes(f, "NRRD0004\ntype: uint8\ndimension: 3\nsizes: " + sizes + "\nencoding: raw\n\n" + std::string(40, '\0'));
    const std::string line = expectRefused(f);
    EXPECT_NE(line.find(sizes), std::string::npos) << line;
    const fs::path m = f.string() + ".mha";
    writeBytes(m, kMetaStart + "DimSize = " + sizes + "\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n" +
                      std::string(40, '\0'));
    expectRefused(m);
  }
}

TEST(HostileReaders, ColourDicomIsRefused) {
  test::TempDir tmp;
  using Pixel = itk::RGBPixel<unsigned char>;
  using Image = itk::Image<Pixel, 2>;
  auto img = Image::New();
  Image::SizeType size;
  size.Fill(8);
  img->SetRegions(size);
  img->Allocate();
  img->FillBuffer(Pixel(static_cast<unsigned char>(9)));
  auto writer = itk::ImageFileWriter<Image>::New();
  writer->SetInput(img);
  writer->SetImageIO(itk::GDCMImageIO::New());
  writer->SetFileName((tmp / "rgb.dcm").string());
  writer->Update();
  std::string line = expectRefused(tmp / "rgb.dcm");
  EXPECT_NE(line.find("3 samples per pixel (colour)"), std::string::npos) << line;
  fs::create_directories(tmp / "series");
  fs::copy_file(tmp / "rgb.dcm", tmp / "series" / "rgb.dcm");
  line = expectRefused(tmp / "series", (tmp / "series").string());
  EXPECT_NE(line.find("3 samples per pixel (colour)"), std::string::npos) << line;
}

// =============================================================================================
// 4. Allocation before the claim is checked (run under a 2 GB address-space limit).

TEST(HostileReaders, HugeNrrdClaimsAreRefusedBeforeAllocating) {
  test::TempDir tmp;
  const std::string head = "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 1500 1000 1000\n";  // 3 GB
  const uint64_t claim = uint64_t{3'000'000'000};
  // gzip with a trailer forged to the claim.
  std::string gz = deflated(std::string(100000, '\0'), true);
  setLe32(gz, gz.size() - 4, static_cast<uint32_t>(claim));
  writeBytes(tmp / "trailer.nrrd", head + "encoding: gzip\n\n" + gz);
  expectRefused(tmp / "trailer.nrrd");
  writeBytes(tmp / "trailer.raw.gz", gz);
  writeBytes(tmp / "trailer.nhdr", head + "encoding: gzip\ndata file: trailer.raw.gz\n\n");
  expectRefused(tmp / "trailer.nhdr");
  // line skip, byte skip -1, gzip with byte skip.
  writeBytes(tmp / "lines.nrrd", head + "encoding: raw\nline skip: 1\n\n" + std::string(1000, '\n'));
  expectRefused(tmp / "lines.nrrd");
  writeBytes(tmp / "end.nrrd", head + "encoding: raw\nbyte skip: -1\n\n" + std::string(1000, '\0'));
  expectRefused(tmp / "end.nrrd");
  writeBytes(tmp / "gzskip.nrrd", head + "encoding: gzip\nbyte skip: 4\n\n" + gz);
  expectRefused(tmp / "gzskip.nrrd");
  // A header longer than 64 KiB.
  std::string comments;
  while (comments.size() < 100000) comments += "# a comment line that makes the header long\n";
  writeBytes(tmp / "long.nrrd", head + comments + "encoding: raw\n\n" + std::string(1000, '\0'));
  expectRefused(tmp / "long.nrrd");
  writeBytes(tmp / "longgz.nrrd", head + comments + "encoding: gzip\n\n" + gz);
  expectRefused(tmp / "longgz.nrrd");
  // MetaImage and NIfTI headers longer than what a header check reads.
  writeBytes(tmp / "long.mha", kMetaStart + "DimSize = 1500 1000 1000\nElementType = MET_USHORT\n" + comments +
                                   "ElementDataFile = LOCAL\n" + std::string(1000, '\0'));
  expectRefused(tmp / "long.mha");
}

TEST(HostileReaders, ClaimsBeyondWhatTheMachineCanHoldAreRefused) {
  test::TempDir tmp;
  // 32767^3 int16 = 70 TB: beyond any machine's memory.
  writeBytes(tmp / "huge.nrrd",
             "NRRD0004\ntype: int16\ndimension: 3\nsizes: 32767 32767 32767\nendian: little\nencoding: raw\n\n" + std::string(10, '\0'));
  std::string line = expectRefused(tmp / "huge.nrrd");
  EXPECT_NE(line.find("memory"), std::string::npos) << line;
  // Above half the machine's memory (here forced to 1 MB) although the file could hold it.
  writeBytes(tmp / "big.nrrd",
             "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 100 100 200\nencoding: raw\n\n" + std::string(2'000'000, '\0'));
  const auto r = test::runLhvis({"info", (tmp / "big.nrrd").string()}, "LHVIS_MAX_VOLUME_BYTES=1000000");
  EXPECT_EQ(r.exitCode, 2) << r.err;
  EXPECT_NE(r.err.find("memory"), std::string::npos) << r.err;
}

// =============================================================================================
// 5. Library diagnostics stay out of stderr.

TEST(HostileReaders, LibraryTextIsFoldedIntoOneLine) {
  test::TempDir tmp;
  // MetaIO: an ElementType it does not know, a truncated header.
  writeBytes(tmp / "type.mha", kMetaStart + "DimSize = 2 2 2\nElementType = MET_BOGUS\nElementDataFile = LOCAL\n" +
                                   std::string(8, '\0'));
  expectRefused(tmp / "type.mha");
  writeBytes(tmp / "nodata.mha", kMetaStart + "DimSize = 2 2 2\nElementType = MET_UCHAR\n");
  expectRefused(tmp / "nodata.mha");
  // niftilib: a datatype it does not know, a dim[0] out of range.
  NiftiSpec s;
  s.datatype = 17;
  writeBytes(tmp / "dt.nii", niftiFile(s, 64));
  expectRefused(tmp / "dt.nii");
  std::string bytes = niftiFile(NiftiSpec{}, 64);
  bytes[40] = 9;
  writeBytes(tmp / "dim0.nii", bytes);
  expectRefused(tmp / "dim0.nii");
  NiftiSpec neg;
  neg.dims[0] = -4;
  writeBytes(tmp / "neg.nii", niftiFile(neg, 64));
  const std::string line = expectRefused(tmp / "neg.nii");
  EXPECT_NE(line.find("-4"), std::string::npos) << line;
  // GDCM: a DICOM file cut inside its header.
  writeDicomSlice(tmp / "ok.dcm");
  const std::string ok = readBytes(tmp / "ok.dcm");
  for (std::size_t cut : {std::size_t{140}, std::size_t{200}, std::size_t{300}, ok.size() / 2}) {
    const fs::path f = tmp / ("cut" + std::to_string(cut) + ".dcm");
    writeBytes(f, ok.substr(0, cut));
    expectRefused(f);
  }
}

}  // namespace
}  // namespace lhvis
