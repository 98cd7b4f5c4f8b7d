#pragma once
// Everything the ray march needs for one frame that is not a data pointer: the camera, the
// transforms into index space and the grid frame, the lattice step and its opacity correction,
// the shading and compositing switches, the table domains, the brick grid's sizes, the pixel
// rectangle worth tracing and the label switch. makeFrameParams (renderer.hpp) computes it in one
// place; the CPU ray march (ray_kernel.hpp) reads it, and the OpenGL ray caster uploads it
// unchanged as a uniform block whose GLSL declaration mirrors this struct member for member.
//
// Layout: GLSL's std140 rules, checked below. Every Vec3f starts at a multiple of 16 bytes and
// is followed by one 4-byte scalar (std140 packs a float or int into a vec3's fourth slot);
// matrices are three rows padded to 4 floats (`layout(row_major) mat3`); nested structs
// (CameraFrame, Color4, Material, the table domains) are multiples of 16 bytes; switches are
// 32-bit ints (1 on, 0 off) and enums their numbers in ray_constants.h. No pointers, no bool, no
// 64-bit integers (GLSL 4.5 has none).
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "core/vec.hpp"
#include "render/camera.hpp"
#include "render/ray_constants.h"
#include "render/shading.hpp"
#include "tf/tf_lookup.hpp"

