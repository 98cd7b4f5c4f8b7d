#include <cmath>
#include "cli/cli_common.hpp"

#include <cstdio>

#include <unistd.h>

#include "core/parallel.hpp"

namespace lhvis::cli {

void addInputOptions(CLI::App* cmd, InputOptions& o) {
  cmd->add_option("VOLUME", o.path, "Input volume: .nrrd/.nhdr, .mha/.mhd, .nii/.nii.gz, a DICOM folder, or raw with --raw")
      ->required();
  cmd->add_option("--raw", o.raw,
                  "Read VOLUME as headerless raw: DIMS:TYPE[:little|big][:skip=BYTES], e.g. 256x256x113:uint16:big");
  cmd->add_option("--spacing", o.spacing, "Voxel spacing of a raw file in mm: SX SY SZ (default 1 1 1)")
      ->expected(3)
      ->delimiter(',');
  cmd->add_option("--series", o.series, "DICOM folder with several series: the SeriesInstanceUID to read");
}

ReadOptions readOptions(const InputOptions& o) {
  ReadOptions ro;
  if (!o.raw.empty()) {
    // The spec is the problem, but the user should also see which input it was meant for.
    try {
      ro.raw = parseRawSpec(o.raw);
    } catch (const InputError& e) {
      throw InputError(o.path, e.what());
    }
  }
  if (!o.spacing.empty()) ro.spacing = Vec3d{o.spacing[0], o.spacing[1], o.spacing[2]};
  ro.dicomSeries = o.series;
  return ro;
}

void addRunOptions(CLI::App* cmd, RunOptions& o) {
  cmd->add_flag("-q,--quiet", o.quiet, "No progress bar and no summary on stderr");
  cmd->add_option("--threads", o.threads, "Worker threads (default: all cores); results are identical for any count");
}

void applyRunOptions(const RunOptions& o) {
  if (o.threads < 0 || o.threads > kMaxThreads)
    throw InputError("--threads", fmt::format("{} is outside 0..{} threads (0: all cores)", o.threads, kMaxThreads));
  setThreadCount(o.threads);
}

TerminalProgress::TerminalProgress(bool enabled)
    : enabled_(enabled && (::isatty(::fileno(stderr)) || std::getenv("LHVIS_FORCE_PROGRESS") != nullptr)) {}

void TerminalProgress::beginStage(const std::string& name, uint64_t) {
  std::lock_guard lock(mutex_);
  stage_ = name;
  start_ = std::chrono::steady_clock::now();
  drawn_ = false;
}

void TerminalProgress::update(uint64_t done, uint64_t total) {
  std::lock_guard lock(mutex_);
  draw(done, total, false);
}

void TerminalProgress::endStage(bool completed) {
  std::lock_guard lock(mutex_);
  if (!enabled_ || !drawn_) return;
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  std::fprintf(stderr, "\r\033[K%-12s %s in %.1f s\n", stage_.c_str(), completed ? "done" : "stopped", s);
  std::fflush(stderr);
  drawn_ = false;
}

void TerminalProgress::draw(uint64_t done, uint64_t total, bool) {
  if (!enabled_) return;
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  if (elapsed < 1.0 || total == 0) return;  // only stages longer than a second get a bar
  const double f = std::min(1.0, static_cast<double>(done) / static_cast<double>(total));
  constexpr int kWidth = 30;
  const int filled = static_cast<int>(f * kWidth);
  std::string bar(static_cast<std::size_t>(filled), '#');
  bar.resize(kWidth, '.');
  const double eta = f > 0 ? elapsed * (1 - f) / f : 0;
  std::fprintf(stderr, "\r\033[K%-12s [%s] %3d%%  %.1f s, ETA %.1f s", stage_.c_str(), bar.c_str(), static_cast<int>(f * 100),
               elapsed, eta);
  std::fflush(stderr);
  drawn_ = true;
}

std::string FlagNames::flagFor(const std::string& field) const {
  const auto it = byField_.find(field);
  return it == byField_.end() ? field : it->second;
}

void runWithFlagNames(const FlagNames& names, const std::function<void()>& fn) {
  try {
    fn();
  } catch (const OptionError& e) {
    throw InputError(names.flagFor(e.field()), e.problem());
  }
}

void ensureDirectory(const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir)) throw InputError(dir, "cannot create output folder: " + ec.message());
}

// "4G", "4GiB", "1.5g", "512M", "100k", "123456" (bytes); binary units.
uint64_t parseByteSize(const std::string& flag, const std::string& text) {
  std::size_t used = 0;
  double value = 0;
  try {
    value = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  std::string unit = text.substr(used);
  for (char& c : unit) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (unit.size() > 1 && (unit.ends_with("ib") || unit.ends_with("b"))) unit = unit.substr(0, unit.find('i') != std::string::npos ? unit.find('i') : unit.size() - 1);
  double scale = 0;
  if (unit.empty() || unit == "b") scale = 1;
  else if (unit == "k") scale = 1024.0;
  else if (unit == "m") scale = 1024.0 * 1024;
  else if (unit == "g") scale = 1024.0 * 1024 * 1024;
  else if (unit == "t") scale = 1024.0 * 1024 * 1024 * 1024;
  if (used == 0 || scale == 0 || !(value > 0) || !std::isfinite(value) || value * scale > 1e18)
    throw InputError(flag + " " + text, "give a size such as 4G, 512M or a number of bytes");
  return static_cast<uint64_t>(value * scale);
}

double gib(uint64_t bytes) { return static_cast<double>(bytes) / (uint64_t{1} << 30); }

}  // namespace lhvis::cli
