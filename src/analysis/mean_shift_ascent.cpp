// The ascents of mean shift on a weighted 2D grid (thesis 4.3, Eq. 4.13) and their memo: the second
// of the three changes to the plain method that the top of mean_shift.cpp lists.
//
// 2. The thesis' path memo, made exact. The thesis stops an ascent when it reaches a bin whose
//    mode is known, which is only right if the rest of the ascent depends on nothing but that
//    bin. Here each ascent moves on a discrete state and its next state is a pure function of the
//    current one, so an ascent that reaches a known state provably ends where that state's ascent
//    ends, and the memo changes no result (test MemoChangesNoResult):
//    - Epanechnikov: the state is the position itself, both doubles bit for bit. This is the plain
//      continuous ascent, so its ends are the reference's. Ascents still meet exactly, because
//      every position after the first step is the centroid of the bins in a window, and nearby
//      ascents soon have the same bins in their windows: a fifth of the window sums remain. An
//      exact ascent matters here: the flat window's mean jumps when a bin enters or leaves it, and
//      in the LH-like histograms the basins of two modes interleave bin by bin (rounding each
//      position to its bin, tried first, put 1.2% of the voxels into another cluster). Each
//      ascent runs to its end in turn and leaves its path in the memo; the ascents run in chunks
//      of neighbouring bins (grid tiles), one memo per chunk, since neighbours share most of their
//      paths: the threads never wait for each other, and a memo stays small enough for the cache.
//    - Normal: the state is the position rounded to the lattice (1/kLatticeScale bin). The
//      Gaussian window's mean is smooth on the scale of h (tens of bins), so the rounding moves an
//      ascent by at most 1/(2 kLatticeScale) bin per axis and step, and only bins at a basin's
//      border can end in the neighbouring basin (0.02% of the voxels in the tests). A lattice
//      ascent ends on a fixed point or a cycle, represented by its lowest lattice point; from
//      there the plain continuous mean shift, with exact sums at the real position, runs until a
//      step is shorter than the tolerance, so every mode is a fixed point of Eq. 4.13. Its memo
//      runs in waves: all new states of a wave are evaluated in parallel (pure functions), then
//      linked sequentially in creation order, so the node numbering is deterministic too.
#include "analysis/mean_shift_ascent.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>

#include "core/parallel.hpp"

namespace lhvis::mean_shift_detail {
namespace {

// Open-addressing map from a 128-bit key to a node index, keys stored in the slots (one cache line
// per probe); grows at half load. Iteration order is never used, so the slot layout cannot affect
// any result.
class NodeMap {
 public:
  // The node for key (a, b), created as `count` (the caller appends it) when absent; `created`
  // says which happened.
  int32_t findOrAdd(uint64_t a, uint64_t b, int32_t count, bool& created) {
    if (2 * (static_cast<Index>(count) + 1) > slots_.size()) grow();
    const Index mask = slots_.size() - 1;
    for (Index i = hash(a, b) & mask;; i = (i + 1) & mask) {
      Slot& s = slots_[i];
      if (s.node < 0) {
        s = {a, b, count};
        created = true;
        return count;
      }
      if (s.a == a && s.b == b) {
        created = false;
        return s.node;
      }
    }
  }

