#pragma once
// Disjoint sets over the indices 0 .. n-1 (union-find with path halving). The lowest index of a set
// is its root, whatever the order of the unions, so results built on the roots do not depend on
// the order in which the unions come (the thread count, for instance). Header-only: find and unite
// sit in the inner loops of their users.
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <utility>
#include <vector>

#include "core/error.hpp"

namespace lhvis {

class UnionFind {
 public:
  // n singletons. Expects 0 <= n <= 2^31 - 1.
  explicit UnionFind(int64_t n) {
    LHVIS_ASSERT(n >= 0 && n <= std::numeric_limits<int32_t>::max(), "{} elements", n);
    parent_.resize(static_cast<std::size_t>(n));
    std::iota(parent_.begin(), parent_.end(), 0);
  }

  int64_t size() const { return static_cast<int64_t>(parent_.size()); }

  // The root of a's set: its lowest index. Shortens the path it walks (every other node then points
  // to its grandparent), which keeps every parent below its child.
  int32_t find(int32_t a) {
    while (parent_[at(a)] != a) a = parent_[at(a)] = parent_[at(parent_[at(a)])];
    return a;
  }

  // Joins the sets of a and b; the lower of the two roots stays the root. Unions that touch
  // disjoint sets may run in parallel.
  void unite(int32_t a, int32_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (b < a) std::swap(a, b);
    parent_[at(b)] = a;
  }

  // The parent of a: a itself for a root, else a lower index (so one ascending pass over the
  // parents gives every element its root without find).
  int32_t parent(int32_t a) const { return parent_[at(a)]; }

 private:
  static std::size_t at(int32_t a) { return static_cast<std::size_t>(a); }
  std::vector<int32_t> parent_;
};

}  // namespace lhvis
