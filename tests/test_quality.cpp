// The classification quality suite's small cases (bench/quality/quality_suite.hpp; the whole suite
// is bench/quality/lhvis_quality): known answers for the truth labels, and the scores of the
// thesis' method and of lhvis' options against fixed thresholds. The cases are 40 voxels a side
// (about 0.1 s of analysis each); the thresholds were read off the suite at that size and sit a
// margin below the measured values, far above what a failing method gets (see each test).
#include <gtest/gtest.h>

#include "analysis/edge_width.hpp"

#include <cmath>
#include <numbers>
#include <utility>

#include "analysis/pipeline.hpp"
#include "core/error.hpp"
#include "core/parallel.hpp"
#include "quality_suite.hpp"
#include "session/session.hpp"
#include "support.hpp"

using namespace lhvis;
using namespace lhvis::quality;

namespace {

constexpr int kSide = 40;

CaseResult run(const std::string& name, const Method& m) {
  const QualityCase qc = suiteCase(name, kSide);
  const Truth truth = computeTruth(qc.phantom);
  Session s(makeCaseVolume(qc));
  return evaluate(s, qc, truth, m);
}

// Two methods on one case at this size, on one session (the analyses they share computed once).
std::pair<CaseResult, CaseResult> runBoth(const std::string& name, int side, const Method& a, const Method& b) {
  const QualityCase qc = suiteCase(name, side);
  const Truth truth = computeTruth(qc.phantom);
  Session s(makeCaseVolume(qc));
  CaseResult first = evaluate(s, qc, truth, a);
  return {std::move(first), evaluate(s, qc, truth, b)};
}

const BoundaryScore& boundary(const CaseResult& r, const std::string& name) {
  for (const BoundaryScore& b : r.boundaries)
    if (b.name == name) return b;
  throw std::runtime_error("no boundary " + name);
}

Method robustRange() {
  Method m = thesisMethod();
  m.analysis.histogramPercentile = AnalysisOptions{}.histogramPercentile;
  return m;
}

}  // namespace

// The truth of the nested spheres: three materials and the two boundaries; a boundary's voxels are
// those within 3 sigma of the sphere, so their count is about the shell's volume, 4 pi R^2 6 sigma
// (plus the curvature term), counted on the voxel lattice: within 3% (the lattice's error at 40^3).
TEST(QualityTruth, NestedSpheresShellVolumes) {
  const QualityCase qc = suiteCase("nested-low", kSide);
  const Truth t = computeTruth(qc.phantom);
  ASSERT_EQ(t.materials, 3);
  ASSERT_EQ(t.classes(), 5);
  EXPECT_EQ(t.names[3], "air|tissue");
  EXPECT_EQ(t.names[4], "tissue|bone");
  const double sigma = qc.phantom.blurSigma, w = kTruthRadiusSigmas * sigma;
  for (auto [cls, fraction] : {std::pair{3, 0.36}, std::pair{4, 0.18}}) {
    const double r = fraction * kSide;
    const double shell = 4.0 / 3.0 * std::numbers::pi * (std::pow(r + w, 3) - std::pow(r - w, 3));
    EXPECT_NEAR(static_cast<double>(t.voxels[static_cast<std::size_t>(cls)]), shell, 0.03 * shell)
        << t.names[static_cast<std::size_t>(cls)];
  }
  int64_t all = 0;
  for (int64_t n : t.voxels) all += n;
  EXPECT_EQ(all, qc.phantom.dims.count());
}

// Three materials meeting: all three pairs occur; the five materials: the four boundaries of the
// design (air|a, a|b, b|c, a|d) and no other (their shells stay apart).
TEST(QualityTruth, JunctionAndFiveMaterials) {
  Truth j = computeTruth(suiteCase("junction", kSide).phantom);
  ASSERT_EQ(j.classes(), 6);
  std::vector<std::string> names(j.names.begin() + 3, j.names.end());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"air|bone", "air|tissue", "tissue|bone"}));
  Truth f = computeTruth(suiteCase("five", 48).phantom);
  names.assign(f.names.begin() + 5, f.names.end());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"air|a", "a|b", "a|d", "b|c"}));  // sorted: 'i' < '|'
  // The sizes the case is about: a|d about 1% of the boundary voxels, air|a about two thirds.
  int64_t boundaryVoxels = 0;
  for (int c = f.materials; c < f.classes(); ++c) boundaryVoxels += f.voxels[static_cast<std::size_t>(c)];
  for (int c = f.materials; c < f.classes(); ++c) {
    const double share =
        static_cast<double>(f.voxels[static_cast<std::size_t>(c)]) / static_cast<double>(boundaryVoxels);
    if (f.names[static_cast<std::size_t>(c)] == "a|d") {
      EXPECT_LT(share, 0.015);
    }
    if (f.names[static_cast<std::size_t>(c)] == "air|a") {
      EXPECT_GT(share, 0.6);
    }
  }
}

// The thesis' method on the nested spheres: each boundary its own cluster, pure and complete.
// (A method that merged them would score purity below 0.8 for tissue|bone: it is a fifth of the
// boundary voxels.)
TEST(QualityScores, ThesisFindsNestedBoundaries) {
  const CaseResult r = run("nested-low", thesisMethod());
  ASSERT_EQ(r.boundaries.size(), 2u);
  EXPECT_TRUE(r.allOwn());
  EXPECT_GT(r.minPurity(), 0.9);
  EXPECT_GT(r.minCoverage(), 0.8);
  // Every boundary shows, and the materials' interiors do not (the gradient weighting).
  EXPECT_GT(r.minVisibility(), 0.1);
  EXPECT_LT(r.materialVisibility, 0.05);
  double total = r.materialVisibility;
  for (const BoundaryScore& b : r.boundaries) total += b.visibility;
  EXPECT_NEAR(total, 1.0, 1e-9);
}

// The failure issue 13 starts from: the object's boundary with air and the holder's have nearly
// the same L and H, so the thesis' method gives them one cluster.
TEST(QualityScores, ThesisMergesObjectAndHolder) {
  const CaseResult r = run("container", thesisMethod());
  EXPECT_EQ(boundary(r, "air|shell").bestLabel, boundary(r, "air|holder").bestLabel);
  EXPECT_FALSE(boundary(r, "air|shell").own);
  EXPECT_LT(boundary(r, "air|shell").purity, 0.2);
}

