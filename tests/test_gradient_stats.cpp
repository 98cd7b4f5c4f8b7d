// Gradient magnitude statistics (analysis/gradient_stats.hpp): known answers, the analysis caches
// them beside the gradient, and a scene that adopts them renders what one that computes them does.
#include <bit>
#include <cstring>
#include <limits>

#include <gtest/gtest.h>

#include "analysis/gradient_stats.hpp"
#include "analysis/pipeline.hpp"
#include "core/error.hpp"
#include "core/parallel.hpp"
#include "core/phantom.hpp"
#include "io/disk_cache.hpp"
#include "render/renderer.hpp"
#include "render/scene.hpp"
#include "session/session.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

TEST(GradientStatistics, KnownAnswers) {
  // |g| = 0, 1, ..., 999: the maximum 999, a bin of 999/4096 per ~4.1 values.
  const GradientStatistics s = magnitudeStatistics(1000, [](int64_t i) { return static_cast<float>(i); });
  EXPECT_EQ(s.max, 999.0);
  ASSERT_EQ(s.histogram.size(), 4096u);
  uint64_t total = 0;
  for (uint64_t c : s.histogram) total += c;
  EXPECT_EQ(total, 1000u);
  EXPECT_EQ(s.histogram[0], 1u);     // 0 alone: 1 * 4096 / 999 > 4
  EXPECT_EQ(s.histogram[4095], 1u);  // 999 at the top bin
  // Half the voxels (500) have |g| <= 499; the 50th percentile is the upper edge of 499's bin.
  const int bin499 = static_cast<int>(499.0f * (4096 / 999.0f));
  EXPECT_DOUBLE_EQ(s.percentile(50), 999.0 * (bin499 + 1) / 4096);
  EXPECT_DOUBLE_EQ(s.percentile(100), 999.0);
  // A constant zero field: maximum 0, everything in bin 0, every percentile 0.
  const GradientStatistics z = magnitudeStatistics(10, [](int64_t) { return 0.0f; });
  EXPECT_EQ(z.max, 0.0);
  EXPECT_EQ(z.histogram[0], 10u);
  EXPECT_EQ(z.percentile(99), 0.0);
}

// An infinite |g| (a volume made in memory whose differences overflow float) is counted, not used as
// an index: the maximum is infinite, the scale zero, so every voxel falls in bin 0 (NaN products).
TEST(GradientStatistics, InfiniteMagnitudesDoNotIndexOutsideTheBins) {
  const float inf = std::numeric_limits<float>::infinity();
  const GradientStatistics s = magnitudeStatistics(8, [inf](int64_t i) { return i < 4 ? 0.0f : inf; });
  EXPECT_EQ(s.max, static_cast<double>(inf));
  uint64_t total = 0;
  for (uint64_t c : s.histogram) total += c;
  EXPECT_EQ(total, 8u);
  EXPECT_EQ(s.histogram[0], 8u);
}

// The analysis refuses a volume whose gradients would overflow float, naming the problem.
TEST(GradientStatistics, AnalysisRefusesValuesTooLargeForFloatGradients) {
  Geometry g;
  g.dims = {4, 4, 4};
  Volume v(g, VoxelType::Float32);
  float* d = v.data<float>();
  for (int64_t i = 0; i < v.voxelCount(); ++i) d[i] = i % 2 ? 1e20f : 0.0f;
  try {
    (void)analyzeVolume(v, AnalysisOptions{}, nullptr);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("would overflow 32-bit floats"), std::string::npos) << e.what();
  }
  g.spacing = {1e3, 1e3, 1e3};  // 1e17 per mm: fine
  Volume far(g, VoxelType::Float32);
  std::memcpy(far.mutableBytes(), v.bytes(), v.byteSize());
  EXPECT_FALSE(valueScaleProblem(far));
}

TEST(GradientStatistics, SameForAnyThreadCount) {
  PhantomOptions po;
  po.dims = {40, 36, 30};
  const Volume v = makePhantom(po);
  const GradientField g = computeGradient(v, DerivativeOptions{});
  const auto [one, two] = test::onOneThreadAndMany([&] { return gradientStatistics(g); }, 2);
  EXPECT_EQ(std::bit_cast<uint64_t>(one.max), std::bit_cast<uint64_t>(two.max));
  EXPECT_EQ(one.histogram, two.histogram);
}

TEST(GradientStatistics, CachedBesideTheGradientAndAdoptedByTheScene) {
  test::TempDir tmp;
  DiskCache cache(tmp.path());
  PhantomOptions po;
  po.dims = {32, 32, 32};
  const Volume v = makePhantom(po);
  const AnalysisResult first = analyzeVolume(v, AnalysisOptions{}, &cache);
  const AnalysisResult second = analyzeVolume(v, AnalysisOptions{}, &cache);
  ASSERT_TRUE(second.cacheHits.at("gradient"));
  ASSERT_TRUE(first.gradientStatistics && second.gradientStatistics);
  const GradientStatistics direct = gradientStatistics(first.gradient);
  for (const auto* s : {first.gradientStatistics.get(), second.gradientStatistics.get()}) {
    EXPECT_EQ(std::bit_cast<uint64_t>(s->max), std::bit_cast<uint64_t>(direct.max));
    EXPECT_EQ(s->histogram, direct.histogram);
  }
  // A scene given the cached statistics and one computing its own agree on every number.
  RenderScene computing(v, &first.gradient, &first.lh);
  RenderScene adopting(v, &second.gradient, &second.lh);
  adopting.adoptGradientStatistics(second.gradientStatistics);
  EXPECT_EQ(&adopting.gradientStatistics(), second.gradientStatistics.get());
  for (double p : {50.0, 95.0, 99.0, 100.0})
    EXPECT_EQ(adopting.gradientMagnitudePercentile(p), computing.gradientMagnitudePercentile(p)) << p;
  EXPECT_EQ(adopting.gradientMagnitudeMax(), computing.gradientMagnitudeMax());
  // Once used, the statistics stay: a later adoption changes nothing.
  auto other = std::make_shared<GradientStatistics>(direct);
  other->max = 1;
  adopting.adoptGradientStatistics(other);
  EXPECT_EQ(adopting.gradientMagnitudeMax(), direct.max);
}

}  // namespace
}  // namespace lhvis
