// The OpenGL ray caster (src/render/gl) against the CPU one, on a headless EGL context (Mesa's
// llvmpipe through the surfaceless platform here and in CI). Both read the same RenderScene,
// PreparedTf and FrameParams and march the same lattice; they may differ only where the GPU's
// trilinear filter weights differ from the CPU's float arithmetic (and half-float gradients),
// which moves a channel by a level here and there and, rarely, flips a sample across a table
// texel edge. The threshold: PSNR >= 40 dB over all channels (a uniform error of 2.6 levels),
// the issue's. Negative controls show the metric fails on a real difference: a different
// transfer function gives a PSNR far below it, and no picture passes by being blank.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <map>
#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "analysis/derivatives.hpp"
#include "analysis/lh.hpp"
#include "core/phantom.hpp"
#include "image_compare.hpp"
#include "io/volume_io.hpp"
#include "render/gl/gl_context.hpp"
#include "render/gl/gl_ray_caster.hpp"
#include "render/renderer.hpp"
#include "session/frame_cache.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

using test::psnr;

constexpr double kMinPsnr = 40.0;

// One context for the whole executable (contexts are cheap to keep, slow to make on llvmpipe).
GlContext* context() {
  static std::unique_ptr<GlContext> c;
  static std::string why;
  static bool tried = false;
  if (!tried) {
    tried = true;
    try {
      c = GlContext::createHeadless();
    } catch (const GlUnavailableError& e) {
      why = e.what();
    }
  }
  if (c)
    c->makeCurrent();
  else
    ADD_FAILURE() << why << " (install Mesa: libegl-mesa0 libgl1-mesa-dri, scripts/setup.sh)";
  return c.get();
}

GlRayCaster& caster() {
  static GlRayCaster c;
  return c;
}

// Versions for GlRayCaster::render: every scene or table a test builds gets new numbers.
uint64_t nextVersion() {
  static uint64_t v = 0;
  return ++v;
}

// A fraction of the pixels that differ from the background by more than 8 levels in some channel.
double coverage(const Image8& img) {
  const uint8_t* bg = img.at(0, 0);
  int64_t n = 0;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      const uint8_t* p = img.at(x, y);
      for (int c = 0; c < 3; ++c)
        if (std::abs(int{p[c]} - int{bg[c]}) > 8) {
          ++n;
          break;
        }
    }
  return static_cast<double>(n) / (img.width * img.height);
}

struct Scene {
  Volume volume;
  GradientField gradient;
  LhField lh;
  std::unique_ptr<RenderScene> scene;
  uint64_t version = 0;
};

std::unique_ptr<Scene> makeScene(Volume v, bool withLh) {
  auto s = std::make_unique<Scene>();
  s->volume = std::move(v);
  s->gradient = computeGradient(s->volume, DerivativeOptions{});
  if (withLh) s->lh = computeLh(s->volume, s->gradient, LhOptions{});
  s->scene = std::make_unique<RenderScene>(s->volume, &s->gradient, withLh ? &s->lh : nullptr);
  s->version = nextVersion();
  return s;
}

// A 1D function over the scene's range: the lower 30% clear, rising to a semi-opaque top.
TransferFunction1D rampTf(const RenderScene& scene, float opacity = 0.6f) {
  const ValueRange r = scene.range();
  const double w = r.width();
  TransferFunction1D tf;
  tf.points = {{r.min, {0, 0, 0, 0}},
               {r.min + 0.3 * w, {0.2f, 0.3f, 0.9f, 0}},
               {r.min + 0.5 * w, {0.9f, 0.5f, 0.2f, 0.15f * opacity}},
               {r.max, {1, 0.95f, 0.85f, opacity}}};
  return tf;
}

// Intensity above 35% of the range at any |g|.
TransferFunction2D band2D(const RenderScene& scene) {
  const ValueRange r = scene.range();
  const double lo = r.min + 0.35 * r.width();
  const double gmax = 2 * scene.gradientMagnitudeMax();
  TransferFunction2D tf;
  tf.widgets.push_back({"band", {{lo, -1}, {r.max + 1, -1}, {r.max + 1, gmax}, {lo, gmax}}, {0.8f, 0.7f, 0.5f, 0.25f}});
  return tf;
}

