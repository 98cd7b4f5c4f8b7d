// Per-label styles in the CPU ray caster against known answers: without styles (or with styles
// that change nothing) the picture keeps every bit; hiding one of two balls of one material gives
// exactly the picture of a scene where that ball is made transparent another way; an override
// colour recolours one ball only; an opacity factor on a slab gives the emission-absorption
// closed form; the nearest-voxel rule between voxels; bad label volumes and styles are input
// errors.
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <span>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "analysis/components.hpp"
#include "analysis/derivatives.hpp"
#include "analysis/lh.hpp"
#include "core/error.hpp"
#include "core/parallel.hpp"
#include "core/phantom.hpp"
#include "render/cpu_sampler.hpp"
#include "render/ray_kernel.hpp"
#include "render/renderer.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

// --- the two balls --------------------------------------------------------------------------------

// PhantomKind::TwoBalls without noise: air 20, two bone balls (200) of radius 10.8 at x = 29.5
// and 65.5, y = z = 35.5. A ball's label covers every voxel that is not plain air (a value, F_L or
// F_H other than 20: the ball, its blurred edge and the voxels whose LH paths reach it) and one
// voxel more around them (26-neighbours), so that every trilinear cell with a corner off plain
// air near a ball has all its corners, the nearest voxel included, in that ball's label. The two
// regions stay apart (the balls' surfaces are 14.4 voxels apart), so the 26-connected split gives
// one label per ball, as the classification's split does. Without noise the value range is
// exactly [20, 200], also with one ball removed, so a scene without it has the same tables and
// thresholds.
struct TwoBalls {
  PhantomOptions options;
  Volume volume;
  GradientField gradient;
  LhField lh;
  std::vector<uint16_t> labels;
  uint16_t left = 0, right = 0;  // the labels of the ball at x < 47.5 and of the one at x > 47.5
  int components = 0;
  double air = 0;

  static PhantomOptions phantom() {
    PhantomOptions p;
    p.kind = PhantomKind::TwoBalls;
    p.dims = {96, 72, 72};
    p.noiseFraction = 0;
    return p;
  }
  TwoBalls()
      : options(phantom()),
        volume(makePhantom(options)),
        gradient(computeGradient(volume, DerivativeOptions{})),
        lh(computeLh(volume, gradient, LhOptions{})) {
    air = phantomMaterials(options)[0].value;
    const Dims n = volume.dims();
    const float a = static_cast<float>(air);
    auto plainAir = [&](int64_t v) {
      const LhSample s = lh.values[static_cast<std::size_t>(v)];
      return volume.data<uint8_t>()[v] == a && s.low == a && s.high == a;
    };
    std::vector<uint16_t> mask(static_cast<std::size_t>(n.count()), 0);
    for (int64_t k = 0; k < n.z; ++k)
      for (int64_t j = 0; j < n.y; ++j)
        for (int64_t i = 0; i < n.x; ++i) {
          if (plainAir(n.index(i, j, k))) continue;
          for (int64_t c = std::max<int64_t>(k - 1, 0); c <= std::min(k + 1, n.z - 1); ++c)
            for (int64_t b = std::max<int64_t>(j - 1, 0); b <= std::min(j + 1, n.y - 1); ++b)
              for (int64_t d = std::max<int64_t>(i - 1, 0); d <= std::min(i + 1, n.x - 1); ++d)
                mask[static_cast<std::size_t>(n.index(d, b, c))] = 1;
        }
    ComponentLabels c = splitComponents(n, mask);
    components = static_cast<int>(c.voxelCount.size()) - 1;
    labels = std::move(c.labels);
    left = labels[static_cast<std::size_t>(n.index(29, 35, 35))];
    right = labels[static_cast<std::size_t>(n.index(66, 35, 35))];
  }
  uint16_t labelAt(int64_t v) const { return labels[static_cast<std::size_t>(v)]; }
};

const TwoBalls& twoBalls() {
  static const TwoBalls b;
  return b;
}

TransferFunction1D boneTf() {  // air hidden, the blurred edge rising to opaque bone
  TransferFunction1D tf;
  tf.points = {{0, {0, 0, 0, 0}},
               {60, {0.3f, 0.2f, 0.9f, 0}},
               {120, {0.9f, 0.6f, 0.3f, 0.25f}},
               {200, {1, 0.95f, 0.9f, 0.7f}},
               {255, {1, 0.95f, 0.9f, 0.7f}}};
  return tf;
}

