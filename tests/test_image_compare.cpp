// The test support's image comparison (image_compare.hpp) on known answers: PSNR and the golden
// metric of identical images, of uniform offsets and of images that cannot be compared, the
// difference image, and the files a failed or a baseline-less comparison writes.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>

#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>

#include "image_compare.hpp"
#include "io/png.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;
using test::compareImages;
using test::psnr;

// A 32 x 24 RGBA pattern with every channel in [10, 244], so offsets of up to 10 levels stay in range.
Image8 pattern() {
  Image8 im(32, 24, 4);
  for (std::size_t i = 0; i < im.pixels.size(); ++i) im.pixels[i] = static_cast<uint8_t>(10 + (i * 37 + i / 7) % 235);
  return im;
}

// im with `levels` added to channel c of every pixel (c = -1: every channel).
Image8 offset(Image8 im, int levels, int c = -1) {
  for (std::size_t i = 0; i < im.pixels.size(); ++i)
    if (c < 0 || static_cast<int>(i % 4) == c) im.pixels[i] = static_cast<uint8_t>(im.pixels[i] + levels);
  return im;
}

// PSNR is computed from an exact integer sum, so these known answers hold to rounding.
constexpr double kTol = 1e-9;

TEST(ImageCompare, IdenticalImagesHaveInfinitePsnrAndZeroRmse) {
  const Image8 a = pattern();
  EXPECT_EQ(psnr(a, a), std::numeric_limits<double>::infinity());
  const test::ImageDiff d = compareImages(a, a);
  EXPECT_EQ(d.rmse, 0);
  EXPECT_EQ(d.fractionOff, 0);
  EXPECT_EQ(d.maxDiff, 0);
  EXPECT_TRUE(test::passesGolden(d));
}

TEST(ImageCompare, UniformOffsetsGiveTheirKnownPsnr) {
  const Image8 a = pattern();
  // k levels in every channel: MSE k^2, PSNR 20 log10(255 / k); either order.
  EXPECT_NEAR(psnr(a, offset(a, 1)), 48.130803608679102, kTol);
  EXPECT_NEAR(psnr(offset(a, 1), a), 48.130803608679102, kTol);
  EXPECT_NEAR(psnr(a, offset(a, 2)), 20 * std::log10(127.5), kTol);
  EXPECT_NEAR(psnr(a, offset(a, 10)), 20 * std::log10(25.5), kTol);
  // 4 levels in one channel of four: MSE 16 / 4 = 4, the same as 2 levels everywhere.
  EXPECT_NEAR(psnr(a, offset(a, 4, 0)), 20 * std::log10(127.5), kTol);
  // The GPU-against-CPU threshold of 40 dB is an RMS error of 2.55 levels: 2 levels pass, 3 do not.
  EXPECT_GE(psnr(a, offset(a, 2)), 40.0);
  EXPECT_LT(psnr(a, offset(a, 3)), 40.0);
}

TEST(ImageCompare, GoldenMetricOfUniformOffsets) {
  const Image8 a = pattern();
  const test::ImageDiff one = compareImages(a, offset(a, 1));
  EXPECT_DOUBLE_EQ(one.rmse, 1.0);
  EXPECT_EQ(one.fractionOff, 0);
  EXPECT_EQ(one.maxDiff, 1);
  EXPECT_TRUE(test::passesGolden(one));
  // 10 levels everywhere: each difference clipped at 4, every pixel off.
  const test::ImageDiff ten = compareImages(a, offset(a, 10));
  EXPECT_DOUBLE_EQ(ten.rmse, test::kGoldenOffLevels);
  EXPECT_EQ(ten.fractionOff, 1);
  EXPECT_EQ(ten.maxDiff, 10);
  EXPECT_FALSE(test::passesGolden(ten));
}

TEST(ImageCompare, ImagesOfOtherShapesNeverMatch) {
  const Image8 a = pattern();
  const Image8 smaller(16, 24, 4), rgb(32, 24, 3);
  EXPECT_EQ(psnr(a, smaller), -std::numeric_limits<double>::infinity());
  EXPECT_EQ(psnr(a, rgb), -std::numeric_limits<double>::infinity());
  EXPECT_FALSE(test::passesGolden(compareImages(a, smaller)));
  EXPECT_FALSE(test::passesGolden(compareImages(a, rgb)));
}

TEST(ImageCompare, DiffImageScalesDifferencesAndKeepsAlphaOpaque) {
  const Image8 a = pattern();
  const Image8 d = test::diffImage(a, offset(a, 3));
  for (std::size_t i = 0; i < d.pixels.size(); ++i) ASSERT_EQ(d.pixels[i], i % 4 == 3 ? 255 : 48) << i;
  Image8 black(4, 4, 4), white(4, 4, 4);
  white.pixels.assign(white.pixels.size(), 255);
  for (uint8_t v : test::diffImage(black, white).pixels) ASSERT_EQ(v, 255);  // 16 x 255 levels, clamped
}

TEST(ImageCompare, FailedPsnrCheckWritesTheImages) {
  const Image8 a = pattern(), b = offset(a, 3);
  const fs::path dir = test::goldenOutputDir();
  const std::string name = "image_compare_selftest";
  for (const char* s : {".reference.png", ".result.png", ".diff.png"}) fs::remove(dir / (name + s));
  test::expectPsnrAtLeast(name, a, offset(a, 2), 40.0);  // passes: writes nothing
  EXPECT_FALSE(fs::exists(dir / (name + ".result.png")));
  EXPECT_NONFATAL_FAILURE(test::expectPsnrAtLeast(name, a, b, 40.0), "below 40 dB");
  for (const char* s : {".reference.png", ".result.png", ".diff.png"}) {
    EXPECT_TRUE(fs::exists(dir / (name + s))) << s;
    fs::remove(dir / (name + s));
  }
}

TEST(ImageCompare, MissingBaselineFailsAndWritesTheCandidate) {
  if (std::getenv("LHVIS_UPDATE_GOLDEN")) GTEST_SKIP() << "LHVIS_UPDATE_GOLDEN would write a baseline";
  static const Image8 candidate = pattern();  // static: EXPECT_FATAL_FAILURE's statement sees no locals
  const fs::path written = test::goldenOutputDir() / "image_compare_no_baseline.png";
  fs::remove(written);
  EXPECT_FATAL_FAILURE(test::checkGolden("image_compare_no_baseline", candidate), "no baseline");
  ASSERT_TRUE(fs::exists(written));
  EXPECT_EQ(readPng(written).pixels, candidate.pixels);
  fs::remove(written);
}

}  // namespace
}  // namespace lhvis
