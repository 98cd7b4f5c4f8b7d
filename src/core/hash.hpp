#pragma once
// Fast, deterministic 64-bit hashing for cache keys and integrity checks (not cryptographic).
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "core/volume.hpp"

namespace lhvis {

// Hash of a byte buffer; computed over fixed 1 MiB chunks in parallel and combined in order, so it
// does not depend on the thread count.
uint64_t hashBytes(const void* data, std::size_t bytes, uint64_t seed = 0);
uint64_t hashString(std::string_view s, uint64_t seed = 0);
// Hash of a volume's voxels, type and geometry.
uint64_t contentHash(const Volume& v);
std::string toHex(uint64_t h);

}  // namespace lhvis
