// Writing into a full disk: the write that fails ends the run with one line naming the file and
// exit status 2, its temporary removed, no report.json claiming a complete folder, and the next
// run with room completes. A file-size limit (ulimit -f, which makes write() fail with EFBIG, as
// ENOSPC does on a full disk) stands in for the full disk; where the test may mount a small tmpfs
// (root, outside containers that forbid it) the real ENOSPC is tried too.
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

int lineCount(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

bool hasTemporaries(const fs::path& dir) {
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().find(".tmp-") != std::string::npos) return true;
  return false;
}

void expectCleanFailure(const test::RunResult& r, const fs::path& out) {
  EXPECT_EQ(r.exitCode, 2) << r.err;
  EXPECT_EQ(lineCount(r.err), 1) << r.err;
  EXPECT_EQ(r.err.rfind("lhvis: " + out.string(), 0), 0u) << "names a file in the output folder: " << r.err;
  EXPECT_FALSE(hasTemporaries(out));
  EXPECT_FALSE(fs::exists(out / "report.json"));
}

TEST(FullDisk, AFileSizeLimitEndsTheRunWithOneLineAndLeavesNoTemporary) {
  test::TempDir tmp;
  const fs::path vol = tmp / "v.nrrd", out = tmp / "out";
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "64", "-o", vol.string(), "-q"}).exitCode, 0);
  fs::create_directories(out);
  // lh.nrrd is 2 MiB raw: beyond the limit (512 KiB in sh's 512-byte blocks, 1 MiB in bash's).
  const test::RunResult r = test::runLhvis({"analyze", vol.string(), "-o", out.string(), "-q", "--no-cache"}, "ulimit -f 1000;");
  expectCleanFailure(r, out);
  EXPECT_NE(r.err.find("File too large"), std::string::npos) << r.err;
  // With room, the same folder completes.
  const test::RunResult ok = test::runLhvis({"analyze", vol.string(), "-o", out.string(), "-q", "--no-cache"});
  EXPECT_EQ(ok.exitCode, 0) << ok.err;
  EXPECT_TRUE(fs::exists(out / "report.json"));
}

TEST(FullDisk, ARealFullTmpfsGivesNoSpaceLeftWithOneLine) {
  test::TempDir tmp;
  const fs::path vol = tmp / "v.nrrd", mnt = tmp / "small";
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "64", "-o", vol.string(), "-q"}).exitCode, 0);
  fs::create_directories(mnt);
  const std::string mount = "mount -t tmpfs -o size=1m tmpfs '" + mnt.string() + "' 2>/dev/null";
  if (std::system(mount.c_str()) != 0) GTEST_SKIP() << "cannot mount a tmpfs here (not root, or a container forbids it)";
  const fs::path out = mnt / "out";
  fs::create_directories(out);
  const test::RunResult r = test::runLhvis({"analyze", vol.string(), "-o", out.string(), "-q", "--no-cache"});
  expectCleanFailure(r, out);
  EXPECT_NE(r.err.find("No space left"), std::string::npos) << r.err;
  (void)std::system(("umount '" + mnt.string() + "'").c_str());
}

}  // namespace
}  // namespace lhvis
