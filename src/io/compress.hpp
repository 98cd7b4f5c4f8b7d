#pragma once
// zlib helpers (private to io/).
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <vector>

namespace lhvis::detail {

enum class ZFormat { Gzip, Zlib };
// How deflate looks for repeats. Floating-point volumes (LH values, gradient magnitudes) have
// few long matches: run-length matching only compresses them about as well (gradient magnitude)
// or 25% larger (LH) at 1.8-2.7x the speed. Integer volumes (labels) compress far better with
// the full search.
enum class ZStrategy { Default, RunLength };
// Compresses with deflate at a fast level (derived volumes are large and mostly smooth).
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
InflateResult inflateFile(const std::filesystem::path& file, uint64_t offset, uint64_t limit, std::size_t headBytes = 0);

}  // namespace lhvis::detail
