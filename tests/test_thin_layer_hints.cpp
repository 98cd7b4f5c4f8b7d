// The thin-layer hints (analysis/thin_layer_hints.hpp): edge widths against the phantoms' known
// blur, the rule on a hand-made classification, and the real scans (headsq's skin; none on engine
// and tooth, whose boundaries past a material are real).
#include <cmath>
#include <algorithm>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "analysis/thin_layer_hints.hpp"
#include "core/phantom.hpp"
#include "io/volume_io.hpp"
#include "session/analysis_folder.hpp"
#include "session/session.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

nlohmann::json readReport(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream text;
  text << in.rdbuf();
  return nlohmann::json::parse(text.str());
}

// The widths of the nested spheres' boundaries (those of more than 100 voxels in the histogram);
// materials get none.
std::vector<double> nestedWidths(Session& s) {
  const Classification& c = s.labelVoxels();
  const std::vector<double> w = boundaryEdgeWidths(c, s.volume(), s.analyze().gradient, s.analyze().lh);
  std::vector<double> boundaries;
  for (const ClusterInfo& ci : c.clusters) {
    const double width = w[static_cast<std::size_t>(ci.id)];
    if (!ci.boundary) {
      EXPECT_EQ(width, 0.0) << ci.name;
    } else if (ci.histogramWeight > 100) {
      boundaries.push_back(width);
    }
  }
  return boundaries;
}

// A step blurred by a PSF of sigma s, seen through a Gaussian derivative of sigma k, is a step of
// sigma sqrt(s^2 + k^2) to the slope: 1.414 voxels for the phantom's 1 and the kernel's 1 (measured
// 1.412 and 1.415), 2.236 for a PSF of 2 (2.27 and 2.30: the spheres' curvature, the paths' ends a
// little short of the plateaus). The boundaries of a few stray voxels (8 of them, 19|199, at a
// PSF of 2) are left out.
TEST(ThinLayerHints, EdgeWidthsFollowThePointSpread) {
  for (double blur : {1.0, 2.0}) {
    PhantomOptions p;
    p.dims = {56, 56, 56};
    p.blurSigma = blur;
    AnalysisOptions ao;
    ao.kernelFromSpread = false;  // the kernel stays sigma 1
    Session s(makePhantom(p));
    s.setAnalysisOptions(ao);
    const std::vector<double> w = nestedWidths(s);
    ASSERT_EQ(w.size(), 2u) << blur;
    const double expected = std::sqrt(blur * blur + 1.0);
    for (double x : w) EXPECT_NEAR(x, expected, 0.05 * expected) << blur;
  }
}

// The rule on a classification made by hand: materials 20, 100, 200 and boundaries 20|100,
// 100|200, 20|200 (the range 180 wide: a margin of 18).
Classification threeMaterials() {
  Classification c;
  c.valueRange = 180;
  auto add = [&](bool boundary, double low, double high, double weight) {
    ClusterInfo ci;
    ci.id = static_cast<int>(c.clusters.size());
    ci.boundary = boundary;
    ci.modeLow = low, ci.modeHigh = high, ci.histogramWeight = weight;
    ci.name = boundary ? "boundary" : "material";
    c.clusters.push_back(ci);
  };
  add(false, 20, 20, 1000);
  add(false, 100, 100, 500);
  add(false, 200, 200, 300);
  add(true, 22, 98, 100);
  add(true, 102, 198, 80);
  add(true, 21, 199, 60);
  return c;
}

TEST(ThinLayerHints, AWideBoundaryPastAMaterialWithBothItsSides) {
  const Classification c = threeMaterials();
  std::vector<double> w{0, 0, 0, 1.4, 1.6, 2.3};  // 2.3 / 1.5 = 1.53
  std::vector<ThinLayerHint> h = thinLayerHints(c, w);
  ASSERT_EQ(h.size(), 1u);
  EXPECT_EQ(h[0].cluster, 5);
  EXPECT_EQ(h[0].lowSide, 3);
  EXPECT_EQ(h[0].highSide, 4);
  EXPECT_EQ(h[0].value, 100);
  EXPECT_EQ(h[0].low, 21);
  EXPECT_EQ(h[0].high, 199);
  EXPECT_DOUBLE_EQ(h[0].sidesWidth, 1.5);
  const std::string note = thinLayerHintNote(c, h[0]);
  EXPECT_NE(note.find("--thin-layer 100:21:199"), std::string::npos) << note;
  EXPECT_NE(note.find("1.5 times as wide"), std::string::npos) << note;
  EXPECT_EQ(toString(h[0].layer), "100:21:199");  // to a hundredth of the range (180)
  const std::string applied = appliedThinLayerNote(c, h[0]);
  EXPECT_NE(applied.find("parted as --thin-layer 100:21:199 parts it"), std::string::npos) << applied;
  // The candidates: the same boundary without its width (no labels needed).
  ASSERT_EQ(thinLayerCandidates(c).size(), 1u);
  EXPECT_EQ(thinLayerCandidates(c)[0].cluster, 5);
  // As wide as its sides (engine's air|cylinder, 1.23): a boundary of its own, no hint.
  w[5] = 1.8;
  EXPECT_TRUE(thinLayerHints(c, w).empty());
  // Far wider than two unresolved edges can read (the five materials' tiny ball at 48, 10.7): no
  // blurred step, no hint; just below the bound, one.
  w[5] = 4.5;
  EXPECT_TRUE(thinLayerHints(c, w).empty());
  w[5] = 4.49;
  EXPECT_EQ(thinLayerHints(c, w).size(), 1u);
  w[5] = 2.3;
  // A side not measured, or missing: no hint.
  w[4] = 0;
  EXPECT_TRUE(thinLayerHints(c, w).empty());
  w[4] = 1.6;
  Classification noSide = c;
  noSide.clusters[4].modeHigh = 150;  // 100|150: it does not reach A|C's high material
  EXPECT_TRUE(thinLayerHints(noSide, w).empty());
  EXPECT_TRUE(thinLayerCandidates(noSide).empty());
  // No material between (the middle one a boundary's halo nearer an end): no hint.
  Classification noMaterial = c;
  noMaterial.clusters[1].modeLow = noMaterial.clusters[1].modeHigh = 30;
  EXPECT_TRUE(thinLayerHints(noMaterial, w).empty());
  EXPECT_TRUE(thinLayerCandidates(noMaterial).empty());
}

