// Connected components of label volumes (thesis chapter 6: objects with the same LH values that
// lie apart in space) against volumes whose components are known by construction.
#include <algorithm>
#include <cmath>
#include <cstdlib>

#include <gtest/gtest.h>

#include "analysis/components.hpp"
#include "core/error.hpp"
#include "core/parallel.hpp"
#include "core/phantom.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

struct LabelVolume {
  Dims dims;
  std::vector<uint16_t> v;
  explicit LabelVolume(Dims d) : dims(d), v(static_cast<std::size_t>(d.count()), 0) {}
  uint16_t& operator()(int64_t x, int64_t y, int64_t z) { return v[static_cast<std::size_t>(dims.index(x, y, z))]; }
  void box(int64_t x0, int64_t y0, int64_t z0, int64_t x1, int64_t y1, int64_t z1, uint16_t label) {  // inclusive
    for (int64_t z = z0; z <= z1; ++z)
      for (int64_t y = y0; y <= y1; ++y)
        for (int64_t x = x0; x <= x1; ++x) (*this)(x, y, z) = label;
  }
};

uint16_t labelAt(const ComponentLabels& c, int64_t x, int64_t y, int64_t z) { return c.labels[static_cast<std::size_t>(c.dims.index(x, y, z))]; }

TEST(Components, TwoSeparateBallsOfOneLabelGetTwoLabels) {
  // The TwoBalls phantom's sharp geometry: one material, two objects (the case the LH histogram
  // alone cannot tell apart). Each ball becomes its own label; their voxel counts are the balls'.
  PhantomOptions o;
  o.kind = PhantomKind::TwoBalls;
  o.dims = {48, 32, 32};
  LabelVolume l(o.dims);
  int64_t left = 0, right = 0;
  for (int64_t z = 0; z < o.dims.z; ++z)
    for (int64_t y = 0; y < o.dims.y; ++y)
      for (int64_t x = 0; x < o.dims.x; ++x)
        if (phantomMaterialAt(o, {double(x), double(y), double(z)}) == 1) {
          l(x, y, z) = 5;
          (x < o.dims.x / 2 ? left : right) += 1;
        }
  ASSERT_GT(left, 100);
  ASSERT_GT(right, 100);
  const ComponentLabels c = splitComponents(o.dims, l.v);
  ASSERT_EQ(c.sourceLabel, (std::vector<uint16_t>{0, 5, 5}));
  // Label 1 holds the first voxel in x-fastest order. Both balls span the same y and z, so that
  // voxel is the left ball's (smaller x in the first row that has any).
  EXPECT_EQ(c.voxelCount, (std::vector<int64_t>{o.dims.count() - left - right, left, right}));
  for (int64_t z = 0; z < o.dims.z; ++z)
    for (int64_t y = 0; y < o.dims.y; ++y)
      for (int64_t x = 0; x < o.dims.x; ++x) {
        const uint16_t expected = l(x, y, z) == 0 ? 0 : (x < o.dims.x / 2 ? 1 : 2);
        ASSERT_EQ(labelAt(c, x, y, z), expected) << x << " " << y << " " << z;
      }
}

TEST(Components, CornerContactJoinsUnder26ButNotUnderFaceConnectivity) {
  // Two 3x3x3 cubes of label 1 that share exactly one corner point: voxel (4,4,4) and (5,5,5) are
  // diagonal neighbours. 26-connectivity: one component of 54 voxels. Faces only: two of 27.
  LabelVolume l({10, 10, 10});
  l.box(2, 2, 2, 4, 4, 4, 1);
  l.box(5, 5, 5, 7, 7, 7, 1);
  const ComponentLabels full = splitComponents(l.dims, l.v);
  EXPECT_EQ(full.sourceLabel, (std::vector<uint16_t>{0, 1}));
  EXPECT_EQ(full.voxelCount, (std::vector<int64_t>{1000 - 54, 54}));
  ComponentOptions face;
  face.connectivity = Connectivity::Face6;
  const ComponentLabels six = splitComponents(l.dims, l.v, face);
  EXPECT_EQ(six.sourceLabel, (std::vector<uint16_t>{0, 1, 1}));
  EXPECT_EQ(six.voxelCount, (std::vector<int64_t>{1000 - 54, 27, 27}));
  EXPECT_EQ(labelAt(six, 4, 4, 4), 1);
  EXPECT_EQ(labelAt(six, 5, 5, 5), 2);
  // An edge contact (sharing two corners) is 26- and 18-connected, still not face-connected.
  LabelVolume e({10, 10, 10});
  e.box(2, 2, 2, 4, 4, 4, 1);
  e.box(5, 5, 2, 7, 7, 4, 1);
  EXPECT_EQ(splitComponents(e.dims, e.v).sourceLabel.size(), 2u);
  EXPECT_EQ(splitComponents(e.dims, e.v, face).sourceLabel.size(), 3u);
}

