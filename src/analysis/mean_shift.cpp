// Mean shift on a weighted 2D grid (thesis 4.3).
//
// The plain method (thesis 4.3; tests/reference_mean_shift.hpp) runs Eq. 4.13 from every non-empty
// bin and sums over all bins at every step: O(bins^2 x steps). This one finds the same modes and
// clusters (tests FastMatchesReference*, LH-like histograms, 128^2 and 256^2, bandwidths 0.1 to
// 0.3: every mode within 0.05 bin of the reference's, or 0.33 where a group of fixed points
// closer than the merge distance is represented by another member; 100% of the voxels in the
// same cluster for the flat kernel, at least 99.98% for the normal one) with three changes.
//
// 1. Window sums in O(h) instead of O(bins). The bins sit on an integer lattice.
//    - Epanechnikov (g = 1 inside the window, Eq. 4.15, 4.16): the disc of radius h is a stack of
//      row intervals; with per-row prefix sums of w and w x, a row costs two differences. The
//      first step of every bin comes from one sweep over all bin centres, since the disc has the
//      same rows at every centre. With voxel counts as weights every prefix sum and difference is
//      an integer below 2^53: the sums are kept as int64, they are those of a loop over all bins,
//      exactly, and no order of the additions can change them. That allows two more savings:
//      the disc is summed as a square inside it (a summed-area table, O(1)) plus the four caps
//      around it (rows above and below, columns left and right: 0.6 the lines of the rows), and
//      a row's half-width, guessed from above by less than a bin, comes from a table over the
//      position's fraction instead of a sqrt. Either way each interval end is settled by the
//      reference's own window test, dx^2 + dy^2 <= h^2, so every window holds exactly the bins
//      the plain loop would. (Weights that are not integers take rows only, in a fixed order.)
//    - Normal (Eq. 4.17, 4.18): exp(-|d|^2 / 2h^2) = exp(-dx^2 / 2h^2) exp(-dy^2 / 2h^2). The sums
//      along x are tabulated once for every x on a lattice of kLatticeScale points per bin; a step
//      from a lattice point is then one dot product over the rows, O(height). No tail is cut off.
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
// 3. Clusters: distinct modes closer than the merge distance are one cluster (single linkage);
//    thin and light clusters then merge (thesis 4.3, figure 4.5), sequentially, in sorted order.
//
// Determinism: the result is the same for any thread count and with or without the memo, bit for
// bit, and so are the counts in MeanShiftStats (the chunks do not depend on the thread count). It
// can differ in the last bits between compilers or flags (whether a*b + c is fused), which only
// decides the fate of bins lying on a window's circle to within rounding.
#include "analysis/mean_shift.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <numeric>
#include <string>
#include <type_traits>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/memory.hpp"
#include "core/parallel.hpp"

