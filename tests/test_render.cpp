// The CPU ray caster against known answers: the emission-absorption model for compositing, a
// direct maximum for MIP, exact invariance under early ray termination and empty-space skipping,
// physical spacing and direction matrices, thread-count independence, and the shading formula.
#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "analysis/derivatives.hpp"
#include "core/parallel.hpp"
#include "core/phantom.hpp"
#include "render/renderer.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

// --- helpers -------------------------------------------------------------------------------------

TransferFunction1D constantTf(Color4 c) {
  TransferFunction1D tf;
  tf.points = {{-1e6, c}, {1e6, c}};
  return tf;
}

// Orthographic view along +z (eye on the -z side) whose pixel (px, py) looks down the voxel column
// (px, py): right is +x, down is +y, and the view is exactly nx by ny voxels (expects equal x and y
// spacing and an image of nx x ny pixels).
OrbitCamera orthoAlongZ(const Geometry& g) {
  OrbitCamera c;
  c.projection = Projection::Orthographic;
  c.front = {0, 0, -1};
  c.up = {0, -1, 0};
  c.orthoHeight = static_cast<double>(g.dims.y) * g.spacing.y;
  return c;
}

RenderOptions optionsFor(int w, int h) {
  RenderOptions o;
  o.width = w;
  o.height = h;
  o.keepFloatPixels = true;
  return o;
}

int maxAbsDiff(const Image8& a, const Image8& b) {
  EXPECT_EQ(a.pixels.size(), b.pixels.size());
  int m = 0;
  for (std::size_t i = 0; i < a.pixels.size() && i < b.pixels.size(); ++i)
    m = std::max(m, std::abs(int(a.pixels[i]) - int(b.pixels[i])));
  return m;
}

// The nested-spheres phantom with a TF that hides air, shows tissue faintly and bone strongly.
// Tissue at 0.15 per voxel leaves rays through the whole tissue sphere (about 30 voxels) below
// the termination opacity; the acceleration test uses a denser one.
PhantomOptions nestedOptions(int n) {
  PhantomOptions p;
  p.dims = {n, n, n};
  return p;
}
TransferFunction1D phantomTf() {
  TransferFunction1D tf;  // uint8 phantom: air 20, tissue 100, bone 200
  tf.points = {{0, {0, 0, 0, 0}}, {60, {0, 0, 0, 0}}, {100, {1, 0.6f, 0.3f, 0.15f}}, {150, {1, 0.6f, 0.3f, 0.15f}},
               {200, {1, 1, 1, 0.9f}}, {255, {1, 1, 1, 0.9f}}};
  return tf;
}

// --- emission-absorption --------------------------------------------------------------------------

// A homogeneous box of thickness d along the ray with opacity a per reference step (one voxel of
// the smallest spacing s) absorbs kappa = -ln(1 - a) / s per mm: alpha = 1 - exp(-kappa d). The
// thickness here, 41 * 0.7 mm = 47.83 reference steps, is a multiple of no step, so the partial
// last segment's correction matters. 1% is the bound; the march is exact for a
// homogeneous medium, so the actual error is float rounding (~1e-5).
TEST(RenderCompositing, HomogeneousBoxGivesTheEmissionAbsorptionAlpha) {
  const Volume v = test::floatField({8, 8, 42}, {0.6, 0.6, 0.7}, [](auto, auto, auto) { return 100.0f; });
  const RenderScene scene(v);
  const float a = 0.05f;
  const TransferFunction tf = constantTf({0.2f, 0.6f, 1.0f, a});
  const double kappa = -std::log(1.0 - a) / 0.6, d = 41 * 0.7;
  const double expected = 1 - std::exp(-kappa * d);
  for (double step : {0.25, 0.5, 1.0}) {
    RenderOptions o = optionsFor(8, 8);
    o.step = step;
    o.shading = false;
    o.background = {0, 0, 0, 0};
    const RenderResult r = render(scene, orthoAlongZ(v.geometry()), tf, o);
    const Color4 c = r.pixels[4 * 8 + 4];
    EXPECT_NEAR(c.a, expected, 0.01 * expected) << "step " << step;
    // Straight colour of a medium of one colour is that colour.
    EXPECT_NEAR(c.r, 0.2f, 1e-4) << "step " << step;
    EXPECT_NEAR(c.b, 1.0f, 1e-4) << "step " << step;
  }
}

