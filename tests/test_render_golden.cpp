// Golden images of the CPU ray caster: the nested-spheres phantom, and (when ../shared/data is
// there) the engine and tooth scans, each 128 x 128, compared with tests/golden/NAME.png.
//
// Metric, over all pixels and RGBA channels in 8-bit levels: the root mean square of the
// differences, each clipped at 4 levels, must be <= 1.0, and at most 0.5% of the pixels may have a
// channel off by more than 4 levels (clipping keeps those few from counting twice). Floating
// point differences between compilers and CPUs (FMA contraction, libm, summation order) move
// channels by a level here and there and, rarely, flip a sample across a TF breakpoint, which
// changes a few isolated pixels by more; both stay far inside the thresholds. A real change (the
// camera turned by 3 degrees, a TF colour or opacity changed) moves whole edges and surfaces and
// fails both (see GoldenMetric.FailsOnRealChanges).
//
// A missing baseline fails and writes the candidate to <build>/golden/NAME.png; check it, then copy
// it to tests/golden/ (or run with LHVIS_UPDATE_GOLDEN=1 to write baselines in place). A failure
// writes NAME.reference.png, NAME.result.png and NAME.diff.png (|difference| x 16) to <build>/golden/.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include <gtest/gtest.h>

#include "analysis/derivatives.hpp"
#include "core/phantom.hpp"
#include "io/png.hpp"
#include "io/volume_io.hpp"
#include "render/renderer.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

struct ImageDiff {
  double rmse = 0;         // over all channels, each difference clipped at kOffLevels, in 8-bit levels
  double fractionOff = 0;  // pixels with a channel off by more than kOffLevels
  int maxDiff = 0;
};
constexpr int kOffLevels = 4;
constexpr double kMaxRmse = 1.0, kMaxFractionOff = 0.005;

ImageDiff compareImages(const Image8& ref, const Image8& out) {
  ImageDiff d;
  if (ref.width != out.width || ref.height != out.height || ref.channels != out.channels) {
    d.rmse = 1e9, d.fractionOff = 1, d.maxDiff = 255;
    return d;
  }
  double sum = 0;
  int64_t off = 0;
  const int64_t pixels = int64_t{ref.width} * ref.height;
  for (int64_t p = 0; p < pixels; ++p) {
    int worst = 0;
    for (int c = 0; c < ref.channels; ++c) {
      const int e = std::abs(int(ref.pixels[static_cast<std::size_t>(p * ref.channels + c)]) -
                             int(out.pixels[static_cast<std::size_t>(p * ref.channels + c)]));
      const int clipped = std::min(e, kOffLevels);
      sum += double(clipped) * clipped;
      worst = std::max(worst, e);
    }
    off += worst > kOffLevels;
    d.maxDiff = std::max(d.maxDiff, worst);
  }
  d.rmse = std::sqrt(sum / double(pixels * ref.channels));
  d.fractionOff = double(off) / double(pixels);
  return d;
}
bool passes(const ImageDiff& d) { return d.rmse <= kMaxRmse && d.fractionOff <= kMaxFractionOff; }

Image8 diffImage(const Image8& a, const Image8& b) {
  Image8 d(a.width, a.height, 4);
  for (std::size_t i = 0; i < d.pixels.size(); ++i)
    d.pixels[i] = (i % 4 == 3) ? 255 : static_cast<uint8_t>(std::min(255, 16 * std::abs(int(a.pixels[i]) - int(b.pixels[i]))));
  return d;
}

fs::path goldenOut() {
  const fs::path p = fs::path(LHVIS_BINARY_DIR) / "golden";
  fs::create_directories(p);
  return p;
}

