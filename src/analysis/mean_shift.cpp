// Mean shift on a weighted 2D grid (thesis 4.3).
//
// The plain method (thesis 4.3; tests/reference_mean_shift.hpp) runs Eq. 4.13 from every non-empty
// bin and sums over all bins at every step: O(bins^2 x steps). This one finds the same modes and
// clusters (tests FastMatchesReference*, LH-like histograms, 128^2 and 256^2, bandwidths 0.1 to
// 0.3: every mode within 0.05 bin of the reference's, or 0.33 where a group of fixed points
// closer than the merge distance is represented by another member; 100% of the voxels in the
// same cluster for the flat kernel, at least 99.98% for the normal one) with three changes.
//
// 1. Window sums in O(h) instead of O(bins) (mean_shift_windows.cpp).
// 2. The thesis' path memo, made exact (mean_shift_ascent.cpp).
// 3. Clusters: distinct modes closer than the merge distance are one cluster (single linkage);
//    thin and light clusters then merge (thesis 4.3, figure 4.5), sequentially, in sorted order.
//
// Determinism: the result is the same for any thread count and with or without the memo, bit for
// bit, and so are the counts in MeanShiftStats (the chunks do not depend on the thread count). It
// can differ in the last bits between compilers or flags (whether a*b + c is fused), which only
// decides the fate of bins lying on a window's circle to within rounding.
#include "analysis/mean_shift.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string>

#include <fmt/format.h>

#include "analysis/mean_shift_ascent.hpp"
#include "analysis/mean_shift_windows.hpp"
#include "core/error.hpp"
#include "core/option_check.hpp"
#include "core/union_find.hpp"

namespace lhvis {

using mean_shift_detail::AscentOutput;
using mean_shift_detail::at;
using mean_shift_detail::flatAscent;
using mean_shift_detail::Index;
using mean_shift_detail::kLatticeScale;
using mean_shift_detail::kMaxSide;
using mean_shift_detail::meanFlat;
using mean_shift_detail::meanNormalExact;
using mean_shift_detail::meanNormalLattice;
using mean_shift_detail::normalAscent;
using mean_shift_detail::PositionMemo;
using mean_shift_detail::prepare;
using mean_shift_detail::Prepared;
using mean_shift_detail::Scratch;
using mean_shift_detail::sq;

namespace {

bool byXThenY(const BinPoint& a, const BinPoint& b) { return a.x != b.x ? a.x < b.x : a.y < b.y; }
bool byYThenX(const BinPoint& a, const BinPoint& b) { return a.y != b.y ? a.y < b.y : a.x < b.x; }

void validate(const WeightedGrid2D& grid, const MeanShiftOptions& o) {
  if (grid.width < 1 || grid.height < 1 || grid.width > kMaxSide || grid.height > kMaxSide)
    throw InputError("histogram",
                     fmt::format("{}x{} bins; each side must be in [1, {}]", grid.width, grid.height, kMaxSide));
  const Index n = at(grid.width) * at(grid.height);
  if (grid.weights.size() != n)
    throw InputError("histogram", fmt::format("{} weights, but {}x{} bins need {}", grid.weights.size(), grid.width,
                                              grid.height, n));
  for (Index b = 0; b < n; ++b)
    if (!(grid.weights[b] >= 0) || !std::isfinite(grid.weights[b]))
      throw InputError("histogram", fmt::format("bin ({}, {}) has weight {}; weights must be finite and >= 0",
                                                b % at(grid.width), b / at(grid.width), grid.weights[b]));
  validate(o);
}

}  // namespace

void validate(const MeanShiftOptions& o) {
  auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  auto nonNegative = [](double v) { return std::isfinite(v) && v >= 0; };
  if (o.lengthUnit == LengthUnit::FractionOfSide)
    optcheck::real("MeanShiftOptions.bandwidth", o.bandwidth, 0, 1, "(fraction of the histogram side; or give it in bins)", true);
  else
    optcheck::real("MeanShiftOptions.bandwidth", o.bandwidth, 0, kMaxSide, "bins", true);
  if (!positive(o.convergenceTolerance))
    throw OptionError("MeanShiftOptions.convergenceTolerance", fmt::format("{} must be > 0", o.convergenceTolerance));
  if (o.maxIterations < 1)
    throw OptionError("MeanShiftOptions.maxIterations", fmt::format("{} must be >= 1", o.maxIterations));
  if (!nonNegative(o.modeMergeDistance))
    throw OptionError("MeanShiftOptions.modeMergeDistance", fmt::format("{} must be >= 0", o.modeMergeDistance));
  optcheck::real("MeanShiftOptions.minClusterSide", o.minClusterSide, 0, kMaxSide, "bins (0: off)");
  optcheck::real("MeanShiftOptions.minClusterFraction", o.minClusterFraction, 0, 1, "(fraction of the voxels)", false, true);
}

namespace {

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
  auto isSmall = [&](const Group& g) {
    return std::min(g.box.sizeX(), g.box.sizeY()) < minSide || g.weight < minWeight;
  };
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
      gt.box = {std::min(gt.box.minX, gs.box.minX), std::min(gt.box.minY, gs.box.minY),
                std::max(gt.box.maxX, gs.box.maxX), std::max(gt.box.maxY, gs.box.maxY)};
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
  for (Index k = 0; k < dataBins.size(); ++k)
    result.binCluster[at(dataBins[k])] = groupCluster[at(uniqueGroup[at(dataUnique[k])])];
  for (int a = 0; a < u; ++a)
    result.modes.push_back({{unique[at(a)].x + 0.5, unique[at(a)].y + 0.5}, groupCluster[at(uniqueGroup[at(a)])]});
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

int clusterAt(const WeightedGrid2D& grid, const MeanShiftOptions& options, const MeanShiftResult& result,
              BinPoint point) {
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
    const bool ok = options.kernel == MeanShiftKernel::Epanechnikov ? meanFlat(p, x, y, s, mx, my)
                                                                    : meanNormalExact(p, x, y, s, mx, my);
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
