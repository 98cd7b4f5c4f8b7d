// The matched kernel (KernelUnits::Auto, edge_width.hpp): the edges' widths per axis against
// phantoms of a known point spread, the scale it gives the kernel, and what it leaves alone (equal
// spacing, data sharp to a sample on every axis, the real anisotropic scans).
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>

#include <gtest/gtest.h>

#include "analysis/edge_width.hpp"
#include "analysis/lh.hpp"
#include "analysis/pipeline.hpp"
#include "core/parallel.hpp"
#include "core/phantom.hpp"
#include "io/volume_io.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

// w of a Gaussian step of sigma s centred between two samples, computed here from its definition.
double ratioOf(double s) {
  const double peak = std::erf(1 / (2 * s * std::numbers::sqrt2));  // 2 Phi(1 / (2 s)) - 1
  return 1 / (std::sqrt(2 * std::numbers::pi) * peak);
}

TEST(EdgeWidth, SigmaInvertsTheSampledStep) {
  for (double s : {0.35, 0.5, 1.0, 2.0, 4.0}) EXPECT_NEAR(edgeWidthSigma(ratioOf(s)), s, 1e-6 * s) << s;
  EXPECT_NEAR(ratioOf(1.0), 1.0418, 1e-4);
  // At or below a sharp step's ratio (1 / sqrt(2 pi)) there is no width to measure.
  EXPECT_EQ(edgeWidthSigma(1 / std::sqrt(2 * std::numbers::pi)), 0.0);
  EXPECT_EQ(edgeWidthSigma(0.2), 0.0);
}

PhantomOptions thickSlices(double blurMm, double sliceMm, int64_t slices) {
  PhantomOptions p;
  p.dims = {64, 64, slices};
  p.spacing = {1, 1, sliceMm};
  p.blurSigma = blurMm;  // in mm (the smallest spacing is 1)
  return p;
}

// A point spread of 1 mm on slices of 2.5 mm: 1 voxel across x and y, 0.4 across z.
TEST(EdgeWidth, MeasuresThePointSpreadOfEachAxis) {
  const Volume v = makePhantom(thickSlices(1.0, 2.5, 26));
  const auto [z0, z1] = edgeWidthBlock(v.dims());
  EXPECT_EQ(z0, 0);
  EXPECT_EQ(z1, 26);
  const EdgeWidths w = measureEdgeWidths(v, z0, z1);
  for (int a = 0; a < 3; ++a) EXPECT_GE(w.edges[static_cast<std::size_t>(a)], kMinEdgeSamples) << a;
  EXPECT_NEAR(w.sigma[0], 1.0, 0.1);
  EXPECT_NEAR(w.sigma[1], 1.0, 0.1);
  EXPECT_NEAR(w.sigma[2], 0.4, 0.1);
  const Vec3d scale = matchedAxisScale(w, v.geometry().spacing);
  EXPECT_EQ(scale.x, 1.0);
  EXPECT_EQ(scale.y, 1.0);
  EXPECT_GT(scale.z, 0.4);  // never below the kernel in mm
  EXPECT_LT(scale.z, 0.6);
  // Twice as wide on slices twice as thick: 2 voxels across x and y, 1 across z. Without noise:
  // on wide edges the noise ends the runs early and the widths come out low (1.6 for 2 at the
  // default noise), which narrows the kernel less, never more.
  PhantomOptions clean = thickSlices(2.0, 2.0, 32);
  clean.noiseFraction = 0;
  const Volume wide = makePhantom(clean);
  const EdgeWidths ww = measureEdgeWidths(wide, 0, 32);
  EXPECT_NEAR(ww.sigma[0], 2.0, 0.25);
  EXPECT_NEAR(ww.sigma[2], 1.0, 0.15);
  EXPECT_NEAR(matchedAxisScale(ww, wide.geometry().spacing).z, 0.5, 0.08);
}

TEST(EdgeWidth, SameWidthsForOneThreadAndMany) {
  const Volume v = makePhantom(thickSlices(1.0, 2.5, 26));
  const auto [one, many] = test::onOneThreadAndMany([&] { return measureEdgeWidths(v, 0, 26); });
  EXPECT_EQ(one.sigma, many.sigma);
  EXPECT_EQ(one.edges, many.edges);
}

