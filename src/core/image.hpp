#pragma once
// An 8-bit image in memory (rows top to bottom), what PNG files hold.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace lhvis {

struct Image8 {
  int width = 0, height = 0, channels = 4;  // 1 (gray), 3 (RGB) or 4 (RGBA); rows top to bottom
  std::vector<uint8_t> pixels;
  Image8() = default;
  Image8(int w, int h, int c) : width(w), height(h), channels(c), pixels(static_cast<std::size_t>(w) * h * c, 0) {}
  uint8_t* at(int x, int y) { return pixels.data() + (static_cast<std::size_t>(y) * width + x) * channels; }
  const uint8_t* at(int x, int y) const { return pixels.data() + (static_cast<std::size_t>(y) * width + x) * channels; }
};

}  // namespace lhvis