// A sparse bright tail in 16-bit data: over the whole range the populated part gets a few of the
// clustered bins, and the tracing thresholds (fractions of the range) exceed the boundaries'
// gradients, so the thesis' method finds neither boundary; the robust range finds both.
TEST(QualityScores, RobustRangeFindsBoundariesUnderABrightTail) {
  for (const char* name : {"tail-u16", "tail-hu"}) {
    const CaseResult thesis = run(name, thesisMethod());
    EXPECT_FALSE(thesis.allOwn()) << name;
    EXPECT_LT(thesis.minPurity(), 0.2) << name;
    const CaseResult robust = run(name, robustRange());
    EXPECT_TRUE(robust.allOwn()) << name;
    EXPECT_GT(robust.minPurity(), 0.85) << name;
    EXPECT_GT(robust.minCoverage(), 0.8) << name;
    EXPECT_GT(robust.minVisibility(), 0.05) << name;
  }
}

// Without a tail the robust range changes nothing: the same histogram range, the same scores.
TEST(QualityScores, RobustRangeLeavesTailFreeDataAlone) {
  const QualityCase qc = suiteCase("nested-mid", kSide);
  const Volume v = makeCaseVolume(qc);
  AnalysisOptions o;
  o.histogramPercentile = 0.001;
  EXPECT_EQ(histogramRange(v, o).min, v.range().min);
  EXPECT_EQ(histogramRange(v, o).max, v.range().max);
  // The thresholds' range is the whole range's width (set, for the despike's copy to keep it).
  EXPECT_EQ(lhOptionsFor(v, o).thresholdRange, v.range().width());
  const CaseResult a = run("nested-mid", thesisMethod()), b = run("nested-mid", robustRange());
  EXPECT_EQ(a.minPurity(), b.minPurity());
  EXPECT_EQ(a.minCoverage(), b.minCoverage());
  EXPECT_EQ(a.minVisibility(), b.minVisibility());
}

// The robust range of the 16-bit tail case: the materials span 24 .. 2024 (air 24, bone 2024) and
// noise of 30; the range is their quantiles widened by a tenth, to 1/4096 of the whole range (16).
TEST(QualityScores, RobustRangeOfATail) {
  const Volume v = makeCaseVolume(suiteCase("tail-u16", kSide));
  AnalysisOptions o;
  o.histogramPercentile = 0.001;
  const ValueRange r = histogramRange(v, o);
  EXPECT_GT(v.range().max, 30000);
  EXPECT_NEAR(r.min, v.range().min, 1.0);  // air's noise reaches below 0: clamped to the range
  EXPECT_GT(r.max, 2024 + 100);
  EXPECT_LT(r.max, 2024 + 0.1 * 2100 + 150);
  EXPECT_EQ(lhOptionsFor(v, o).thresholdRange, r.width());
}

TEST(QualityOptions, HistogramPercentileValidated) {
  AnalysisOptions o;
  for (double bad : {-0.1, 0.5, std::nan("")}) {
    o.histogramPercentile = bad;
    SCOPED_TRACE(bad);
    test::expectOptionError([&] { validate(o); }, "AnalysisOptions.histogramPercentile");
  }
}

// The flag names itself in the message (FlagNames), and the run writes nothing.
TEST(QualityOptions, HistogramPercentileFlag) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "nested", "--size", "16", "-o", phantom, "-q"}).exitCode, 0);
  const auto r = test::runLhvis(
      {"analyze", phantom, "--histogram-percentile", "0.7", "--no-cache", "-q", "-o", (tmp / "a").string()});
  EXPECT_EQ(r.exitCode, 2);
  EXPECT_NE(r.err.find("--histogram-percentile: 0.7 must be a fraction in [0, 0.5)"), std::string::npos) << r.err;
  const auto m =
      test::runLhvis({"analyze", phantom, "--method", "plain", "--no-cache", "-q", "-o", (tmp / "b").string()});
  EXPECT_EQ(m.exitCode, 2);
  EXPECT_NE(m.err.find("--method plain: unknown method (default, thesis)"), std::string::npos) << m.err;
}

// The thesis' method is the whole range; lhvis' default is the robust one.
TEST(QualityOptions, ThesisMethodIsTheWholeRange) {
  EXPECT_EQ(thesisMethod().analysis.histogramPercentile, 0.0);
  EXPECT_GT(AnalysisOptions{}.histogramPercentile, 0.0);
  const Volume v = makeCaseVolume(suiteCase("tail-hu", kSide));
  const ValueRange whole = histogramRange(v, thesisMethod().analysis), robust = histogramRange(v, AnalysisOptions{});
  EXPECT_EQ(whole.max, v.range().max);
  EXPECT_LT(robust.max, 0.1 * v.range().max);
}

// Holders: with the connected split, the holder's boundary with air and the object's are objects
// of their own, the holder flagged (it runs through the volume along z), and the automatic picture
// shows the object: every boundary its own object, pure, and visible.
TEST(QualityScores, SplitAndFadedHoldersSeparateObjectAndHolder) {
  Method m = thesisMethod();
  m.options.splitConnected = true;
  m.options.holderOpacity = 0.15;
  m.options.minComponentVoxels = 200;
  // At 64 a side: at 40 the object's blurred boundary and the floor's lie within 5 voxels.
  const QualityCase qc = suiteCase("container", 64);
  Session s(makeCaseVolume(qc));
  const CaseResult r = evaluate(s, qc, computeTruth(qc.phantom), m);
  EXPECT_TRUE(r.allOwn());
  EXPECT_GT(r.minPurity(), 0.85);
  EXPECT_GT(r.minVisibility(), 0.05);
  EXPECT_GT(boundary(r, "air|shell").visibility, 0.15);
}

TEST(QualityOptions, ClassificationOptionsValidated) {
  ClassificationOptions o;
  o.holderOpacity = 1.5;
  EXPECT_THROW(validate(o), OptionError);
  o = {};
  o.opacitySizeExponent = -1;
  test::expectOptionError([&] { validate(o); }, "ClassificationOptions.opacitySizeExponent");
}