// The readers refuse NaN and infinite voxels; a volume made through the library may still hold
// them: a NaN is skipped, an infinity leaves nothing to measure, and neither crashes.
TEST(EdgeWidth, NonFiniteVoxelsAreSkipped) {
  PhantomOptions p = thickSlices(1.0, 2.5, 26);
  p.type = VoxelType::Float32;
  Volume v = makePhantom(p);
  const EdgeWidths clean = measureEdgeWidths(v, 0, 26);
  v.data<float>()[v.dims().index(32, 32, 13)] = std::numeric_limits<float>::quiet_NaN();
  const EdgeWidths withNan = measureEdgeWidths(v, 0, 26);
  for (std::size_t a = 0; a < 3; ++a) {
    EXPECT_GE(withNan.edges[a], kMinEdgeSamples);
    EXPECT_NEAR(withNan.sigma[a], clean.sigma[a], 0.05);
  }
  v.data<float>()[v.dims().index(32, 32, 13)] = std::numeric_limits<float>::infinity();
  const EdgeWidths withInf = measureEdgeWidths(v, 0, 26);
  EXPECT_EQ(matchedAxisScale(withInf, v.geometry().spacing), (Vec3d{1, 1, 1}));
}

TEST(EdgeWidth, ScaleStaysBetweenVoxelsAndMillimetres) {
  const Vec3d thick{1, 1, 2};
  EdgeWidths w;
  w.edges = {100, 100, 100};
  w.sigma = {1.0, 1.0, 0.35};
  EXPECT_EQ(matchedAxisScale(w, thick), (Vec3d{1, 1, 0.5}));  // the kernel in mm at most
  w.sigma = {1.0, 1.0, 0.7};
  EXPECT_DOUBLE_EQ(matchedAxisScale(w, thick).z, 0.7);
  w.sigma = {1.0, 1.0, 0.95};
  EXPECT_EQ(matchedAxisScale(w, thick), (Vec3d{1, 1, 1}));  // within kScaleTolerance
  // Wider across the thick slices than within them: never a wider kernel than in voxels.
  w.sigma = {0.7, 0.7, 1.4};
  EXPECT_EQ(matchedAxisScale(w, thick), (Vec3d{1, 1, 1}));
  // Sharp to a sample on every axis: no ratio to follow.
  w.sigma = {0.5, 0.5, 0.35};
  EXPECT_EQ(matchedAxisScale(w, thick), (Vec3d{1, 1, 1}));
  // An axis sharp to a sample beside resolved ones (thick slices thinner in profile than a
  // slice): width 0, the kernel in mm along it.
  w.sigma = {1.0, 1.0, 0.2};
  EXPECT_TRUE(axisSharp(w, 2));
  EXPECT_FALSE(axisMeasured(w, 2));
  EXPECT_EQ(matchedAxisScale(w, thick), (Vec3d{1, 1, 0.5}));
  w.sigma = {1.0, 1.0, 0.0};
  EXPECT_EQ(matchedAxisScale(w, thick), (Vec3d{1, 1, 0.5}));
  // ... but not beside axes that are themselves sharp or barely resolved.
  w.sigma = {0.6, 0.6, 0.0};
  EXPECT_EQ(matchedAxisScale(w, thick), (Vec3d{1, 1, 1}));
  // A sharp axis of the smallest spacing cannot narrow below the kernel in mm (1 there).
  w.sigma = {0.0, 1.0, 1.0};
  EXPECT_EQ(matchedAxisScale(w, thick), (Vec3d{1, 1, 1}));
  // Too few edges on an axis: not measured, the kernel in voxels.
  w.sigma = {1.0, 1.0, 0.5};
  w.edges = {100, 100, kMinEdgeSamples - 1};
  EXPECT_FALSE(axisSharp(w, 2));
  EXPECT_EQ(matchedAxisScale(w, thick), (Vec3d{1, 1, 1}));
  w.sigma = {1.0, 1.0, 0.0};
  EXPECT_EQ(matchedAxisScale(w, thick), (Vec3d{1, 1, 1}));
}

