// Mean shift clustering of weighted 2D grids (thesis 4.3) against known answers and against the
// plain reference (tests/reference_mean_shift.hpp), plus the cluster palette.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>
#include <string>

#include <gtest/gtest.h>

#include "analysis/classification.hpp"
#include "analysis/mean_shift.hpp"
#include "analysis/pipeline.hpp"
#include "analysis/palette.hpp"
#include "core/error.hpp"
#include "core/parallel.hpp"
#include "core/phantom.hpp"
#include "io/volume_io.hpp"
#include "lh_like_histogram.hpp"
#include "reference_mean_shift.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

WeightedGrid2D emptyGrid(int w, int h) {
  WeightedGrid2D g;
  g.width = w;
  g.height = h;
  g.weights.assign(static_cast<std::size_t>(w) * h, 0.0);
  return g;
}

double& at(WeightedGrid2D& g, int x, int y) { return g.weights[static_cast<std::size_t>(y) * g.width + x]; }

// An isotropic Gaussian blob of `total` voxels centred on the centre of bin (cx, cy), counts rounded
// to integers. Rounding is symmetric about the centre, so the blob's weighted centroid is exactly
// the bin centre (cx + 0.5, cy + 0.5).
void addBlob(WeightedGrid2D& g, int cx, int cy, double sigma, double total) {
  const int r = static_cast<int>(std::ceil(5 * sigma));
  double sum = 0;
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) sum += std::exp(-(dx * dx + dy * dy) / (2 * sigma * sigma));
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const int x = cx + dx, y = cy + dy;
      if (x < 0 || y < 0 || x >= g.width || y >= g.height) continue;
      at(g, x, y) += std::round(total * std::exp(-(dx * dx + dy * dy) / (2 * sigma * sigma)) / sum);
    }
}

MeanShiftOptions optionsFor(MeanShiftKernel k, double bandwidthBins) {
  MeanShiftOptions o;
  o.minClusterSide = 0;  // the plain mean shift (the reference has no merging)
  o.kernel = k;
  o.bandwidth = bandwidthBins;
  o.lengthUnit = LengthUnit::Bins;
  return o;
}

double distance(const BinPoint& a, const BinPoint& b) { return std::hypot(a.x - b.x, a.y - b.y); }

// The cluster whose mode is nearest to p, and that distance.
std::pair<int, double> nearestCluster(const MeanShiftResult& r, BinPoint p) {
  int best = -1;
  double d = 1e300;
  for (const MeanShiftCluster& c : r.clusters)
    if (distance(c.mode, p) < d) {
      d = distance(c.mode, p);
      best = c.id;
    }
  return {best, d};
}

struct Agreement {
  double worstModeDistance = 0;  // over reference modes to the nearest fast mode and back
  double sameWeight = 0;         // fraction of the voxels whose bin lands in the matching cluster
};

// Each reference mode is matched to the fast cluster with the nearest mode; a bin agrees when the
// fast method put it into the cluster matched to its reference mode.
Agreement compare(const WeightedGrid2D& g, const MeanShiftResult& fast, const test::ReferenceMeanShift& ref) {
  Agreement a;
  std::vector<int> match(ref.modes.size());
  for (std::size_t m = 0; m < ref.modes.size(); ++m) {
    const auto [c, d] = nearestCluster(fast, ref.modes[m]);
    match[m] = c;
    a.worstModeDistance = std::max(a.worstModeDistance, d);
  }
  for (const MeanShiftCluster& c : fast.clusters) {
    double d = 1e300;
    for (const BinPoint& m : ref.modes) d = std::min(d, distance(c.mode, m));
    a.worstModeDistance = std::max(a.worstModeDistance, d);
  }
  double same = 0, total = 0;
  for (std::size_t b = 0; b < g.weights.size(); ++b) {
    if (!(g.weights[b] > 0)) continue;
    total += g.weights[b];
    if (fast.binCluster[b] == match[static_cast<std::size_t>(ref.binMode[b])]) same += g.weights[b];
  }
  a.sameWeight = same / total;
  return a;
}

void expectSameResult(const MeanShiftResult& a, const MeanShiftResult& b) {
  EXPECT_EQ(a.clusters, b.clusters);
  EXPECT_EQ(a.binCluster, b.binCluster);
  EXPECT_EQ(a.modes, b.modes);
}