// The boundary of dark and bright (F_L below 30% of the range, F_H above 50%), |g|-weighted.
LhTransferFunction boundaryLh(const RenderScene& scene) {
  const ValueRange r = scene.range();
  LhTransferFunction tf;
  const int n = 64;
  tf.grid = {n, n, {r.min, r.max}, {r.min, r.max}};
  tf.binCluster.assign(n * n, -1);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const double l = (i + 0.5) / n, h = (j + 0.5) / n;
      if (l < 0.3 && h > 0.5) tf.binCluster[static_cast<std::size_t>(i + n * j)] = 0;
    }
  tf.clusters = {{0, "boundary", {0.9f, 0.6f, 0.3f, 0.7f}, true, std::nullopt, std::nullopt}};
  return tf;
}

OrbitCamera oblique() {
  OrbitCamera c;
  c.azimuthDeg = 30;
  c.elevationDeg = 20;
  c.zoom = 1.3;
  return c;
}

RenderOptions smallOptions(int w = 128, int h = 128) {
  RenderOptions o;
  o.width = w;
  o.height = h;
  return o;
}

// The CPU and GPU pictures of one prepared scene; fails below kMinPsnr (writing both images) or
// when the picture is nearly empty.
double compareOne(const std::string& name, const Scene& s, const TransferFunction& tf, const RenderOptions& o,
                  const OrbitCamera& cam = oblique(), double minCoverage = 0.05, PreparedTf* preparedIn = nullptr) {
  PreparedTf local;
  if (!preparedIn) local = prepareTransferFunction(*s.scene, tf, o);
  const PreparedTf& p = preparedIn ? *preparedIn : local;
  const RenderResult cpu = render(*s.scene, cam, p, o);
  const uint64_t tv = nextVersion();
  const RenderResult gpu = caster().render(*s.scene, p, {s.version, s.version, tv, tv}, cam, o);
  const double db = psnr(cpu.image, gpu.image);
  EXPECT_GE(db, kMinPsnr) << name;
  EXPECT_GT(coverage(cpu.image), minCoverage) << name << ": the CPU picture is nearly empty";
  EXPECT_GT(coverage(gpu.image), minCoverage) << name << ": the GPU picture is nearly empty";
  if (db < kMinPsnr || std::getenv("LHVIS_GL_WRITE_IMAGES"))
    test::writeComparisonImages("gl_" + name, cpu.image, gpu.image);
  std::printf("%-28s PSNR %6.1f dB, coverage %.2f\n", name.c_str(), db, coverage(gpu.image));
  return db;
}

Volume phantom(PhantomKind kind, Dims dims, VoxelType type) {
  PhantomOptions p;
  p.kind = kind;
  p.dims = dims;
  p.type = type;
  return makePhantom(p);
}

const Scene& nestedPhantom() {  // uint16 (the R16 path), with LH values
  static std::unique_ptr<Scene> s =
      makeScene(phantom(PhantomKind::NestedSpheres, {64, 60, 56}, VoxelType::UInt16), true);
  return *s;
}

TEST(GlRender, ContextIsOpenGl45) {
  GlContext* c = context();
  ASSERT_TRUE(c);
  const GlInfo& i = c->info();
  EXPECT_FALSE(i.renderer.empty());
  EXPECT_GE(i.max3DTextureSize, 256);
  std::printf("GL: %s | %s | %s | %s | max 3D texture %d\n", i.platform.c_str(), i.vendor.c_str(), i.renderer.c_str(),
              i.version.c_str(), i.max3DTextureSize);
  EXPECT_TRUE(isSoftwareRenderer("llvmpipe (LLVM 15.0.6, 256 bits)"));
  EXPECT_TRUE(isSoftwareRenderer("softpipe"));
  EXPECT_FALSE(isSoftwareRenderer("NVIDIA H100 80GB HBM3/PCIe/SSE2"));
}

