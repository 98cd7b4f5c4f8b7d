#include "io/compress.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <string>

#include <isa-l/crc.h>
#include <isa-l/igzip_lib.h>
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

// Raw deflate of one block with ISA-L's igzip at its level 1. SYNC_FLUSH ends the block on a byte
// boundary (with an empty stored block), so independently compressed blocks concatenate into one
// valid deflate stream, as pigz does; the last block ends the stream. ISA-L rather than zlib
// (4x slower on these payloads) or libdeflate (no flush that ends a block without ending the
// stream): docs/performance.md, "Writing the analysis folder".
//
// Every block gets a fresh, zeroed level buffer (ISA-L's hash tables and token buffer, 280 KiB):
// a buffer kept per thread carried the last block's state into the next one on that thread, so
// which blocks a thread had compressed before was an input the output could depend on, and which
// thread takes which block changes from run to run (a CI run once saw 17 bytes of a 10 MB float
// volume's second block differ between 1 and 2 threads, Compress.FloatVolumesRoundTripWith-
// RunLengthMatching; both decoded to the same data). A fresh buffer leaves the bytes a function
// of the block alone, at the price of zeroing 280 KiB per 4 MiB block.
std::vector<unsigned char> deflateBlock(const unsigned char* p, std::size_t n, bool last) {
  std::vector<uint8_t> levelBuffer(ISAL_DEF_LVL1_DEFAULT);
  isal_zstream zs{};
  isal_deflate_init(&zs);
  zs.gzip_flag = IGZIP_DEFLATE;
  zs.level = 1;
  zs.level_buf = levelBuffer.data();
  zs.level_buf_size = static_cast<uint32_t>(levelBuffer.size());
  zs.flush = SYNC_FLUSH;
  zs.end_of_stream = last ? 1 : 0;
  zs.next_in = const_cast<uint8_t*>(p);
  zs.avail_in = static_cast<uint32_t>(n);
  // Incompressible input grows by a few bytes per 64 KiB stored block; more room when even that is short.
  std::vector<unsigned char> out(n + n / 64 + 1024);
  std::size_t produced = 0;
  while (true) {
    zs.next_out = out.data() + produced;
    zs.avail_out = static_cast<uint32_t>(out.size() - produced);
    if (isal_deflate(&zs) != COMP_OK) throw std::runtime_error("isa-l: deflate failed");
    produced = out.size() - zs.avail_out;
    const bool done = zs.avail_in == 0 && (last ? zs.internal_state.state == ZSTATE_END : zs.avail_out > 0);
    if (done) break;
    out.resize(out.size() * 2);
  }
  out.resize(produced);
  return out;
}

void putLe32(std::vector<unsigned char>& v, uint32_t x) {
  for (int i = 0; i < 4; ++i) v.push_back(static_cast<unsigned char>(x >> (8 * i)));
}

void reportDone(const BlocksDone& done, uint64_t blocks) {
  if (done) done(blocks);
}

}  // namespace

void StridedBytes::copy(std::size_t offset, std::size_t n, unsigned char* out) const {
  if (packed()) {
    std::memcpy(out, data + offset, n);
    return;
  }
  std::size_t e = offset / elementBytes, within = offset % elementBytes;
  if (elementBytes == 4 && within == 0) {
    // float32 channels (|g|): a fixed-size copy the compiler turns into one load and store
    for (; n >= 4; n -= 4, out += 4, ++e) std::memcpy(out, data + e * stride, 4);
  }
  while (n > 0) {
    const std::size_t take = std::min(n, elementBytes - within);
    std::memcpy(out, data + e * stride + within, take);
    out += take;
    n -= take;
    within = 0;
    ++e;
  }
}

StridedBytes packedBytes(const void* data, std::size_t bytes) {
  return StridedBytes{static_cast<const unsigned char*>(data), 1, 1, bytes};
}

namespace {

// Blocks compressed per parallel batch: a few per thread keeps every thread busy; the output does
// not depend on it.
int64_t batchBlocks() { return std::max<int64_t>(8, 4 * threadCount()); }

// Payloads below two blocks: one zlib call, so that small files keep the bytes zlib's own
// gzip/zlib framing gives them.
void deflateSmall(const unsigned char* p, std::size_t bytes, ZFormat format, int level, ZStrategy zs,
                  const ByteSink& sink, const BlocksDone& done) {
  const auto z = deflateSerial(p, bytes, format, level, zs == ZStrategy::RunLength ? Z_RLE : Z_DEFAULT_STRATEGY);
  sink(z.data(), z.size());
  reportDone(done, payloadBlocks(bytes));
}

}  // namespace