TEST(Components, SmallFragmentsGoToTheNeighbourThatTouchesThemMost) {
  // Blocks A (label 1) and B (label 2), 6x6x6 each, with a one-voxel gap at x = 7 between them. In
  // the gap: a 2-voxel fragment of label 3 at (7, 3..4, 3) and one voxel of label 2 at (7, 5, 3),
  // which is part of B (it shares a face with B). Contacts under 26-connectivity, by hand:
  // (7,3,3) has 9 neighbours in A (x = 6) and 9 in B (x = 8); (7,4,3) has 9 in A, 9 in B and the
  // voxel (7,5,3) of B: A 18, B 19. So the fragment goes to B.
  LabelVolume l({20, 10, 10});
  l.box(1, 1, 1, 6, 6, 6, 1);
  l.box(8, 1, 1, 13, 6, 6, 2);
  l(7, 3, 3) = 3;
  l(7, 4, 3) = 3;
  l(7, 5, 3) = 2;
  ComponentOptions o;
  o.minVoxels = 5;
  const ComponentLabels c = splitComponents(l.dims, l.v, o);
  ASSERT_EQ(c.sourceLabel, (std::vector<uint16_t>{0, 1, 2}));
  EXPECT_EQ(labelAt(c, 7, 3, 3), 2);
  EXPECT_EQ(labelAt(c, 7, 4, 3), 2);
  EXPECT_EQ(c.voxelCount[1], 216);
  EXPECT_EQ(c.voxelCount[2], 216 + 1 + 2);
  EXPECT_EQ(c.voxelCount[0], 2000 - 216 - 219);
}

TEST(Components, AFragmentWithNoLargeNeighbourGoesBackToZero) {
  LabelVolume l({12, 12, 12});
  l.box(1, 1, 1, 4, 4, 4, 1);  // 64 voxels: kept
  l(9, 9, 9) = 2;              // isolated single voxel
  l(9, 9, 10) = 1;             // a 2-voxel fragment of two labels touching only each other
  ComponentOptions o;
  o.minVoxels = 8;
  const ComponentLabels c = splitComponents(l.dims, l.v, o);
  EXPECT_EQ(c.sourceLabel, (std::vector<uint16_t>{0, 1}));
  EXPECT_EQ(labelAt(c, 9, 9, 9), 0);
  EXPECT_EQ(labelAt(c, 9, 9, 10), 0);
  EXPECT_EQ(c.voxelCount, (std::vector<int64_t>{1728 - 64, 64}));
}

TEST(Components, NewLabelsFollowTheFirstVoxelOrder) {
  // Three components whose first voxels (x fastest) come in the order C, A, B, although their input
  // labels are 7, 3, 9: new labels 1, 2, 3 go to C, A, B.
  LabelVolume l({16, 16, 16});
  l.box(2, 8, 8, 4, 10, 10, 3);  // A: first voxel at z = 8
  l.box(8, 8, 12, 9, 9, 13, 9);  // B: first voxel at z = 12
  l.box(10, 1, 1, 12, 2, 2, 7);  // C: first voxel at z = 1
  const ComponentLabels c = splitComponents(l.dims, l.v);
  EXPECT_EQ(c.sourceLabel, (std::vector<uint16_t>{0, 7, 3, 9}));
  EXPECT_EQ(c.voxelCount, (std::vector<int64_t>{4096 - 12 - 27 - 8, 12, 27, 8}));
  EXPECT_EQ(labelAt(c, 11, 2, 2), 1);
  EXPECT_EQ(labelAt(c, 3, 9, 9), 2);
  EXPECT_EQ(labelAt(c, 9, 9, 13), 3);
}

