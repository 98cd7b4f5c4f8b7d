#pragma once
// Helpers shared by the subcommands of the `lhvis` program (thin: parsing, printing, progress bar).
#include <filesystem>
#include <functional>
#include <map>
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
// The reading options of --raw, --spacing and --series (InputError naming the input for a bad --raw).
ReadOptions readOptions(const InputOptions& o);

// Options every computing subcommand has.
struct RunOptions {
  bool quiet = false;
  int threads = 0;
};
void addRunOptions(CLI::App* cmd, RunOptions& o);
// Applies --threads (InputError for a count outside 0..kMaxThreads).
inline constexpr int kMaxThreads = 1024;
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

// The flags a subcommand sets the library's option fields with, so that an OptionError from the
// library ("MeanShiftOptions.bandwidth: 0 must be > 0") reaches the user under the flag they typed
// ("--bandwidth: 0 must be > 0"): every value is validated once, in the library.
class FlagNames {
 public:
  void add(const std::string& field, const std::string& flag) { byField_[field] = flag; }
  // The flag for a field; the field itself when no flag sets it.
  std::string flagFor(const std::string& field) const;

 private:
  std::map<std::string, std::string> byField_;
};
// Runs fn; an OptionError is rethrown as an InputError under the field's flag.
void runWithFlagNames(const FlagNames& names, const std::function<void()>& fn);

// Creates the output folder (and parents). Throws InputError if that fails.
void ensureDirectory(const std::filesystem::path& dir);

// A size in bytes as typed after flag: "4G", "4GiB", "1.5g", "512M", "100k", "123456" (binary
// units). Throws InputError naming the flag and the text.
uint64_t parseByteSize(const std::string& flag, const std::string& text);
double gib(uint64_t bytes);

}  // namespace lhvis::cli