// A slab of 200 between voxels z = 10 and 29 in air (0); the TF ramps from transparent at 90 to a
// at 110, symmetric about the value half way up the edge, which trilinear interpolation puts half
// a voxel outside the outer slab voxels: the slab is 20 voxels thick. Samples land on the voxel
// planes for these steps, so the half-opaque edge samples stand for half steps each.
TEST(RenderCompositing, EmbeddedSlabGivesTheEmissionAbsorptionAlphaForEveryStep) {
  Geometry g;
  g.dims = {16, 16, 40};
  Volume v(g, VoxelType::UInt8);
  uint8_t* p = v.data<uint8_t>();
  for (int64_t k = 10; k <= 29; ++k)
    for (int64_t j = 0; j < 16; ++j)
      for (int64_t i = 0; i < 16; ++i) p[g.dims.index(i, j, k)] = 200;
  const RenderScene scene(v);
  const float a = 0.04f;
  TransferFunction1D tf;
  tf.points = {{0, {1, 1, 1, 0}}, {90, {1, 1, 1, 0}}, {110, {1, 1, 1, a}}, {255, {1, 1, 1, a}}};
  const double expected = 1 - std::pow(1.0 - a, 20.0);
  for (double step : {0.25, 0.5, 1.0}) {
    RenderOptions o = optionsFor(16, 16);
    o.step = step;
    o.shading = false;
    o.background = {0, 0, 0, 0};
    o.lutSize1D = 4096;
    const RenderResult r = render(scene, orthoAlongZ(v.geometry()), tf, o);
    const double alpha = r.pixels[8 * 16 + 8].a;
    EXPECT_NEAR(alpha, expected, 0.01 * expected) << "step " << step;
  }
}

TEST(RenderCompositing, BackToFrontEqualsFrontToBack) {
  const Volume v = makePhantom(nestedOptions(40));
  const GradientField g = computeGradient(v, DerivativeOptions{});
  const RenderScene scene(v, &g);
  RenderOptions o = optionsFor(48, 48);
  o.earlyRayTermination = false;
  const RenderResult ftb = render(scene, OrbitCamera{}, TransferFunction{phantomTf()}, o);
  o.mode = CompositingMode::BackToFront;
  const RenderResult btf = render(scene, OrbitCamera{}, TransferFunction{phantomTf()}, o);
  // Eq. 1.2 and 1.3 are the same sum in another order: only float rounding differs.
  EXPECT_LE(maxAbsDiff(ftb.image, btf.image), 1);
  EXPECT_GT(ftb.stats.samples, 0);
}

// --- maximum intensity projection -----------------------------------------------------------------

