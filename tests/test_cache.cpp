// The cache of derived data: hits, misses on changed parameters, recovery from broken entries.
#include <filesystem>
#include <cstring>
#include <fstream>

#include <gtest/gtest.h>

#include "analysis/pipeline.hpp"
#include "core/phantom.hpp"
#include "io/disk_cache.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

Volume smallPhantom() {
  PhantomOptions po;
  po.dims = {24, 24, 24};
  return makePhantom(po);
}

TEST(Cache, StoreLoadAndSizeMismatch) {
  test::TempDir tmp;
  DiskCache cache(tmp.path());
  std::vector<int> a = {1, 2, 3, 4};
  cache.store("k1", a.data(), a.size() * sizeof(int));
  std::vector<int> b(4);
  EXPECT_TRUE(cache.load("k1", b.data(), b.size() * sizeof(int)));
  EXPECT_EQ(a, b);
  std::vector<int> c(5);
  EXPECT_FALSE(cache.load("k1", c.data(), c.size() * sizeof(int)));  // another size: not this entry
  EXPECT_FALSE(cache.load("absent", b.data(), b.size() * sizeof(int)));
  // No temporary files are left beside the entries.
  for (const auto& e : fs::directory_iterator(tmp.path())) EXPECT_EQ(e.path().extension(), ".lhc") << e.path();
}

TEST(Cache, TruncatedOrCorruptEntryIsDetectedAndRecomputed) {
  test::TempDir tmp;
  DiskCache cache(tmp.path());
  const Volume v = smallPhantom();
  AnalysisOptions o;
  const AnalysisResult first = analyzeVolume(v, o, &cache);
  EXPECT_FALSE(first.cacheHits.at("lh"));
  const AnalysisResult second = analyzeVolume(v, o, &cache);
  EXPECT_TRUE(second.cacheHits.at("gradient"));
  EXPECT_TRUE(second.cacheHits.at("second_derivative"));
  EXPECT_TRUE(second.cacheHits.at("lh"));
  ASSERT_EQ(0, std::memcmp(first.lh.values.data(), second.lh.values.data(), first.lh.values.size() * sizeof(LhSample)));
  // Truncate the LH entry and flip a byte in the gradient entry: both are detected, recomputed and
  // stored again, and the results do not change.
  for (const auto& e : fs::directory_iterator(tmp.path())) {
    const std::string name = e.path().filename().string();
    if (name.starts_with("lh-")) fs::resize_file(e.path(), fs::file_size(e.path()) - 100);
    if (name.starts_with("gradient-")) {
      std::fstream f(e.path(), std::ios::in | std::ios::out | std::ios::binary);
      f.seekp(4096 + 1000);  // in the payload, which starts on the second page
      f.put('\x5a');
    }
  }
  const AnalysisResult third = analyzeVolume(v, o, &cache);
  EXPECT_FALSE(third.cacheHits.at("lh"));
  EXPECT_FALSE(third.cacheHits.at("gradient"));
  EXPECT_TRUE(third.cacheHits.at("second_derivative"));
  ASSERT_EQ(0, std::memcmp(first.lh.values.data(), third.lh.values.data(), first.lh.values.size() * sizeof(LhSample)));
  const AnalysisResult fourth = analyzeVolume(v, o, &cache);
  EXPECT_TRUE(fourth.cacheHits.at("lh"));
  EXPECT_TRUE(fourth.cacheHits.at("gradient"));
}

TEST(Cache, ChangedParameterOrInputMisses) {
  test::TempDir tmp;
  DiskCache cache(tmp.path());
  const Volume v = smallPhantom();
  AnalysisOptions o;
  analyzeVolume(v, o, &cache);
  AnalysisOptions step = o;
  step.lh.step = 0.5;  // same derivatives, new LH
  const AnalysisResult r1 = analyzeVolume(v, step, &cache);
  EXPECT_TRUE(r1.cacheHits.at("gradient"));
  EXPECT_FALSE(r1.cacheHits.at("lh"));
  AnalysisOptions kernel = o;
  kernel.lh.derivatives.kernel = DerivativeKernel::Sobel;  // new derivatives: everything misses
  const AnalysisResult r2 = analyzeVolume(v, kernel, &cache);
  EXPECT_FALSE(r2.cacheHits.at("gradient"));
  EXPECT_FALSE(r2.cacheHits.at("second_derivative"));
  EXPECT_FALSE(r2.cacheHits.at("lh"));
  Volume w = v.clone();
  w.data<uint8_t>()[100] ^= 1;  // one voxel changed: a new content hash
  const AnalysisResult r3 = analyzeVolume(w, o, &cache);
  EXPECT_FALSE(r3.cacheHits.at("gradient"));
  // Histogram settings do not touch the cached arrays.
  AnalysisOptions bins = o;
  bins.lhBins = 64;
  const AnalysisResult r4 = analyzeVolume(v, bins, &cache);
  EXPECT_TRUE(r4.cacheHits.at("lh"));
}

TEST(Cache, EvictsLeastRecentlyUsedBeyondLimit) {
  test::TempDir tmp;
  DiskCache cache(tmp.path(), 12000);
  std::vector<char> blob(1000, 'x');
  cache.store("a", blob.data(), blob.size());
  cache.store("b", blob.data(), blob.size());
  cache.store("c", blob.data(), blob.size());  // three entries of 4096 + 1000 bytes exceed 12000: "a" goes
  EXPECT_FALSE(fs::exists(cache.entryPath("a")));
  EXPECT_TRUE(fs::exists(cache.entryPath("c")));
}

}  // namespace
}  // namespace lhvis

namespace lhvis {
namespace {

// A large entry is mapped into a page block of its array (no copy into fresh memory): the values
// are the stored ones, the array can be written (copy on write: the entry stays as it was), and
// a flipped byte is still found by the payload's hash.
TEST(Cache, LargeEntriesAreMappedCopyOnWriteAndStillChecked) {
  test::TempDir tmp;
  DiskCache cache(tmp.path());
  UninitVector<float> data;
  resizeLarge(data, (3u << 20) / sizeof(float) + 123);  // over a page block, not a whole number of pages
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = static_cast<float>(i % 1000) * 0.5f;
  cache.store("big", data.data(), data.size() * sizeof(float));
  UninitVector<float> back;
  resizeLarge(back, data.size());
  ASSERT_TRUE(cache.load("big", back.data(), back.size() * sizeof(float)));
  EXPECT_EQ(0, std::memcmp(back.data(), data.data(), data.size() * sizeof(float)));
  back[5] = -1.0f;  // a private copy of that page
  UninitVector<float> again;
  resizeLarge(again, data.size());
  ASSERT_TRUE(cache.load("big", again.data(), again.size() * sizeof(float)));
  EXPECT_EQ(again[5], data[5]);
  {
    std::fstream f(cache.entryPath("big"), std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(4096 + (2u << 20));
    f.put('\x5a');
  }
  UninitVector<float> bad;
  resizeLarge(bad, data.size());
  EXPECT_FALSE(cache.load("big", bad.data(), bad.size() * sizeof(float)));
  EXPECT_FALSE(fs::exists(cache.entryPath("big")));  // a corrupt entry is discarded
}

}  // namespace
}  // namespace lhvis