// Everything above 60 (the edge and the bone) at any |g|: the 2D kind's table, with air hidden.
TransferFunction2D boneTf2D() {
  TransferFunction2D tf;
  tf.widgets.push_back({"bone", {{60, -1}, {260, -1}, {260, 1e4}, {60, 1e4}}, {0.8f, 0.7f, 0.5f, 0.3f}});
  return tf;
}

// The air|bone boundary (F_L below 60, F_H above 120) in one visible cluster, |g|-weighted (the
// 99th percentile); air (20, 20) and bone (200, 200) have no cluster.
LhTransferFunction boundaryLhTf() {
  LhTransferFunction tf;
  tf.grid = {64, 64, {0, 255}, {0, 255}};
  tf.binCluster.assign(64 * 64, -1);
  for (int j = 0; j < 64; ++j)
    for (int i = 0; i < 64; ++i) {
      const double l = (i + 0.5) * 255.0 / 64, h = (j + 0.5) * 255.0 / 64;
      if (l < 60 && h > 120) tf.binCluster[static_cast<std::size_t>(i + 64 * j)] = 0;
    }
  tf.clusters = {{0, "air|bone", {0.9f, 0.6f, 0.3f, 0.6f}, true, std::nullopt, std::nullopt}};
  return tf;
}

OrbitCamera obliqueCamera() {
  OrbitCamera c;
  c.azimuthDeg = 25;
  c.elevationDeg = 20;
  c.zoom = 1.6;  // the balls fill more pixels; both stay in view
  return c;
}

// Orthographic view along +z whose pixel (px, py) looks down voxel column (px, py) (as in
// test_render.cpp; expects an image of nx x ny pixels and equal x and y spacing).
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

int differingPixels(const RenderResult& a, const RenderResult& b) {
  int n = 0;
  for (std::size_t i = 0; i < a.pixels.size() && i < b.pixels.size(); ++i) n += !(a.pixels[i] == b.pixels[i]);
  return n;
}

LabelStyleTable hiding(uint16_t label) {
  LabelStyleTable t;
  t.styles.resize(static_cast<std::size_t>(label) + 1);
  t.styles[label].visible = false;
  return t;
}

RenderResult renderStyled(const RenderScene& scene, const OrbitCamera& cam, const TransferFunction& tf,
                          const RenderOptions& o, const LabelStyleTable& styles) {
  PreparedTf p = prepareTransferFunction(scene, tf, o);
  setLabelStyles(p, styles);
  return render(scene, cam, p, o);
}

// --- neutral styles change nothing ---------------------------------------------------------------

// No label volume, a label volume without styles, an all-default table (which setLabelStyles
// drops) and a table that hides only a label no voxel has (which keeps the label step on, so every
// sample looks up its label and the neutral style) must all give the plain picture, bit for bit,
// for every kind of transfer function: the neutral style multiplies by 1 and keeps the colour,
// which changes no float.
TEST(RenderLabels, NeutralStylesKeepEveryBit) {
  const TwoBalls& b = twoBalls();
  const RenderScene plainScene(b.volume, &b.gradient, &b.lh);
  RenderScene scene(b.volume, &b.gradient, &b.lh);
  scene.setLabels(b.volume.dims(), b.labels);
  LabelStyleTable defaults;
  defaults.styles.resize(3);
  const LabelStyleTable unused = hiding(7);
  for (const TransferFunction& tf :
       {TransferFunction{boneTf()}, TransferFunction{boneTf2D()}, TransferFunction{boundaryLhTf()}})
    for (CompositingMode mode :
         {CompositingMode::FrontToBack, CompositingMode::BackToFront, CompositingMode::MaximumIntensity}) {
      RenderOptions o = optionsFor(96, 80);
      o.mode = mode;
      const RenderResult plain = render(plainScene, obliqueCamera(), tf, o);
      ASSERT_GT(plain.stats.samples, 0);
      PreparedTf p = prepareTransferFunction(scene, tf, o);
      const RenderResult noStyles = render(scene, obliqueCamera(), p, o);
      setLabelStyles(p, defaults);
      EXPECT_TRUE(p.labelStyles.empty());
      const RenderResult allDefault = render(scene, obliqueCamera(), p, o);
      setLabelStyles(p, unused);
      ASSERT_EQ(p.labelStyles.size(), 8u);
      const CameraFrame cam = resolveCamera(obliqueCamera(), b.volume.geometry(), o.width, o.height);
      ASSERT_EQ(makeFrameParams(scene, cam, p, o).labels, 1);
      const RenderResult lookedUp = render(scene, obliqueCamera(), p, o);
      const std::string where = std::string(toString(kindOf(tf))) + ", mode " + std::to_string(static_cast<int>(mode));
      EXPECT_EQ(plain.pixels, noStyles.pixels) << where;
      EXPECT_EQ(plain.pixels, allDefault.pixels) << where;
      EXPECT_EQ(plain.pixels, lookedUp.pixels) << where;
      EXPECT_EQ(plain.image.pixels, lookedUp.image.pixels) << where;
      EXPECT_EQ(plain.stats.samples, lookedUp.stats.samples) << where;
    }
}