// Along an axis with pixel centres on voxel columns and step 1, the samples are the voxels, so the
// MIP is the column maximum. A grey ramp TF maps it to (max - min) / range; the table's texel
// centres put at most half a texel (0.5 / 1024) of error on that, hence 1e-3.
TEST(RenderMip, AxisAlignedMipIsTheColumnMaximum) {
  std::mt19937 rng(7);
  Geometry g;
  g.dims = {12, 10, 9};
  Volume v(g, VoxelType::UInt8);
  for (int64_t i = 0; i < g.dims.count(); ++i) v.data<uint8_t>()[i] = static_cast<uint8_t>(rng() % 256);
  const RenderScene scene(v);
  const ValueRange r = v.range();
  TransferFunction1D grey;
  grey.points = {{r.min, {0, 0, 0, 1}}, {r.max, {1, 1, 1, 1}}};
  for (bool skipping : {false, true}) {
    RenderOptions o = optionsFor(12, 10);
    o.mode = CompositingMode::MaximumIntensity;
    o.step = 1;
    o.emptySpaceSkipping = skipping;
    const RenderResult res = render(scene, orthoAlongZ(g), grey, o);
    // Border columns lie on the box faces, where a ray may round to just outside; skip them.
    for (int y = 1; y < 9; ++y)
      for (int x = 1; x < 11; ++x) {
        double m = 0;
        for (int z = 0; z < 9; ++z) m = std::max(m, v.valueAt(x, y, z));
        EXPECT_NEAR(res.pixels[static_cast<std::size_t>(y * 12 + x)].r, (m - r.min) / r.width(), 1e-3) << x << "," << y;
      }
  }
  // Along x (eye at -x, up +z): pixel (px, py) sees the row y = ny - 1 - px, z = nz - 1 - py.
  OrbitCamera cx;
  cx.projection = Projection::Orthographic;
  cx.front = {-1, 0, 0};
  cx.up = {0, 0, 1};
  cx.orthoHeight = 9;
  RenderOptions o = optionsFor(10, 9);
  o.mode = CompositingMode::MaximumIntensity;
  o.step = 1;
  const RenderResult res = render(scene, cx, grey, o);
  for (int py = 1; py < 8; ++py)
    for (int px = 1; px < 9; ++px) {
      double m = 0;
      for (int x = 0; x < 12; ++x) m = std::max(m, v.valueAt(x, 9 - px, 8 - py));
      EXPECT_NEAR(res.pixels[static_cast<std::size_t>(py * 10 + px)].r, (m - r.min) / r.width(), 1e-3) << px << "," << py;
    }
}

TEST(RenderMip, SkippingBricksThatCannotWinChangesNothing) {
  // A dim volume behind a bright slab facing the camera (anterior, y small): once a ray has crossed
  // the slab no brick behind it can beat its maximum.
  const Volume v = test::floatField({48, 48, 48}, {1, 1, 1}, [](int64_t i, int64_t j, int64_t k) {
    return static_cast<float>(10 + (j >= 3 && j <= 8 ? 200 : 0) + (i + j + k) % 7);
  });
  const RenderScene scene(v);
  TransferFunction1D grey;
  grey.points = {{10, {0, 0, 0, 1}}, {216, {1, 1, 1, 1}}};
  RenderOptions o = optionsFor(64, 64);
  o.mode = CompositingMode::MaximumIntensity;
  o.emptySpaceSkipping = false;
  const RenderResult full = render(scene, OrbitCamera{}, grey, o);
  o.emptySpaceSkipping = true;
  const RenderResult skip = render(scene, OrbitCamera{}, grey, o);
  EXPECT_EQ(maxAbsDiff(full.image, skip.image), 0);
  EXPECT_LT(skip.stats.samples, full.stats.samples / 2) << skip.stats.samples << " of " << full.stats.samples;
}

// --- acceleration without changing the picture -----------------------------------------------------

