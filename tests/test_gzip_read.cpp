// Reading a gzip NRRD without teem (io/compress.hpp inflateGzipInto, used by the NRRD reader):
// exactly the bytes zlib gives, several members joined, and every damaged stream refused so that
// ITK's reader (and its error) takes over; the volume read either way is the same.
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/progress.hpp"
#include "io/compress.hpp"
#include "io/volume_io.hpp"
#include "io/writers.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

std::vector<unsigned char> sample(std::size_t n) {
  std::vector<unsigned char> b(n);
  uint32_t x = 7;
  for (std::size_t i = 0; i < n; ++i) {
    x = x * 1664525u + 1013904223u;
    b[i] = static_cast<unsigned char>((i / 5000) % 2 ? x >> 24 : i % 13);
  }
  return b;
}

// One gzip member of data by zlib, as any other tool would write it.
std::string gzipMember(const unsigned char* data, std::size_t n) { return test::deflated(data, n, true); }

fs::path writeFile(const fs::path& p, const std::string& prefix, const std::string& body) {
  std::ofstream(p, std::ios::binary) << prefix << body;
  return p;
}

TEST(GzipRead, InflatesOneOrSeveralMembersExactlyAndRefusesDamage) {
  const auto data = sample(3'000'000);
  test::TempDir tmp;
  const std::string one = gzipMember(data.data(), data.size());
  const std::string two = gzipMember(data.data(), 1'000'000) + gzipMember(data.data() + 1'000'000, 2'000'000);
  std::vector<unsigned char> out(data.size());
  // After a header of 100 bytes, as in an attached NRRD.
  const std::string header(100, 'h');
  EXPECT_TRUE(detail::inflateGzipInto(writeFile(tmp / "one.gz", header, one), 100, out.data(), out.size()));
  EXPECT_EQ(out, data);
  std::fill(out.begin(), out.end(), 0);
  EXPECT_TRUE(detail::inflateGzipInto(writeFile(tmp / "two.gz", header, two), 100, out.data(), out.size()));
  EXPECT_EQ(out, data);
  // The stream holds fewer or more bytes than asked for.
  std::vector<unsigned char> longer(data.size() + 1), shorter(data.size() - 1);
  EXPECT_FALSE(detail::inflateGzipInto(tmp / "one.gz", 100, longer.data(), longer.size()));
  EXPECT_FALSE(detail::inflateGzipInto(tmp / "one.gz", 100, shorter.data(), shorter.size()));
  // Cut short, inside the data and inside the trailer.
  for (std::size_t cut : {one.size() / 2, one.size() - 3})
    EXPECT_FALSE(detail::inflateGzipInto(writeFile(tmp / "cut.gz", header, one.substr(0, cut)), 100, out.data(),
                                         out.size()))
        << cut;
  // A flipped bit in the data or in the CRC.
  for (std::size_t at : {one.size() / 3, one.size() - 6}) {
    std::string bad = one;
    bad[at] = static_cast<char>(bad[at] ^ 0x10);
    EXPECT_FALSE(detail::inflateGzipInto(writeFile(tmp / "bad.gz", header, bad), 100, out.data(), out.size())) << at;
  }
  // Not gzip at all.
  EXPECT_FALSE(detail::inflateGzipInto(writeFile(tmp / "raw.bin", header, std::string(5000, 'x')), 100, out.data(),
                                       out.size()));
}