TEST(Components, SameResultForOneAndTwoThreads) {
  // Balls of three labels plus 2% scattered voxels of random labels, over enough z slices for
  // several parallel slabs: the same labels, sources and counts with one or two threads.
  LabelVolume l({64, 48, 40});
  uint64_t state = 12345;
  auto next = [&] {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return state >> 33;
  };
  for (int64_t z = 0; z < l.dims.z; ++z)
    for (int64_t y = 0; y < l.dims.y; ++y)
      for (int64_t x = 0; x < l.dims.x; ++x) {
        if (std::hypot(x - 20, y - 24, z - 20) < 12) l(x, y, z) = 1;
        if (std::hypot(x - 44, y - 24, z - 20) < 12) l(x, y, z) = 1;
        if (std::hypot(x - 32, y - 24, z - 10) < 6) l(x, y, z) = 2;
        if (next() % 50 == 0) l(x, y, z) = static_cast<uint16_t>(1 + next() % 3);
      }
  for (int64_t minVoxels : {1, 20}) {
    ComponentOptions o;
    o.minVoxels = minVoxels;
    const auto [one, two] = test::onOneThreadAndMany([&] { return splitComponents(l.dims, l.v, o); }, 2);
    EXPECT_EQ(one.labels, two.labels);
    EXPECT_EQ(one.sourceLabel, two.sourceLabel);
    EXPECT_EQ(one.voxelCount, two.voxelCount);
    EXPECT_GT(one.sourceLabel.size(), 3u);  // scattered voxels make components of their own
  }
}

// Plain flood fill in x-fastest seed order, then absorption by counting every neighbour pair: the
// definition written out voxel by voxel, as the reference for the run-based version.
ComponentLabels floodFillReference(const Dims& d, const std::vector<uint16_t>& in, const ComponentOptions& o) {
  const bool full = o.connectivity == Connectivity::Full26;
  std::vector<int> comp(in.size(), -1);
  std::vector<int64_t> size;
  std::vector<uint16_t> source;
  std::vector<int64_t> stack;
  auto neighbours = [&](int64_t v, auto&& f) {
    const int64_t x = v % d.x, y = v / d.x % d.y, z = v / (d.x * d.y);
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int n = std::abs(dx) + std::abs(dy) + std::abs(dz);
          if (n == 0 || (!full && n > 1) || !d.contains(x + dx, y + dy, z + dz)) continue;
          f(d.index(x + dx, y + dy, z + dz));
        }
  };
  for (int64_t v = 0; v < d.count(); ++v) {
    if (in[static_cast<std::size_t>(v)] == 0 || comp[static_cast<std::size_t>(v)] >= 0) continue;
    const int c = static_cast<int>(size.size());
    size.push_back(0);
    source.push_back(in[static_cast<std::size_t>(v)]);
    stack = {v};
    comp[static_cast<std::size_t>(v)] = c;
    while (!stack.empty()) {
      const int64_t u = stack.back();
      stack.pop_back();
      ++size[static_cast<std::size_t>(c)];
      neighbours(u, [&](int64_t w) {
        if (in[static_cast<std::size_t>(w)] == in[static_cast<std::size_t>(u)] && comp[static_cast<std::size_t>(w)] < 0) {
          comp[static_cast<std::size_t>(w)] = c;
          stack.push_back(w);
        }
      });
    }
  }
  const auto n = static_cast<int>(size.size());
  auto kept = [&](int c) { return size[static_cast<std::size_t>(c)] >= o.minVoxels; };
  std::vector<int> into(static_cast<std::size_t>(n));
  for (int c = 0; c < n; ++c) {
    into[static_cast<std::size_t>(c)] = c;
    if (kept(c)) continue;
    std::vector<int64_t> contacts(static_cast<std::size_t>(n), 0);
    for (int64_t v = 0; v < d.count(); ++v)
      if (comp[static_cast<std::size_t>(v)] == c)
        neighbours(v, [&](int64_t w) {
          const int cw = comp[static_cast<std::size_t>(w)];
          if (cw >= 0 && cw != c && kept(cw)) ++contacts[static_cast<std::size_t>(cw)];
        });
    const auto best = std::max_element(contacts.begin(), contacts.end());  // first maximum: lowest index
    into[static_cast<std::size_t>(c)] = *best > 0 ? static_cast<int>(best - contacts.begin()) : -1;
  }
  ComponentLabels r;
  r.dims = d;
  r.sourceLabel = {0};
  std::vector<uint16_t> label(static_cast<std::size_t>(n), 0);
  for (int c = 0; c < n; ++c)
    if (kept(c)) {
      label[static_cast<std::size_t>(c)] = static_cast<uint16_t>(r.sourceLabel.size());
      r.sourceLabel.push_back(source[static_cast<std::size_t>(c)]);
    }
  r.voxelCount.assign(r.sourceLabel.size(), 0);
  r.labels.assign(in.size(), 0);
  for (int64_t v = 0; v < d.count(); ++v) {
    const int c = comp[static_cast<std::size_t>(v)];
    const int t = c < 0 ? -1 : into[static_cast<std::size_t>(c)];
    const uint16_t l = t < 0 ? 0 : label[static_cast<std::size_t>(t)];
    r.labels[static_cast<std::size_t>(v)] = l;
    ++r.voxelCount[l];
  }
  return r;
}

