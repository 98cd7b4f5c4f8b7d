// Slab reading and streamed writing (issue 15): every slab a SlabSource reads must hold exactly the
// bytes readVolume's volume holds there, and a StreamedNrrdWriter's file must be byte for byte
// writeNrrd's. Known answers: the in-memory readers and writers themselves.
#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "core/error.hpp"
#include "core/parallel.hpp"
#include "core/phantom.hpp"
#include "io/slab_source.hpp"
#include "io/stream_writers.hpp"
#include "io/volume_io.hpp"
#include "io/writers.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

std::vector<unsigned char> bytesOf(const Volume& v) {
  const auto* p = reinterpret_cast<const unsigned char*>(v.bytes());
  return {p, p + v.byteSize()};
}

std::string fileBytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void writeBytes(const fs::path& p, const std::string& bytes) {
  std::ofstream(p, std::ios::binary | std::ios::trunc) << bytes;
}

// The whole volume read in slabs of `slices` slices, in increasing z.
std::vector<unsigned char> readInSlabs(SlabSource& s, int64_t slices) {
  std::vector<unsigned char> all(s.sliceBytes() * static_cast<std::size_t>(s.geometry().dims.z));
  for (int64_t z0 = 0; z0 < s.geometry().dims.z; z0 += slices) {
    const int64_t z1 = std::min(s.geometry().dims.z, z0 + slices);
    s.read(z0, z1, all.data() + static_cast<std::size_t>(z0) * s.sliceBytes());
  }
  return all;
}

// First index where a and b differ, for a short failure message.
std::string firstDifference(const std::vector<unsigned char>& a, const std::vector<unsigned char>& b) {
  if (a.size() != b.size()) return fmt::format("sizes {} and {}", a.size(), b.size());
  const auto m = std::mismatch(a.begin(), a.end(), b.begin());
  return m.first == a.end() ? "none" : fmt::format("byte {}", m.first - a.begin());
}

// openSlabSource(path) streams what readVolume(path) reads: geometry, type, and the bytes for
// slabs of 1 slice, 7 slices and the whole volume, and for slabs read backwards and out of order.
void expectStreamsLikeReadVolume(const fs::path& path, const ReadOptions& options, const std::string& describes) {
  SCOPED_TRACE(path.filename().string());
  ReadReport inMemoryReport, slabReport;
  const Volume v = readVolume(path, options, &inMemoryReport);
  std::string why;
  auto s = openSlabSource(path, options, &why, &slabReport);
  ASSERT_TRUE(s) << "not streamed: " << why;
  EXPECT_EQ(slabReport.format, inMemoryReport.format);
  EXPECT_NE(s->describe().find(describes), std::string::npos) << s->describe();
  ASSERT_EQ(s->geometry(), v.geometry());
  ASSERT_EQ(s->type(), v.type());
  const auto expected = bytesOf(v);
  for (int64_t slices : {int64_t{1}, int64_t{7}, v.dims().z}) {
    const auto got = readInSlabs(*s, slices);
    EXPECT_TRUE(got == expected) << slices << "-slice slabs differ at " << firstDifference(got, expected);
  }
  // Backwards (each slab before the stream's position: a restart for compressed payloads), then a
  // jump forward over a gap.
  const std::size_t slice = s->sliceBytes();
  std::vector<unsigned char> one(slice * 2);
  for (int64_t z = v.dims().z - 2; z >= 0; z -= 5) {
    s->read(z, z + 2, one.data());
    EXPECT_EQ(std::memcmp(one.data(), expected.data() + static_cast<std::size_t>(z) * slice, 2 * slice), 0)
        << "slices " << z << ".." << z + 1 << " read backwards";
  }
  s->read(v.dims().z - 1, v.dims().z, one.data());
  EXPECT_EQ(std::memcmp(one.data(), expected.data() + static_cast<std::size_t>(v.dims().z - 1) * slice, slice), 0)
      << "last slice after a gap";
  s->read(0, 0, one.data());  // an empty slab is allowed
  EXPECT_THROW(s->read(0, v.dims().z + 1, one.data()), std::out_of_range);
}

