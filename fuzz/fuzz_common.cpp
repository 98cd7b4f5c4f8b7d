#include "fuzz_common.hpp"

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <system_error>

#include <unistd.h>

#include "core/error.hpp"
#include "core/parallel.hpp"

namespace lhvis::fuzz {
namespace fs = std::filesystem;

void setUp() {
  static const bool done = [] {
    ::setenv("LHVIS_MAX_VOLUME_BYTES", "67108864", 1);
    ::setenv("ITK_GLOBAL_DEFAULT_NUMBER_OF_THREADS", "1", 1);
    setThreadCount(1);
    return true;
  }();
  (void)done;
}

namespace {
fs::path makeScratch() {
  std::error_code ec;
  fs::path base = fs::temp_directory_path(ec);
  if (ec) base = "/tmp";
  fs::path dir = base / ("lhvis-fuzz-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::atexit([] {
    std::error_code e;
    fs::remove_all(scratch(), e);
  });
  return dir;
}
}  // namespace

const fs::path& scratch() {
  static const fs::path dir = makeScratch();
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) fs::remove_all(entry.path(), ec);
  return dir;
}

void writeFile(const fs::path& path, std::string_view bytes) {
  fs::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::vector<std::string_view> split(std::string_view input, std::size_t maxParts) {
  std::vector<std::string_view> parts;
  while (parts.size() + 1 < maxParts) {
    const auto p = input.find(kSplit);
    if (p == std::string_view::npos) break;
    parts.push_back(input.substr(0, p));
    input.remove_prefix(p + kSplit.size());
  }
  parts.push_back(input);
  return parts;
}

void note(const char* what) {
  static const bool verbose = std::getenv("LHVIS_FUZZ_VERBOSE") != nullptr;
  if (verbose) std::fprintf(stderr, "  -> %s\n", what);
}

void read(const fs::path& path, const ReadOptions& options) {
  try {
    ReadReport report;
    const Volume v = readVolume(path, options, &report);
    // Touch every voxel: a reader that handed back a buffer shorter than its geometry shows here.
    const auto* bytes = reinterpret_cast<const unsigned char*>(v.bytes());
    unsigned sum = 0;
    for (std::size_t i = 0; i < v.byteSize(); i += 4093) sum += bytes[i];
    if (v.byteSize() > 0) sum += bytes[v.byteSize() - 1];
    static volatile unsigned sink = 0;
    sink = sink + sum;
    note("ok");
  } catch (const InputError& e) {
    note(e.what());
  }
}

}  // namespace lhvis::fuzz
