#pragma once
// The CPU ray caster: renders a RenderScene through an OrbitCamera with a transfer function into
// an 8-bit RGBA image, in parallel image tiles. The per-ray work is ray_kernel.hpp's, shared with
// the OpenGL ray caster; this file prepares the tables and the empty-space map (PreparedTf) and
// the frame's parameters (FrameParams, frame.hpp) that both ray casters read.
#include <cstdint>
#include <filesystem>
#include <vector>

#include "core/progress.hpp"
#include "io/png.hpp"
#include "render/camera.hpp"
#include "render/frame.hpp"
#include "render/scene.hpp"
#include "tf/label_style.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis {

struct RenderOptions {
  int width = 512, height = 512;
  CompositingMode mode = CompositingMode::FrontToBack;
  double step = 0.5;           // sample distance in voxels of the smallest spacing
  double referenceStep = 1.0;  // the step (same unit) the transfer function's opacities are given for
  bool shading = true;
  Material material;
  // Toward the light, in the camera frame (x right, y up, z toward the viewer); a headlight from
  // the upper left by default, so that shapes read the way they do under a lamp.
  Vec3d lightDirection{-0.4, 0.5, 1.0};
  bool onTheFlyGradient = false;  // ignore the scene's gradient field and differentiate per sample
  bool earlyRayTermination = true;
  // Front-to-back stops once the opacity reaches this. 1 - 0.5/255 keeps every pixel within one
  // 8-bit level of the full march (what is left can change a channel by at most 1 - this).
  double terminationOpacity = 0.998;
  bool emptySpaceSkipping = true;
  Color4 background{0, 0, 0, 1};  // straight colour and opacity behind the volume
  int tileSize = 16;              // pixels per tile side (the unit of parallel work)
  int lutSize1D = 1024;           // texels of the 1D table
  int lutSize2D = 256;            // texels per side of the intensity x gradient-magnitude table
  bool keepFloatPixels = false;   // also return the unrounded float image (RenderResult::pixels)
  // When set, render() checks it before each tile and throws CancelledError once it is set (the
  // viewer drops a frame a newer one replaces). Not part of the picture.
  const CancelToken* cancel = nullptr;
};

// Work counters of a frame, summed over its rays (deterministic: integers).
struct RenderStats {
  int64_t rays = 0;            // pixels
  int64_t raysHit = 0;         // rays that meet the volume box
  int64_t samples = 0;         // samples classified through the transfer function
  int64_t samplesSkipped = 0;  // lattice samples passed over by empty-space skipping (bricks and cells)
  int64_t leaps = 0;           // empty-space leaps (each over one or more empty bricks)
  int64_t raysTerminated = 0;  // rays stopped by early ray termination
  int64_t bricks = 0;          // bricks in the grid
  int64_t bricksEmpty = 0;     // bricks the transfer function gives zero opacity throughout
};

// The transfer function as the kernels need it for one scene: its table, the gradient weight and
// the empty-space distance map. Build once and reuse for many frames (a turntable).
struct PreparedTf {
  TfKind kind = TfKind::Intensity1D;
  LookupTable table;
  float gradientWeightInv = 0;         // LH: 1 / reference |g|, 0: no weighting
  double gradientReference = 0;        // LH: the reference |g| used (for reports)
  std::vector<uint8_t> brickDistance;  // per brick: Chebyshev distance to a brick that may contribute (0: may)
  // Per brick that may contribute, cellWords 32-bit words with one bit per cell (local x fastest;
  // bit b in word b >> 5): the cell's eight voxels can give opacity (zero for the other bricks).
  std::vector<uint32_t> cellMasks;
  int cellWords = 1;
  Vec3f occupiedLo, occupiedHi;  // index-space box of the bricks that may contribute
  int64_t bricksEmpty = 0;
  bool usesFieldGradient = false;  // the distance map relied on the precomputed |g| ranges
  // The label styles (setLabelStyles) as texels, labelStyleTexels' encoding; empty: none, and the
  // frame ignores the scene's labels. Nothing above depends on them.
  std::vector<Color4> labelStyles;
};