PhantomOptions phantom(VoxelType type, Dims dims = {40, 36, 50}) {
  PhantomOptions o;
  o.kind = PhantomKind::NestedSpheres;
  o.dims = dims;
  o.spacing = {0.8, 1.0, 1.25};
  o.type = type;
  o.seed = 7;
  return o;
}

Volume phantomWithGeometry(const PhantomOptions& o) {
  Volume v = makePhantom(o);
  Geometry g = v.geometry();
  g.origin = {-12.5, 3.25, 100};
  g.direction = Mat3d::identity();
  g.direction.m[0][0] = -1;  // LPS with a flipped x axis: the geometry must come through exactly
  g.direction.m[1][1] = -1;
  v.setGeometry(g);
  return v;
}

class SlabSourcePhantoms : public ::testing::TestWithParam<VoxelType> {};

TEST_P(SlabSourcePhantoms, EveryFormatStreamsReadVolumesBytes) {
  test::TempDir tmp;
  const Volume v = phantomWithGeometry(phantom(GetParam()));
  writeNrrd(tmp / "raw.nrrd", nrrdArrayOf(v), false);
  writeNrrd(tmp / "gzip.nrrd", nrrdArrayOf(v), true);
  writeMetaImage(tmp / "raw.mha", v, false);
  writeMetaImage(tmp / "zlib.mha", v, true);
  writeMetaImage(tmp / "zlib.mhd", v, true);
  writeMetaImage(tmp / "raw.mhd", v, false);
  expectStreamsLikeReadVolume(tmp / "raw.nrrd", {}, "raw payload at offset");
  expectStreamsLikeReadVolume(tmp / "gzip.nrrd", {}, "gzip stream");
  expectStreamsLikeReadVolume(tmp / "raw.mha", {}, "raw payload");
  expectStreamsLikeReadVolume(tmp / "zlib.mha", {}, "zlib stream");
  expectStreamsLikeReadVolume(tmp / "zlib.mhd", {}, "zlib stream at offset 0 of zlib.zraw");
  expectStreamsLikeReadVolume(tmp / "raw.mhd", {}, "raw payload at offset 0 of raw.raw");
  // And the bytes are the phantom's: readVolume is the reference only because it reads them right.
  ReadReport r;
  EXPECT_TRUE(bytesOf(readVolume(tmp / "gzip.nrrd", {}, &r)) == bytesOf(v));
}

TEST_P(SlabSourcePhantoms, StreamedPhantomNhdrIsMakePhantom) {
  test::TempDir tmp;
  const PhantomOptions o = phantom(GetParam());
  test::RecordingSink sink;
  writePhantomStreamed(o, tmp / "big.nhdr", TaskContext{&sink, nullptr});
  ASSERT_TRUE(fs::exists(tmp / "big.raw"));
  const Volume expected = makePhantom(o);
  const Volume got = readVolume(tmp / "big.nhdr");
  EXPECT_EQ(got.geometry(), expected.geometry());
  ASSERT_EQ(got.type(), expected.type());
  EXPECT_TRUE(bytesOf(got) == bytesOf(expected));
  EXPECT_EQ(fs::file_size(tmp / "big.raw"), expected.byteSize());
  ASSERT_EQ(sink.names, std::vector<std::string>{"phantom"});
  EXPECT_EQ(sink.totals, std::vector<uint64_t>{50});
  EXPECT_EQ(sink.completions, std::vector<bool>{true});
  // The header holds the attached phantom file's fields, raw, and the data file.
  std::string attached = nrrdHeaderText(nrrdArrayOf(expected), NrrdEncoding::Raw);
  attached.pop_back();
  EXPECT_EQ(fileBytes(tmp / "big.nhdr"), attached + "data file: big.raw\n");
  expectStreamsLikeReadVolume(tmp / "big.nhdr", {}, "raw payload at offset 0 of big.raw");
}