// Early termination stops at opacity 0.998, so what is left can change a channel by at most 0.002
// (half a level); skipping passes over samples the TF gives zero opacity. Either may change no
// pixel by more than 1/255, and each must cut the samples taken.
TEST(RenderAcceleration, EarlyTerminationAndSkippingKeepThePictureAndCutTheWork) {
  const Volume v = makePhantom(nestedOptions(48));
  const GradientField g = computeGradient(v, DerivativeOptions{});
  const RenderScene scene(v, &g);
  TransferFunction1D dense = phantomTf();
  dense.points[2].color.a = dense.points[3].color.a = 0.6f;  // rays through tissue reach 0.998 after ~7 voxels
  const TransferFunction tf = dense;
  RenderOptions o = optionsFor(64, 64);
  o.earlyRayTermination = false;
  o.emptySpaceSkipping = false;
  const RenderResult plain = render(scene, OrbitCamera{}, tf, o);
  o.earlyRayTermination = true;
  const RenderResult ert = render(scene, OrbitCamera{}, tf, o);
  o.earlyRayTermination = false;
  o.emptySpaceSkipping = true;
  const RenderResult ess = render(scene, OrbitCamera{}, tf, o);
  o.earlyRayTermination = true;
  const RenderResult both = render(scene, OrbitCamera{}, tf, o);

  EXPECT_LE(maxAbsDiff(plain.image, ert.image), 1);
  EXPECT_LE(maxAbsDiff(plain.image, ess.image), 1);
  EXPECT_LE(maxAbsDiff(plain.image, both.image), 1);
  EXPECT_GT(ert.stats.raysTerminated, 0);
  EXPECT_GT(ess.stats.bricksEmpty, 0);
  // Rays through the tissue sphere stop part way; air is most of every ray. Measured: 79% of the
  // samples with termination, 32% with skipping, 17% with both; the bounds leave a margin.
  EXPECT_LT(ert.stats.samples, plain.stats.samples * 85 / 100) << ert.stats.samples << " of " << plain.stats.samples;
  EXPECT_LT(ess.stats.samples, plain.stats.samples / 2) << ess.stats.samples << " of " << plain.stats.samples;
  EXPECT_LT(both.stats.samples, std::min(ert.stats.samples, ess.stats.samples));
  EXPECT_EQ(plain.stats.samplesSkipped, 0);
}

TEST(RenderAcceleration, ResultsAreIdenticalForAnyThreadCount) {
  const Volume v = makePhantom(nestedOptions(40));
  const RenderScene scene(v);
  RenderOptions o = optionsFor(50, 38);  // tiles that do not divide the image
  o.tileSize = 8;
  const auto [one, two] = test::onOneThreadAndMany([&] { return render(scene, OrbitCamera{}, TransferFunction{phantomTf()}, o); }, 2);
  EXPECT_EQ(one.image.pixels, two.image.pixels);
  EXPECT_EQ(one.stats.samples, two.stats.samples);
  EXPECT_EQ(one.stats.leaps, two.stats.leaps);
}

// --- geometry ---------------------------------------------------------------------------------------

// Nested spheres with 1 x 1 x 2.5 mm voxels are round in millimetres; seen from the front the
// outer sphere (radius 0.36 * 64 mm) must be a disc of diameter 46.08 mm = 92.2 pixels at 0.5 mm
// per pixel, as wide as high. +-3 pixels allows for the blurred edge and pixel rounding on both
// sides; ignoring the z spacing would make it 37 pixels high.
TEST(RenderGeometry, AnisotropicVoxelsAreNotSquashed) {
  PhantomOptions p;
  p.dims = {64, 64, 26};
  p.spacing = {1, 1, 2.5};
  const Volume v = makePhantom(p);
  const RenderScene scene(v);
  TransferFunction1D tf;  // opaque above the air/tissue midpoint 60
  tf.points = {{0, {1, 1, 1, 0}}, {59, {1, 1, 1, 0}}, {61, {1, 1, 1, 1}}, {255, {1, 1, 1, 1}}};
  OrbitCamera c;
  c.projection = Projection::Orthographic;
  c.orthoHeight = 80;
  RenderOptions o = optionsFor(160, 160);
  o.shading = false;
  const RenderResult r = render(scene, c, tf, o);
  auto opaque = [&](int x, int y) { return r.pixels[static_cast<std::size_t>(y * 160 + x)].r > 0.5f; };
  int width = 0, height = 0;
  for (int i = 0; i < 160; ++i) {
    width += opaque(i, 80);
    height += opaque(80, i);
  }
  EXPECT_NEAR(width, 92.2, 3);
  EXPECT_NEAR(height, 92.2, 3);
}