// The driver's layout of the shader's uniform block is frame.hpp's, member for member (what the
// static_asserts there promise for std140, checked on the driver that runs it).
TEST(GlRender, UniformBlockIsFrameParamsByteForByte) {
  ASSERT_TRUE(context());
  EXPECT_EQ(caster().frameBlockSize(), static_cast<int>(sizeof(FrameParams)));
  const std::map<std::string, std::size_t> expected = {
      {"camera.eye", offsetof(FrameParams, camera) + offsetof(CameraFrame, eye)},
      {"camera.tanHalfX", offsetof(FrameParams, camera) + offsetof(CameraFrame, tanHalfX)},
      {"camera.forward", offsetof(FrameParams, camera) + offsetof(CameraFrame, forward)},
      {"camera.tanHalfY", offsetof(FrameParams, camera) + offsetof(CameraFrame, tanHalfY)},
      {"camera.right", offsetof(FrameParams, camera) + offsetof(CameraFrame, right)},
      {"camera.halfWidth", offsetof(FrameParams, camera) + offsetof(CameraFrame, halfWidth)},
      {"camera.up", offsetof(FrameParams, camera) + offsetof(CameraFrame, up)},
      {"camera.halfHeight", offsetof(FrameParams, camera) + offsetof(CameraFrame, halfHeight)},
      {"camera.width", offsetof(FrameParams, camera) + offsetof(CameraFrame, width)},
      {"camera.height", offsetof(FrameParams, camera) + offsetof(CameraFrame, height)},
      {"camera.orthographic", offsetof(FrameParams, camera) + offsetof(CameraFrame, orthographic)},
      {"camera.pad0", offsetof(FrameParams, camera) + offsetof(CameraFrame, pad0)},
      {"worldToIndex", offsetof(FrameParams, worldToIndex)},
      {"worldToGrid", offsetof(FrameParams, worldToGrid)},
      {"worldOrigin", offsetof(FrameParams, worldOrigin)},
      {"step", offsetof(FrameParams, step)},
      {"toLight", offsetof(FrameParams, toLight)},
      {"invStep", offsetof(FrameParams, invStep)},
      {"boxHi", offsetof(FrameParams, boxHi)},
      {"stepRatio", offsetof(FrameParams, stepRatio)},
      {"halfInvSpacing", offsetof(FrameParams, halfInvSpacing)},
      {"terminationOpacity", offsetof(FrameParams, terminationOpacity)},
      {"occupiedLo", offsetof(FrameParams, occupiedLo)},
      {"minGradient2", offsetof(FrameParams, minGradient2)},
      {"occupiedHi", offsetof(FrameParams, occupiedHi)},
      {"gradientWeightInv", offsetof(FrameParams, gradientWeightInv)},
      {"background.r", offsetof(FrameParams, background) + offsetof(Color4, r)},
      {"background.g", offsetof(FrameParams, background) + offsetof(Color4, g)},
      {"background.b", offsetof(FrameParams, background) + offsetof(Color4, b)},
      {"background.a", offsetof(FrameParams, background) + offsetof(Color4, a)},
      {"material.ambient", offsetof(FrameParams, material) + offsetof(Material, ambient)},
      {"material.diffuse", offsetof(FrameParams, material) + offsetof(Material, diffuse)},
      {"material.specular", offsetof(FrameParams, material) + offsetof(Material, specular)},
      {"material.shininess", offsetof(FrameParams, material) + offsetof(Material, shininess)},
      {"lut1D.lo", offsetof(FrameParams, lut1D) + offsetof(LutParams1D, lo)},
      {"lut1D.hi", offsetof(FrameParams, lut1D) + offsetof(LutParams1D, hi)},
      {"lut1D.scale", offsetof(FrameParams, lut1D) + offsetof(LutParams1D, scale)},
      {"lut1D.size", offsetof(FrameParams, lut1D) + offsetof(LutParams1D, size)},
      {"lut2D.xLo", offsetof(FrameParams, lut2D) + offsetof(LutParams2D, xLo)},
      {"lut2D.xHi", offsetof(FrameParams, lut2D) + offsetof(LutParams2D, xHi)},
      {"lut2D.yLo", offsetof(FrameParams, lut2D) + offsetof(LutParams2D, yLo)},
      {"lut2D.yHi", offsetof(FrameParams, lut2D) + offsetof(LutParams2D, yHi)},
      {"lut2D.xScale", offsetof(FrameParams, lut2D) + offsetof(LutParams2D, xScale)},
      {"lut2D.yScale", offsetof(FrameParams, lut2D) + offsetof(LutParams2D, yScale)},
      {"lut2D.width", offsetof(FrameParams, lut2D) + offsetof(LutParams2D, width)},
      {"lut2D.height", offsetof(FrameParams, lut2D) + offsetof(LutParams2D, height)},
      {"volumeX", offsetof(FrameParams, volumeX)},
      {"volumeY", offsetof(FrameParams, volumeY)},
      {"volumeZ", offsetof(FrameParams, volumeZ)},
      {"mode", offsetof(FrameParams, mode)},
      {"tfKind", offsetof(FrameParams, tfKind)},
      {"shading", offsetof(FrameParams, shading)},
      {"earlyTermination", offsetof(FrameParams, earlyTermination)},
      {"emptySpaceSkipping", offsetof(FrameParams, emptySpaceSkipping)},
      {"precomputedGradient", offsetof(FrameParams, precomputedGradient)},
      {"bricksX", offsetof(FrameParams, bricksX)},
      {"bricksY", offsetof(FrameParams, bricksY)},
      {"bricksZ", offsetof(FrameParams, bricksZ)},
      {"brickShift", offsetof(FrameParams, brickShift)},
      {"cellMasks", offsetof(FrameParams, cellMasks)},
      {"cellWords", offsetof(FrameParams, cellWords)},
      {"fpad0", offsetof(FrameParams, pad0)},
      {"rectX0", offsetof(FrameParams, rectX0)},
      {"rectY0", offsetof(FrameParams, rectY0)},
      {"rectX1", offsetof(FrameParams, rectX1)},
      {"rectY1", offsetof(FrameParams, rectY1)},
      {"labels", offsetof(FrameParams, labels)},
      {"labelCount", offsetof(FrameParams, labelCount)},
      {"fpad1", offsetof(FrameParams, pad1)},
      {"fpad2", offsetof(FrameParams, pad2)},
  };
  const std::vector<GlRayCaster::BlockMember> members = caster().frameBlockMembers();
  // Drivers may leave out members the shader never reads (the pads); every one they report must
  // sit where C++ puts it, and the ones the march reads must all be there.
  EXPECT_GE(members.size(), expected.size() - 4);
  int matched = 0;
  for (const GlRayCaster::BlockMember& m : members) {
    const std::string prefix = "FrameParamsBlock.";
    ASSERT_EQ(m.name.rfind(prefix, 0), 0u) << m.name;
    const auto it = expected.find(m.name.substr(prefix.size()));
    ASSERT_NE(it, expected.end()) << m.name << " is not a FrameParams member";
    EXPECT_EQ(m.offset, static_cast<int>(it->second)) << m.name;
    ++matched;
  }
  EXPECT_GE(matched, 60);
}

