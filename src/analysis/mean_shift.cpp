// Mean shift on a weighted 2D grid (thesis 4.3).
//
// The method, and why it is exact enough:
//
// 1. The mean shift vector (Eq. 4.13) at every bin centre at once. With the bin centres on an
//    integer lattice, the window around a centre has the same shape for every centre:
//    - Epanechnikov (g = 1 inside, Eq. 4.15, 4.16): the disc is a stack of row intervals, so its
//      weighted sums (of w, w x, w y) are two prefix-sum differences per row: O(h) per centre
//      instead of O(h^2). With voxel counts as weights every prefix sum and difference is an
//      integer below 2^53, so the sums are exact: the same numbers a loop over all bins gives.
//    - Normal (Eq. 4.17, 4.18): exp(-|d|^2 / 2h^2) is separable, so the sums at all centres are
//      one convolution along x and one along y, O(w h (w + h)), with no cut-off of the tails.
// 2. The ascent on a discrete state: a state is a bin, and next(bin) is the bin that contains the
//    mean of the window at the bin's centre. next() is a pure function of the bin, so an ascent is
//    a chain of pointers that ends on a fixed point or a cycle; both are found by following the
//    pointers, and a cycle is represented by its lowest bin index. Because next() does not depend
//    on where an ascent came from, the thesis' path memo ("a path that reaches a bin whose mode is
//    known stops there") is exact here: every ascent through that bin continues identically.
// 3. The continuous finish: from each terminal bin's centre the plain continuous mean shift
//    (Eq. 4.13, exact window sums at the real position) runs until a step is shorter than the
//    convergence tolerance. So every mode is a fixed point of the continuous iteration, and an
//    ascent that starts at a terminal bin is exactly the reference ascent.
//
// The discrete steps round each position to its bin (at most half a bin per axis); the mean of a
// window of radius h >= several bins moves by much less than that when its centre moves by half a
// bin except near a density saddle, so only bins within about a bin of a basin boundary can reach
// another mode than the continuous ascent. Those bins lie in the valleys between clusters and carry
// little weight: on the LH-like test histograms the fast and the reference method agree on the
// modes to well within half a bin and on the bins of more than 99.5% of the voxels
// (tests/test_mean_shift.cpp, FastMatchesReference*).
//
// Determinism: every per-bin quantity is computed by one work item in a fixed order (rows are never
// split), pointer following is sequential, refinements are independent pure functions, and all
// merging runs sequentially in sorted order, so the result is the same for any thread count.
#include "analysis/mean_shift.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/parallel.hpp"

namespace lhvis {
namespace {

constexpr int kMaxSide = 4096;
constexpr double kNoMode = std::numeric_limits<double>::quiet_NaN();

double sq(double v) { return v * v; }

// Everything the evaluations need, derived once from the grid. Positions here are "index
// coordinates": bin (i, j)'s centre is (i, j); the public API adds 0.5.
struct Prepared {
  int w = 0, h = 0;
  MeanShiftKernel kernel = MeanShiftKernel::Epanechnikov;
  double hb = 0, h2 = 0;
  const std::vector<double>* weights = nullptr;
  std::vector<uint8_t> rowUsed;  // rows with any weight

  // Epanechnikov: per row, prefix sums of w and w * x with `pad` entries of clamped values on
  // both sides, so that an interval [x - r, x + r] needs no bounds checks: p[pad + k] = sum over
  // i < k, p[pad + k] = 0 for k < 0 and the row total for k > w.
  int radiusRows = 0;          // largest dy with dy^2 <= h^2
  std::vector<int> halfWidth;  // per |dy| <= radiusRows: largest dx with dx^2 + dy^2 <= h^2
  int pad = 0, stride = 0;
  std::vector<double> p0, p1;