// Rasterizes tf for the scene (1D over the volume's range; 2D over the range x [0, max |g|]; LH on
// its grid) and finds the bricks it gives zero opacity. Throws InputError("transfer function", ...)
// for an LH function without LH values in the scene, or for a histogram kind (standard/mirrored)
// other than the scene's; validation errors of tf as InputError("transfer function", ...).
//
// previous (optional): the function prepared before for the same scene and options. When the new
// table gives opacity > 0 at exactly the texels where previous's does (a new colour, or opacities
// that change but stay above zero: the viewer's click and its colour edits), its empty-space maps
// are the same and are copied instead of computed again (milliseconds instead of tens of them).
PreparedTf prepareTransferFunction(const RenderScene& scene, const TransferFunction& tf, const RenderOptions& options,
                                   const PreparedTf* previous = nullptr);

// Restyles the labels: replaces tf's label styles by the table's texels (labelStyleTexels) and
// touches nothing else. The tables, the empty-space maps and the occupied box stay valid because
// a style only removes opacity or changes a colour, so a restyle (the viewer's click that hides or
// recolours one object) costs microseconds, not a prepareTransferFunction; the next frame shows
// it. Styles apply to frames of a scene with labels (RenderScene::setLabels); a PreparedTf from
// prepareTransferFunction has none. Throws InputError("label styles", ...) from
// validateLabelStyles, leaving tf unchanged.
void setLabelStyles(PreparedTf& tf, const LabelStyleTable& styles);

// The parameters of one frame (frame.hpp) for the camera's resolved frame: the transforms into
// index space and the grid frame, the light in the grid frame, the step in mm and its opacity
// correction ratio, the shading threshold, the premultiplied background, the table domains, the
// brick grid, the pixel rectangle that can meet what tf may contribute, and the label switch (on
// when the scene has labels and tf label styles). Expects camera from
// resolveCamera for this scene and options' size, tf from prepareTransferFunction for this scene.
// Throws what render throws for bad options or a tf that does not fit the scene, and
// InputError("volume", ...) for a singular direction matrix.
FrameParams makeFrameParams(const RenderScene& scene, const CameraFrame& camera, const PreparedTf& tf,
                            const RenderOptions& options);

struct RenderResult {
  Image8 image;                // RGBA, 8 bits, straight alpha, rows top to bottom
  std::vector<Color4> pixels;  // with keepFloatPixels: the same in float, before rounding (straight alpha)
  RenderStats stats;
};

// Throws OptionError naming the RenderOptions field when an option is out of range (see render).
// The ranges: image sides in [1, 16384] pixels and at most 8192x8192 pixels in all, step in
// [0.001, 1000] voxels; OptionError otherwise.
inline constexpr int kMaxImageSide = 16384;
inline constexpr int64_t kMaxImagePixels = int64_t{8192} * 8192;
inline constexpr double kMinRenderStep = 1e-3, kMaxRenderStep = 1000;
void validate(const RenderOptions& options);

// Renders one frame. Results are identical for any thread count. Throws OptionError naming the
// RenderOptions field for a size outside [1, 16384], a non-positive or non-finite step or
// reference step, a termination opacity outside (0, 1], a tile size outside [1, 1024], a
// background outside [0, 1], negative material coefficients or a zero light direction;
// OptionError naming the OrbitCamera field from resolveCamera; InputError("transfer function", ...) when tf does not fit the scene (for the
// overload that prepares it, see prepareTransferFunction). A PreparedTf must come from this scene
// and options (the same shading/gradient choice).
RenderResult render(const RenderScene& scene, const OrbitCamera& camera, const PreparedTf& tf,
                    const RenderOptions& options);
RenderResult render(const RenderScene& scene, const OrbitCamera& camera, const TransferFunction& tf,
                    const RenderOptions& options);

}  // namespace lhvis