TEST(Components, MatchesAPlainFloodFillOnRandomLabels) {
  // Random labels 0..3 at 45% density make many touching components of all shapes; both
  // connectivities, with and without absorption, must give exactly the flood fill's answer.
  const Dims d{23, 19, 17};
  std::vector<uint16_t> v(static_cast<std::size_t>(d.count()), 0);
  uint64_t state = 99;
  for (auto& x : v) {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    const uint64_t r = state >> 33;
    x = r % 100 < 45 ? static_cast<uint16_t>(1 + r / 100 % 3) : 0;
  }
  for (Connectivity conn : {Connectivity::Full26, Connectivity::Face6})
    for (int64_t minVoxels : {1, 3, 8}) {
      ComponentOptions o;
      o.connectivity = conn;
      o.minVoxels = minVoxels;
      const ComponentLabels got = splitComponents(d, v, o), want = floodFillReference(d, v, o);
      SCOPED_TRACE(std::to_string(conn == Connectivity::Full26 ? 26 : 6) + " connected, min " + std::to_string(minVoxels));
      EXPECT_GT(want.sourceLabel.size(), 10u);  // no trivial case: 14 to 1975 components here
      EXPECT_EQ(got.sourceLabel, want.sourceLabel);
      EXPECT_EQ(got.voxelCount, want.voxelCount);
      EXPECT_EQ(got.labels, want.labels);
    }
}

TEST(Components, RejectsBadInput) {
  std::vector<uint16_t> v(27, 1);
  EXPECT_THROW(splitComponents({3, 3, 2}, v), InputError);
  EXPECT_THROW(splitComponents({0, 3, 3}, std::vector<uint16_t>{}), InputError);
  ComponentOptions o;
  o.minVoxels = -1;
  EXPECT_THROW(splitComponents({3, 3, 3}, v, o), InputError);
  // A checkerboard of one label has no face contacts: 14 components of one voxel under faces only
  // (a 3x3x3 checkerboard with the corner set) but one under 26-connectivity.
  std::vector<uint16_t> checker(27, 0);
  for (int i = 0; i < 27; ++i) checker[static_cast<std::size_t>(i)] = ((i % 3) + (i / 3 % 3) + (i / 9)) % 2 == 0 ? 1 : 0;
  ComponentOptions face;
  face.connectivity = Connectivity::Face6;
  EXPECT_EQ(splitComponents({3, 3, 3}, checker, face).sourceLabel.size(), 15u);
  EXPECT_EQ(splitComponents({3, 3, 3}, checker).sourceLabel.size(), 2u);
}

