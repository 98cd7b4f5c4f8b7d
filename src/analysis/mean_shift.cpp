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
//      an integer below 2^53, so the sums are those of a loop over all bins, exactly.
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
//      ascents soon have the same bins in their windows: a third of the window sums remain. An
//      exact ascent matters here: the flat window's mean jumps when a bin enters or leaves it, and
//      in the LH-like histograms the basins of two modes interleave bin by bin (rounding each
//      position to its bin, tried first, put 1.2% of the voxels into another cluster).
//    - Normal: the state is the position rounded to the lattice (1/kLatticeScale bin). The
//      Gaussian window's mean is smooth on the scale of h (tens of bins), so the rounding moves an
//      ascent by at most 1/(2 kLatticeScale) bin per axis and step, and only bins at a basin's
//      border can end in the neighbouring basin (0.02% of the voxels in the tests). A lattice
//      ascent ends on a fixed point or a cycle, represented by its lowest lattice point; from
//      there the plain continuous mean shift, with exact sums at the real position, runs until a
//      step is shorter than the tolerance, so every mode is a fixed point of Eq. 4.13.
//    The memo runs in waves: all new states of a wave are evaluated in parallel (pure functions),
//    then linked sequentially in creation order, so the node numbering is deterministic too.
// 3. Clusters: distinct modes closer than the merge distance are one cluster (single linkage);
//    thin and light clusters then merge (thesis 4.3, figure 4.5), sequentially, in sorted order.
//
// Determinism: the result is the same for any thread count and with or without the memo, bit for
// bit. It can differ in the last bits between compilers or flags (whether a*b + c is fused), which
// only decides the fate of bins lying on a window's circle to within rounding.
#include "analysis/mean_shift.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <string>

#include <fmt/format.h>

#include "core/error.hpp"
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
  // the row totals after it) so that a clamped interval needs no bounds checks.
  int radiusRows = 0;          // largest dy with dy^2 <= h^2
  std::vector<int> halfWidth;  // per |dy| <= radiusRows: largest dx with dx^2 + dy^2 <= h^2
  int pad = 0, stride = 0;
  std::vector<double> prefix;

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

