// Writers against readers: every writer and encoding, every voxel type, an oblique geometry; what
// lhvis writes read through ITK directly, and what ITK writes read by lhvis; the headerless raw
// reader's byte orders and header skip; atomic output.
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <numbers>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

#include <gtest/gtest.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkImageFileWriter.h>
#include <itkMetaImageIO.h>
#include <itkNrrdImageIO.h>

#include "io/atomic_file.hpp"
#include "io/volume_io.hpp"
#include "io/writers.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;
using test::TempDir;

// A rotation by 30 degrees about (1, 2, 2)/3 (Rodrigues' formula): orthonormal, determinant +1 and
// not symmetric, so a writer that lists the matrix by rows where the format wants columns reads
// back as the transpose, the inverse rotation, and fails the comparison.
Mat3d obliqueRotation() {
  const Vec3d n{1.0 / 3, 2.0 / 3, 2.0 / 3};
  const double t = std::numbers::pi / 6, c = std::cos(t), s = std::sin(t);
  const double k[3][3] = {{0, -n.z, n.y}, {n.z, 0, -n.x}, {-n.y, n.x, 0}};
  Mat3d r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r.m[i][j] = (i == j ? c : 0) + s * k[i][j] + (1 - c) * n[i] * n[j];
  return r;
}

Geometry obliqueGeometry() {
  Geometry g;
  g.dims = {5, 4, 3};  // all sides different, so a swapped axis shows
  g.spacing = {0.5, 1.25, 2.0};
  g.origin = {-10.5, 20.25, 3.125};
  g.direction = obliqueRotation();
  return g;
}

// Voxels that cover the type's extremes and distinct values in between.
Volume patternVolume(VoxelType type, const Geometry& g = obliqueGeometry()) {
  Volume v(g, type);
  dispatchVoxelType(type, [&](auto tag) {
    using T = decltype(tag);
    T* d = v.data<T>();
    const int64_t n = v.voxelCount();
    for (int64_t i = 0; i < n; ++i) {
      if constexpr (std::is_floating_point_v<T>) {
        d[i] = static_cast<T>(static_cast<double>(i) * 0.37 - 5.0);
      } else {
        const auto lo = static_cast<long double>(std::numeric_limits<T>::lowest());
        const auto span = static_cast<long double>(std::numeric_limits<T>::max()) - lo + 1;
        d[i] = static_cast<T>(lo + std::fmod(static_cast<long double>(i) * 2654435761.0L, span));
      }
    }
    d[0] = std::numeric_limits<T>::lowest();
    d[1] = std::numeric_limits<T>::max();
    if constexpr (std::is_floating_point_v<T>) {
      d[2] = std::numeric_limits<T>::min();  // smallest normal
      d[3] = -0.0f;
    }
  });
  return v;
}

// Geometry after a round trip. NRRD stores spacing * direction per axis; the reader takes the
// length and divides by it, which may move the last bit or two: 1e-12 relative (and absolute for
// direction cosines) allows that and nothing a wrong row/column order or sign could give (>= 0.1).
void expectSameGeometry(const Geometry& a, const Geometry& b, const std::string& what) {
  EXPECT_EQ(a.dims, b.dims) << what;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(a.spacing[i], b.spacing[i], 1e-12 * b.spacing[i]) << what << " spacing " << i;
    EXPECT_NEAR(a.origin[i], b.origin[i], 1e-12 * std::max(1.0, std::abs(b.origin[i]))) << what << " origin " << i;
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(a.direction.m[i][j], b.direction.m[i][j], 1e-12) << what << " direction " << i << j;
  }
}

void expectSameVolume(const Volume& got, const Volume& want, const std::string& what) {
  EXPECT_EQ(got.type(), want.type()) << what;
  expectSameGeometry(got.geometry(), want.geometry(), what);
  ASSERT_EQ(got.byteSize(), want.byteSize()) << what;
  EXPECT_EQ(std::memcmp(got.bytes(), want.bytes(), want.byteSize()), 0) << what << ": voxels differ";
}

