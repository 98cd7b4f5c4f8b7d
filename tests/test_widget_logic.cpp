// The pure parts of the viewer's editing widgets (app/widget_logic.hpp): mapping, hit testing, new
// points and polygons, the index rule of added and moved 1D points, and the file dialog's listing.
//
// Tolerances: 1e-4 pixels or data units where a value goes through one float mapping of numbers of
// a few hundred (float epsilon 6e-8 times 1000 is 6e-5); 1e-6 for colours (a few float
// operations on numbers <= 1); exact where no arithmetic is involved (indices, names).
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "app/widget_logic.hpp"
#include "support.hpp"

namespace lhvis::app {
namespace {
namespace fs = std::filesystem;

// Data [-1000, 3000] x [0, 1] on pixels (100, 50) - (500, 250).
PlotMapping plot() { return {-1000, 3000, 0, 1, 100, 50, 500, 250}; }

TransferFunction1D threePoints() {
  TransferFunction1D tf;
  tf.points = {{0, {0, 0, 0, 0}}, {1000, {1, 0, 0, 0.5f}}, {2000, {1, 1, 1, 1}}};
  return tf;
}

TEST(WidgetMapping, MapsDataToPixelsWithYUpAndBack) {
  const PlotMapping m = plot();
  EXPECT_NEAR(m.toPixelX(-1000), 100, 1e-4);
  EXPECT_NEAR(m.toPixelX(3000), 500, 1e-4);
  EXPECT_NEAR(m.toPixelX(1000), 300, 1e-4);
  EXPECT_NEAR(m.toPixelY(0), 250, 1e-4);  // data y0 at the bottom
  EXPECT_NEAR(m.toPixelY(1), 50, 1e-4);
  EXPECT_NEAR(m.toDataX(300), 1000, 1e-4);
  EXPECT_NEAR(m.toDataY(200), 0.25, 1e-6);
  const Point2 back = m.toData(m.toPixel({1234, 0.75}));
  EXPECT_NEAR(back.x, 1234, 1e-2);  // through float pixels of ~300: 3e-5 pixel * 10 units/pixel
  EXPECT_NEAR(back.y, 0.75, 1e-6);
}

TEST(WidgetMapping, AnEmptyDataIntervalMapsToTheMiddle) {
  const PlotMapping m{5, 5, 0, 1, 0, 0, 200, 100};
  EXPECT_FLOAT_EQ(m.toPixelX(5), 100);
  EXPECT_EQ(m.toDataX(37), 5);
}

TEST(WidgetMapping, NiceTicksAreRoundAndStrictlyInside) {
  EXPECT_EQ(niceTicks(-1024, 3071, 5), (std::vector<double>{-1000, 0, 1000, 2000, 3000}));
  EXPECT_EQ(niceTicks(0, 255, 5), (std::vector<double>{50, 100, 150, 200, 250}));
  const std::vector<double> fractions = niceTicks(0, 1, 4);  // k * 0.2: within an ulp of the decimals
  ASSERT_EQ(fractions.size(), 4u);
  for (std::size_t i = 0; i < fractions.size(); ++i) EXPECT_NEAR(fractions[i], 0.2 * (i + 1), 1e-15);
  EXPECT_EQ(niceTicks(0, 100, 4), (std::vector<double>{20, 40, 60, 80}));  // 0 and 100 are the ends
  EXPECT_TRUE(niceTicks(1, 1, 5).empty());
  EXPECT_TRUE(niceTicks(0, 1, 0).empty());
}

TEST(WidgetMapping, FormatsValuesShortly) {
  EXPECT_EQ(formatValue(-1000), "-1000");
  EXPECT_EQ(formatValue(0.25), "0.25");
  EXPECT_EQ(formatValue(-0.0), "0");
  EXPECT_EQ(formatValue(3071.4999), "3071.5");
}

TEST(WidgetHistogram, BarsAreLogScaledToTheLargestCount) {
  IntensityHistogram h;
  h.min = 0, h.max = 4;
  h.counts = {0, 9, 99, 999};  // log1p: 0, log 10, log 100, log 1000
  const std::vector<float> bars = histogramBars(h, {0, 4}, 4);
  ASSERT_EQ(bars.size(), 4u);
  EXPECT_FLOAT_EQ(bars[0], 0);
  EXPECT_NEAR(bars[1], 1.0 / 3, 1e-6);
  EXPECT_NEAR(bars[2], 2.0 / 3, 1e-6);
  EXPECT_FLOAT_EQ(bars[3], 1);
}

TEST(WidgetHistogram, AColumnOverManyBinsKeepsItsPeak) {
  IntensityHistogram h;
  h.min = 0, h.max = 8;
  h.counts = {1, 1, 1, 1000, 1, 1, 1, 1};
  const std::vector<float> bars = histogramBars(h, {0, 8}, 2);  // four bins per column
  EXPECT_FLOAT_EQ(bars[0], 1);
  EXPECT_NEAR(bars[1], std::log1p(1.0) / std::log1p(1000.0), 1e-6);
}

TEST(WidgetHistogram, FewerBinsThanColumnsRepeatEachBin) {
  IntensityHistogram h;
  h.min = 0, h.max = 2;
  h.counts = {10, 100};
  const std::vector<float> bars = histogramBars(h, {0, 2}, 4);
  EXPECT_FLOAT_EQ(bars[0], bars[1]);  // a column ending on the bin edge does not take the next bin
  EXPECT_FLOAT_EQ(bars[2], 1);
  EXPECT_FLOAT_EQ(bars[3], 1);
  EXPECT_LT(bars[0], 1);
}

TEST(WidgetHistogram, BinsOutsideTheRangeDoNotScaleIt) {
  IntensityHistogram h;
  h.min = 0, h.max = 4;
  h.counts = {100000, 9, 9, 99};
  const std::vector<float> bars = histogramBars(h, {1, 4}, 3);
  EXPECT_FLOAT_EQ(bars[2], 1);
  EXPECT_NEAR(bars[0], 0.5, 1e-6);
}

TEST(WidgetHistogram, EmptyInputsGiveFlatBars) {
  EXPECT_EQ(histogramBars({}, {0, 1}, 3), (std::vector<float>{0, 0, 0}));
  IntensityHistogram h;
  h.min = 0, h.max = 1;
  h.counts = {5};
  EXPECT_EQ(histogramBars(h, {1, 1}, 2), (std::vector<float>{0, 0}));
  EXPECT_TRUE(histogramBars(h, {0, 1}, 0).empty());
}

TEST(Widget1D, HitsTheSquareHandleNearestTheMouse) {
  const TransferFunction1D tf = threePoints();
  const PlotMapping m = plot();
  // Point 1 (1000, 0.5) is at pixel (300, 150); the handles have half side 5.
  EXPECT_EQ(hitPoint1D(tf, m, {300, 150}, 5), 1);
  EXPECT_EQ(hitPoint1D(tf, m, {304.5f, 145.5f}, 5), 1);  // a corner of the square
  EXPECT_EQ(hitPoint1D(tf, m, {306, 150}, 5), -1);
  EXPECT_EQ(hitPoint1D(tf, m, {200, 250}, 5), 0);
  EXPECT_EQ(hitPoint1D(TransferFunction1D{}, m, {300, 150}, 5), -1);
}

TEST(Widget1D, OverlappingHandlesGoToTheNearestThenTheLater) {
  TransferFunction1D tf;
  tf.points = {{1000, {1, 0, 0, 0.5f}}, {1010, {0, 1, 0, 0.5f}}};  // pixels 300 and 301
  EXPECT_EQ(hitPoint1D(tf, plot(), {300.2f, 150}, 5), 0);
  EXPECT_EQ(hitPoint1D(tf, plot(), {301, 150}, 5), 1);
  tf.points[1].value = 1000;  // on top of each other: the later one, drawn last
  EXPECT_EQ(hitPoint1D(tf, plot(), {300, 150}, 5), 1);
}

TEST(Widget1D, ClampsMovesToThePlot) {
  const ValueOpacity a = clampToPlot1D(-5000, 1.5, {-1000, 3000});
  EXPECT_EQ(a.value, -1000);
  EXPECT_EQ(a.opacity, 1.0f);
  const ValueOpacity b = clampToPlot1D(4000, -0.2, {-1000, 3000});
  EXPECT_EQ(b.value, 3000);
  EXPECT_EQ(b.opacity, 0.0f);
  const ValueOpacity c = clampToPlot1D(12.5, 0.25, {-1000, 3000});
  EXPECT_EQ(c.value, 12.5);
  EXPECT_EQ(c.opacity, 0.25f);
}

TEST(Widget1D, ANewPointTakesTheCurvesColourAndTheClickedOpacity) {
  const TransferFunction1D tf = threePoints();
  const Color4 mid = newPointColor(tf, 1500, 0.9f);
  EXPECT_NEAR(mid.r, 1, 1e-6);
  EXPECT_NEAR(mid.g, 0.5, 1e-6);
  EXPECT_NEAR(mid.b, 0.5, 1e-6);
  EXPECT_EQ(mid.a, 0.9f);
  const Color4 before = newPointColor(tf, -500, 0.1f);  // the first point's colour
  EXPECT_EQ(before, (Color4{0, 0, 0, 0.1f}));
  EXPECT_EQ(newPointColor(TransferFunction1D{}, 42, 0.3f), (Color4{1, 1, 1, 0.3f}));
}

TEST(Widget1D, ANewPointGoesAfterThePointsOfEqualValue) {
  TransferFunction1D tf = threePoints();
  EXPECT_EQ(insertionIndex1D(tf, -1), 0);
  EXPECT_EQ(insertionIndex1D(tf, 1000), 2);
  EXPECT_EQ(insertionIndex1D(tf, 5000), 3);
  EXPECT_EQ(applyAdd1D(tf, 1000, {0, 0, 1, 0.2f}), 2);
  ASSERT_EQ(tf.points.size(), 4u);
  EXPECT_EQ(tf.points[2].color, (Color4{0, 0, 1, 0.2f}));
  EXPECT_EQ(tf.points[1].color.r, 1);  // the old point at 1000 stays before it
}

TEST(Widget1D, AMovedPointIsFollowedPastItsNeighbours) {
  const TransferFunction1D tf = threePoints();
  EXPECT_EQ(indexAfterMove1D(tf, 0, 500), 0);   // between its neighbours: stays
  EXPECT_EQ(indexAfterMove1D(tf, 0, 1500), 1);  // past point 1
  EXPECT_EQ(indexAfterMove1D(tf, 0, 2500), 2);  // past both
  EXPECT_EQ(indexAfterMove1D(tf, 2, -10), 0);
  // Onto a neighbour's value: the stable sort keeps their old order.
  EXPECT_EQ(indexAfterMove1D(tf, 0, 1000), 0);
  EXPECT_EQ(indexAfterMove1D(tf, 2, 1000), 2);
}

TEST(Widget1D, ApplyingAMoveMatchesAStableSort) {
  TransferFunction1D tf = threePoints();
  EXPECT_EQ(applyMove1D(tf, 0, 1500, 0.7f), 1);
  ASSERT_EQ(tf.points.size(), 3u);
  EXPECT_EQ(tf.points[0].value, 1000);
  EXPECT_EQ(tf.points[1].value, 1500);
  EXPECT_EQ(tf.points[1].color, (Color4{0, 0, 0, 0.7f}));  // its colour moves with it
  EXPECT_EQ(tf.points[2].value, 2000);

  // The same against std::stable_sort for every point and a set of targets, jumps included.
  for (int i = 0; i < 3; ++i) {
    for (const double v : {-100.0, 0.0, 700.0, 1000.0, 1600.0, 2000.0, 2100.0}) {
      TransferFunction1D a = threePoints(), b = threePoints();
      const int k = applyMove1D(a, i, v, 0.3f);
      b.points[static_cast<std::size_t>(i)].value = v;
      b.points[static_cast<std::size_t>(i)].color.a = 0.3f;
      std::stable_sort(b.points.begin(), b.points.end(),
                       [](const TfPoint1D& p, const TfPoint1D& q) { return p.value < q.value; });
      EXPECT_EQ(a, b) << "point " << i << " to " << v;
      EXPECT_EQ(a.points[static_cast<std::size_t>(k)].value, v);
    }
  }
}

TransferFunction2D twoTriangles() {
  TransferFunction2D tf;
  tf.widgets.push_back({"a", {{0, 0.1}, {1000, 0.1}, {500, 0.6}}, {1, 0, 0, 0.5f}});
  tf.widgets.push_back({"b", {{500, 0.2}, {1500, 0.2}, {1000, 0.8}}, {0, 1, 0, 0.5f}});
  return tf;
}

TEST(Widget2D, HitsVerticesTopmostPolygonFirstOnTies) {
  const TransferFunction2D tf = twoTriangles();
  const PlotMapping m = plot();
  const Pixel a2 = m.toPixel({500, 0.6});
  EXPECT_EQ(hitVertex2D(tf, m, a2, 6), (VertexHit{0, 2}));
  const Pixel b0 = m.toPixel({500, 0.2});
  EXPECT_EQ(hitVertex2D(tf, m, {b0.x + 3, b0.y}, 6), (VertexHit{1, 0}));
  EXPECT_EQ(hitVertex2D(tf, m, {10, 10}, 6), (VertexHit{}));
  TransferFunction2D same = tf;
  same.widgets[1].vertices[0] = same.widgets[0].vertices[2];
  EXPECT_EQ(hitVertex2D(same, m, a2, 6), (VertexHit{1, 0}));
}

TEST(Widget2D, HitsTheTopmostPolygonContainingAPoint) {
  const TransferFunction2D tf = twoTriangles();
  EXPECT_EQ(hitPolygon2D(tf, {300, 0.15}), 0);
  EXPECT_EQ(hitPolygon2D(tf, {700, 0.3}), 1);  // inside both: b is drawn over a
  EXPECT_EQ(hitPolygon2D(tf, {1400, 0.7}), -1);
}

TEST(Widget2D, FillsPolygonsRowByRowByTheEvenOddRule) {
  // A square 0..10 with a notch from the top down to y = 6 between x = 4 and 6 (concave).
  const std::vector<Pixel> notched{{0, 0}, {4, 0}, {4, 6}, {6, 6}, {6, 0}, {10, 0}, {10, 10}, {0, 10}};
  EXPECT_EQ(evenOddSpans(notched, 3), (std::vector<Span>{{0, 4}, {6, 10}}));
  EXPECT_EQ(evenOddSpans(notched, 8), (std::vector<Span>{{0, 10}}));
  EXPECT_TRUE(evenOddSpans(notched, 11).empty());
  // A bow tie (crossing itself): two triangles meeting at (5, 5).
  const std::vector<Pixel> bowTie{{0, 0}, {10, 10}, {10, 0}, {0, 10}};
  EXPECT_EQ(evenOddSpans(bowTie, 2), (std::vector<Span>{{0, 2}, {8, 10}}));
  EXPECT_TRUE(evenOddSpans({{0, 0}, {1, 1}}, 0.5f).size() <= 1);  // degenerate input does not crash
}

TEST(Widget2D, ClampsVerticesAndTranslationsToTheDomain) {
  EXPECT_EQ(clampToDomain2D({-2000, 5}, {-1000, 3000}, 2), (Point2{-1000, 2}));
  EXPECT_EQ(clampToDomain2D({10, -1}, {-1000, 3000}, 2), (Point2{10, 0}));
  const std::vector<Point2> tri{{0, 0.5}, {1000, 0.5}, {500, 1.5}};
  EXPECT_EQ(clampTranslation2D(tri, {100, 0.2}, {-1000, 3000}, 2), (Point2{100, 0.2}));
  // Against the right and top edges it slides along them.
  EXPECT_EQ(clampTranslation2D(tri, {5000, 1}, {-1000, 3000}, 2), (Point2{2000, 0.5}));
  EXPECT_EQ(clampTranslation2D(tri, {-5000, -1}, {-1000, 3000}, 2), (Point2{-1000, -0.5}));
}

TEST(Widget2D, TheNewTriangleSitsInTheMiddleOfTheDomain) {
  const std::vector<Point2> t = defaultTriangle({-1000, 3000}, 200);
  ASSERT_EQ(t.size(), 3u);
  EXPECT_EQ(t[0], (Point2{600, 80}));
  EXPECT_EQ(t[1], (Point2{1400, 80}));
  EXPECT_EQ(t[2], (Point2{1000, 120}));
  EXPECT_TRUE(polygonContains(t, {1000, 100}));
}

TEST(Widget2D, NewPolygonsCycleThroughDistinctColours) {
  EXPECT_NE(defaultPolygonColor(0), defaultPolygonColor(1));
  EXPECT_EQ(defaultPolygonColor(0), defaultPolygonColor(6));
  EXPECT_EQ(defaultPolygonColor(-1), defaultPolygonColor(5));
  EXPECT_FLOAT_EQ(defaultPolygonColor(3).a, 0.4f);
}

TEST(WidgetLh, OffersOddDilationsAndKeepsALargerCurrentOne) {
  EXPECT_EQ(dilationChoices(3), (std::vector<int>{1, 3, 5, 7, 9}));
  EXPECT_EQ(dilationChoices(11), (std::vector<int>{1, 3, 5, 7, 9, 11}));
  EXPECT_EQ(dilationChoices(4), (std::vector<int>{1, 3, 5, 7, 9}));  // invalid: not offered
  EXPECT_EQ(dilationChoices(-1), (std::vector<int>{1, 3, 5, 7, 9}));
}

TEST(WidgetLh, MergesIntoEveryOtherCluster) {
  LhTransferFunction tf;
  for (const int id : {2, 5, 7}) tf.clusters.push_back(ClusterStyle{id, "c", {}, true, {}, {}});
  EXPECT_EQ(mergeTargets(tf, 5), (std::vector<int>{0, 2}));
  EXPECT_EQ(mergeTargets(tf, 9), (std::vector<int>{0, 1, 2}));
}

TEST(WidgetLh, FormatsCountsWithSeparators) {
  EXPECT_EQ(formatCount(0), "0");
  EXPECT_EQ(formatCount(999), "999");
  EXPECT_EQ(formatCount(1000), "1,000");
  EXPECT_EQ(formatCount(1234567.4), "1,234,567");
  EXPECT_EQ(formatCount(-12345), "-12,345");
}

TEST(FileDialogLogic, MatchesExtensionsCaseInsensitively) {
  const std::vector<std::string> ext{".nrrd", ".nii.gz", "dcm"};
  EXPECT_TRUE(matchesExtension("head.NRRD", ext));
  EXPECT_TRUE(matchesExtension("/data/brain.nii.gz", ext));
  EXPECT_TRUE(matchesExtension("IM0001.DCM", ext));  // an extension given without its dot
  EXPECT_FALSE(matchesExtension("brain.gz", ext));
  EXPECT_FALSE(matchesExtension("notes.txt", ext));
  EXPECT_FALSE(matchesExtension(".nrrd", ext));  // the extension alone is no name
  EXPECT_TRUE(matchesExtension("anything", {}));
}

TEST(FileDialogLogic, ListsFoldersFirstThenMatchingFilesByName) {
  test::TempDir dir;
  fs::create_directory(dir / "series_B");
  fs::create_directory(dir / "ct_a");
  fs::create_directory(dir / ".hidden_dir");
  std::ofstream(dir / "b.nrrd") << "12345";
  std::ofstream(dir / "A.NHDR") << "x";
  std::ofstream(dir / "readme.txt") << "x";
  std::ofstream(dir / ".hidden.nrrd") << "x";

  const DirListing l = listDirectory(dir.path(), {".nrrd", ".nhdr"});
  EXPECT_TRUE(l.error.empty()) << l.error;
  ASSERT_EQ(l.entries.size(), 4u);
  EXPECT_EQ(l.entries[0].name, "ct_a");
  EXPECT_TRUE(l.entries[0].folder);
  EXPECT_EQ(l.entries[1].name, "series_B");
  EXPECT_EQ(l.entries[2].name, "A.NHDR");
  EXPECT_FALSE(l.entries[2].folder);
  EXPECT_EQ(l.entries[3].name, "b.nrrd");
  EXPECT_EQ(l.entries[3].size, 5u);

  const DirListing all = listDirectory(dir.path(), {}, true);
  EXPECT_EQ(all.entries.size(), 7u);
}

TEST(FileDialogLogic, ADanglingLinkIsLeftOutAndAMissingFolderIsAnError) {
  test::TempDir dir;
  std::error_code ec;
  fs::create_symlink(dir / "nowhere", dir / "dangling.nrrd", ec);
  if (!ec) {
    EXPECT_TRUE(listDirectory(dir.path(), {}).entries.empty());
  }
  const DirListing missing = listDirectory(dir / "absent", {});
  EXPECT_TRUE(missing.entries.empty());
  EXPECT_NE(missing.error.find("absent"), std::string::npos) << missing.error;
  const DirListing notAFolder = listDirectory(dir / "dangling.nrrd", {});
  EXPECT_FALSE(notAFolder.error.empty());
}

TEST(FileDialogLogic, ResolvesTypedNamesAgainstTheFolder) {
  EXPECT_EQ(resolveName("/data/ct", "head.nrrd"), fs::path("/data/ct/head.nrrd"));
  EXPECT_EQ(resolveName("/data/ct", "../mr/brain.nii"), fs::path("/data/mr/brain.nii"));
  EXPECT_EQ(resolveName("/data/ct", "/tmp/x.json"), fs::path("/tmp/x.json"));
  EXPECT_EQ(resolveName("/data/ct", "series/"), fs::path("/data/ct/series"));
  EXPECT_EQ(resolveName("/data/ct", ""), fs::path("/data/ct"));
}

TEST(FileDialogLogic, GoesUpOneFolderAndStopsAtTheRoot) {
  EXPECT_EQ(parentFolder("/data/ct"), fs::path("/data"));
  EXPECT_EQ(parentFolder("/data/ct/"), fs::path("/data"));
  EXPECT_EQ(parentFolder("/data/ct/../mr"), fs::path("/data"));
  EXPECT_EQ(parentFolder("/"), fs::path("/"));
  EXPECT_TRUE(parentFolder("relative/folder").is_absolute());
}

TEST(FileDialogLogic, NormalizesFoldersToAbsolutePathsWithoutTrailingSeparators) {
  EXPECT_EQ(normalizedFolder("/data/./ct/"), fs::path("/data/ct"));
  EXPECT_EQ(normalizedFolder("/"), fs::path("/"));
  EXPECT_EQ(normalizedFolder("x/.."), normalizedFolder(fs::current_path()));
}

TEST(FileDialogLogic, ASavedNameGetsTheFirstExtensionWhenItHasNone) {
  const std::vector<std::string> ext{".json", ".xml"};
  EXPECT_EQ(withDefaultExtension("head", ext), "head.json");
  EXPECT_EQ(withDefaultExtension("head.XML", ext), "head.XML");
  EXPECT_EQ(withDefaultExtension("head", {}), "head");
  EXPECT_EQ(withDefaultExtension("", ext), "");
  EXPECT_EQ(withDefaultExtension("a", {"png"}), "a.png");
}

TEST(FileDialogLogic, FormatsSizes) {
  EXPECT_EQ(formatSize(0), "0 B");
  EXPECT_EQ(formatSize(999), "999 B");
  EXPECT_EQ(formatSize(12345), "12.3 kB");
  EXPECT_EQ(formatSize(999999), "1.0 MB");
  EXPECT_EQ(formatSize(8388608), "8.4 MB");
  EXPECT_EQ(formatSize(3000000000ull), "3.0 GB");
}

}  // namespace
}  // namespace lhvis::app
