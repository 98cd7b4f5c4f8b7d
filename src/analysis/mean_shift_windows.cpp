// The window sums of mean shift on a weighted 2D grid (thesis 4.3, Eq. 4.13): the first of the
// three changes to the plain method that the top of mean_shift.cpp lists.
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
#include "analysis/mean_shift_windows.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <numeric>

#include "core/parallel.hpp"

namespace lhvis::mean_shift_detail {
namespace {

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

}  // namespace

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
  if (kernel == MeanShiftKernel::Epanechnikov)
    prepareFlat(p);
  else
    prepareNormal(p);
  return p;
}

namespace {

// A window has at most kMaxSide rows and as many columns, and each of its parts is padded to whole
// passes of eight lines.
constexpr Index kScratchLines = 2 * kMaxSide + 64;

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

}  // namespace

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
  if (p.chordCells > 0)
    lineIntervals<true>(p, px, py, jTop, j0, m, 0, last, rowStep, lo, hi);
  else
    lineIntervals<false>(p, px, py, jTop, j0, m, 0, last, rowStep, lo, hi);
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

namespace {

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

}  // namespace

void flatFirstSteps(const Prepared& p, const std::vector<int32_t>& dataBins, std::vector<double>& mx,
                    std::vector<double>& my) {
  std::vector<int32_t> rowStart(at(p.h) + 1, 0);
  for (const int32_t b : dataBins) ++rowStart[at(b / p.w) + 1];
  std::partial_sum(rowStart.begin(), rowStart.end(), rowStart.begin());
  mx.resize(dataBins.size());
  my.resize(dataBins.size());
  if (p.exactSums)
    flatFirstStepsExact(p, rowStart, mx, my);
  else
    flatFirstSteps(p, p.prefix.data(), rowStart, mx, my);
}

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

// One dot product of column X's row sums with the y weights, in eight fixed partial sums (two
// vectors of four).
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

}  // namespace lhvis::mean_shift_detail