INSTANTIATE_TEST_SUITE_P(Types, SlabSourcePhantoms,
                         ::testing::Values(VoxelType::UInt8, VoxelType::Int16, VoxelType::UInt16, VoxelType::Float32),
                         [](const auto& p) { return std::string(toString(p.param)); });

TEST(SlabSource, MakePhantomSlicesAreMakePhantomsSlices) {
  const PhantomOptions o = phantom(VoxelType::Float32, {17, 13, 11});
  const Volume v = makePhantom(o);
  const std::size_t slice = 17 * 13 * sizeof(float);
  std::vector<unsigned char> part(3 * slice);
  for (int64_t z0 : {0, 4, 8}) {
    makePhantomSlices(o, z0, z0 + 3, part.data());
    EXPECT_EQ(std::memcmp(part.data(), reinterpret_cast<const unsigned char*>(v.bytes()) + z0 * slice, part.size()), 0)
        << "slices from " << z0;
  }
  EXPECT_THROW(makePhantomSlices(o, 9, 12, part.data()), std::out_of_range);
}

TEST(SlabSource, LargeGzipNrrdTakesTheBlockPath) {
  // 10 MiB of float32: above two 4 MiB blocks, so writeNrrd compresses with ISA-L in blocks.
  test::TempDir tmp;
  const Volume v = makePhantom(phantom(VoxelType::Float32, {128, 128, 160}));
  ASSERT_GT(v.byteSize(), std::size_t{8} << 20);
  writeNrrd(tmp / "big.nrrd", nrrdArrayOf(v), true);
  expectStreamsLikeReadVolume(tmp / "big.nrrd", {}, "gzip stream");
}

TEST(SlabSource, GzipFromOtherToolsAndConcatenatedMembers) {
  // zlib level 6 (as gzip or Python would write it), one member and the payload split over two
  // members at an odd offset: both are one stream to readVolume, and to the slab source.
  test::TempDir tmp;
  const Volume v = makePhantom(phantom(VoxelType::Int16, {96, 96, 120}));
  const std::string voxels(reinterpret_cast<const char*>(v.bytes()), v.byteSize());
  const std::string h = nrrdHeaderText(nrrdArrayOf(v), NrrdEncoding::Gzip);
  writeBytes(tmp / "one.nrrd", h + test::deflated(voxels));
  const std::size_t cut = voxels.size() / 3 + 1;
  writeBytes(tmp / "two.nrrd", h + test::deflated(voxels.substr(0, cut)) + test::deflated(voxels.substr(cut)));
  expectStreamsLikeReadVolume(tmp / "one.nrrd", {}, "gzip stream");
  expectStreamsLikeReadVolume(tmp / "two.nrrd", {}, "gzip stream");
  auto s = openSlabSource(tmp / "two.nrrd", {}, nullptr);
  ASSERT_TRUE(s);
  EXPECT_TRUE(readInSlabs(*s, 13) == bytesOf(v));
}