// The widths are counted by level (so that the slabs take the same medians): the counted median
// of samples spread over three octaves is the exact one to within a percent; too few samples give
// none, and samples beyond the levels count in the end ones.
TEST(ThinLayerHints, TheCountedMedianIsTheExactOneToWithinAPercent) {
  std::vector<uint64_t> counts(kWidthLevels + 1, 0);
  std::vector<double> w;
  const double unit = 0.7;
  const LhSample step{0, 1};
  const double phi0 = 1 / std::sqrt(2 * std::numbers::pi);  // the slope at the middle, u = 1/2
  for (int i = 0; i < 1001; ++i) {
    const double x = unit * 0.5 * std::exp2(3.0 * i / 1000.0) * (1 + 0.1 * std::sin(i));
    w.push_back(x);
    ++counts[static_cast<std::size_t>(edgeWidthLevel(0.5, step, static_cast<float>(phi0 / x), unit))];
  }
  EXPECT_EQ(counts[0], 0u);
  std::nth_element(w.begin(), w.begin() + 500, w.end());
  EXPECT_NEAR(medianEdgeWidth(counts.data(), unit), w[500], 0.01 * w[500]);
  std::vector<uint64_t> few(kWidthLevels + 1, 0);
  few[40] = kMinWidthVoxels - 1;
  EXPECT_EQ(medianEdgeWidth(few.data(), unit), 0.0);
  EXPECT_EQ(edgeWidthLevel(0.5, step, 1e-9f, unit), kWidthLevels);
  EXPECT_EQ(edgeWidthLevel(0.5, step, 1e9f, unit), 1);
  EXPECT_EQ(edgeWidthLevel(0.9, step, 1.0f, unit), 0);  // past the rise's 0.8
  EXPECT_EQ(edgeWidthLevel(0.5, LhSample{1, 1}, 1.0f, unit), 0);  // no rise
}

// A value range of 1 (float data): the layer keeps two decimals, not whole numbers.
TEST(ThinLayerHints, TheLayersTextFollowsTheValueRange) {
  Classification c = threeMaterials();
  for (ClusterInfo& ci : c.clusters) ci.modeLow /= 180, ci.modeHigh /= 180;
  c.valueRange = 1;
  const std::vector<ThinLayerHint> h = thinLayerHints(c, {0, 0, 0, 1.4, 1.6, 2.3});
  ASSERT_EQ(h.size(), 1u);
  EXPECT_EQ(toString(h[0].layer), "0.56:0.12:1.11");
}

// The head phantom (a scalp 1.5 voxels thick on top, thicker below, and tissue in bulk inside the
// skull): its air|bone boundary is 1.8 times as wide as air|tissue and tissue|bone, and the
// session applies the hint: the tissue's layer as the analysis' thin layer, a note (report.json
// keeps it), two boundaries left. Applied once; off (thinLayerHints false) it stays a hint.
TEST(ThinLayerHints, TheHeadsScalpIsPartedByDefault) {
  PhantomOptions p;
  p.kind = PhantomKind::Head;
  Session s(makePhantom(p));
  auto boundaries = [&s] {
    int n = 0;
    for (const ClusterInfo& ci : s.cluster().clusters) n += ci.boundary;
    return n;
  };
  EXPECT_EQ(boundaries(), 3);
  const std::vector<std::string> notes = s.applyThinLayerHints();
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_NE(notes[0].find("--thin-layer 99:18:197 parts it"), std::string::npos) << notes[0];
  ASSERT_EQ(s.analysisOptions().lh.thinLayers.size(), 1u);
  EXPECT_EQ(toString(s.analysisOptions().lh.thinLayers[0]), "99:18:197");
  EXPECT_EQ(s.appliedThinLayerNotes(), notes);
  EXPECT_EQ(boundaries(), 2);
  EXPECT_TRUE(s.applyThinLayerHints().empty());  // the options have their layer now
  EXPECT_EQ(s.appliedThinLayerNotes(), notes);
  const test::TempDir tmp;
  s.writeAnalysisFolder(tmp.path(), AnalysisOutputs::classification());
  const nlohmann::json report = readReport(tmp.path() / "report.json");
  EXPECT_EQ(report["thin_layer_hints_applied"], nlohmann::json(notes));
  EXPECT_EQ(report["parameters"]["thin_layers"], nlohmann::json::array({"99:18:197"}));

  Session off(makePhantom(p));
  AnalysisOptions o;
  o.thinLayerHints = false;
  off.setAnalysisOptions(o);
  EXPECT_TRUE(off.applyThinLayerHints().empty());
  EXPECT_TRUE(off.analysisOptions().lh.thinLayers.empty());
  EXPECT_EQ(off.thinLayerHints().size(), 1u);
  // Other options forget the notes.
  o.thinLayerHints = true;
  o.despike = 0.3;
  s.setAnalysisOptions(o);
  EXPECT_TRUE(s.appliedThinLayerNotes().empty());
}

