#include "io/compress.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <string>

#include <zlib.h>

#include "core/error.hpp"
#include "core/parallel.hpp"

namespace lhvis::detail {

namespace {

std::vector<unsigned char> deflateSerial(const void* data, std::size_t bytes, ZFormat format, int level, int strategy) {
  z_stream zs{};
  const int windowBits = format == ZFormat::Gzip ? 15 + 16 : 15;
  if (deflateInit2(&zs, level, Z_DEFLATED, windowBits, 8, strategy) != Z_OK)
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

// Raw deflate of one block. Z_SYNC_FLUSH ends it on a byte boundary (with an empty stored block),
// so independently compressed blocks concatenate into one valid deflate stream, as pigz does; the
// last block ends the stream with Z_FINISH.
std::vector<unsigned char> deflateBlock(const unsigned char* p, std::size_t n, int level, int strategy, bool last) {
  z_stream zs{};
  if (deflateInit2(&zs, level, Z_DEFLATED, -15, 8, strategy) != Z_OK) throw std::runtime_error("zlib: deflateInit2 failed");
  std::vector<unsigned char> out(deflateBound(&zs, static_cast<uLong>(n)) + 64);
  zs.next_in = const_cast<unsigned char*>(p);
  zs.avail_in = static_cast<uInt>(n);
  zs.next_out = out.data();
  zs.avail_out = static_cast<uInt>(out.size());
  const int rc = deflate(&zs, last ? Z_FINISH : Z_SYNC_FLUSH);
  const bool ok = last ? rc == Z_STREAM_END : rc == Z_OK;
  out.resize(out.size() - zs.avail_out);
  deflateEnd(&zs);
  if (!ok || zs.avail_in != 0) throw std::runtime_error("zlib: deflate failed");
  return out;
}

void putLe32(std::vector<unsigned char>& v, uint32_t x) {
  for (int i = 0; i < 4; ++i) v.push_back(static_cast<unsigned char>(x >> (8 * i)));
}

}  // namespace

std::vector<unsigned char> deflateBuffer(const void* data, std::size_t bytes, ZFormat format, int level, ZStrategy zs) {
  const int strategy = zs == ZStrategy::RunLength ? Z_RLE : Z_DEFAULT_STRATEGY;
  // Large payloads are compressed in fixed 4 MiB blocks in parallel: the same output for any
  // thread count, one gzip member / zlib stream that every reader inflates as usual.
  constexpr std::size_t kBlock = std::size_t{4} << 20;
  if (bytes < 2 * kBlock) return deflateSerial(data, bytes, format, level, strategy);
  const auto* p = static_cast<const unsigned char*>(data);
  const auto blocks = static_cast<int64_t>((bytes + kBlock - 1) / kBlock);
  std::vector<std::vector<unsigned char>> parts(static_cast<std::size_t>(blocks));
  std::vector<uLong> sums(static_cast<std::size_t>(blocks));
  parallelFor(0, blocks, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b) {
      const std::size_t off = static_cast<std::size_t>(b) * kBlock, n = std::min(kBlock, bytes - off);
      parts[static_cast<std::size_t>(b)] = deflateBlock(p + off, n, level, strategy, b == blocks - 1);
      sums[static_cast<std::size_t>(b)] = format == ZFormat::Gzip ? crc32(0L, p + off, static_cast<uInt>(n))
                                                                  : adler32(1L, p + off, static_cast<uInt>(n));
    }
  });
  uLong sum = format == ZFormat::Gzip ? crc32(0L, Z_NULL, 0) : adler32(0L, Z_NULL, 0);
  for (int64_t b = 0; b < blocks; ++b) {
    const std::size_t off = static_cast<std::size_t>(b) * kBlock, n = std::min(kBlock, bytes - off);
    sum = format == ZFormat::Gzip ? crc32_combine(sum, sums[static_cast<std::size_t>(b)], static_cast<z_off_t>(n))
                                  : adler32_combine(sum, sums[static_cast<std::size_t>(b)], static_cast<z_off_t>(n));
  }
  std::size_t total = 18;
  for (const auto& part : parts) total += part.size();
  std::vector<unsigned char> out;
  out.reserve(total);
  if (format == ZFormat::Gzip) {
    const unsigned char header[10] = {0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 0xff};
    out.insert(out.end(), header, header + 10);
  } else {
    out.push_back(0x78);  // deflate, 32 KiB window
    out.push_back(0x01);  // fastest level, no dictionary; (0x78 << 8 | 0x01) % 31 == 0
  }
  for (const auto& part : parts) out.insert(out.end(), part.begin(), part.end());
  if (format == ZFormat::Gzip) {
    putLe32(out, static_cast<uint32_t>(sum));
    putLe32(out, static_cast<uint32_t>(bytes & 0xffffffffu));
  } else {
    for (int i = 3; i >= 0; --i) out.push_back(static_cast<unsigned char>(sum >> (8 * i)));  // big-endian
  }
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
