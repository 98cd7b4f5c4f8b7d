// The frame's parameters and the sampler seam: makeFrameParams against hand-computed values, the
// constants header staying includable by GLSL, and the pieces a GPU ray caster will mirror
// (FrameParams, setupRay, marchRay over a sampler, overBackground) giving render's own pixels, also
// through a sampler that is not the CPU's, with and without label styles.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <regex>
#include <span>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "analysis/derivatives.hpp"
#include "core/error.hpp"
#include "core/phantom.hpp"
#include "render/cpu_sampler.hpp"
#include "render/ray_kernel.hpp"
#include "render/renderer.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

TransferFunction1D rampTf() {  // over the uint8 phantom: air 20 hidden, tissue faint, bone strong
  TransferFunction1D tf;
  tf.points = {
      {0, {0, 0, 0, 0}}, {60, {0.2f, 0.3f, 0.9f, 0}}, {100, {0.9f, 0.55f, 0.35f, 0.08f}}, {255, {1, 1, 0.95f, 0.8f}}};
  return tf;
}

struct Fixture {
  Volume volume;
  GradientField gradient;
  RenderScene scene;
  // Blocks of labels 1..4 across the phantom (its spheres cross several), for the label styles.
  std::vector<uint16_t> labels;
  static PhantomOptions phantom() {
    PhantomOptions p;
    p.dims = {40, 32, 24};
    p.spacing = {0.5, 1.0, 2.0};
    return p;
  }
  Fixture()
      : volume(makePhantom(phantom())),
        gradient(computeGradient(volume, DerivativeOptions{})),
        scene(volume, &gradient) {
    const Dims n = volume.dims();
    labels.resize(static_cast<std::size_t>(n.count()));
    for (int64_t k = 0; k < n.z; ++k)
      for (int64_t j = 0; j < n.y; ++j)
        for (int64_t i = 0; i < n.x; ++i)
          labels[static_cast<std::size_t>(n.index(i, j, k))] = static_cast<uint16_t>(1 + (i / 5 + j / 4 + k / 3) % 4);
  }
};

// Label 1 as the function draws it, 2 hidden, 3 faded, 4 faded and recoloured.
LabelStyleTable blockStyles() {
  LabelStyleTable t;
  t.styles.resize(5);
  t.styles[2].visible = false;
  t.styles[3].opacity = 0.4f;
  t.styles[4] = {true, 0.7f, true, {0.1f, 0.9f, 0.2f}};
  return t;
}

TEST(FrameParams, HoldsTheFrameAsComputedByHand) {
  const Fixture fx;
  RenderOptions o;
  o.width = 64, o.height = 48;
  o.step = 0.5;
  o.referenceStep = 2;
  o.mode = CompositingMode::BackToFront;
  o.background = {0.5f, 0.2f, 1.0f, 0.5f};
  const PreparedTf tf = prepareTransferFunction(fx.scene, TransferFunction{rampTf()}, o);
  OrbitCamera cam;
  cam.azimuthDeg = 30;
  const CameraFrame c = resolveCamera(cam, fx.volume.geometry(), o.width, o.height);
  const FrameParams f = makeFrameParams(fx.scene, c, tf, o);

  EXPECT_EQ(f.camera.width, 64);
  EXPECT_EQ(f.camera.orthographic, 0);
  EXPECT_EQ(f.step, 0.25f);  // 0.5 voxels of the smallest spacing (0.5 mm)
  EXPECT_EQ(f.invStep, 4.0f);
  EXPECT_EQ(f.stepRatio, 0.25f);  // step / reference step
  const double range = fx.volume.range().width(), minG = 1e-3 * range / 0.5;
  EXPECT_EQ(f.minGradient2, static_cast<float>(minG * minG));
  EXPECT_EQ(f.mode, LHVIS_MODE_BACK_TO_FRONT);
  EXPECT_EQ(f.tfKind, LHVIS_TF_INTENSITY_1D);
  EXPECT_EQ(f.shading, 1);
  EXPECT_EQ(f.precomputedGradient, 1);
  EXPECT_EQ(f.background, (Color4{0.25f, 0.1f, 0.5f, 0.5f}));
  EXPECT_EQ(f.volumeX, 40);
  EXPECT_EQ(f.volumeZ, 24);
  EXPECT_EQ(f.boxHi, (Vec3f{39, 31, 23}));
  EXPECT_EQ(f.halfInvSpacing, (Vec3f{1.0f, 0.5f, 0.25f}));
  // Identity direction: world -> index divides by the spacing; the rows' padding stays zero.
  EXPECT_EQ(f.worldToIndex.row[0].v, (Vec3f{2, 0, 0}));
  EXPECT_EQ(f.worldToIndex.row[2].v, (Vec3f{0, 0, 0.5f}));
  EXPECT_EQ(f.worldToIndex.row[1].pad, 0.0f);
  EXPECT_EQ(f.worldToGrid.row[1].v, (Vec3f{0, 1, 0}));
  EXPECT_NEAR(length(f.toLight), 1.0f, 1e-6f);
  // 4^3-cell bricks: cells 0..38 on x give 10 bricks; 64 cell bits in two 32-bit words.
  EXPECT_EQ(f.brickShift, 2);
  EXPECT_EQ(f.bricksX, 10);
  EXPECT_EQ(f.bricksY, 8);
  EXPECT_EQ(f.bricksZ, 6);
  EXPECT_EQ(f.cellMasks, 1);
  EXPECT_EQ(f.cellWords, 2);
  EXPECT_EQ(tf.cellMasks.size(), static_cast<std::size_t>(10 * 8 * 6 * 2));
  EXPECT_EQ(f.lut1D.size, 1024);
  EXPECT_EQ(f.lut1D.lo, static_cast<float>(fx.volume.range().min));
  EXPECT_GE(f.rectX0, 0);
  EXPECT_LT(f.rectX0, f.rectX1);
  EXPECT_LE(f.rectX1, 64);
  EXPECT_LT(f.rectY0, f.rectY1);
  EXPECT_LE(f.rectY1, 48);
  // No labels in the scene, no styles in the function: labels off.
  EXPECT_EQ(f.labels, 0);
  EXPECT_EQ(f.labelCount, 0);

  RenderOptions bad = o;
  bad.step = 0;
  EXPECT_THROW(makeFrameParams(fx.scene, c, tf, bad), InputError);
}