// Scores are the same for one thread and for all (the head with its hint applied too: the edge
// widths' medians and the second analysis).
TEST(QualityScores, SameForAnyThreadCount) {
  const int before = threadCount();
  for (const auto& [name, method] : {std::pair{"five", robustRange()}, std::pair{"head", defaultMethod()}}) {
    const auto [one, all] = test::onOneThreadAndMany([&] { return run(name, method); }, before);
    ASSERT_EQ(one.boundaries.size(), all.boundaries.size());
    EXPECT_EQ(one.boundaryClusters, all.boundaryClusters) << name;
    for (std::size_t i = 0; i < one.boundaries.size(); ++i) {
      EXPECT_EQ(one.boundaries[i].purity, all.boundaries[i].purity) << name;
      EXPECT_EQ(one.boundaries[i].coverage, all.boundaries[i].coverage) << name;
      EXPECT_EQ(one.boundaries[i].visibility, all.boundaries[i].visibility) << name;
    }
  }
}

// The bandwidth chosen by stability: on the five materials the widest run of bandwidths with one
// partition (of two boundaries or more) is at 0.1, where mean shift gives exactly the four true
// boundaries a cluster each (at the thesis' 0.2 noise adds clusters); the choice is reported.
TEST(QualityScores, StableBandwidthOnFiveMaterials) {
  Method m = thesisMethod();
  m.options.stableBandwidth = true;
  const QualityCase qc = suiteCase("five", 64);
  Session s(makeCaseVolume(qc));
  const CaseResult r = evaluate(s, qc, computeTruth(qc.phantom), m);
  EXPECT_DOUBLE_EQ(r.bandwidth, 0.1);
  EXPECT_EQ(s.cluster().options.meanShift.bandwidth, r.bandwidth);
  EXPECT_EQ(r.boundaryClusters, 4);
  EXPECT_TRUE(r.allOwn());
  EXPECT_GT(r.minPurity(), 0.95);
}

TEST(QualityOptions, StableBandwidthNeedsAFractionOfTheSide) {
  ClassificationOptions o;
  o.stableBandwidth = true;
  o.meanShift.lengthUnit = LengthUnit::Bins;
  o.meanShift.bandwidth = 20;
  test::expectOptionError([&] { validate(o); }, "ClassificationOptions.stableBandwidth");
}

// The diagonal apart (ClassificationOptions::separateDiagonal) with square-root weights: on the
// five materials at 64 a side the thesis' method gives 7 boundary clusters for 4 boundaries (a|b
// and air|a split by noise; coverage of a|b 0.55, b|c 0.011 of the picture); clustered apart from
// the materials' peaks, the boundaries get exactly one cluster each (a|b coverage 0.71, b|c's
// purity 0.95 -> 1.00, its share of the picture 0.021).
TEST(QualityScores, OffDiagonalApartGivesEachOfFiveBoundariesOneCluster) {
  const QualityCase qc = suiteCase("five", 64);
  const Truth truth = computeTruth(qc.phantom);
  Session plain(makeCaseVolume(qc));
  const CaseResult thesis = evaluate(plain, qc, truth, thesisMethod());
  EXPECT_GT(thesis.boundaryClusters, 4);
  EXPECT_LT(boundary(thesis, "a|b").coverage, 0.6);
  EXPECT_LT(boundary(thesis, "b|c").visibility, 0.015);
  Method m = thesisMethod();
  m.options.separateDiagonal = true;
  m.options.boundaryWeighting = ClassificationOptions::BoundaryWeighting::Sqrt;
  Session s(makeCaseVolume(qc));
  const CaseResult r = evaluate(s, qc, truth, m);
  EXPECT_EQ(r.boundaryClusters, 4);
  EXPECT_TRUE(r.allOwn());
  EXPECT_GT(r.minPurity(), 0.97);
  EXPECT_GT(boundary(r, "a|b").coverage, 0.65);
  EXPECT_GT(boundary(r, "b|c").visibility, 0.015);
}

// The five materials at 64 a side with the defaults: the misplaced mode merged (air|a's coverage
// 0.78 -> 0.89 against the defaults without it) and the balance past its bound (the shells in front
// fade for what they hide, a capped cluster gets room) give every boundary at least 0.05 of the
// picture (0.021 with the bound at half and the stray mode; 0.038 with the merge alone). The
// tails from the noise (next test) then meet b|c's coverage too.
TEST(QualityScores, FiveMaterialsWithTheDefaultsEveryBoundaryVisible) {
  Method before = defaultMethod();
  before.options.mergeMisplacedModes = before.options.fadeOccluders = before.options.roomForCapped = false;
  before.analysis.tailFromNoise = false;  // the defaults of that round (the tails from the noise came later)
  const auto [old, now] = runBoth("five", 64, before, defaultMethod());
  EXPECT_LT(boundary(old, "air|a").coverage, 0.8);
  EXPECT_GT(boundary(now, "air|a").coverage, 0.85);
  EXPECT_LT(old.minVisibility(), 0.03);
  EXPECT_GE(now.minVisibility(), 0.05);
  EXPECT_TRUE(now.allOwn());
  EXPECT_GT(now.minPurity(), 0.9);
  EXPECT_EQ(now.boundaryClusters + 1, old.boundaryClusters);
}

// The head at 64 a side: where its scalp is thinner than the blur the paths run from air to bone,
// a third boundary cluster 18|197 that holds air|tissue's and tissue|bone's voxels of the crown
// (coverage 0.67 without the hints, the thesis 0.62). The hint (air|bone 1.8 times as wide as its
// sides, past the tissue's 99) applied by default parts it: two boundaries, every target met, as
// with the tissue's value given by hand.
TEST(QualityScores, TheHeadsScalpPartedByItsHint) {
  Method off = defaultMethod();
  off.analysis.thinLayerHints = false;
  const auto [old, now] = runBoth("head", 64, off, defaultMethod());
  EXPECT_LT(old.minCoverage(), 0.75);
  EXPECT_EQ(old.boundaryClusters, 3);
  EXPECT_EQ(now.boundaryClusters, 2);
  EXPECT_TRUE(now.allOwn());
  EXPECT_GE(now.minPurity(), 0.9);
  EXPECT_GE(now.minCoverage(), 0.8);
  EXPECT_GE(now.minVisibility(), 0.05);
  EXPECT_LT(run("head", thesisMethod()).minCoverage(), 0.75);
}