// The same object stored with a flipped or permuted grid (direction matrix and origin adjusted so
// every voxel keeps its world position) must give the same picture; float rounding of positions
// in the other grid may move an 8-bit channel by a level or two.
TEST(RenderGeometry, DirectionMatrixIsHonoured) {
  PhantomOptions p;
  p.kind = PhantomKind::Junction;
  p.dims = {24, 20, 16};
  p.spacing = {1.0, 1.2, 1.5};
  const Volume a = makePhantom(p);
  const Geometry ga = a.geometry();
  // b: i flipped.  c: i and j swapped.
  Geometry gb = ga;
  gb.direction.setColumn(0, {-1, 0, 0});
  gb.origin = ga.origin + Vec3d{(ga.dims.x - 1) * ga.spacing.x, 0, 0};
  Volume b(gb, VoxelType::UInt8);
  Geometry gc = ga;
  gc.dims = {ga.dims.y, ga.dims.x, ga.dims.z};
  gc.spacing = {ga.spacing.y, ga.spacing.x, ga.spacing.z};
  gc.direction.setColumn(0, {0, 1, 0});
  gc.direction.setColumn(1, {1, 0, 0});
  Volume c(gc, VoxelType::UInt8);
  for (int64_t k = 0; k < ga.dims.z; ++k)
    for (int64_t j = 0; j < ga.dims.y; ++j)
      for (int64_t i = 0; i < ga.dims.x; ++i) {
        const uint8_t val = a.data<uint8_t>()[ga.dims.index(i, j, k)];
        b.data<uint8_t>()[gb.dims.index(ga.dims.x - 1 - i, j, k)] = val;
        c.data<uint8_t>()[gc.dims.index(j, i, k)] = val;
      }
  TransferFunction1D tf;
  tf.points = {{0, {0, 0, 0, 0}}, {60, {0, 0, 0, 0}}, {100, {0.2f, 0.8f, 0.3f, 0.3f}}, {200, {1, 0.9f, 0.8f, 0.9f}}};
  RenderOptions o = optionsFor(48, 48);
  o.onTheFlyGradient = true;
  OrbitCamera cam;
  cam.azimuthDeg = 35;
  cam.elevationDeg = 25;
  const RenderScene sa(a), sb(b), sc(c);
  const RenderResult ra = render(sa, cam, TransferFunction{tf}, o);
  const RenderResult rb = render(sb, cam, TransferFunction{tf}, o);
  const RenderResult rc = render(sc, cam, TransferFunction{tf}, o);
  EXPECT_LE(maxAbsDiff(ra.image, rb.image), 2);
  EXPECT_LE(maxAbsDiff(ra.image, rc.image), 2);
  // The picture is not symmetric: ignoring the matrix would show it mirrored, far more than 2 levels off.
  OrbitCamera opposite = cam;
  opposite.azimuthDeg += 180;
  EXPECT_GT(maxAbsDiff(ra.image, render(sa, opposite, TransferFunction{tf}, o).image), 50);
}