// --- hiding one object ---------------------------------------------------------------------------

// Hiding the left ball's label against a scene in which the left ball is made transparent another
// way: its voxels set to air (the 1D and 2D functions) or its LH values set to (air, air) (the LH
// function, whose air bin is empty); same gradient field. Every sample whose nearest voxel has the
// left label is transparent in both; every other sample reads the same values in both, except
// where its cell reaches into the left label's margin, which is air in both (blurred intensity
// within 0.05 of air rounds to 20), and transparent. So the two pictures must be identical,
// bit for bit, in every compositing mode, with and without empty-space skipping (the reference's
// brick maps differ; skipping changes no pixel), and for 1 and 2 threads. MIP picks its sample
// before classifying it, so it is compared on a view where no ray meets both balls (their
// centres lie 36 mm apart along x, and the view direction's part across x keeps every ray through
// one ball 33 mm from the other's centre, more than 2 radii).
TEST(RenderLabels, HidingOneBallLeavesExactlyTheOther) {
  const TwoBalls& b = twoBalls();
  ASSERT_EQ(b.components, 2);
  ASSERT_NE(b.left, 0);
  ASSERT_NE(b.right, 0);
  ASSERT_NE(b.left, b.right);
  RenderScene scene(b.volume, &b.gradient, &b.lh);
  scene.setLabels(b.volume.dims(), b.labels);

  Volume withoutLeft = b.volume.clone();
  LhField lhWithoutLeft = b.lh;
  const float air = static_cast<float>(b.air);
  for (int64_t v = 0; v < b.volume.voxelCount(); ++v)
    if (b.labelAt(v) == b.left) {
      withoutLeft.data<uint8_t>()[v] = static_cast<uint8_t>(b.air);
      lhWithoutLeft.values[static_cast<std::size_t>(v)] = {air, air};
    }
  ASSERT_EQ(withoutLeft.range().min, b.volume.range().min);
  ASSERT_EQ(withoutLeft.range().max, b.volume.range().max);
  const RenderScene noLeftBall(withoutLeft, &b.gradient);
  const RenderScene noLeftLh(b.volume, &b.gradient, &lhWithoutLeft);

  for (const TransferFunction& tf :
       {TransferFunction{boneTf()}, TransferFunction{boneTf2D()}, TransferFunction{boundaryLhTf()}}) {
    const RenderScene& reference = kindOf(tf) == TfKind::Lh ? noLeftLh : noLeftBall;
    for (CompositingMode mode :
         {CompositingMode::FrontToBack, CompositingMode::BackToFront, CompositingMode::MaximumIntensity})
      for (bool skipping : {true, false}) {
        RenderOptions o = optionsFor(96, 80);
        o.mode = mode;
        o.emptySpaceSkipping = skipping;
        const std::string where = std::string(toString(kindOf(tf))) + ", mode " +
                                  std::to_string(static_cast<int>(mode)) + ", skipping " + std::to_string(skipping);
        const RenderResult expected = render(reference, obliqueCamera(), tf, o);
        const RenderResult hidden = renderStyled(scene, obliqueCamera(), tf, o, hiding(b.left));
        EXPECT_EQ(differingPixels(expected, hidden), 0) << where;
        EXPECT_TRUE(expected.image.pixels == hidden.image.pixels) << where;
        // The left ball was there before: hiding it changed a good part of the picture.
        const RenderResult shown = render(scene, obliqueCamera(), tf, o);
        EXPECT_GT(differingPixels(shown, hidden), 150) << where;
      }
    RenderOptions o = optionsFor(96, 80);
    o.tileSize = 8;
    const auto [one, two] = test::onOneThreadAndMany([&] { return renderStyled(scene, obliqueCamera(), tf, o, hiding(b.right)); }, 2);
    EXPECT_EQ(one.image.pixels, two.image.pixels);
  }
}

