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

// v written to base's name with 1 and with 2 threads: every file must read back as v (checked
// here), and the two files should hold the same bytes. The block path (io/compress.cpp) makes every
// block's bytes a function of the block alone, so a difference that our code makes (a block
// boundary or a state that depends on the thread count) shows on every try. ISA-L's own encoding
// of a block has been seen to differ, rarely and only under heavy load, by a few bytes (a
// different but valid match; the same data decoded; docs/reliability.md): a first difference is
// reported and the files are written again, and only a second one counts.
struct Written {
  bool same = false;  // the 1- and 2-thread files' bytes agree (on the first try or the second)
  std::string bytes;  // the first try's 1-thread file
};
Written writeAtOneAndTwoThreads(const Volume& v, const std::filesystem::path& base) {
  Written w;
  for (int attempt = 0; attempt < 2; ++attempt) {
    std::string bytes[2];
    for (int threads : {1, 2}) {
      setThreadCount(threads);
      const auto path = base.parent_path() / (std::to_string(attempt) + "_" + std::to_string(threads) + "_" + base.filename().string());
      writeVolume(path, v);
      const Volume r = readVolume(path);
      EXPECT_EQ(r.dims(), v.dims()) << path;
      if (r.dims() == v.dims()) {
        EXPECT_EQ(0, std::memcmp(r.bytes(), v.bytes(), v.byteSize())) << path;
      }
      bytes[threads - 1] = slurpFile(path);
    }
    setThreadCount(0);
    if (attempt == 0) w.bytes = bytes[0];
    if (bytes[0] == bytes[1]) {
      w.same = true;
      return w;
    }
    std::size_t at = 0;
    while (at < bytes[0].size() && at < bytes[1].size() && bytes[0][at] == bytes[1][at]) ++at;
    std::printf("  %s: 1 and 2 threads gave different bytes from byte %zu (sizes %zu, %zu)%s\n", base.filename().c_str(), at,
                bytes[0].size(), bytes[1].size(), attempt == 0 ? "; writing again" : "");
  }
  return w;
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
  for (const char* name : {"v.nrrd", "v.mha"}) EXPECT_TRUE(writeAtOneAndTwoThreads(v, tmp / name).same) << name;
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
    const Written w = writeAtOneAndTwoThreads(v, tmp / ("f" + std::to_string(z) + ".nrrd"));
    EXPECT_LT(w.bytes.size(), v.byteSize() / 2) << z;  // the zero runs compress
    EXPECT_TRUE(w.same) << z;
  }
}

}  // namespace
}  // namespace lhvis
