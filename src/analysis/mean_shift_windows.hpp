#pragma once
// The window sums of the mean shift (private to analysis/mean_shift*.cpp): the tables prepared once
// per grid, and the weighted means of the flat and the Gaussian window at a position (Eq. 4.13). How
// they stay exact while costing O(h) is described at the top of mean_shift_windows.cpp.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "analysis/mean_shift.hpp"
#include "core/memory.hpp"

namespace lhvis::mean_shift_detail {

// Larger grids are no downsampled LH histogram (thesis 4.3 advises below 256^2), and the normal
// kernel's lattice tables grow as 2 kLatticeScale width height doubles (64 MiB at 1024^2).
constexpr int kMaxSide = 1024;
// Lattice points per bin for the normal kernel's ascent. 4 keeps the rounding (1/8 bin per axis
// and step) far below the half-bin mode tolerance; the tables grow linearly with it.
constexpr int kLatticeScale = 4;

using Index = std::size_t;
constexpr Index at(int64_t v) { return static_cast<Index>(v); }
inline double sq(double v) { return v * v; }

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

// Derives the tables of `kernel` for window radius hb (bins) from the grid, which must outlive them
// (weights is not copied); expects a grid that meanShift's checks accept.
Prepared prepare(const WeightedGrid2D& grid, MeanShiftKernel kernel, double hb);

// Per-thread buffers of the window sums.
struct Scratch {
  std::vector<int64_t> lo, hi;
  std::vector<double> gx, a0, a1;
};

// Weighted mean of the flat window (Eq. 4.13 with g = 1, Eq. 4.16) at (px, py). False when the
// window holds no weight.
bool meanFlat(const Prepared& p, double px, double py, Scratch& s, double& mx, double& my);

// The flat window's mean at the centre of every non-empty bin (step 1 of each ascent), into mx[k],
// my[k] for bin dataBins[k] (ascending).
void flatFirstSteps(const Prepared& p, const std::vector<int32_t>& dataBins, std::vector<double>& mx,
                    std::vector<double>& my);

// Exact weighted mean of the Gaussian window (Eq. 4.13 with Eq. 4.18) at any (px, py). False when it
// holds no weight.
bool meanNormalExact(const Prepared& p, double px, double py, Scratch& s, double& mx, double& my);

// The Gaussian window's mean at lattice point (X, Y), (X, Y) / kLatticeScale in index coordinates,
// from the lattice tables. False when it holds no weight.
bool meanNormalLattice(const Prepared& p, int X, int Y, double& mx, double& my);

}  // namespace lhvis::mean_shift_detail