// The block path shared by writeDeflated and DeflateStream: fixed kBlockBytes blocks compressed in
// parallel (the same output for any thread count), joined into one gzip member / zlib stream that
// every reader inflates as usual, a batch at a time and written in order, so the compressed
// payload is never held whole.
class BlockDeflater {
 public:
  BlockDeflater(ZFormat format, const ByteSink& sink, const BlocksDone& done)
      : gzip_(format == ZFormat::Gzip), sink_(sink), done_(done) {
    if (gzip_) {
      const unsigned char header[10] = {0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 0xff};
      sink_(header, sizeof header);
    } else {
      const unsigned char header[2] = {0x78, 0x01};  // deflate, 32 KiB window, fastest; 0x7801 % 31 == 0
      sink_(header, sizeof header);
    }
    sum_ = gzip_ ? crc32(0L, Z_NULL, 0) : adler32(0L, Z_NULL, 0);
  }

  // Where block i of a batch lies and how long it is: a pointer to its bytes, gathered into scratch
  // (resized as needed) when they are not contiguous.
  using BlockSource =
      std::function<const unsigned char*(int64_t i, std::vector<unsigned char>& scratch, std::size_t& n)>;
  // Compresses count blocks in parallel and sends them to the sink in order, one BlocksDone each;
  // the last of them ends the deflate stream when endsStream.
  void batch(int64_t count, const BlockSource& source, bool endsStream) {
    parts_.resize(static_cast<std::size_t>(count));
    sums_.resize(static_cast<std::size_t>(count));
    sizes_.resize(static_cast<std::size_t>(count));
    parallelFor(0, count, 1, [&](int64_t first, int64_t last) {
      std::vector<unsigned char> scratch;
      for (int64_t b = first; b < last; ++b) {
        const auto slot = static_cast<std::size_t>(b);
        std::size_t n = 0;
        const unsigned char* p = source(b, scratch, n);
        parts_[slot] = deflateBlock(p, n, endsStream && b == count - 1);
        sums_[slot] = gzip_ ? crc32_gzip_refl(0, p, n) : adler32(1L, p, static_cast<uInt>(n));
        sizes_[slot] = n;
      }
    });
    for (std::size_t slot = 0; slot < parts_.size(); ++slot) {
      const std::size_t n = sizes_[slot];
      sum_ = gzip_ ? crc32_combine(sum_, sums_[slot], static_cast<z_off_t>(n))
                   : adler32_combine(sum_, sums_[slot], static_cast<z_off_t>(n));
      total_ += n;
      sink_(parts_[slot].data(), parts_[slot].size());
      std::vector<unsigned char>().swap(parts_[slot]);
      reportDone(done_, 1);
    }
  }

  // The trailer: the checksum (and for gzip the size mod 2^32) of every block's bytes.
  void finish() {
    std::vector<unsigned char> trailer;
    if (gzip_) {
      putLe32(trailer, static_cast<uint32_t>(sum_));
      putLe32(trailer, static_cast<uint32_t>(total_ & 0xffffffffu));
    } else {
      for (int i = 3; i >= 0; --i) trailer.push_back(static_cast<unsigned char>(sum_ >> (8 * i)));  // big-endian
    }
    sink_(trailer.data(), trailer.size());
  }

 private:
  bool gzip_;
  const ByteSink& sink_;
  const BlocksDone& done_;
  uLong sum_ = 0;
  uint64_t total_ = 0;
  std::vector<std::vector<unsigned char>> parts_;
  std::vector<uLong> sums_;
  std::vector<std::size_t> sizes_;
};