TEST(GzipRead, NrrdReadDirectlyEqualsTheVolumeWrittenAndDamageStillNamesTheFile) {
  Geometry g;
  g.dims = {200, 150, 60};
  g.spacing = {0.7, 0.7, 1.5};
  Volume v(g, VoxelType::Int16);
  int16_t* p = v.data<int16_t>();
  for (int64_t i = 0; i < v.voxelCount(); ++i) p[i] = static_cast<int16_t>((i * 37) % 3001 - 1000);
  test::TempDir tmp;
  // lhvis' own writer (ISA-L blocks, 3.6 MB: one block) and a detached header with a zlib-made
  // data file of two members.
  writeVolume(tmp / "v.nrrd", v);
  const Volume a = readVolume(tmp / "v.nrrd");
  ASSERT_EQ(a.dims(), v.dims());
  EXPECT_EQ(0, std::memcmp(a.bytes(), v.bytes(), v.byteSize()));
  const auto* bytes = reinterpret_cast<const unsigned char*>(v.bytes());
  const std::size_t half = v.byteSize() / 2;
  writeFile(tmp / "d.raw.gz", gzipMember(bytes, half), gzipMember(bytes + half, v.byteSize() - half));
  writeFile(tmp / "d.nhdr",
            "NRRD0004\ntype: short\ndimension: 3\nsizes: 200 150 60\nspacings: 0.7 0.7 1.5\nendian: little\n"
            "encoding: gzip\ndata file: d.raw.gz\n",
            "");
  const Volume b = readVolume(tmp / "d.nhdr");
  EXPECT_EQ(0, std::memcmp(b.bytes(), v.bytes(), v.byteSize()));
  // Big-endian data: teem swaps the bytes (not the direct path); the values are the same.
  std::vector<unsigned char> swapped(bytes, bytes + v.byteSize());
  for (std::size_t i = 0; i + 1 < swapped.size(); i += 2) std::swap(swapped[i], swapped[i + 1]);
  writeFile(tmp / "be.raw.gz", gzipMember(swapped.data(), swapped.size()), "");
  writeFile(tmp / "be.nhdr",
            "NRRD0004\ntype: short\ndimension: 3\nsizes: 200 150 60\nspacings: 0.7 0.7 1.5\nendian: big\n"
            "encoding: gzip\ndata file: be.raw.gz\n",
            "");
  const Volume c = readVolume(tmp / "be.nhdr");
  EXPECT_EQ(0, std::memcmp(c.bytes(), v.bytes(), v.byteSize()));
  // A corrupt stream: the direct path refuses it, ITK's reader fails, the error names the file.
  std::string body;
  {
    std::ifstream in(tmp / "d.raw.gz", std::ios::binary);
    body.assign(std::istreambuf_iterator<char>(in), {});
  }
  body[body.size() / 3] = static_cast<char>(body[body.size() / 3] ^ 0xff);
  writeFile(tmp / "d.raw.gz", body, "");
  try {
    (void)readVolume(tmp / "d.nhdr");
    ADD_FAILURE() << "a corrupt gzip payload was read";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("d.nhdr"), std::string::npos) << e.what();
  }
}


TEST(GzipRead, ReadingReportsProgressPerChunkAndStopsWhenCancelled) {
  // Noise compresses poorly: 12 MB of it is three 4 MiB chunks of gzip.
  Geometry g;
  g.dims = {400, 300, 50};
  Volume v(g, VoxelType::UInt16);
  uint32_t x = 3;
  uint16_t* p = v.data<uint16_t>();
  for (int64_t i = 0; i < v.voxelCount(); ++i) {
    x = x * 1664525u + 1013904223u;
    p[i] = static_cast<uint16_t>(x >> 16);
  }
  test::TempDir tmp;
  writeVolume(tmp / "n.nrrd", v);
  test::RecordingSink sink;
  const Volume r = readVolume(tmp / "n.nrrd", {}, nullptr, TaskContext{&sink, nullptr});
  EXPECT_EQ(0, std::memcmp(r.bytes(), v.bytes(), v.byteSize()));
  ASSERT_EQ(sink.names, std::vector<std::string>{"read"});
  const uint64_t chunks = (std::filesystem::file_size(tmp / "n.nrrd") + detail::kInflateChunkBytes - 1) / detail::kInflateChunkBytes;
  EXPECT_GE(sink.totals.front(), 3u);
  EXPECT_LE(sink.totals.front(), chunks);
  EXPECT_EQ(sink.last, sink.totals.front());
  EXPECT_EQ(sink.completions, std::vector<bool>{true});
  CancelToken cancel;
  cancel.cancel();
  EXPECT_THROW((void)readVolume(tmp / "n.nrrd", {}, nullptr, TaskContext{nullptr, &cancel}), CancelledError);
}

}  // namespace
}  // namespace lhvis
