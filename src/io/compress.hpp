#pragma once
// zlib helpers (private to io/).
#include <cstddef>
#include <vector>

namespace lhvis::detail {

enum class ZFormat { Gzip, Zlib };
// Compresses with deflate at a fast level (derived volumes are large and mostly smooth).
std::vector<unsigned char> deflateBuffer(const void* data, std::size_t bytes, ZFormat format, int level = 1);

}  // namespace lhvis::detail