TEST(MeanShiftPalette, KellyColoursFirstThenDistinctGeneratedOnes) {
  // Kelly's published order, without white, black, grey and olive (they read as histogram counts).
  EXPECT_EQ(paletteColor(0), (Rgb8{0xFF, 0xB3, 0x00}));   // vivid yellow
  EXPECT_EQ(paletteColor(1), (Rgb8{0x80, 0x3E, 0x75}));   // strong purple
  EXPECT_EQ(paletteColor(17), (Rgb8{0xF1, 0x3A, 0x13}));  // vivid reddish orange
  auto rgbDistance = [](Rgb8 a, Rgb8 b) {
    return std::sqrt(double((a.r - b.r) * (a.r - b.r) + (a.g - b.g) * (a.g - b.g) + (a.b - b.b) * (a.b - b.b)));
  };
  // The first eight are far apart (74 in RGB units at the closest pair), all eighteen at least 23
  // apart (vivid orange and reddish orange); bounds a little below the values so that they test
  // the order, not the last digit.
  for (int i = 0; i < 18; ++i)
    for (int j = 0; j < i; ++j) EXPECT_GT(rgbDistance(paletteColor(i), paletteColor(j)), i < 8 ? 70.0 : 20.0) << i << " " << j;
  // Generated colours differ from the eight before them by more than 30, and none is grey
  // (max - min channel >= 40), for the first 200.
  for (int i = 0; i < 200; ++i) {
    const Rgb8 c = paletteColor(i);
    EXPECT_GE(std::max({c.r, c.g, c.b}) - std::min({c.r, c.g, c.b}), 40) << i;
    if (i >= kPaletteBaseSize) {
      for (int j = i - 8; j < i; ++j) EXPECT_GT(rgbDistance(c, paletteColor(j)), 30.0) << i << " " << j;
    }
  }
}

TEST(MeanShift, WeightedBlobsHaveTheirModesAtTheirCentres) {
  // Three symmetric blobs of different weights, 40+ bins apart. Epanechnikov (h = 8): no window
  // holds two blobs, and a window centred on a blob's centre holds a symmetric part of it, so the
  // mode is the centre; the ascent stops once a step is below the tolerance (1e-3 bin), about that
  // far from it (1.2e-3 seen). Normal kernel (h = 8): the other blobs' tails pull by about
  // w2/w1 * D * exp(-D^2 / 2(h^2 + s^2)) ~ 3 * 40 * 1e-5 ~ 1e-3 bin. 0.01 bin covers both.
  WeightedGrid2D g = emptyGrid(96, 96);
  addBlob(g, 20, 20, 2.0, 3e5);
  addBlob(g, 70, 30, 2.5, 1e5);
  addBlob(g, 40, 75, 1.5, 2e5);
  const std::vector<BinPoint> centres{{20.5, 20.5}, {40.5, 75.5}, {70.5, 30.5}};  // by decreasing weight
  for (MeanShiftKernel k : {MeanShiftKernel::Epanechnikov, MeanShiftKernel::Normal}) {
    const MeanShiftResult r = meanShift(g, optionsFor(k, 8.0));
    ASSERT_EQ(r.clusters.size(), 3u) << toString(k);
    for (std::size_t c = 0; c < 3; ++c) {
      EXPECT_NEAR(r.clusters[c].mode.x, centres[c].x, 0.01) << toString(k) << " cluster " << c;
      EXPECT_NEAR(r.clusters[c].mode.y, centres[c].y, 0.01) << toString(k) << " cluster " << c;
    }
    // Each blob is one cluster: its voxel count is the blob's (rounded counts, so exact sums).
    double w0 = 0;
    for (int y = 0; y < 40; ++y)
      for (int x = 0; x < 40; ++x) w0 += at(g, x, y);
    EXPECT_EQ(r.clusters[0].weight, w0) << toString(k);
  }
}

TEST(MeanShift, WeightsChangeTheAnswer) {
  // One row: bin 20 (A) and bins 28..37 (B), flat window h = 10. Worked by hand (centres at x + 0.5):
  // - A weighs 1000, B bins 1: A's window [10.5, 30.5] holds A and bins 28..30, whose centroid
  //   (20500 + 88.5) / 1003 is a fixed point; bins 31..37 see all of B but not A and settle at
  //   B's centroid 33.0. Two clusters.
  // - All weights 1: A's window pulls it to 27.25, then 31.3, then B's centroid 33.0. One cluster.
  // Flat windows reach their fixed points exactly, so 1e-9 allows only rounding.
  WeightedGrid2D g = emptyGrid(64, 16);
  for (int x = 28; x <= 37; ++x) at(g, x, 8) = 1;
  WeightedGrid2D unweighted = g;
  at(g, 20, 8) = 1000;
  at(unweighted, 20, 8) = 1;
  const MeanShiftOptions o = optionsFor(MeanShiftKernel::Epanechnikov, 10.0);
  const MeanShiftResult rw = meanShift(g, o), ru = meanShift(unweighted, o);
  ASSERT_EQ(rw.clusters.size(), 2u);
  EXPECT_NEAR(rw.clusters[0].mode.x, 20588.5 / 1003.0, 1e-9);
  EXPECT_NEAR(rw.clusters[0].mode.y, 8.5, 1e-9);
  EXPECT_EQ(rw.clusters[0].weight, 1003);
  EXPECT_NEAR(rw.clusters[1].mode.x, 33.0, 1e-9);
  EXPECT_EQ(rw.clusters[1].weight, 7);
  ASSERT_EQ(ru.clusters.size(), 1u);
  EXPECT_NEAR(ru.clusters[0].mode.x, 33.0, 1e-9);
  EXPECT_EQ(ru.clusterOfBin(20, 8), ru.clusterOfBin(37, 8));
}