void checkGolden(const std::string& name, const Image8& result) {
  const fs::path baseline = test::sourceDir() / "tests" / "golden" / (name + ".png");
  if (std::getenv("LHVIS_UPDATE_GOLDEN")) {
    writePng(baseline, result);
    GTEST_SKIP() << "wrote baseline " << baseline;
  }
  if (!fs::exists(baseline)) {
    const fs::path candidate = goldenOut() / (name + ".png");
    writePng(candidate, result);
    FAIL() << "no baseline " << baseline << "; wrote the candidate " << candidate
           << " - check it and copy it there (or rerun with LHVIS_UPDATE_GOLDEN=1)";
  }
  const Image8 ref = readPng(baseline);
  const ImageDiff d = compareImages(ref, result);
  std::printf("%s: clipped RMSE %.3f levels, %.3f%% of pixels off by more than %d, max %d\n", name.c_str(), d.rmse,
              100 * d.fractionOff, kOffLevels, d.maxDiff);
  if (!passes(d)) {
    writePng(goldenOut() / (name + ".reference.png"), ref);
    writePng(goldenOut() / (name + ".result.png"), result);
    if (ref.width == result.width && ref.height == result.height) writePng(goldenOut() / (name + ".diff.png"), diffImage(ref, result));
    ADD_FAILURE() << name << ": clipped RMSE " << d.rmse << " levels (limit " << kMaxRmse << "), " << 100 * d.fractionOff
                  << "% of pixels off by more than " << kOffLevels << " levels (limit " << 100 * kMaxFractionOff
                  << "%), max " << d.maxDiff << "; images in " << goldenOut();
  }
}

// --- the scenes ---------------------------------------------------------------------------------

TransferFunction1D phantomTf() {  // uint8 phantom: air 20, tissue 100, bone 200
  TransferFunction1D tf;
  tf.points = {{0, {0, 0, 0, 0}}, {60, {0, 0, 0, 0}}, {100, {0.9f, 0.55f, 0.35f, 0.08f}}, {150, {0.9f, 0.55f, 0.35f, 0.08f}},
               {190, {1, 1, 0.95f, 0.8f}}, {255, {1, 1, 0.95f, 0.8f}}};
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
  checkGolden("render_phantom_nested", render(s.scene, phantomCamera(), TransferFunction{phantomTf()}, goldenOptions()).image);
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
  tf.points = {{0, {0, 0, 0, 0}},           {110, {0, 0, 0, 0}},          {140, {0.85f, 0.6f, 0.45f, 0.05f}},
               {175, {0.9f, 0.7f, 0.5f, 0.3f}}, {205, {0.95f, 0.95f, 0.9f, 0.4f}}, {255, {1, 1, 1, 0.9f}}};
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
  EXPECT_TRUE(passes(compareImages(ref, ref)));
  // One level of noise on every channel of every pixel: RMSE 1, nothing beyond 4 levels.
  Image8 noisy = ref;
  for (std::size_t i = 0; i < noisy.pixels.size(); ++i)
    noisy.pixels[i] = static_cast<uint8_t>(noisy.pixels[i] < 255 ? noisy.pixels[i] + 1 : 254);
  EXPECT_TRUE(passes(compareImages(ref, noisy)));
  // A handful of isolated pixels far off (a sample flipping across a TF breakpoint): 40 of 16384.
  Image8 speckled = ref;
  for (int k = 0; k < 40; ++k) speckled.at((k * 37) % 128, (k * 53) % 128)[1] ^= 0x40;
  EXPECT_TRUE(passes(compareImages(ref, speckled)));

  OrbitCamera turned = phantomCamera();
  turned.azimuthDeg += 3;
  EXPECT_FALSE(passes(compareImages(ref, render(s.scene, turned, TransferFunction{phantomTf()}, o).image)));
  TransferFunction1D recoloured = phantomTf();
  recoloured.points[4].color.g = recoloured.points[5].color.g = 0.8f;  // bone slightly less green
  EXPECT_FALSE(passes(compareImages(ref, render(s.scene, phantomCamera(), TransferFunction{recoloured}, o).image)));
  TransferFunction1D denser = phantomTf();
  denser.points[2].color.a = denser.points[3].color.a = 0.12f;  // tissue 50% more opaque
  EXPECT_FALSE(passes(compareImages(ref, render(s.scene, phantomCamera(), TransferFunction{denser}, o).image)));
}

}  // namespace
}  // namespace lhvis
