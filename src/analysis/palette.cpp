#include "analysis/palette.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "core/error.hpp"

namespace lhvis {
namespace {

// K. L. Kelly, "Twenty-two colors of maximum contrast", Color Engineering 3(6), 1965, with the
// sRGB values commonly used for his ISCC-NBS centroid colours. Order as published.
constexpr std::array<Rgb8, kPaletteBaseSize> kKelly{{
    {0xFF, 0xB3, 0x00},  // vivid yellow
    {0x80, 0x3E, 0x75},  // strong purple
    {0xFF, 0x68, 0x00},  // vivid orange
    {0xA6, 0xBD, 0xD7},  // very light blue
    {0xC1, 0x00, 0x20},  // vivid red
    {0xCE, 0xA2, 0x62},  // grayish yellow
    {0x00, 0x7D, 0x34},  // vivid green
    {0xF6, 0x76, 0x8E},  // strong purplish pink
    {0x00, 0x53, 0x8A},  // strong blue
    {0xFF, 0x7A, 0x5C},  // strong yellowish pink
    {0x53, 0x37, 0x7A},  // strong violet
    {0xFF, 0x8E, 0x00},  // vivid orange yellow
    {0xB3, 0x28, 0x51},  // strong purplish red
    {0xF4, 0xC8, 0x00},  // vivid greenish yellow
    {0x7F, 0x18, 0x0D},  // strong reddish brown
    {0x93, 0xAA, 0x00},  // vivid yellowish green
    {0x59, 0x33, 0x15},  // deep yellowish brown
    {0xF1, 0x3A, 0x13},  // vivid reddish orange
}};

uint8_t toByte(double v) { return static_cast<uint8_t>(std::lround(std::clamp(v, 0.0, 1.0) * 255.0)); }

Rgb8 fromHsv(double hue, double sat, double val) {
  const double h6 = hue * 6.0;
  const int sector = static_cast<int>(std::floor(h6)) % 6;
  const double f = h6 - std::floor(h6);
  const double p = val * (1 - sat), q = val * (1 - sat * f), t = val * (1 - sat * (1 - f));
  switch (sector) {
    case 0: return {toByte(val), toByte(t), toByte(p)};
    case 1: return {toByte(q), toByte(val), toByte(p)};
    case 2: return {toByte(p), toByte(val), toByte(t)};
    case 3: return {toByte(p), toByte(q), toByte(val)};
    case 4: return {toByte(t), toByte(p), toByte(val)};
    default: return {toByte(val), toByte(p), toByte(q)};
  }
}

}  // namespace

Rgb8 paletteColor(int index) {
  LHVIS_ASSERT(index >= 0, "palette index {}", index);
  if (index < kPaletteBaseSize) return kKelly[static_cast<std::size_t>(index)];
  // The golden-ratio hue sequence never repeats and puts each new hue in the largest gap left by
  // the earlier ones; three saturation/value levels separate hues that end up close.
  constexpr double kGoldenFraction = 0.6180339887498949;
  const int k = index - kPaletteBaseSize;
  const double hue = std::fmod(0.13 + k * kGoldenFraction, 1.0);
  constexpr std::array<double, 3> kSat{0.85, 0.55, 0.95};
  constexpr std::array<double, 3> kVal{0.95, 0.90, 0.65};
  return fromHsv(hue, kSat[static_cast<std::size_t>(k % 3)], kVal[static_cast<std::size_t>(k % 3)]);
}

}  // namespace lhvis