// The tails' cut on thick slices: where the matched kernel narrowed an axis, its width in voxels
// (the sharpest such) sets the cut by spreadTailCut's rule; elsewhere the requested one.
TEST(EdgeWidth, TailCutFollowsTheNarrowedAxis) {
  const Vec3d thick{1, 1, 2.5};
  EdgeWidths w;
  w.edges = {100, 100, 100};
  w.sigma = {1.0, 1.0, 0.43};
  DerivativeOptions o;
  const DerivativeOptions m = matchedKernel(o, thick, w);
  ASSERT_LT(m.axisScale.z, 1.0);
  EXPECT_EQ(matchedTailCut(w, m, 0.1), spreadTailCut(0.43, 0.1));
  EXPECT_NEAR(matchedTailCut(w, m, 0.1), 0.2, 1e-12);
  EXPECT_EQ(matchedTailCut(w, m, 0.3), 0.3);  // never lowered
  w.sigma = {1.0, 1.0, 0.85};
  const DerivativeOptions mild = matchedKernel(o, thick, w);
  ASSERT_LT(mild.axisScale.z, 1.0);
  EXPECT_NEAR(matchedTailCut(w, mild, 0.1), spreadTailCut(0.85, 0.1), 1e-12);
  EXPECT_GT(matchedTailCut(w, mild, 0.1), 0.1);
  EXPECT_EQ(matchedTailCut(w, o, 0.1), 0.1);  // nothing narrowed
  // A sharp axis narrowed (width 0): the sharpest cut.
  w.sigma = {1.0, 1.0, 0.1};
  const DerivativeOptions sharp = matchedKernel(o, thick, w);
  ASSERT_EQ(sharp.axisScale.z, 0.4);
  EXPECT_NEAR(matchedTailCut(w, sharp, 0.1), spreadTailCut(0.0, 0.1), 1e-12);
  EXPECT_NEAR(matchedTailCut(w, sharp, 0.1), 0.2, 1e-12);
  LhOptions lh;
  lh.tailRelativeThreshold = 0.2;
  EXPECT_NE(matchedTailNote(lh, 0.1).find("the faint tails' cut 0.2"), std::string::npos);
  EXPECT_TRUE(matchedTailNote(lh, 0.2).empty());
}

// What the analysis does with it: thick slices get the narrower kernel along z, equal spacing and
// sharp data keep the kernel in voxels (no measurement on equal spacing), and the other units are
// left as they are.
TEST(EdgeWidth, TheAnalysisMatchesTheKernelOnlyWhereTheDataShowIt) {
  const Volume thick = makePhantom(thickSlices(1.0, 2.5, 26));
  AnalysisOptions o;
  const LhOptions traced = lhOptionsFor(thick, o);
  EXPECT_EQ(traced.derivatives.units, KernelUnits::Auto);
  EXPECT_LT(traced.derivatives.axisScale.z, 0.6);
  EXPECT_LT(traced.derivatives.forAxis(thick.geometry().spacing, 2).sigma, 0.6);
  EXPECT_EQ(traced.derivatives.forAxis(thick.geometry().spacing, 0).sigma, 1.0);
  const AnalysisResult r = analyzeVolume(thick, o, nullptr, {});
  EXPECT_EQ(r.derivatives.axisScale, traced.derivatives.axisScale);
  for (KernelUnits u : {KernelUnits::Voxels, KernelUnits::Millimetres}) {
    AnalysisOptions other;
    other.lh.derivatives.units = u;
    EXPECT_EQ(lhOptionsFor(thick, other).derivatives.axisScale, (Vec3d{1, 1, 1}));
  }
  PhantomOptions equal;
  equal.dims = {48, 48, 48};
  EXPECT_FALSE(needsEdgeWidths(o.lh.derivatives, equal.spacing));
  EXPECT_EQ(lhOptionsFor(makePhantom(equal), o).derivatives.axisScale, (Vec3d{1, 1, 1}));
  const Volume sharp = makePhantom(thickSlices(0.3, 2.5, 26));
  EXPECT_EQ(lhOptionsFor(sharp, o).derivatives.axisScale, (Vec3d{1, 1, 1}));
  // The kernel in voxels, bit for bit, where the scale stays 1.
  AnalysisOptions voxels;
  voxels.lh.derivatives.units = KernelUnits::Voxels;
  const GradientField a = computeGradient(sharp, lhOptionsFor(sharp, o).derivatives);
  const GradientField b = computeGradient(sharp, voxels.lh.derivatives);
  EXPECT_EQ(0, std::memcmp(a.samples.data(), b.samples.data(), a.samples.size() * sizeof(GradientSample)));
}