// One boundary, one mode (ClassificationOptions::kModeMergeDistance): the five materials at 64 a
// side with another noise draw (seed 9; the suite's is 1) give air|a two modes 1.69 bins apart,
// 18|71 and 19|68, the flat window's neighbouring fixed points on one maximum; with modes merged
// only within 1 bin (mean shift's own and the thesis' distance) 19|68 takes 0.18 of air|a's voxels
// and its coverage is 0.76. Merged within 2 bins air|a is one cluster (coverage 0.94) and the
// defaults meet every target again, as at every other draw from 1 to 20 (docs/quality.md, "Other noise
// draws").
TEST(QualityScores, NeighbouringModesOfOneBoundaryAreOneAtAnotherNoiseDraw) {
  QualityCase qc = suiteCase("five", 64);
  qc.phantom.seed = 9;
  Method oneBin = defaultMethod();
  oneBin.options.meanShift.modeMergeDistance = MeanShiftOptions{}.modeMergeDistance;
  ASSERT_EQ(oneBin.options.meanShift.modeMergeDistance, 1.0);
  ASSERT_EQ(defaultMethod().options.meanShift.modeMergeDistance, ClassificationOptions::kModeMergeDistance);
  const Truth truth = computeTruth(qc.phantom);
  Session s(makeCaseVolume(qc));
  const CaseResult split = evaluate(s, qc, truth, oneBin);
  const CaseResult now = evaluate(s, qc, truth, defaultMethod());
  EXPECT_LT(boundary(split, "air|a").coverage, 0.8);
  EXPECT_EQ(split.boundaryClusters, now.boundaryClusters + 1);
  EXPECT_GT(boundary(now, "air|a").coverage, 0.9);
  EXPECT_TRUE(now.allOwn());
  EXPECT_GT(now.minPurity(), 0.9);
  EXPECT_GT(now.minCoverage(), 0.8);
  EXPECT_GE(now.minVisibility(), 0.05);
}

// The kernel from the point spread (the default) on the nested spheres blurred by 0.75 voxels
// at 64 a side (docs/quality.md, "Other point spreads"): the defaults' cut at a tenth of the peak
// takes a voxel of pure material on each side of the truth's band (purity 0.85); with the cut
// raised to 0.2 for the measured spread (0.75) the labels are pure and every target is met; at
// the suite's own spread of 1 it measures 1.0 and changes nothing.
TEST(QualityScores, KernelFromSpreadMeetsTheTargetsOfASharperScan) {
  const Method matched = defaultMethod();
  Method asGiven = defaultMethod();
  asGiven.analysis.kernelFromSpread = false;
  QualityCase qc = suiteCase("nested-low", 64);
  qc.phantom.blurSigma = 0.75;
  const Truth truth = computeTruth(qc.phantom);
  Session s(makeCaseVolume(qc));
  const CaseResult plain = evaluate(s, qc, truth, asGiven);
  const CaseResult now = evaluate(s, qc, truth, matched);
  EXPECT_LT(plain.minPurity(), 0.88);
  EXPECT_TRUE(now.allOwn());
  EXPECT_GT(now.minPurity(), 0.9);  // 0.91
  EXPECT_GT(now.minCoverage(), 0.9);
  EXPECT_EQ(now.clusters, plain.clusters);  // the cut changes no histogram
  EXPECT_GE(now.minVisibility(), 0.05);
  const auto [one, oneMatched] = runBoth("nested-low", 64, asGiven, matched);
  EXPECT_EQ(oneMatched.minPurity(), one.minPurity());
  EXPECT_EQ(oneMatched.minCoverage(), one.minCoverage());
}

TEST(QualityOptions, KernelFromSpreadRule) {
  // The kernel: widened to a blurrier spread (by more than a tenth), up to 1.5; never narrowed.
  EXPECT_EQ(spreadKernelSigma(0.3, 1.0), 1.0);
  EXPECT_EQ(spreadKernelSigma(0.64, 1.0), 1.0);
  EXPECT_EQ(spreadKernelSigma(1.09, 1.0), 1.0);
  EXPECT_EQ(spreadKernelSigma(1.28, 1.0), 1.28);
  EXPECT_EQ(spreadKernelSigma(2.0, 1.0), 1.5);
  EXPECT_EQ(spreadKernelSigma(1.28, 1.5), 1.5);
  // The tails' cut: raised for a sharper spread, from the requested at 0.9 to 0.2 at 0.75.
  EXPECT_EQ(spreadTailCut(1.4, 0.1), 0.1);
  EXPECT_EQ(spreadTailCut(0.9, 0.1), 0.1);
  EXPECT_NEAR(spreadTailCut(0.825, 0.1), 0.15, 1e-12);
  EXPECT_NEAR(spreadTailCut(0.75, 0.1), 0.2, 1e-12);
  EXPECT_EQ(spreadTailCut(0.5, 0.1), 0.2);
  EXPECT_EQ(spreadTailCut(0.5, 0.3), 0.3);  // never lowered
  EXPECT_TRUE(AnalysisOptions{}.kernelFromSpread);
  EXPECT_FALSE(thesisMethod().analysis.kernelFromSpread);
  // Applied: both follow a measured spread, nothing an unmeasured one; with a thin layer named the
  // kernel stays (the layer widens the strongest edges) and the cut still follows.
  PointSpread wide, sharp, none;
  wide.sigma = 1.3, sharp.sigma = 0.75;
  LhOptions lh;
  EXPECT_TRUE(applyKernelFromSpread(wide, lh));
  EXPECT_EQ(lh.derivatives.sigma, 1.3);
  EXPECT_EQ(lh.tailRelativeThreshold, 0.1);
  LhOptions untouched;
  EXPECT_FALSE(applyKernelFromSpread(none, untouched));
  EXPECT_EQ(untouched.derivatives.sigma, 1.0);
  LhOptions layered;
  layered.thinLayers.push_back(ThinLayer{});
  EXPECT_TRUE(applyKernelFromSpread(wide, layered));
  EXPECT_EQ(layered.derivatives.sigma, 1.0);
  EXPECT_TRUE(applyKernelFromSpread(sharp, layered));
  EXPECT_NEAR(layered.tailRelativeThreshold, 0.2, 1e-12);
}

