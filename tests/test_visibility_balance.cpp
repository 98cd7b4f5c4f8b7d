// Balanced visibility (tf/visibility_balance.hpp, issue 13): the shares of the picture against
// hand-computed answers, the balance lifting a hidden inner boundary to its floor and leaving a
// picture where every boundary has its floor alone, the probe's sides, and the same result for one
// thread and for all.
#include <cmath>

#include <gtest/gtest.h>

#include "core/parallel.hpp"
#include "tf/visibility_balance.hpp"

namespace lhvis {
namespace {

// Two samples on top of each other (1 x 1 x 2). Rays along x and y see each sample alone, twice
// (both ways): opacity a contributes 2a per axis. Along z, +z meets sample 0 first and -z sample 1.
TEST(VisibilityShares, TwoSamplesByHand) {
  VisibilityProbe p;
  p.dims = {1, 1, 2};
  p.cluster = {0, 1};
  p.weight = {1, 1};
  // Opacities 0.5 and 1: x and y give 0: 2 x 2 x 0.5 = 2, 1: 2 x 2 x 1 = 4; +z: 0.5 and 0.5 x 1;
  // -z: 1 and nothing behind it. 0: 2.5, 1: 5.5 of 8.
  std::vector<double> s = visibilityShares(p, {0.5f, 1.0f});
  ASSERT_EQ(s.size(), 2u);
  EXPECT_NEAR(s[0], 2.5 / 8, 1e-12);
  EXPECT_NEAR(s[1], 5.5 / 8, 1e-12);
  // A sample standing for two voxels: opacity 1 - (1 - a)^2, 0.75 and 1: 0: 3 + 0.75, 1: 4 + 0.25 + 1.
  p.step = 2;
  s = visibilityShares(p, {0.5f, 1.0f});
  EXPECT_NEAR(s[0], 3.75 / 9, 1e-12);
  EXPECT_NEAR(s[1], 5.25 / 9, 1e-12);
  // The gradient weight scales the opacity; a cluster without opacity, or without an id, has none.
  p.step = 1;
  p.weight = {0.5, 1};
  p.cluster = {0, -1};
  s = visibilityShares(p, {0.5f, 1.0f});
  EXPECT_DOUBLE_EQ(s[0], 1.0);
  EXPECT_DOUBLE_EQ(s[1], 0.0);
  EXPECT_EQ(visibilityShares(p, {0.0f, 0.0f}), (std::vector<double>{0.0, 0.0}));
}

// A large outer shell (cluster 0) around a small ball (cluster 1), as skin around a small inner
// boundary: drawn with 0.6 and 0.06 the ball has almost no share of the picture.
VisibilityProbe shellAndBall(std::vector<double>& voxels) {
  VisibilityProbe p;
  p.dims = {40, 40, 40};
  const auto n = static_cast<std::size_t>(p.dims.count());
  p.cluster.assign(n, -1);
  p.weight.assign(n, 1.0f);
  voxels.assign(2, 0);
  for (int64_t z = 0; z < 40; ++z)
    for (int64_t y = 0; y < 40; ++y)
      for (int64_t x = 0; x < 40; ++x) {
        const double r = std::sqrt((x - 19.5) * (x - 19.5) + (y - 19.5) * (y - 19.5) + (z - 19.5) * (z - 19.5));
        const int c = r >= 15 && r < 18 ? 0 : r < 4 ? 1 : -1;
        if (c < 0) continue;
        p.cluster[static_cast<std::size_t>(p.dims.index(x, y, z))] = c;
        ++voxels[static_cast<std::size_t>(c)];
      }
  return p;
}

TEST(VisibilityBalance, LiftsAHiddenInnerBoundaryToItsFloor) {
  std::vector<double> voxels;
  const VisibilityProbe p = shellAndBall(voxels);
  std::vector<float> opacity{0.6f, 0.06f};
  const double before = visibilityShares(p, opacity)[1];
  VisibilityBalanceOptions o;
  const double floor = o.floorFraction * std::pow(voxels[1], o.exponent) /
                       (std::pow(voxels[0], o.exponent) + std::pow(voxels[1], o.exponent));
  ASSERT_LT(before, 0.5 * floor);  // hidden before
  // Free to thin the shell as far as it takes: the ball gets its floor.
  o.keepFraction = 0;
  balanceVisibility(p, voxels, {true, true}, opacity, o);
  const std::vector<double> after = visibilityShares(p, opacity);
  EXPECT_NEAR(after[1], floor, 0.05 * floor);
  EXPECT_LT(opacity[0], 0.1f);  // the shell thinner,
  EXPECT_GT(opacity[1], 0.06f);  // the ball denser
  EXPECT_LE(opacity[1], o.maxOpacity);
  // By default the shell keeps half of its opacity: the ball gains less, but it gains.
  opacity = {0.6f, 0.06f};
  balanceVisibility(p, voxels, {true, true}, opacity);
  EXPECT_FLOAT_EQ(opacity[0], 0.3f);
  EXPECT_FLOAT_EQ(opacity[1], VisibilityBalanceOptions{}.maxOpacity);
  EXPECT_GT(visibilityShares(p, opacity)[1], 2 * before);
}

TEST(VisibilityBalance, LeavesAPictureWhereEveryBoundaryHasItsFloor) {
  std::vector<double> voxels;
  const VisibilityProbe p = shellAndBall(voxels);
  // The shell faint and the ball dense: the ball has more than its floor, the shell too.
  std::vector<float> opacity{0.01f, 0.6f};  // shares 0.66 and 0.34, floors 0.36 and 0.14
  const std::vector<float> given = opacity;
  balanceVisibility(p, voxels, {true, true}, opacity);
  EXPECT_EQ(opacity, given);
  // A cluster not balanced keeps its opacity, and so does one below minFraction of the voxels.
  opacity = {0.6f, 0.06f};
  balanceVisibility(p, voxels, {true, false}, opacity);
  EXPECT_EQ(opacity, (std::vector<float>{0.6f, 0.06f}));
  VisibilityBalanceOptions o;
  o.minFraction = 0.5;  // the ball is far below half of the voxels
  balanceVisibility(p, voxels, {true, true}, opacity, o);
  EXPECT_EQ(opacity, (std::vector<float>{0.6f, 0.06f}));
}

TEST(VisibilityBalance, SameForAnyThreadCount) {
  std::vector<double> voxels;
  const VisibilityProbe p = shellAndBall(voxels);
  const int before = threadCount();
  setThreadCount(1);
  std::vector<float> one{0.6f, 0.06f};
  balanceVisibility(p, voxels, {true, true}, one);
  setThreadCount(before);
  std::vector<float> all{0.6f, 0.06f};
  balanceVisibility(p, voxels, {true, true}, all);
  EXPECT_EQ(one, all);
}

TEST(VisibilityProbe, StepKeepsTheProbeSmall) {
  EXPECT_EQ(visibilityProbeStep({64, 64, 64}), 1);
  EXPECT_EQ(visibilityProbeStep({65, 64, 64}), 2);
  EXPECT_EQ(visibilityProbeStep({256, 256, 256}), 4);
  EXPECT_EQ(visibilityProbeStep({512, 512, 275}), 7);  // 74 x 74 x 40 samples
  EXPECT_EQ(visibilityProbeDims({512, 512, 275}, 7), (Dims{74, 74, 40}));
  EXPECT_EQ(visibilityProbeStep({1, 1, 1}), 1);
}

}  // namespace
}  // namespace lhvis