namespace lhvis {
namespace {

// Larger grids are no downsampled LH histogram (thesis 4.3 advises below 256^2), and the normal
// kernel's lattice tables grow as 2 kLatticeScale width height doubles (64 MiB at 1024^2).
constexpr int kMaxSide = 1024;
// Lattice points per bin for the normal kernel's ascent. 4 keeps the rounding (1/8 bin per axis
// and step) far below the half-bin mode tolerance; the tables grow linearly with it.
constexpr int kLatticeScale = 4;

using Index = std::size_t;
constexpr Index at(int64_t v) { return static_cast<Index>(v); }
double sq(double v) { return v * v; }

// floor(v) for |v| < 2^51 in plain arithmetic: std::floor does not vectorize under the default
// -ftrapping-math, and these loops are the hot ones. Adding 1.5 * 2^52 rounds to an integer.
inline double floorSmall(double v) {
  constexpr double kMagic = 6755399441055744.0;
  const double r = (v + kMagic) - kMagic;
  return r - static_cast<double>(r > v);
}

// Two and four doubles as one value (a GCC / Clang vector extension, lowered to plain code where
// the target has no SIMD): partial sums stay in one register in a fixed lane order, which the
// compiler may not arrange for a scalar sum by itself (that would reorder additions).
using Double2 = double __attribute__((vector_size(16)));
using Double4 = double __attribute__((vector_size(32)));

Double2 load2(const double* p) {
  Double2 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

Double4 load4(const double* p) {
  Double4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

double laneSum(Double4 v) { return (v[0] + v[1]) + (v[2] + v[3]); }

// What the window sums need, derived once from the grid. Positions are in index coordinates here:
// bin (i, j)'s centre is (i, j); the public API adds 0.5.
struct Prepared {
  int w = 0, h = 0;
  MeanShiftKernel kernel = MeanShiftKernel::Epanechnikov;
  double hb = 0, h2 = 0;
  const double* weights = nullptr;
  std::vector<int> rowLo, rowHi;  // first and last non-empty x of each row (lo > hi: empty row)

  // Epanechnikov: per row, interleaved prefix sums (sum of w, sum of w x over i < k) at
  // [2 (row * stride + pad + k)], padded by `pad` clamped entries on both sides (0 before the row,
  // the row totals after it) so that a clamped interval needs no bounds checks. When every weight
  // is an integer and weight x side stays below 2^53 (exactSums), every prefix sum, difference and
  // window sum is an exact integer: they are kept as int64 (prefixInt), and any order of the
  // additions gives the same sums; otherwise as doubles (prefix), summed in one fixed order.
  // prefixInt and the caps' tables below share one block of memory (arena), allocated without
  // zeroing and on huge pages where it is large: the tables are rebuilt on every call, and their
  // page faults would cost as much as filling them.
  int radiusRows = 0;          // largest dy with dy^2 <= h^2
  std::vector<int> halfWidth;  // per |dy| <= radiusRows: largest dx with dx^2 + dy^2 <= h^2
  int pad = 0, stride = 0;
  bool exactSums = false;
  UninitVector<int64_t> arena;
  int64_t* prefixInt = nullptr;
  std::vector<double> prefix;
  // Upper bounds of the row half-widths (meanFlat): the rows of a window at py lie at
  // dy = t - hb + e, t = 0, 1, ..., with e = ceil(py - hb) - py + hb in [0, 1). chord[c * chordRows
  // + t] bounds sqrt(h^2 - dy^2) from above, plus the margin, over the e of cell c (chordCells cells
  // of [0, 1)). No table (chordCells = 0) for a large h: a sqrt per row instead.
  int chordCells = 0, chordRows = 0;
  std::vector<double> chord;
  // With exact sums and the table, for h from kMinCapRadius on (meanFlat): a square of half-side
  // capHalf (its corners inside the disc by 1e-9 h) is summed from a summed-area table of (w, w x,
  // w y) (sat[3 (y (width + 1) + x)], the bins below x and y), the rest of the disc by rows and by
  // columns: per column, prefix sums of (w, w y) over the rows (colPrefixInt[2 (i (height + 1) +
  // j)]).
  bool caps = false;
  double capHalf = 0;
  int64_t* colPrefixInt = nullptr;
  int64_t* sat = nullptr;
  // The pointers point into arena: moving keeps them, a copy would not.
  Prepared() = default;
  Prepared(Prepared&&) = default;
  Prepared(const Prepared&) = delete;
  Prepared& operator=(const Prepared&) = delete;

  // Normal, exact sums at any position: weights transposed (column i holds its rows), w and w x,
  // with each column's range of non-empty rows; exp(-1/h^2) for the Gaussian recurrence.
  std::vector<double> wT, wxT;
  std::vector<int> colLo, colHi;
  double decay = 0;
  // Normal, lattice: lx x ly points; column X of a0 / a1 (h entries) holds sum_i w G(i - X/s) and
  // sum_i w i G(i - X/s) for each row j; rowGauss[r] holds G(k - (h - 1) - r/s) for k < 2h - 1.
  int lx = 0, ly = 0;
  std::vector<double> a0, a1;
  std::vector<std::vector<double>> rowGauss;
};

// Largest integer r >= 0 with r^2 + c <= h2, by the same comparison the window test uses, so that
// the integer intervals are exactly the bins the window contains.
int largestWithin(double c, double h2) {
  auto r = static_cast<int>(std::floor(std::sqrt(std::max(0.0, h2 - c))));
  while (sq(r + 1) + c <= h2) ++r;
  while (r > 0 && sq(r) + c > h2) --r;
  return r;
}

// From this window radius (bins) on, meanFlat sums a square and four caps instead of rows.
constexpr double kMinCapRadius = 8;

// Margin added to a row's half-width guess: larger than the guess' error and than the distance
// within which rounding can make the window test disagree with exact arithmetic, far below a bin.
double chordMargin(double hb) { return 1e-6 * (1.0 + hb); }

// The chord table (see Prepared) for h up to 88 bins: 4h cells keep a cell's bounds within 0.71
// bin of every half-width it stands for (the spread is largest at the top of the disc, where it
// is sqrt(2h / cells)), so a guess from it is exact or one bin too wide, as a sqrt is.
void prepareChords(Prepared& p) {
  constexpr Index kMaxEntries = Index{1} << 16;  // 512 KiB: hb <= 88
  const int cells = std::max(1, static_cast<int>(std::ceil(4 * p.hb)));
  const int rows = static_cast<int>(std::floor(2 * p.hb)) + 2;
  const int rowsPadded = rows + 8;  // a pass of eight rows may start at any row below `rows`
  if (at(cells) * at(rowsPadded) > kMaxEntries) return;
  p.chordCells = cells;
  p.chordRows = rowsPadded;
  p.chord.resize(at(cells) * at(rowsPadded));
  // The cells overlap by far more than the rounding of e and dy (1e-13 bin), so that the dy of
  // every row lies within its cell's range.
  const double slack = 1e-9 * (1.0 + p.hb), margin = chordMargin(p.hb);
  for (int c = 0; c < cells; ++c) {
    const double e0 = static_cast<double>(c) / cells - slack, e1 = static_cast<double>(c + 1) / cells + slack;
    double* row = &p.chord[at(c) * at(rowsPadded)];
    for (int t = 0; t < rowsPadded; ++t) {
      const double d0 = t - p.hb + e0, d1 = t - p.hb + e1;
      const double nearest = d0 <= 0 && d1 >= 0 ? 0.0 : std::min(std::abs(d0), std::abs(d1));
      const double rem = p.h2 - nearest * nearest;
      row[t] = std::sqrt(rem > 0 ? rem : 0.0) + margin;
    }
  }
}

void prepareFlat(Prepared& p) {
  const int w = p.w, h = p.h;
  p.radiusRows = largestWithin(0.0, p.h2);
  p.halfWidth.resize(at(p.radiusRows) + 1);
  for (int dy = 0; dy <= p.radiusRows; ++dy) p.halfWidth[at(dy)] = largestWithin(sq(dy), p.h2);
  p.pad = std::min(p.halfWidth[0], w) + 1;
  p.stride = w + 2 * p.pad + 1;
  prepareChords(p);
  p.caps = p.exactSums && p.chordCells > 0 && p.hb >= kMinCapRadius;
  const Index rowSize = 2 * at(p.stride), rowsOut = at(h) + 1, satWidth = at(w) + 1;
  if (!p.exactSums) {
    p.prefix.resize(rowSize * at(h));
    parallelFor(0, h, 8, [&](int64_t jb, int64_t je) {
      for (int64_t j = jb; j < je; ++j) {
        double* q = &p.prefix[at(j) * rowSize];
        const double* row = p.weights + at(j) * at(w);
        std::fill_n(q, 2 * p.pad, 0.0);
        q += 2 * p.pad;
        double a0 = 0, a1 = 0;
        for (int i = 0; i < w; ++i) {
          q[2 * i] = a0;
          q[2 * i + 1] = a1;
          a0 += row[i];
          a1 += row[i] * i;
        }
        for (int k = w; k <= w + p.pad; ++k) {
          q[2 * k] = a0;
          q[2 * k + 1] = a1;
        }
      }
    });
    return;
  }
  // One block for all int64 tables, 2 MiB-aligned so that it lies on huge pages where it is large.
  // flatFirstStepsExact reads up to 32 entries past the row table.
  const Index rowEntries = rowSize * at(h) + 32, colEntries = p.caps ? 2 * at(w) * rowsOut : 0;
  const Index satEntries = p.caps ? 3 * satWidth * rowsOut : 0, entries = rowEntries + colEntries + satEntries;
  constexpr Index kHuge = Index{2} << 20, kHugeEntries = kHuge / sizeof(int64_t);
  const bool huge = entries >= kHugeEntries / 2;
  const Index rounded = huge ? (entries + kHugeEntries - 1) / kHugeEntries * kHugeEntries : entries;
  p.arena.reserve(rounded + (huge ? kHugeEntries : 0));
  auto start = reinterpret_cast<std::uintptr_t>(p.arena.data());
  if (huge) {
    start = (start + kHuge - 1) & ~(kHuge - 1);
    adviseHugePages(reinterpret_cast<void*>(start), rounded * sizeof(int64_t));
  }
  p.arena.resize(p.arena.capacity());  // no fill: every entry used is written below
  p.prefixInt = reinterpret_cast<int64_t*>(start);
  p.colPrefixInt = p.prefixInt + rowEntries;
  p.sat = p.colPrefixInt + colEntries;
  std::fill_n(p.prefixInt + rowSize * at(h), 32, 0);
  parallelFor(0, h, 8, [&](int64_t jb, int64_t je) {
    for (int64_t j = jb; j < je; ++j) {
      int64_t* q = p.prefixInt + at(j) * rowSize;
      const double* row = p.weights + at(j) * at(w);
      std::fill_n(q, 2 * p.pad, 0);
      q += 2 * p.pad;
      int64_t a0 = 0, a1 = 0;
      for (int i = 0; i < w; ++i) {
        q[2 * i] = a0;
        q[2 * i + 1] = a1;
        const auto v = static_cast<int64_t>(row[i]);
        a0 += v;
        a1 += v * i;
      }
      for (int k = w; k <= w + p.pad; ++k) {
        q[2 * k] = a0;
        q[2 * k + 1] = a1;
      }
    }
  });
  if (!p.caps) return;
  p.capHalf = p.hb * (1 - 1e-9) / std::sqrt(2.0);
  constexpr int kColumns = 8;  // per work item: one cache line of each row
  parallelFor(0, (w + kColumns - 1) / kColumns, 1, [&](int64_t cb, int64_t ce) {
    for (int64_t c = cb; c < ce; ++c) {
      const int i0 = static_cast<int>(c) * kColumns, i1 = std::min(w, i0 + kColumns);
      int64_t s0[kColumns] = {}, s1[kColumns] = {};
      for (int i = i0; i < i1; ++i) p.colPrefixInt[2 * at(i) * rowsOut] = p.colPrefixInt[2 * at(i) * rowsOut + 1] = 0;
      for (int j = 0; j < h; ++j)
        for (int i = i0; i < i1; ++i) {
          const auto v = static_cast<int64_t>(p.weights[at(j) * at(w) + at(i)]);
          s0[i - i0] += v;
          s1[i - i0] += v * j;
          p.colPrefixInt[2 * (at(i) * rowsOut + at(j) + 1)] = s0[i - i0];
          p.colPrefixInt[2 * (at(i) * rowsOut + at(j) + 1) + 1] = s1[i - i0];
        }
    }
  });
  // The summed-area table, column blocks in parallel: each entry is the one above plus the row's
  // prefix sums.
  constexpr int kSatBlock = 64;
  parallelFor(0, (w + kSatBlock) / kSatBlock, 1, [&](int64_t cb, int64_t ce) {
    const Index x0 = at(cb) * kSatBlock, x1 = std::min(satWidth, at(ce) * kSatBlock);
    std::fill(p.sat + 3 * x0, p.sat + 3 * x1, 0);
    for (int j = 0; j < h; ++j) {
      const int64_t* row = p.prefixInt + at(j) * rowSize + 2 * at(p.pad);
      const int64_t* above = p.sat + 3 * at(j) * satWidth;
      int64_t* out = p.sat + 3 * (at(j) + 1) * satWidth;
      for (Index x = x0; x < x1; ++x) {
        out[3 * x] = above[3 * x] + row[2 * x];
        out[3 * x + 1] = above[3 * x + 1] + row[2 * x + 1];
        out[3 * x + 2] = above[3 * x + 2] + row[2 * x] * j;
      }
    }
  });
}

void prepareNormal(Prepared& p) {
  const int w = p.w, h = p.h, s = kLatticeScale;
  p.wT.assign(at(w) * at(h), 0.0);
  p.wxT.assign(at(w) * at(h), 0.0);
  p.colLo.assign(at(w), h);
  p.colHi.assign(at(w), -1);
  for (int j = 0; j < h; ++j)
    for (int i = p.rowLo[at(j)]; i <= p.rowHi[at(j)]; ++i) {
      const double v = p.weights[at(j) * at(w) + at(i)];
      if (v <= 0) continue;
      p.wT[at(i) * at(h) + at(j)] = v;
      p.wxT[at(i) * at(h) + at(j)] = v * i;
      p.colLo[at(i)] = std::min(p.colLo[at(i)], j);
      p.colHi[at(i)] = j;
    }
  p.decay = std::exp(-1.0 / p.h2);

  p.lx = (w - 1) * s + 1;
  p.ly = (h - 1) * s + 1;
  const double inv = -1.0 / (2.0 * p.h2 * s * s);
  // Lattice points are done 32 at a time with the sums in registers; rows and the kernel table
  // are padded to whole blocks (the padding's values are never used).
  constexpr int kBlock = 32;
  const int lxPad = (p.lx + kBlock - 1) / kBlock * kBlock;
  // gFull[k] = G((k - (lx - 1)) / s): a window onto it gives G(X - i s) for every lattice X at once.
  std::vector<double> gFull(2 * at(p.lx) - 1 + kBlock, 0.0);
  for (int k = 0; k < 2 * p.lx - 1; ++k) gFull[at(k)] = std::exp(sq(k - (p.lx - 1)) * inv);
  p.a0.assign(at(p.lx) * at(h), 0.0);
  p.a1.assign(at(p.lx) * at(h), 0.0);
  constexpr int kRowBlock = 8;  // rows per work item: their values are stored side by side per X
  parallelFor(0, (h + kRowBlock - 1) / kRowBlock, 1, [&](int64_t bb, int64_t be) {
    std::vector<double> t0(at(lxPad) * kRowBlock), t1(t0.size()), nzW, nzWx;
    std::vector<int> nzAt;
    for (int64_t blk = bb; blk < be; ++blk) {
      const int j0 = static_cast<int>(blk) * kRowBlock, j1 = std::min(h, j0 + kRowBlock);
      for (int j = j0; j < j1; ++j) {
        nzW.clear();
        nzWx.clear();
        nzAt.clear();
        for (int i = p.rowLo[at(j)]; i <= p.rowHi[at(j)]; ++i) {
          const double v = p.weights[at(j) * at(w) + at(i)];
          if (v <= 0) continue;
          nzW.push_back(v);
          nzWx.push_back(v * i);
          nzAt.push_back(p.lx - 1 - i * s);
        }
        double* r0 = &t0[at(j - j0) * at(lxPad)];
        double* r1 = &t1[at(j - j0) * at(lxPad)];
        // Each lattice point sums over the row's bins in bin order, as a plain loop would.
        for (int xb = 0; xb < lxPad; xb += kBlock) {
          Double4 c0[kBlock / 4] = {}, c1[kBlock / 4] = {};
          for (Index q = 0; q < nzW.size(); ++q) {
            const double* g = &gFull[at(nzAt[q] + xb)];
            const double v = nzW[q], vx = nzWx[q];
            for (int u = 0; u < kBlock / 4; ++u) {
              const Double4 gv = load4(g + 4 * u);
              c0[u] += v * gv;
              c1[u] += vx * gv;
            }
          }
          std::memcpy(r0 + xb, c0, sizeof c0);
          std::memcpy(r1 + xb, c1, sizeof c1);
        }
      }
      for (int x = 0; x < p.lx; ++x)
        for (int j = j0; j < j1; ++j) {
          p.a0[at(x) * at(h) + at(j)] = t0[at(j - j0) * at(lxPad) + at(x)];
          p.a1[at(x) * at(h) + at(j)] = t1[at(j - j0) * at(lxPad) + at(x)];
        }
    }
  });
  p.rowGauss.assign(s, std::vector<double>(2 * at(h) - 1));
  for (int r = 0; r < s; ++r)
    for (int k = 0; k < 2 * h - 1; ++k) p.rowGauss[at(r)][at(k)] = std::exp(sq((k - (h - 1)) * s - r) * inv);
}

Prepared prepare(const WeightedGrid2D& grid, MeanShiftKernel kernel, double hb) {
  Prepared p;
  p.w = grid.width;
  p.h = grid.height;
  p.kernel = kernel;
  p.hb = hb;
  p.h2 = hb * hb;
  p.weights = grid.weights.data();
  p.rowLo.assign(at(p.h), p.w);
  p.rowHi.assign(at(p.h), -1);
  for (int j = 0; j < p.h; ++j)
    for (int i = 0; i < p.w; ++i)
      if (p.weights[at(j) * at(p.w) + at(i)] > 0) {
        p.rowLo[at(j)] = std::min(p.rowLo[at(j)], i);
        p.rowHi[at(j)] = i;
      }
  double total = 0;
  bool integral = true;
  for (Index b = 0; b < grid.weights.size(); ++b) {
    total += grid.weights[b];
    integral = integral && grid.weights[b] == std::floor(grid.weights[b]);
  }
  p.exactSums = integral && total * std::max(p.w, p.h) < 0x1p53;
  if (kernel == MeanShiftKernel::Epanechnikov) prepareFlat(p);
  else prepareNormal(p);
  return p;
}

// Per-thread buffers of the window sums. A window has at most kMaxSide rows and as many columns,
// and each of its parts is padded to whole passes of eight lines.
constexpr Index kScratchLines = 2 * kMaxSide + 64;
struct Scratch {
  std::vector<int64_t> lo, hi;
  std::vector<double> gx, a0, a1;
};

// Eight lines of a flat window at a time: AVX-512 registers where the target has them, pairs of
// narrower ones (or plain code) elsewhere.
using Double8 = double __attribute__((vector_size(64)));
using Long8 = int64_t __attribute__((vector_size(64)));
using Long2 = int64_t __attribute__((vector_size(16)));

Long2 load2(const int64_t* p) {
  Long2 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

// One part of a flat window: lines (rows, or columns with x and y swapped) first .. first + count
// - 1, `along` the position's coordinate along them and `across` across them (a line lies at an
// integer `across` coordinate), `top` = ceil(across - hb) the first line the window reaches. The
// bins i of a line j that the window holds are those with (i - along)^2 + (j - across)^2 <= h^2,
// the reference's window test (Eq. 4.16), kept within [lowEnd, highEnd]; they come out as offsets
// of both ends into interleaved prefix sums (lineStep apart, the first line's at 0; lo inclusive,
// hi exclusive). A guess of each half-width from above, by less than a bin (the chord table, or a
// sqrt plus the margin), gives ends that are exact or one bin too wide, and the window test itself
// settles each end. floor(along + r) comes from truncation, which for a negative along + r is one
// too wide, settled by the test like any other guess; ceil(along - r) as K - trunc(K - along + r),
// whose rounding (1e-9 bin) the margin covers. Eight lines per pass, branch-free; the last pass'
// extra lines get empty intervals at offset 0, so that the sums can run over whole passes (a loop
// whose trip count varies from call to call costs a mispredicted exit each time). With the table
// (hb <= 88), expects `along` and `across` within hb + 1 of the grid (meanFlat checks it); without
// it, any finite position (the guesses are clamped first, which keeps every end).
template <bool kTable>
[[gnu::always_inline]] inline void lineIntervals(const Prepared& p, double along, double across, int top, int first,
                                                 int count, int64_t lowEnd, int64_t highEnd, int64_t lineStep,
                                                 int64_t* __restrict lo, int64_t* __restrict hi) {
  constexpr double kOffset = 0x1p21;  // above any along + hb where there is a table
  const double h2 = p.h2, firstAcross = first - across, kAlong = kOffset - along;
  const auto low = static_cast<double>(lowEnd), high = static_cast<double>(highEnd);
  const auto counted = static_cast<double>(count);
  const double* chord = nullptr;
  if constexpr (kTable) {
    const double e = (top - across) + p.hb;
    const int cell = std::clamp(static_cast<int>(e * p.chordCells), 0, p.chordCells - 1);
    chord = &p.chord[at(cell) * at(p.chordRows) + at(first - top)];
  }
  Double8 kd = {0, 1, 2, 3, 4, 5, 6, 7};
  Double8 base = kd * static_cast<double>(lineStep);
  const auto step = static_cast<double>(8 * lineStep);
  for (int k0 = 0; k0 < count; k0 += 8, kd += 8.0, base += step) {
    const Double8 dy = kd + firstAcross, dy2 = dy * dy;
    Double8 r, vb, va;
    if constexpr (kTable) {
      std::memcpy(&r, chord + k0, sizeof r);
      vb = along + r;
      va = kAlong + r;
    } else {
      const Double8 rem = h2 - dy2;
      for (int l = 0; l < 8; ++l) r[l] = std::sqrt(rem[l] > 0.0 ? rem[l] : 0.0);
      r += chordMargin(p.hb);
      vb = along + r;
      va = kAlong + r;
      const double aLow = kOffset - (high + 2), aHigh = kOffset - (low - 1);
      vb = vb > low - 1 ? vb : low - 1;  // a NaN goes to the low end
      vb = vb < high + 1 ? vb : high + 1;
      va = va > aLow ? va : aLow;
      va = va < aHigh ? va : aHigh;
    }
    Double8 b = __builtin_convertvector(__builtin_convertvector(vb, Long8), Double8);
    Double8 a = kOffset - __builtin_convertvector(__builtin_convertvector(va, Long8), Double8);
    const Double8 da = a - along, db = b - along;
    a = da * da + dy2 > h2 ? a + 1.0 : a;
    b = db * db + dy2 > h2 ? b - 1.0 : b;
    a = a > low ? a : low;
    a = a < high + 1 ? a : high + 1;  // a point beyond the high end: keeps the offsets in the line
    b = b < high ? b : high;
    b = a > b ? a - 1.0 : b;  // an empty line: the interval [a, a) adds zero
    const Long8 valid = kd < counted;
    const Long8 lo8 = valid & __builtin_convertvector(base + 2.0 * a, Long8);
    const Long8 hi8 = valid & __builtin_convertvector(base + 2.0 * b + 2.0, Long8);
    std::memcpy(lo + k0, &lo8, sizeof lo8);
    std::memcpy(hi + k0, &hi8, sizeof hi8);
  }
}

// What a part of the window holds: sum of w, sum of w times the index along the lines, and
// sum_k w_k k over its lines k = 0, 1, ... (exact integers).
struct LineSums {
  int64_t w = 0, wAlong = 0, wLine = 0;
};

// The sums over the lines whose ends lineIntervals wrote, in whole passes of eight (`count` lines
// rounded up), with the prefix sums of the first line at q: the line moment sum_k k w_k as n sum_k
// w_k - sum_k (running sum to k), over all n of them (the padding adds nothing).
[[gnu::always_inline]] inline LineSums sumLines(const int64_t* q, const int64_t* lo, const int64_t* hi, int count) {
  Long2 sum = {0, 0}, running = {0, 0};
  const int n = (count + 7) / 8 * 8;
  for (int k = 0; k < n; k += 8)
    for (int u = 0; u < 8; ++u) {
      sum += load2(q + hi[k + u]) - load2(q + lo[k + u]);
      running += sum;
    }
  return {sum[0], sum[1], n * sum[0] - running[0]};
}

// Weighted mean of the flat window (Eq. 4.13 with g = 1, Eq. 4.16) at (px, py). False when the
// window holds no weight.
bool meanFlat(const Prepared& p, double px, double py, Scratch& s, double& mx, double& my) {
  // Beyond these bounds the window reaches no bin (and lineIntervals' table path would not apply).
  if (!(px >= -p.hb - 1 && px <= p.w + p.hb && py >= -p.hb - 1 && py <= p.h + p.hb)) return false;
  const int jTop = static_cast<int>(std::max(-8192.0, std::ceil(py - p.hb)));
  const int j0 = std::max(0, jTop), j1 = static_cast<int>(std::min(p.h - 1.0, std::floor(py + p.hb)));
  if (j0 > j1) return false;
  const int m = j1 - j0 + 1;
  if (s.lo.size() < kScratchLines) {
    s.lo.resize(kScratchLines);
    s.hi.resize(kScratchLines);
  }
  int64_t* lo = s.lo.data();
  int64_t* hi = s.hi.data();
  const int64_t last = p.w - 1, rowStep = 2 * p.stride;
  const Index row0 = 2 * (at(j0) * at(p.stride) + at(p.pad));
  double t0 = 0, tx = 0, ty = 0;
  if (p.caps) {
    // The square inside the disc, from the summed-area table, and the rest of the disc: the rows
    // above and below it, and the columns left and right of it within its rows (a column beyond
    // the square reaches less than its half-side up or down, so the four caps are disjoint and
    // cover the rest). Each bin is tested once, by the same window test: the same bins as row by
    // row, summed as exact integers, in 0.6 the lines. (A square that the grid's border leaves
    // empty: rows, below.)
    const int iLeft = static_cast<int>(std::ceil(px - p.hb));
    const int i0 = std::max(0, iLeft), i1 = static_cast<int>(std::min(last + 0.0, std::floor(px + p.hb)));
    const int ry0 = std::max(j0, static_cast<int>(std::ceil(py - p.capHalf)));
    const int ry1 = std::min(j1, static_cast<int>(std::floor(py + p.capHalf)));
    const int cx0 = std::max(i0, static_cast<int>(std::ceil(px - p.capHalf)));
    const int cx1 = std::min(i1, static_cast<int>(std::floor(px + p.capHalf)));
    if (ry0 <= ry1 && cx0 <= cx1) {
      // All intervals first, then all sums: a sum that reads the ends right after they were stored
      // waits for the stores (no forwarding from the wide store to the narrow loads).
      const int nAbove = ry0 - j0, nBelow = j1 - ry1, nLeft = cx0 - i0, nRight = i1 - cx1;
      const int oBelow = (nAbove + 7) / 8 * 8, oLeft = oBelow + (nBelow + 7) / 8 * 8;
      const int oRight = oLeft + (nLeft + 7) / 8 * 8;
      const int64_t colStep = 2 * (p.h + 1);
      lineIntervals<true>(p, px, py, jTop, j0, nAbove, 0, last, rowStep, lo, hi);
      lineIntervals<true>(p, px, py, jTop, ry1 + 1, nBelow, 0, last, rowStep, lo + oBelow, hi + oBelow);
      lineIntervals<true>(p, py, px, iLeft, i0, nLeft, ry0, ry1, colStep, lo + oLeft, hi + oLeft);
      lineIntervals<true>(p, py, px, iLeft, cx1 + 1, nRight, ry0, ry1, colStep, lo + oRight, hi + oRight);
      auto rowAt = [&](int j) { return p.prefixInt + 2 * (at(j) * at(p.stride) + at(p.pad)); };
      auto colAt = [&](int i) { return p.colPrefixInt + 2 * at(i) * at(p.h + 1); };
      LineSums above = sumLines(rowAt(j0), lo, hi, nAbove);
      LineSums below = sumLines(rowAt(ry1 + 1), lo + oBelow, hi + oBelow, nBelow);
      LineSums left = sumLines(colAt(i0), lo + oLeft, hi + oLeft, nLeft);
      LineSums right = sumLines(colAt(cx1 + 1), lo + oRight, hi + oRight, nRight);
      above.wLine += static_cast<int64_t>(j0) * above.w;
      below.wLine += static_cast<int64_t>(ry1 + 1) * below.w;
      left.wLine += static_cast<int64_t>(i0) * left.w;
      right.wLine += static_cast<int64_t>(cx1 + 1) * right.w;
      const auto area = [&](int x, int y) { return p.sat + 3 * (at(y) * at(p.w + 1) + at(x)); };
      const int64_t *a = area(cx1 + 1, ry1 + 1), *b = area(cx0, ry1 + 1), *c = area(cx1 + 1, ry0);
      const int64_t* d = area(cx0, ry0);
      int64_t box[3];
      for (int q = 0; q < 3; ++q) box[q] = a[q] - b[q] - c[q] + d[q];
      const int64_t w = above.w + below.w + left.w + right.w + box[0];
      t0 = static_cast<double>(w);
      tx = static_cast<double>(above.wAlong + below.wAlong + left.wLine + right.wLine + box[1]);
      ty = static_cast<double>(above.wLine + below.wLine + left.wAlong + right.wAlong + box[2]);
      if (!(t0 > 0)) return false;
      mx = tx / t0;
      my = ty / t0;
      return true;
    }
  }
  if (p.chordCells > 0) lineIntervals<true>(p, px, py, jTop, j0, m, 0, last, rowStep, lo, hi);
  else lineIntervals<false>(p, px, py, jTop, j0, m, 0, last, rowStep, lo, hi);
  if (p.exactSums) {
    const LineSums r = sumLines(p.prefixInt + row0, lo, hi, m);
    t0 = static_cast<double>(r.w);
    tx = static_cast<double>(r.wAlong);
    ty = static_cast<double>(r.wLine + static_cast<int64_t>(j0) * r.w);
  } else {
    // Two partial sums in a fixed order, the same on every call.
    const double* q = &p.prefix[row0];
    Double2 sa = {0, 0}, sb = {0, 0};
    double sya = 0, syb = 0, ja = j0, jb = j0 + 1;
    int k = 0;
    for (; k + 2 <= m; k += 2, ja += 2, jb += 2) {
      const Double2 d = load2(q + hi[k]) - load2(q + lo[k]), e = load2(q + hi[k + 1]) - load2(q + lo[k + 1]);
      sa += d;
      sb += e;
      sya += d[0] * ja;
      syb += e[0] * jb;
    }
    if (k < m) {
      const Double2 d = load2(q + hi[k]) - load2(q + lo[k]);
      sa += d;
      sya += d[0] * ja;
    }
    t0 = sa[0] + sb[0];
    tx = sa[1] + sb[1];
    ty = sya + syb;
  }
  if (!(t0 > 0)) return false;
  mx = tx / t0;
  my = ty / t0;
  return true;
}

// The flat window's mean at the centre of every non-empty bin (step 1 of each ascent), into mx[k],
// my[k] for bin dataBins[k]; rowStart[y] is the first k of row y. One sweep over each row's
// centres: the disc has the same rows at every centre.
template <class T>
void flatFirstSteps(const Prepared& p, const T* prefix, const std::vector<int32_t>& rowStart, std::vector<double>& mx,
                    std::vector<double>& my) {
  const int w = p.w, h = p.h;
  parallelFor(0, h, 2, [&](int64_t yb, int64_t ye) {
    std::vector<T> s0(at(w)), sx(at(w)), sy(at(w));
    for (auto y = static_cast<int>(yb); y < ye; ++y) {
      const int x0 = p.rowLo[at(y)], x1 = p.rowHi[at(y)];
      if (x0 > x1) continue;
      const int n = x1 - x0 + 1;
      std::fill_n(s0.begin(), n, T{0});
      std::fill_n(sx.begin(), n, T{0});
      std::fill_n(sy.begin(), n, T{0});
      for (int dy = -p.radiusRows; dy <= p.radiusRows; ++dy) {
        const int j = y + dy;
        if (j < 0 || j >= h || p.rowLo[at(j)] > p.rowHi[at(j)]) continue;
        const int r = std::min(p.halfWidth[at(std::abs(dy))], p.pad - 1);
        const T* row = prefix + 2 * (at(j) * at(p.stride) + at(p.pad));
        const T* a = row + 2 * (x0 - r);  // centre x: interval [x - r, x + r]
        const T* b = row + 2 * (x0 + r + 1);
        const T jy = static_cast<T>(j);
        T* t0 = s0.data();
        T* tx = sx.data();
        T* ty = sy.data();
        for (int x = 0; x < n; ++x) {
          const T d0 = b[2 * x] - a[2 * x];
          t0[x] += d0;
          tx[x] += b[2 * x + 1] - a[2 * x + 1];
          ty[x] += d0 * jy;
        }
      }
      auto k = at(rowStart[at(y)]);
      for (int x = 0; x < n; ++x) {
        if (!(p.weights[at(y) * at(w) + at(x0 + x)] > 0)) continue;
        mx[k] = static_cast<double>(sx[at(x)]) / static_cast<double>(s0[at(x)]);
        my[k] = static_cast<double>(sy[at(x)]) / static_cast<double>(s0[at(x)]);
        ++k;
      }
    }
  });
}

// The same with exact integer sums. A row with few non-empty bins for its span takes meanFlat at
// each of them (the same bins and sums: at an integer centre the window test is exact, as is the
// sweep's integer disc); the others a sweep over blocks of 16 centres with the sums in registers:
// the (w, w x) pairs accumulate over the window's rows, and the y moment sum_k (j0 + k) w_k as
// (j0 + n) sum_k w_k - sum_k (running sum to k) over all n = 2 radiusRows + 1 rows (a row outside
// the grid or empty adds nothing to the running sum but is counted). The sweep reads up to 15 pairs
// past a row's last centre (prepareFlat pads the table's end).
void flatFirstStepsExact(const Prepared& p, const std::vector<int32_t>& rowStart, std::vector<double>& mx,
                         std::vector<double>& my) {
  const int w = p.w, h = p.h, rows = 2 * p.radiusRows + 1;
  constexpr int kBlock = 16;  // centres: four registers of (w, w x) pairs
  // Measured costs (tooth, engine, bonsai), in units of one block of the sweep over one row: a
  // window sum at one point costs about as much as 3 + 0.25 of its lines (rows, or caps' lines).
  const double lines = p.caps ? 1.2 * p.hb + 4 : 2 * p.hb + 1, windowCost = 3 + 0.25 * lines;
  parallelFor(0, h, 2, [&](int64_t yb, int64_t ye) {
    Scratch scratch;
    for (auto y = static_cast<int>(yb); y < ye; ++y) {
      const int x0 = p.rowLo[at(y)], x1 = p.rowHi[at(y)];
      if (x0 > x1) continue;
      const int count = rowStart[at(y) + 1] - rowStart[at(y)];
      if (count * windowCost < static_cast<double>((x1 - x0) / kBlock + 1) * rows) {
        auto k = at(rowStart[at(y)]);
        for (int x = x0; x <= x1; ++x)
          if (p.weights[at(y) * at(w) + at(x)] > 0) {
            meanFlat(p, x, y, scratch, mx[k], my[k]);
            ++k;
          }
        continue;
      }
      auto k = at(rowStart[at(y)]);
      for (int xb = x0; xb <= x1; xb += kBlock) {
        Long8 s[4] = {}, r[4] = {};
        for (int dy = -p.radiusRows; dy <= p.radiusRows; ++dy) {
          const int j = y + dy;
          if (j >= 0 && j < h && p.rowLo[at(j)] <= p.rowHi[at(j)]) {
            const int half = std::min(p.halfWidth[at(std::abs(dy))], p.pad - 1);
            const int64_t* row = p.prefixInt + 2 * (at(j) * at(p.stride) + at(p.pad));
            const int64_t* a = row + 2 * (xb - half);  // centre x: interval [x - half, x + half]
            const int64_t* b = row + 2 * (xb + half + 1);
            for (int u = 0; u < 4; ++u) {
              Long8 va, vb;
              std::memcpy(&va, a + 8 * u, sizeof va);
              std::memcpy(&vb, b + 8 * u, sizeof vb);
              s[u] += vb - va;
              r[u] += s[u];
            }
          } else {
            for (int u = 0; u < 4; ++u) r[u] += s[u];
          }
        }
        int64_t sum[2 * kBlock], running[2 * kBlock];
        std::memcpy(sum, s, sizeof sum);
        std::memcpy(running, r, sizeof running);
        const int64_t top = y - p.radiusRows + rows;
        for (int x = xb; x <= std::min(x1, xb + kBlock - 1); ++x) {
          if (!(p.weights[at(y) * at(w) + at(x)] > 0)) continue;
          const Index e = 2 * at(x - xb);
          const auto t0 = static_cast<double>(sum[e]);
          mx[k] = static_cast<double>(sum[e + 1]) / t0;
          my[k] = static_cast<double>(top * sum[e] - running[e]) / t0;
          ++k;
        }
      }
    }
  });
}

void flatFirstSteps(const Prepared& p, const std::vector<int32_t>& dataBins, std::vector<double>& mx, std::vector<double>& my) {
  std::vector<int32_t> rowStart(at(p.h) + 1, 0);
  for (const int32_t b : dataBins) ++rowStart[at(b / p.w) + 1];
  std::partial_sum(rowStart.begin(), rowStart.end(), rowStart.begin());
  mx.resize(dataBins.size());
  my.resize(dataBins.size());
  if (p.exactSums) flatFirstStepsExact(p, rowStart, mx, my);
  else flatFirstSteps(p, p.prefix.data(), rowStart, mx, my);
}

// Exact weighted mean of the Gaussian window (Eq. 4.13 with Eq. 4.18) at any (px, py).
bool meanNormalExact(const Prepared& p, double px, double py, Scratch& s, double& mx, double& my) {
  // exp(-(i - px)^2 / 2h^2) by its recurrence outward from the nearest bin: two products per bin
  // instead of an exp, with a relative error below 1e-13 across a 4096-bin row.
  s.gx.resize(at(p.w));
  s.a0.assign(at(p.h), 0.0);
  s.a1.assign(at(p.h), 0.0);
  const int c = std::clamp(static_cast<int>(std::lround(px)), 0, p.w - 1);
  const double gc = std::exp(-sq(c - px) / (2 * p.h2));
  s.gx[at(c)] = gc;
  double g = gc, ratio = std::exp(-(2 * (c - px) + 1) / (2 * p.h2));
  for (int i = c + 1; i < p.w; ++i) {
    g *= ratio;
    ratio *= p.decay;
    s.gx[at(i)] = g;
  }
  g = gc;
  ratio = std::exp((2 * (c - px) - 1) / (2 * p.h2));
  for (int i = c - 1; i >= 0; --i) {
    g *= ratio;
    ratio *= p.decay;
    s.gx[at(i)] = g;
  }
  double* __restrict a0 = s.a0.data();
  double* __restrict a1 = s.a1.data();
  for (int i = 0; i < p.w; ++i) {
    const double gi = s.gx[at(i)];
    const int lo = p.colLo[at(i)], hi = p.colHi[at(i)];
    if (gi == 0 || lo > hi) continue;
    const double* c0 = &p.wT[at(i) * at(p.h)];
    const double* c1 = &p.wxT[at(i) * at(p.h)];
    for (int j = lo; j <= hi; ++j) {
      a0[j] += c0[j] * gi;
      a1[j] += c1[j] * gi;
    }
  }
  double s0 = 0, sx = 0, sy = 0;
  for (int j = 0; j < p.h; ++j) {
    const double gj = std::exp(-sq(j - py) / (2 * p.h2));
    s0 += a0[j] * gj;
    sx += a1[j] * gj;
    sy += a0[j] * gj * j;
  }
  if (!(s0 > 0)) return false;
  mx = sx / s0;
  my = sy / s0;
  return true;
}

// The Gaussian window's mean at lattice point (X, Y): one dot product of column X's row sums with
// the y weights, in eight fixed partial sums (two vectors of four).
bool meanNormalLattice(const Prepared& p, int X, int Y, double& mx, double& my) {
  const int q = Y / kLatticeScale, r = Y % kLatticeScale;
  const double* g = &p.rowGauss[at(r)][at(p.h - 1 - q)];  // g[j] = G(j - Y/s)
  const double* c0 = &p.a0[at(X) * at(p.h)];
  const double* c1 = &p.a1[at(X) * at(p.h)];
  const Double4 zero = {0, 0, 0, 0}, step = {8, 8, 8, 8};
  Double4 s0a = zero, s0b = zero, sxa = zero, sxb = zero, sya = zero, syb = zero;
  Double4 ja = {0, 1, 2, 3}, jb = {4, 5, 6, 7};
  int j = 0;
  for (; j + 8 <= p.h; j += 8) {
    const Double4 ga = load4(g + j), gb = load4(g + j + 4);
    const Double4 ua = ga * load4(c0 + j), ub = gb * load4(c0 + j + 4);
    s0a += ua;
    s0b += ub;
    sxa += ga * load4(c1 + j);
    sxb += gb * load4(c1 + j + 4);
    sya += ua * ja;
    syb += ub * jb;
    ja += step;
    jb += step;
  }
  double t0 = laneSum(s0a) + laneSum(s0b), tx = laneSum(sxa) + laneSum(sxb), ty = laneSum(sya) + laneSum(syb);
  for (; j < p.h; ++j) {
    const double u = g[j] * c0[j];
    t0 += u;
    tx += g[j] * c1[j];
    ty += u * j;
  }
  if (!(t0 > 0)) return false;
  mx = tx / t0;
  my = ty / t0;
  return true;
}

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

// Epanechnikov: the plain continuous ascent from every non-empty bin; the memo shares positions
// that several ascents reach bit for bit (step 2 of the file comment).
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

// Normal kernel: the lattice ascent (memo on lattice points), then the continuous finish from
// each lattice terminal (steps 1 and 2 of the file comment).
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
    const int32_t n = map.findOrAdd(static_cast<uint64_t>(stateOf(X, Y)), 0, static_cast<int32_t>(nodes.size()), created);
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
    const auto t = std::lower_bound(terminals.begin(), terminals.end(), nodes[at(start[k])].terminal) - terminals.begin();
    out.mode[k] = refined[at(t)];
  }
  return out;
}

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(at(n)) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int a) {
    while (parent[at(a)] != a) a = parent[at(a)] = parent[at(parent[at(a)])];
    return a;
  }
  void unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (b < a) std::swap(a, b);
    parent[at(b)] = a;  // the lowest index is the root, whatever the order of the unions
  }
};