TEST(GlRender, PhantomMatchesCpuForEveryKindAndMode) {
  ASSERT_TRUE(context());
  const Scene& s = nestedPhantom();
  const TransferFunction tf1 = rampTf(*s.scene), tf2 = band2D(*s.scene), tfLh = boundaryLh(*s.scene);
  RenderOptions o = smallOptions();
  compareOne("phantom_1d_shaded", s, tf1, o);
  compareOne("phantom_2d_shaded", s, tf2, o);
  compareOne("phantom_lh_shaded", s, tfLh, o);
  RenderOptions flat = o;
  flat.shading = false;
  compareOne("phantom_1d_flat", s, tf1, flat);
  compareOne("phantom_lh_flat", s, tfLh, flat);
  RenderOptions otf = o;
  otf.onTheFlyGradient = true;
  compareOne("phantom_1d_on_the_fly", s, tf1, otf);
  RenderOptions btf = o;
  btf.mode = CompositingMode::BackToFront;
  compareOne("phantom_1d_btf", s, tf1, btf);
  compareOne("phantom_2d_btf", s, tf2, btf);
  RenderOptions mip = o;
  mip.mode = CompositingMode::MaximumIntensity;
  compareOne("phantom_1d_mip", s, tf1, mip);
  RenderOptions plain = o;  // no empty-space skipping, no early termination, step 1, orthographic, white
  plain.emptySpaceSkipping = false;
  plain.earlyRayTermination = false;
  plain.step = 1.0;
  plain.background = {1, 1, 1, 1};
  OrbitCamera ortho = oblique();
  ortho.projection = Projection::Orthographic;
  compareOne("phantom_1d_plain_ortho", s, tf1, plain, ortho);
}