TEST(MeanShift, KernelsDifferOnCloseBlobs) {
  // Two equal blobs (sigma 1.5) 16 bins apart, h = 10. No voxel lies between them (the rounded
  // counts vanish 7 bins out), so a flat window holds one blob or parts of both, and the blobs
  // stay two clusters with their modes at their centres (0.01 bin: convergence tolerance). The
  // normal kernel's estimate is the mixture of two Gaussians of sigma sqrt(1.5^2 + 10^2) = 10.1
  // whose centres are closer than 2 sigma: one mode, at the midpoint by symmetry. Its top is flat,
  // so the ascent slows down there and stops a few steps' length short (1.7e-3 bin seen): 0.01.
  WeightedGrid2D g = emptyGrid(64, 64);
  addBlob(g, 24, 32, 1.5, 1e5);
  addBlob(g, 40, 32, 1.5, 1e5);
  for (int x = 31; x <= 33; ++x) ASSERT_EQ(at(g, x, 32), 0.0);
  const MeanShiftResult flat = meanShift(g, optionsFor(MeanShiftKernel::Epanechnikov, 10.0));
  const MeanShiftResult normal = meanShift(g, optionsFor(MeanShiftKernel::Normal, 10.0));
  ASSERT_EQ(flat.clusters.size(), 2u);
  std::vector<double> xs{flat.clusters[0].mode.x, flat.clusters[1].mode.x};
  std::sort(xs.begin(), xs.end());
  EXPECT_NEAR(xs[0], 24.5, 0.01);
  EXPECT_NEAR(xs[1], 40.5, 0.01);
  ASSERT_EQ(normal.clusters.size(), 1u);
  EXPECT_NEAR(normal.clusters[0].mode.x, 32.5, 0.01);
  EXPECT_NEAR(normal.clusters[0].mode.y, 32.5, 0.01);
}

TEST(MeanShift, MemoChangesNoResult) {
  // The memo only skips work: every ascent is a function of its state (mean_shift.cpp), so the
  // clusters, bin map and modes must be identical, bit for bit.
  const WeightedGrid2D g = test::makeLhLikeHistogram({128, 4e6});
  for (MeanShiftKernel k : {MeanShiftKernel::Epanechnikov, MeanShiftKernel::Normal})
    for (double bw : {0.1, 0.2}) {
      MeanShiftOptions o;
      o.kernel = k;
      o.bandwidth = bw;
      o.minClusterSide = 3.2;  // bins (0.025 of 128)
      const MeanShiftResult with = meanShift(g, o);
      o.pathMemo = false;
      const MeanShiftResult without = meanShift(g, o);
      SCOPED_TRACE(std::string(toString(k)) + " " + std::to_string(bw));
      expectSameResult(with, without);
      EXPECT_LT(with.stats.windowSums, without.stats.windowSums);  // and it does skip work
    }
}

TEST(MeanShift, SameResultForOneAndTwoThreads) {
  const WeightedGrid2D g = test::makeLhLikeHistogram({256, 1.6e7});
  for (MeanShiftKernel k : {MeanShiftKernel::Epanechnikov, MeanShiftKernel::Normal}) {
    MeanShiftOptions o;
    o.kernel = k;
    o.bandwidth = 0.1;
    const auto [one, two] = test::onOneThreadAndMany([&] { return meanShift(g, o); }, 2);
    SCOPED_TRACE(toString(k));
    expectSameResult(one, two);
  }
}