// --- recolouring one object ----------------------------------------------------------------------

// Looking down z, pixel column x sees only voxels of column x: columns 0..47 the left ball (or
// air), 48..95 the right one. The left label's override colour must give its pixels what a
// function of that colour everywhere (the same opacities) gives, shaded the same, and leave the
// right ball's pixels as the plain function draws them; both bit for bit. Without shading the
// left ball's straight colour is then the override colour itself (1e-6: one division by the
// accumulated opacity).
TEST(RenderLabels, OverrideColourRecoloursOneBallOnly) {
  const TwoBalls& b = twoBalls();
  RenderScene scene(b.volume, &b.gradient, &b.lh);
  scene.setLabels(b.volume.dims(), b.labels);
  const TransferFunction1D tf = boneTf();
  TransferFunction1D green = tf;
  for (TfPoint1D& p : green.points) p.color = {0, 1, 0, p.color.a};
  LabelStyleTable styles;
  styles.styles.resize(std::max(b.left, b.right) + 1u);
  styles.styles[b.left] = {true, 1.0f, true, {0, 1, 0}};
  const OrbitCamera cam = orthoAlongZ(b.volume.geometry());
  for (bool shading : {true, false}) {
    RenderOptions o = optionsFor(96, 72);
    o.shading = shading;
    o.background = {0, 0, 0, 0};
    const RenderResult plain = render(scene, cam, TransferFunction{tf}, o);
    const RenderResult allGreen = render(scene, cam, TransferFunction{green}, o);
    const RenderResult styled = renderStyled(scene, cam, TransferFunction{tf}, o, styles);
    int leftSeen = 0, rightSeen = 0, off = 0;
    for (int py = 0; py < 72; ++py)
      for (int px = 0; px < 96; ++px) {
        const std::size_t i = static_cast<std::size_t>(py * 96 + px);
        const Color4& want = px < 48 ? allGreen.pixels[i] : plain.pixels[i];
        off += !(styled.pixels[i] == want);
        if (plain.pixels[i].a > 0.05f) ++(px < 48 ? leftSeen : rightSeen);
        if (!shading && px < 48 && styled.pixels[i].a > 0.01f) {
          EXPECT_NEAR(styled.pixels[i].r, 0.0f, 1e-6f) << px << "," << py;
          EXPECT_NEAR(styled.pixels[i].g, 1.0f, 1e-6f) << px << "," << py;
          EXPECT_NEAR(styled.pixels[i].b, 0.0f, 1e-6f) << px << "," << py;
        }
      }
    EXPECT_EQ(off, 0) << "shading " << shading;
    EXPECT_GT(leftSeen, 250);  // each ball covers about pi 10.8^2 = 366 pixels
    EXPECT_GT(rightSeen, 250);
  }
}

// --- opacity factors against the emission-absorption model ---------------------------------------