// The mirrored LH values (thesis 4.4.2: F_L and F_H swapped where f'' > 0), which the scene makes
// from f'' and the GPU reads as it reads the standard ones.
TEST(GlRender, MirroredLhMatchesCpu) {
  ASSERT_TRUE(context());
  Scene s;
  s.volume = phantom(PhantomKind::NestedSpheres, {56, 52, 48}, VoxelType::UInt8);
  s.gradient = computeGradient(s.volume, DerivativeOptions{});
  s.lh = computeLh(s.volume, s.gradient, LhOptions{},
                   secondDirectionalDerivative(s.volume, s.gradient, SecondDerivativeMethod::GradientOfMagnitude,
                                               DerivativeOptions{}));
  SceneOptions so;
  so.lhHistogram = LhHistogramKind::Mirrored;
  s.scene = std::make_unique<RenderScene>(s.volume, &s.gradient, &s.lh, so);
  s.version = nextVersion();
  // Both halves of the mirrored plane: F_L < F_H (f'' <= 0) and F_L > F_H (f'' > 0) of the boundaries.
  LhTransferFunction tf = boundaryLh(*s.scene);
  tf.histogram = LhHistogramKind::Mirrored;
  const int n = tf.grid.width;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const double l = (i + 0.5) / n, h = (j + 0.5) / n;
      if ((l < 0.3 && h > 0.4) || (h < 0.3 && l > 0.4)) tf.binCluster[static_cast<std::size_t>(i + n * j)] = 0;
    }
  int64_t swapped = 0;
  const float* t = s.scene->lhTexels();
  for (int64_t v = 0; v < s.volume.voxelCount(); ++v) swapped += t[2 * v] > t[2 * v + 1];
  EXPECT_GT(swapped, 1000);  // the mirrored half of the plane is in use
  compareOne("phantom_lh_mirrored", s, tf, smallOptions(), oblique(), 0.02);
}

TEST(GlRender, ADifferentTransferFunctionFailsTheMetric) {
  ASSERT_TRUE(context());
  const Scene& s = nestedPhantom();
  RenderOptions o = smallOptions();
  const TransferFunction a = rampTf(*s.scene, 0.6f);
  TransferFunction1D bTf = rampTf(*s.scene, 0.6f);
  for (TfPoint1D& p : bTf.points) p.color.r = 1 - p.color.r, p.color.b = 1 - p.color.b;  // other colours
  const PreparedTf pa = prepareTransferFunction(*s.scene, a, o);
  const PreparedTf pb = prepareTransferFunction(*s.scene, TransferFunction{bTf}, o);
  const RenderResult cpu = render(*s.scene, oblique(), pa, o);
  const uint64_t tv = nextVersion();
  const RenderResult gpu = caster().render(*s.scene, pb, {s.version, s.version, tv, tv}, oblique(), o);
  EXPECT_LT(psnr(cpu.image, gpu.image), 25.0);
  // And another camera (closer: the spheres look the same from every side).
  OrbitCamera turned = oblique();
  turned.zoom *= 1.15;
  const uint64_t tv2 = nextVersion();
  const RenderResult gpu2 = caster().render(*s.scene, pa, {s.version, s.version, tv2, tv2}, turned, o);
  EXPECT_LT(psnr(cpu.image, gpu2.image), 30.0);
}