TEST(RenderCamera, DefaultFrameFitsTheBoundingSphere) {
  Geometry g;
  g.dims = {101, 51, 21};  // box 100 x 50 x 20 mm
  const CameraFrame c = resolveCamera(OrbitCamera{}, g, 200, 100);
  const double r = 0.5 * std::sqrt(100.0 * 100 + 50 * 50 + 20 * 20);
  // The narrower (vertical) half angle of 15 degrees: distance r / sin(15 deg) from the centre (50, 25, 10).
  const double d = r / std::sin(15 * std::numbers::pi / 180);
  EXPECT_NEAR(c.eye.x, 50, 1e-3);
  EXPECT_NEAR(c.eye.y, 25 - d, 1e-3);  // anterior (-y) by default
  EXPECT_NEAR(c.eye.z, 10, 1e-3);
  EXPECT_NEAR(c.forward.y, 1, 1e-6);
  EXPECT_NEAR(c.right.x, 1, 1e-6);  // the patient's left on the right of the picture
  EXPECT_NEAR(c.up.z, 1, 1e-6);
  EXPECT_NEAR(c.tanHalfY, std::tan(15 * std::numbers::pi / 180), 1e-6);
  EXPECT_NEAR(c.tanHalfX, 2 * c.tanHalfY, 1e-6);
  // Azimuth 90: the eye moves to the viewer's right (+x); elevation 90 looks down from +z.
  OrbitCamera turned;
  turned.azimuthDeg = 90;
  EXPECT_NEAR(resolveCamera(turned, g, 200, 100).forward.x, -1, 1e-6);
  turned.azimuthDeg = 0;
  turned.elevationDeg = 90;
  EXPECT_NEAR(resolveCamera(turned, g, 200, 100).forward.z, -1, 1e-6);
  // Positive roll turns the picture counter-clockwise: the camera's up tilts toward its right.
  turned.elevationDeg = 0;
  turned.rollDeg = 90;
  EXPECT_NEAR(resolveCamera(turned, g, 200, 100).up.x, 1, 1e-6);
  OrbitCamera bad;
  bad.zoom = 0;
  EXPECT_THROW(resolveCamera(bad, g, 10, 10), InputError);
}

// --- the other transfer functions -------------------------------------------------------------------

// f = 5 x: |g| = 5 per mm everywhere (central differences are exact on a linear function, also at
// the border with point reflection), homogeneous along z. A 2D widget over |g| in [4, 6] applies to
// every sample, one over [6, 8] to none.
TEST(RenderTf2D, WidgetSelectsByGradientMagnitude) {
  const Volume v = test::floatField({20, 8, 30}, {1, 1, 1}, [](int64_t i, auto, auto) { return 5.0f * static_cast<float>(i); });
  const GradientField g = computeGradient(v, DerivativeOptions{});
  const RenderScene scene(v, &g);
  auto tfFor = [](double g0, double g1) {
    TransferFunction2D tf;
    tf.widgets.push_back({"", {{-10, g0}, {200, g0}, {200, g1}, {-10, g1}}, {1, 0.5f, 0, 0.1f}});
    return TransferFunction{tf};
  };
  OrbitCamera cam = orthoAlongZ(v.geometry());
  cam.orthoHeight = 8;
  RenderOptions o = optionsFor(20, 8);
  o.shading = false;
  o.step = 1;
  o.background = {0, 0, 0, 0};
  for (bool onTheFly : {false, true}) {
    o.onTheFlyGradient = onTheFly;
    const RenderResult in = render(scene, cam, tfFor(4, 6), o);
    EXPECT_NEAR(in.pixels[4 * 20 + 10].a, 1 - std::pow(0.9, 29), 1e-4) << onTheFly;
    const RenderResult out = render(scene, cam, tfFor(6, 8), o);
    EXPECT_EQ(out.pixels[4 * 20 + 10].a, 0.0f) << onTheFly;
  }
  // Skipping by the bricks' value and |g| ranges changes nothing: a widget over part of the values.
  TransferFunction2D part;
  part.widgets.push_back({"", {{20, 0}, {40, 0}, {40, 10}, {20, 10}}, {1, 1, 1, 0.2f}});
  o.onTheFlyGradient = false;
  o.emptySpaceSkipping = false;
  const RenderResult full = render(scene, cam, TransferFunction{part}, o);
  o.emptySpaceSkipping = true;
  const RenderResult skip = render(scene, cam, TransferFunction{part}, o);
  EXPECT_GT(skip.stats.bricksEmpty, 0);
  EXPECT_EQ(maxAbsDiff(full.image, skip.image), 0);
}

