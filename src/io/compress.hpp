#pragma once
// Deflate helpers (private to io/): zlib for small payloads and for reading, ISA-L for large ones.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <vector>

namespace lhvis::detail {

enum class ZFormat { Gzip, Zlib };
// How deflate looks for repeats. Floating-point volumes (LH values, gradient magnitudes) have
// few long matches: run-length matching only compresses them about as well (gradient magnitude)
// or 25% larger (LH) at 1.8-2.7x the speed. Integer volumes (labels) compress far better with
// the full search.
enum class ZStrategy { Default, RunLength };
// What the NRRD writers (writeNrrd, StreamedNrrdWriter) use: run-length matching for float32 voxels.
inline ZStrategy nrrdGzipStrategy(bool float32Voxels) {
  return float32Voxels ? ZStrategy::RunLength : ZStrategy::Default;
}

// The bytes of a payload that may be strided: count elements of elementBytes bytes each, the first
// at data and each stride bytes after the one before (stride == elementBytes: packed). Lets a
// writer take one channel of an interleaved array (|g| of the 16-byte gradient texels) without
// copying it out first.
struct StridedBytes {
  const unsigned char* data = nullptr;
  std::size_t elementBytes = 1;
  std::size_t stride = 1;
  std::size_t count = 0;
  std::size_t bytes() const { return elementBytes * count; }
  bool packed() const { return stride == elementBytes; }
  // Copies the payload's bytes [offset, offset + n) to out. Expects offset + n <= bytes().
  void copy(std::size_t offset, std::size_t n, unsigned char* out) const;
};
// A packed payload of bytes bytes.
StridedBytes packedBytes(const void* data, std::size_t bytes);

// Large payloads are written in blocks of this size: compressed in parallel (independent deflate
// blocks joined into one stream), and one progress step each.
inline constexpr std::size_t kBlockBytes = std::size_t{4} << 20;
// The progress steps writeDeflated and writeStored report for a payload of bytes bytes: one per
// block, at least one.
inline uint64_t payloadBlocks(std::size_t bytes) { return bytes == 0 ? 1 : (bytes + kBlockBytes - 1) / kBlockBytes; }

// Where written bytes go (a file), in order.
using ByteSink = std::function<void(const void* data, std::size_t bytes)>;
// Called after each block went to the sink with the number of blocks it stands for (may be null).
using BlocksDone = std::function<void(uint64_t blocks)>;

// Sends src through sink as one gzip member or zlib stream. Payloads of at least two blocks are
// compressed in fixed blocks in parallel with ISA-L (igzip level 1), a few blocks at a time
// (memory: a batch of compressed blocks, never the whole output), with the same bytes for any
// thread count; smaller ones in one zlib call at level with strategy, so that small files keep
// the bytes they always had. Throws std::runtime_error if the compressor fails; whatever sink
// throws passes.
void writeDeflated(const StridedBytes& src, ZFormat format, int level, ZStrategy strategy, const ByteSink& sink,
                   const BlocksDone& done = {});
// writeDeflated's output for a payload given in pieces: feed() the bytes in order, then finish().
// The same bytes as writeDeflated(all of them, format, level, strategy) for any split of the
// input into feed() calls (tests/test_slab_io.cpp), with the same BlocksDone calls. Holds up to
// (max(8, 4 x threads) + 1) x 4 MiB of input: until two blocks came in, it cannot know which of
// writeDeflated's two paths the payload takes; after that, full blocks are compressed a batch
// at a time as they fill (the last block of the payload is held back until finish(), since it
// ends the deflate stream). Throws as writeDeflated does; std::logic_error for feed() after
// finish() or finish() twice.
class DeflateStream {
 public:
  DeflateStream(ZFormat format, int level, ZStrategy strategy, ByteSink sink, BlocksDone done = {});
  ~DeflateStream();
  DeflateStream(const DeflateStream&) = delete;
  DeflateStream& operator=(const DeflateStream&) = delete;
  void feed(const void* data, std::size_t bytes);
  void finish();
  uint64_t bytesIn() const;  // bytes fed so far

 private:
  struct State;
  std::unique_ptr<State> s_;
};

// Sends src's bytes through sink unchanged, a block at a time (a strided source is gathered into
// one block-sized buffer).
void writeStored(const StridedBytes& src, const ByteSink& sink, const BlocksDone& done = {});

// writeDeflated into memory (MetaImage needs the compressed size before the payload).
std::vector<unsigned char> deflateBuffer(const void* data, std::size_t bytes, ZFormat format, int level = 1,
                                         ZStrategy strategy = ZStrategy::Default);

// What a compressed payload inflates to, found by inflating it into a small scratch buffer (no
// allocation of the payload's size): readers check a header's size claim with it before they
// allocate, because ITK's NIfTI and MetaImage readers accept a short stream without an error.
struct InflateResult {
  enum class End { Limit, Complete, Truncated, Corrupt };
  uint64_t bytes = 0;               // bytes produced, at most the limit
  End end = End::Complete;          // Limit: stopped after limit bytes; Complete: the stream ended
  std::vector<unsigned char> head;  // the first headBytes bytes produced (fewer if the stream is shorter)
};
// Inflates the gzip or zlib stream (told apart by its header) that starts at offset in file, until
// limit bytes came out or the stream ends; concatenated gzip members count as one stream.
// Throws InputError if the file cannot be opened.
// maxInput bounds the compressed bytes read (a MetaImage's CompressedDataSize): a stream that
// needs more ends Truncated.
InflateResult inflateFile(const std::filesystem::path& file, uint64_t offset, uint64_t limit, std::size_t headBytes = 0,
                          uint64_t maxInput = UINT64_MAX);

// Inflates the gzip stream (one member or several, concatenated) that starts at offset in file
// straight into out, which it must fill exactly: bytes bytes, no more, no fewer. ISA-L's inflate
// (about three times zlib's speed), every member's CRC-32 checked. Returns false when the stream
// is corrupt, ends early or holds more (the caller then reads the file another way, whose error
// names the problem); out's contents are unspecified then. Throws InputError if the file cannot
// be opened.
// chunkRead (may be empty) is called after each kInflateChunkBytes of compressed input were read;
// what it throws passes.
inline constexpr std::size_t kInflateChunkBytes = std::size_t{4} << 20;
bool inflateGzipInto(const std::filesystem::path& file, uint64_t offset, void* out, std::size_t bytes,
                     const std::function<void()>& chunkRead = {});

}  // namespace lhvis::detail