// The embedded slab of test_render.cpp (200 between z = 10 and 29 in air, a TF ramping to a = 0.04
// per reference step: 20 voxels thick) with label 1 on x < 8 and label 2 on x >= 8; label 1's
// factor 0.5. Column x = 4 must absorb as a slab of opacity a / 2, 1 - (1 - a/2)^20, and column
// x = 12 as before, 1 - (1 - a)^20 (bit for bit as without labels). 1% as in test_render.cpp.
// Rays between voxel columns take the label of the nearest column.
TEST(RenderLabels, OpacityFactorGivesTheEmissionAbsorptionAlpha) {
  Geometry g;
  g.dims = {16, 16, 40};
  Volume v(g, VoxelType::UInt8);
  std::vector<uint16_t> labels(static_cast<std::size_t>(g.dims.count()));
  for (int64_t k = 0; k < 40; ++k)
    for (int64_t j = 0; j < 16; ++j)
      for (int64_t i = 0; i < 16; ++i) {
        if (k >= 10 && k <= 29) v.data<uint8_t>()[g.dims.index(i, j, k)] = 200;
        labels[static_cast<std::size_t>(g.dims.index(i, j, k))] = i < 8 ? 1 : 2;
      }
  RenderScene scene(v);
  scene.setLabels(g.dims, labels);
  const float a = 0.04f;
  TransferFunction1D tf;
  tf.points = {{0, {1, 1, 1, 0}}, {90, {1, 1, 1, 0}}, {110, {1, 1, 1, a}}, {255, {1, 1, 1, a}}};
  LabelStyleTable styles;
  styles.styles.resize(3);
  styles.styles[1].opacity = 0.5f;
  const double halved = 1 - std::pow(1.0 - a / 2, 20.0), full = 1 - std::pow(1.0 - a, 20.0);
  for (double step : {0.25, 0.5, 1.0}) {
    RenderOptions o = optionsFor(16, 16);
    o.step = step;
    o.shading = false;
    o.background = {0, 0, 0, 0};
    o.lutSize1D = 4096;
    const RenderResult plain = render(scene, orthoAlongZ(g), TransferFunction{tf}, o);
    const RenderResult r = renderStyled(scene, orthoAlongZ(g), TransferFunction{tf}, o, styles);
    EXPECT_NEAR(r.pixels[8 * 16 + 4].a, halved, 0.01 * halved) << "step " << step;
    EXPECT_NEAR(r.pixels[8 * 16 + 12].a, full, 0.01 * full) << "step " << step;
    EXPECT_EQ(r.pixels[8 * 16 + 12], plain.pixels[8 * 16 + 12]) << "step " << step;
    // With the view moved by 0.6 voxels along x, pixel 7's ray runs at x = 7.6, whose nearest
    // voxel is 8 (label 2: full opacity; its cell's lower corner 7 has label 1), and pixel 6's at
    // x = 6.6, nearest 7 (label 1: halved).
    OrbitCamera moved = orthoAlongZ(g);
    moved.lookAt = Vec3d{7.5 + 0.6, 7.5, 19.5};
    const RenderResult m = renderStyled(scene, moved, TransferFunction{tf}, o, styles);
    EXPECT_NEAR(m.pixels[8 * 16 + 7].a, full, 0.01 * full) << "step " << step;
    EXPECT_NEAR(m.pixels[8 * 16 + 6].a, halved, 0.01 * halved) << "step " << step;
  }
}

// The LH function of test_render.cpp's RenderLh test (f = 5 x, L = f - 10, H = f + 10, one
// cluster of opacity 0.1, |g| = 5 against a reference of 10: weight 0.5) with every voxel labelled
// 1 and factor 0.5: the per-step opacity is 0.1 x 0.5 x 0.5, and the 29 unit steps through the
// volume give 1 - 0.975^29 (1e-4 as there: float rounding of 29 compositing steps).
TEST(RenderLabels, OpacityFactorComesAfterTheGradientWeighting) {
  const Volume v =
      test::floatField({20, 8, 30}, {1, 1, 1}, [](int64_t i, auto, auto) { return 5.0f * static_cast<float>(i); });
  const GradientField g = computeGradient(v, DerivativeOptions{});
  LhField lh;
  lh.dims = v.dims();
  for (int64_t n = 0; n < v.voxelCount(); ++n) lh.values.push_back({v.data<float>()[n] - 10, v.data<float>()[n] + 10});
  RenderScene scene(v, &g, &lh);
  const std::vector<uint16_t> ones(static_cast<std::size_t>(v.voxelCount()), 1);
  scene.setLabels(v.dims(), ones);
  LhTransferFunction tf;
  tf.grid = {16, 16, {-20, 120}, {-20, 120}};
  tf.binCluster.assign(256, 0);
  tf.clusters = {{0, "all", {0.2f, 0.4f, 0.6f, 0.1f}, true, std::nullopt, std::nullopt}};
  tf.gradientWeighting = {true, 99, 10};
  LabelStyleTable styles;
  styles.styles.resize(2);
  styles.styles[1].opacity = 0.5f;
  OrbitCamera cam = orthoAlongZ(v.geometry());
  cam.orthoHeight = 8;
  RenderOptions o = optionsFor(20, 8);
  o.shading = false;
  o.step = 1;
  o.background = {0, 0, 0, 0};
  const RenderResult r = renderStyled(scene, cam, TransferFunction{tf}, o, styles);
  EXPECT_NEAR(r.pixels[4 * 20 + 10].a, 1 - std::pow(0.975, 29), 1e-4);
  EXPECT_NEAR(r.pixels[4 * 20 + 10].g, 0.4f, 1e-4);
}

// --- the sampler's label operations ---------------------------------------------------------------