// A hand-built LH field on f = 5 x: L = f - 10, H = f + 10; every bin in one visible cluster of
// opacity 0.1. The gradient weight is |g| / reference = 5 / 10 = 0.5 with an explicit reference,
// and 1 with the 99th percentile (every voxel has |g| = 5); without weighting the plain opacity.
TEST(RenderLh, LookupAndGradientWeighting) {
  const Volume v = test::floatField({20, 8, 30}, {1, 1, 1}, [](int64_t i, auto, auto) { return 5.0f * static_cast<float>(i); });
  const GradientField g = computeGradient(v, DerivativeOptions{});
  LhField lh;
  lh.dims = v.dims();
  for (int64_t n = 0; n < v.voxelCount(); ++n) {
    const float f = v.data<float>()[n];
    lh.values.push_back({f - 10, f + 10});
  }
  const RenderScene scene(v, &g, &lh);
  LhTransferFunction tf;
  tf.grid = {16, 16, {-20, 120}, {-20, 120}};
  tf.binCluster.assign(256, 0);
  tf.clusters = {{0, "all", {0.2f, 0.4f, 0.6f, 0.1f}, true, std::nullopt, std::nullopt}};
  OrbitCamera cam = orthoAlongZ(v.geometry());
  cam.orthoHeight = 8;
  RenderOptions o = optionsFor(20, 8);
  o.shading = false;
  o.step = 1;
  o.background = {0, 0, 0, 0};
  const std::size_t centre = 4 * 20 + 10;
  tf.gradientWeighting = {true, 99, 10};
  EXPECT_NEAR(render(scene, cam, TransferFunction{tf}, o).pixels[centre].a, 1 - std::pow(0.95, 29), 1e-4);
  tf.gradientWeighting = {true, 99, 0};
  EXPECT_NEAR(render(scene, cam, TransferFunction{tf}, o).pixels[centre].a, 1 - std::pow(0.9, 29), 1e-4);
  tf.gradientWeighting.enabled = false;
  const RenderResult plain = render(scene, cam, TransferFunction{tf}, o);
  EXPECT_NEAR(plain.pixels[centre].a, 1 - std::pow(0.9, 29), 1e-4);
  EXPECT_NEAR(plain.pixels[centre].g, 0.4f, 1e-4);
  // Only bins with F_L < 30 visible: the bricks where f - 10 >= 30 everywhere are empty, and
  // skipping them changes nothing.
  for (int j = 0; j < 16; ++j)
    for (int i = 0; i < 16; ++i) tf.binCluster[static_cast<std::size_t>(i + 16 * j)] = -20 + (i + 0.5) * 140.0 / 16 < 30 ? 0 : -1;
  o.emptySpaceSkipping = false;
  const RenderResult full = render(scene, cam, TransferFunction{tf}, o);
  o.emptySpaceSkipping = true;
  const RenderResult skip = render(scene, cam, TransferFunction{tf}, o);
  EXPECT_GT(skip.stats.bricksEmpty, 0);
  EXPECT_EQ(maxAbsDiff(full.image, skip.image), 0);
  // Homogeneous material has |g| = 0: with weighting it disappears (thesis figure 4.10).
  const Volume flat = test::floatField({8, 8, 8}, {1, 1, 1}, [](auto, auto, auto) { return 50.0f; });
  LhField flatLh;
  flatLh.dims = flat.dims();
  flatLh.values.assign(512, {50, 50});
  const RenderScene flatScene(flat, nullptr, &flatLh);
  tf.binCluster.assign(256, 0);
  tf.gradientWeighting = {true, 99, 1};
  RenderOptions fo = optionsFor(8, 8);
  fo.background = {0, 0, 0, 0};
  EXPECT_EQ(render(flatScene, orthoAlongZ(flat.geometry()), TransferFunction{tf}, fo).pixels[36].a, 0.0f);
}

