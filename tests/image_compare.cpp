#include "image_compare.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>

#include <gtest/gtest.h>

#include "io/png.hpp"
#include "support.hpp"

namespace lhvis::test {
namespace fs = std::filesystem;
namespace {

bool sameShape(const Image8& a, const Image8& b) {
  return a.width == b.width && a.height == b.height && a.channels == b.channels && a.pixels.size() == b.pixels.size();
}

}  // namespace

ImageDiff compareImages(const Image8& ref, const Image8& out) {
  ImageDiff d;
  if (!sameShape(ref, out)) {
    d.rmse = 1e9, d.fractionOff = 1, d.maxDiff = 255;
    return d;
  }
  double sum = 0;
  int64_t off = 0;
  const int64_t pixels = int64_t{ref.width} * ref.height;
  for (int64_t p = 0; p < pixels; ++p) {
    int worst = 0;
    for (int c = 0; c < ref.channels; ++c) {
      const int e = std::abs(int(ref.pixels[static_cast<std::size_t>(p * ref.channels + c)]) -
                             int(out.pixels[static_cast<std::size_t>(p * ref.channels + c)]));
      const int clipped = std::min(e, kGoldenOffLevels);
      sum += double(clipped) * clipped;
      worst = std::max(worst, e);
    }
    off += worst > kGoldenOffLevels;
    d.maxDiff = std::max(d.maxDiff, worst);
  }
  d.rmse = std::sqrt(sum / double(pixels * ref.channels));
  d.fractionOff = double(off) / double(pixels);
  return d;
}

bool passesGolden(const ImageDiff& d) { return d.rmse <= kGoldenMaxRmse && d.fractionOff <= kGoldenMaxFractionOff; }

double psnr(const Image8& a, const Image8& b) {
  if (!sameShape(a, b)) return -std::numeric_limits<double>::infinity();
  // Integer sum of squares: exact, so identical images give exactly zero and a uniform offset
  // exactly k^2.
  uint64_t sum = 0;
  for (std::size_t i = 0; i < a.pixels.size(); ++i) {
    const int64_t e = int64_t{a.pixels[i]} - int64_t{b.pixels[i]};
    sum += static_cast<uint64_t>(e * e);
  }
  if (sum == 0) return std::numeric_limits<double>::infinity();
  const double mse = static_cast<double>(sum) / static_cast<double>(a.pixels.size());
  return 10.0 * std::log10(255.0 * 255.0 / mse);
}

Image8 diffImage(const Image8& a, const Image8& b) {
  Image8 d(a.width, a.height, a.channels);
  for (std::size_t i = 0; i < d.pixels.size(); ++i)
    d.pixels[i] = (a.channels == 4 && i % 4 == 3)
                      ? 255
                      : static_cast<uint8_t>(std::min(255, 16 * std::abs(int(a.pixels[i]) - int(b.pixels[i]))));
  return d;
}

fs::path goldenOutputDir() {
  const fs::path p = fs::path(LHVIS_BINARY_DIR) / "golden";
  fs::create_directories(p);
  return p;
}

fs::path writeComparisonImages(const std::string& name, const Image8& reference, const Image8& result) {
  const fs::path dir = goldenOutputDir();
  writePng(dir / (name + ".reference.png"), reference);
  writePng(dir / (name + ".result.png"), result);
  if (sameShape(reference, result)) writePng(dir / (name + ".diff.png"), diffImage(reference, result));
  return dir;
}

void checkGolden(const std::string& name, const Image8& result) {
  const fs::path baseline = sourceDir() / "tests" / "golden" / (name + ".png");
  if (std::getenv("LHVIS_UPDATE_GOLDEN")) {
    writePng(baseline, result);
    GTEST_SKIP() << "wrote baseline " << baseline;
  }
  if (!fs::exists(baseline)) {
    const fs::path candidate = goldenOutputDir() / (name + ".png");
    writePng(candidate, result);
    FAIL() << "no baseline " << baseline << "; wrote the candidate " << candidate
           << " - check it and copy it there (or rerun with LHVIS_UPDATE_GOLDEN=1)";
  }
  const Image8 ref = readPng(baseline);
  const ImageDiff d = compareImages(ref, result);
  std::printf("%s: clipped RMSE %.3f levels, %.3f%% of pixels off by more than %d, max %d\n", name.c_str(), d.rmse,
              100 * d.fractionOff, kGoldenOffLevels, d.maxDiff);
  if (!passesGolden(d)) {
    const fs::path dir = writeComparisonImages(name, ref, result);
    ADD_FAILURE() << name << ": clipped RMSE " << d.rmse << " levels (limit " << kGoldenMaxRmse << "), "
                  << 100 * d.fractionOff << "% of pixels off by more than " << kGoldenOffLevels << " levels (limit "
                  << 100 * kGoldenMaxFractionOff << "%), max " << d.maxDiff << "; images in " << dir;
  }
}

void expectPsnrAtLeast(const std::string& name, const Image8& reference, const Image8& result, double minDb) {
  const double db = psnr(reference, result);
  std::printf("%s: PSNR %.2f dB (at least %.2f)\n", name.c_str(), db, minDb);
  if (!(db >= minDb)) {
    const fs::path dir = writeComparisonImages(name, reference, result);
    ADD_FAILURE() << name << ": PSNR " << db << " dB, below " << minDb << " dB; images in " << dir;
  }
}

}  // namespace lhvis::test
