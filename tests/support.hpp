#pragma once
// Shared helpers for the tests: where the real scans are, temporary folders, running `lhvis`.
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "core/parallel.hpp"
#include "core/phantom.hpp"
#include "core/progress.hpp"
#include "core/volume.hpp"

namespace lhvis::test {

// ../shared/data next to the repository (or $LHVIS_DATA_DIR); empty if absent.
std::filesystem::path sharedDataDir();
// A data set file inside sharedDataDir(), e.g. dataPath("engine/engine_256x256x128_uint8.nhdr").
std::filesystem::path dataPath(const std::string& relative);

// Skips the current test with a clear message when ../shared/data is absent.
#define LHVIS_REQUIRE_DATA()                                                                              \
  do {                                                                                                    \
    if (::lhvis::test::sharedDataDir().empty())                                                           \
      GTEST_SKIP() << "../shared/data not found (set LHVIS_DATA_DIR); skipping a test on real scans";     \
  } while (0)

// A fresh folder under the build tree, removed at the end of the test (kept if LHVIS_KEEP_TEMP is set).
class TempDir {
 public:
  TempDir();
  ~TempDir();
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// Expects f to throw OptionError naming field, with part in its message (any message when empty).
void expectOptionError(const std::function<void()>& f, const std::string& field, const std::string& part = "");

// Writes the phantom of this kind, side^3 voxels and otherwise the defaults, to file (by its
// extension) and returns its options (for phantomMaterialAt and the like).
PhantomOptions writePhantomFile(const std::filesystem::path& file, PhantomKind kind, int64_t side);

// A float32 volume with f(i, j, k) at voxel (i, j, k) (x fastest), for tests against analytic fields.
Volume floatField(Dims d, Vec3d spacing, const std::function<double(double, double, double)>& f);

// A NIfTI-1 file (header and payload) of 4x3x2 uint8 voxels 0..23, spacing 1, with scl_slope and
// scl_inter as given (0: none).
std::string tinyNifti(float slope = 0, float intercept = 0);

struct RunResult {
  int exitCode = -1;
  std::string out, err;
};
// Runs the real lhvis executable with these arguments (no shell quoting issues: each is quoted).
RunResult runLhvis(const std::vector<std::string>& args, const std::string& extraEnv = "");
// The same with another executable (e.g. an earlier build of lhvis, for byte-for-byte comparisons).
RunResult runProgram(const std::string& exe, const std::vector<std::string>& args, const std::string& extraEnv = "");
// xvfb-run with these arguments. xvfb-run itself exits 5 when it cannot remove its temporary
// folder after the program exited (a race with the X server's own cleanup, seen under parallel
// tests): the program's status is lost then, so the run is repeated (at most three times more).
RunResult runUnderXvfb(const std::vector<std::string>& args);

// The determinism tests' two runs: f() on one thread, then on `many` (0: every core), the thread
// count restored after; the two results, in that order.
template <class F>
auto onOneThreadAndMany(F&& f, int many = 0) {
  const int before = threadCount();
  setThreadCount(1);
  auto one = f();
  setThreadCount(many);
  auto more = f();
  setThreadCount(before);
  return std::pair{std::move(one), std::move(more)};
}

// Built with AddressSanitizer or ThreadSanitizer (the asan and tsan presets): instrumented code,
// other optimisation than the release build whose floating-point results the golden files hold.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
inline constexpr bool kSanitizerBuild = true;
#else
inline constexpr bool kSanitizerBuild = false;
#endif

// A shell prefix for runLhvis under which a giant allocation fails visibly instead of succeeding
// in virtual memory: an address-space limit of `megabytes` (ulimit -v). The sanitizers reserve
// terabytes of shadow space and cannot start under such a limit, so there the cap is on single
// allocations instead (max_allocation_size_mb: one above it makes lhvis abort or exit 1, and the
// test sees it).
std::string noGiantAllocation(int megabytes);

// data deflated by zlib (level 6) as any other tool would write it: one gzip member (gzip) or one
// zlib stream.
std::string deflated(const void* data, std::size_t n, bool gzip = true);
inline std::string deflated(const std::string& data, bool gzip = true) { return deflated(data.data(), data.size(), gzip); }

// The SHA-256 of a file's bytes as 64 hex digits (through coreutils' sha256sum); "missing" when the
// file cannot be read.
std::string sha256(const std::filesystem::path& p);
// The SHA-256 of what a NRRD file holds rather than how it is stored: its header without the
// "encoding:" line, a blank line, then the payload as it decodes (gzip inflated, raw as it is).
// Any change of a header field or of a value bit changes it; the encoding and the compressor do
// not. "missing", "corrupt gzip payload", ... when it cannot be computed.
std::string nrrdValueHash(const std::filesystem::path& file);
// A manifest of hashes, as sha256sum writes it ("HASH  NAME" per line): name -> hash.
std::map<std::string, std::string> readManifest(const std::filesystem::path& p);

// The source tree (for golden images under tests/golden).
std::filesystem::path sourceDir();


// A progress sink that records what it is told: stage names and totals, the last count, and
// whether each stage completed (tests of progress reporting and cancellation).
class RecordingSink final : public ProgressSink {
 public:
  void beginStage(const std::string& name, uint64_t total) override {
    names.push_back(name);
    totals.push_back(total);
  }
  void update(uint64_t done, uint64_t) override { last = done; }
  void endStage(bool completed) override { completions.push_back(completed); }
  std::vector<std::string> names;
  std::vector<uint64_t> totals;
  std::vector<bool> completions;
  uint64_t last = 0;
};

}  // namespace lhvis::test