  // Normal: weights transposed (column i holds its rows), w and w * x, and each column's range of
  // non-empty rows; the kernel table exp(-d^2 / 2h^2) for integer d.
  std::vector<double> wT, wxT;
  std::vector<int> colLo, colHi;
  std::vector<double> gauss;
};

// Largest integer r >= 0 with r^2 + c <= h2 (c <= h2), computed with the same comparison the
// window test uses so that the integer intervals are exactly the bins the window contains.
int largestWithin(double c, double h2) {
  auto r = static_cast<int>(std::floor(std::sqrt(std::max(0.0, h2 - c))));
  while (sq(r + 1) + c <= h2) ++r;
  while (r > 0 && sq(r) + c > h2) --r;
  return r;
}

Prepared prepare(const WeightedGrid2D& grid, MeanShiftKernel kernel, double hb) {
  Prepared p;
  p.w = grid.width;
  p.h = grid.height;
  p.kernel = kernel;
  p.hb = hb;
  p.h2 = hb * hb;
  p.weights = &grid.weights;
  const int w = p.w, h = p.h;
  const double* wt = grid.weights.data();
  p.rowUsed.assign(static_cast<std::size_t>(h), 0);
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i)
      if (wt[static_cast<std::size_t>(j) * w + i] > 0) {
        p.rowUsed[static_cast<std::size_t>(j)] = 1;
        break;
      }
  if (kernel == MeanShiftKernel::Epanechnikov) {
    p.radiusRows = largestWithin(0.0, p.h2);
    p.halfWidth.resize(static_cast<std::size_t>(p.radiusRows) + 1);
    for (int dy = 0; dy <= p.radiusRows; ++dy) p.halfWidth[static_cast<std::size_t>(dy)] = largestWithin(sq(dy), p.h2);
    p.pad = std::min(p.halfWidth[0], w) + 1;
    p.stride = w + 2 * p.pad + 1;
    p.p0.assign(static_cast<std::size_t>(p.stride) * h, 0.0);
    p.p1.assign(static_cast<std::size_t>(p.stride) * h, 0.0);
    parallelFor(0, h, 8, [&](int64_t jb, int64_t je) {
      for (int64_t j = jb; j < je; ++j) {
        double* q0 = &p.p0[static_cast<std::size_t>(j) * p.stride + p.pad];
        double* q1 = &p.p1[static_cast<std::size_t>(j) * p.stride + p.pad];
        const double* row = wt + static_cast<std::size_t>(j) * w;
        double a0 = 0, a1 = 0;
        for (int i = 0; i < w; ++i) {
          q0[i] = a0;
          q1[i] = a1;
          a0 += row[i];
          a1 += row[i] * i;
        }
        for (int k = w; k <= w + p.pad; ++k) {
          q0[k] = a0;
          q1[k] = a1;
        }
      }
    });
  } else {
    p.wT.assign(static_cast<std::size_t>(w) * h, 0.0);
    p.wxT.assign(static_cast<std::size_t>(w) * h, 0.0);
    p.colLo.assign(static_cast<std::size_t>(w), h);
    p.colHi.assign(static_cast<std::size_t>(w), -1);
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i) {
        const double v = wt[static_cast<std::size_t>(j) * w + i];
        if (v <= 0) continue;
        p.wT[static_cast<std::size_t>(i) * h + j] = v;
        p.wxT[static_cast<std::size_t>(i) * h + j] = v * i;
        p.colLo[static_cast<std::size_t>(i)] = std::min(p.colLo[static_cast<std::size_t>(i)], j);
        p.colHi[static_cast<std::size_t>(i)] = j;
      }
    const int n = std::max(w, h);
    p.gauss.resize(static_cast<std::size_t>(n));
    for (int d = 0; d < n; ++d) p.gauss[static_cast<std::size_t>(d)] = std::exp(-sq(d) / (2.0 * p.h2));
  }
  return p;
}

struct Scratch {
  std::vector<double> gx, gy, a0, a1;
};