// The junction's air|bone boundary runs past the tissue's value and has both sides, but it is a
// real boundary, as sharp as they are: no hint. (Its planes lie halfway between voxel centres, so
// no voxel has a value near an edge's middle: the widths come from every voxel's own place on its
// step.)
TEST(ThinLayerHints, ARealJunctionGivesNone) {
  PhantomOptions p;
  p.kind = PhantomKind::Junction;
  p.dims = {48, 48, 48};
  Session s(makePhantom(p));
  const Classification& c = s.labelVoxels();
  int boundaries = 0;
  for (const ClusterInfo& ci : c.clusters) boundaries += ci.boundary;
  ASSERT_EQ(boundaries, 3);
  const std::vector<double> w = boundaryEdgeWidths(c, s.volume(), s.analyze().gradient, s.analyze().lh);
  double lo = 1e9, hi = 0;

  for (const ClusterInfo& ci : c.clusters)
    if (ci.boundary) lo = std::min(lo, w[static_cast<std::size_t>(ci.id)]), hi = std::max(hi, w[static_cast<std::size_t>(ci.id)]);
  EXPECT_GT(lo, 0.0);
  EXPECT_NEAR(lo, std::sqrt(2.0), 0.1);  // 1.37 to 1.38: the three edges alike
  EXPECT_LT(hi / lo, 1.1);
  EXPECT_TRUE(s.thinLayerHints().empty());
}

// headsq's skin (one voxel of 3.2 mm): air|bone 176|2164 is 1.77 times as wide as air|tissue and
// tissue|bone (6.4 mm against 3.4 and 3.8) and runs past the soft tissue's 1106: the hint is the
// viewer's suggestion, with its sides. Engine's air|cylinder (1.11 times its sides) and tooth's
// background|enamel (0.93) give none.
TEST(ThinLayerHints, HeadsqsSkinAndNoneOnEngineOrTooth) {
  LHVIS_REQUIRE_DATA();
  Session headsq = Session::open(test::dataPath("headsq/headsq_64x64x93_int16.nhdr"));
  const std::vector<ThinLayerHint> h = headsq.thinLayerHints();
  ASSERT_EQ(h.size(), 1u);
  EXPECT_NEAR(h[0].value, 1106, 30);
  EXPECT_NEAR(h[0].low, 176, 30);
  EXPECT_NEAR(h[0].high, 2164, 30);
  EXPECT_GT(h[0].width / h[0].sidesWidth, 1.6);
  for (const char* file : {"engine/engine_256x256x128_uint8.nhdr", "tooth/tooth.nrrd"}) {
    Session s = Session::open(test::dataPath(file));
    EXPECT_TRUE(s.thinLayerHints().empty()) << file;
  }
  // lhvis analyze prints it.
  const test::TempDir tmp;
  const test::RunResult r =
      test::runLhvis({"analyze", test::dataPath("headsq/headsq_64x64x93_int16.nhdr").string(), "-o", (tmp.path() / "a").string(),
                      "--no-cache"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_NE(r.err.find("parted as --thin-layer 1106:176:2164 parts it"), std::string::npos) << r.err;
  const nlohmann::json report = readReport(tmp.path() / "a" / "report.json");
  EXPECT_EQ(report["parameters"]["thin_layers"], nlohmann::json::array({"1106:176:2164"}));
  EXPECT_EQ(report["thin_layer_hints_applied"].size(), 1u);
  // Off, it is a note, as --method thesis leaves it.
  const test::RunResult off =
      test::runLhvis({"analyze", test::dataPath("headsq/headsq_64x64x93_int16.nhdr").string(), "-o", (tmp.path() / "b").string(),
                      "--no-cache", "--no-thin-layer-hints"});
  ASSERT_EQ(off.exitCode, 0) << off.err;
  EXPECT_NE(off.err.find("--thin-layer 1106:176:2164 would part it"), std::string::npos) << off.err;
  EXPECT_FALSE(readReport(tmp.path() / "b" / "report.json")["parameters"].contains("thin_layers"));
}

}  // namespace
}  // namespace lhvis