// Every entry of a folder, hidden ones (AtomicFile's temporaries) included.
std::set<std::string> entries(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

TEST(IoRoundTrip, EveryWriterEveryTypeObliqueGeometry) {
  TempDir tmp;
  for (VoxelType type : kAllVoxelTypes) {
    const Volume v = patternVolume(type);
    const std::string t(toString(type));
    struct Case {
      std::string file, format;
      std::set<std::string> files;  // what the folder holds afterwards
      std::function<void(const fs::path&)> write;
    };
    const std::vector<Case> cases = {
        {t + "_gzip.nrrd", "NRRD", {t + "_gzip.nrrd"}, [&](const fs::path& p) { writeNrrd(p, nrrdArrayOf(v), true); }},
        {t + "_raw.nrrd", "NRRD", {t + "_raw.nrrd"}, [&](const fs::path& p) { writeNrrd(p, nrrdArrayOf(v), false); }},
        {t + "_z.mha", "MetaImage", {t + "_z.mha"}, [&](const fs::path& p) { writeMetaImage(p, v, true); }},
        {t + ".mha", "MetaImage", {t + ".mha"}, [&](const fs::path& p) { writeMetaImage(p, v, false); }},
        {t + "_z.mhd", "MetaImage", {t + "_z.mhd", t + "_z.zraw"}, [&](const fs::path& p) { writeMetaImage(p, v, true); }},
        {t + ".mhd", "MetaImage", {t + ".mhd", t + ".raw"}, [&](const fs::path& p) { writeMetaImage(p, v, false); }},
        {t + "_default.nrrd", "NRRD", {t + "_default.nrrd"}, [&](const fs::path& p) { writeVolume(p, v); }},
        {t + "_default.mha", "MetaImage", {t + "_default.mha"}, [&](const fs::path& p) { writeVolume(p, v); }},
    };
    for (const Case& c : cases) {
      const fs::path dir = tmp / (c.file + ".d");
      fs::create_directory(dir);
      c.write(dir / c.file);
      EXPECT_EQ(entries(dir), c.files) << c.file << ": exactly the output, no temporary file";
      ReadReport report;
      const Volume back = readVolume(dir / c.file, {}, &report);
      EXPECT_EQ(report.format, c.format) << c.file;
      expectSameVolume(back, v, c.file);
    }
  }
}

TEST(IoRoundTrip, WriteVolumeRejectsUnknownExtensions) {
  TempDir tmp;
  const Volume v = patternVolume(VoxelType::UInt8);
  for (const char* name : {"x.nhdr", "x.png", "x"}) {
    try {
      writeVolume(tmp / name, v);
      ADD_FAILURE() << name << " was accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  }
  EXPECT_TRUE(entries(tmp.path()).empty());
}

// MetaImage's TransformMatrix: ITK lists the direction matrix column by column (axis 0's world
// direction first). Read lhvis' file with ITK's own MetaImageIO, and lhvis reads ITK's file.
TEST(IoItkInterop, MetaImageTransformMatrixOrderMatchesItk) {
  TempDir tmp;
  const Volume v = patternVolume(VoxelType::Float32);
  const Mat3d r = v.geometry().direction;
  ASSERT_GT(std::abs(r.m[0][1] - r.m[1][0]), 0.1) << "the test needs a non-symmetric matrix";
  writeMetaImage(tmp / "lhvis.mha", v, false);
  auto io = itk::MetaImageIO::New();
  io->SetFileName((tmp / "lhvis.mha").string());
  io->ReadImageInformation();
  for (unsigned c = 0; c < 3; ++c) {
    const auto axis = io->GetDirection(c);  // ITK: the world direction of grid axis c
    for (unsigned row = 0; row < 3; ++row) EXPECT_NEAR(axis[row], r.m[row][c], 1e-15) << "column " << c << " row " << row;
    EXPECT_NEAR(io->GetSpacing(c), v.geometry().spacing[static_cast<int>(c)], 1e-15);
    EXPECT_NEAR(io->GetOrigin(c), v.geometry().origin[static_cast<int>(c)], 1e-15);
  }

  // ITK writes, lhvis reads: .mha and .nrrd.
  using Image = itk::Image<float, 3>;
  auto img = Image::New();
  Image::SizeType size;
  size[0] = 5, size[1] = 4, size[2] = 3;
  img->SetRegions(size);
  img->Allocate();
  std::memcpy(img->GetBufferPointer(), v.bytes(), v.byteSize());
  Image::DirectionType d;
  Image::SpacingType sp;
  Image::PointType org;
  for (unsigned i = 0; i < 3; ++i) {
    sp[i] = v.geometry().spacing[static_cast<int>(i)];
    org[i] = v.geometry().origin[static_cast<int>(i)];
    for (unsigned j = 0; j < 3; ++j) d[i][j] = r.m[i][j];
  }
  img->SetSpacing(sp);
  img->SetOrigin(org);
  img->SetDirection(d);
  for (const char* name : {"itk.mha", "itk.nrrd"}) {
    auto writer = itk::ImageFileWriter<Image>::New();
    if (std::string(name).ends_with(".mha")) writer->SetImageIO(itk::MetaImageIO::New());
    else writer->SetImageIO(itk::NrrdImageIO::New());
    writer->SetFileName((tmp / name).string());
    writer->SetInput(img);
    writer->Update();
    expectSameVolume(readVolume(tmp / name), v, name);
  }
}

// A NRRD whose first axis is a 2-vector (kind "vector", no space direction) over three space
// axes: ITK sees a 3D image with 2 components and lhvis' geometry; lhvis itself refuses it.
TEST(IoItkInterop, NrrdVectorAxisIsComponents) {
  TempDir tmp;
  const Geometry g = obliqueGeometry();
  std::vector<float> data(static_cast<std::size_t>(2 * g.dims.count()));
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = static_cast<float>(i) * 0.5f - 7.0f;
  Volume scalar(g, VoxelType::Float32);
  NrrdArray a = nrrdArrayOf(scalar);
  NrrdAxis vec;
  vec.size = 2;
  vec.kind = "vector";
  a.axes.insert(a.axes.begin(), vec);
  a.data = data.data();
  for (const bool gzip : {true, false}) {
    const fs::path p = tmp / (gzip ? "vec_gz.nrrd" : "vec_raw.nrrd");
    writeNrrd(p, a, gzip);
    auto io = itk::NrrdImageIO::New();
    io->SetFileName(p.string());
    io->ReadImageInformation();
    ASSERT_EQ(io->GetNumberOfDimensions(), 3u) << p;
    EXPECT_EQ(io->GetNumberOfComponents(), 2u);
    EXPECT_EQ(io->GetComponentType(), itk::IOComponentEnum::FLOAT);
    for (unsigned i = 0; i < 3; ++i) {
      EXPECT_EQ(static_cast<int64_t>(io->GetDimensions(i)), g.dims[static_cast<int>(i)]);
      EXPECT_NEAR(io->GetSpacing(i), g.spacing[static_cast<int>(i)], 1e-12);  // length of spacing * direction
      EXPECT_NEAR(io->GetOrigin(i), g.origin[static_cast<int>(i)], 1e-12);
      for (unsigned r = 0; r < 3; ++r) EXPECT_NEAR(io->GetDirection(i)[r], g.direction.m[r][i], 1e-12);
    }
    std::vector<float> back(data.size());
    itk::ImageIORegion region(3);
    for (unsigned i = 0; i < 3; ++i) region.SetSize(i, io->GetDimensions(i));
    io->SetIORegion(region);
    io->Read(back.data());
    EXPECT_EQ(back, data) << "components interleaved, first axis fastest";
    try {
      (void)readVolume(p);
      ADD_FAILURE() << "a vector NRRD was read as a scalar volume";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("2 values per voxel"), std::string::npos) << e.what();
    }
  }
}

// A 2D array with axis mins/maxs (how LH histograms are written): ITK reads its sizes, and the
// bin width and first bin centre (cell centering) as spacing and origin.
TEST(IoItkInterop, Nrrd2DAxisMinsMaxs) {
  TempDir tmp;
  std::vector<uint32_t> counts(8 * 6);
  for (std::size_t i = 0; i < counts.size(); ++i) counts[i] = static_cast<uint32_t>(i * i);
  NrrdArray a;
  a.type = VoxelType::UInt32;
  a.data = counts.data();
  NrrdAxis x, y;
  x.size = 8, x.min = 0.0, x.max = 256.0, x.centering = "cell", x.label = "F_L";
  y.size = 6, y.min = -1.0, y.max = 2.0, y.centering = "cell", y.label = "F_H";
  a.axes = {x, y};
  a.content = "LH histogram";
  a.keyValues = {{"lhvis_test", "1"}};
  const fs::path p = tmp / "hist.nrrd";
  writeNrrd(p, a, true);
  auto io = itk::NrrdImageIO::New();
  io->SetFileName(p.string());
  io->ReadImageInformation();
  ASSERT_EQ(io->GetNumberOfDimensions(), 2u);
  EXPECT_EQ(io->GetNumberOfComponents(), 1u);
  EXPECT_EQ(io->GetComponentType(), itk::IOComponentEnum::UINT);
  EXPECT_EQ(io->GetDimensions(0), 8u);
  EXPECT_EQ(io->GetDimensions(1), 6u);
  // Bin width (max - min) / size, first bin centre min + width / 2: exact binary fractions here.
  EXPECT_DOUBLE_EQ(io->GetSpacing(0), 32.0);
  EXPECT_DOUBLE_EQ(io->GetSpacing(1), 0.5);
  EXPECT_DOUBLE_EQ(io->GetOrigin(0), 16.0);
  EXPECT_DOUBLE_EQ(io->GetOrigin(1), -0.75);
  std::vector<uint32_t> back(counts.size());
  itk::ImageIORegion region(2);
  region.SetSize(0, 8);
  region.SetSize(1, 6);
  io->SetIORegion(region);
  io->Read(back.data());
  EXPECT_EQ(back, counts);
}

// Bytes of values in an explicit byte order (independent of the host's).
template <class T>
std::string encode(const std::vector<T>& values, ByteOrder order) {
  using U = std::conditional_t<sizeof(T) == 1, uint8_t, std::conditional_t<sizeof(T) == 2, uint16_t, uint32_t>>;
  std::string out;
  for (T v : values) {
    const U u = std::bit_cast<U>(v);
    for (std::size_t b = 0; b < sizeof(T); ++b) {
      const std::size_t shift = 8 * (order == ByteOrder::Little ? b : sizeof(T) - 1 - b);
      out += static_cast<char>((u >> shift) & 0xff);
    }
  }
  return out;
}

void writeBytes(const fs::path& p, const std::string& bytes) {
  std::ofstream(p, std::ios::binary) << bytes;
}

template <class T>
void expectRawOrder(const TempDir& tmp) {
  // 3x2x2 voxels whose bytes all differ, including the sign bit.
  std::vector<T> values(12);
  for (std::size_t i = 0; i < values.size(); ++i) {
    if constexpr (std::is_floating_point_v<T>) values[i] = static_cast<T>(-1.5e6 + 12345.678 * static_cast<double>(i * i));
    else values[i] = static_cast<T>(std::numeric_limits<T>::max() / 13 * static_cast<T>(i) + static_cast<T>(0x0102));
  }
  values[5] = std::numeric_limits<T>::lowest();
  const std::string type(toString(voxelTypeOf<T>()));
  for (const ByteOrder order : {ByteOrder::Little, ByteOrder::Big}) {
    const std::string name = type + (order == ByteOrder::Little ? "_le.raw" : "_be.raw");
    writeBytes(tmp / name, encode(values, order));
    ReadOptions ro;
    ro.raw = parseRawSpec("3x2x2:" + type + (order == ByteOrder::Little ? ":little" : ":big"));
    const Volume v = readVolume(tmp / name, ro);
    ASSERT_EQ(v.type(), voxelTypeOf<T>());
    ASSERT_EQ(v.dims(), (Dims{3, 2, 2}));
    for (std::size_t i = 0; i < values.size(); ++i) EXPECT_EQ(v.data<T>()[i], values[i]) << name << " voxel " << i;
  }
}

TEST(IoRaw, ByteOrders) {
  TempDir tmp;
  expectRawOrder<uint8_t>(tmp);
  expectRawOrder<int8_t>(tmp);
  expectRawOrder<uint16_t>(tmp);
  expectRawOrder<int16_t>(tmp);
  expectRawOrder<uint32_t>(tmp);
  expectRawOrder<int32_t>(tmp);
  expectRawOrder<float>(tmp);
}

TEST(IoRaw, HeaderSkipAndSpacing) {
  TempDir tmp;
  const std::vector<int16_t> values = {-32768, -2, -1, 0, 1, 2, 255, 256, 1000, 4095, 32767, 7};
  writeBytes(tmp / "skip.raw", std::string(37, 'J') + encode(values, ByteOrder::Big));
  for (const char* spec : {"3x2x2:int16:big:skip=37", "3x2x2:int16:be:37"}) {
    ReadOptions ro;
    ro.raw = parseRawSpec(spec);
    ro.spacing = Vec3d{0.5, 2, 3.25};
    const Volume v = readVolume(tmp / "skip.raw", ro);
    for (std::size_t i = 0; i < values.size(); ++i) EXPECT_EQ(v.data<int16_t>()[i], values[i]) << spec << " voxel " << i;
    EXPECT_EQ(v.geometry().spacing, (Vec3d{0.5, 2, 3.25}));
  }
  // Without the skip the size is 37 bytes off, and the message says so with both numbers.
  ReadOptions ro;
  ro.raw = parseRawSpec("3x2x2:int16:big");
  try {
    (void)readVolume(tmp / "skip.raw", ro);
    ADD_FAILURE() << "accepted a raw file 37 bytes too long";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), (tmp / "skip.raw").string() + ": 61 bytes, but 3x2x2 int16 needs 24") << e.what();
  }
  ro.raw = parseRawSpec("3x2x2:int16:big:skip=40");
  try {
    (void)readVolume(tmp / "skip.raw", ro);
    ADD_FAILURE() << "accepted a skip past the data";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("61 bytes, but 3x2x2 int16 after a 40-byte header needs 64"), std::string::npos)
        << e.what();
  }
}