TEST(GlRender, SameFrameTwiceGivesTheSameBytes) {
  ASSERT_TRUE(context());
  const Scene& s = nestedPhantom();
  const RenderOptions o = smallOptions(96, 96);
  const PreparedTf p = prepareTransferFunction(*s.scene, boundaryLh(*s.scene), o);
  const uint64_t tv = nextVersion();
  const RenderResult a = caster().render(*s.scene, p, {s.version, s.version, tv, tv}, oblique(), o);
  const RenderResult b = caster().render(*s.scene, p, {s.version, s.version, tv, tv}, oblique(), o);
  EXPECT_EQ(a.image.pixels, b.image.pixels);
}

TEST(GlRender, SignedAndFloatVoxelsMatchCpu) {
  ASSERT_TRUE(context());
  for (VoxelType t : {VoxelType::Int16, VoxelType::Int8, VoxelType::Float32, VoxelType::UInt8}) {
    const auto s = makeScene(phantom(PhantomKind::Junction, {48, 48, 40}, t), false);
    compareOne(fmt::format("junction_{}_1d", toString(t)), *s, rampTf(*s->scene), smallOptions(96, 96));
    RenderOptions mip = smallOptions(96, 96);
    mip.mode = CompositingMode::MaximumIntensity;
    compareOne(fmt::format("junction_{}_mip", toString(t)), *s, rampTf(*s->scene), mip);
  }
}

TEST(GlRender, LabelStylesMatchCpu) {
  ASSERT_TRUE(context());
  auto s = makeScene(phantom(PhantomKind::TwoBalls, {80, 60, 60}, VoxelType::UInt8), true);
  // Label 1 left of x = 40, 2 right of it: hide the left ball, recolour the right one.
  const Dims n = s->volume.dims();
  std::vector<uint16_t> labels(static_cast<std::size_t>(n.count()));
  for (int64_t k = 0; k < n.z; ++k)
    for (int64_t j = 0; j < n.y; ++j)
      for (int64_t i = 0; i < n.x; ++i) labels[static_cast<std::size_t>(n.index(i, j, k))] = i < 40 ? 1 : 2;
  s->scene->setLabels(n, labels);
  LabelStyleTable styles;
  styles.styles.resize(3);
  styles.styles[1].visible = false;
  styles.styles[2].overrideColor = true;
  styles.styles[2].color = {0.2f, 0.9f, 0.3f};
  styles.styles[2].opacity = 0.7f;
  const RenderOptions o = smallOptions();
  for (const TransferFunction& tf : {TransferFunction{rampTf(*s->scene)}, TransferFunction{boundaryLh(*s->scene)},
                                     TransferFunction{band2D(*s->scene)}}) {
    PreparedTf p = prepareTransferFunction(*s->scene, tf, o);
    setLabelStyles(p, styles);
    compareOne(fmt::format("labels_{}", toString(kindOf(tf))), *s, tf, o, oblique(), 0.02, &p);
    RenderOptions btf = o;
    btf.mode = CompositingMode::BackToFront;
    compareOne(fmt::format("labels_{}_btf", toString(kindOf(tf))), *s, tf, btf, oblique(), 0.02, &p);
  }
}

// Real scans, cropped so that llvmpipe on two cores keeps the test short.
std::unique_ptr<Scene> realScan(const std::string& file, Dims crop) {
  const Volume full = readVolume(test::dataPath(file));
  const Dims n = full.dims();
  const Dims c{std::min(crop.x, n.x), std::min(crop.y, n.y), std::min(crop.z, n.z)};
  const Dims o{(n.x - c.x) / 2, (n.y - c.y) / 2, (n.z - c.z) / 2};
  Geometry g = full.geometry();
  g.dims = c;
  Volume v(g, full.type());
  const std::size_t vs = voxelSize(full.type());
  for (int64_t k = 0; k < c.z; ++k)
    for (int64_t j = 0; j < c.y; ++j)
      std::memcpy(v.mutableBytes() + static_cast<std::size_t>(c.index(0, j, k)) * vs,
                  full.bytes() + static_cast<std::size_t>(n.index(o.x, o.y + j, o.z + k)) * vs,
                  static_cast<std::size_t>(c.x) * vs);
  return makeScene(std::move(v), true);
}

