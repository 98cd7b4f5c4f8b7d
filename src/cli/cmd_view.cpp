// `lhvis view [VOLUME] [--script FILE]`: the interactive viewer (GLFW, Dear ImGui, OpenGL), where one
// click on a boundary in a slice view classifies a material (thesis 4.4.5, chapter 6).
#include <cstdio>

#include "cli/analysis_options.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#if LHVIS_HAVE_VIEWER
#include "app/gui/gui.hpp"
#endif
#if LHVIS_HAVE_GL
#include "render/gl/gl_context.hpp"
#endif

namespace lhvis::cli {
namespace {

struct ViewOptions {
  std::string volume;
  std::string script;
  std::string size = "1280x800";
  RunOptions run;
  bool noCache = false;
  std::string cacheDir;
  std::string renderer = "auto";
};

int runView(const ViewOptions& o) {
  applyRunOptions(o.run);
  int w = 0, h = 0;
  const auto x = o.size.find('x');
  try {
    if (x == std::string::npos) throw std::invalid_argument("no x");
    w = std::stoi(o.size.substr(0, x));
    h = std::stoi(o.size.substr(x + 1));
  } catch (const std::exception&) {
    throw InputError("--size " + o.size, "expected WIDTHxHEIGHT, e.g. 1280x800");
  }
  if (w < 320 || h < 240 || w > 8192 || h > 8192) throw InputError("--size " + o.size, "the window must be 320x240 to 8192x8192");
  if (o.renderer != "cpu" && o.renderer != "gpu" && o.renderer != "auto")
    throw InputError("--renderer " + o.renderer, "expected cpu, gpu or auto");
  if (o.renderer == "gpu") {
    // Forced: no viewer without the context (made again on the render thread, where it is used).
#if LHVIS_HAVE_GL
    try {
      GlContext::createHeadless();
    } catch (const GlUnavailableError& e) {
      throw InputError("--renderer gpu", e.what());
    }
#else
    throw InputError("--renderer gpu", "this lhvis was built without the OpenGL ray caster (LHVIS_BUILD_GL=OFF)");
#endif
  }
#if LHVIS_HAVE_VIEWER
  app::gui::ViewArguments a;
  a.renderer = o.renderer;
  a.volume = o.volume;
  a.script = o.script;
  a.width = w;
  a.height = h;
  a.store = openCache(o.noCache, o.cacheDir);
  return app::gui::runViewer(a);
#else
  throw InputError("view", "this lhvis was built without the viewer (LHVIS_BUILD_VIEWER=OFF)");
#endif
}

}  // namespace

void addViewCommand(CLI::App& app, int& exitStatus) {
  auto o = std::make_shared<ViewOptions>();
  CLI::App* cmd = app.add_subcommand("view", "The interactive viewer: slice views, the LH histogram, the one click, the 3D view");
  cmd->add_option("VOLUME", o->volume, "A volume to open (.nrrd/.nhdr, .mha/.mhd, .nii/.nii.gz, a DICOM folder)");
  cmd->add_option("--script", o->script,
                  "Play the commands of FILE (one per line: wait, click X Y Z, bandwidth B, screenshot PANEL FILE, state FILE, "
                  "quit, ...; see docs/viewer.md) and exit");
  cmd->add_option("--size", o->size, "Window size WIDTHxHEIGHT")->capture_default_str();
  cmd->add_flag("--no-cache", o->noCache, "Neither read nor write the cache of derived data");
  cmd->add_option("--cache-dir", o->cacheDir, "Cache folder");
  cmd->add_option("--threads", o->run.threads, "Worker threads (default: all cores)");
  cmd->add_option("--renderer", o->renderer,
                  "The 3D view's ray caster: auto (OpenGL when a hardware GPU is there, else the CPU), gpu (OpenGL 4.5, "
                  "llvmpipe included) or cpu")
      ->capture_default_str();
  cmd->callback([o, &exitStatus] { exitStatus = runView(*o); });
}

}  // namespace lhvis::cli