// Labels are the voxels' own indices on a 5 x 4 x 3 grid, so the label read is the voxel chosen.
// Known answers at and between voxels, the tie going up, the float just below a half (where
// floor(x + 0.5) in float would round up), clamping outside the box and the last cell; then
// random positions against floor(x + 0.5) in double, which is exact for a float x, clamped.
TEST(RenderLabels, SamplerReadsTheNearestVoxelsLabel) {
  CpuSampler<uint8_t> s;
  s.dims = {5, 4, 3, 5, 20};
  std::vector<uint16_t> labels(60);
  for (int v = 0; v < 60; ++v) labels[static_cast<std::size_t>(v)] = static_cast<uint16_t>(v);
  s.data.labels = labels.data();
  auto at = [&](float x, float y, float z) { return s.label(s.locate({x, y, z})); };
  auto voxel = [](int i, int j, int k) { return static_cast<uint32_t>(i + 5 * j + 20 * k); };
  EXPECT_EQ(at(0, 0, 0), voxel(0, 0, 0));
  EXPECT_EQ(at(0.49f, 0.2f, 0.1f), voxel(0, 0, 0));
  EXPECT_EQ(at(0.5f, 0, 0), voxel(1, 0, 0));  // a tie goes up
  EXPECT_EQ(at(std::nextafter(0.5f, 0.0f), 0, 0), voxel(0, 0, 0));
  EXPECT_EQ(at(1.5f, 2.5f, 1.49f), voxel(2, 3, 1));
  EXPECT_EQ(at(3.2f, 1.7f, 0.6f), voxel(3, 2, 1));
  EXPECT_EQ(at(3.6f, 2.9f, 1.9f), voxel(4, 3, 2));  // the last cell: corner (3, 2, 1)
  EXPECT_EQ(at(4, 3, 2), voxel(4, 3, 2));
  EXPECT_EQ(at(-3, 10, 1.5f), voxel(0, 3, 2));  // clamped into the box
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1.0f, 6.0f);
  for (int n = 0; n < 2000; ++n) {
    const float x = u(rng), y = u(rng) * 0.7f, z = u(rng) * 0.5f;
    auto nearest = [](float c, int size) {
      return static_cast<int>(std::clamp(std::floor(static_cast<double>(c) + 0.5), 0.0, double(size - 1)));
    };
    EXPECT_EQ(at(x, y, z), voxel(nearest(x, 5), nearest(y, 4), nearest(z, 3))) << x << "," << y << "," << z;
  }
  // Styles: the table's texels, the neutral one beyond it.
  const Color4 texels[3] = {{-1, -1, -1, 1}, {0.5f, 0.25f, 1, 0.5f}, {-1, -1, -1, 0}};
  s.labelStyles = {texels, 3};
  EXPECT_EQ(s.labelStyle(1), texels[1]);
  EXPECT_EQ(s.labelStyle(2), texels[2]);
  EXPECT_EQ(s.labelStyle(3), kNeutralLabelTexel);
  EXPECT_EQ(s.labelStyle(65535), kNeutralLabelTexel);
}

// The texel encoding: (colour or keep, factor), hidden as factor 0; trailing neutral styles dropped.
TEST(RenderLabels, StyleTexels) {
  LabelStyleTable t;
  t.styles.resize(6);
  t.styles[1].visible = false;
  t.styles[1].opacity = 0.8f;
  t.styles[2].opacity = 0.25f;
  t.styles[3] = {true, 1.0f, true, {0.1f, 0.2f, 0.3f}};
  const std::vector<Color4> x = labelStyleTexels(t);
  ASSERT_EQ(x.size(), 4u);
  EXPECT_EQ(x[0], kNeutralLabelTexel);
  EXPECT_EQ(x[1].a, 0.0f);
  EXPECT_LT(x[1].r, 0.0f);
  EXPECT_EQ(x[2], (Color4{kLabelKeepColor, kLabelKeepColor, kLabelKeepColor, 0.25f}));
  EXPECT_EQ(x[3], (Color4{0.1f, 0.2f, 0.3f, 1.0f}));
  t.styles.assign(4, LabelStyle{});
  EXPECT_TRUE(labelStyleTexels(t).empty());
  // applyLabelStyle: the factor, then the colour when it overrides; neutral leaves every bit.
  Color4 c{0.3f, 0.6f, 0.9f, 0.7f};
  applyLabelStyle(kNeutralLabelTexel, c);
  EXPECT_EQ(c, (Color4{0.3f, 0.6f, 0.9f, 0.7f}));
  applyLabelStyle({0.1f, 0.2f, 0.3f, 0.5f}, c);
  EXPECT_EQ(c, (Color4{0.1f, 0.2f, 0.3f, 0.35f}));
}