bool byXThenY(const BinPoint& a, const BinPoint& b) { return a.x != b.x ? a.x < b.x : a.y < b.y; }
bool byYThenX(const BinPoint& a, const BinPoint& b) { return a.y != b.y ? a.y < b.y : a.x < b.x; }

void validate(const WeightedGrid2D& grid, const MeanShiftOptions& o) {
  if (grid.width < 1 || grid.height < 1 || grid.width > kMaxSide || grid.height > kMaxSide)
    throw InputError("histogram", fmt::format("{}x{} bins; each side must be in [1, {}]", grid.width, grid.height, kMaxSide));
  const Index n = at(grid.width) * at(grid.height);
  if (grid.weights.size() != n)
    throw InputError("histogram", fmt::format("{} weights, but {}x{} bins need {}", grid.weights.size(), grid.width, grid.height, n));
  for (Index b = 0; b < n; ++b)
    if (!(grid.weights[b] >= 0) || !std::isfinite(grid.weights[b]))
      throw InputError("histogram", fmt::format("bin ({}, {}) has weight {}; weights must be finite and >= 0",
                                                b % at(grid.width), b / at(grid.width), grid.weights[b]));
  auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  auto nonNegative = [](double v) { return std::isfinite(v) && v >= 0; };
  if (!positive(o.bandwidth)) throw OptionError("MeanShiftOptions.bandwidth", fmt::format("{} must be > 0", o.bandwidth));
  if (o.lengthUnit == LengthUnit::FractionOfSide && o.bandwidth > 1)
    throw OptionError("MeanShiftOptions.bandwidth",
                      fmt::format("{} is a fraction of the histogram side: at most 1 (or give it in bins)", o.bandwidth));
  if (!positive(o.convergenceTolerance))
    throw OptionError("MeanShiftOptions.convergenceTolerance", fmt::format("{} must be > 0", o.convergenceTolerance));
  if (o.maxIterations < 1) throw OptionError("MeanShiftOptions.maxIterations", fmt::format("{} must be >= 1", o.maxIterations));
  if (!nonNegative(o.modeMergeDistance))
    throw OptionError("MeanShiftOptions.modeMergeDistance", fmt::format("{} must be >= 0", o.modeMergeDistance));
  if (!nonNegative(o.minClusterSide))
    throw OptionError("MeanShiftOptions.minClusterSide", fmt::format("{} must be >= 0", o.minClusterSide));
  if (!(o.minClusterFraction >= 0 && o.minClusterFraction < 1))
    throw OptionError("MeanShiftOptions.minClusterFraction", fmt::format("{} must be a fraction in [0, 1)", o.minClusterFraction));
}