TEST(SlabSource, BigEndianRawAndNrrd) {
  test::TempDir tmp;
  const Volume v = makePhantom(phantom(VoxelType::UInt16, {40, 36, 50}));
  std::string swapped(reinterpret_cast<const char*>(v.bytes()), v.byteSize());
  for (std::size_t i = 0; i + 1 < swapped.size(); i += 2) std::swap(swapped[i], swapped[i + 1]);
  writeBytes(tmp / "big.raw", std::string(100, 'h') + swapped);
  ReadOptions options;
  options.raw = parseRawSpec("40x36x50:uint16:big:skip=100");
  options.spacing = Vec3d{0.5, 0.5, 2};
  expectStreamsLikeReadVolume(tmp / "big.raw", options, "raw payload at offset 100");
  {
    std::string why;
    auto s = openSlabSource(tmp / "big.raw", options, &why);
    ASSERT_TRUE(s);
    EXPECT_TRUE(readInSlabs(*s, 7) == bytesOf(v));  // the phantom's own values, byte-swapped back
  }
  // A big-endian NRRD (ITK swaps it; the slab source must too).
  std::string h = nrrdHeaderText(nrrdArrayOf(v), NrrdEncoding::Raw);
  const auto at = h.find("endian: little");
  ASSERT_NE(at, std::string::npos);
  h.replace(at, 14, "endian: big");
  writeBytes(tmp / "bigendian.nrrd", h + swapped);
  expectStreamsLikeReadVolume(tmp / "bigendian.nrrd", {}, "raw payload");
  auto s = openSlabSource(tmp / "bigendian.nrrd", {}, nullptr);
  ASSERT_TRUE(s);
  EXPECT_TRUE(readInSlabs(*s, 50) == bytesOf(v));
}

// Expects f to throw an InputError whose message names file.
template <class F>
void expectInputErrorNaming(F f, const fs::path& file, const std::string& what) {
  try {
    f();
    ADD_FAILURE() << what << ": no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(file.filename().string()), std::string::npos) << what << ": " << e.what();
  }
}

TEST(SlabSource, TruncatedAndCorruptPayloadsThrowNamingTheFile) {
  test::TempDir tmp;
  const Volume v = makePhantom(phantom(VoxelType::Int16, {40, 36, 50}));
  writeNrrd(tmp / "g.nrrd", nrrdArrayOf(v), true);
  writeNrrd(tmp / "r.nrrd", nrrdArrayOf(v), false);
  writeMetaImage(tmp / "z.mha", v, true);
  const std::string gz = fileBytes(tmp / "g.nrrd"), raw = fileBytes(tmp / "r.nrrd"), z = fileBytes(tmp / "z.mha");
  auto readAllSlabs = [](const fs::path& p) {
    auto s = openSlabSource(p, {}, nullptr);
    ASSERT_TRUE(s) << p;
    (void)readInSlabs(*s, 7);
  };
  // Cut files: refused when opened, as readVolume refuses them.
  writeBytes(tmp / "cut_gzip.nrrd", gz.substr(0, gz.size() / 2));
  writeBytes(tmp / "cut_raw.nrrd", raw.substr(0, raw.size() - 1));
  writeBytes(tmp / "cut_zlib.mha", z.substr(0, z.size() * 2 / 3));
  for (const char* name : {"cut_gzip.nrrd", "cut_raw.nrrd", "cut_zlib.mha"}) {
    EXPECT_THROW((void)readVolume(tmp / name), InputError) << name;
    expectInputErrorNaming([&] { readAllSlabs(tmp / name); }, tmp / name, name);
  }
  // Corrupt in the middle, trailer intact (the open-time check trusts a matching gzip trailer):
  // the slab that reaches the damage, or the stream's CRC at the end, throws.
  std::string bad = gz;
  for (std::size_t i = bad.size() / 2; i < bad.size() / 2 + 64; ++i) bad[i] = static_cast<char>(bad[i] ^ 0x5a);
  writeBytes(tmp / "corrupt.nrrd", bad);
  // (readVolume does not refuse this file: ISA-L's CRC check fails, and the fallback through
  // teem's zlib reads it without one. The slab source keeps the CRC check.)
  expectInputErrorNaming([&] { readAllSlabs(tmp / "corrupt.nrrd"); }, tmp / "corrupt.nrrd", "corrupt gzip");
  // A raw payload cut after the source was opened: the slab past the end throws.
  writeBytes(tmp / "shrinks.nrrd", raw);
  auto s = openSlabSource(tmp / "shrinks.nrrd", {}, nullptr);
  ASSERT_TRUE(s);
  fs::resize_file(tmp / "shrinks.nrrd", raw.size() - 1000);
  std::vector<unsigned char> out(s->sliceBytes() * 50);
  s->read(0, 10, out.data());
  expectInputErrorNaming([&] { s->read(10, 50, out.data()); }, tmp / "shrinks.nrrd", "shrunk raw");
  // NaN voxels are refused as readVolume refuses them, in the slab that holds one.
  Volume f = makePhantom(phantom(VoxelType::Float32, {8, 8, 8}));
  f.data<float>()[8 * 8 * 5 + 3] = std::numeric_limits<float>::quiet_NaN();
  writeNrrd(tmp / "nan.nrrd", nrrdArrayOf(f), false);
  EXPECT_THROW((void)readVolume(tmp / "nan.nrrd"), InputError);
  auto n = openSlabSource(tmp / "nan.nrrd", {}, nullptr);
  ASSERT_TRUE(n);
  std::vector<unsigned char> nanOut(n->sliceBytes() * 8);
  n->read(0, 5, nanOut.data());
  expectInputErrorNaming([&] { n->read(5, 6, nanOut.data()); }, tmp / "nan.nrrd", "NaN slice");
}

