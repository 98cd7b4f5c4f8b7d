#pragma once
// An 8-bit image in memory (rows top to bottom), what PNG files hold.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace lhvis {

// The one 8-bit colour type: pixels of the diagnostic images, cluster colours, colour maps.
struct Rgb8 {
  uint8_t r = 0, g = 0, b = 0;
  constexpr bool operator==(const Rgb8&) const = default;
};

struct Image8 {
  int width = 0, height = 0, channels = 4;  // 1 (gray), 3 (RGB) or 4 (RGBA); rows top to bottom
  std::vector<uint8_t> pixels;
  Image8() = default;
  Image8(int w, int h, int c) : width(w), height(h), channels(c), pixels(static_cast<std::size_t>(w) * h * c, 0) {}
  uint8_t* at(int x, int y) { return pixels.data() + (static_cast<std::size_t>(y) * width + x) * channels; }
  const uint8_t* at(int x, int y) const { return pixels.data() + (static_cast<std::size_t>(y) * width + x) * channels; }
};

}  // namespace lhvis
