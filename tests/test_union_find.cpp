// The union-find of core (used by the mean shift's mode merging and by the connected components):
// sets and roots against partitions known by construction. Both users rely on the lowest index
// of a set being its root, whatever the order of the unions, and on every parent lying below its
// child.
#include <algorithm>
#include <cstdint>
#include <numeric>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "core/union_find.hpp"

namespace lhvis {
namespace {

// The root of every element (the lowest index of its set) by one ascending pass over the parents,
// the way the connected components read them.
std::vector<int32_t> rootsByParents(const UnionFind& uf) {
  std::vector<int32_t> root(static_cast<std::size_t>(uf.size()));
  for (int32_t a = 0; a < uf.size(); ++a) {
    const int32_t p = uf.parent(a);
    EXPECT_LE(p, a);
    root[static_cast<std::size_t>(a)] = p == a ? a : root[static_cast<std::size_t>(p)];
  }
  return root;
}

TEST(UnionFind, SingletonsAreTheirOwnRoots) {
  UnionFind uf(5);
  EXPECT_EQ(uf.size(), 5);
  for (int32_t a = 0; a < 5; ++a) {
    EXPECT_EQ(uf.find(a), a);
    EXPECT_EQ(uf.parent(a), a);
  }
  EXPECT_EQ(UnionFind(0).size(), 0);
}

TEST(UnionFind, KnownPartition) {
  // {0, 3, 6, 9}, {1, 4, 7}, {2}, {5, 8}: united from the top down, so that every union first
  // meets the higher indices; the roots must still be the lowest ones.
  UnionFind uf(10);
  uf.unite(9, 6);
  uf.unite(6, 3);
  uf.unite(3, 0);
  uf.unite(7, 4);
  uf.unite(4, 1);
  uf.unite(8, 5);
  uf.unite(9, 0);  // already one set
  const std::vector<int32_t> expected = {0, 1, 2, 0, 1, 5, 0, 1, 5, 0};
  for (int32_t a = 0; a < 10; ++a) EXPECT_EQ(uf.find(a), expected[static_cast<std::size_t>(a)]) << a;
  EXPECT_EQ(rootsByParents(uf), expected);
  // Joining two sets keeps the lower root: {1, 4, 7} and {5, 8} under 1.
  uf.unite(8, 7);
  EXPECT_EQ(uf.find(5), 1);
  EXPECT_EQ(uf.find(8), 1);
  EXPECT_EQ(uf.find(0), 0);
}

TEST(UnionFind, RootsDoNotDependOnTheOrderOfUnions) {
  // Chains of elements with the same residue mod 7, united in a shuffled order: the root of each
  // is its residue.
  constexpr int32_t kN = 1000, kSets = 7;
  std::vector<std::pair<int32_t, int32_t>> pairs;
  for (int32_t a = kSets; a < kN; ++a) pairs.emplace_back(a, a - kSets);
  std::mt19937 rng(3);
  for (int trial = 0; trial < 5; ++trial) {
    std::shuffle(pairs.begin(), pairs.end(), rng);
    UnionFind uf(kN);
    for (const auto& [a, b] : pairs) {
      if (trial % 2)
        uf.unite(b, a);
      else
        uf.unite(a, b);
    }
    std::vector<int32_t> expected(kN);
    for (int32_t a = 0; a < kN; ++a) expected[static_cast<std::size_t>(a)] = a % kSets;
    EXPECT_EQ(rootsByParents(uf), expected) << "trial " << trial;
    for (int32_t a = 0; a < kN; ++a) ASSERT_EQ(uf.find(a), a % kSets) << a;
  }
}

}  // namespace
}  // namespace lhvis