// Light clusters (--min-cluster-voxels): on the LH-like histogram the 80 k-voxel sliver next to the
// tissue peak (see the test below) is lighter than 100 k voxels and has the tissue mode within the
// bandwidth, so it merges into it; afterwards no cluster lighter than the limit has another mode
// within the bandwidth, and the voxels are all still assigned.
TEST(MeanShift, LightClustersMergeIntoTheNearestModeWithinTheBandwidth) {
  const WeightedGrid2D g = test::makeLhLikeHistogram({128, 4e6});
  MeanShiftOptions o;
  o.minClusterSide = 0;  // the plain mean shift (the reference has no merging)
  const MeanShiftResult plain = meanShift(g, o);
  ASSERT_NE(plain.clusterOfBin(38, 38), plain.clusterOfBin(40, 40));
  double gridWeight = 0;
  for (double w : g.weights) gridWeight += w;
  o.minClusterFraction = 1e5 / gridWeight;
  const double limit = o.minClusterFraction * gridWeight;
  const MeanShiftResult merged = meanShift(g, o);
  const double h = merged.bandwidthBins;
  EXPECT_LT(merged.clusters.size(), plain.clusters.size());
  EXPECT_EQ(merged.clusterOfBin(38, 38), merged.clusterOfBin(40, 40));
  double total = 0, plainTotal = 0;
  for (const MeanShiftCluster& c : plain.clusters) plainTotal += c.weight;
  for (const MeanShiftCluster& c : merged.clusters) {
    total += c.weight;
    if (c.weight >= limit) continue;
    for (const MeanShiftCluster& d : merged.clusters)
      if (d.id != c.id) {
        EXPECT_GT(distance(c.mode, d.mode), h) << "light cluster " << c.id << " left beside " << d.id;
      }
  }
  EXPECT_EQ(total, plainTotal);
  // Every surviving cluster is one of the plain run's, with its mode.
  for (const MeanShiftCluster& c : merged.clusters) {
    bool found = false;
    for (const MeanShiftCluster& d : plain.clusters) found = found || distance(c.mode, d.mode) < 1e-9;
    EXPECT_TRUE(found) << "cluster " << c.id;
  }
}

TEST(MeanShift, ThinClustersMergeLikeFigure45) {
  // The LH-like histogram at 20% bandwidth shows what figure 4.5b shows for the tooth: the flat
  // window splits the heavy tissue peak on the diagonal, because the air | tissue blob lies right
  // at the window's edge, and one column of it (x = 38, with 80 k voxels) ascends to a fixed point
  // of its own, 1.8 bins from the tissue mode: a cluster one bin wide. The reference finds that
  // mode too, so it is the kernel's, not an artefact of the fast method.
  const WeightedGrid2D g = test::makeLhLikeHistogram({128, 4e6});
  MeanShiftOptions o;
  o.minClusterSide = 0;  // the plain mean shift (the reference has no merging)
  const MeanShiftResult plain = meanShift(g, o);
  const double h = plain.bandwidthBins;
  const int sliver = plain.clusterOfBin(38, 38), tissue = plain.clusterOfBin(40, 40);
  ASSERT_GE(sliver, 0);
  ASSERT_GE(tissue, 0);
  ASSERT_NE(sliver, tissue);
  const MeanShiftCluster& s = plain.clusters[static_cast<std::size_t>(sliver)];
  EXPECT_EQ(s.box.sizeX(), 1);
  EXPECT_GE(s.weight, 80000);
  EXPECT_LT(distance(s.mode, plain.clusters[static_cast<std::size_t>(tissue)].mode), h);
  const test::ReferenceMeanShift ref = test::referenceMeanShift(g, MeanShiftKernel::Epanechnikov, h, 1e-5, 20000, o.modeMergeDistance);
  double toReference = 1e300;
  for (const BinPoint& m : ref.modes) toReference = std::min(toReference, distance(m, s.mode));
  EXPECT_LT(toReference, 0.5);

  // With thin-cluster merging (shortest side below 3 bins), every thin cluster that has a mode
  // within the bandwidth goes into the cluster with the nearest such mode. Here each one's nearest
  // neighbour is a compact cluster, so the expected map follows from the plain result directly.
  o.minClusterSide = 3.0;
  o.lengthUnit = LengthUnit::Bins;
  o.bandwidth = 0.2 * 128;
  const MeanShiftResult merged = meanShift(g, o);
  auto isThin = [](const MeanShiftCluster& c) { return std::min(c.box.sizeX(), c.box.sizeY()) < 3; };
  std::vector<int> target(plain.clusters.size());
  int thin = 0;
  for (const MeanShiftCluster& c : plain.clusters) {
    target[static_cast<std::size_t>(c.id)] = c.id;
    if (!isThin(c)) continue;
    int best = -1;
    double bestDist = h;
    for (const MeanShiftCluster& d : plain.clusters)
      if (d.id != c.id && distance(c.mode, d.mode) <= bestDist) {
        best = d.id;
        bestDist = distance(c.mode, d.mode);
      }
    ASSERT_GE(best, 0) << "thin cluster " << c.id << " has no neighbour within the bandwidth";
    ASSERT_FALSE(isThin(plain.clusters[static_cast<std::size_t>(best)]));
    target[static_cast<std::size_t>(c.id)] = best;
    ++thin;
  }
  ASSERT_GE(thin, 1);
  EXPECT_EQ(merged.clusters.size(), plain.clusters.size() - static_cast<std::size_t>(thin));
  for (std::size_t b = 0; b < g.weights.size(); ++b) {
    if (!(g.weights[b] > 0)) continue;
    const int expected = target[static_cast<std::size_t>(plain.binCluster[b])];
    const int got = merged.binCluster[b];
    ASSERT_GE(got, 0);
    // Clusters are renumbered by weight; they are identified by their (unchanged) modes.
    EXPECT_EQ(merged.clusters[static_cast<std::size_t>(got)].mode, plain.clusters[static_cast<std::size_t>(expected)].mode) << "bin " << b;
  }
  // The sliver joined the tissue cluster, while the compact cluster beside it, 5 bins away and so
  // well within the bandwidth too, stays apart: only thin clusters merge.
  EXPECT_EQ(merged.clusterOfBin(38, 38), merged.clusterOfBin(40, 40));
  EXPECT_NE(merged.clusterOfBin(36, 36), merged.clusterOfBin(40, 40));
  EXPECT_LT(distance(merged.clusters[static_cast<std::size_t>(merged.clusterOfBin(36, 36))].mode,
                     merged.clusters[static_cast<std::size_t>(merged.clusterOfBin(40, 40))].mode),
            h);
}