TEST(SlabSource, UnstreamableLayoutsSayWhy) {
  test::TempDir tmp;
  writeBytes(tmp / "v.nii", test::tinyNifti());
  ASSERT_EQ(readVolume(tmp / "v.nii").dims(), (Dims{4, 3, 2}));
  std::string why;
  ReadReport report;
  EXPECT_EQ(openSlabSource(tmp / "v.nii", {}, &why, &report), nullptr);
  EXPECT_EQ(report.format, "NIfTI");
  EXPECT_NE(why.find("NIfTI"), std::string::npos) << why;
  // A NRRD with a byte skip.
  const Volume v = makePhantom(phantom(VoxelType::UInt8, {8, 8, 8}));
  std::string h = nrrdHeaderText(nrrdArrayOf(v), NrrdEncoding::Raw);
  h.insert(h.size() - 1, "byte skip: 4\n");
  writeBytes(tmp / "skip.nrrd", h + "SKIP" + std::string(reinterpret_cast<const char*>(v.bytes()), v.byteSize()));
  ASSERT_TRUE(bytesOf(readVolume(tmp / "skip.nrrd")) == bytesOf(v));
  why.clear();
  EXPECT_EQ(openSlabSource(tmp / "skip.nrrd", {}, &why), nullptr);
  EXPECT_NE(why.find("skips"), std::string::npos) << why;
  // Errors stay readVolume's errors.
  EXPECT_THROW((void)openSlabSource(tmp / "missing.nrrd", {}, &why), InputError);
}

TEST(SlabSource, VolumesAboveTheMemoryBoundStream) {
  // What the slab sources are for: readVolume refuses a payload above maxVolumeBytes(), the slab
  // source reads it (its other checks stay).
  test::TempDir tmp;
  const Volume v = makePhantom(phantom(VoxelType::UInt16, {40, 36, 50}));
  writeNrrd(tmp / "g.nrrd", nrrdArrayOf(v), true);
  writePhantomStreamed(phantom(VoxelType::UInt16, {40, 36, 50}), tmp / "p.nhdr");
  ASSERT_EQ(::setenv("LHVIS_MAX_VOLUME_BYTES", "100000", 1), 0);
  struct Restore {
    ~Restore() { ::unsetenv("LHVIS_MAX_VOLUME_BYTES"); }
  } restore;
  for (const char* name : {"g.nrrd", "p.nhdr"}) {
    EXPECT_THROW((void)readVolume(tmp / name), InputError) << name;
    std::string why;
    auto s = openSlabSource(tmp / name, {}, &why);
    ASSERT_TRUE(s) << name << ": " << why;
    EXPECT_TRUE(readInSlabs(*s, 3) == bytesOf(v)) << name;
  }
}