void compareScan(const std::string& name, const Scene& s) {
  const RenderOptions o = smallOptions();
  compareOne(name + "_1d", s, rampTf(*s.scene), o);
  compareOne(name + "_2d", s, band2D(*s.scene), o);
  compareOne(name + "_lh", s, boundaryLh(*s.scene), o, oblique(), 0.02);
  RenderOptions flat = o;
  flat.shading = false;
  compareOne(name + "_lh_flat", s, boundaryLh(*s.scene), flat, oblique(), 0.02);
  RenderOptions mip = o;
  mip.mode = CompositingMode::MaximumIntensity;
  compareOne(name + "_mip", s, rampTf(*s.scene), mip);
}

TEST(GlRender, EngineMatchesCpu) {
  LHVIS_REQUIRE_DATA();
  ASSERT_TRUE(context());
  compareScan("engine", *realScan("engine/engine_256x256x128_uint8.nhdr", {128, 128, 96}));
}

TEST(GlRender, ToothMatchesCpu) {
  LHVIS_REQUIRE_DATA();
  ASSERT_TRUE(context());
  compareScan("tooth", *realScan("tooth/tooth.nrrd", {103, 94, 161}));
}

TEST(GlRender, HeadSqInt16MatchesCpu) {
  LHVIS_REQUIRE_DATA();
  ASSERT_TRUE(context());
  const auto s = realScan("headsq/headsq_64x64x93_int16.nhdr", {64, 64, 93});
  compareOne("headsq_1d", *s, rampTf(*s->scene, 0.3f), smallOptions(96, 96));
}

// --- the session's frames: uploads once, and large volumes ------------------------------------------

struct Inputs {
  std::shared_ptr<Volume> volume;
  std::shared_ptr<GradientField> gradient;
  std::shared_ptr<LhField> lh;
};

Inputs makeInputs(Volume v) {
  Inputs in;
  in.volume = std::make_shared<Volume>(std::move(v));
  in.gradient = std::make_shared<GradientField>(computeGradient(*in.volume, DerivativeOptions{}));
  in.lh = std::make_shared<LhField>(computeLh(*in.volume, *in.gradient, LhOptions{}));
  return in;
}

FrameInputs frameInputs(const Inputs& in, const TransferFunction& tf) {
  FrameInputs f;
  f.volume = in.volume;
  f.gradient = in.gradient;
  f.lh = in.lh;
  f.tf = std::make_shared<const TransferFunction>(tf);
  return f;
}

TEST(GlFrames, ASecondFrameOfTheSameSceneUploadsNothing) {
  GlContext* c = context();
  ASSERT_TRUE(c);
  const Inputs in = makeInputs(phantom(PhantomKind::NestedSpheres, {48, 48, 48}, VoxelType::UInt8));
  GlFrameRenderer r(c->info());
  const RenderScene probe(*in.volume, in.gradient.get(), in.lh.get());
  FrameInputs f = frameInputs(in, boundaryLh(probe));
  const RenderOptions o = smallOptions(64, 64);
  const RenderResult first = r.render(f, oblique(), o);
  const GlUploadStats u1 = r.uploads();
  EXPECT_EQ(u1.scenes, 1);
  EXPECT_EQ(u1.tables, 1);
  EXPECT_GT(u1.bytes, in.volume->voxelCount() * 8);  // the volume, the LH values and the gradient at least
  const RenderResult second = r.render(f, oblique(), o);
  EXPECT_EQ(r.uploads().total(), u1.total());
  EXPECT_EQ(r.uploads().bytes, u1.bytes);
  EXPECT_EQ(first.image.pixels, second.image.pixels);
  OrbitCamera turned = oblique();
  turned.azimuthDeg += 40;
  r.render(f, turned, o);  // a new camera is a new FrameParams only
  EXPECT_EQ(r.uploads().bytes, u1.bytes);
  // A new function: its tables and (empty) styles, not the scene.
  f.tf = std::make_shared<const TransferFunction>(rampTf(probe));
  r.render(f, turned, o);
  EXPECT_EQ(r.uploads().scenes, 1);
  EXPECT_EQ(r.uploads().tables, 2);
  // Labels and a restyle: the label volume once, then the styles only.
  const Dims n = in.volume->dims();
  f.labels = std::make_shared<const std::vector<uint16_t>>(static_cast<std::size_t>(n.count()), uint16_t{1});
  auto styles = std::make_shared<LabelStyleTable>();
  styles->styles.resize(2);
  styles->styles[1].opacity = 0.5f;
  f.labelStyles = styles;
  r.render(f, turned, o);
  const GlUploadStats u2 = r.uploads();
  EXPECT_EQ(u2.scenes, 1);
  EXPECT_EQ(u2.labels, u1.labels + 1);
  EXPECT_EQ(u2.tables, 2);
  auto restyled = std::make_shared<LabelStyleTable>(*styles);
  restyled->styles[1].opacity = 0.25f;
  f.labelStyles = restyled;
  r.render(f, turned, o);
  EXPECT_EQ(r.uploads().styles, u2.styles + 1);
  EXPECT_EQ(r.uploads().tables, 2);
  EXPECT_EQ(r.uploads().labels, u2.labels);
  EXPECT_EQ(r.uploads().scenes, 1);
  // The same frame on the CPU (the session's FrameCache) gives the same picture.
  FrameCache cpu;
  EXPECT_GE(psnr(cpu.render(f, turned, o).image, r.render(f, turned, o).image), kMinPsnr);
}