TEST(IoRaw, ParseRawSpec) {
  const RawSpec a = parseRawSpec("256x256x113:uint16:big:skip=512");
  EXPECT_EQ(a.dims, (Dims{256, 256, 113}));
  EXPECT_EQ(a.type, VoxelType::UInt16);
  EXPECT_EQ(a.order, ByteOrder::Big);
  EXPECT_EQ(a.headerBytes, 512u);
  const RawSpec b = parseRawSpec("4x5x6:float:le");
  EXPECT_EQ(b.type, VoxelType::Float32);
  EXPECT_EQ(b.order, ByteOrder::Little);
  EXPECT_EQ(b.headerBytes, 0u);
  EXPECT_EQ(parseRawSpec("1x1x1:ushort").type, VoxelType::UInt16);
  EXPECT_EQ(parseRawSpec("1x1x1:int8").order, ByteOrder::Little);  // the default

  struct Bad {
    const char* text;
    const char* problem;  // part of the message
  };
  const Bad bad[] = {
      {"256x256x128", "expected DIMS:TYPE"},
      {"256x256x128:uint8:big:skip=1:extra", "expected DIMS:TYPE"},
      {"256x256:uint8", "dimensions must be XxYxZ"},
      {"axbxc:uint8", "dimensions must be XxYxZ"},
      {"1.5x2x3:uint8", "dimensions must be XxYxZ"},
      {"1x2x3:float64", "unsupported voxel type 'float64'"},
      {"1x2x3:int64", "unsupported voxel type 'int64'"},
      {"1x2x3:uint8:middle", "'middle' is neither a byte order"},
      {"1x2x3:uint8:skip=abc", "'skip=abc' is neither a byte order"},
      {"1x2x3:uint8:skip=-5", "'skip=-5' is neither a byte order"},
  };
  for (const Bad& c : bad) {
    try {
      (void)parseRawSpec(c.text);
      ADD_FAILURE() << c.text << " was accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.subject(), std::string("--raw ") + c.text);
      EXPECT_NE(e.problem().find(c.problem), std::string::npos) << c.text << ": " << e.what();
    }
  }
}