// The weighted mean of the window at (px, py) (index coordinates): the first term of Eq. 4.13.
// False when the window holds no weight (or, for the normal kernel, all of it underflows).
bool meanAt(const Prepared& p, double px, double py, Scratch& s, double& mx, double& my) {
  double s0 = 0, sx = 0, sy = 0;
  if (p.kernel == MeanShiftKernel::Epanechnikov) {
    const int j0 = std::max(0, static_cast<int>(std::ceil(py - p.hb)));
    const int j1 = std::min(p.h - 1, static_cast<int>(std::floor(py + p.hb)));
    for (int j = j0; j <= j1; ++j) {
      if (!p.rowUsed[static_cast<std::size_t>(j)]) continue;
      const double dy = j - py, dy2 = dy * dy;
      if (dy2 > p.h2) continue;
      // The bins of row j inside the window form one interval; sqrt finds it to within one bin
      // and the window's own test (dx^2 + dy^2 <= h^2) settles its ends exactly.
      const double r = std::sqrt(p.h2 - dy2);
      auto i0 = static_cast<int>(std::ceil(px - r));
      auto i1 = static_cast<int>(std::floor(px + r));
      if (sq(i0 - px) + dy2 > p.h2) ++i0;
      else if (sq(i0 - 1 - px) + dy2 <= p.h2) --i0;
      if (sq(i1 - px) + dy2 > p.h2) --i1;
      else if (sq(i1 + 1 - px) + dy2 <= p.h2) ++i1;
      i0 = std::max(i0, 0);
      i1 = std::min(i1, p.w - 1);
      if (i0 > i1) continue;
      const std::size_t base = static_cast<std::size_t>(j) * p.stride + p.pad;
      const double d0 = p.p0[base + i1 + 1] - p.p0[base + i0];
      s0 += d0;
      sx += p.p1[base + i1 + 1] - p.p1[base + i0];
      sy += d0 * j;
    }
  } else {
    // exp(-|d|^2 / 2h^2) = exp(-dx^2 / 2h^2) exp(-dy^2 / 2h^2): the x factors weight each column,
    // which is summed per row, then the rows are weighted by the y factors.
    s.gx.resize(static_cast<std::size_t>(p.w));
    s.gy.resize(static_cast<std::size_t>(p.h));
    s.a0.assign(static_cast<std::size_t>(p.h), 0.0);
    s.a1.assign(static_cast<std::size_t>(p.h), 0.0);
    const double inv = -1.0 / (2.0 * p.h2);
    for (int i = 0; i < p.w; ++i) s.gx[static_cast<std::size_t>(i)] = std::exp(sq(i - px) * inv);
    for (int j = 0; j < p.h; ++j) s.gy[static_cast<std::size_t>(j)] = std::exp(sq(j - py) * inv);
    double* a0 = s.a0.data();
    double* a1 = s.a1.data();
    for (int i = 0; i < p.w; ++i) {
      const double g = s.gx[static_cast<std::size_t>(i)];
      const int lo = p.colLo[static_cast<std::size_t>(i)], hi = p.colHi[static_cast<std::size_t>(i)];
      if (g == 0 || lo > hi) continue;
      const double* c0 = &p.wT[static_cast<std::size_t>(i) * p.h];
      const double* c1 = &p.wxT[static_cast<std::size_t>(i) * p.h];
      for (int j = lo; j <= hi; ++j) {
        a0[j] += c0[j] * g;
        a1[j] += c1[j] * g;
      }
    }
    for (int j = 0; j < p.h; ++j) {
      const double g = s.gy[static_cast<std::size_t>(j)];
      s0 += a0[j] * g;
      sx += a1[j] * g;
      sy += a0[j] * g * j;
    }
  }
  if (!(s0 > 0)) return false;
  mx = sx / s0;
  my = sy / s0;
  return true;
}

