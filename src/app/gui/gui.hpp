#pragma once
// The viewer's window: GLFW, Dear ImGui and OpenGL (through libepoxy). It draws the Viewer's state
// in resizable panels (three slice views, the 3D view, the LH histogram, the editors) and turns the
// mouse, the keyboard, dropped files and the menus into the Viewer's commands; a script, when
// given, issues commands the same way. Nothing here computes: the library and app/viewer do.
#include <memory>
#include <string>

#include "core/artifact_store.hpp"

namespace lhvis::app::gui {

struct ViewArguments {
  std::string volume;  // opened at start (may be empty)
  std::string script;  // played, then the viewer exits (may be empty)
  int width = 1280, height = 800;
  std::shared_ptr<ArtifactStore> store;
  // The 3D view's ray caster: "auto" (the OpenGL one when a hardware GPU is there, else the CPU),
  // "gpu" (the OpenGL one on any OpenGL 4.5, llvmpipe included) or "cpu".
  std::string renderer = "auto";
};

// Runs the viewer until its window closes, or until the script ends. Returns 0; 2 when the script
// fails (one line on stderr naming the script's line); 1 when no window or OpenGL context can be
// made (a message says why).
int runViewer(const ViewArguments& arguments);

}  // namespace lhvis::app::gui