TEST(Components, TooManyComponentsIsAnError) {
  // 70 000 isolated voxels cannot all get a 16-bit label; raising the minimum size fixes it.
  const Dims d{200, 200, 14};
  std::vector<uint16_t> v(static_cast<std::size_t>(d.count()), 0);
  int64_t placed = 0;
  for (int64_t z = 0; z < d.z; z += 2)
    for (int64_t y = 0; y < d.y; y += 2)
      for (int64_t x = 0; x < d.x; x += 2) {
        v[static_cast<std::size_t>(d.index(x, y, z))] = 1;
        ++placed;
      }
  ASSERT_GT(placed, 65535);
  EXPECT_THROW(splitComponents(d, v), Error);
  ComponentOptions o;
  o.minVoxels = 2;
  const ComponentLabels c = splitComponents(d, v, o);
  EXPECT_EQ(c.sourceLabel.size(), 1u);
  EXPECT_EQ(c.voxelCount[0], d.count());
}

// Two boxes of one label joined by a bar one voxel thick (a specimen touching its holder): one
// component; split at the neck, each box and the half of the bar nearer to it get a label of their
// own, the larger box keeping the component's. A bar three voxels thick survives the erosion and
// nothing is split; a component not named is left alone; the same for one thread and for two.
TEST(Components, SplitAtNecksPartsObjectsJoinedByAOneVoxelBar) {
  LabelVolume l({40, 20, 20});
  l.box(2, 4, 4, 14, 15, 15, 3);    // the larger box (13 x 12 x 12)
  l.box(25, 6, 6, 34, 13, 13, 3);   // the smaller (10 x 8 x 8)
  l.box(15, 10, 10, 24, 10, 10, 3); // the bar: one voxel thick, x 15..24
  l.box(2, 0, 0, 30, 0, 1, 7);      // another label's slab, not named
  ComponentLabels c = splitComponents(l.dims, l.v);
  ASSERT_EQ(c.sourceLabel, (std::vector<uint16_t>{0, 7, 3}));
  const ComponentLabels before = c;
  EXPECT_EQ(splitAtNecks(c, std::vector<uint16_t>{2}, 50), 1);
  ASSERT_EQ(c.sourceLabel, (std::vector<uint16_t>{0, 7, 3, 3}));
  EXPECT_EQ(labelAt(c, 8, 9, 9), 2);    // the larger box keeps the label
  EXPECT_EQ(labelAt(c, 30, 9, 9), 3);   // the smaller gets the new one
  EXPECT_EQ(labelAt(c, 15, 10, 10), 2);  // the bar splits by distance to each box' eroded core
  EXPECT_EQ(labelAt(c, 24, 10, 10), 3);
  EXPECT_EQ(labelAt(c, 10, 0, 1), 1);   // the other label untouched
  EXPECT_EQ(c.voxelCount[1], before.voxelCount[1]);
  EXPECT_EQ(c.voxelCount[2] + c.voxelCount[3], before.voxelCount[2]);
  EXPECT_EQ(c.voxelCount[3], 10 * 8 * 8 + 5);  // the smaller box and its half of the bar (x 20..24)
  // Not named: nothing happens.
  ComponentLabels unnamed = before;
  EXPECT_EQ(splitAtNecks(unnamed, std::vector<uint16_t>{1}, 50), 0);
  EXPECT_EQ(unnamed.labels, before.labels);
  // A thick bar: no neck.
  LabelVolume t = l;
  t.box(15, 9, 9, 24, 11, 11, 3);
  ComponentLabels thick = splitComponents(t.dims, t.v);
  const ComponentLabels thickBefore = thick;
  EXPECT_EQ(splitAtNecks(thick, std::vector<uint16_t>{2}, 50), 0);
  EXPECT_EQ(thick.labels, thickBefore.labels);
  // A piece below minVoxels is no piece: the smaller box' core (8 x 6 x 6 = 288) under 300.
  ComponentLabels small = before;
  EXPECT_EQ(splitAtNecks(small, std::vector<uint16_t>{2}, 300), 0);
  // One thread or two.
  setThreadCount(1);
  ComponentLabels one = before;
  splitAtNecks(one, std::vector<uint16_t>{2}, 50);
  setThreadCount(2);
  EXPECT_EQ(one.labels, c.labels);
  EXPECT_EQ(one.voxelCount, c.voxelCount);
  setThreadCount(0);
}

}  // namespace
}  // namespace lhvis
