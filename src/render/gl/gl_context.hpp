#pragma once
// A headless OpenGL 4.5 core context through EGL, with no window and no display server: NVIDIA's
// device platform (EGL_EXT_platform_device) for a hardware GPU, Mesa's surfaceless platform
// (EGL_MESA_platform_surfaceless: llvmpipe, or a Mesa hardware driver) otherwise. The EGL and GL
// handles stay in the implementation; only src/render/gl and src/app/gui include GL headers.
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "core/error.hpp"

namespace lhvis {

// No OpenGL 4.5 core context could be made (no EGL, no platform, no driver with 4.5, a context
// that cannot be made current). what() says which steps were tried and why each failed, on one line.
class GlUnavailableError : public Error {
 public:
  using Error::Error;
};

// What the driver says about itself (glGetString and glGetIntegerv of the current context).
struct GlInfo {
  std::string platform;  // "EGL device", "EGL surfaceless", "EGL default display", or "current" (a window's)
  std::string vendor, renderer, version;
  bool software = false;             // a software rasterizer (llvmpipe, softpipe, swrast): not a hardware GPU
  int max3DTextureSize = 0;          // GL_MAX_3D_TEXTURE_SIZE
  int64_t maxStorageBlockBytes = 0;  // GL_MAX_SHADER_STORAGE_BLOCK_SIZE
  int64_t availableMemoryKiB = -1;   // GL_NVX_gpu_memory_info's current available memory; -1: unknown
};

// True for the renderer strings of Mesa's software rasterizers ("llvmpipe (LLVM 15.0.6, 256 bits)",
// "softpipe", "Software Rasterizer", "swrast").
bool isSoftwareRenderer(std::string_view glRenderer);

// Queries the current context (any: EGL's or a window's). Expects a current context with GL >= 4.5.
GlInfo queryCurrentGlInfo(std::string platform);

class GlContext {
 public:
  enum class Prefer { Any, Hardware };
  // Makes a headless 4.5 core context and makes it current on the calling thread. Tries the EGL
  // devices (hardware ones first; with Prefer::Hardware, software devices are skipped there), then
  // Mesa's surfaceless platform, then the default display. Throws GlUnavailableError with every
  // reason when none works.
  static std::unique_ptr<GlContext> createHeadless(Prefer prefer = Prefer::Any);
  ~GlContext();
  GlContext(const GlContext&) = delete;
  GlContext& operator=(const GlContext&) = delete;

  // Makes the context current on the calling thread (a context is current on one thread at a time).
  void makeCurrent();
  const GlInfo& info() const { return info_; }

 private:
  struct Impl;
  GlContext();
  std::unique_ptr<Impl> impl_;
  GlInfo info_;
};

}  // namespace lhvis