TEST(RenderLh, NeedsLhValuesOfTheRightKind) {
  const Volume v = test::floatField({8, 8, 8}, {1, 1, 1}, [](auto, auto, auto) { return 1.0f; });
  LhTransferFunction tf;
  tf.grid = {4, 4, {0, 2}, {0, 2}};
  tf.binCluster.assign(16, -1);
  const RenderScene noLh(v);
  EXPECT_THROW(render(noLh, OrbitCamera{}, TransferFunction{tf}, optionsFor(8, 8)), InputError);
  LhField lh;
  lh.dims = v.dims();
  lh.values.assign(512, {1, 1});
  const RenderScene standard(v, nullptr, &lh);
  tf.histogram = LhHistogramKind::Mirrored;
  EXPECT_THROW(render(standard, OrbitCamera{}, TransferFunction{tf}, optionsFor(8, 8)), InputError);
}

// --- shading ----------------------------------------------------------------------------------------

TEST(RenderShading, BlinnPhongKnownValues) {
  const Material m{0.2f, 0.7f, 0.3f, 24};
  const Vec3f c{0.5f, 0.25f, 1.0f};
  // Light and eye along the normal: k = ka + kd = 0.9, highlight 0.3.
  ShadingFrame f{{1, 0, 0}, {1, 0, 0}, {1, 0, 0}};
  const Vec3f head = shadeBlinnPhong(c, {-3, 0, 0}, f, m, 0);
  EXPECT_NEAR(head.x, 0.5f * 0.9f + 0.3f, 1e-6);
  EXPECT_NEAR(head.z, 1.0f, 1e-6);  // clamped
  // Light at 60 degrees to the normal, eye on it: diffuse cos 60 = 0.5, halfway at 30 degrees.
  const float c60 = 0.5f, s60 = std::sqrt(3.0f) / 2;
  const Vec3f l{c60, s60, 0};
  const Vec3f h = normalize(l + Vec3f{1, 0, 0});
  f = {l, {1, 0, 0}, h};
  const Vec3f side = shadeBlinnPhong(c, {-1, 0, 0}, f, m, 0);
  const float spec = 0.3f * std::pow(std::cos(static_cast<float>(std::numbers::pi) / 6), 24.0f);
  EXPECT_NEAR(side.y, 0.25f * (0.2f + 0.7f * 0.5f) + spec, 1e-5);
  // Two-sided: the opposite gradient is flipped toward the eye and lit the same.
  const Vec3f back = shadeBlinnPhong(c, {1, 0, 0}, f, m, 0);
  EXPECT_NEAR(back.y, side.y, 1e-6);
  // No gradient: ambient + diffuse as if facing the light.
  const Vec3f flat = shadeBlinnPhong(c, {0, 0, 0}, f, m, 1e-12f);
  EXPECT_NEAR(flat.x, 0.5f * 0.9f, 1e-6);
  // Repeated squaring agrees with pow; a fractional exponent falls back to pow.
  EXPECT_NEAR(specularPower(0.93f, 24), std::pow(0.93f, 24.0f), 1e-6);
  EXPECT_NEAR(specularPower(0.93f, 7.5f), std::pow(0.93f, 7.5f), 1e-7);
}

TEST(RenderOptionsCheck, BadOptionsAreInputErrors) {
  const Volume v = test::floatField({4, 4, 4}, {1, 1, 1}, [](auto, auto, auto) { return 1.0f; });
  const RenderScene scene(v);
  RenderOptions o = optionsFor(4, 4);
  o.step = 0;
  EXPECT_THROW(render(scene, OrbitCamera{}, TransferFunction{constantTf({1, 1, 1, 1})}, o), InputError);
  o = optionsFor(0, 4);
  EXPECT_THROW(render(scene, OrbitCamera{}, TransferFunction{constantTf({1, 1, 1, 1})}, o), InputError);
  Geometry thin;
  thin.dims = {4, 4, 1};
  EXPECT_THROW(RenderScene(Volume(thin, VoxelType::UInt8)), InputError);
}

}  // namespace
}  // namespace lhvis