// A thin layer of 2 voxels with its value given (--thin-layer): its strongest edges, the skin and
// the bone joined by the blur, measure 1.5 and widened the kernel to 1.5, costing air|skin its
// purity (0.89); with a layer named the kernel stays and every target is met (0.98, coverage 0.87).
TEST(QualityScores, KnownLayerKeepsTheKernel) {
  QualityCase qc = suiteCase("thinlayer", 64);
  qc.phantom.layerVoxels = 2;
  const Truth truth = computeTruth(qc.phantom);
  Session s(makeCaseVolume(qc));
  Method known = defaultMethod();
  known.knownLayers = true;
  const CaseResult r = evaluate(s, qc, truth, known);
  ASSERT_TRUE(s.analyze().pointSpread && s.analyze().pointSpread->measured());
  EXPECT_GT(s.analyze().pointSpread->sigma, 1.3);
  EXPECT_EQ(s.analyze().derivatives.sigma, 1.0);
  EXPECT_TRUE(r.allOwn());
  EXPECT_GT(r.minPurity(), 0.95);
  EXPECT_GT(r.minCoverage(), 0.8);
  EXPECT_GT(r.minVisibility(), 0.05);
}

// The tails from the noise (the default) on the five materials at 64 a side: the noise (sigma 3.3
// of 217) puts the tails' threshold at 0.0066 instead of 0.01, and b|c's outer band (the b side of
// a small ball, where |g| falls faster than on a plane) reaches its 0.8 coverage (0.79 -> 0.87);
// the clusters stay (the histograms are the same) and so does every other target: the defaults
// meet every target there.
TEST(QualityScores, TailsFromTheNoiseCoverTheFiveMaterialsWeakestBoundary) {
  Method fixed = defaultMethod();
  fixed.analysis.tailFromNoise = false;
  const auto [plain, now] = runBoth("five", 64, fixed, defaultMethod());
  EXPECT_LT(boundary(plain, "b|c").coverage, 0.8);
  EXPECT_GT(boundary(now, "b|c").coverage, 0.84);
  EXPECT_GT(now.minCoverage(), 0.8);
  EXPECT_GT(now.minPurity(), 0.93);
  EXPECT_GE(now.minVisibility(), 0.05);
  EXPECT_TRUE(now.allOwn());
  EXPECT_EQ(now.clusters, plain.clusters);
}

// The despike (the default) on the bright tails at 40 a side: the outliers' halos leave the
// boundaries' labels (tail-u8's smallest purity 0.91 -> 0.95, tail-u16's 0.91 -> 0.93 and its
// coverage 0.87 -> 0.94), each case's spikes are counted, and a case without outliers is bit for
// bit what it was.
TEST(QualityScores, DespikeTakesTheOutliersHalosOutOfTheBoundaries) {
  Method kept = defaultMethod();
  kept.analysis.despike = 0;
  for (const char* name : {"tail-u8", "tail-u16"}) {
    const CaseResult before = run(name, kept), now = run(name, defaultMethod());
    EXPECT_GT(now.minPurity(), before.minPurity() + 0.015) << name;
    EXPECT_GE(now.minCoverage(), before.minCoverage()) << name;
    EXPECT_GT(now.minPurity(), 0.925) << name;
  }
  const QualityCase qc = suiteCase("tail-u16", kSide);
  const Volume v = makeCaseVolume(qc);
  const AnalysisResult r = analyzeVolume(v, AnalysisOptions{}, nullptr, {});
  EXPECT_GT(r.spikes, 10);                                    // of 32 outliers (0.05% of 40^3)
  EXPECT_LE(r.spikes, static_cast<int64_t>(0.0006 * 64000));  // no other voxel
  const CaseResult a = run("nested-mid", kept), b = run("nested-mid", defaultMethod());
  EXPECT_EQ(a.minPurity(), b.minPurity());
  EXPECT_EQ(a.minCoverage(), b.minCoverage());
  EXPECT_EQ(a.minVisibility(), b.minVisibility());
}

// The recovered boundaries (the default) on the five materials at 96 a side, where a's and b's
// peaks absorb a|b and b|c on the whole histogram (purity 0.15, b|c's share of the picture 0): with
// them every boundary has its own cluster of purity 0.9 or more, each seen in the picture; at the
// suite's 40 a side nothing is absorbed and the scores are bit for bit the same.
TEST(QualityScores, RecoveredBoundariesGiveTheFiveMaterialsAt96TheirClusters) {
  Method kept = defaultMethod();
  kept.options.recoverBoundaries = false;
  const auto [before, now] = runBoth("five", 96, kept, defaultMethod());
  EXPECT_LT(before.minPurity(), 0.5);
  EXPECT_LT(boundary(before, "b|c").visibility, 0.01);
  EXPECT_TRUE(now.allOwn());
  EXPECT_GT(now.minPurity(), 0.9);
  EXPECT_GT(now.minCoverage(), 0.85);
  EXPECT_GT(boundary(now, "b|c").visibility, 0.05);
  EXPECT_GT(now.minVisibility(), 0.03);  // a|d, the smallest: 0.041 (docs/quality.md)
  const CaseResult a = run("five", kept), b = run("five", defaultMethod());
  EXPECT_EQ(a.minPurity(), b.minPurity());
  EXPECT_EQ(a.minCoverage(), b.minCoverage());
  EXPECT_EQ(a.minVisibility(), b.minVisibility());
}