TEST(SlabSource, CancelledReadsThrow) {
  test::TempDir tmp;
  const Volume v = makePhantom(phantom(VoxelType::UInt8, {16, 16, 16}));
  writeNrrd(tmp / "g.nrrd", nrrdArrayOf(v), true);
  writeNrrd(tmp / "r.nrrd", nrrdArrayOf(v), false);
  CancelToken token;
  token.cancel();
  std::vector<unsigned char> out(v.byteSize());
  for (const char* name : {"g.nrrd", "r.nrrd"}) {
    auto s = openSlabSource(tmp / name, {}, nullptr);
    ASSERT_TRUE(s);
    EXPECT_THROW(s->read(0, 16, out.data(), TaskContext{nullptr, &token}), CancelledError) << name;
    s->read(0, 16, out.data());  // the source stays usable
    EXPECT_TRUE(out == bytesOf(v)) << name;
  }
}

TEST(SlabSource, VolumeSlabSourceServesTheVolume) {
  auto v = std::make_shared<Volume>(makePhantom(phantom(VoxelType::UInt16, {9, 7, 5})));
  auto s = volumeSlabSource(v);
  EXPECT_EQ(s->describe(), "in memory");
  EXPECT_EQ(s->geometry(), v->geometry());
  EXPECT_TRUE(readInSlabs(*s, 2) == bytesOf(*v));
}

TEST(SlabSource, RealScansStreamAsReadVolumeReadsThem) {
  LHVIS_REQUIRE_DATA();
  expectStreamsLikeReadVolume(test::dataPath("engine/engine_256x256x128_uint8.nhdr"), {}, "raw payload");
  expectStreamsLikeReadVolume(test::dataPath("headsq/headsq_64x64x93_int16.nhdr"), {}, "raw payload");
  expectStreamsLikeReadVolume(test::dataPath("tooth/tooth.nrrd"), {}, "");
  expectStreamsLikeReadVolume(test::dataPath("lidc2_chest_ct/LIDC2.mha"), {}, "zlib stream");
  std::string why;
  EXPECT_EQ(openSlabSource(test::dataPath("chris_t1_mri/chris_t1.nii.gz"), {}, &why), nullptr);
  EXPECT_FALSE(why.empty());
}

// ---- StreamedNrrdWriter ----

// Random bytes with runs (compressible, as voxels are), deterministic.
std::vector<unsigned char> payload(std::size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<unsigned char> p(n);
  for (std::size_t i = 0; i < n;) {
    const std::size_t run = std::min<std::size_t>(n - i, 1 + rng() % 40);
    const auto value = static_cast<unsigned char>(rng() % 7 == 0 ? rng() : i / 4096);
    std::fill_n(p.begin() + static_cast<std::ptrdiff_t>(i), run, value);
    i += run;
  }
  return p;
}

NrrdArray describe(VoxelType type, std::size_t bytes) {
  const auto voxels = static_cast<int64_t>(bytes / voxelSize(type));
  Geometry g;
  g.dims = {64, voxels / 64 / 16, 16};
  g.spacing = {0.5, 1, 2};
  g.origin = {1, 2, 3};
  return nrrdArrayOf(g, type, nullptr);
}

class StreamedWriter : public ::testing::TestWithParam<std::tuple<std::size_t, NrrdEncoding, VoxelType>> {};