TEST(MeanShift, ClustersAreOrderedAndDescribeTheirBins) {
  const WeightedGrid2D g = test::makeLhLikeHistogram({128, 4e6});
  const MeanShiftResult r = meanShift(g, MeanShiftOptions{});
  ASSERT_GE(r.clusters.size(), 5u);
  std::vector<double> weight(r.clusters.size(), 0);
  std::vector<int64_t> bins(r.clusters.size(), 0);
  std::vector<BinBox> box(r.clusters.size(), BinBox{1 << 30, 1 << 30, -1, -1});
  for (int y = 0; y < g.height; ++y)
    for (int x = 0; x < g.width; ++x) {
      const int c = r.clusterOfBin(x, y);
      const double w = g.weights[static_cast<std::size_t>(y) * g.width + x];
      ASSERT_EQ(c < 0, !(w > 0)) << x << " " << y;  // every non-empty bin has a cluster, no empty one
      if (c < 0) continue;
      weight[static_cast<std::size_t>(c)] += w;
      ++bins[static_cast<std::size_t>(c)];
      BinBox& b = box[static_cast<std::size_t>(c)];
      b = {std::min(b.minX, x), std::min(b.minY, y), std::max(b.maxX, x), std::max(b.maxY, y)};
    }
  for (std::size_t c = 0; c < r.clusters.size(); ++c) {
    EXPECT_EQ(r.clusters[c].id, static_cast<int>(c));
    EXPECT_EQ(r.clusters[c].weight, weight[c]);  // integer counts: exact sums
    EXPECT_EQ(r.clusters[c].binCount, bins[c]);
    EXPECT_EQ(r.clusters[c].box, box[c]);
    EXPECT_EQ(r.clusters[c].color, paletteColor(static_cast<int>(c)));
    if (c > 0) {
      EXPECT_GE(r.clusters[c - 1].weight, r.clusters[c].weight);
    }
  }
  // Every distinct mode belongs to a cluster, and each cluster's mode is one of them.
  for (const MeanShiftMode& m : r.modes) EXPECT_TRUE(m.cluster >= 0 && m.cluster < static_cast<int>(r.clusters.size()));
  for (const MeanShiftCluster& c : r.clusters)
    EXPECT_TRUE(std::any_of(r.modes.begin(), r.modes.end(), [&](const MeanShiftMode& m) { return m.position == c.mode && m.cluster == c.id; }));
}

TEST(MeanShift, ClusterAtAPointFollowsItsAscent) {
  // Two blobs 40 bins apart, h = 8: a click on a blob's bin gives its cluster; a click in an empty
  // bin 5 bins from a blob (within h of it, beyond h of the other) ascends to that blob's mode; a
  // click farther than h from every voxel finds no weight in its flat window: -1.
  WeightedGrid2D g = emptyGrid(80, 40);
  addBlob(g, 20, 20, 1.0, 1e4);
  addBlob(g, 60, 20, 1.0, 2e4);
  for (MeanShiftKernel k : {MeanShiftKernel::Epanechnikov, MeanShiftKernel::Normal}) {
    const MeanShiftOptions o = optionsFor(k, 8.0);
    const MeanShiftResult r = meanShift(g, o);
    ASSERT_EQ(r.clusters.size(), 2u);
    const int left = r.clusterOfBin(20, 20), right = r.clusterOfBin(60, 20);
    EXPECT_EQ(clusterAt(g, o, r, {20.7, 20.2}), left) << toString(k);
    EXPECT_EQ(clusterAt(g, o, r, {60.5, 20.5}), right) << toString(k);
    ASSERT_EQ(at(g, 25, 24), 0.0);
    EXPECT_EQ(clusterAt(g, o, r, {25.5, 24.5}), left) << toString(k);
    EXPECT_EQ(clusterAt(g, o, r, {54.2, 17.0}), right) << toString(k);
    if (k == MeanShiftKernel::Epanechnikov) {
      EXPECT_EQ(clusterAt(g, o, r, {40.5, 5.5}), -1);
    }
  }
  EXPECT_THROW(clusterAt(g, MeanShiftOptions{}, meanShift(g, MeanShiftOptions{}), {std::nan(""), 1.0}), InputError);
}