// The label switch is on only with both a label volume and styles; the count is the table's
// size after the trailing neutral styles are dropped.
TEST(FrameParams, LabelSwitchNeedsLabelsAndStyles) {
  Fixture fx;
  RenderOptions o;
  o.width = 32, o.height = 32;
  PreparedTf tf = prepareTransferFunction(fx.scene, TransferFunction{rampTf()}, o);
  const CameraFrame c = resolveCamera(OrbitCamera{}, fx.volume.geometry(), o.width, o.height);
  LabelStyleTable styles = blockStyles();
  styles.styles.resize(9);  // four neutral styles at the end
  setLabelStyles(tf, styles);
  EXPECT_EQ(tf.labelStyles.size(), 5u);
  EXPECT_EQ(makeFrameParams(fx.scene, c, tf, o).labels, 0);  // styles, but no labels
  fx.scene.setLabels(fx.volume.dims(), fx.labels);
  const FrameParams f = makeFrameParams(fx.scene, c, tf, o);
  EXPECT_EQ(f.labels, 1);
  EXPECT_EQ(f.labelCount, 5);
  setLabelStyles(tf, LabelStyleTable{});
  EXPECT_EQ(makeFrameParams(fx.scene, c, tf, o).labels, 0);  // labels, but no styles
  EXPECT_EQ(makeFrameParams(fx.scene, c, tf, o).labelCount, 0);
}

// Every line of ray_constants.h is a comment, blank, the include guard or `#define NAME literal`
// with a literal GLSL reads as C++ does (no suffixes, no casts, no expressions).
TEST(FrameParams, ConstantsHeaderIsPlainPreprocessor) {
  std::ifstream in(test::sourceDir() / "src" / "render" / "ray_constants.h");
  ASSERT_TRUE(in) << "src/render/ray_constants.h";
  const std::regex allowed(
      R"(^(|//.*|#ifndef LHVIS_RAY_CONSTANTS_H|#define LHVIS_RAY_CONSTANTS_H|#endif(  // .*)?|#define LHVIS_[A-Z0-9_]+ -?[0-9]+(\.[0-9]+)?)$)");
  std::string line;
  int lineNo = 0, defines = 0;
  while (std::getline(in, line)) {
    ++lineNo;
    EXPECT_TRUE(std::regex_match(line, allowed)) << "line " << lineNo << ": " << line;
    defines += line.rfind("#define LHVIS_", 0) == 0;
  }
  EXPECT_GT(defines, 10);
}

