#include "core/hash.hpp"

#include <cstring>
#include <vector>

#include <fmt/format.h>

#include "core/parallel.hpp"

namespace lhvis {
namespace {

constexpr uint64_t kPrime1 = 0x9E3779B185EBCA87ull, kPrime2 = 0xC2B2AE3D27D4EB4Full, kPrime3 = 0x165667B19E3779F9ull;

inline uint64_t rotl(uint64_t x, int r) { return (x << r) | (x >> (64 - r)); }
inline uint64_t mix(uint64_t h) {
  h ^= h >> 33;
  h *= kPrime2;
  h ^= h >> 29;
  h *= kPrime3;
  h ^= h >> 32;
  return h;
}

// Four independent lanes over 32-byte blocks (xxHash64's structure), then the tail byte by byte.
uint64_t hashChunk(const unsigned char* p, std::size_t n, uint64_t seed) {
  uint64_t v[4] = {seed + kPrime1 + kPrime2, seed + kPrime2, seed, seed - kPrime1};
  std::size_t i = 0;
  for (; i + 32 <= n; i += 32)
    for (int l = 0; l < 4; ++l) {
      uint64_t w;
      std::memcpy(&w, p + i + 8 * l, 8);
      v[l] = rotl(v[l] + w * kPrime2, 31) * kPrime1;
    }
  uint64_t h = rotl(v[0], 1) + rotl(v[1], 7) + rotl(v[2], 12) + rotl(v[3], 18) + n;
  for (; i < n; ++i) h = rotl(h ^ (p[i] * kPrime3), 11) * kPrime1;
  return mix(h);
}

}  // namespace

uint64_t hashBytes(const void* data, std::size_t bytes, uint64_t seed) {
  const auto* p = static_cast<const unsigned char*>(data);
  constexpr int64_t kChunk = 1 << 20;
  const int64_t n = static_cast<int64_t>(bytes);
  std::vector<uint64_t> parts(static_cast<std::size_t>(chunkCount(0, n, kChunk)));
  parallelForChunks(0, n, kChunk, [&](int64_t c, int64_t b, int64_t e) {
    parts[static_cast<std::size_t>(c)] = hashChunk(p + b, static_cast<std::size_t>(e - b), seed + static_cast<uint64_t>(c));
  });
  uint64_t h = mix(seed ^ bytes ^ kPrime3);
  for (uint64_t x : parts) h = mix(h ^ (x + kPrime1 + (h << 6) + (h >> 2)));
  return h;
}

uint64_t hashString(std::string_view s, uint64_t seed) { return hashChunk(reinterpret_cast<const unsigned char*>(s.data()), s.size(), seed); }

uint64_t contentHash(const Volume& v) {
  const Geometry& g = v.geometry();
  const std::string desc =
      fmt::format("{}|{}x{}x{}|{:.17g},{:.17g},{:.17g}|{:.17g},{:.17g},{:.17g}", toString(v.type()), g.dims.x, g.dims.y,
                  g.dims.z, g.spacing.x, g.spacing.y, g.spacing.z, g.origin.x, g.origin.y, g.origin.z);
  return hashBytes(v.bytes(), v.byteSize(), hashString(desc));
}

std::string toHex(uint64_t h) { return fmt::format("{:016x}", h); }

}  // namespace lhvis