TEST(MeanShift, BandwidthAsFractionOrBinsIsTheSame) {
  const WeightedGrid2D g = test::makeLhLikeHistogram({128, 4e6});
  MeanShiftOptions fraction;
  fraction.bandwidth = 0.25;
  MeanShiftOptions bins = fraction;
  bins.bandwidth = 32;
  bins.lengthUnit = LengthUnit::Bins;
  EXPECT_EQ(bandwidthInBins(fraction, g), 32.0);
  expectSameResult(meanShift(g, fraction), meanShift(g, bins));
}

TEST(MeanShift, EmptyGridHasNoClusters) {
  const MeanShiftResult r = meanShift(emptyGrid(16, 8), MeanShiftOptions{});
  EXPECT_TRUE(r.clusters.empty());
  EXPECT_EQ(r.binCluster, std::vector<int32_t>(128, -1));
}

TEST(MeanShift, RejectsBadInput) {
  WeightedGrid2D g = emptyGrid(8, 8);
  EXPECT_NO_THROW(meanShift(g, MeanShiftOptions{}));
  WeightedGrid2D wrongSize = g;
  wrongSize.weights.pop_back();
  EXPECT_THROW(meanShift(wrongSize, MeanShiftOptions{}), InputError);
  WeightedGrid2D negative = g;
  negative.weights[5] = -1;
  EXPECT_THROW(meanShift(negative, MeanShiftOptions{}), InputError);
  WeightedGrid2D notFinite = g;
  notFinite.weights[5] = std::nan("");
  EXPECT_THROW(meanShift(notFinite, MeanShiftOptions{}), InputError);
  EXPECT_THROW(meanShift(emptyGrid(0, 8), MeanShiftOptions{}), InputError);
  MeanShiftOptions o;
  o.bandwidth = 0;
  EXPECT_THROW(meanShift(g, o), InputError);
  o = {};
  o.convergenceTolerance = 0;
  EXPECT_THROW(meanShift(g, o), InputError);
  o = {};
  o.maxIterations = 0;
  EXPECT_THROW(meanShift(g, o), InputError);
  o = {};
  o.minClusterSide = -1;
  EXPECT_THROW(meanShift(g, o), InputError);
  try {
    meanShift(wrongSize, MeanShiftOptions{});
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), "histogram: 63 weights, but 8x8 bins need 64");
  }
  EXPECT_EQ(parseMeanShiftKernel("gaussian"), MeanShiftKernel::Normal);
  EXPECT_EQ(parseMeanShiftKernel("flat"), MeanShiftKernel::Epanechnikov);
  EXPECT_EQ(parseMeanShiftKernel("box"), std::nullopt);
}

TEST(MeanShift, LhLikeHistogramHasTheIntendedStructure) {
  // The generator's own known answers: nothing below the diagonal (F_L <= F_H); the homogeneous
  // share of the voxels on the diagonal (stochastic rounding keeps expectations; the noise voxels,
  // under 0.5% of the total, dilute it slightly, hence 0.005); the total within 1% of the request
  // plus the noise voxels (4% of the bins above the diagonal, 2 voxels each on average).
  for (int size : {128, 256}) {
    const double total = size == 128 ? 4e6 : 1.6e7;
    const WeightedGrid2D g = test::makeLhLikeHistogram({size, total});
    double sum = 0, diagonal = 0;
    for (int y = 0; y < size; ++y)
      for (int x = 0; x < size; ++x) {
        const double w = g.weights[static_cast<std::size_t>(y) * size + x];
        EXPECT_EQ(w, std::floor(w));
        if (x > y) {
          ASSERT_EQ(w, 0.0) << x << " " << y;
        }
        sum += w;
        if (x == y) diagonal += w;
      }
    const double noise = 0.04 * size * (size - 1) / 2 * 2;
    EXPECT_NEAR(sum, total + noise, 0.01 * total);
    EXPECT_NEAR(diagonal / sum, test::lhLikeHomogeneousFraction(), 0.005);
  }
}

// Fast against plain on the LH-like histograms: modes within half a bin and the same cluster for at
// least 99.5% of the voxels (the brief's bar; the flat kernel's ascent is the plain one, so it
// agrees fully, and the normal kernel's lattice steps of 1/8 bin leave basin borders in place).
void checkAgainstReference(int size, double total, MeanShiftKernel k, double bw) {
  SCOPED_TRACE(std::to_string(size) + " " + std::string(toString(k)) + " " + std::to_string(bw));
  const WeightedGrid2D g = test::makeLhLikeHistogram({size, total});
  MeanShiftOptions o;
  o.minClusterSide = 0;  // the plain mean shift (the reference has no merging)
  o.kernel = k;
  o.bandwidth = bw;
  const MeanShiftResult fast = meanShift(g, o);
  const test::ReferenceMeanShift ref = test::referenceMeanShift(g, k, fast.bandwidthBins, 1e-5, 20000, o.modeMergeDistance);
  const Agreement a = compare(g, fast, ref);
  EXPECT_LT(a.worstModeDistance, 0.5);
  EXPECT_GE(a.sameWeight, 0.995);
  EXPECT_EQ(fast.clusters.size(), ref.modes.size());
}