void writeDeflated(const StridedBytes& src, ZFormat format, int level, ZStrategy zs, const ByteSink& sink,
                   const BlocksDone& done) {
  const std::size_t bytes = src.bytes();
  if (bytes < 2 * kBlockBytes) {
    std::vector<unsigned char> gathered;
    const unsigned char* p = src.data;
    if (!src.packed()) {
      gathered.resize(bytes);
      src.copy(0, bytes, gathered.data());
      p = gathered.data();
    }
    deflateSmall(p, bytes, format, level, zs, sink, done);
    return;
  }
  const auto blocks = static_cast<int64_t>((bytes + kBlockBytes - 1) / kBlockBytes);
  const int64_t batch = batchBlocks();
  BlockDeflater deflater(format, sink, done);
  for (int64_t b0 = 0; b0 < blocks; b0 += batch) {
    const int64_t b1 = std::min(blocks, b0 + batch);
    deflater.batch(
        b1 - b0,
        [&](int64_t i, std::vector<unsigned char>& scratch, std::size_t& n) -> const unsigned char* {
          const std::size_t off = static_cast<std::size_t>(b0 + i) * kBlockBytes;
          n = std::min(kBlockBytes, bytes - off);
          if (src.packed()) return src.data + off;
          scratch.resize(kBlockBytes);
          src.copy(off, n, scratch.data());
          return scratch.data();
        },
        b1 == blocks);
  }
  deflater.finish();
}

// DeflateStream holds up to batchBlocks() + 1 blocks: when that many are in, the first
// batchBlocks() are compressed (more input follows them, so none of them ends the stream) and the
// last one moves to the front. Until the first batch it cannot know whether the payload reaches
// two blocks, so finish() decides between the one zlib call and the block path, as writeDeflated
// decides by the size: any split of the input into feed() calls gives writeDeflated's bytes.
struct DeflateStream::State {
  ZFormat format;
  int level;
  ZStrategy strategy;
  ByteSink sink;
  BlocksDone done;
  std::size_t capacity = static_cast<std::size_t>(batchBlocks() + 1) * kBlockBytes;
  std::vector<unsigned char> buffer;
  std::unique_ptr<BlockDeflater> deflater;
  uint64_t fed = 0;
  bool finished = false;

  void compress(int64_t count, bool endsStream) {
    if (!deflater) deflater = std::make_unique<BlockDeflater>(format, sink, done);
    const std::size_t size = buffer.size();
    deflater->batch(
        count,
        [&](int64_t i, std::vector<unsigned char>&, std::size_t& n) -> const unsigned char* {
          const std::size_t off = static_cast<std::size_t>(i) * kBlockBytes;
          n = std::min(kBlockBytes, size - off);
          return buffer.data() + off;
        },
        endsStream);
  }
};

DeflateStream::DeflateStream(ZFormat format, int level, ZStrategy strategy, ByteSink sink, BlocksDone done)
    : s_(std::make_unique<State>()) {
  s_->format = format;
  s_->level = level;
  s_->strategy = strategy;
  s_->sink = std::move(sink);
  s_->done = std::move(done);
}

DeflateStream::~DeflateStream() = default;

void DeflateStream::feed(const void* data, std::size_t bytes) {
  if (s_->finished) throw std::logic_error("DeflateStream::feed after finish");
  const auto* p = static_cast<const unsigned char*>(data);
  while (bytes > 0) {
    const std::size_t take = std::min(bytes, s_->capacity - s_->buffer.size());
    s_->buffer.insert(s_->buffer.end(), p, p + take);
    p += take;
    bytes -= take;
    s_->fed += take;
    if (s_->buffer.size() == s_->capacity) {
      const int64_t batch = batchBlocks();
      s_->compress(batch, false);
      const std::size_t kept = static_cast<std::size_t>(batch) * kBlockBytes;
      s_->buffer.erase(s_->buffer.begin(), s_->buffer.begin() + static_cast<std::ptrdiff_t>(kept));
    }
  }
}

void DeflateStream::finish() {
  if (s_->finished) throw std::logic_error("DeflateStream::finish twice");
  s_->finished = true;
  const std::size_t size = s_->buffer.size();
  if (!s_->deflater && size < 2 * kBlockBytes) {
    deflateSmall(s_->buffer.data(), size, s_->format, s_->level, s_->strategy, s_->sink, s_->done);
  } else {
    // With a batch compressed, at least one full block is still held (the last ends the stream).
    s_->compress(static_cast<int64_t>((size + kBlockBytes - 1) / kBlockBytes), true);
    s_->deflater->finish();
  }
  std::vector<unsigned char>().swap(s_->buffer);
}

