#pragma once
// The ascents of the mean shift from every non-empty bin, and the memo that lets them share their
// paths (private to analysis/mean_shift*.cpp; how the memo stays exact: mean_shift_ascent.cpp).
#include <algorithm>
#include <bit>
#include <cstdint>
#include <memory>
#include <vector>

#include "analysis/mean_shift.hpp"
#include "analysis/mean_shift_windows.hpp"

namespace lhvis::mean_shift_detail {

// The memo of one chunk of flat ascents: positions, both doubles bit for bit, to indices 0, 1, ...
// in the order they were added. Open addressing over 8-byte slots (32 bits of the hash and the
// index) with the positions kept in order, and a bit per slot that says whether it is taken: most
// lookups find a new position (an ascent meets a known one once), and the bits, small enough to
// stay in the L1 cache, let them claim a free slot without reading it. Grows at half load.
// Iteration order is never used.
class PositionMemo {
 public:
  explicit PositionMemo(Index expected) {
    reset(std::bit_ceil(std::max<Index>(64, 2 * expected)));
    keys_.reserve(expected);
  }

  // The index of position (x, y), added as the next index when absent; `created` says which happened.
  int32_t findOrAdd(double x, double y, bool& created) {
    if (2 * (keys_.size() + 1) > size_) grow();
    const uint64_t bx = std::bit_cast<uint64_t>(x), by = std::bit_cast<uint64_t>(y), hv = hash(bx, by);
    const auto tag = static_cast<uint32_t>(hv >> 32);
    for (Index i = hv & (size_ - 1);; i = (i + 1) & (size_ - 1)) {
      if (!taken(i)) {
        const auto index = static_cast<int32_t>(keys_.size());
        claim(i, tag, index);
        keys_.push_back({bx, by});
        created = true;
        return index;
      }
      const Slot& s = slots_[i];
      if (s.tag == tag && keys_[at(s.index)].x == bx && keys_[at(s.index)].y == by) {
        created = false;
        return s.index;
      }
    }
  }

 private:
  struct Key {
    uint64_t x, y;
  };
  struct Slot {
    uint32_t tag;
    int32_t index;
  };
  static uint64_t hash(uint64_t a, uint64_t b) {
    uint64_t z = a * 0x9E3779B97F4A7C15ull ^ (b + 0x632BE59BD9B4E019ull + (a << 6) + (a >> 2));
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  bool taken(Index i) const { return (taken_[i / 64] >> (i % 64)) & 1; }
  void claim(Index i, uint32_t tag, int32_t index) {
    taken_[i / 64] |= uint64_t{1} << (i % 64);
    slots_[i] = {tag, index};
  }
  void reset(Index size) {
    size_ = size;
    slots_ = std::make_unique_for_overwrite<Slot[]>(size);  // read only where taken
    taken_.assign((size + 63) / 64, 0);
  }
  void grow() {
    reset(2 * size_);
    for (Index k = 0; k < keys_.size(); ++k) {
      const uint64_t hv = hash(keys_[k].x, keys_[k].y);
      Index i = hv & (size_ - 1);
      while (taken(i)) i = (i + 1) & (size_ - 1);
      claim(i, static_cast<uint32_t>(hv >> 32), static_cast<int32_t>(k));
    }
  }
  Index size_ = 0;
  std::unique_ptr<Slot[]> slots_;
  std::vector<uint64_t> taken_;
  std::vector<Key> keys_;
};

struct AscentOutput {
  std::vector<BinPoint> mode;  // per non-empty bin (in bin order), index coordinates
  int64_t windowSums = 0;
  int64_t refineSteps = 0;
};

// Epanechnikov: the plain continuous ascent from every non-empty bin (dataBins, ascending); the
// memo (o.pathMemo) shares positions that several ascents reach bit for bit (mean_shift_ascent.cpp).
AscentOutput flatAscent(const Prepared& p, const std::vector<int32_t>& dataBins, const MeanShiftOptions& o);

// Normal kernel: the lattice ascent (memo on lattice points), then the continuous finish from
// each lattice terminal (mean_shift_ascent.cpp; the lattice sums: mean_shift_windows.cpp).
AscentOutput normalAscent(const Prepared& p, const std::vector<int32_t>& dataBins, const MeanShiftOptions& o);

}  // namespace lhvis::mean_shift_detail