TEST(MeanShift, FastMatchesReference128) {
  for (MeanShiftKernel k : {MeanShiftKernel::Epanechnikov, MeanShiftKernel::Normal})
    for (double bw : {0.1, 0.2, 0.3}) checkAgainstReference(128, 4e6, k, bw);
}

TEST(MeanShift, FastMatchesReference256) {
#if !defined(NDEBUG) || defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "the plain reference at 256^2 takes minutes unoptimized or sanitized; the release preset runs it";
#endif
  checkAgainstReference(256, 1.6e7, MeanShiftKernel::Epanechnikov, 0.2);
  checkAgainstReference(256, 1.6e7, MeanShiftKernel::Normal, 0.1);
}

// The brief's bar on the histograms lhvis really clusters: the downsampled (128^2) LH histograms of
// the nested-spheres phantom and of the real scans, 20% bandwidth for the flat kernel, 5% for the
// normal one.
void checkHistogramAgainstReference(const Volume& v, const std::string& what) {
  const AnalysisResult r = analyzeVolume(v, AnalysisOptions{}, nullptr);
  const WeightedGrid2D g = toGrid(downsampleHistogram(r.histogram, std::min(ClassificationOptions{}.histogramSize, r.histogram.bins)));
  for (MeanShiftKernel k : {MeanShiftKernel::Epanechnikov, MeanShiftKernel::Normal}) {
    SCOPED_TRACE(what + " " + std::string(toString(k)));
    MeanShiftOptions o;
    o.minClusterSide = 0;  // the plain mean shift (the reference has no merging)
    o.kernel = k;
    // The normal kernel's window is wider (no cut-off): at 20% it finds one cluster everywhere.
    if (k == MeanShiftKernel::Normal) o.bandwidth = 0.05;
    const MeanShiftResult fast = meanShift(g, o);
    const test::ReferenceMeanShift ref = test::referenceMeanShift(g, k, fast.bandwidthBins, 1e-5, 20000, o.modeMergeDistance);
    const Agreement a = compare(g, fast, ref);
    // The fixed points themselves: every distinct endpoint of the reference's ascents lies within
    // half a bin of one the fast method reached, and back. (A cluster's mode is one member of its
    // group of fixed points closer than the merge distance: the reference takes the first in bin
    // order, the fast method the heaviest, so representatives may differ by up to that distance.)
    double worstFixed = 0;
    std::vector<BinPoint> refEnds;
    for (const BinPoint& e : ref.endpoint)
      if (std::isfinite(e.x)) refEnds.push_back(e);
    for (const BinPoint& e : refEnds) {
      double d = 1e300;
      for (const MeanShiftMode& m : fast.modes) d = std::min(d, distance(e, m.position));
      worstFixed = std::max(worstFixed, d);
    }
    for (const MeanShiftMode& m : fast.modes) {
      double d = 1e300;
      for (const BinPoint& e : refEnds) d = std::min(d, distance(e, m.position));
      worstFixed = std::max(worstFixed, d);
    }
    std::printf("  %s, %s: %zu clusters, fixed points within %.3f bins, cluster modes within %.3f, same cluster for %.5f of the voxels\n",
                what.c_str(), std::string(toString(k)).c_str(), fast.clusters.size(), worstFixed, a.worstModeDistance, a.sameWeight);
    EXPECT_LT(worstFixed, 0.5);
    EXPECT_LT(a.worstModeDistance, o.modeMergeDistance);
    EXPECT_GE(a.sameWeight, 0.995);
    EXPECT_EQ(fast.clusters.size(), ref.modes.size());
  }
}

TEST(MeanShift, FastMatchesReferenceOnThePhantom) {
  PhantomOptions p;
  p.dims = {64, 64, 64};
  checkHistogramAgainstReference(makePhantom(p), "nested phantom");
}

TEST(MeanShift, FastMatchesReferenceOnTheRealScans) {
  LHVIS_REQUIRE_DATA();
  checkHistogramAgainstReference(readVolume(test::dataPath("tooth/tooth.nrrd")), "tooth");
#if defined(NDEBUG) && !defined(__SANITIZE_ADDRESS__)  // the plain reference is slow unoptimized or sanitized
  checkHistogramAgainstReference(readVolume(test::dataPath("engine/engine_256x256x128_uint8.nhdr")), "engine");
  checkHistogramAgainstReference(readVolume(test::dataPath("bonsai/bonsai_256x256x256_uint8.nhdr")), "bonsai");
#endif
}