uint64_t DeflateStream::bytesIn() const { return s_->fed; }

void writeStored(const StridedBytes& src, const ByteSink& sink, const BlocksDone& done) {
  const std::size_t bytes = src.bytes();
  std::vector<unsigned char> gathered(src.packed() ? 0 : std::min(bytes, kBlockBytes));
  for (std::size_t off = 0; off < bytes; off += kBlockBytes) {
    const std::size_t n = std::min(kBlockBytes, bytes - off);
    if (src.packed()) {
      sink(src.data + off, n);
    } else {
      src.copy(off, n, gathered.data());
      sink(gathered.data(), n);
    }
    reportDone(done, 1);
  }
  if (bytes == 0) reportDone(done, 1);
}

std::vector<unsigned char> deflateBuffer(const void* data, std::size_t bytes, ZFormat format, int level, ZStrategy zs) {
  std::vector<unsigned char> out;
  writeDeflated(packedBytes(data, bytes), format, level, zs, [&](const void* p, std::size_t n) {
    const auto* c = static_cast<const unsigned char*>(p);
    out.insert(out.end(), c, c + n);
  });
  return out;
}

InflateResult inflateFile(const std::filesystem::path& file, uint64_t offset, uint64_t limit, std::size_t headBytes,
                          uint64_t maxInput) {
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
    if (maxInput == 0) return false;
    in.read(reinterpret_cast<char*>(inBuf.data()), static_cast<std::streamsize>(std::min<uint64_t>(kChunk, maxInput)));
    maxInput -= static_cast<uint64_t>(in.gcount());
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

bool inflateGzipInto(const std::filesystem::path& file, uint64_t offset, void* out, std::size_t bytes,
                     const std::function<void()>& chunkRead) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw InputError(file, std::string("cannot open: ") + std::strerror(errno));
  in.seekg(static_cast<std::streamoff>(offset));
  if (!in) return false;
  std::vector<unsigned char> chunk(kInflateChunkBytes);
  unsigned char spill[64];  // where bytes beyond out would go: any is an error
  inflate_state st;
  isal_inflate_init(&st);
  st.crc_flag = ISAL_GZIP;
  st.next_out = static_cast<uint8_t*>(out);
  st.avail_out = static_cast<uint32_t>(std::min<std::size_t>(bytes, UINT32_MAX));
  std::size_t outLeft = bytes - st.avail_out;  // beyond what avail_out (32 bits) can say
  bool eof = false, spilling = false;
  for (;;) {
    if (st.avail_in == 0 && !eof) {
      in.read(reinterpret_cast<char*>(chunk.data()), static_cast<std::streamsize>(chunk.size()));
      const auto got = static_cast<uint32_t>(in.gcount());
      eof = got < chunk.size();
      st.next_in = chunk.data();
      st.avail_in = got;
      if (chunkRead) chunkRead();
    }
    if (st.avail_out == 0) {
      if (outLeft > 0) {
        const auto n = static_cast<uint32_t>(std::min<std::size_t>(outLeft, UINT32_MAX));
        outLeft -= n;
        // next_out already points just past what was written.
        st.avail_out = n;
      } else {
        if (spilling) return false;  // the stream holds more than bytes
        spilling = true;
        st.next_out = spill;
        st.avail_out = sizeof spill;
      }
    }
    const int rc = isal_inflate(&st);
    if (rc < 0) return false;
    if (spilling && st.avail_out < sizeof spill) return false;
    if (st.block_state == ISAL_BLOCK_FINISH) {
      const bool full = spilling || (st.avail_out == 0 && outLeft == 0);
      if (full) return true;
      // Another member may follow: only whitespace-free gzip data counts.
      if (st.avail_in == 0 && eof) return false;  // ended early
      uint8_t* nextIn = st.next_in;
      const uint32_t availIn = st.avail_in;
      uint8_t* nextOut = st.next_out;
      const uint32_t availOut = st.avail_out;
      isal_inflate_reset(&st);
      st.crc_flag = ISAL_GZIP;
      st.next_in = nextIn;
      st.avail_in = availIn;
      st.next_out = nextOut;
      st.avail_out = availOut;
      continue;
    }
    if (st.avail_in == 0 && eof && st.avail_out > 0) return false;  // cut short
  }
}

}  // namespace lhvis::detail