// The thin layer's skin (1.5 voxels under a PSF of one voxel) is below the resolution: one
// cluster holds air|skin and skin|bone (purity 0.44). Its value given (--thin-layer 100, the user's
// one parameter; docs/quality.md), every target is met: each boundary its own cluster, purity
// 0.97 and 0.99, coverage 0.85 and 0.98, a quarter of the picture or more each. Elsewhere a method
// with known layers is the method itself (no case but the thin layer has one).
TEST(QualityScores, KnownThinLayerGivesTheSkinItsTwoBoundaries) {
  Method known = defaultMethod();
  known.knownLayers = true;
  const auto [before, now] = runBoth("thinlayer", 64, defaultMethod(), known);
  EXPECT_FALSE(before.allOwn());
  EXPECT_LT(before.minPurity(), 0.5);
  EXPECT_TRUE(now.allOwn());
  EXPECT_GT(now.minPurity(), 0.9);
  EXPECT_GT(now.minCoverage(), 0.8);
  EXPECT_GT(now.minVisibility(), 0.2);
  EXPECT_EQ(boundary(now, "air|skin").bestName, "boundary 18|100");
  EXPECT_EQ(boundary(now, "skin|bone").bestName, "boundary 100|201");
  EXPECT_TRUE(suiteCase("nested-low", kSide).knownLayers.empty());
}

// Slices 3 mm thick (the anisotropic spheres with --slices 3): across them the matched kernel is
// nearly a central difference, which reaches a whole slice past an edge, and with the tails cut
// at a tenth of the peak the boundaries took material voxels (purity 0.89). The cut following the
// narrowed axis' width (0.35 voxels: 0.2) meets every target (purity 0.96, coverage 0.92).
// The suite's anisotropic spheres on slices this many mm thick (64 / mm of them: --slices).
QualityCase slicesOf(double mm) {
  QualityCase qc = suiteCase("anisotropic", 64);
  qc.phantom.spacing.z = mm;
  qc.phantom.dims.z = static_cast<int64_t>(64 / mm);
  return qc;
}

TEST(QualityScores, ThickSlicesCutTheTailsByTheirWidth) {
  const QualityCase qc = slicesOf(3);
  const Truth truth = computeTruth(qc.phantom);
  Session s(makeCaseVolume(qc));
  Method plain = defaultMethod();
  plain.analysis.kernelFromSpread = false;
  const CaseResult before = evaluate(s, qc, truth, plain);
  const CaseResult now = evaluate(s, qc, truth, defaultMethod());
  EXPECT_LT(before.minPurity(), 0.9);
  EXPECT_NEAR(s.analyze().tailRelativeApplied, 0.2, 1e-12);
  EXPECT_LT(s.analyze().derivatives.axisScale.z, 0.5);
  EXPECT_TRUE(now.allOwn());
  EXPECT_GT(now.minPurity(), 0.93);
  EXPECT_GT(now.minCoverage(), 0.85);
  EXPECT_GT(now.minVisibility(), 0.05);
}

// From 3.5 mm slices on, the phantom's edges (a PSF of 1 mm) are sharp to a sample across them.
// The matched kernel once fell back to the kernel in voxels there (3.5 mm across the slices) and
// the defaults scored below the thesis (purity 0.70 against 0.77); a sharp axis beside resolved
// ones now counts as width 0 (the kernel in mm across it, the tails' sharpest cut), and the
// defaults meet every target (docs/quality.md, "Other slice thicknesses").
TEST(QualityScores, SharpThickSlicesGetTheKernelInMillimetres) {
  const QualityCase qc = slicesOf(3.5);
  const Truth truth = computeTruth(qc.phantom);
  Session s(makeCaseVolume(qc));
  const CaseResult thesis = evaluate(s, qc, truth, thesisMethod());
  const CaseResult now = evaluate(s, qc, truth, defaultMethod());
  EXPECT_LT(thesis.minPurity(), 0.85);
  EXPECT_DOUBLE_EQ(s.analyze().derivatives.axisScale.z, 1 / 3.5);
  EXPECT_NEAR(s.analyze().tailRelativeApplied, 0.2, 1e-12);
  EXPECT_TRUE(now.allOwn());
  EXPECT_GT(now.minPurity(), 0.9);
  EXPECT_GT(now.minCoverage(), 0.85);
  EXPECT_GT(now.minVisibility(), 0.05);
}

// A skin 4 voxels thick is resolved (the thesis' method finds both its boundaries), but its two
// edges, read as one wide edge, once widened the kernel to 1.5 and merged them into one cluster
// (purity 0.35). Not measured now (a staircase), it keeps the kernel and meets every target.
TEST(QualityScores, ThickerSkinKeepsItsTwoBoundariesWithTheDefaults) {
  QualityCase qc = suiteCase("thinlayer", 48);
  qc.phantom.layerVoxels = 4;
  const Truth truth = computeTruth(qc.phantom);
  Session s(makeCaseVolume(qc));
  const CaseResult r = evaluate(s, qc, truth, defaultMethod());
  EXPECT_FALSE(s.analyze().pointSpread && s.analyze().pointSpread->measured());
  EXPECT_TRUE(r.allOwn());
  EXPECT_GT(r.minPurity(), 0.9);
  EXPECT_GT(r.minCoverage(), 0.8);
  EXPECT_GT(r.minVisibility(), 0.05);
}

// The holders split at their necks (the default) on the container at 48 voxels a side, where the
// object sits 5.8 voxels above the floor and their blurred boundaries touch: one 26-connected
// object, a holder throughout (air|shell shares air|holder's label, purity 0.09). Split at the neck,
// the holder's piece is a holder and the object's is not: every boundary its own label. (The
// core|shell coverage at 48, 0.71, is the shell's thinness, not the holder's.) At the suite's 40 a
// side the object and holder lie apart and nothing changes.
TEST(QualityScores, HoldersSplitAtTheirNecksPartTheContainerAt48) {
  Method kept = defaultMethod();
  kept.options.splitHolderNecks = false;
  const auto [before, now] = runBoth("container", 48, kept, defaultMethod());
  EXPECT_FALSE(before.allOwn());
  EXPECT_LT(boundary(before, "air|shell").purity, 0.2);
  EXPECT_TRUE(now.allOwn());
  EXPECT_GT(now.minPurity(), 0.9);
  EXPECT_NE(boundary(now, "air|holder").bestName.find(" holder"), std::string::npos) << boundary(now, "air|holder").bestName;
  EXPECT_EQ(boundary(now, "air|shell").bestName.find(" holder"), std::string::npos) << boundary(now, "air|shell").bestName;
  EXPECT_GT(boundary(now, "air|shell").visibility, 2 * boundary(before, "air|shell").visibility);
  const CaseResult a = run("container", kept), b = run("container", defaultMethod());
  EXPECT_EQ(a.minPurity(), b.minPurity());
  EXPECT_EQ(a.minCoverage(), b.minCoverage());
  EXPECT_EQ(a.minVisibility(), b.minVisibility());
}