double totalWeight(const WeightedGrid2D& grid) {
  double sum = 0;
  for (double w : grid.weights) sum += w;
  return sum;
}

double lengthInBins(double v, LengthUnit u, const WeightedGrid2D& grid) {
  return u == LengthUnit::Bins ? v : v * std::max(grid.width, grid.height);
}

// A cluster while it is being built.
struct Group {
  BinPoint mode;  // index coordinates
  double weight = 0;
  int64_t bins = 0;
  BinBox box{std::numeric_limits<int>::max(), std::numeric_limits<int>::max(), -1, -1};
  int into = -1;  // after merging: the group it went into; -1 while it stands
  void add(int x, int y, double v) {
    weight += v;
    ++bins;
    box.minX = std::min(box.minX, x);
    box.minY = std::min(box.minY, y);
    box.maxX = std::max(box.maxX, x);
    box.maxY = std::max(box.maxY, y);
  }
};

// Clusters from the mode of every non-empty bin (step 3 of the file comment).
void buildClusters(const WeightedGrid2D& grid, const MeanShiftOptions& options, const std::vector<int32_t>& dataBins,
                   const std::vector<BinPoint>& binMode, MeanShiftResult& result) {
  const int w = grid.width;
  const double hb = result.bandwidthBins;
  // The distinct ends in sorted order: few among many bins, so hashed first, then sorted (+ 0.0
  // makes a -0 the same key as 0, as == has it).
  std::vector<int> dataUnique(dataBins.size());
  std::vector<BinPoint> found;
  PositionMemo seen(64);
  for (Index k = 0; k < dataBins.size(); ++k) {
    bool created = false;
    dataUnique[k] = seen.findOrAdd(binMode[k].x + 0.0, binMode[k].y + 0.0, created);
    if (created) found.push_back(binMode[k]);
  }
  const auto u = static_cast<int>(found.size());
  result.stats.terminals = u;
  std::vector<int> byPosition(at(u)), rank(at(u));
  std::iota(byPosition.begin(), byPosition.end(), 0);
  std::sort(byPosition.begin(), byPosition.end(), [&](int a, int b) { return byXThenY(found[at(a)], found[at(b)]); });
  std::vector<BinPoint> unique(at(u));
  for (int r = 0; r < u; ++r) {
    unique[at(r)] = found[at(byPosition[at(r)])];
    rank[at(byPosition[at(r)])] = r;
  }
  for (int& d : dataUnique) d = rank[at(d)];

  // Distinct modes closer than the merge distance are one mode (single linkage, swept along x).
  UnionFind uf(u);
  const double dm = options.modeMergeDistance;
  for (int a = 0; a < u; ++a)
    for (int b = a + 1; b < u && unique[at(b)].x - unique[at(a)].x < dm; ++b)
      if (std::hypot(unique[at(b)].x - unique[at(a)].x, unique[at(b)].y - unique[at(a)].y) < dm) uf.unite(a, b);
  std::vector<int> uniqueGroup(at(u), -1);
  std::vector<Group> groups;
  for (int a = 0; a < u; ++a) {
    const int root = uf.find(a);
    if (uniqueGroup[at(root)] < 0) {
      uniqueGroup[at(root)] = static_cast<int>(groups.size());
      groups.emplace_back();
    }
    uniqueGroup[at(a)] = uniqueGroup[at(root)];
  }
  // Weights in bin order; a group's mode is its heaviest distinct mode (ties: the first in sort
  // order), a real fixed point of the iteration rather than an average of several.
  std::vector<double> uniqueWeight(at(u), 0.0);
  for (Index k = 0; k < dataBins.size(); ++k) uniqueWeight[at(dataUnique[k])] += grid.weights[at(dataBins[k])];
  std::vector<int> best(groups.size(), -1);
  for (int a = 0; a < u; ++a) {
    int& g = best[at(uniqueGroup[at(a)])];
    if (g < 0 || uniqueWeight[at(a)] > uniqueWeight[at(g)]) g = a;
  }
  for (Index g = 0; g < groups.size(); ++g) groups[g].mode = unique[at(best[g])];
  for (Index k = 0; k < dataBins.size(); ++k) {
    const int32_t b = dataBins[k];
    groups[at(uniqueGroup[at(dataUnique[k])])].add(b % w, b / w, grid.weights[at(b)]);
  }

  // Thin and light clusters (thesis 4.3, figure 4.5): the lightest one with another cluster's mode
  // within the bandwidth of its own merges into the nearest such cluster; repeat until none is left.
  const double minSide = options.minClusterSide;
  const double minWeight = options.minClusterFraction * totalWeight(grid);
  auto isSmall = [&](const Group& g) { return std::min(g.box.sizeX(), g.box.sizeY()) < minSide || g.weight < minWeight; };
  auto lighter = [&](int a, int b) {
    const Group &ga = groups[at(a)], &gb = groups[at(b)];
    return ga.weight != gb.weight ? ga.weight < gb.weight : byYThenX(ga.mode, gb.mode);
  };
  for (bool merged = true; merged;) {
    merged = false;
    std::vector<int> small;
    for (int g = 0; g < static_cast<int>(groups.size()); ++g)
      if (groups[at(g)].into < 0 && isSmall(groups[at(g)])) small.push_back(g);
    std::sort(small.begin(), small.end(), lighter);
    for (int sg : small) {
      Group& gs = groups[at(sg)];
      int target = -1;
      double targetDist = 0;
      for (int g = 0; g < static_cast<int>(groups.size()); ++g) {
        const Group& gg = groups[at(g)];
        if (g == sg || gg.into >= 0) continue;
        const double d = std::hypot(gg.mode.x - gs.mode.x, gg.mode.y - gs.mode.y);
        if (d > hb) continue;
        if (target < 0 || d < targetDist || (d == targetDist && lighter(target, g))) {
          target = g;
          targetDist = d;
        }
      }
      if (target < 0) continue;
      Group& gt = groups[at(target)];
      gt.weight += gs.weight;
      gt.bins += gs.bins;
      gt.box = {std::min(gt.box.minX, gs.box.minX), std::min(gt.box.minY, gs.box.minY), std::max(gt.box.maxX, gs.box.maxX),
                std::max(gt.box.maxY, gs.box.maxY)};
      gs.into = target;
      merged = true;
      break;  // boxes and weights changed: look again from the lightest
    }
  }
  auto standing = [&](int g) {
    while (groups[at(g)].into >= 0) g = groups[at(g)].into;
    return g;
  };

  // Heavier first, ties by mode (y, then x).
  std::vector<int> order;
  for (int g = 0; g < static_cast<int>(groups.size()); ++g)
    if (groups[at(g)].into < 0) order.push_back(g);
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    const Group &ga = groups[at(a)], &gb = groups[at(b)];
    return ga.weight != gb.weight ? ga.weight > gb.weight : byYThenX(ga.mode, gb.mode);
  });
  std::vector<int> groupCluster(groups.size(), -1);
  for (Index c = 0; c < order.size(); ++c) {
    const Group& g = groups[at(order[c])];
    groupCluster[at(order[c])] = static_cast<int>(c);
    MeanShiftCluster mc;
    mc.id = static_cast<int>(c);
    mc.mode = {g.mode.x + 0.5, g.mode.y + 0.5};
    mc.weight = g.weight;
    mc.binCount = g.bins;
    mc.box = g.box;
    mc.color = paletteColor(mc.id);
    result.clusters.push_back(mc);
  }
  for (Index g = 0; g < groups.size(); ++g) groupCluster[g] = groupCluster[at(standing(static_cast<int>(g)))];
  for (Index k = 0; k < dataBins.size(); ++k) result.binCluster[at(dataBins[k])] = groupCluster[at(uniqueGroup[at(dataUnique[k])])];
  for (int a = 0; a < u; ++a) result.modes.push_back({{unique[at(a)].x + 0.5, unique[at(a)].y + 0.5}, groupCluster[at(uniqueGroup[at(a)])]});
}

}  // namespace

