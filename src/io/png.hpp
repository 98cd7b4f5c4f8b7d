#pragma once
// 8-bit PNG images: writing (atomic) and reading (for golden-image tests).
#include <cstdint>
#include <filesystem>
#include <vector>

#include "core/image.hpp"

namespace lhvis {



// Throws InputError if the file cannot be written.
void writePng(const std::filesystem::path& path, const Image8& image);
// Throws InputError if the file is missing or not a PNG. Returns 8-bit data, palette/gray expanded.
Image8 readPng(const std::filesystem::path& path);

}  // namespace lhvis
