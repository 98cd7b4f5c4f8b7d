#include "io/compress.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <string>

#include <zlib.h>

#include "core/error.hpp"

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

InflateResult inflateFile(const std::filesystem::path& file, uint64_t offset, uint64_t limit, std::size_t headBytes) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw InputError(file, std::string("cannot open: ") + std::strerror(errno));
  in.seekg(static_cast<std::streamoff>(offset));
  InflateResult r;
  z_stream zs{};
  if (inflateInit2(&zs, 15 + 32) != Z_OK) throw std::runtime_error("zlib: inflateInit2 failed");
  constexpr std::size_t kChunk = 1 << 18;
  std::vector<unsigned char> inBuf(kChunk), outBuf(kChunk);
  // Returns false at the end of the file.
  auto refill = [&] {
    if (zs.avail_in > 0) return true;
    in.read(reinterpret_cast<char*>(inBuf.data()), static_cast<std::streamsize>(kChunk));
    zs.next_in = inBuf.data();
    zs.avail_in = static_cast<uInt>(in.gcount());
    return zs.avail_in > 0;
  };
  while (true) {
    if (r.bytes >= limit) {
      r.end = InflateResult::End::Limit;
      break;
    }
    if (!refill()) {
      r.end = InflateResult::End::Truncated;
      break;
    }
    zs.next_out = outBuf.data();
    zs.avail_out = static_cast<uInt>(kChunk);
    const int rc = inflate(&zs, Z_NO_FLUSH);
    const std::size_t produced = kChunk - zs.avail_out;
    if (r.head.size() < headBytes)
      r.head.insert(r.head.end(), outBuf.begin(),
                    outBuf.begin() + static_cast<std::ptrdiff_t>(std::min(produced, headBytes - r.head.size())));
    r.bytes = std::min(limit, r.bytes + produced);
    if (rc == Z_STREAM_END) {
      // Another gzip member may follow (gzip readers treat concatenated members as one stream).
      if (!refill() || zs.avail_in < 2 || zs.next_in[0] != 0x1f || zs.next_in[1] != 0x8b) {
        r.end = r.bytes >= limit ? InflateResult::End::Limit : InflateResult::End::Complete;
        break;
      }
      inflateReset(&zs);
    } else if (rc != Z_OK && rc != Z_BUF_ERROR) {
      r.end = InflateResult::End::Corrupt;
      break;
    }
  }
  inflateEnd(&zs);
  return r;
}

}  // namespace lhvis::detail