// next() of step 2 for every bin, from the window sums at every bin centre (step 1).
// Returns per bin the next bin, or the bin itself when its window holds no weight (dead[b] = 1).
void nextBins(const Prepared& p, std::vector<int32_t>& next, std::vector<uint8_t>& dead) {
  const int w = p.w, h = p.h;
  next.resize(static_cast<std::size_t>(w) * h);
  dead.assign(static_cast<std::size_t>(w) * h, 0);
  // Work item = one row of centres, so each centre's sums are formed in one fixed order.
  auto finishRow = [&](int y, const double* s0, const double* sx, const double* sy) {
    for (int x = 0; x < w; ++x) {
      const auto b = static_cast<std::size_t>(y) * w + x;
      if (!(s0[x] > 0)) {
        next[b] = static_cast<int32_t>(b);
        dead[b] = 1;
        continue;
      }
      const int nx = std::clamp(static_cast<int>(std::floor(sx[x] / s0[x] + 0.5)), 0, w - 1);
      const int ny = std::clamp(static_cast<int>(std::floor(sy[x] / s0[x] + 0.5)), 0, h - 1);
      next[b] = ny * w + nx;
    }
  };
  if (p.kernel == MeanShiftKernel::Epanechnikov) {
    parallelFor(0, h, 2, [&](int64_t yb, int64_t ye) {
      std::vector<double> s0(static_cast<std::size_t>(w)), sx(s0.size()), sy(s0.size());
      for (auto y = static_cast<int>(yb); y < ye; ++y) {
        std::fill(s0.begin(), s0.end(), 0.0);
        std::fill(sx.begin(), sx.end(), 0.0);
        std::fill(sy.begin(), sy.end(), 0.0);
        for (int dy = -p.radiusRows; dy <= p.radiusRows; ++dy) {
          const int j = y + dy;
          if (j < 0 || j >= h || !p.rowUsed[static_cast<std::size_t>(j)]) continue;
          const int r = std::min(p.halfWidth[static_cast<std::size_t>(std::abs(dy))], p.pad - 1);
          const std::size_t base = static_cast<std::size_t>(j) * p.stride + p.pad;
          const double* lo0 = &p.p0[base - r];
          const double* hi0 = &p.p0[base + r + 1];
          const double* lo1 = &p.p1[base - r];
          const double* hi1 = &p.p1[base + r + 1];
          const double jy = j;
          double* t0 = s0.data();
          double* tx = sx.data();
          double* ty = sy.data();
          for (int x = 0; x < w; ++x) {
            const double d0 = hi0[x] - lo0[x];
            t0[x] += d0;
            tx[x] += hi1[x] - lo1[x];
            ty[x] += d0 * jy;
          }
        }
        finishRow(y, s0.data(), sx.data(), sy.data());
      }
    });
  } else {
    // Convolution along x of each used row: a0[j][x] = sum_i w(i, j) G(x - i), a1 with w * i.
    std::vector<double> a0(static_cast<std::size_t>(w) * h, 0.0), a1(a0.size(), 0.0);
    std::vector<double> gFull(static_cast<std::size_t>(2 * w - 1));
    for (int k = 0; k < 2 * w - 1; ++k) gFull[static_cast<std::size_t>(k)] = p.gauss[static_cast<std::size_t>(std::abs(k - (w - 1)))];
    const double* wt = p.weights->data();
    parallelFor(0, h, 2, [&](int64_t jb, int64_t je) {
      for (int64_t j = jb; j < je; ++j) {
        if (!p.rowUsed[static_cast<std::size_t>(j)]) continue;
        double* r0 = &a0[static_cast<std::size_t>(j) * w];
        double* r1 = &a1[static_cast<std::size_t>(j) * w];
        const double* row = wt + static_cast<std::size_t>(j) * w;
        for (int i = 0; i < w; ++i) {
          const double v = row[i];
          if (v <= 0) continue;
          const double vx = v * i;
          const double* g = &gFull[static_cast<std::size_t>(w - 1 - i)];  // g[x] = G(|x - i|)
          for (int x = 0; x < w; ++x) {
            r0[x] += v * g[x];
            r1[x] += vx * g[x];
          }
        }
      }
    });
    // Then along y for every row of centres.
    parallelFor(0, h, 2, [&](int64_t yb, int64_t ye) {
      std::vector<double> s0(static_cast<std::size_t>(w)), sx(s0.size()), sy(s0.size());
      for (auto y = static_cast<int>(yb); y < ye; ++y) {
        std::fill(s0.begin(), s0.end(), 0.0);
        std::fill(sx.begin(), sx.end(), 0.0);
        std::fill(sy.begin(), sy.end(), 0.0);
        for (int j = 0; j < h; ++j) {
          if (!p.rowUsed[static_cast<std::size_t>(j)]) continue;
          const double g = p.gauss[static_cast<std::size_t>(std::abs(j - y))];
          if (g == 0) continue;
          const double gj = g * j;
          const double* r0 = &a0[static_cast<std::size_t>(j) * w];
          const double* r1 = &a1[static_cast<std::size_t>(j) * w];
          double* t0 = s0.data();
          double* tx = sx.data();
          double* ty = sy.data();
          for (int x = 0; x < w; ++x) {
            t0[x] += g * r0[x];
            tx[x] += g * r1[x];
            ty[x] += gj * r0[x];
          }
        }
        finishRow(y, s0.data(), sx.data(), sy.data());
      }
    });
  }
}

// The terminal of bin b's chain: its fixed point, or the lowest bin of the cycle it ends in.
// `stamp` marks bins seen by this walk (value `mark`); the same answer for any walk into the chain.
int32_t walkToTerminal(const std::vector<int32_t>& next, int32_t b, std::vector<int32_t>& stamp, int32_t mark) {
  int32_t c = b;
  while (stamp[static_cast<std::size_t>(c)] != mark) {
    stamp[static_cast<std::size_t>(c)] = mark;
    c = next[static_cast<std::size_t>(c)];
  }
  int32_t lowest = c;
  for (int32_t d = next[static_cast<std::size_t>(c)]; d != c; d = next[static_cast<std::size_t>(d)]) lowest = std::min(lowest, d);
  return lowest;
}

// Terminals of every bin with the memo: a walk stops at the first bin whose terminal is known.
std::vector<int32_t> terminalsShared(const std::vector<int32_t>& next) {
  const auto n = static_cast<int32_t>(next.size());
  std::vector<int32_t> terminal(static_cast<std::size_t>(n), -1), stamp(static_cast<std::size_t>(n), -1), path;
  for (int32_t b = 0; b < n; ++b) {
    if (terminal[static_cast<std::size_t>(b)] >= 0) continue;
    path.clear();
    int32_t c = b;
    while (terminal[static_cast<std::size_t>(c)] < 0 && stamp[static_cast<std::size_t>(c)] != b) {
      stamp[static_cast<std::size_t>(c)] = b;
      path.push_back(c);
      c = next[static_cast<std::size_t>(c)];
    }
    int32_t t = terminal[static_cast<std::size_t>(c)];
    if (t < 0) {  // c lies on a cycle of this walk
      t = c;
      for (int32_t d = next[static_cast<std::size_t>(c)]; d != c; d = next[static_cast<std::size_t>(d)]) t = std::min(t, d);
    }
    for (int32_t q : path) terminal[static_cast<std::size_t>(q)] = t;
  }
  return terminal;
}

