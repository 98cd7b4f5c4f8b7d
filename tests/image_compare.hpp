#pragma once
// Image comparison for the tests: the golden-image metric and its baselines under tests/golden,
// and the peak signal-to-noise ratio that compares two renderers' pictures of one scene (the
// GPU ray caster against the CPU one).
//
// Golden metric, over all pixels and channels in 8-bit levels: the root mean square of the
// differences, each clipped at kGoldenOffLevels, must be <= kGoldenMaxRmse, and at most
// kGoldenMaxFractionOff of the pixels may have a channel off by more than kGoldenOffLevels
// (clipping keeps those few from counting twice). Floating point differences between compilers and
// CPUs (FMA contraction, libm, summation order) move channels by a level here and there and,
// rarely, flip a sample across a TF breakpoint, which changes a few isolated pixels by more; both
// stay far inside the thresholds. A real change (the camera turned by 3 degrees, a TF colour or
// opacity changed) moves whole edges and surfaces and fails both (tests/test_render_golden.cpp,
// RenderGoldenMetric).
//
// Files: a missing baseline fails and writes the candidate to <build>/golden/NAME.png
// (LHVIS_UPDATE_GOLDEN=1 writes baselines in place instead); a failed comparison writes
// NAME.reference.png, NAME.result.png and NAME.diff.png (|difference| x 16) there.
#include <filesystem>
#include <string>

#include "core/image.hpp"

namespace lhvis::test {

inline constexpr int kGoldenOffLevels = 4;
inline constexpr double kGoldenMaxRmse = 1.0;
inline constexpr double kGoldenMaxFractionOff = 0.005;

struct ImageDiff {
  double rmse = 0;         // over all channels, each difference clipped at kGoldenOffLevels, in 8-bit levels
  double fractionOff = 0;  // pixels with a channel off by more than kGoldenOffLevels
  int maxDiff = 0;         // the largest difference of any channel, in levels
};

// The golden metric's numbers for result against reference. Images of different sizes or channel
// counts give rmse 1e9, fractionOff 1 and maxDiff 255 (they never pass).
ImageDiff compareImages(const Image8& reference, const Image8& result);
// True when d is within the golden thresholds.
bool passesGolden(const ImageDiff& d);

// Peak signal-to-noise ratio in dB over all pixels and channels, unclipped:
// 10 log10(255^2 / MSE), MSE the mean of the squared differences in 8-bit levels. +infinity for
// identical images, -infinity for images of different sizes or channel counts. A uniform offset
// of k levels in every channel gives 20 log10(255 / k) (48.13 dB for one level).
double psnr(const Image8& a, const Image8& b);

// |a - b| x 16 per channel, clamped to 255, alpha (of 4-channel images) opaque so the difference
// shows; a and b must have the same size and channel count.
Image8 diffImage(const Image8& a, const Image8& b);

// <build>/golden, created on first use: where candidates and failure images go.
std::filesystem::path goldenOutputDir();

// Writes NAME.reference.png, NAME.result.png and (when the sizes agree) NAME.diff.png to
// goldenOutputDir(); returns that folder.
std::filesystem::path writeComparisonImages(const std::string& name, const Image8& reference, const Image8& result);

// The golden test of one picture against tests/golden/NAME.png with the metric above (gtest
// assertions: a missing baseline or a failed comparison fails the test and writes the images
// described above; LHVIS_UPDATE_GOLDEN=1 writes the baseline and skips).
void checkGolden(const std::string& name, const Image8& result);

// Fails the test (writing the comparison images) when psnr(reference, result) < minDb.
void expectPsnrAtLeast(const std::string& name, const Image8& reference, const Image8& result, double minDb);

}  // namespace lhvis::test
