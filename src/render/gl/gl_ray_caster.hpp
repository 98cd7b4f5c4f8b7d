#pragma once
// The OpenGL 4.5 ray caster: render/ray_kernel.hpp's march in a compute shader
// (src/render/gl/ray_cast.comp), over the same RenderScene and PreparedTf the CPU ray caster
// reads and the same FrameParams, uploaded unchanged as the shader's std140 uniform block.
//
// Data go to the GPU when they change, never per frame: the volume (R8 / R16 / R32F by voxel
// type, mapped back to the CPU's values in the shader), the gradient field (RGBA16F, or RGBA32F
// when its range does not fit half floats), the LH values (RG32F) and the per-brick maxima once
// per scene; the label volume (R16UI) once per label set; the table, the brick distance map
// (R8UI) and the cell masks (a storage buffer) once per prepared function; the label styles once
// per restyle. The caller says what changed with version numbers (GlSceneVersion); a frame whose
// versions are those of the previous one uploads nothing but its 448-byte FrameParams.
//
// GlFrameRenderer below does that bookkeeping for the session's FrameInputs and brings volumes
// that exceed the GPU's 3D texture size or memory down to a level that fits.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "render/camera.hpp"
#include "render/gl/gl_context.hpp"
#include "render/renderer.hpp"
#include "render/scene.hpp"
#include "session/frame_cache.hpp"

namespace lhvis {

// What a frame's data are, as versions: a number that changes whenever that part changes (any
// scheme; equal numbers promise equal data). scene: the volume, gradient field and LH values (and
// with them the brick grid); labels: the scene's label volume; tf: the prepared table and its
// empty-space maps; styles: the prepared label styles.
struct GlSceneVersion {
  uint64_t scene = 0, labels = 0, tf = 0, styles = 0;
  bool operator==(const GlSceneVersion&) const = default;
};

// Counters of what went to the GPU (uploads of each kind, and bytes in all), for tests and reports.
struct GlUploadStats {
  int64_t scenes = 0;  // volume + fields + brick maxima
  int64_t labels = 0;
  int64_t tables = 0;  // table + brick distances + cell masks
  int64_t styles = 0;
  int64_t bytes = 0;
  int64_t total() const { return scenes + labels + tables + styles; }
};

// The driver refused the memory for a scene's textures (GL_OUT_OF_MEMORY); nothing of it stays.
class GlOutOfMemoryError : public Error {
 public:
  using Error::Error;
};

class GlRayCaster {
 public:
  // Expects an OpenGL 4.5 context current on the calling thread for the object's whole life (a
  // GlContext, or the viewer's window). Compiles the shader; throws GlUnavailableError with the
  // driver's log when it does not compile or link.
  GlRayCaster();
  ~GlRayCaster();
  GlRayCaster(const GlRayCaster&) = delete;
  GlRayCaster& operator=(const GlRayCaster&) = delete;

  // One frame, read back into an RGBA8 image rounded as the CPU rounds (RenderResult::pixels,
  // with keepFloatPixels, holds those 8-bit values / 255: the shader writes bytes). Uploads what
  // version says changed since the previous call. stats: rays, raysHit (not counted: -1), bricks
  // and empty bricks; the shader counts no samples. Throws what makeFrameParams throws,
  // CancelledError when options.cancel is set, and GlOutOfMemoryError when the driver has no
  // memory for the scene (the next call uploads everything again).
  RenderResult render(const RenderScene& scene, const PreparedTf& tf, const GlSceneVersion& version,
                      const OrbitCamera& camera, const RenderOptions& options);
  // The same frame without reading it back, for timing: waits for earlier work (glFinish),
  // dispatches the shader and waits for it. Returns the wall-clock milliseconds of that (a timer
  // query would leave out the driver's submission; llvmpipe answers it with 0).
  double renderWithoutReadback(const RenderScene& scene, const PreparedTf& tf, const GlSceneVersion& version,
                               const OrbitCamera& camera, const RenderOptions& options);

  const GlUploadStats& uploads() const { return uploads_; }
  // The shader's FrameParams block as the driver laid it out: its size in bytes and each active
  // member's name (as GL reports it, e.g. "FrameParamsBlock.camera.eye") with its byte offset, for
  // the test that it is frame.hpp's layout on this driver.
  struct BlockMember {
    std::string name;
    int offset = 0;
  };
  int frameBlockSize() const;
  std::vector<BlockMember> frameBlockMembers() const;
  // Bytes of the textures and buffers held now.
  int64_t residentBytes() const;

