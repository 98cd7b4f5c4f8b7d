// Golden images of the CPU ray caster: the nested-spheres phantom, and (when ../shared/data is
// there) the engine and tooth scans, each 128 x 128, compared with tests/golden/NAME.png by the
// golden metric of image_compare.hpp (the clipped RMSE and the fraction of pixels far off, and
// what a missing baseline or a failure writes). The last test checks that the metric tolerates
// noise and fails on real changes.
#include <gtest/gtest.h>

#include "analysis/derivatives.hpp"
#include "core/phantom.hpp"
#include "image_compare.hpp"
#include "io/volume_io.hpp"
#include "render/renderer.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
using test::checkGolden;
using test::compareImages;
using test::passesGolden;

// --- the scenes ---------------------------------------------------------------------------------

TransferFunction1D phantomTf() {  // uint8 phantom: air 20, tissue 100, bone 200
  TransferFunction1D tf;
  tf.points = {{0, {0, 0, 0, 0}},
               {60, {0, 0, 0, 0}},
               {100, {0.9f, 0.55f, 0.35f, 0.08f}},
               {150, {0.9f, 0.55f, 0.35f, 0.08f}},
               {190, {1, 1, 0.95f, 0.8f}},
               {255, {1, 1, 0.95f, 0.8f}}};
  return tf;
}

struct PhantomScene {
  Volume volume = makePhantom(PhantomOptions{});  // nested spheres, 64^3 uint8
  GradientField gradient = computeGradient(volume, DerivativeOptions{});
  RenderScene scene{volume, &gradient};
};

OrbitCamera phantomCamera() {
  OrbitCamera c;
  c.azimuthDeg = 30;
  c.elevationDeg = 20;
  c.zoom = 1.3;
  return c;
}

RenderOptions goldenOptions() {
  RenderOptions o;
  o.width = o.height = 128;
  o.step = 0.5;
  return o;
}

// The transfer function of the benchmark (bench/peers/vtk_render.py) over a range.
TransferFunction1D vtkScriptTf(ValueRange r) {
  const double lo = r.min, R = r.width();
  TransferFunction1D tf;
  tf.points = {{lo, {0, 0, 0, 0}},
               {lo + 0.25 * R, {0.8333f, 0.4167f, 0.25f, 0}},
               {lo + 0.3 * R, {1, 0.5f, 0.3f, 0.2f}},
               {lo + 0.35 * R, {1, 0.5357f, 0.35f, 0.4f}},
               {r.max, {1, 1, 1, 0.9f}}};
  return tf;
}

TEST(RenderGolden, NestedSpheresPhantom) {
  const PhantomScene s;
  checkGolden("render_phantom_nested",
              render(s.scene, phantomCamera(), TransferFunction{phantomTf()}, goldenOptions()).image);
}

TEST(RenderGolden, EngineScan) {
  LHVIS_REQUIRE_DATA();
  const Volume v = readVolume(test::dataPath("engine/engine_256x256x128_uint8.nhdr"));
  const GradientField g = computeGradient(v, DerivativeOptions{});
  const RenderScene scene(v, &g);
  OrbitCamera c;  // looking down on the block from above (+z), tilted
  c.front = {0, 0, 1};
  c.up = {0, 1, 0};
  c.azimuthDeg = 30;
  c.elevationDeg = 25;
  c.zoom = 1.4;
  checkGolden("render_engine", render(scene, c, TransferFunction{vtkScriptTf(v.range())}, goldenOptions()).image);
}

TEST(RenderGolden, ToothScan) {
  LHVIS_REQUIRE_DATA();
  const Volume v = readVolume(test::dataPath("tooth/tooth.nrrd"));
  const GradientField g = computeGradient(v, DerivativeOptions{});
  const RenderScene scene(v, &g);
  TransferFunction1D tf;  // background ~78, dentin ~160, enamel ~230
  tf.points = {{0, {0, 0, 0, 0}},
               {110, {0, 0, 0, 0}},
               {140, {0.85f, 0.6f, 0.45f, 0.05f}},
               {175, {0.9f, 0.7f, 0.5f, 0.3f}},
               {205, {0.95f, 0.95f, 0.9f, 0.4f}},
               {255, {1, 1, 1, 0.9f}}};
  OrbitCamera c;
  c.azimuthDeg = 60;
  c.elevationDeg = 10;
  c.zoom = 1.2;
  checkGolden("render_tooth", render(scene, c, TransferFunction{tf}, goldenOptions()).image);
}

// --- the metric itself --------------------------------------------------------------------------

TEST(RenderGoldenMetric, ToleratesNoiseAndFailsOnRealChanges) {
  const PhantomScene s;
  const RenderOptions o = goldenOptions();
  const Image8 ref = render(s.scene, phantomCamera(), TransferFunction{phantomTf()}, o).image;
  EXPECT_TRUE(passesGolden(compareImages(ref, ref)));
  // One level of noise on every channel of every pixel: RMSE 1, nothing beyond 4 levels.
  Image8 noisy = ref;
  for (std::size_t i = 0; i < noisy.pixels.size(); ++i)
    noisy.pixels[i] = static_cast<uint8_t>(noisy.pixels[i] < 255 ? noisy.pixels[i] + 1 : 254);
  EXPECT_TRUE(passesGolden(compareImages(ref, noisy)));
  // A handful of isolated pixels far off (a sample flipping across a TF breakpoint): 40 of 16384.
  Image8 speckled = ref;
  for (int k = 0; k < 40; ++k) speckled.at((k * 37) % 128, (k * 53) % 128)[1] ^= 0x40;
  EXPECT_TRUE(passesGolden(compareImages(ref, speckled)));

  OrbitCamera turned = phantomCamera();
  turned.azimuthDeg += 3;
  EXPECT_FALSE(passesGolden(compareImages(ref, render(s.scene, turned, TransferFunction{phantomTf()}, o).image)));
  TransferFunction1D recoloured = phantomTf();
  recoloured.points[4].color.g = recoloured.points[5].color.g = 0.8f;  // bone slightly less green
  EXPECT_FALSE(
      passesGolden(compareImages(ref, render(s.scene, phantomCamera(), TransferFunction{recoloured}, o).image)));
  TransferFunction1D denser = phantomTf();
  denser.points[2].color.a = denser.points[3].color.a = 0.12f;  // tissue 50% more opaque
  EXPECT_FALSE(passesGolden(compareImages(ref, render(s.scene, phantomCamera(), TransferFunction{denser}, o).image)));
}

}  // namespace
}  // namespace lhvis