std::string_view toString(MeanShiftKernel k) { return k == MeanShiftKernel::Epanechnikov ? "epanechnikov" : "normal"; }

std::optional<MeanShiftKernel> parseMeanShiftKernel(std::string_view s) {
  if (s == "epanechnikov" || s == "flat") return MeanShiftKernel::Epanechnikov;
  if (s == "normal" || s == "gaussian") return MeanShiftKernel::Normal;
  return std::nullopt;
}

double bandwidthInBins(const MeanShiftOptions& options, const WeightedGrid2D& grid) {
  return lengthInBins(options.bandwidth, options.lengthUnit, grid);
}

int MeanShiftResult::clusterOfBin(int x, int y) const {
  if (x < 0 || y < 0 || x >= width || y >= height) return -1;
  return binCluster[at(y) * at(width) + at(x)];
}

MeanShiftResult meanShift(const WeightedGrid2D& grid, const MeanShiftOptions& options) {
  validate(grid, options);
  MeanShiftResult result;
  result.width = grid.width;
  result.height = grid.height;
  result.bandwidthBins = bandwidthInBins(options, grid);
  result.binCluster.assign(grid.weights.size(), -1);
  std::vector<int32_t> dataBins;
  for (Index b = 0; b < grid.weights.size(); ++b)
    if (grid.weights[b] > 0) dataBins.push_back(static_cast<int32_t>(b));
  if (dataBins.empty()) return result;
  const Prepared p = prepare(grid, options.kernel, result.bandwidthBins);
  const AscentOutput a = options.kernel == MeanShiftKernel::Epanechnikov ? flatAscent(p, dataBins, options)
                                                                         : normalAscent(p, dataBins, options);
  result.stats.windowSums = a.windowSums;
  result.stats.refineSteps = a.refineSteps;
  buildClusters(grid, options, dataBins, a.mode, result);
  return result;
}