// The real scans of anisotropic spacing: headsq and the chest CT are sharp to a sample or nearly
// on every axis, so their kernel stays in voxels (their clusters are those of the kernel in
// voxels); the MRI series' pixels are resolved (0.94 and 0.98 voxels) and its 1.5 mm slices sharp,
// so its kernel across them is the kernel in mm (0.41 / 1.5 of a voxel).
TEST(EdgeWidth, RealAnisotropicScansGetTheKernelTheirEdgesShow) {
  LHVIS_REQUIRE_DATA();
  for (const char* file : {"headsq/headsq_64x64x93_int16.nhdr", "lidc2_chest_ct/LIDC2.mha"}) {
    const Volume v = readVolume(test::dataPath(file));
    EXPECT_TRUE(needsEdgeWidths(DerivativeOptions{}, v.geometry().spacing)) << file;
    EXPECT_EQ(matchedKernel(v, DerivativeOptions{}).axisScale, (Vec3d{1, 1, 1})) << file;
  }
  const Volume mri = readVolume(test::dataPath("vs_t1_mri_dicom/dicom"));
  const Vec3d& sp = mri.geometry().spacing;
  const DerivativeOptions m = matchedKernel(mri, DerivativeOptions{});
  EXPECT_EQ(m.axisScale.x, 1.0);
  EXPECT_EQ(m.axisScale.y, 1.0);
  EXPECT_DOUBLE_EQ(m.axisScale.z, sp.x / sp.z);
}

// --- measurePointSpread: the spread through the analysis' Gaussian, against phantoms of known
// spread (docs/quality.md, "How sharp the real scans are") ---

PointSpread spreadOf(PhantomKind kind, double blur, double noise) {
  PhantomOptions p;
  p.kind = kind, p.blurSigma = blur, p.noiseFraction = noise;
  const Volume v = makePhantom(p);
  const auto [z0, z1] = edgeWidthBlock(v.dims());
  return measurePointSpread(v, z0, z1);
}

TEST(PointSpread, MeasuresTheSpreadOfThePhantoms) {
  for (double blur : {0.5, 0.75, 1.0, 1.5, 2.0}) {
    const PointSpread s = spreadOf(PhantomKind::NestedSpheres, blur, 0.015);
    EXPECT_TRUE(s.measured()) << blur;
    EXPECT_NEAR(s.sigma, blur, 0.06) << blur;
    for (int a = 0; a < 3; ++a) EXPECT_GE(s.edges[static_cast<std::size_t>(a)], kMinEdgeSamples) << blur;
  }
  for (double blur : {0.75, 1.0, 1.5}) EXPECT_NEAR(spreadOf(PhantomKind::Junction, blur, 0.015).sigma, blur, 0.1) << blur;
  for (double blur : {0.5, 1.0, 1.5}) EXPECT_NEAR(spreadOf(PhantomKind::FiveMaterials, blur, 0.015).sigma, blur, 0.06) << blur;
}

// The noise that breaks measureEdgeWidths' runs (the five materials at 0.03 of the contrast: 0.34
// for a spread of 1) moves this estimate by a few hundredths only.
TEST(PointSpread, NoiseHardlyMovesIt) {
  PhantomOptions p;
  p.kind = PhantomKind::FiveMaterials, p.noiseFraction = 0.03;
  const Volume v = makePhantom(p);
  const auto [z0, z1] = edgeWidthBlock(v.dims());
  EXPECT_LT(measureEdgeWidths(v, z0, z1).sigma[0], 0.6);
  EXPECT_NEAR(measurePointSpread(v, z0, z1).sigma, 1.0, 0.1);
  EXPECT_NEAR(spreadOf(PhantomKind::NestedSpheres, 1.0, 0.06).sigma, 1.0, 0.08);
}

