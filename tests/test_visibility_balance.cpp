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
  // With the bound at half for every cluster the shell keeps half of its opacity: the ball gains
  // less, but it gains.
  VisibilityBalanceOptions bounded;
  bounded.hiddenFade = false;
  bounded.makeRoom = false;
  opacity = {0.6f, 0.06f};
  balanceVisibility(p, voxels, {true, true}, opacity, bounded);
  EXPECT_FLOAT_EQ(opacity[0], 0.3f);
  EXPECT_FLOAT_EQ(opacity[1], VisibilityBalanceOptions{}.maxOpacity);
  const double halfway = visibilityShares(p, opacity)[1];
  EXPECT_GT(halfway, 2 * before);
  EXPECT_LT(halfway, 0.9 * floor);
  // By default the shell hides the ball almost wholly (hiddenShares), so its bound falls with it
  // and the ball reaches its floor, the shell below half.
  opacity = {0.6f, 0.06f};
  balanceVisibility(p, voxels, {true, true}, opacity);
  EXPECT_LT(opacity[0], 0.3f);
  EXPECT_GE(visibilityShares(p, opacity)[1], 0.97 * floor);
}

// hiddenShares by hand on the two samples of TwoSamplesByHand (opacities 0.5 and 1): of cluster
// 1's opacity, 1 per ray, 6 rays, cluster 0 takes 0.5 on the +z ray (it absorbed half of the
// light in front of it): 0.5 / 6. Cluster 1 hides nothing of cluster 0, which is not asked for.
TEST(HiddenShares, TwoSamplesByHand) {
  VisibilityProbe p;
  p.dims = {1, 1, 2};
  p.cluster = {0, 1};
  p.weight = {1, 1};
  const std::vector<double> h = hiddenShares(p, {0.5f, 1.0f}, {false, true});
  ASSERT_EQ(h.size(), 2u);
  EXPECT_NEAR(h[0], 0.5 / 6, 1e-12);
  EXPECT_EQ(h[1], 0.0);
  // Asked for both: 0 is behind 1 only on -z, where 1 absorbed all: 0.5 x 1 of 6 x 0.5.
  const std::vector<double> both = hiddenShares(p, {0.5f, 1.0f}, {true, true});
  EXPECT_NEAR(both[0], 0.5 / 6, 1e-12);
  EXPECT_NEAR(both[1], 1.0 / 6, 1e-12);
}

// A shell around a ball hides most of it; a ball beside another (apart on x) hides it on one of
// the six rays through each of its samples alone (+x): at most a sixth.
TEST(HiddenShares, AShellHidesWhatItEnclosesABallBesideLittle) {
  std::vector<double> voxels;
  const VisibilityProbe shell = shellAndBall(voxels);
  EXPECT_GT(hiddenShares(shell, {0.6f, 0.6f}, {false, true})[0], 0.9);
  VisibilityProbe beside;
  beside.dims = {40, 20, 20};
  beside.cluster.assign(static_cast<std::size_t>(beside.dims.count()), -1);
  beside.weight.assign(beside.cluster.size(), 1.0f);
  for (int64_t z = 0; z < 20; ++z)
    for (int64_t y = 0; y < 20; ++y)
      for (int64_t x = 0; x < 40; ++x) {
        const double ry = y - 9.5, rz = z - 9.5, r0 = std::hypot(x - 9.5, ry, rz), r1 = std::hypot(x - 29.5, ry, rz);
        if (r0 < 6) beside.cluster[static_cast<std::size_t>(beside.dims.index(x, y, z))] = 0;
        if (r1 < 4) beside.cluster[static_cast<std::size_t>(beside.dims.index(x, y, z))] = 1;
      }
  const double h = hiddenShares(beside, {0.6f, 0.6f}, {false, true})[0];
  EXPECT_GT(h, 0.1);
  EXPECT_LT(h, 1.0 / 6 + 1e-9);
}

// Room for a capped cluster: the shell around the ball may not fade (its bound at half, the fade
// off), but a third cluster beside them, not lifted, goes down, so that the ball, at the largest
// opacity, gains share; without room it stays where the balance left it.
TEST(VisibilityBalance, RoomForACappedClusterComesFromTheOthersWithinTheirBounds) {
  std::vector<double> voxels;
  VisibilityProbe p = shellAndBall(voxels);
  voxels.push_back(0);
  for (int64_t z = 0; z < 40; ++z)
    for (int64_t y = 0; y < 40; ++y)
      for (int64_t x = 0; x < 2; ++x) {  // a slab at the x = 0 face, outside the shell
        p.cluster[static_cast<std::size_t>(p.dims.index(x, y, z))] = 2;
        ++voxels[2];
      }
  VisibilityBalanceOptions noRoom, room;
  noRoom.hiddenFade = room.hiddenFade = false;
  noRoom.makeRoom = false;
  std::vector<float> a{0.6f, 0.06f, 0.6f}, b = a;
  balanceVisibility(p, voxels, {true, true, true}, a, noRoom);
  balanceVisibility(p, voxels, {true, true, true}, b, room);
  ASSERT_FLOAT_EQ(a[1], room.maxOpacity);  // capped, short of its floor
  EXPECT_FLOAT_EQ(b[1], room.maxOpacity);
  EXPECT_LE(b[0], a[0]);
  EXPECT_LT(b[2], a[2]);  // the slab makes room,
  EXPECT_GE(b[2], 0.5f * 0.6f - 1e-6f);  // within its bound
  EXPECT_GT(visibilityShares(p, b)[1], visibilityShares(p, a)[1]);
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