TEST_P(StreamedWriter, RandomAppendSplitsGiveWriteNrrdsBytes) {
  const auto [bytes, encoding, type] = GetParam();
  test::TempDir tmp;
  NrrdArray a = describe(type, bytes);
  const auto data = payload(bytes, 11);
  a.data = data.data();
  writeNrrd(tmp / "reference.nrrd", a, NrrdWriteOptions{encoding, nullptr});
  const std::string reference = fileBytes(tmp / "reference.nrrd");
  std::mt19937 rng(5);
  // Two threads: DeflateStream then compresses 8 blocks a batch (max(8, 4 x threads)), so the
  // 48 MiB payload crosses a batch boundary on any machine (the reference was written with all
  // threads: the bytes do not depend on the count).
  TaskArena arena(2);
  for (int split = 0; split < 3; ++split)
    arena.execute([&] {
      StreamedNrrdWriter w(tmp / "streamed.nrrd", a, encoding);
      ASSERT_EQ(w.payloadBytes(), bytes);
      std::size_t off = 0;
      while (off < bytes) {
        // Pieces from 1 byte to a few blocks, so that splits fall inside and across blocks.
        const std::size_t n = std::min(bytes - off, split == 0   ? std::size_t{1} + rng() % 4099
                                                    : split == 1 ? std::size_t{1} + rng() % (std::size_t{9} << 20)
                                                                 : bytes);
        w.append(data.data() + off, n);
        off += n;
      }
      EXPECT_FALSE(fs::exists(tmp / "streamed.nrrd"));
      w.commit();
      EXPECT_TRUE(fileBytes(tmp / "streamed.nrrd") == reference) << "split " << split;
      fs::remove(tmp / "streamed.nrrd");
    });
}

INSTANTIATE_TEST_SUITE_P(
    Sizes, StreamedWriter,
    ::testing::Values(std::make_tuple(std::size_t{1} << 20, NrrdEncoding::Raw, VoxelType::UInt8),
                      std::make_tuple(std::size_t{1} << 20, NrrdEncoding::Gzip, VoxelType::UInt8),
                      std::make_tuple(std::size_t{1} << 20, NrrdEncoding::Gzip, VoxelType::Float32),
                      std::make_tuple(std::size_t{20} << 20, NrrdEncoding::Raw, VoxelType::Int16),
                      std::make_tuple(std::size_t{20} << 20, NrrdEncoding::Gzip, VoxelType::Int16),
                      std::make_tuple(std::size_t{20} << 20, NrrdEncoding::Gzip, VoxelType::Float32),
                      // exactly two and exactly 12 blocks: the last full block ends the stream
                      std::make_tuple(std::size_t{8} << 20, NrrdEncoding::Gzip, VoxelType::UInt8),
                      std::make_tuple(std::size_t{48} << 20, NrrdEncoding::Gzip, VoxelType::UInt8)),
    [](const auto& p) {
      return fmt::format("{}MiB_{}_{}", std::get<0>(p.param) >> 20, toString(std::get<1>(p.param)),
                         toString(std::get<2>(p.param)));
    });

TEST(StreamedNrrdWriterTest, WriteAtFromTwoThreads) {
  test::TempDir tmp;
  const std::size_t bytes = std::size_t{20} << 20;
  NrrdArray a = describe(VoxelType::UInt16, bytes);
  const auto data = payload(bytes, 3);
  a.data = data.data();
  writeNrrd(tmp / "reference.nrrd", a, NrrdWriteOptions{NrrdEncoding::Raw, nullptr});
  StreamedNrrdWriter w(tmp / "streamed.nrrd", a, NrrdEncoding::Raw);
  // Interleaved pieces, written from the end towards the start by two threads.
  const std::size_t piece = 777777;
  auto worker = [&](int parity) {
    const std::size_t pieces = (bytes + piece - 1) / piece;
    for (std::size_t k = pieces; k-- > 0;) {
      if (static_cast<int>(k % 2) != parity) continue;
      const std::size_t off = k * piece;
      w.writeAt(off, data.data() + off, std::min(piece, bytes - off));
    }
  };
  std::thread t0(worker, 0), t1(worker, 1);
  t0.join();
  t1.join();
  w.commit();
  EXPECT_TRUE(fileBytes(tmp / "streamed.nrrd") == fileBytes(tmp / "reference.nrrd"));
}