 private:
  struct Impl;
  void sync(const RenderScene& scene, const PreparedTf& tf, const GlSceneVersion& version);
  void dispatch(const RenderScene& scene, const PreparedTf& tf, const OrbitCamera& camera,
                const RenderOptions& options);
  std::unique_ptr<Impl> impl_;
  GlUploadStats uploads_;
};

// Limits for GlFrameRenderer; 0 means the driver's.
struct GlLimits {
  int max3DTextureSize = 0;     // at most the driver's GL_MAX_3D_TEXTURE_SIZE
  int64_t maxTextureBytes = 0;  // 0: 80% of the available memory the driver reports (NVX), else none
};

// The GPU bytes the data of frames from in take at downsampling level `level` (0: full size).
int64_t glTextureBytes(const FrameInputs& in, int level);

// The inputs brought down by 2^level per axis (level >= 1): voxel i of the result is voxel
// 2^level i of the input, the volume and the gradient tent-filtered ([1 2 1] / 4 per axis and
// level, as float32), the LH values, f'' and the labels taken at that voxel; spacing times
// 2^level, origin and direction kept, so the box is the input's up to 2^level - 1 voxels at its far
// end. The transfer function and label styles are shared. Expects each side >= 2 after the
// reduction (the caller checks).
FrameInputs downsampleFrameInputs(const FrameInputs& in, int level);

// RenderOptions for frames of inputs downsampled by 2^level: the same step and reference step in
// millimetres (so the same opacity per mm), counted in the coarse voxels.
RenderOptions downsampledRenderOptions(const RenderOptions& options, int level);

// The session's frames on the GPU: a FrameCache of its own (scene and tables as the CPU builds
// them) and a GlRayCaster, with versions from the identity of the FrameInputs' parts. When the
// volume's data exceed the limits (a side above the 3D texture size, or more bytes than the
// memory budget), it renders downsampleFrameInputs at the smallest level that fits and says so in
// note(); when the driver still runs out of memory (GlOutOfMemoryError) it goes down a level and
// stays there. Never a crash or a black image for want of memory (a volume that fits at no level
// with sides >= 2 throws InputError("volume", ...)).
class GlFrameRenderer {
 public:
  // Expects the context info of the current context (GlContext::info or queryCurrentGlInfo).
  explicit GlFrameRenderer(const GlInfo& info, const GlLimits& limits = {});
  ~GlFrameRenderer();

  RenderResult render(const FrameInputs& in, const OrbitCamera& camera, const RenderOptions& options);
  // Milliseconds of the same frame without read-back (GlRayCaster::renderWithoutReadback).
  double timeFrame(const FrameInputs& in, const OrbitCamera& camera, const RenderOptions& options);

  // The downsampling level of the latest frame (0: full size) and, when above 0, one line saying
  // why and what is drawn ("" otherwise).
  int level() const { return level_; }
  const std::string& note() const { return note_; }
  const GlUploadStats& uploads() const { return caster_.uploads(); }
  const GlInfo& info() const { return info_; }
  // The effective limits (the driver's and the options' together).
  int max3DTextureSize() const { return maxSize_; }
  int64_t maxTextureBytes() const { return maxBytes_; }

 private:
  const FrameInputs& inputsFor(const FrameInputs& in, RenderOptions& options);
  GlSceneVersion versionOf(const FrameInputs& in, const RenderOptions& options);

  GlInfo info_;
  int maxSize_ = 0;
  int64_t maxBytes_ = 0;
  GlRayCaster caster_;
  FrameCache cache_;
  // The parts of the latest inputs (kept alive, so identities cannot be reused) and their versions.
  FrameInputs last_;
  bool lastOnTheFly_ = false;
  int lastLut1D_ = 0, lastLut2D_ = 0;
  GlSceneVersion version_;
  uint64_t counter_ = 0;
  // The downsampled inputs of the latest volume (when level_ > 0).
  FrameInputs source_;  // what reduced_ was made from
  FrameInputs reduced_;
  int level_ = 0;
  int minLevel_ = 0;  // raised when the driver ran out of memory
  std::string note_;
};

}  // namespace lhvis