struct Refined {
  double x = kNoMode, y = kNoMode;  // index coordinates; NaN when no weight was ever in the window
  int iterations = 0;
  bool valid() const { return !std::isnan(x); }
};

// Step 3: the continuous mean shift (Eq. 4.13) from bin b's centre until a step is shorter than
// the tolerance.
Refined refine(const Prepared& p, int32_t b, double tol, int maxIterations, Scratch& s) {
  double x = b % p.w, y = b / p.w;
  Refined r;
  for (int k = 0; k < maxIterations; ++k) {
    double mx = 0, my = 0;
    if (!meanAt(p, x, y, s, mx, my)) break;
    r.iterations = k + 1;
    const double step = std::hypot(mx - x, my - y);
    x = mx;
    y = my;
    r.x = x;
    r.y = y;
    if (step < tol) break;
  }
  return r;
}

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(static_cast<std::size_t>(n)) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int a) {
    while (parent[static_cast<std::size_t>(a)] != a) a = parent[static_cast<std::size_t>(a)] = parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(a)])];
    return a;
  }
  void unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (b < a) std::swap(a, b);
    parent[static_cast<std::size_t>(b)] = a;  // the lowest index is the root, whatever the order
  }
};

bool modeLess(const BinPoint& a, const BinPoint& b) { return a.y != b.y ? a.y < b.y : a.x < b.x; }

void validate(const WeightedGrid2D& grid, const MeanShiftOptions& o) {
  if (grid.width < 1 || grid.height < 1 || grid.width > kMaxSide || grid.height > kMaxSide)
    throw InputError("histogram", fmt::format("{}x{} bins; each side must be in [1, {}]", grid.width, grid.height, kMaxSide));
  const auto n = static_cast<std::size_t>(grid.width) * static_cast<std::size_t>(grid.height);
  if (grid.weights.size() != n)
    throw InputError("histogram", fmt::format("{} weights, but {}x{} bins need {}", grid.weights.size(), grid.width, grid.height, n));
  for (std::size_t b = 0; b < n; ++b)
    if (!(grid.weights[b] >= 0) || !std::isfinite(grid.weights[b]))
      throw InputError("histogram", fmt::format("bin ({}, {}) has weight {}; weights must be finite and >= 0",
                                                b % static_cast<std::size_t>(grid.width), b / static_cast<std::size_t>(grid.width), grid.weights[b]));
  auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  auto nonNegative = [](double v) { return std::isfinite(v) && v >= 0; };
  if (!positive(o.bandwidth)) throw InputError("bandwidth", fmt::format("{} must be > 0", o.bandwidth));
  if (!positive(o.convergenceTolerance)) throw InputError("convergence tolerance", fmt::format("{} must be > 0", o.convergenceTolerance));
  if (o.maxIterations < 1) throw InputError("iteration cap", fmt::format("{} must be >= 1", o.maxIterations));
  if (!nonNegative(o.modeMergeDistance)) throw InputError("mode merge distance", fmt::format("{} must be >= 0", o.modeMergeDistance));
  if (!nonNegative(o.minClusterSide)) throw InputError("minimum cluster side", fmt::format("{} must be >= 0", o.minClusterSide));
  if (!nonNegative(o.minClusterWeight)) throw InputError("minimum cluster weight", fmt::format("{} must be >= 0", o.minClusterWeight));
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
  int target = -1;  // after merging: the group it went into, -1 while it stands
  void add(int x, int y, double v) {
    weight += v;
    ++bins;
    box.minX = std::min(box.minX, x);
    box.minY = std::min(box.minY, y);
    box.maxX = std::max(box.maxX, x);
    box.maxY = std::max(box.maxY, y);
  }
};

}  // namespace

std::string_view toString(MeanShiftKernel k) {
  return k == MeanShiftKernel::Epanechnikov ? "epanechnikov" : "normal";
}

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
  return binCluster[static_cast<std::size_t>(y) * width + x];
}