TEST(StreamedNrrdWriterTest, MissingBytesAndMisuseAreRefused) {
  test::TempDir tmp;
  NrrdArray a = describe(VoxelType::UInt8, std::size_t{1} << 20);
  {
    StreamedNrrdWriter w(tmp / "gap.nrrd", a, NrrdEncoding::Raw);
    std::vector<unsigned char> zeros(1 << 19);
    w.writeAt(0, zeros.data(), zeros.size());
    w.writeAt((1 << 19) + 1, zeros.data(), (1 << 19) - 1);  // one byte missing at 2^19
    EXPECT_THROW(w.commit(), std::logic_error);
    EXPECT_THROW(w.append(zeros.data(), 1), std::logic_error);  // no mixing
    EXPECT_THROW(w.writeAt(1 << 20, zeros.data(), 1), std::logic_error);
    EXPECT_TRUE(fs::exists(w.temporaryPath()));
  }
  {
    StreamedNrrdWriter w(tmp / "short.nrrd", a, NrrdEncoding::Gzip);
    std::vector<unsigned char> zeros(1000);
    w.append(zeros.data(), zeros.size());
    EXPECT_THROW(w.commit(), std::logic_error);
    EXPECT_THROW(w.writeAt(0, zeros.data(), 1), std::logic_error);
  }
  EXPECT_FALSE(fs::exists(tmp / "gap.nrrd"));
  EXPECT_FALSE(fs::exists(tmp / "short.nrrd"));
  {
    // Another writer of the temporary file (a future MPI rank) fills the gap; declared, it counts.
    StreamedNrrdWriter w(tmp / "shared.nrrd", a, NrrdEncoding::Raw);
    std::vector<unsigned char> ones(1 << 20, 1);
    w.writeAt(0, ones.data(), 1 << 19);
    {
      std::fstream other(w.temporaryPath(), std::ios::binary | std::ios::in | std::ios::out);
      other.seekp(static_cast<std::streamoff>(w.headerBytes() + (1 << 19)));
      other.write(reinterpret_cast<const char*>(ones.data()), 1 << 19);
    }
    EXPECT_THROW(w.commit(), std::logic_error);
    w.markWrittenElsewhere(1 << 19, 1 << 19);
    w.commit();
    a.data = ones.data();
    writeNrrd(tmp / "ones.nrrd", a, NrrdWriteOptions{NrrdEncoding::Raw, nullptr});
    EXPECT_TRUE(fileBytes(tmp / "shared.nrrd") == fileBytes(tmp / "ones.nrrd"));
  }
}

TEST(StreamedNrrdWriterTest, UncommittedWriterLeavesNoFile) {
  test::TempDir tmp;
  fs::path temporary;
  {
    StreamedNrrdWriter w(tmp / "out.nrrd", describe(VoxelType::UInt8, std::size_t{1} << 20), NrrdEncoding::Gzip);
    temporary = w.temporaryPath();
    EXPECT_TRUE(fs::exists(temporary));
    EXPECT_EQ(temporary.parent_path(), tmp.path());
    std::vector<unsigned char> half(1 << 19, 3);
    w.append(half.data(), half.size());
  }
  EXPECT_FALSE(fs::exists(temporary));
  EXPECT_FALSE(fs::exists(tmp / "out.nrrd"));
  EXPECT_TRUE(fs::is_empty(tmp.path()));
}

TEST(StreamedPhantom, CliWritesNhdrSlabBySlab) {
  test::TempDir tmp;
  const auto r = test::runLhvis({"phantom", "--kind", "nested", "--size", "40,36,50", "--type", "uint16", "--seed", "7",
                                 "-o", (tmp / "big.nhdr").string(), "-q"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  PhantomOptions o;
  o.dims = {40, 36, 50};
  o.type = VoxelType::UInt16;
  o.seed = 7;
  EXPECT_TRUE(bytesOf(readVolume(tmp / "big.nhdr")) == bytesOf(makePhantom(o)));
  std::string why;
  auto s = openSlabSource(tmp / "big.nhdr", {}, &why);
  ASSERT_TRUE(s) << why;
  EXPECT_TRUE(readInSlabs(*s, 7) == bytesOf(makePhantom(o)));
}

}  // namespace
}  // namespace lhvis