// The same scores with the diagonal apart for one thread and for all.
TEST(QualityScores, OffDiagonalApartSameForAnyThreadCount) {
  Method m = thesisMethod();
  m.options.separateDiagonal = true;
  m.options.boundaryWeighting = ClassificationOptions::BoundaryWeighting::Log;
  const int before = threadCount();
  const auto [one, all] = test::onOneThreadAndMany([&] { return run("nested-high", m); }, before);
  EXPECT_EQ(one.clusters, all.clusters);
  ASSERT_EQ(one.boundaries.size(), all.boundaries.size());
  for (std::size_t i = 0; i < one.boundaries.size(); ++i) {
    EXPECT_EQ(one.boundaries[i].purity, all.boundaries[i].purity);
    EXPECT_EQ(one.boundaries[i].coverage, all.boundaries[i].coverage);
    EXPECT_EQ(one.boundaries[i].visibility, all.boundaries[i].visibility);
  }
}

TEST(QualityOptions, BoundaryWeightingNeedsTheDiagonalApart) {
  using W = ClassificationOptions::BoundaryWeighting;
  ClassificationOptions o;
  o.boundaryWeighting = W::Sqrt;
  test::expectOptionError([&] { validate(o); }, "ClassificationOptions.boundaryWeighting");
  o.separateDiagonal = true;
  EXPECT_NO_THROW(validate(o));
  o.boundaryWeighting = static_cast<W>(7);
  EXPECT_THROW(validate(o), OptionError);
  for (W w : {W::None, W::Sqrt, W::Log}) EXPECT_EQ(parseBoundaryWeighting(toString(w)), w);
  EXPECT_FALSE(parseBoundaryWeighting("cube"));
  EXPECT_FALSE(ClassificationOptions{}.separateDiagonal);  // off by default (docs/quality.md)
}

TEST(QualityOptions, BoundaryWeightsFlag) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "nested", "--size", "16", "-o", phantom, "-q"}).exitCode, 0);
  const auto bad = test::runLhvis(
      {"analyze", phantom, "--boundary-weights", "cube", "--no-cache", "-q", "-o", (tmp / "a").string()});
  EXPECT_EQ(bad.exitCode, 2);
  EXPECT_NE(bad.err.find("--boundary-weights cube: unknown boundary weighting (none, sqrt, log)"), std::string::npos)
      << bad.err;
  const auto alone =
      test::runLhvis({"analyze", phantom, "--boundary-weights", "sqrt", "--no-cache", "-q", "-o", (tmp / "b").string()});
  EXPECT_EQ(alone.exitCode, 2);
  EXPECT_NE(alone.err.find("--boundary-weights"), std::string::npos) << alone.err;
  const auto ok = test::runLhvis({"analyze", phantom, "--separate-diagonal", "--boundary-weights", "log", "--no-cache",
                                  "-q", "-o", (tmp / "c").string()});
  EXPECT_EQ(ok.exitCode, 0) << ok.err;
}

// The materials' noise halos: with the diagonal apart, the noisy interior voxels whose L and H
// differ by more than diagonalFraction form clusters next to the diagonal (with square-root
// weights, nested-mid at 64 a side: 4 boundary clusters for 2 boundaries, and the tissue|bone
// share of the picture 0.10 instead of 0.38); a boundary cluster whose mode has |H - L| below the
// bandwidth joins the nearest material, and the partition is the thesis' again.
TEST(QualityScores, OffDiagonalApartJoinsMaterialHalos) {
  Method m = thesisMethod();
  m.options.separateDiagonal = true;
  m.options.boundaryWeighting = ClassificationOptions::BoundaryWeighting::Sqrt;
  const QualityCase qc = suiteCase("nested-mid", 64);
  Session s(makeCaseVolume(qc));
  const CaseResult r = evaluate(s, qc, computeTruth(qc.phantom), m);
  EXPECT_EQ(r.boundaryClusters, 2);
  EXPECT_TRUE(r.allOwn());
  EXPECT_GT(r.minVisibility(), 0.3);
}

namespace {
Method improvement(const std::string& name) {
  for (const Method& m : improvementMethods())
    if (m.name == name) return m;
  throw std::runtime_error("no method " + name);
}
}  // namespace

// Balanced visibility (on by default): the clusters stay those of the thesis' method, and the
// smallest boundaries get more of the picture: the junction's air|tissue (behind the other two
// from most sides) from 0.10 to 0.18 at 40 a side, the five materials' smallest from 0.016 to
// 0.023 (at 40 a side two of their four boundaries share clusters, and fading the shells in front,
// fadeOccluders, gives them less than the bound at half did, 0.029; at 64 and 96 it gives more).
TEST(QualityScores, BalancedVisibilityLiftsTheSmallestBoundaries) {
  for (const char* name : {"junction", "five"}) {
    const CaseResult thesis = run(name, thesisMethod());
    const CaseResult balanced = run(name, improvement("balanced"));
    EXPECT_EQ(thesis.minPurity(), balanced.minPurity()) << name;
    EXPECT_EQ(thesis.minCoverage(), balanced.minCoverage()) << name;
    EXPECT_GT(balanced.minVisibility(), (std::string(name) == "five" ? 1.3 : 1.5) * thesis.minVisibility()) << name;
  }
  EXPECT_GT(run("junction", defaultMethod()).minVisibility(), 0.15);
}

TEST(QualityScores, BalancedVisibilitySameForAnyThreadCount) {
  const int before = threadCount();
  const auto [one, all] = test::onOneThreadAndMany([&] { return run("junction", defaultMethod()); }, before);
  for (std::size_t i = 0; i < one.boundaries.size(); ++i) EXPECT_EQ(one.boundaries[i].visibility, all.boundaries[i].visibility);
}

