#include "io/compress.hpp"

#include <stdexcept>

#include <zlib.h>

namespace lhvis::detail {

std::vector<unsigned char> deflateBuffer(const void* data, std::size_t bytes, ZFormat format, int level) {
  z_stream zs{};
  const int windowBits = format == ZFormat::Gzip ? 15 + 16 : 15;
  if (deflateInit2(&zs, level, Z_DEFLATED, windowBits, 8, Z_DEFAULT_STRATEGY) != Z_OK)
    throw std::runtime_error("zlib: deflateInit2 failed");
  std::vector<unsigned char> out;
  out.resize(deflateBound(&zs, static_cast<uLong>(std::min<std::size_t>(bytes, 1u << 30))) + 64);
  const auto* in = static_cast<const unsigned char*>(data);
  std::size_t remaining = bytes;
  std::size_t produced = 0;
  int flush = Z_NO_FLUSH;
  do {
    const std::size_t chunk = std::min<std::size_t>(remaining, 1u << 30);
    zs.next_in = const_cast<unsigned char*>(in);
    zs.avail_in = static_cast<uInt>(chunk);
    in += chunk;
    remaining -= chunk;
    flush = remaining == 0 ? Z_FINISH : Z_NO_FLUSH;
    int rc;
    do {
      if (out.size() - produced < (1u << 16)) out.resize(out.size() * 2 + (1u << 16));
      zs.next_out = out.data() + produced;
      zs.avail_out = static_cast<uInt>(std::min<std::size_t>(out.size() - produced, 1u << 30));
      const uInt before = zs.avail_out;
      rc = deflate(&zs, flush);
      produced += before - zs.avail_out;
      if (rc == Z_STREAM_ERROR) {
        deflateEnd(&zs);
        throw std::runtime_error("zlib: deflate failed");
      }
    } while (zs.avail_in > 0 || (flush == Z_FINISH && rc != Z_STREAM_END));
  } while (flush != Z_FINISH);
  deflateEnd(&zs);
  out.resize(produced);
  return out;
}

}  // namespace lhvis::detail