// A sampler that is not the CPU's: it forwards to one and counts the value fetches, as a test
// double of the GLSL sampler. The march must accept it and give the same colours.
struct CountingSampler {
  using Cell = CpuCell;
  CpuSampler<uint8_t> inner;
  mutable int64_t values = 0;
  Cell locate(const Vec3f& p) const { return inner.locate(p); }
  float value(const Cell& c) const {
    ++values;
    return inner.value(c);
  }
  void gradient(const Cell& c, const Vec3f& p, Vec3f& g, float& m) const { inner.gradient(c, p, g, m); }
  void lh(const Cell& c, float& l, float& h) const { inner.lh(c, l, h); }
  Color4 lookup1D(float v) const { return inner.lookup1D(v); }
  Color4 lookup2DLinear(float x, float y) const { return inner.lookup2DLinear(x, y); }
  Color4 lookup2DNearest(float x, float y) const { return inner.lookup2DNearest(x, y); }
  int brickDistance(int64_t b) const { return inner.brickDistance(b); }
  float brickValueMax(int64_t b) const { return inner.brickValueMax(b); }
  uint32_t cellMaskWord(int64_t w) const { return inner.cellMaskWord(w); }
  mutable int64_t labels = 0;
  uint32_t label(const Cell& c) const {
    ++labels;
    return inner.label(c);
  }
  Color4 labelStyle(uint32_t label) const { return inner.labelStyle(label); }
};
static_assert(RaySampler<CpuSampler<uint8_t>> && RaySampler<CpuSampler<float>> && RaySampler<CountingSampler>);

// Not bit for bit: with -march=native the compiler may fuse other multiply-adds (FMA) here than in
// renderer.cpp, which moves a channel by an ulp or two (1.8e-7 measured). 1e-5 leaves room for
// that and is still far below a thousandth of an 8-bit level. Early termination is off because
// such an ulp could move a ray's stop by one sample (up to 0.002).
// With labels the styles go through the same seam: label and labelStyle.
TEST(FrameParams, MarchOverTheParamsGivesRendersPixels) {
  Fixture fx;
  for (bool labelled : {false, true})
    for (CompositingMode mode :
         {CompositingMode::FrontToBack, CompositingMode::BackToFront, CompositingMode::MaximumIntensity})
      for (bool onTheFly : {false, true}) {
        fx.scene.setLabels(fx.volume.dims(),
                           labelled ? std::span<const uint16_t>(fx.labels) : std::span<const uint16_t>());
        RenderOptions o;
        o.width = 40, o.height = 32;
        o.mode = mode;
        o.onTheFlyGradient = onTheFly;
        o.keepFloatPixels = true;
        o.earlyRayTermination = false;  // see below
        o.background = {0.1f, 0.2f, 0.3f, 0.7f};
        OrbitCamera cam;
        cam.azimuthDeg = 40;
        cam.elevationDeg = 15;
        PreparedTf tf = prepareTransferFunction(fx.scene, TransferFunction{rampTf()}, o);
        setLabelStyles(tf, blockStyles());
        const RenderResult ref = render(fx.scene, cam, tf, o);
        const FrameParams f =
            makeFrameParams(fx.scene, resolveCamera(cam, fx.volume.geometry(), o.width, o.height), tf, o);
        CpuFrameData<uint8_t> d;
        d.values = fx.volume.data<uint8_t>();
        d.gradient = fx.scene.gradientTexels();
        d.lutTexels = tf.table.texels.data();
        d.brickDistance = tf.brickDistance.data();
        d.brickValueMax = fx.scene.bricks().valueMax.data();
        d.cellMasks = tf.cellMasks.data();
        d.labels = fx.scene.labels();
        d.labelStyles = tf.labelStyles.data();
        ASSERT_EQ(f.labels, labelled ? 1 : 0);
        const CountingSampler s{makeCpuSampler(f, d)};
        float maxError = 0;
        for (int py = 0; py < o.height; ++py)
          for (int px = 0; px < o.width; ++px) {
            KernelRay ray;
            RayColor c;
            if (setupRay(f, px, py, ray)) {
              RayStats st;
              c = marchRay<TfKind::Intensity1D>(f, s, ray, st);
            }
            const Color4 a = overBackground(f, c), b = ref.pixels[static_cast<std::size_t>(py * o.width + px)];
            maxError = std::max(
                {maxError, std::abs(a.r - b.r), std::abs(a.g - b.g), std::abs(a.b - b.b), std::abs(a.a - b.a)});
          }
        EXPECT_LE(maxError, 1e-5f) << "mode " << static_cast<int>(mode) << ", on the fly " << onTheFly << ", labels "
                                   << labelled;
        EXPECT_GT(s.values, 0);
        EXPECT_EQ(s.labels > 0, labelled);
      }
}

}  // namespace
}  // namespace lhvis