// The faint-tail threshold with a lower absolute one widens every boundary to its blur's extent:
// nested-mid's coverage 0.82 -> 0.91 at 40 a side, purity still above 0.9.
TEST(QualityScores, FaintTailsCoverMoreOfEachBoundary) {
  const CaseResult thesis = run("nested-mid", thesisMethod());
  const CaseResult faint = run("nested-mid", improvement("faint-tails"));
  EXPECT_LT(thesis.minCoverage(), 0.85);
  EXPECT_GT(faint.minCoverage(), 0.88);
  EXPECT_GT(faint.minPurity(), 0.88);
}

// The tails (on by default) cover more of each boundary with the thesis' clusters: the same number,
// the same histogram weights; the missing coverage was in the material labels.
TEST(QualityScores, TailsCoverMoreOfEachBoundaryWithTheSameClusters) {
  const QualityCase qc = suiteCase("nested-mid", kSide);
  const Truth truth = computeTruth(qc.phantom);
  Session s(makeCaseVolume(qc));
  const CaseResult thesis = evaluate(s, qc, truth, thesisMethod());
  const std::vector<ClusterInfo> before = s.labelVoxels().clusters;
  EXPECT_GT(boundary(thesis, "air|tissue").spread.size(), 1u);
  const CaseResult tails = evaluate(s, qc, truth, improvement("tails"));
  const std::vector<ClusterInfo> after = s.labelVoxels().clusters;
  ASSERT_EQ(before.size(), after.size());
  for (std::size_t k = 0; k < before.size(); ++k) EXPECT_EQ(before[k].histogramWeight, after[k].histogramWeight);
  EXPECT_LT(thesis.minCoverage(), 0.86);
  EXPECT_GT(tails.minCoverage(), 0.88);
  EXPECT_GT(tails.minPurity(), 0.9);
  EXPECT_TRUE(tails.allOwn());
}

// Kernels in mm on slices 2.5 times as thick: the gradient no longer blurs across slices 2.5 times
// as far as within them, so the boundaries are as thin as the truth's: purity 0.92 -> 0.98.
TEST(QualityScores, MmKernelsKeepThickSliceBoundariesPure) {
  const CaseResult thesis = run("anisotropic", thesisMethod());
  const CaseResult mm = run("anisotropic", improvement("kernel-mm"));
  EXPECT_LT(thesis.minPurity(), 0.94);
  EXPECT_GT(mm.minPurity(), 0.96);
  EXPECT_TRUE(mm.allOwn());
}

// The matched kernel (the default KernelUnits::Auto) measures the phantom's edges, 1 voxel wide
// across x and y and 0.4 across its thick slices, and narrows the z kernel to about 0.45: the
// boundaries are nearly as pure as with the kernel in mm, and with the tails the defaults meet
// every target on thick slices.
TEST(QualityScores, MatchedKernelKeepsThickSliceBoundariesPureByDefault) {
  const CaseResult thesis = run("anisotropic", thesisMethod());
  const CaseResult matched = run("anisotropic", improvement("kernel-auto"));
  const CaseResult defaults = run("anisotropic", defaultMethod());
  Method inVoxels = defaultMethod();
  inVoxels.analysis.lh.derivatives.units = KernelUnits::Voxels;
  const CaseResult withoutIt = run("anisotropic", inVoxels);
  EXPECT_LT(thesis.minPurity(), 0.94);
  EXPECT_GT(matched.minPurity(), 0.96);
  EXPECT_LT(withoutIt.minPurity(), 0.9);  // the tails' wider bands, blurred across the slices
  EXPECT_TRUE(defaults.allOwn());
  EXPECT_GE(defaults.minPurity(), 0.9);
  EXPECT_GE(defaults.minCoverage(), 0.8);
  EXPECT_GE(defaults.minVisibility(), 0.05);
}

// The thesis' method has none of lhvis' additions; the defaults balance the visibility.
TEST(QualityOptions, ThesisMethodMergesModesWithinOneBin) {
  EXPECT_EQ(thesisClassificationOptions().meanShift.modeMergeDistance, 1.0);
  EXPECT_EQ(ClassificationOptions{}.meanShift.modeMergeDistance, 2.0);
  EXPECT_EQ(MeanShiftOptions{}.modeMergeDistance, 1.0);  // the plain mean shift's
}

TEST(QualityOptions, ThesisMethodHasNoBalance) {
  EXPECT_EQ(thesisMethod().options.visibilityExponent, 0.0);
  EXPECT_GT(ClassificationOptions{}.visibilityExponent, 0.0);
  ClassificationOptions o;
  o.visibilityExponent = 3;
  test::expectOptionError([&] { validate(o); }, "ClassificationOptions.visibilityExponent");
}

namespace lhvis::quality {
namespace {

// The container with its holder tilted by 10 degrees (extraCases: container-tilted): the tube's
// cut moves 2.8 voxels along x between the five slices the holder test compares, more than its
// wall's 2.6, but its blurred boundary band (the label's cross-section, walls and all) still
// overlaps by more than the test's 0.25. The thesis' method merges object and holder as it does
// upright; the defaults part them: the holder's label a holder, the object's not, every target met.
TEST(QualityScores, TiltedHolderIsStillAHolderAt64) {
  const auto [thesis, now] = runBoth("container-tilted", 64, thesisMethod(), defaultMethod());
  EXPECT_FALSE(boundary(thesis, "air|shell").own);
  EXPECT_LT(boundary(thesis, "air|shell").purity, 0.2);
  EXPECT_TRUE(now.allOwn());
  EXPECT_GT(now.minPurity(), 0.9);
  EXPECT_GT(now.minCoverage(), 0.8);
  EXPECT_GT(now.minVisibility(), 0.05);
  EXPECT_NE(boundary(now, "air|holder").bestName.find(" holder"), std::string::npos) << boundary(now, "air|holder").bestName;
  EXPECT_EQ(boundary(now, "air|shell").bestName.find(" holder"), std::string::npos) << boundary(now, "air|shell").bestName;
  EXPECT_EQ(suiteCase("container-tilted", 64).phantom.tiltDegrees, kExtraTilt);
  for (const QualityCase& c : suiteCases(64)) EXPECT_NE(c.name, "container-tilted");
}

}  // namespace
}  // namespace lhvis::quality