TEST(IoAtomicFile, CommitLeavesOnlyTheTarget) {
  TempDir tmp;
  writeFileAtomically(tmp / "a.txt", "hello");
  EXPECT_EQ(entries(tmp.path()), std::set<std::string>{"a.txt"});
  std::ifstream in(tmp / "a.txt");
  std::string s;
  in >> s;
  EXPECT_EQ(s, "hello");
}

TEST(IoAtomicFile, ExceptionBeforeCommitLeavesNothing) {
  TempDir tmp;
  writeFileAtomically(tmp / "old.txt", "old");
  try {
    AtomicFile f(tmp / "new.txt");
    f.write("partial");
    AtomicFile g(tmp / "old.txt");  // a replacement of an existing file, abandoned as well
    g.write("new");
    EXPECT_EQ(entries(tmp.path()).size(), 3u) << "two temporaries exist while writing";
    throw std::runtime_error("interrupted");
  } catch (const std::runtime_error&) {
  }
  EXPECT_EQ(entries(tmp.path()), std::set<std::string>{"old.txt"}) << "temporaries removed, new.txt never appeared";
  std::ifstream in(tmp / "old.txt");
  std::string s;
  in >> s;
  EXPECT_EQ(s, "old") << "the existing file is untouched";
}

TEST(IoAtomicFile, FailedRenameLeavesNoTemporary) {
  TempDir tmp;
  fs::create_directories(tmp / "busy" / "child");  // a non-empty folder where the file should go
  {
    AtomicFile f(tmp / "busy");
    f.write("data");
    EXPECT_THROW(f.commit(), InputError);
    EXPECT_EQ(entries(tmp.path()), std::set<std::string>{"busy"}) << "right after the failed commit";
  }
  EXPECT_EQ(entries(tmp.path()), std::set<std::string>{"busy"}) << "after the destructor";
  EXPECT_EQ(entries(tmp / "busy"), std::set<std::string>{"child"});
}

TEST(IoAtomicFile, MissingFolder) {
  TempDir tmp;
  const Volume v = patternVolume(VoxelType::UInt8);
  for (const char* name : {"x.nrrd", "x.mha", "x.mhd"}) {
    try {
      writeVolume(tmp / "nowhere" / name, v);
      ADD_FAILURE() << name;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("does not exist"), std::string::npos) << e.what();
    }
  }
  EXPECT_TRUE(entries(tmp.path()).empty());
}

}  // namespace
}  // namespace lhvis