MeanShiftResult meanShift(const WeightedGrid2D& grid, const MeanShiftOptions& options) {
  validate(grid, options);
  const int w = grid.width, h = grid.height;
  const auto n = static_cast<int32_t>(w * h);
  const double hb = bandwidthInBins(options, grid);
  MeanShiftResult result;
  result.width = w;
  result.height = h;
  result.bandwidthBins = hb;
  result.binCluster.assign(static_cast<std::size_t>(n), -1);
  result.reachCluster.assign(static_cast<std::size_t>(n), -1);
  const std::vector<double>& wt = grid.weights;
  if (!std::any_of(wt.begin(), wt.end(), [](double v) { return v > 0; })) return result;

  const Prepared p = prepare(grid, options.kernel, hb);
  std::vector<int32_t> next;
  std::vector<uint8_t> dead;
  nextBins(p, next, dead);

  // Terminal of every bin; with the memo shared along chains, without it walked from each
  // non-empty bin alone (empty bins only serve reachCluster and always share).
  std::vector<int32_t> terminal = terminalsShared(next);
  std::vector<Refined> terminalMode(static_cast<std::size_t>(n));  // filled for terminals that are refined once
  std::vector<Refined> binMode;                                     // without the memo: per non-empty bin
  auto refineAll = [&](const std::vector<int32_t>& starts, std::vector<Refined>& out) {
    parallelFor(0, static_cast<int64_t>(starts.size()), 1, [&](int64_t b0, int64_t e0) {
      Scratch s;
      for (int64_t k = b0; k < e0; ++k) {
        const int32_t t = starts[static_cast<std::size_t>(k)];
        out[static_cast<std::size_t>(k)] = dead[static_cast<std::size_t>(t)] ? Refined{}
                                                                              : refine(p, t, options.convergenceTolerance, options.maxIterations, s);
      }
    });
  };
  std::vector<uint8_t> isTerminal(static_cast<std::size_t>(n), 0), usedByData(static_cast<std::size_t>(n), 0);
  for (int32_t b = 0; b < n; ++b) {
    isTerminal[static_cast<std::size_t>(terminal[static_cast<std::size_t>(b)])] = 1;
    if (wt[static_cast<std::size_t>(b)] > 0) usedByData[static_cast<std::size_t>(terminal[static_cast<std::size_t>(b)])] = 1;
  }
  std::vector<int32_t> dataBins;
  for (int32_t b = 0; b < n; ++b)
    if (wt[static_cast<std::size_t>(b)] > 0) dataBins.push_back(b);
  {
    std::vector<int32_t> starts;
    for (int32_t t = 0; t < n; ++t)
      if (isTerminal[static_cast<std::size_t>(t)] && (options.pathMemo || !usedByData[static_cast<std::size_t>(t)])) starts.push_back(t);
    std::vector<Refined> modes(starts.size());
    refineAll(starts, modes);
    for (std::size_t k = 0; k < starts.size(); ++k) terminalMode[static_cast<std::size_t>(starts[k])] = modes[k];
    for (const Refined& r : modes) result.stats.refineIterations += r.iterations;
    result.stats.refineRuns += static_cast<int64_t>(starts.size());
  }
  if (!options.pathMemo) {
    // The thesis without its memo: every non-empty bin ascends on its own to the end.
    std::vector<int32_t> own(dataBins.size()), stamp(static_cast<std::size_t>(n), -1);
    for (std::size_t k = 0; k < dataBins.size(); ++k) own[k] = walkToTerminal(next, dataBins[k], stamp, static_cast<int32_t>(k));
    binMode.resize(dataBins.size());
    refineAll(own, binMode);
    for (const Refined& r : binMode) result.stats.refineIterations += r.iterations;
    result.stats.refineRuns += static_cast<int64_t>(dataBins.size());
  }
  for (int32_t t = 0; t < n; ++t) result.stats.terminalBins += isTerminal[static_cast<std::size_t>(t)] && usedByData[static_cast<std::size_t>(t)];

  // The distinct modes of the non-empty bins, sorted by value, and each bin's mode index.
  auto modeOfData = [&](std::size_t k) -> const Refined& {
    return options.pathMemo ? terminalMode[static_cast<std::size_t>(terminal[static_cast<std::size_t>(dataBins[k])])] : binMode[k];
  };
  std::vector<BinPoint> modes;
  modes.reserve(dataBins.size());
  for (std::size_t k = 0; k < dataBins.size(); ++k) {
    const Refined& r = modeOfData(k);
    LHVIS_ASSERT(r.valid(), "bin {} has weight but no mode", dataBins[k]);
    modes.push_back({r.x, r.y});
  }
  std::vector<BinPoint> unique = modes;
  std::sort(unique.begin(), unique.end(), [](const BinPoint& a, const BinPoint& b) { return a.x != b.x ? a.x < b.x : a.y < b.y; });
  unique.erase(std::unique(unique.begin(), unique.end()), unique.end());
  auto uniqueIndex = [&](const BinPoint& m) {
    return static_cast<int>(std::lower_bound(unique.begin(), unique.end(), m, [](const BinPoint& a, const BinPoint& b) {
                              return a.x != b.x ? a.x < b.x : a.y < b.y;
                            }) - unique.begin());
  };
  const auto u = static_cast<int>(unique.size());

  // Modes closer than the merge distance are one mode (single linkage, swept along x).
  UnionFind uf(u);
  const double dm = options.modeMergeDistance;
  for (int a = 0; a < u; ++a)
    for (int b = a + 1; b < u && unique[static_cast<std::size_t>(b)].x - unique[static_cast<std::size_t>(a)].x < dm; ++b)
      if (std::hypot(unique[static_cast<std::size_t>(b)].x - unique[static_cast<std::size_t>(a)].x,
                     unique[static_cast<std::size_t>(b)].y - unique[static_cast<std::size_t>(a)].y) < dm)
        uf.unite(a, b);
  std::vector<int> uniqueGroup(static_cast<std::size_t>(u), -1);
  std::vector<Group> groups;
  for (int a = 0; a < u; ++a) {
    const int root = uf.find(a);
    if (uniqueGroup[static_cast<std::size_t>(root)] < 0) {
      uniqueGroup[static_cast<std::size_t>(root)] = static_cast<int>(groups.size());
      groups.emplace_back();
    }
    uniqueGroup[static_cast<std::size_t>(a)] = uniqueGroup[static_cast<std::size_t>(root)];
  }
  // Weights per distinct mode in bin order (the same sums with and without the memo); a group's
  // mode is its heaviest distinct mode (ties: the lower one in sort order), a real fixed point.
  std::vector<int> dataUnique(dataBins.size());
  std::vector<double> uniqueWeight(static_cast<std::size_t>(u), 0.0);
  for (std::size_t k = 0; k < dataBins.size(); ++k) {
    dataUnique[k] = uniqueIndex(modes[k]);
    uniqueWeight[static_cast<std::size_t>(dataUnique[k])] += wt[static_cast<std::size_t>(dataBins[k])];
  }
  std::vector<int> groupBest(groups.size(), -1);
  for (int a = 0; a < u; ++a) {
    int& best = groupBest[static_cast<std::size_t>(uniqueGroup[static_cast<std::size_t>(a)])];
    if (best < 0 || uniqueWeight[static_cast<std::size_t>(a)] > uniqueWeight[static_cast<std::size_t>(best)]) best = a;
  }
  for (std::size_t g = 0; g < groups.size(); ++g) groups[g].mode = unique[static_cast<std::size_t>(groupBest[g])];
  for (std::size_t k = 0; k < dataBins.size(); ++k) {
    const int32_t b = dataBins[k];
    groups[static_cast<std::size_t>(uniqueGroup[static_cast<std::size_t>(dataUnique[k])])].add(b % w, b / w, wt[static_cast<std::size_t>(b)]);
  }

  // Thin and light clusters (thesis 4.3, figure 4.5): the lightest one that has a cluster within
  // the bandwidth merges into the nearest such cluster, until none is left.
  const double minSide = lengthInBins(options.minClusterSide, options.lengthUnit, grid);
  auto isSmall = [&](const Group& g) {
    return std::min(g.box.sizeX(), g.box.sizeY()) < minSide || g.weight < options.minClusterWeight;
  };
  auto groupLess = [&](int a, int b) {  // lighter first, ties by mode
    const Group &ga = groups[static_cast<std::size_t>(a)], &gb = groups[static_cast<std::size_t>(b)];
    return ga.weight != gb.weight ? ga.weight < gb.weight : modeLess(ga.mode, gb.mode);
  };
  for (bool merged = true; merged;) {
    merged = false;
    std::vector<int> small;
    for (int g = 0; g < static_cast<int>(groups.size()); ++g)
      if (groups[static_cast<std::size_t>(g)].target < 0 && isSmall(groups[static_cast<std::size_t>(g)])) small.push_back(g);
    std::sort(small.begin(), small.end(), groupLess);
    for (int s : small) {
      Group& gs = groups[static_cast<std::size_t>(s)];
      int best = -1;
      double bestDist = 0;
      for (int g = 0; g < static_cast<int>(groups.size()); ++g) {
        const Group& gg = groups[static_cast<std::size_t>(g)];
        if (g == s || gg.target >= 0) continue;
        const double d = std::hypot(gg.mode.x - gs.mode.x, gg.mode.y - gs.mode.y);
        if (d > hb) continue;
        if (best < 0 || d < bestDist || (d == bestDist && groupLess(best, g))) {
          best = g;
          bestDist = d;
        }
      }
      if (best < 0) continue;
      Group& gt = groups[static_cast<std::size_t>(best)];
      gt.weight += gs.weight;
      gt.bins += gs.bins;
      gt.box = {std::min(gt.box.minX, gs.box.minX), std::min(gt.box.minY, gs.box.minY), std::max(gt.box.maxX, gs.box.maxX),
                std::max(gt.box.maxY, gs.box.maxY)};
      gs.target = best;
      merged = true;
      break;  // boxes and weights changed: look again from the lightest
    }
  }
  auto standing = [&](int g) {
    while (groups[static_cast<std::size_t>(g)].target >= 0) g = groups[static_cast<std::size_t>(g)].target;
    return g;
  };

  // Final order: heavier first, ties by mode (y, then x).
  std::vector<int> order;
  for (int g = 0; g < static_cast<int>(groups.size()); ++g)
    if (groups[static_cast<std::size_t>(g)].target < 0) order.push_back(g);
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    const Group &ga = groups[static_cast<std::size_t>(a)], &gb = groups[static_cast<std::size_t>(b)];
    return ga.weight != gb.weight ? ga.weight > gb.weight : modeLess(ga.mode, gb.mode);
  });
  std::vector<int> groupCluster(groups.size(), -1);
  for (std::size_t c = 0; c < order.size(); ++c) {
    const Group& g = groups[static_cast<std::size_t>(order[c])];
    groupCluster[static_cast<std::size_t>(order[c])] = static_cast<int>(c);
    MeanShiftCluster mc;
    mc.id = static_cast<int>(c);
    mc.mode = {g.mode.x + 0.5, g.mode.y + 0.5};
    mc.weight = g.weight;
    mc.binCount = g.bins;
    mc.box = g.box;
    mc.color = paletteColor(mc.id);
    result.clusters.push_back(mc);
  }
  for (std::size_t g = 0; g < groups.size(); ++g) groupCluster[g] = groupCluster[static_cast<std::size_t>(standing(static_cast<int>(g)))];
  for (std::size_t k = 0; k < dataBins.size(); ++k)
    result.binCluster[static_cast<std::size_t>(dataBins[k])] =
        groupCluster[static_cast<std::size_t>(uniqueGroup[static_cast<std::size_t>(dataUnique[k])])];

  // Every bin's reach: through its terminal's mode. A terminal of data bins has a distinct mode of
  // its own; one reached only from empty bins joins the cluster of the nearest distinct mode closer
  // than the merge distance, as any other mode would.
  std::vector<int32_t> terminalCluster(static_cast<std::size_t>(n), -1);
  for (int32_t t = 0; t < n; ++t) {
    if (!isTerminal[static_cast<std::size_t>(t)]) continue;
    const Refined& r = terminalMode[static_cast<std::size_t>(t)];
    if (usedByData[static_cast<std::size_t>(t)] && !options.pathMemo) continue;  // set below from the bins
    if (!r.valid()) continue;
    const BinPoint m{r.x, r.y};
    int best = -1;
    double bestDist = dm;
    for (int a = 0; a < u; ++a) {
      const double d = std::hypot(unique[static_cast<std::size_t>(a)].x - m.x, unique[static_cast<std::size_t>(a)].y - m.y);
      if (d == 0 || d < bestDist) {
        best = a;
        bestDist = d;
        if (d == 0) break;
      }
    }
    if (best >= 0) terminalCluster[static_cast<std::size_t>(t)] = groupCluster[static_cast<std::size_t>(uniqueGroup[static_cast<std::size_t>(best)])];
  }
  if (!options.pathMemo)  // a data terminal's mode is the mode of every bin that reaches it
    for (std::size_t k = 0; k < dataBins.size(); ++k)
      terminalCluster[static_cast<std::size_t>(terminal[static_cast<std::size_t>(dataBins[k])])] = result.binCluster[static_cast<std::size_t>(dataBins[k])];
  for (int32_t b = 0; b < n; ++b) result.reachCluster[static_cast<std::size_t>(b)] = terminalCluster[static_cast<std::size_t>(terminal[static_cast<std::size_t>(b)])];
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
  if (result.clusters.empty()) return -1;
  // One exact step from the point itself (the thesis' single-point ascent), then on along the
  // bins' chains, whose ends reachCluster holds.
  const Prepared p = prepare(grid, options.kernel, result.bandwidthBins);
  Scratch s;
  double mx = 0, my = 0;
  if (!meanAt(p, point.x - 0.5, point.y - 0.5, s, mx, my)) return -1;
  const int bx = std::clamp(static_cast<int>(std::floor(mx + 0.5)), 0, grid.width - 1);
  const int by = std::clamp(static_cast<int>(std::floor(my + 0.5)), 0, grid.height - 1);
  return result.reachCluster[static_cast<std::size_t>(by) * grid.width + bx];
}

}  // namespace lhvis
