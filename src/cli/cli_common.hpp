#pragma once
// Helpers shared by the subcommands of the `lhvis` program (thin: parsing, printing, progress bar).
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "core/progress.hpp"
#include "io/volume_io.hpp"

namespace lhvis::cli {

// How to read the input volume: --raw, --spacing, --series.
struct InputOptions {
  std::string path;
  std::string raw;
  std::vector<double> spacing;
  std::string series;
};
// Adds the positional VOLUME and the reading flags to a subcommand.
void addInputOptions(CLI::App* cmd, InputOptions& o);
Volume loadInput(const InputOptions& o, ReadReport* report = nullptr);

// Options every computing subcommand has.
struct RunOptions {
  bool quiet = false;
  int threads = 0;
};
void addRunOptions(CLI::App* cmd, RunOptions& o);
// Applies --threads.
void applyRunOptions(const RunOptions& o);

// A progress bar with an ETA on stderr, drawn for stages that run longer than a second and only
// when stderr is a terminal (unless forced, for tests).
class TerminalProgress final : public ProgressSink {
 public:
  explicit TerminalProgress(bool enabled);
  void beginStage(const std::string& name, uint64_t total) override;
  void update(uint64_t done, uint64_t total) override;
  void endStage(bool completed) override;

 private:
  void draw(uint64_t done, uint64_t total, bool final);
  bool enabled_;
  std::mutex mutex_;
  std::string stage_;
  std::chrono::steady_clock::time_point start_;
  bool drawn_ = false;
};

// Creates the output folder (and parents). Throws InputError if that fails.
void ensureDirectory(const std::filesystem::path& dir);

}  // namespace lhvis::cli
