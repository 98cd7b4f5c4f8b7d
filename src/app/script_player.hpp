#pragma once
// `lhvis view --script FILE`: plays one command per line through the viewer, as a user would
// issue them, and tells the GUI when to take a screenshot. A line waits where the user would:
// `wait` until the analysis (and a pending labelling) is done, commands on clusters (click,
// cluster, merge, export-labels) likewise, and `screenshot` and `state` until everything the
// current state needs is drawn (the full-resolution 3D frame included).
#include <chrono>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "app/commands.hpp"
#include "app/viewer.hpp"

namespace lhvis::app {

class ScriptPlayer {
 public:
  // Reads and parses the whole script first, so that a line that is not a command stops it before
  // anything runs. Throws InputError naming the file and line ("run.txt:3: unknown command ...").
  explicit ScriptPlayer(const std::filesystem::path& script, double timeoutSeconds = 600);

  enum class Step { Continue, Waiting, Finished };
  // Plays lines until one has to wait for the viewer (or for a screenshot) or the script ends.
  // requestScreenshot is called for a screenshot line; the GUI takes it at the end of the frame
  // and then calls screenshotTaken(). Throws InputError naming the file and line when a line fails
  // or waits longer than the timeout.
  Step step(Viewer& viewer, const std::function<void(Panel, const std::filesystem::path&)>& requestScreenshot);
  void screenshotTaken() { screenshotPending_ = false; }
  bool quit() const { return quit_; }

 private:
  struct Line {
    int number;
    std::string text;
    Command command;
  };
  [[noreturn]] void fail(const Line& l, const std::string& what) const;

  std::filesystem::path path_;
  double timeout_;
  std::vector<Line> lines_;
  std::size_t next_ = 0;
  bool screenshotPending_ = false, quit_ = false;
  std::optional<std::chrono::steady_clock::time_point> waitingSince_;
};

}  // namespace lhvis::app