int clusterAt(const WeightedGrid2D& grid, const MeanShiftOptions& options, const MeanShiftResult& result, BinPoint point) {
  LHVIS_ASSERT(result.width == grid.width && result.height == grid.height, "result {}x{} for grid {}x{}", result.width,
               result.height, grid.width, grid.height);
  if (!std::isfinite(point.x) || !std::isfinite(point.y))
    throw InputError("point", fmt::format("({}, {}) is not a finite position in the histogram", point.x, point.y));
  const double fx = std::floor(point.x), fy = std::floor(point.y);
  if (fx >= 0 && fy >= 0 && fx < grid.width && fy < grid.height) {
    const int c = result.clusterOfBin(static_cast<int>(fx), static_cast<int>(fy));
    if (c >= 0) return c;
  }
  if (result.modes.empty()) return -1;
  // The same ascent as for a bin, started at the point (thesis 4.4.5: mean shift for one point).
  const Prepared p = prepare(grid, options.kernel, result.bandwidthBins);
  Scratch s;
  double x = point.x - 0.5, y = point.y - 0.5;
  if (options.kernel == MeanShiftKernel::Normal) {
    // Onto the lattice, along it to its end, then continuously to the mode.
    const int s4 = kLatticeScale;
    int X = std::clamp(static_cast<int>(std::floor(x * s4 + 0.5)), 0, p.lx - 1);
    int Y = std::clamp(static_cast<int>(std::floor(y * s4 + 0.5)), 0, p.ly - 1);
    std::vector<int64_t> walk;
    for (;;) {
      const int64_t st = static_cast<int64_t>(Y) * p.lx + X;
      const auto seen = std::find(walk.begin(), walk.end(), st);
      if (seen != walk.end()) {  // the cycle's lowest lattice point, as for the bins
        const int64_t t = *std::min_element(seen, walk.end());
        X = static_cast<int>(t % p.lx);
        Y = static_cast<int>(t / p.lx);
        break;
      }
      walk.push_back(st);
      double mx = 0, my = 0;
      if (meanNormalLattice(p, X, Y, mx, my)) {
        X = std::clamp(static_cast<int>(std::floor(mx * s4 + 0.5)), 0, p.lx - 1);
        Y = std::clamp(static_cast<int>(std::floor(my * s4 + 0.5)), 0, p.ly - 1);
      }
    }
    x = static_cast<double>(X) / s4;
    y = static_cast<double>(Y) / s4;
  }
  for (int c = 1; c <= options.maxIterations; ++c) {
    double mx = 0, my = 0;
    const bool ok = options.kernel == MeanShiftKernel::Epanechnikov ? meanFlat(p, x, y, s, mx, my) : meanNormalExact(p, x, y, s, mx, my);
    if (!ok) {
      if (c == 1) return -1;  // no weight in reach of the point at all
      break;
    }
    const double d2 = sq(mx - x) + sq(my - y);
    x = mx;
    y = my;
    if (d2 < sq(options.convergenceTolerance)) break;
  }
  // The distinct mode it reached, as close as the clustering's own merge distance.
  int found = -1;
  double bestDist = options.modeMergeDistance;
  for (const MeanShiftMode& m : result.modes) {
    const double d = std::hypot(m.position.x - 0.5 - x, m.position.y - 0.5 - y);
    if (d < bestDist || (d == 0 && found < 0)) {
      found = m.cluster;
      bestDist = d;
    }
  }
  return found;
}

}  // namespace lhvis
