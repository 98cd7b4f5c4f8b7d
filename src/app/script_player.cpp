#include "app/script_player.hpp"

#include <sstream>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/user_file.hpp"

namespace lhvis::app {

ScriptPlayer::ScriptPlayer(const std::filesystem::path& script, double timeoutSeconds) : path_(script), timeout_(timeoutSeconds) {
  // A regular file of bounded size only (not /dev/zero or a FIFO, which would be read forever).
  std::istringstream in(readUserFile(script, "viewer script"));
  std::string text;
  int number = 0;
  while (std::getline(in, text)) {
    ++number;
    try {
      if (auto c = parseCommand(text)) lines_.push_back({number, text, std::move(*c)});
    } catch (const ScriptError& e) {
      throw InputError(fmt::format("{}:{}", script.string(), number), e.what());
    }
  }
}

void ScriptPlayer::fail(const Line& l, const std::string& what) const {
  throw InputError(fmt::format("{}:{}", path_.string(), l.number), what);
}

namespace {

// Commands that act on the clusters wait for the analysis, as a user waits for it to finish.
bool needsAnalysis(const Command& c) {
  return std::holds_alternative<cmd::Click>(c) || std::holds_alternative<cmd::ClusterVisible>(c) ||
         std::holds_alternative<cmd::ClusterOpacity>(c) || std::holds_alternative<cmd::ClusterColor>(c) ||
         std::holds_alternative<cmd::Merge>(c) || std::holds_alternative<cmd::ExportLabels>(c) ||
         std::holds_alternative<cmd::Wait>(c);
}

// Commands that record what is shown wait until it is all drawn.
bool needsIdle(const Command& c) { return std::holds_alternative<cmd::Screenshot>(c) || std::holds_alternative<cmd::State>(c); }

}  // namespace

ScriptPlayer::Step ScriptPlayer::step(Viewer& viewer, const std::function<void(Panel, const std::filesystem::path&)>& requestScreenshot) {
  if (screenshotPending_) return Step::Waiting;
  while (next_ < lines_.size() && !quit_) {
    const Line& l = lines_[next_];
    const bool mustWait = (needsAnalysis(l.command) && !viewer.settled()) || (needsIdle(l.command) && viewer.busy());
    if (mustWait) {
      const auto now = std::chrono::steady_clock::now();
      if (!waitingSince_) waitingSince_ = now;
      if (std::chrono::duration<double>(now - *waitingSince_).count() > timeout_)
        fail(l, fmt::format("{}: still waiting after {:.0f} s", l.text, timeout_));
      return Step::Waiting;
    }
    waitingSince_.reset();
    ++next_;
    if (std::holds_alternative<cmd::Wait>(l.command) && viewer.state().analysis == JobState::Failed)
      fail(l, "wait: the analysis failed: " + viewer.state().error);
    try {
      viewer.apply(l.command);
    } catch (const std::exception& e) {
      fail(l, e.what());
    }
    if (const auto* s = std::get_if<cmd::Screenshot>(&l.command)) {
      screenshotPending_ = true;
      requestScreenshot(s->panel, s->path);
      return Step::Waiting;
    }
    if (std::holds_alternative<cmd::Quit>(l.command)) quit_ = true;
    // Let a frame pass after commands that change what is drawn, so a drag-like sequence of
    // commands renders the way the mouse's would.
    if (!needsAnalysis(l.command) && !needsIdle(l.command)) return Step::Continue;
  }
  return next_ >= lines_.size() || quit_ ? Step::Finished : Step::Continue;
}

}  // namespace lhvis::app