namespace lhvis {

enum class CompositingMode : uint8_t {
  FrontToBack = LHVIS_MODE_FRONT_TO_BACK,  // thesis Eq. 1.2, with early ray termination
  BackToFront = LHVIS_MODE_BACK_TO_FRONT,  // thesis Eq. 1.3
  // Thesis Eq. 1.4: the sample of highest intensity, classified by the TF.
  MaximumIntensity = LHVIS_MODE_MAXIMUM_INTENSITY,
};

// The enums below render/ keep their own numbers (tf does not depend on render); these checks
// keep them equal to the ones GLSL sees.
static_assert(static_cast<int>(TfKind::Intensity1D) == LHVIS_TF_INTENSITY_1D);
static_assert(static_cast<int>(TfKind::IntensityGradient2D) == LHVIS_TF_INTENSITY_GRADIENT_2D);
static_assert(static_cast<int>(TfKind::Lh) == LHVIS_TF_LH);
static_assert(static_cast<int>(LutFilter::Linear) == LHVIS_FILTER_LINEAR);
static_assert(static_cast<int>(LutFilter::Nearest) == LHVIS_FILTER_NEAREST);
static_assert(kLabelKeepColor == static_cast<float>(LHVIS_LABEL_KEEP_COLOR));

// 3x3 matrix by rows, each padded to 4 floats (std140 `layout(row_major) mat3`, or `vec4[3]`).
struct Mat3f {
  struct Row {
    Vec3f v;
    float pad = 0;
  };
  Row row[3];
  Vec3f operator*(const Vec3f& p) const { return {dot(row[0].v, p), dot(row[1].v, p), dot(row[2].v, p)}; }
};

// A table's domain and size without its texels (LutView1D / LutView2D less the pointer and the
// filter, which each TF kind fixes); scale = lutScale(lo, hi, size).
struct LutParams1D {
  float lo = 0, hi = 1, scale = 0;
  int32_t size = 0;
};
struct LutParams2D {
  float xLo = 0, xHi = 1, yLo = 0, yHi = 1;
  float xScale = 0, yScale = 0;
  int32_t width = 0, height = 0;
};

struct FrameParams {
  CameraFrame camera;  // world space (LPS mm)
  // World -> index space, S^-1 D^-1 about the world position of voxel 0 (worldOrigin); world ->
  // the grid's frame for directions, D^-1 (the frame gradients and the light are given in).
  Mat3f worldToIndex;
  Mat3f worldToGrid;
  Vec3f worldOrigin;
  float step = 0.5f;  // mm between samples
  Vec3f toLight;      // unit vector toward the light, grid frame
  float invStep = 2.0f;
  Vec3f boxHi;             // (nx - 1, ny - 1, nz - 1): the volume box is [0, boxHi] in index space
  float stepRatio = 0.5f;  // step / reference step: the opacity correction exponent
  Vec3f halfInvSpacing;    // 1 / (2 spacing): on-the-fly central differences in value per mm
  float terminationOpacity = 0.998f;
  Vec3f occupiedLo;        // index-space box around the bricks that may contribute (lo > hi: none)
  float minGradient2 = 0;  // shading: below this |g|^2 a sample has no normal
  Vec3f occupiedHi;
  float gradientWeightInv = 0;  // LH: 1 / reference |g| (thesis 4.5.3); 0: no gradient weighting
  Color4 background;            // premultiplied colour and opacity behind the volume
  Material material;
  LutParams1D lut1D;  // TfKind::Intensity1D
  LutParams2D lut2D;  // TfKind::IntensityGradient2D (x: value, y: |g|) and TfKind::Lh (x: F_L, y: F_H)
  int32_t volumeX = 0, volumeY = 0, volumeZ = 0;  // voxels per axis (each >= 2)
  int32_t mode = LHVIS_MODE_FRONT_TO_BACK;        // LHVIS_MODE_*
  int32_t tfKind = LHVIS_TF_INTENSITY_1D;         // LHVIS_TF_*
  int32_t shading = 1;
  int32_t earlyTermination = 1;
  int32_t emptySpaceSkipping = 1;
  int32_t precomputedGradient = 0;  // 1: interpolate the gradient field, 0: central differences on the fly
  // The brick grid (Kruger and Westermann, thesis 1.3.4): brick b covers the cells whose lower
  // corner lies in [b B, (b + 1) B - 1] on each axis (B = 1 << brickShift), i.e. the voxels
  // [b B, b B + B].
  int32_t bricksX = 0, bricksY = 0, bricksZ = 0;
  int32_t brickShift = 2;
  int32_t cellMasks = 0;  // 1: per brick that may contribute, cellWords 32-bit words of cell bits
  int32_t cellWords = 1;
  int32_t pad0 = 0;
  // The pixels whose rays can meet what may contribute, [rectX0, rectX1) x [rectY0, rectY1); the
  // others get the background without a ray.
  int32_t rectX0 = 0, rectY0 = 0, rectX1 = 0, rectY1 = 0;
  // Per-label styles (docs/rendering.md, "Labels"): 1 when the scene has a label volume and the
  // prepared TF a style table of labelCount texels (then every classified sample looks up the
  // label of its nearest voxel and that label's style); 0 and 0 otherwise.
  int32_t labels = 0;
  int32_t labelCount = 0;
  int32_t pad1 = 0, pad2 = 0;
};

// The std140 layout the GLSL block mirrors (offsets in bytes).
static_assert(std::is_standard_layout_v<FrameParams> && std::is_trivially_copyable_v<FrameParams>);
static_assert(sizeof(Vec3f) == 12 && sizeof(Color4) == 16 && sizeof(Material) == 16);
static_assert(sizeof(CameraFrame) == 80 && offsetof(CameraFrame, forward) == 16 && offsetof(CameraFrame, right) == 32 &&
              offsetof(CameraFrame, up) == 48 && offsetof(CameraFrame, width) == 64);
static_assert(sizeof(Mat3f) == 48 && sizeof(LutParams1D) == 16 && sizeof(LutParams2D) == 32);
static_assert(offsetof(FrameParams, worldToIndex) == 80 && offsetof(FrameParams, worldToGrid) == 128);
static_assert(offsetof(FrameParams, worldOrigin) == 176 && offsetof(FrameParams, step) == 188);
static_assert(offsetof(FrameParams, toLight) == 192 && offsetof(FrameParams, invStep) == 204);
static_assert(offsetof(FrameParams, boxHi) == 208 && offsetof(FrameParams, stepRatio) == 220);
static_assert(offsetof(FrameParams, halfInvSpacing) == 224 && offsetof(FrameParams, terminationOpacity) == 236);
static_assert(offsetof(FrameParams, occupiedLo) == 240 && offsetof(FrameParams, minGradient2) == 252);
static_assert(offsetof(FrameParams, occupiedHi) == 256 && offsetof(FrameParams, gradientWeightInv) == 268);
static_assert(offsetof(FrameParams, background) == 272 && offsetof(FrameParams, material) == 288);
static_assert(offsetof(FrameParams, lut1D) == 304 && offsetof(FrameParams, lut2D) == 320);
static_assert(offsetof(FrameParams, volumeX) == 352 && offsetof(FrameParams, mode) == 364);
static_assert(offsetof(FrameParams, tfKind) == 368 && offsetof(FrameParams, emptySpaceSkipping) == 380);
static_assert(offsetof(FrameParams, precomputedGradient) == 384 && offsetof(FrameParams, bricksX) == 388);
static_assert(offsetof(FrameParams, brickShift) == 400 && offsetof(FrameParams, cellWords) == 408);
static_assert(offsetof(FrameParams, rectX0) == 416 && offsetof(FrameParams, rectY1) == 428);
static_assert(offsetof(FrameParams, labels) == 432 && offsetof(FrameParams, labelCount) == 436);
static_assert(sizeof(FrameParams) == 448 && sizeof(FrameParams) % 16 == 0);

}  // namespace lhvis