 private:
  struct Slot {
    uint64_t a = 0, b = 0;
    int32_t node = -1;
  };
  static Index hash(uint64_t a, uint64_t b) {
    uint64_t z = a * 0x9E3779B97F4A7C15ull ^ (b + 0x632BE59BD9B4E019ull + (a << 6) + (a >> 2));
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return static_cast<Index>(z ^ (z >> 31));
  }
  void grow() {
    std::vector<Slot> old(std::max<Index>(1024, 2 * slots_.size()));
    old.swap(slots_);
    const Index mask = slots_.size() - 1;
    for (const Slot& s : old) {
      if (s.node < 0) continue;
      Index i = hash(s.a, s.b) & mask;
      while (slots_[i].node >= 0) i = (i + 1) & mask;
      slots_[i] = s;
    }
  }
  std::vector<Slot> slots_;
};

}  // namespace

AscentOutput flatAscent(const Prepared& p, const std::vector<int32_t>& dataBins, const MeanShiftOptions& o) {
  AscentOutput out;
  out.mode.resize(dataBins.size());
  std::vector<double> fx, fy;
  flatFirstSteps(p, dataBins, fx, fy);
  const double tol2 = sq(o.convergenceTolerance);  // a step is compared squared, as in the reference
  const int cap = o.maxIterations;
  auto firstStep = [&](Index k, double& x, double& y) {  // true when the ascent ends after step 1
    const int32_t b = dataBins[k];
    x = fx[k];
    y = fy[k];
    return sq(x - b % p.w) + sq(y - b / p.w) < tol2 || cap == 1;
  };
  if (!o.pathMemo) {
    std::vector<int64_t> sums(at(chunkCount(0, static_cast<int64_t>(dataBins.size()), 16)), 0);
    parallelForChunks(0, static_cast<int64_t>(dataBins.size()), 16, [&](int64_t chunk, int64_t kb, int64_t ke) {
      Scratch s;
      for (int64_t k = kb; k < ke; ++k) {
        double x = 0, y = 0;
        if (!firstStep(at(k), x, y)) {
          for (int c = 2; c <= cap; ++c) {
            double mx = 0, my = 0;
            ++sums[at(chunk)];
            if (!meanFlat(p, x, y, s, mx, my)) break;
            const double step2 = sq(mx - x) + sq(my - y);
            x = mx;
            y = my;
            if (step2 < tol2) break;
          }
        }
        out.mode[at(k)] = {x, y};
      }
    });
    out.windowSums = std::accumulate(sums.begin(), sums.end(), int64_t{0});
    return out;
  }

  // The memo (step 2 of the file comment): each ascent runs to its end, and every position it
  // passes records its end and how many window sums remain from there. A later ascent that reaches
  // a recorded position takes that end, if the plain loop would get there within its iteration
  // cap; the rest of an ascent is a function of its position, so nothing changes but the time.
  // The ascents run in chunks of neighbouring bins (tiles of the grid), one memo per chunk, as
  // neighbours share most of their paths: no waits between threads, and a memo small enough to
  // stay in cache. The chunks do not depend on the thread count, so neither do the counts of
  // window sums.
  constexpr int kTile = 16;
  const auto n = static_cast<int64_t>(dataBins.size());
  const int tilesX = (p.w + kTile - 1) / kTile, tiles = tilesX * ((p.h + kTile - 1) / kTile);
  auto tileOf = [&](Index k) { return dataBins[k] / p.w / kTile * tilesX + dataBins[k] % p.w / kTile; };
  std::vector<int32_t> order(dataBins.size()), tileStart(at(tiles) + 1, 0);  // a counting sort by tile
  for (Index k = 0; k < dataBins.size(); ++k) ++tileStart[at(tileOf(k)) + 1];
  std::partial_sum(tileStart.begin(), tileStart.end(), tileStart.begin());
  for (Index k = 0; k < dataBins.size(); ++k) order[at(tileStart[at(tileOf(k))]++)] = static_cast<int32_t>(k);
  // At least 16 chunks where there are bins enough (load balance), each small enough for its memo
  // to stay in the L2 cache (8 k positions at most) and large enough to share paths.
  const int64_t grain = std::clamp<int64_t>(n / 16, 256, 1024);
  std::vector<int64_t> sums(at(chunkCount(0, n, grain)), 0);
  parallelForChunks(0, n, grain, [&](int64_t chunk, int64_t kb, int64_t ke) {
    struct Node {
      double ex, ey;  // where the ascent through this position ends
      int32_t left;   // window sums from here to the end, counting this position's; 0: unknown
    };
    Scratch s;
    // The chunk's first steps in its order, gathered up front: independent loads.
    const auto count = at(ke - kb);
    std::vector<BinPoint> first(count);
    for (Index q = 0; q < count; ++q) first[q] = {fx[at(order[at(kb) + q])], fy[at(order[at(kb) + q])]};
    std::vector<Node> nodes;
    PositionMemo memo(8 * count);
    nodes.reserve(8 * count);
    int64_t evaluated = 0;
    for (Index q = 0; q < count; ++q) {
      const auto k = at(order[at(kb) + q]);
      const int32_t b = dataBins[k];
      double x = first[q].x, y = first[q].y;
      if (sq(x - b % p.w) + sq(y - b / p.w) < tol2 || cap == 1) {  // the ascent ends after step 1
        out.mode[k] = {x, y};
        continue;
      }
      // The nodes this ascent adds are the last ones, from `path` on.
      const Index path = nodes.size();
      BinPoint end;
      int32_t left = 0;  // of the recorded position where the ascent joined an earlier one
      bool known = true;
      for (int c = 2;; ++c) {  // c: the step about to be taken, from (x, y)
        bool created = false;
        const int32_t node = memo.findOrAdd(x, y, created);
        if (!created) {
          const Node& seen = nodes[at(node)];
          if (seen.left > 0 && seen.left <= cap - c + 1) {
            end = {seen.ex, seen.ey};
            left = seen.left;
          } else {
            // On this ascent's own path (a cycle), or cut off by the cap: the plain loop from here.
            for (; c <= cap; ++c) {
              double mx = 0, my = 0;
              ++evaluated;
              if (!meanFlat(p, x, y, s, mx, my)) break;
              const double step2 = sq(mx - x) + sq(my - y);
              x = mx;
              y = my;
              if (step2 < tol2) break;
            }
            end = {x, y};
            known = false;
          }
          break;
        }
        nodes.push_back({0, 0, 0});
        double mx = 0, my = 0;
        ++evaluated;
        if (!meanFlat(p, x, y, s, mx, my)) {
          end = {x, y};
          break;
        }
        const double step2 = sq(mx - x) + sq(my - y);
        x = mx;
        y = my;
        if (step2 < tol2) {
          end = {x, y};
          break;
        }
        if (c == cap) {  // cut off: the path's own ends are unknown
          end = {x, y};
          known = false;
          break;
        }
      }
      if (known)
        for (Index i = nodes.size(); i-- > path;) nodes[i] = {end.x, end.y, ++left};
      out.mode[k] = end;
    }
    sums[at(chunk)] = evaluated;
  });
  out.windowSums = std::accumulate(sums.begin(), sums.end(), int64_t{0});
  return out;
}

AscentOutput normalAscent(const Prepared& p, const std::vector<int32_t>& dataBins, const MeanShiftOptions& o) {
  AscentOutput out;
  out.mode.resize(dataBins.size());
  const int s = kLatticeScale;
  auto stateOf = [&](int X, int Y) { return static_cast<int64_t>(Y) * p.lx + X; };
  // The lattice point after (X, Y), or (X, Y) itself when its window holds no weight.
  auto step = [&](int X, int Y, int& nx, int& ny) {
    double mx = 0, my = 0;
    if (!meanNormalLattice(p, X, Y, mx, my)) {
      nx = X;
      ny = Y;
      return;
    }
    nx = std::clamp(static_cast<int>(std::floor(mx * s + 0.5)), 0, p.lx - 1);
    ny = std::clamp(static_cast<int>(std::floor(my * s + 0.5)), 0, p.ly - 1);
  };
  auto refine = [&](int64_t state, Scratch& sc, int64_t& steps) -> BinPoint {
    double x = static_cast<double>(state % p.lx) / s, y = static_cast<double>(state / p.lx) / s;
    for (int c = 1; c <= o.maxIterations; ++c) {
      double mx = 0, my = 0;
      ++steps;
      if (!meanNormalExact(p, x, y, sc, mx, my)) break;
      const double d2 = sq(mx - x) + sq(my - y);
      x = mx;
      y = my;
      if (d2 < sq(o.convergenceTolerance)) break;
    }
    return {x, y};
  };

  if (!o.pathMemo) {
    // Every bin on its own: its lattice walk until a state repeats, then its own continuous finish.
    const int64_t chunks = chunkCount(0, static_cast<int64_t>(dataBins.size()), 8);
    std::vector<int64_t> sums(at(chunks), 0), steps(at(chunks), 0);
    parallelForChunks(0, static_cast<int64_t>(dataBins.size()), 8, [&](int64_t chunk, int64_t kb, int64_t ke) {
      Scratch sc;
      std::vector<int64_t> walk;
      for (int64_t k = kb; k < ke; ++k) {
        const int32_t b = dataBins[at(k)];
        int X = (b % p.w) * s, Y = (b / p.w) * s;
        walk.clear();
        Index seen = 0;
        for (;;) {
          const int64_t st = stateOf(X, Y);
          const auto it = std::find(walk.begin(), walk.end(), st);
          if (it != walk.end()) {
            seen = static_cast<Index>(it - walk.begin());
            break;
          }
          walk.push_back(st);
          ++sums[at(chunk)];
          step(X, Y, X, Y);
        }
        const int64_t terminal = *std::min_element(walk.begin() + static_cast<std::ptrdiff_t>(seen), walk.end());
        out.mode[at(k)] = refine(terminal, sc, steps[at(chunk)]);
      }
    });
    out.windowSums = std::accumulate(sums.begin(), sums.end(), int64_t{0});
    out.refineSteps = std::accumulate(steps.begin(), steps.end(), int64_t{0});
    out.windowSums += out.refineSteps;
    return out;
  }

  struct Node {
    int X, Y;
    int nx = 0, ny = 0;
    int32_t next = -1;
    int32_t terminal = -1;  // node index of the lowest lattice point of the cycle it ends in
  };
  std::vector<Node> nodes;
  NodeMap map;
  auto nodeAt = [&](int X, int Y) {
    bool created = false;
    const int32_t n =
        map.findOrAdd(static_cast<uint64_t>(stateOf(X, Y)), 0, static_cast<int32_t>(nodes.size()), created);
    if (created) nodes.push_back({X, Y});
    return n;
  };
  std::vector<int32_t> start(dataBins.size());
  for (Index k = 0; k < dataBins.size(); ++k) start[k] = nodeAt((dataBins[k] % p.w) * s, (dataBins[k] / p.w) * s);
  // The lattice is finite, so the waves end when no new point is reached.
  for (Index begin = 0; begin < nodes.size();) {
    const Index end = nodes.size();
    parallelFor(static_cast<int64_t>(begin), static_cast<int64_t>(end), 64, [&](int64_t nb, int64_t ne) {
      for (int64_t n = nb; n < ne; ++n) step(nodes[at(n)].X, nodes[at(n)].Y, nodes[at(n)].nx, nodes[at(n)].ny);
    });
    out.windowSums += static_cast<int64_t>(end - begin);
    for (Index n = begin; n < end; ++n) {
      const int32_t next = nodeAt(nodes[n].nx, nodes[n].ny);
      nodes[n].next = next;
    }
    begin = end;
  }
  // Terminals by following the links; a walk stops at the first node whose terminal is known.
  std::vector<int32_t> stamp(nodes.size(), -1), path;
  for (Index n0 = 0; n0 < nodes.size(); ++n0) {
    if (nodes[n0].terminal >= 0) continue;
    path.clear();
    auto n = static_cast<int32_t>(n0);
    while (nodes[at(n)].terminal < 0 && stamp[at(n)] != static_cast<int32_t>(n0)) {
      stamp[at(n)] = static_cast<int32_t>(n0);
      path.push_back(n);
      n = nodes[at(n)].next;
    }
    int32_t t = nodes[at(n)].terminal;
    if (t < 0) {  // n lies on a cycle of this walk: its lowest lattice point represents it
      t = n;
      for (int32_t d = nodes[at(n)].next; d != n; d = nodes[at(d)].next)
        if (stateOf(nodes[at(d)].X, nodes[at(d)].Y) < stateOf(nodes[at(t)].X, nodes[at(t)].Y)) t = d;
    }
    for (int32_t q : path) nodes[at(q)].terminal = t;
  }
  std::vector<int32_t> terminals;
  for (Index k = 0; k < dataBins.size(); ++k) terminals.push_back(nodes[at(start[k])].terminal);
  std::sort(terminals.begin(), terminals.end());
  terminals.erase(std::unique(terminals.begin(), terminals.end()), terminals.end());
  std::vector<BinPoint> refined(terminals.size());
  std::vector<int64_t> steps(terminals.size(), 0);
  parallelFor(0, static_cast<int64_t>(terminals.size()), 1, [&](int64_t tb, int64_t te) {
    Scratch sc;
    for (int64_t t = tb; t < te; ++t) {
      const Node& node = nodes[at(terminals[at(t)])];
      refined[at(t)] = refine(stateOf(node.X, node.Y), sc, steps[at(t)]);
    }
  });
  out.refineSteps = std::accumulate(steps.begin(), steps.end(), int64_t{0});
  out.windowSums += out.refineSteps;
  for (Index k = 0; k < dataBins.size(); ++k) {
    const auto t =
        std::lower_bound(terminals.begin(), terminals.end(), nodes[at(start[k])].terminal) - terminals.begin();
    out.mode[k] = refined[at(t)];
  }
  return out;
}

}  // namespace lhvis::mean_shift_detail
