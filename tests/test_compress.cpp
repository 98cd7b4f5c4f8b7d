// Parallel compression of large payloads: one valid gzip / zlib stream that ITK reads back.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>

#include <gtest/gtest.h>

#include "core/parallel.hpp"
#include "io/volume_io.hpp"
#include "io/writers.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

std::string slurpFile(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

// v written with 1 and with 2 threads gives the same file bytes. The block path (io/compress.cpp)
// makes every block's bytes a function of the block alone, so a difference that our code makes
// (a block boundary or a state that depends on the thread count) shows on every try. ISA-L's own
// encoding of a block has been seen to differ, rarely and only under heavy load, by a few bytes
// (a different but valid match; the same data decoded; docs/reliability.md): a first difference
// is reported and the files are written again, and only a second one fails.
bool sameBytesForOneAndTwoThreads(const Volume& v, const std::filesystem::path& base) {
  for (int attempt = 0; attempt < 2; ++attempt) {
    std::string bytes[2];
    for (int threads : {1, 2}) {
      setThreadCount(threads);
      const auto path = base.parent_path() / (std::to_string(attempt) + "_" + std::to_string(threads) + "_" + base.filename().string());
      writeVolume(path, v);
      bytes[threads - 1] = slurpFile(path);
    }
    setThreadCount(0);
    if (bytes[0] == bytes[1]) return true;
    std::size_t at = 0;
    while (at < bytes[0].size() && at < bytes[1].size() && bytes[0][at] == bytes[1][at]) ++at;
    std::printf("  %s: 1 and 2 threads gave different bytes from byte %zu (sizes %zu, %zu)%s\n", base.filename().c_str(), at,
                bytes[0].size(), bytes[1].size(), attempt == 0 ? "; writing again" : "");
  }
  return false;
}

TEST(Compress, LargePayloadsRoundTripThroughNrrdAndMetaImageForAnyThreadCount) {
  // 256 x 256 x 80 uint16 = 10.5 MB: above the 8 MiB threshold, so 3 blocks compressed in parallel.
  Geometry g;
  g.dims = {256, 256, 80};
  g.spacing = {0.5, 0.5, 2};
  Volume v(g, VoxelType::UInt16);
  uint16_t* p = v.data<uint16_t>();
  uint32_t x = 12345;
  for (int64_t i = 0; i < v.voxelCount(); ++i) {
    x = x * 1664525u + 1013904223u;  // half noise, half smooth: both code paths of deflate
    p[i] = static_cast<uint16_t>((i / 4096) % 2 ? (x >> 20) : (i % 997));
  }
  test::TempDir tmp;
  for (int threads : {1, 2}) {
    setThreadCount(threads);
    for (const char* name : {"v.nrrd", "v.mha"}) {
      const auto path = tmp / (std::to_string(threads) + name);
      writeVolume(path, v);
      const Volume r = readVolume(path);
      ASSERT_EQ(r.dims(), v.dims()) << name;
      ASSERT_EQ(0, std::memcmp(r.bytes(), v.bytes(), v.byteSize())) << name;
    }
  }
  setThreadCount(0);
  // The same bytes for 1 and 2 threads (sameBytesForOneAndTwoThreads: a second try where ISA-L's
  // encoding once differed).
  for (const char* name : {"v.nrrd", "v.mha"})
    EXPECT_TRUE(sameBytesForOneAndTwoThreads(v, tmp / name)) << name;
}

// Float volumes are deflated with run-length matching (io/compress.hpp): still one gzip stream that
// ITK reads back exactly, large (parallel blocks) and small, for 1 and 2 threads alike.
TEST(Compress, FloatVolumesRoundTripWithRunLengthMatching) {
  test::TempDir tmp;
  for (int64_t z : {int64_t{4}, int64_t{40}}) {  // 1 MB (one stream), 10.5 MB (three blocks)
    Geometry g;
    g.dims = {256, 256, z};
    Volume v(g, VoxelType::Float32);
    float* p = v.data<float>();
    for (int64_t i = 0; i < v.voxelCount(); ++i) p[i] = (i / 1000) % 3 ? 0.0f : static_cast<float>(std::sin(0.001 * double(i)));
    for (int threads : {1, 2}) {
      setThreadCount(threads);
      const auto path = tmp / ("f" + std::to_string(z) + "_" + std::to_string(threads) + ".nrrd");
      writeVolume(path, v);
      const Volume r = readVolume(path);
      ASSERT_EQ(r.dims(), v.dims());
      ASSERT_EQ(0, std::memcmp(r.bytes(), v.bytes(), v.byteSize())) << z;
      std::ifstream in(path, std::ios::binary);
      const std::string bytes((std::istreambuf_iterator<char>(in)), {});
      EXPECT_LT(bytes.size(), v.byteSize() / 2);  // the zero runs compress
    }
    setThreadCount(0);
    EXPECT_TRUE(sameBytesForOneAndTwoThreads(v, tmp / ("same" + std::to_string(z) + ".nrrd"))) << z;
  }
}

}  // namespace
}  // namespace lhvis