// Where the strongest edges are a thin wall (the container's holder, 2.6 voxels thick) the two
// edges fall within one run and the estimate is no spread: not measured, not sharp.
TEST(PointSpread, ThinWallsAreNotMeasured) {
  const PointSpread s = spreadOf(PhantomKind::Container, 1.0, 0.015);
  EXPECT_FALSE(s.measured());
  EXPECT_EQ(s.sigma, 0.0);
}

// A layer a few voxels thick makes a staircase: two edges of the same sign, 4 to 6 voxels apart,
// whose derivative never falls to a tenth of its peak between them. Read as one run it measured
// 2.9 and 3.0 for a spread of 1 (and the kernel was widened to 1.5, which blurred the layer's
// two boundaries into one: docs/quality.md, "Thin layers of other thicknesses"); a run that rises
// again is no edge of its own, so such a layer is not measured. Thicker, its edges are apart and
// measure 1; thinner than about 3 voxels, its profile has one maximum and is measured as the one
// wider edge the data show.
TEST(PointSpread, StaircasesAreNotReadAsOneWideEdge) {
  auto layer = [](double voxels) {
    PhantomOptions p;
    p.kind = PhantomKind::ThinLayer, p.layerVoxels = voxels;
    const Volume v = makePhantom(p);
    const auto [z0, z1] = edgeWidthBlock(v.dims());
    return measurePointSpread(v, z0, z1);
  };
  for (double voxels : {4.0, 5.0, 6.0}) EXPECT_FALSE(layer(voxels).measured()) << voxels;
  for (double voxels : {8.0, 10.0}) EXPECT_NEAR(layer(voxels).sigma, 1.0, 0.06) << voxels;
  const PointSpread thin = layer(1.5);
  EXPECT_TRUE(thin.measured());
  EXPECT_GT(thin.sigma, 1.15);
  EXPECT_LT(thin.sigma, 1.5);
}

TEST(PointSpread, SameForOneThreadAndMany) {
  PhantomOptions p;
  p.kind = PhantomKind::FiveMaterials;
  const Volume v = makePhantom(p);
  const auto [one, many] = test::onOneThreadAndMany([&] { return measurePointSpread(v, 0, 64); });
  EXPECT_EQ(one.sigma, many.sigma);
  EXPECT_EQ(one.axis, many.axis);
  EXPECT_EQ(one.edges, many.edges);
}

// A volume too thin to measure, a flat one and one with non-finite voxels: no spread, no crash.
TEST(PointSpread, DegenerateVolumesAreNotMeasured) {
  Geometry g;
  g.dims = {16, 16, 16};
  Volume flat(g, VoxelType::UInt8);
  std::memset(flat.mutableBytes(), 7, flat.byteSize());
  EXPECT_FALSE(measurePointSpread(flat, 0, 16).measured());
  EXPECT_FALSE(measurePointSpread(flat, 0, 3).measured());
  PhantomOptions p;
  p.type = VoxelType::Float32;
  Volume v = makePhantom(p);
  const PointSpread clean = measurePointSpread(v, 0, 64);
  v.data<float>()[v.dims().index(5, 5, 5)] = std::numeric_limits<float>::quiet_NaN();  // in air, far from the edges
  const PointSpread withNan = measurePointSpread(v, 0, 64);
  EXPECT_TRUE(withNan.measured());
  EXPECT_NEAR(withNan.sigma, clean.sigma, 0.05);
  v.data<float>()[v.dims().index(32, 32, 32)] = std::numeric_limits<float>::infinity();
  const PointSpread s = measurePointSpread(v, 0, 64);
  EXPECT_TRUE(s.sigma == 0 || s.measured());
}

}  // namespace
}  // namespace lhvis
