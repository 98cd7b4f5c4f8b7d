#pragma once
// 8-bit PNG images: writing (atomic) and reading (for golden-image tests).
#include <cstdint>
#include <filesystem>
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

// Throws InputError if the file cannot be written.
void writePng(const std::filesystem::path& path, const Image8& image);
// Throws InputError if the file is missing or not a PNG. Returns 8-bit data, palette/gray expanded.
Image8 readPng(const std::filesystem::path& path);

}  // namespace lhvis