void prepareFlat(Prepared& p) {
  const int w = p.w, h = p.h;
  p.radiusRows = largestWithin(0.0, p.h2);
  p.halfWidth.resize(at(p.radiusRows) + 1);
  for (int dy = 0; dy <= p.radiusRows; ++dy) p.halfWidth[at(dy)] = largestWithin(sq(dy), p.h2);
  p.pad = std::min(p.halfWidth[0], w) + 1;
  p.stride = w + 2 * p.pad + 1;
  p.prefix.assign(2 * at(p.stride) * at(h), 0.0);
  parallelFor(0, h, 8, [&](int64_t jb, int64_t je) {
    for (int64_t j = jb; j < je; ++j) {
      double* q = &p.prefix[2 * (at(j) * at(p.stride) + at(p.pad))];
      const double* row = p.weights + at(j) * at(w);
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
  if (kernel == MeanShiftKernel::Epanechnikov) prepareFlat(p);
  else prepareNormal(p);
  return p;
}

// Per-thread buffers of the window sums.
struct Scratch {
  std::vector<int32_t> lo, hi;
  std::vector<double> gx, a0, a1;
};

// Weighted mean of the flat window (Eq. 4.13 with g = 1, Eq. 4.16) at (px, py). False when the
// window holds no weight.
bool meanFlat(const Prepared& p, double px, double py, Scratch& s, double& mx, double& my) {
  const int j0 = std::max(0, static_cast<int>(std::ceil(py - p.hb)));
  const int j1 = std::min(p.h - 1, static_cast<int>(std::floor(py + p.hb)));
  if (j0 > j1) return false;
  const int m = j1 - j0 + 1;
  s.lo.resize(at(m));
  s.hi.resize(at(m));
  int32_t* __restrict lo = s.lo.data();
  int32_t* __restrict hi = s.hi.data();
  const double h2 = p.h2, j0py = j0 - py, last = p.w - 1;
  const int32_t rowStep = 2 * p.stride;
  // Each row's interval: sqrt, widened by a margin larger than its rounding error (h * 3e-8),
  // gives ends that are exact or one bin too wide; the window's own test (dx^2 + dy^2 <= h^2, as
  // in the reference) then settles each end exactly. Branch-free, so the loop vectorizes; it
  // yields the offsets of both ends into the interleaved prefix sums.
  const double margin = 1e-6 * (1.0 + p.hb);
  for (int k = 0; k < m; ++k) {
    const double dy = k + j0py, dy2 = dy * dy, rem = h2 - dy2;
    const double r = std::sqrt(rem > 0.0 ? rem : 0.0) + margin;
    double a = -floorSmall(r - px), b = floorSmall(px + r);  // ceil(px - r), floor(px + r)
    const double da = a - px, db = b - px;
    a = a + static_cast<double>(da * da + dy2 > h2);
    b = b - static_cast<double>(db * db + dy2 > h2);
    a = a > 0.0 ? a : 0.0;
    b = b < last ? b : last;
    b = a > b ? a - 1.0 : b;  // an empty row: the interval [a, a) adds zero
    lo[k] = k * rowStep + 2 * static_cast<int32_t>(a);
    hi[k] = k * rowStep + 2 * static_cast<int32_t>(b + 1.0);
  }
  // Each end is one 16-byte load of (sum of w, sum of w x); two partial sums in a fixed order (the
  // same on every call; exact anyway for integer weights).
  const double* q = &p.prefix[2 * (at(j0) * at(p.stride) + at(p.pad))];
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
  const double t0 = sa[0] + sb[0];
  if (!(t0 > 0)) return false;
  mx = (sa[1] + sb[1]) / t0;
  my = (sya + syb) / t0;
  return true;
}

// The flat window's mean at the centre of every non-empty bin in one sweep (step 1 of each
// ascent): the disc has the same rows at every centre. Returns (mx, my) per bin, NaN elsewhere.
void flatFirstSteps(const Prepared& p, std::vector<double>& mx, std::vector<double>& my) {
  const int w = p.w, h = p.h;
  mx.assign(at(w) * at(h), std::nan(""));
  my.assign(mx.size(), std::nan(""));
  parallelFor(0, h, 2, [&](int64_t yb, int64_t ye) {
    std::vector<double> s0(at(w)), sx(at(w)), sy(at(w));
    for (auto y = static_cast<int>(yb); y < ye; ++y) {
      const int x0 = p.rowLo[at(y)], x1 = p.rowHi[at(y)];
      if (x0 > x1) continue;
      const int n = x1 - x0 + 1;
      std::fill_n(s0.begin(), n, 0.0);
      std::fill_n(sx.begin(), n, 0.0);
      std::fill_n(sy.begin(), n, 0.0);
      for (int dy = -p.radiusRows; dy <= p.radiusRows; ++dy) {
        const int j = y + dy;
        if (j < 0 || j >= h || p.rowLo[at(j)] > p.rowHi[at(j)]) continue;
        const int r = std::min(p.halfWidth[at(std::abs(dy))], p.pad - 1);
        const double* row = &p.prefix[2 * (at(j) * at(p.stride) + at(p.pad))];
        const double* a = row + 2 * (x0 - r);  // centre x: interval [x - r, x + r]
        const double* b = row + 2 * (x0 + r + 1);
        const double jy = j;
        double* t0 = s0.data();
        double* tx = sx.data();
        double* ty = sy.data();
        for (int x = 0; x < n; ++x) {
          const double d0 = b[2 * x] - a[2 * x];
          t0[x] += d0;
          tx[x] += b[2 * x + 1] - a[2 * x + 1];
          ty[x] += d0 * jy;
        }
      }
      for (int x = 0; x < n; ++x) {
        const Index bin = at(y) * at(w) + at(x0 + x);
        if (!(p.weights[bin] > 0)) continue;
        mx[bin] = sx[at(x)] / s0[at(x)];
        my[bin] = sy[at(x)] / s0[at(x)];
      }
    }
  });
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
  flatFirstSteps(p, fx, fy);
  const double tol2 = sq(o.convergenceTolerance);  // a step is compared squared, as in the reference
  const int cap = o.maxIterations;
  auto firstStep = [&](Index k, double& x, double& y) {  // true when the ascent ends after step 1
    const int32_t b = dataBins[k];
    x = fx[at(b)];
    y = fy[at(b)];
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

  // Nodes are distinct positions after step 1; a node's value is the mean at its position.
  enum : uint8_t { kOpen, kMoving, kConverged, kNoWeight };
  struct Node {
    double x, y, mx = 0, my = 0;
    int32_t next = -1;
    uint8_t kind = kOpen;
  };
  std::vector<Node> nodes;
  NodeMap map;
  auto nodeAt = [&](double x, double y) {
    bool created = false;
    const int32_t n = map.findOrAdd(std::bit_cast<uint64_t>(x), std::bit_cast<uint64_t>(y), static_cast<int32_t>(nodes.size()), created);
    if (created) nodes.push_back({x, y});
    return n;
  };
  std::vector<int32_t> start(dataBins.size(), -1);
  for (Index k = 0; k < dataBins.size(); ++k) {
    double x = 0, y = 0;
    if (firstStep(k, x, y)) out.mode[k] = {x, y};
    else start[k] = nodeAt(x, y);
  }
  // Waves: evaluate every open node in parallel, then link them in node order. A wave index is
  // the smallest step count at which any ascent reaches the node, so cap waves suffice.
  Index begin = 0;
  for (int wave = 2; begin < nodes.size() && wave <= cap; ++wave) {
    const Index end = nodes.size();
    parallelFor(static_cast<int64_t>(begin), static_cast<int64_t>(end), 32, [&](int64_t nb, int64_t ne) {
      Scratch s;
      for (int64_t n = nb; n < ne; ++n) {
        Node& node = nodes[at(n)];
        if (!meanFlat(p, node.x, node.y, s, node.mx, node.my)) node.kind = kNoWeight;
        else node.kind = sq(node.mx - node.x) + sq(node.my - node.y) < tol2 ? kConverged : kMoving;
      }
    });
    out.windowSums += static_cast<int64_t>(end - begin);
    for (Index n = begin; n < end; ++n)
      if (nodes[n].kind == kMoving && wave < cap) {
        const int32_t next = nodeAt(nodes[n].mx, nodes[n].my);
        nodes[n].next = next;
      }
    begin = end;
  }
  // Each ascent follows the links, counting steps as the plain loop does.
  for (Index k = 0; k < dataBins.size(); ++k) {
    if (start[k] < 0) continue;
    int32_t n = start[k];
    for (int c = 2;; ++c) {
      const Node& node = nodes[at(n)];
      LHVIS_ASSERT(node.kind != kOpen, "ascent of bin {} reached an unevaluated node at step {}", dataBins[k], c);
      if (node.kind == kNoWeight) {
        out.mode[k] = {node.x, node.y};
        break;
      }
      if (node.kind == kConverged || c == cap) {
        out.mode[k] = {node.mx, node.my};
        break;
      }
      n = node.next;
    }
  }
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
  if (!positive(o.bandwidth)) throw InputError("bandwidth", fmt::format("{} must be > 0", o.bandwidth));
  if (!positive(o.convergenceTolerance))
    throw InputError("convergence tolerance", fmt::format("{} must be > 0", o.convergenceTolerance));
  if (o.maxIterations < 1) throw InputError("iteration cap", fmt::format("{} must be >= 1", o.maxIterations));
  if (!nonNegative(o.modeMergeDistance)) throw InputError("mode merge distance", fmt::format("{} must be >= 0", o.modeMergeDistance));
  if (!nonNegative(o.minClusterSide)) throw InputError("minimum cluster side", fmt::format("{} must be >= 0", o.minClusterSide));
  if (!nonNegative(o.minClusterWeight))
    throw InputError("minimum cluster weight", fmt::format("{} must be >= 0", o.minClusterWeight));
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
  std::vector<BinPoint> unique = binMode;
  std::sort(unique.begin(), unique.end(), byXThenY);
  unique.erase(std::unique(unique.begin(), unique.end()), unique.end());
  const auto u = static_cast<int>(unique.size());
  result.stats.terminals = u;
  std::vector<int> dataUnique(dataBins.size());
  for (Index k = 0; k < dataBins.size(); ++k)
    dataUnique[k] = static_cast<int>(std::lower_bound(unique.begin(), unique.end(), binMode[k], byXThenY) - unique.begin());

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
  const double minSide = lengthInBins(options.minClusterSide, options.lengthUnit, grid);
  auto isSmall = [&](const Group& g) { return std::min(g.box.sizeX(), g.box.sizeY()) < minSide || g.weight < options.minClusterWeight; };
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