TEST(GlFrames, AVolumeAboveTheTextureLimitIsDownsampledNotBlack) {
  GlContext* c = context();
  ASSERT_TRUE(c);
  const Inputs in = makeInputs(phantom(PhantomKind::NestedSpheres, {96, 90, 84}, VoxelType::UInt16));
  const RenderScene probe(*in.volume, in.gradient.get(), in.lh.get());
  const OrbitCamera cam = oblique();
  const RenderOptions o = smallOptions(96, 96);
  for (const TransferFunction& tf : {TransferFunction{rampTf(probe)}, TransferFunction{boundaryLh(probe)}}) {
    const FrameInputs f = frameInputs(in, tf);
    GlLimits limits;
    limits.max3DTextureSize = 40;  // 96 -> 48 (level 1) is still too large; 24 (level 2) fits
    GlFrameRenderer r(c->info(), limits);
    const RenderResult gpu = r.render(f, cam, o);
    EXPECT_EQ(r.level(), 2);
    EXPECT_NE(r.note().find("level 2, 24x23x21"), std::string::npos) << r.note();
    EXPECT_GT(coverage(gpu.image), 0.05);
    // The CPU on the same downsampled inputs: the same picture.
    FrameCache cpu;
    const RenderResult reduced = cpu.render(downsampleFrameInputs(f, 2), cam, downsampledRenderOptions(o, 2));
    EXPECT_GE(psnr(reduced.image, gpu.image), kMinPsnr);
    // And close to the full-size CPU picture: a quarter of the resolution blurs edges, so the
    // bound is loose (measured 26-29 dB), but far above a blank or wrong picture (below 15).
    FrameCache full;
    const RenderResult fullCpu = full.render(f, cam, o);
    const double db = psnr(fullCpu.image, gpu.image);
    EXPECT_GE(db, 20.0);
    std::printf("%s: downsampled GPU vs full CPU %.1f dB\n", toString(kindOf(tf)), db);
  }
  // A memory budget below the full size: level 1 (an eighth of the bytes) fits.
  const FrameInputs f = frameInputs(in, TransferFunction{rampTf(probe)});
  GlLimits limits;
  limits.maxTextureBytes = glTextureBytes(f, 0) / 4;
  GlFrameRenderer r(c->info(), limits);
  const RenderResult gpu = r.render(f, cam, o);
  EXPECT_EQ(r.level(), 1);
  EXPECT_FALSE(r.note().empty());
  EXPECT_GT(coverage(gpu.image), 0.05);
  // Within the limits: level 0 and no note.
  GlFrameRenderer plain(c->info());
  plain.render(f, cam, o);
  EXPECT_EQ(plain.level(), 0);
  EXPECT_TRUE(plain.note().empty());
}

}  // namespace
}  // namespace lhvis