// The same on grids that take the other ways of summing a flat window (mean_shift_windows.cpp):
// weights that are not integers (rows, sums in one fixed order), a radius below the caps' least
// (rows, exact sums), one beyond the chord table (a sqrt per row), and a grid that is not square
// (caps clipped differently along x and y). The bar is the same as above.
void checkGridAgainstReference(const WeightedGrid2D& g, double bw, const std::string& what) {
  SCOPED_TRACE(what + ", bandwidth " + std::to_string(bw));
  MeanShiftOptions o;
  o.minClusterSide = 0;  // the plain mean shift (the reference has no merging)
  o.bandwidth = bw;
  const MeanShiftResult fast = meanShift(g, o);
  const test::ReferenceMeanShift ref =
      test::referenceMeanShift(g, MeanShiftKernel::Epanechnikov, fast.bandwidthBins, 1e-5, 20000, o.modeMergeDistance);
  const Agreement a = compare(g, fast, ref);
  EXPECT_LT(a.worstModeDistance, 0.5);
  EXPECT_GE(a.sameWeight, 0.995);
  EXPECT_EQ(fast.clusters.size(), ref.modes.size());
}

TEST(MeanShift, FastMatchesReferenceForEveryWayOfSummingAWindow) {
  const WeightedGrid2D lh = test::makeLhLikeHistogram({128, 4e6});
  WeightedGrid2D fractional = lh;
  for (double& w : fractional.weights)
    if (w > 0) w = w * 0.37 + 0.01;
  checkGridAgainstReference(fractional, 0.2, "weights that are not integers");
  checkGridAgainstReference(lh, 0.05, "radius 6.4 bins");
  checkGridAgainstReference(lh, 0.8, "radius 102 bins");
  WeightedGrid2D narrow = emptyGrid(96, 128);
  for (int y = 0; y < 128; ++y)
    for (int x = 0; x < 96; ++x) at(narrow, x, y) = lh.weights[static_cast<std::size_t>(y) * 128 + x + 16];
  checkGridAgainstReference(narrow, 0.2, "96 x 128 bins");
}

TEST(MeanShift, MemoChangesNoResultUnderAnIterationCap) {
  // An ascent cut off by the cap ends where its last allowed step takes it, so the memo may take a
  // recorded end only where the plain loop would reach it within the cap.
  const WeightedGrid2D g = test::makeLhLikeHistogram({128, 4e6});
  for (MeanShiftKernel k : {MeanShiftKernel::Epanechnikov, MeanShiftKernel::Normal})
    for (int cap : {1, 2, 3, 5}) {
      MeanShiftOptions o;
      o.kernel = k;
      o.maxIterations = cap;
      const MeanShiftResult with = meanShift(g, o);
      o.pathMemo = false;
      const MeanShiftResult without = meanShift(g, o);
      SCOPED_TRACE(std::string(toString(k)) + ", cap " + std::to_string(cap));
      expectSameResult(with, without);
    }
}

TEST(MeanShift, WorkCountsDoNotDependOnTheThreadCount) {
  // The memo's chunks are fixed by the grid, not by the threads, so the stats are the same too.
  const WeightedGrid2D g = test::makeLhLikeHistogram({128, 4e6});
  for (MeanShiftKernel k : {MeanShiftKernel::Epanechnikov, MeanShiftKernel::Normal}) {
    MeanShiftOptions o;
    o.kernel = k;
    const auto [one, two] = test::onOneThreadAndMany([&] { return meanShift(g, o); }, 2);
    SCOPED_TRACE(toString(k));
    EXPECT_EQ(one.stats.windowSums, two.stats.windowSums);
    EXPECT_EQ(one.stats.terminals, two.stats.terminals);
    EXPECT_EQ(one.stats.refineSteps, two.stats.refineSteps);
  }
}

TEST(MeanShift, ClusterAtFarFromTheGridFindsNoWeight) {
  // A flat window farther than h from every bin holds nothing, however far off the grid it lies
  // (its rows and columns are then outside every table: none may be read).
  WeightedGrid2D g = emptyGrid(80, 40);
  addBlob(g, 20, 20, 1.0, 1e4);
  const MeanShiftOptions o = optionsFor(MeanShiftKernel::Epanechnikov, 8.0);
  const MeanShiftResult r = meanShift(g, o);
  for (const BinPoint q : {BinPoint{1e6, 20.5}, BinPoint{-1e6, 20.5}, BinPoint{20.5, 1e9}, BinPoint{20.5, -1e9},
                           BinPoint{1e300, -1e300}, BinPoint{90.5, 20.5}, BinPoint{-9.5, 20.5}})
    EXPECT_EQ(clusterAt(g, o, r, q), -1) << q.x << " " << q.y;
  EXPECT_EQ(clusterAt(g, o, r, {26.5, 20.5}), r.clusterOfBin(20, 20));
}

}  // namespace
}  // namespace lhvis
