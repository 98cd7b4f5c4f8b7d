// Transfer functions: evaluation, rasterization, table lookups, dilation and the automatic LH
// function against hand-computed values.
//
// Tolerances: 1e-6 where a value passes through a few float operations on numbers <= 1 (float
// epsilon is 6e-8; a lookup is at most ~10 operations); exact comparisons where no arithmetic is
// involved (nearest lookups, bin labels).
#include <cmath>
#include <set>

#include <gtest/gtest.h>

#include "core/error.hpp"
#include "tf/tf_lookup.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis {
namespace {

constexpr float kTol = 1e-6f;

void expectColor(const Color4& c, float r, float g, float b, float a, float tol = kTol) {
  EXPECT_NEAR(c.r, r, tol);
  EXPECT_NEAR(c.g, g, tol);
  EXPECT_NEAR(c.b, b, tol);
  EXPECT_NEAR(c.a, a, tol);
}

// black transparent at 0, red half-opaque at 100, white opaque at 200.
TransferFunction1D ramp1D() {
  TransferFunction1D tf;
  tf.points = {{0, {0, 0, 0, 0}}, {100, {1, 0, 0, 0.5f}}, {200, {1, 1, 1, 1}}};
  return tf;
}

TEST(Tf1D, EvaluatesLinearlyBetweenPointsAndHoldsTheEnds) {
  const TransferFunction1D tf = ramp1D();
  expectColor(evaluate(tf, 50), 0.5f, 0, 0, 0.25f);
  expectColor(evaluate(tf, 150), 1, 0.5f, 0.5f, 0.75f);
  expectColor(evaluate(tf, 100), 1, 0, 0, 0.5f);
  expectColor(evaluate(tf, -10), 0, 0, 0, 0);   // before the first point: its colour
  expectColor(evaluate(tf, 300), 1, 1, 1, 1);   // after the last
  expectColor(evaluate(TransferFunction1D{}, 5), 0, 0, 0, 0);  // no points: transparent
}

TEST(Tf1D, AJumpTakesTheRightHandPoint) {
  TransferFunction1D tf;
  tf.points = {{0, {0, 0, 0, 0}}, {10, {0, 0, 1, 0.2f}}, {10, {0, 1, 0, 0.8f}}, {20, {0, 1, 0, 0.8f}}};
  expectColor(evaluate(tf, 10), 0, 1, 0, 0.8f);
  expectColor(evaluate(tf, 5), 0, 0, 0.5f, 0.1f);  // halfway up the left segment
}

TEST(Tf1D, ValidationNamesTheProblem) {
  TransferFunction1D tf = ramp1D();
  std::swap(tf.points[0], tf.points[2]);
  try {
    validateTf1D(tf, "tf.json");
    FAIL() << "unsorted points accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("tf.json: point 1: values must not decrease"), std::string::npos) << e.what();
  }
  tf = ramp1D();
  tf.points[1].color.a = 1.5f;
  EXPECT_THROW(validateTf1D(tf, "tf.json"), InputError);
}

TEST(Tf1D, TableHoldsTexelCentresAndInterpolatesLikeATexture) {
  // Five texels over [0, 200]: centres at 20, 60, 100, 140, 180.
  const LookupTable t = rasterize1D(ramp1D(), {0, 200}, 5);
  ASSERT_EQ(t.width, 5);
  expectColor(t.at(0), 0.2f, 0, 0, 0.1f);
  expectColor(t.at(2), 1, 0, 0, 0.5f);
  const LutView1D v = t.view1D();
  expectColor(lookup1D(v, 20), 0.2f, 0, 0, 0.1f);        // on a centre: the texel
  expectColor(lookup1D(v, 40), 0.4f, 0, 0, 0.2f);        // between centres 20 and 60
  expectColor(lookup1D(v, 120), 1, 0.2f, 0.2f, 0.6f);    // between 100 and 140
  expectColor(lookup1D(v, 0), 0.2f, 0, 0, 0.1f);         // below the first centre: clamped to the edge texel
  expectColor(lookup1D(v, 1000), t.at(4).r, t.at(4).g, t.at(4).b, t.at(4).a);
  LutView1D nearest = v;
  nearest.filter = LutFilter::Nearest;
  EXPECT_EQ(lookup1D(nearest, 79.9f), t.at(1));  // cell [40, 80)
  EXPECT_EQ(lookup1D(nearest, 80.0f), t.at(2));
}

TEST(Tf1D, IndexRangeCoversEveryTexelALookupCanRead) {
  // The empty-brick test relies on this: any value in [lo, hi] reads only texels in the range.
  const int n = 37;
  const float lo = -3, hi = 250;
  for (float a : {-10.0f, 0.0f, 17.3f, 100.0f, 249.0f})
    for (float b : {a, a + 0.01f, a + 3.7f, a + 60.0f}) {
      const LutIndexRange r = lutIndexRange(a, b, lo, hi, n);
      for (int s = 0; s <= 200; ++s) {
        const float v = a + (b - a) * static_cast<float>(s) / 200.0f;
        const float c = lutCoordinate(v, lo, lutScale(lo, hi, n));
        const LutLinearTap t = lutLinearTap(c, n);
        EXPECT_GE(t.i0, r.first);
        EXPECT_LE(t.i1, r.last);
        const int near = lutNearestIndex(c, n);
        EXPECT_GE(near, r.first);
        EXPECT_LE(near, r.last);
      }
    }
}

TEST(Tf2D, PolygonContainsUsesTheEvenOddRule) {
  const std::vector<Point2> tri{{0, 0}, {10, 0}, {0, 10}};
  EXPECT_TRUE(polygonContains(tri, {1, 1}));
  EXPECT_TRUE(polygonContains(tri, {4.9, 4.9}));
  EXPECT_FALSE(polygonContains(tri, {5.1, 5.1}));
  EXPECT_FALSE(polygonContains(tri, {-1, 1}));
  // A bow tie: the crossing region counts once per lobe.
  const std::vector<Point2> bow{{0, 0}, {10, 10}, {10, 0}, {0, 10}};
  EXPECT_TRUE(polygonContains(bow, {1, 5}));
  EXPECT_FALSE(polygonContains(bow, {5, 1}));
}

TEST(Tf2D, WidgetsRasterizeAtTexelCentresAndCompositeOver) {
  TransferFunction2D tf;
  tf.widgets.push_back({"red", {{50, 10}, {150, 10}, {150, 30}, {50, 30}}, {1, 0, 0, 0.5f}});
  tf.widgets.push_back({"blue", {{100, 0}, {200, 0}, {200, 40}, {100, 40}}, {0, 0, 1, 0.5f}});
  // 20 x 4 texels of 10 x 10 units: centres at x = 5, 15, ..., 195 and y = 5, 15, 25, 35.
  const LookupTable t = rasterize2D(tf, {0, 200}, 40, 20, 4);
  expectColor(t.at(5, 1), 1, 0, 0, 0.5f);  // (55, 15): red only
  expectColor(t.at(4, 1), 0, 0, 0, 0);     // (45, 15): outside
  expectColor(t.at(5, 0), 0, 0, 0, 0);     // (55, 5): below the red widget
  expectColor(t.at(5, 3), 0, 0, 0, 0);     // (55, 35): above
  expectColor(t.at(12, 0), 0, 0, 1, 0.5f); // (125, 5): blue only
  // (105, 15): blue over red: alpha = .5 + .5 * .5; colour = (blue * .5 + red * .25) / .75.
  expectColor(t.at(10, 1), 1.0f / 3, 0, 2.0f / 3, 0.75f);
  const LutView2D v = t.view2D();
  expectColor(lookup2D(v, 55, 15), 1, 0, 0, 0.5f);
  // Halfway between texel (5, 1) (red) and (5, 0) (clear): bilinear.
  expectColor(lookup2D(v, 55, 10), 0.5f, 0, 0, 0.25f);
}

TEST(Tf2D, ValidationRejectsDegeneratePolygons) {
  TransferFunction2D tf;
  tf.widgets.push_back({"line", {{0, 0}, {1, 1}}, {1, 1, 1, 1}});
  EXPECT_THROW(validateTf2D(tf, "tf"), InputError);
}

// A 7 x 7 grid over [0, 7] x [0, 7]: bin (i, j) covers [i, i + 1) x [j, j + 1).
LhTransferFunction lhGrid7() {
  LhTransferFunction tf;
  tf.grid = {7, 7, {0, 7}, {0, 7}};
  tf.binCluster.assign(49, -1);
  tf.clusters = {{0, "a", {1, 0, 0, 0.6f}, true, std::nullopt, std::nullopt},
                 {1, "b", {0, 1, 0, 0.4f}, true, std::nullopt, std::nullopt},
                 {2, "hidden", {0, 0, 1, 0.9f}, false, std::nullopt, std::nullopt}};
  return tf;
}
int& bin(LhTransferFunction& tf, int i, int j) { return tf.binCluster[static_cast<std::size_t>(i + 7 * j)]; }

int labelled(const std::vector<int32_t>& map) {
  int n = 0;
  for (int32_t c : map) n += c >= 0;
  return n;
}

TEST(TfLh, DilatingOneBinByThreeByThreeGivesNineBins) {
  LhTransferFunction tf = lhGrid7();
  bin(tf, 3, 3) = 0;
  tf.dilation = 3;
  EXPECT_EQ(labelled(dilateClusterMap(tf)), 9);
  tf.dilation = 5;
  EXPECT_EQ(labelled(dilateClusterMap(tf)), 25);
  tf.dilation = 1;
  EXPECT_EQ(labelled(dilateClusterMap(tf)), 1);
  // At a corner the element is clipped by the grid: 2 x 2 bins.
  LhTransferFunction corner = lhGrid7();
  bin(corner, 0, 0) = 0;
  corner.dilation = 3;
  EXPECT_EQ(labelled(dilateClusterMap(corner)), 4);
}

TEST(TfLh, DilationGivesAnEmptyBinTheNearestClusterAndKeepsLabels) {
  LhTransferFunction tf = lhGrid7();
  bin(tf, 1, 3) = 0;
  bin(tf, 4, 3) = 1;
  bin(tf, 5, 3) = 0;  // a labelled bin next to cluster 1 stays cluster 0
  tf.dilation = 5;
  const auto m = dilateClusterMap(tf);
  auto at = [&](int i, int j) { return m[static_cast<std::size_t>(i + 7 * j)]; };
  EXPECT_EQ(at(2, 3), 0);  // Chebyshev 1 from a (1, 3), 2 from b (4, 3)
  EXPECT_EQ(at(3, 3), 1);  // 2 from a, 1 from b
  EXPECT_EQ(at(5, 3), 0);  // labelled: kept
  EXPECT_EQ(at(6, 3), 0);  // next to (5, 3): cluster 0 at distance 1 beats cluster 1 at distance 2
  // A tie in both distances goes to the lower id: (3, 3) lies one bin from each.
  LhTransferFunction tie = lhGrid7();
  bin(tie, 2, 3) = 1;
  bin(tie, 4, 3) = 0;
  tie.dilation = 3;
  EXPECT_EQ(dilateClusterMap(tie)[static_cast<std::size_t>(3 + 7 * 3)], 0);
}

TEST(TfLh, TableColoursVisibleClustersAndEditsReplaceThem) {
  LhTransferFunction tf = lhGrid7();
  bin(tf, 1, 2) = 0;
  bin(tf, 0, 0) = 0;
  bin(tf, 5, 5) = 2;  // invisible
  tf.dilation = 1;
  // Bin centres (3.5, 0.5) ... (4.5, 1.5): bins x 3, 4 and y 0, 1.
  tf.edits.push_back({LhEditShape::Rectangle, {{3.2, 0.1}, {4.9, 1.9}}, {1, 1, 0, 0.3f}});
  // Centres with x + y < 3.2: bins (0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (0, 2); opacity 0 hides them.
  tf.edits.push_back({LhEditShape::Polygon, {{0, 0}, {3.2, 0}, {0, 3.2}}, {0, 0, 0, 0}});
  const LookupTable t = rasterizeLh(tf);
  EXPECT_EQ(t.filter, LutFilter::Nearest);
  EXPECT_EQ(t.at(1, 2), (Color4{1, 0, 0, 0.6f}));  // centre (1.5, 2.5) is outside the triangle x + y < 3
  EXPECT_EQ(t.at(5, 5), Color4{});                  // invisible cluster: transparent
  EXPECT_EQ(t.at(3, 0), (Color4{1, 1, 0, 0.3f}));
  EXPECT_EQ(t.at(4, 1), (Color4{1, 1, 0, 0.3f}));
  EXPECT_EQ(t.at(5, 1), Color4{});
  EXPECT_EQ(t.at(0, 0), Color4{});                  // cluster 0 there, hidden by the polygon edit
  const LutView2D v = t.view2D();
  EXPECT_EQ(lookup2D(v, 1.5f, 2.5f), (Color4{1, 0, 0, 0.6f}));
  EXPECT_EQ(lookup2D(v, 1.99f, 2.01f), (Color4{1, 0, 0, 0.6f}));  // same bin, no blending with neighbours
  EXPECT_EQ(lookup2D(v, 2.01f, 2.5f), Color4{});
}

TEST(TfLh, ValidationCatchesMapAndStyleMismatches) {
  LhTransferFunction tf = lhGrid7();
  EXPECT_NO_THROW(validateTfLh(tf, "tf"));
  bin(tf, 0, 0) = 7;  // no style
  EXPECT_THROW(validateTfLh(tf, "tf"), InputError);
  tf = lhGrid7();
  tf.binCluster.pop_back();
  EXPECT_THROW(validateTfLh(tf, "tf"), InputError);
  tf = lhGrid7();
  tf.dilation = 4;
  EXPECT_THROW(validateTfLh(tf, "tf"), InputError);
  tf = lhGrid7();
  tf.grid.low = {5, 5};
  EXPECT_THROW(validateTfLh(tf, "tf"), InputError);
}

TEST(TfLh, AutomaticFunctionHidesTheDiagonalAndColoursBoundaries) {
  LhGrid g{16, 16, {0, 100}, {0, 100}};
  std::vector<int32_t> map(256, -1);
  map[0] = 0, map[1] = 1, map[2] = 2;
  const std::vector<LhClusterSummary> clusters = {{0, 20, 22, 5000, false, "material 21", {200, 200, 200}},
                                                  {1, 20, 80, 100, true, "boundary 20|80", {255, 0, 0}},
                                                  {2, 50, 90, 300, true, "boundary 50|90", {0, 0, 255}}};
  const LhTransferFunction tf = makeAutomaticLhTf(g, map, clusters);
  ASSERT_EQ(tf.clusters.size(), 3u);
  // The material (as the classification decided) is kept but invisible.
  EXPECT_FALSE(tf.clusters[0].visible);
  EXPECT_EQ(tf.clusters[0].name, "material 21");
  EXPECT_EQ(tf.clusters[1].name, "boundary 20|80");
  EXPECT_TRUE(tf.clusters[1].visible);
  EXPECT_TRUE(tf.clusters[2].visible);
  // Denser is more opaque: the boundary up to 90 gets the full opacity, the one up to 80 the least.
  EXPECT_FLOAT_EQ(tf.clusters[2].color.a, AutoLhOptions{}.boundaryOpacity);
  EXPECT_FLOAT_EQ(tf.clusters[1].color.a, AutoLhOptions{}.minBoundaryOpacity);
  EXPECT_EQ(tf.dilation, 3);
  EXPECT_EQ(tf.clusters[2].mode, (Point2{50, 90}));
  // Each cluster in the classification's colour.
  EXPECT_EQ(tf.clusters[1].color.r, 1.0f);
  EXPECT_EQ(tf.clusters[1].color.b, 0.0f);
  EXPECT_EQ(tf.clusters[2].color.b, 1.0f);
  // A map id without a summary is bad input.
  map[3] = 9;
  EXPECT_THROW(makeAutomaticLhTf(g, map, clusters), InputError);
}

}  // namespace
}  // namespace lhvis
