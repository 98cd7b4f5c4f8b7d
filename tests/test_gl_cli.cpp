// `lhvis render --renderer gpu|cpu|auto` and `--repeat` through the real executable, on the
// headless EGL context (llvmpipe here): the GPU's PNG is the CPU's within the GL tests' PSNR
// bound, auto takes the CPU when the only OpenGL is a software one and says so, and a machine
// without a usable context gets one line and exit status 2.
#include <cstdlib>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "image_compare.hpp"
#include "io/png.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

int lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

class GlCli : public ::testing::Test {
 protected:
  void SetUp() override {
    const test::RunResult r =
        test::runLhvis({"phantom", "--size", "56,52,48", "--type", "uint16", "-o", (tmp / "p.nrrd").string(), "-q"});
    ASSERT_EQ(r.exitCode, 0) << r.err;
  }
  std::vector<std::string> renderArgs(const std::string& out, const std::string& renderer) {
    return {"render",      (tmp / "p.nrrd").string(),
            "--tf",        "auto",
            "-o",          (tmp / out).string(),
            "--size",      "112x96",
            "--elevation", "20",
            "--azimuth",   "30",
            "--renderer",  renderer,
            "--no-cache"};
  }
  test::TempDir tmp;
};

TEST_F(GlCli, GpuGivesTheCpuPicture) {
  const test::RunResult cpu = test::runLhvis(renderArgs("cpu.png", "cpu"));
  ASSERT_EQ(cpu.exitCode, 0) << cpu.err;
  EXPECT_NE(cpu.err.find(", CPU, "), std::string::npos) << cpu.err;
  std::vector<std::string> args = renderArgs("gpu.png", "gpu");
  args.insert(args.end(), {"--repeat", "2"});
  const test::RunResult gpu = test::runLhvis(args);
  ASSERT_EQ(gpu.exitCode, 0) << gpu.err;
  EXPECT_NE(gpu.err.find(", GPU: "), std::string::npos) << gpu.err;  // which renderer drew it
  EXPECT_NE(gpu.out.find("repeat: 2 frames 112x96 on GPU"), std::string::npos) << gpu.out;
  EXPECT_NE(gpu.out.find("frames per second"), std::string::npos) << gpu.out;
  const Image8 a = readPng(tmp / "cpu.png"), b = readPng(tmp / "gpu.png");
  EXPECT_GE(test::psnr(a, b), 40.0);
}

TEST_F(GlCli, ATextureLimitDownsamplesWithANote) {
  std::vector<std::string> args = renderArgs("small.png", "gpu");
  args.insert(args.end(), {"--gpu-max-texture", "30"});  // 56 -> 28 per side: level 1
  const test::RunResult r = test::runLhvis(args);
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_NE(r.err.find("rendering downsampling level 1, 28x26x24"), std::string::npos) << r.err;
  const test::RunResult cpu = test::runLhvis(renderArgs("full.png", "cpu"));
  ASSERT_EQ(cpu.exitCode, 0) << cpu.err;
  // Half the resolution: close, not equal (the GL tests compare it with the CPU at that level).
  const double db = test::psnr(readPng(tmp / "full.png"), readPng(tmp / "small.png"));
  EXPECT_GT(db, 22.0);
  EXPECT_LT(db, 60.0);
  for (const char* bad : {"1", "-3"}) {
    std::vector<std::string> b = renderArgs("bad.png", "gpu");
    b.insert(b.end(), {"--gpu-max-texture", bad});
    const test::RunResult e = test::runLhvis(b);
    EXPECT_EQ(e.exitCode, 2) << bad;
    EXPECT_EQ(lines(e.err), 1) << e.err;
  }
}

TEST_F(GlCli, AutoTakesTheCpuOnASoftwareRasterizer) {
  const test::RunResult r = test::runLhvis(renderArgs("auto.png", "auto"));
  ASSERT_EQ(r.exitCode, 0) << r.err;
  // llvmpipe here: the CPU, with the reason; on a machine with a hardware GPU, the GPU.
  const bool cpu = r.err.find(", CPU, ") != std::string::npos;
  const bool gpu = r.err.find(", GPU: ") != std::string::npos;
  EXPECT_TRUE(cpu != gpu) << r.err;
  if (cpu) {
    EXPECT_NE(r.err.find("--renderer auto: "), std::string::npos) << r.err;
  } else {
    EXPECT_EQ(r.err.find("llvmpipe"), std::string::npos) << r.err;
  }
}

TEST_F(GlCli, NoContextIsOneLineAndStatus2) {
  // No driver Mesa can load and no platform: every way to a context fails.
  const test::RunResult r = test::runLhvis(
      renderArgs("none.png", "gpu"),
      "EGL_PLATFORM=none LIBGL_DRIVERS_PATH=/nonexistent __EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent.json");
  EXPECT_EQ(r.exitCode, 2) << r.err;
  EXPECT_EQ(lines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("--renderer gpu: no OpenGL"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(tmp / "none.png"));
  const test::RunResult bad = test::runLhvis(renderArgs("bad.png", "vulkan"));
  EXPECT_EQ(bad.exitCode, 2);
  EXPECT_EQ(lines(bad.err), 1) << bad.err;
  EXPECT_NE(bad.err.find("--renderer vulkan: expected cpu, gpu or auto"), std::string::npos) << bad.err;
}

// The viewer's 3D view on the OpenGL ray caster (forced with --renderer gpu, as llvmpipe is not a
// hardware GPU) under Xvfb: the same screenshot as with the CPU's, and the status bar says which.
TEST_F(GlCli, ViewerDrawsTheSameThreeDViewOnTheGpu) {
  if (std::system("command -v xvfb-run >/dev/null 2>&1") != 0) GTEST_SKIP() << "xvfb-run not installed";
  auto play = [&](const std::string& renderer) {
    const std::filesystem::path script = tmp / ("script_" + renderer + ".txt");
    std::ofstream(script) << "wait\nscreenshot 3d " << (tmp / (renderer + ".png")).string() << "\nquit\n";
    return test::runUnderXvfb(
        {"-a", "-s", "-screen 0 1280x800x24", "timeout", "300", LHVIS_EXE, "view",
                     (tmp / "p.nrrd").string(), "--script", script.string(), "--no-cache", "--renderer", renderer});
  };
  const test::RunResult gpu = play("gpu");
  ASSERT_EQ(gpu.exitCode, 0) << gpu.err;
  const test::RunResult cpu = play("cpu");
  ASSERT_EQ(cpu.exitCode, 0) << cpu.err;
  const Image8 a = readPng(tmp / "cpu.png"), b = readPng(tmp / "gpu.png");
  EXPECT_GT(a.width, 100);
  EXPECT_GE(test::psnr(a, b), 40.0);
  // A bad --renderer, and a forced GPU where there is none: one line, status 2, no window.
  const test::RunResult bad = test::runLhvis({"view", "--renderer", "metal"});
  EXPECT_EQ(bad.exitCode, 2);
  EXPECT_EQ(lines(bad.err), 1) << bad.err;
  const test::RunResult none = test::runLhvis(
      {"view", "--renderer", "gpu"},
      "EGL_PLATFORM=none LIBGL_DRIVERS_PATH=/nonexistent __EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent.json");
  EXPECT_EQ(none.exitCode, 2);
  EXPECT_EQ(lines(none.err), 1) << none.err;
}

}  // namespace
}  // namespace lhvis
