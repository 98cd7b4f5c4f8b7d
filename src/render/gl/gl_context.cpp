#include "render/gl/gl_context.hpp"

#include <dlfcn.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <vector>

#include <epoxy/egl.h>
#include <epoxy/gl.h>
#include <fmt/format.h>

namespace lhvis {

bool isSoftwareRenderer(std::string_view glRenderer) {
  std::string r(glRenderer);
  for (char& c : r) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (const char* name : {"llvmpipe", "softpipe", "software rasterizer", "swrast", "lavapipe"})
    if (r.find(name) != std::string::npos) return true;
  return false;
}

GlInfo queryCurrentGlInfo(std::string platform) {
  GlInfo info;
  info.platform = std::move(platform);
  auto str = [](GLenum name) {
    const GLubyte* s = glGetString(name);
    return s ? std::string(reinterpret_cast<const char*>(s)) : std::string();
  };
  info.vendor = str(GL_VENDOR);
  info.renderer = str(GL_RENDERER);
  info.version = str(GL_VERSION);
  info.software = isSoftwareRenderer(info.renderer);
  GLint v = 0;
  glGetIntegerv(GL_MAX_3D_TEXTURE_SIZE, &v);
  info.max3DTextureSize = v;
  GLint64 block = 0;
  glGetInteger64v(GL_MAX_SHADER_STORAGE_BLOCK_SIZE, &block);
  info.maxStorageBlockBytes = block;
  if (epoxy_has_gl_extension("GL_NVX_gpu_memory_info")) {
    GLint kib = 0;
    glGetIntegerv(GL_GPU_MEMORY_INFO_CURRENT_AVAILABLE_VIDMEM_NVX, &kib);
    info.availableMemoryKiB = kib;
  }
  return info;
}

struct GlContext::Impl {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
};

GlContext::GlContext() : impl_(std::make_unique<Impl>()) {}

GlContext::~GlContext() {
  if (impl_->display != EGL_NO_DISPLAY) {
    eglMakeCurrent(impl_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    if (impl_->context != EGL_NO_CONTEXT) eglDestroyContext(impl_->display, impl_->context);
    // No eglTerminate: EGL hands out one display per platform and device, which other contexts
    // of this process may still use.
  }
}

void GlContext::makeCurrent() {
  if (!eglMakeCurrent(impl_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, impl_->context))
    throw GlUnavailableError(fmt::format("eglMakeCurrent failed (EGL error 0x{:x})", eglGetError()));
}

namespace {

// A 4.5 core context on an initialized display, current without a surface; the reason otherwise.
bool tryDisplay(EGLDisplay dpy, EGLDisplay& outDisplay, EGLContext& outContext, std::string& why) {
  EGLint major = 0, minor = 0;
  if (dpy == EGL_NO_DISPLAY) {
    why = "no display";
    return false;
  }
  if (!eglInitialize(dpy, &major, &minor)) {
    why = fmt::format("eglInitialize failed (0x{:x})", eglGetError());
    return false;
  }
  auto fail = [&](std::string w) {  // the display stays initialized (see ~GlContext)
    why = std::move(w);
    return false;
  };
  if (!epoxy_has_egl_extension(dpy, "EGL_KHR_surfaceless_context")) return fail("no EGL_KHR_surfaceless_context");
  if (!eglBindAPI(EGL_OPENGL_API)) return fail("eglBindAPI(EGL_OPENGL_API) failed");
  EGLConfig config = nullptr;
  if (!epoxy_has_egl_extension(dpy, "EGL_KHR_no_config_context")) {
    const EGLint attribs[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_NONE};
    EGLint n = 0;
    if (!eglChooseConfig(dpy, attribs, &config, 1, &n) || n < 1) return fail("no OpenGL config");
  }
  const EGLint ctxAttribs[] = {
      EGL_CONTEXT_MAJOR_VERSION,           4,       EGL_CONTEXT_MINOR_VERSION, 5, EGL_CONTEXT_OPENGL_PROFILE_MASK,
      EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
  EGLContext ctx = eglCreateContext(dpy, config, EGL_NO_CONTEXT, ctxAttribs);
  if (ctx == EGL_NO_CONTEXT) return fail(fmt::format("no OpenGL 4.5 core context (0x{:x})", eglGetError()));
  if (!eglMakeCurrent(dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, ctx)) {
    eglDestroyContext(dpy, ctx);
    return fail(fmt::format("eglMakeCurrent failed (0x{:x})", eglGetError()));
  }
  if (epoxy_gl_version() < 45) {
    eglMakeCurrent(dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    eglDestroyContext(dpy, ctx);
    return fail(fmt::format("OpenGL {}.{} only", epoxy_gl_version() / 10, epoxy_gl_version() % 10));
  }
  outDisplay = dpy;
  outContext = ctx;
  return true;
}

}  // namespace

std::unique_ptr<GlContext> GlContext::createHeadless(Prefer prefer) {
  // libepoxy loads libEGL on the first EGL call and aborts the process when it is not there:
  // look for it first, so that a machine without EGL gets a message instead.
  if (void* lib = dlopen("libEGL.so.1", RTLD_LAZY | RTLD_LOCAL)) {
    dlclose(lib);
  } else {
    throw GlUnavailableError(
        "no OpenGL context: libEGL.so.1 is not installed (Debian: libegl1, and a driver: "
        "libegl-mesa0 or NVIDIA's)");
  }
  // Mesa's EGL prints a warning per platform that fails, on several lines; what failed is in the
  // one message thrown below instead (a user's EGL_LOG_LEVEL is kept).
  setenv("EGL_LOG_LEVEL", "fatal", 0);
  std::unique_ptr<GlContext> c(new GlContext());
  std::vector<std::string> tried;
  EGLDisplay& display = c->impl_->display;
  EGLContext& context = c->impl_->context;
  std::string why;

  // 1. EGL devices (NVIDIA's headless path; Mesa lists its own, software ones included).
  if (epoxy_has_egl_extension(EGL_NO_DISPLAY, "EGL_EXT_device_enumeration") &&
      epoxy_has_egl_extension(EGL_NO_DISPLAY, "EGL_EXT_platform_device")) {
    EGLint count = 0;
    eglQueryDevicesEXT(0, nullptr, &count);
    std::vector<EGLDeviceEXT> devices(static_cast<std::size_t>(std::max(count, 0)));
    if (count > 0) eglQueryDevicesEXT(count, devices.data(), &count);
    // Hardware devices first: a software one (EGL_MESA_device_software) only when nothing else works.
    std::stable_partition(devices.begin(), devices.end(), [](EGLDeviceEXT d) {
      const char* ext = eglQueryDeviceStringEXT(d, EGL_EXTENSIONS);
      return !(ext && std::string_view(ext).find("EGL_MESA_device_software") != std::string_view::npos);
    });
    for (std::size_t i = 0; i < devices.size(); ++i) {
      const char* ext = eglQueryDeviceStringEXT(devices[i], EGL_EXTENSIONS);
      const bool software = ext && std::string_view(ext).find("EGL_MESA_device_software") != std::string_view::npos;
      if (software) continue;  // Mesa's surfaceless platform below gives the same llvmpipe
      EGLDisplay dpy = eglGetPlatformDisplayEXT(EGL_PLATFORM_DEVICE_EXT, devices[i], nullptr);
      if (tryDisplay(dpy, display, context, why)) {
        c->info_ = queryCurrentGlInfo("EGL device");
        return c;
      }
      tried.push_back(fmt::format("EGL device {}: {}", i, why));
    }
    if (devices.empty())
      tried.push_back("EGL devices: none");
    else if (tried.empty())
      tried.push_back("EGL devices: software ones only (Mesa's surfaceless platform is tried for those)");
  } else {
    tried.push_back("EGL devices: no EGL_EXT_platform_device");
  }
  // With Prefer::Hardware the platforms below may still give a hardware GPU (a Mesa driver for
  // AMD or Intel); a software rasterizer there is refused.
  // 2. Mesa's surfaceless platform.
  if (epoxy_has_egl_extension(EGL_NO_DISPLAY, "EGL_MESA_platform_surfaceless")) {
    EGLDisplay dpy = eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
    if (tryDisplay(dpy, display, context, why)) {
      c->info_ = queryCurrentGlInfo("EGL surfaceless");
      if (prefer == Prefer::Hardware && c->info_.software)
        throw GlUnavailableError(fmt::format("no hardware GPU: the only OpenGL is {}", c->info_.renderer));
      return c;
    }
    tried.push_back("EGL surfaceless: " + why);
  } else {
    tried.push_back("EGL surfaceless: no EGL_MESA_platform_surfaceless");
  }
  // 3. The default display (whatever EGL_PLATFORM or the installation selects).
  if (tryDisplay(eglGetDisplay(EGL_DEFAULT_DISPLAY), display, context, why)) {
    c->info_ = queryCurrentGlInfo("EGL default display");
    if (prefer == Prefer::Hardware && c->info_.software)
      throw GlUnavailableError(fmt::format("no hardware GPU: the only OpenGL is {}", c->info_.renderer));
    return c;
  }
  tried.push_back("EGL default display: " + why);
  display = EGL_NO_DISPLAY;
  std::string all;
  for (const std::string& t : tried) all += (all.empty() ? "" : "; ") + t;
  throw GlUnavailableError("no OpenGL 4.5 core context through EGL (" + all + ")");
}

}  // namespace lhvis