// --- restyling and bad input ----------------------------------------------------------------------

// A restyle replaces the style texels and nothing else: the table and every empty-space map keep
// their contents (the test of "no rebuild"; how long it takes is bench_render's business).
TEST(RenderLabels, RestyleTouchesOnlyTheStyles) {
  const TwoBalls& b = twoBalls();
  RenderScene scene(b.volume, &b.gradient, &b.lh);
  scene.setLabels(b.volume.dims(), b.labels);
  PreparedTf p = prepareTransferFunction(scene, TransferFunction{boundaryLhTf()}, optionsFor(32, 32));
  const PreparedTf before = p;
  setLabelStyles(p, hiding(b.left));
  EXPECT_EQ(p.labelStyles.size(), b.left + 1u);
  EXPECT_EQ(p.table.texels, before.table.texels);
  EXPECT_EQ(p.brickDistance, before.brickDistance);
  EXPECT_EQ(p.cellMasks, before.cellMasks);
  EXPECT_EQ(p.occupiedLo, before.occupiedLo);
  EXPECT_EQ(p.occupiedHi, before.occupiedHi);
  EXPECT_EQ(p.gradientWeightInv, before.gradientWeightInv);
}

TEST(RenderLabels, LabelVolumeOfAnotherGridIsAnInputError) {
  const Volume v = test::floatField({8, 6, 4}, {1, 1, 1}, [](auto, auto, auto) { return 1.0f; });
  RenderScene scene(v);
  const std::vector<uint16_t> right(8 * 6 * 4, 1), shortOne(8 * 6 * 4 - 1, 1);
  auto subjectOf = [&](const Dims& d, std::span<const uint16_t> l) -> std::string {
    try {
      scene.setLabels(d, l);
    } catch (const InputError& e) {
      return e.subject();
    }
    return "no error";
  };
  EXPECT_EQ(subjectOf({6, 8, 4}, right), "labels");  // the same count on another grid
  EXPECT_EQ(subjectOf({8, 6, 4}, shortOne), "labels");
  EXPECT_EQ(scene.labels(), nullptr);  // unchanged by the failures
  scene.setLabels(v.dims(), right);
  EXPECT_EQ(scene.labels(), right.data());
  EXPECT_EQ(subjectOf({8, 6, 5}, right), "labels");
  EXPECT_EQ(scene.labels(), right.data());
  scene.setLabels(v.dims(), {});  // removes them
  EXPECT_EQ(scene.labels(), nullptr);
}

TEST(RenderLabels, BadStylesAreInputErrors) {
  const Volume v = test::floatField({8, 8, 8}, {1, 1, 1}, [](auto, auto, auto) { return 1.0f; });
  const RenderScene scene(v);
  PreparedTf p = prepareTransferFunction(scene, TransferFunction{boneTf()}, optionsFor(8, 8));
  setLabelStyles(p, hiding(2));
  const std::vector<Color4> kept = p.labelStyles;
  auto subjectOf = [&](const LabelStyleTable& t) -> std::string {
    try {
      setLabelStyles(p, t);
    } catch (const InputError& e) {
      return e.subject();
    }
    return "no error";
  };
  LabelStyleTable t;
  t.styles.resize(2);
  t.styles[1].opacity = 1.5f;
  EXPECT_EQ(subjectOf(t), "label styles");
  t.styles[1].opacity = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(subjectOf(t), "label styles");
  t.styles[1] = {true, 1.0f, true, {0.5f, -0.1f, 0}};
  EXPECT_EQ(subjectOf(t), "label styles");
  t.styles.assign(kMaxLabelStyles + 1, LabelStyle{});
  EXPECT_EQ(subjectOf(t), "label styles");
  EXPECT_EQ(p.labelStyles, kept);
  t.styles.assign(kMaxLabelStyles, LabelStyle{});
  t.styles.back().visible = false;  // the largest table there is
  EXPECT_EQ(subjectOf(t), "no error");
  EXPECT_EQ(p.labelStyles.size(), static_cast<std::size_t>(kMaxLabelStyles));
}

}  // namespace
}  // namespace lhvis
