#include "analysis/classification.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

#include <fmt/format.h>

#include "analysis/holders.hpp"
#include "core/memory.hpp"
#include "core/option_check.hpp"
#include "core/parallel.hpp"

namespace lhvis {

WeightedGrid2D toGrid(const LhHistogram& h) {
  WeightedGrid2D g;
  g.width = g.height = h.bins;
  g.weights.assign(h.counts.begin(), h.counts.end());
  return g;
}

ClassificationOptions thesisClassificationOptions() {
  ClassificationOptions o;
  o.visibilityExponent = 0;
  o.holdersApart = false;
  o.reclaimBoundaryBins = false;
  o.recoverBoundaries = false;
  o.splitHolderNecks = false;
  o.mergeMisplacedModes = false;
  o.foldMaterialHalos = false;
  o.meanShift.modeMergeDistance = MeanShiftOptions{}.modeMergeDistance;
  return o;
}

std::string_view toString(ClassificationOptions::BoundaryWeighting w) {
  using W = ClassificationOptions::BoundaryWeighting;
  switch (w) {
    case W::None: return "none";
    case W::Sqrt: return "sqrt";
    case W::Log: return "log";
  }
  return "none";
}

std::optional<ClassificationOptions::BoundaryWeighting> parseBoundaryWeighting(std::string_view s) {
  using W = ClassificationOptions::BoundaryWeighting;
  if (s == "none") return W::None;
  if (s == "sqrt") return W::Sqrt;
  if (s == "log") return W::Log;
  return std::nullopt;
}

void validate(const ClassificationOptions& o) {
  validate(o.meanShift);
  optcheck::integer("ClassificationOptions.histogramSize", o.histogramSize, 8, 256, "bins per side");
  if (o.minComponentVoxels < 0)
    throw OptionError("ClassificationOptions.minComponentVoxels", fmt::format("{} voxels must not be negative", o.minComponentVoxels));
  if (o.stableBandwidth && o.meanShift.lengthUnit != LengthUnit::FractionOfSide)
    throw OptionError("ClassificationOptions.stableBandwidth", "chooses a fraction of the histogram side; not with a bandwidth in bins");
  optcheck::real("ClassificationOptions.holderOpacity", o.holderOpacity, 0, 1, "(factor of the opacity)");
  optcheck::real("ClassificationOptions.visibilityExponent", o.visibilityExponent, 0, 2, "(0: off)");
  optcheck::real("ClassificationOptions.opacitySizeExponent", o.opacitySizeExponent, 0, 4, "(exponent of the size ratio)");
  using W = ClassificationOptions::BoundaryWeighting;
  if (o.boundaryWeighting != W::None && o.boundaryWeighting != W::Sqrt && o.boundaryWeighting != W::Log)
    throw OptionError("ClassificationOptions.boundaryWeighting", "is not none, sqrt or log");
  if (o.boundaryWeighting != W::None && !o.separateDiagonal)
    throw OptionError("ClassificationOptions.boundaryWeighting",
                      fmt::format("{} weights the boundary part of the histogram; it needs separateDiagonal",
                                  toString(o.boundaryWeighting)));
  if (!(o.diagonalFraction >= 0 && o.diagonalFraction < 1))
    throw OptionError("ClassificationOptions.diagonalFraction", fmt::format("{} must be a fraction in [0, 1)", o.diagonalFraction));
}

namespace {

void describeClusters(Classification& c, double valueRange, double diagonalFraction) {
  for (const MeanShiftCluster& m : c.result.clusters) {
    ClusterInfo ci;
    ci.id = m.id;
    ci.label = static_cast<uint16_t>(m.id + 1);
    ci.modeBins = m.mode;
    ci.modeLow = c.histogram.intensityAt(m.mode.x);
    ci.modeHigh = c.histogram.intensityAt(m.mode.y);
    ci.histogramWeight = m.weight;
    ci.bins = m.binCount;
    ci.box = m.box;
    ci.lowMin = c.histogram.intensityAt(m.box.minX + 0.5);
    ci.lowMax = c.histogram.intensityAt(m.box.maxX + 0.5);
    ci.highMin = c.histogram.intensityAt(m.box.minY + 0.5);
    ci.highMax = c.histogram.intensityAt(m.box.maxY + 0.5);
    ci.color = m.color;
    ci.boundary = isBoundaryMode(ci.modeLow, ci.modeHigh, valueRange, diagonalFraction);
    const double lo = std::min(ci.modeLow, ci.modeHigh), hi = std::max(ci.modeLow, ci.modeHigh);
    ci.name = ci.boundary ? fmt::format("boundary {:.0f}|{:.0f}", lo, hi) : fmt::format("material {:.0f}", 0.5 * (lo + hi));
    c.clusters.push_back(ci);
  }
}

void fillLabelStats(const std::vector<uint16_t>& labels, const Dims& d, std::vector<LabelInfo>& info) {
  addLabelStats(labels.data(), d, 0, d.z, info);
}

}  // namespace

void addLabelStats(const uint16_t* labels, const Dims& d, int64_t z0, int64_t z1, std::vector<LabelInfo>& info) {
  const std::size_t n = info.size();
  std::vector<std::vector<LabelInfo>> part(static_cast<std::size_t>(chunkCount(z0, z1, 1)));
  parallelForChunks(z0, z1, 1, [&](int64_t c, int64_t zb, int64_t ze) {
    auto& local = part[static_cast<std::size_t>(c)];
    local.assign(n + 1, LabelInfo{});
    for (int64_t z = zb; z < ze; ++z)
      for (int64_t y = 0; y < d.y; ++y)
        for (int64_t x = 0; x < d.x; ++x) {
          const uint16_t l = labels[static_cast<std::size_t>(d.index(x, y, z - z0))];
          if (l == 0 || l > n) continue;
          LabelInfo& li = local[l];
          if (li.voxels++ == 0) {
            li.extent[0] = li.extent[1] = x;
            li.extent[2] = li.extent[3] = y;
            li.extent[4] = li.extent[5] = z;
          } else {
            li.extent[0] = std::min(li.extent[0], x), li.extent[1] = std::max(li.extent[1], x);
            li.extent[2] = std::min(li.extent[2], y), li.extent[3] = std::max(li.extent[3], y);
            li.extent[4] = std::min(li.extent[4], z), li.extent[5] = std::max(li.extent[5], z);
          }
        }
  });
  for (std::size_t l = 1; l <= n; ++l) {
    LabelInfo& out = info[l - 1];
    for (const auto& p : part) {
      const LabelInfo& li = p[l];
      if (!li.voxels) continue;
      if (!out.voxels) {
        std::copy(li.extent, li.extent + 6, out.extent);
      } else {
        for (int a = 0; a < 3; ++a) {
          out.extent[2 * a] = std::min(out.extent[2 * a], li.extent[2 * a]);
          out.extent[2 * a + 1] = std::max(out.extent[2 * a + 1], li.extent[2 * a + 1]);
        }
      }
      out.voxels += li.voxels;
    }
  }
}

std::vector<LabelInfo> clusterLabelInfo(const Classification& c) {
  std::vector<LabelInfo> info;
  for (const ClusterInfo& ci : c.clusters) {
    LabelInfo li;
    li.label = ci.label;
    li.cluster = ci.id;
    li.name = ci.name;
    li.color = ci.color;
    info.push_back(li);
  }
  return info;
}

namespace {

// ClassificationOptions::separateDiagonal: the part of bin (x, y) of the clustered histogram: 0 on
// the diagonal (a material, isBoundaryMode's rule at the bin centre), 1 above it (H > L), 2 below.
int partOfBin(const LhHistogram& h, int x, int y, double valueRange, double diagonalFraction) {
  const double l = h.intensityAt(x + 0.5), hi = h.intensityAt(y + 0.5);
  if (!isBoundaryMode(l, hi, valueRange, diagonalFraction)) return 0;
  return hi > l ? 1 : 2;
}

constexpr int kParts = 3;

// Modes in meanShift's order: by x, then y (stable).
void sortModes(std::vector<MeanShiftMode>& modes) {
  std::stable_sort(modes.begin(), modes.end(), [](const MeanShiftMode& a, const MeanShiftMode& b) {
    return a.position.x != b.position.x ? a.position.x < b.position.x : a.position.y < b.position.y;
  });
}

// Each bin's part (partOfBin) of a grid of h.
std::vector<int> binParts(const WeightedGrid2D& grid, const LhHistogram& h, double valueRange, double diagonalFraction) {
  std::vector<int> partOf(grid.weights.size());
  for (int y = 0; y < grid.height; ++y)
    for (int x = 0; x < grid.width; ++x)
      partOf[static_cast<std::size_t>(y) * grid.width + x] = partOfBin(h, x, y, valueRange, diagonalFraction);
  return partOf;
}

// Part p of grid: its bins' weights (a boundary part's transformed by w), every other bin 0.
WeightedGrid2D partGrid(const WeightedGrid2D& grid, const std::vector<int>& partOf, int p,
                        ClassificationOptions::BoundaryWeighting w) {
  using W = ClassificationOptions::BoundaryWeighting;
  WeightedGrid2D g;
  g.width = grid.width;
  g.height = grid.height;
  g.weights.assign(grid.weights.size(), 0.0);
  for (std::size_t b = 0; b < grid.weights.size(); ++b) {
    if (partOf[b] != p) continue;
    const double n = grid.weights[b];
    g.weights[b] = p == 0 || w == W::None ? n : w == W::Sqrt ? std::sqrt(n) : std::log1p(n);
  }
  return g;
}

// Mean shift on each part alone (the boundary parts with their weights transformed), the results
// joined into one: clusters ordered by decreasing voxel count, ties by mode (y, then x), as
// meanShift orders its own; modes sorted by (x, then y).
MeanShiftResult separatedMeanShift(const WeightedGrid2D& grid, const LhHistogram& h, double valueRange,
                                   const ClassificationOptions& o, const MeanShiftOptions& ms,
                                   std::vector<Classification::Part>* partsOut) {
  std::vector<Classification::Part> parts(kParts);
  const std::vector<int> partOf = binParts(grid, h, valueRange, o.diagonalFraction);
  for (int p = 0; p < kParts; ++p) {
    Classification::Part& part = parts[static_cast<std::size_t>(p)];
    part.grid = partGrid(grid, partOf, p, o.boundaryWeighting);
    part.result = meanShift(part.grid, ms);
  }
  // A boundary part's cluster whose mode has |H - L| below the bandwidth (in bins) is a material's
  // noise halo (interior voxels whose L and H differ by noise, just outside the diagonal band), or
  // a boundary of a contrast below the bandwidth, which mean shift on the whole histogram would not
  // resolve either: it joins the material cluster with the nearest mode.
  struct Entry {
    int part, id;
    MeanShiftCluster cluster;
    std::vector<std::pair<int, int>> members;  // (part, local id) of the clusters it holds
  };
  std::vector<Entry> all;
  std::vector<std::vector<int>> entryOf(kParts);
  for (int p = 0; p < kParts; ++p) {
    const MeanShiftResult& r = parts[static_cast<std::size_t>(p)].result;
    std::vector<double> voxels(r.clusters.size(), 0.0);
    for (std::size_t b = 0; b < r.binCluster.size(); ++b)
      if (r.binCluster[b] >= 0) voxels[static_cast<std::size_t>(r.binCluster[b])] += grid.weights[b];
    entryOf[static_cast<std::size_t>(p)].assign(r.clusters.size(), -1);
    for (const MeanShiftCluster& m : r.clusters) {
      int into = -1;
      if (p > 0 && std::abs(m.mode.y - m.mode.x) < r.bandwidthBins) {
        double best = 0;
        for (const MeanShiftCluster& mat : parts[0].result.clusters) {
          const double dx = mat.mode.x - m.mode.x, dy = mat.mode.y - m.mode.y, d = dx * dx + dy * dy;
          if (into < 0 || d < best) into = entryOf[0][static_cast<std::size_t>(mat.id)], best = d;
        }
      }
      if (into >= 0) {
        Entry& e = all[static_cast<std::size_t>(into)];
        e.cluster.weight += voxels[static_cast<std::size_t>(m.id)];
        e.cluster.binCount += m.binCount;
        e.cluster.box.minX = std::min(e.cluster.box.minX, m.box.minX), e.cluster.box.maxX = std::max(e.cluster.box.maxX, m.box.maxX);
        e.cluster.box.minY = std::min(e.cluster.box.minY, m.box.minY), e.cluster.box.maxY = std::max(e.cluster.box.maxY, m.box.maxY);
        e.members.push_back({p, m.id});
        entryOf[static_cast<std::size_t>(p)][static_cast<std::size_t>(m.id)] = into;
        continue;
      }
      Entry e{p, m.id, m, {{p, m.id}}};
      e.cluster.weight = voxels[static_cast<std::size_t>(m.id)];
      entryOf[static_cast<std::size_t>(p)][static_cast<std::size_t>(m.id)] = static_cast<int>(all.size());
      all.push_back(std::move(e));
    }
  }
  std::sort(all.begin(), all.end(), [](const Entry& a, const Entry& b) {
    if (a.cluster.weight != b.cluster.weight) return a.cluster.weight > b.cluster.weight;
    if (a.cluster.mode.y != b.cluster.mode.y) return a.cluster.mode.y < b.cluster.mode.y;
    if (a.cluster.mode.x != b.cluster.mode.x) return a.cluster.mode.x < b.cluster.mode.x;
    return a.part < b.part;
  });
  MeanShiftResult out;
  out.width = grid.width;
  out.height = grid.height;
  out.bandwidthBins = parts[0].result.bandwidthBins;
  for (auto& part : parts) part.clusterId.assign(part.result.clusters.size(), -1);
  for (std::size_t i = 0; i < all.size(); ++i) {
    MeanShiftCluster m = all[i].cluster;
    m.id = static_cast<int>(i);
    m.color = paletteColor(m.id);
    out.clusters.push_back(m);
    for (const auto& [p, local] : all[i].members)
      parts[static_cast<std::size_t>(p)].clusterId[static_cast<std::size_t>(local)] = m.id;
  }
  out.binCluster.assign(grid.weights.size(), -1);
  for (std::size_t b = 0; b < grid.weights.size(); ++b) {
    const auto& part = parts[static_cast<std::size_t>(partOf[b])];
    const int32_t local = part.result.binCluster[b];
    out.binCluster[b] = local < 0 ? -1 : part.clusterId[static_cast<std::size_t>(local)];
  }
  for (const auto& part : parts) {
    for (const MeanShiftMode& md : part.result.modes)
      out.modes.push_back({md.position, md.cluster < 0 ? -1 : part.clusterId[static_cast<std::size_t>(md.cluster)]});
    out.stats.windowSums += part.result.stats.windowSums;
    out.stats.terminals += part.result.stats.terminals;
    out.stats.refineSteps += part.result.stats.refineSteps;
  }
  sortModes(out.modes);
  if (partsOut) *partsOut = std::move(parts);
  return out;
}

constexpr double kReclaimNearer = 0.5;
// ClassificationOptions::reclaimBoundaryBins: the cluster of bin (x, y) of h, mean shift's being
// `cluster`, boundary[k] whether cluster k is a boundary.
int reclaimedCluster(const LhHistogram& h, const std::vector<MeanShiftCluster>& clusters, const std::vector<bool>& boundary,
                     double valueRange, double diagonalFraction, int x, int y, int cluster) {
  if (cluster < 0 || boundary[static_cast<std::size_t>(cluster)]) return cluster;
  if (!isBoundaryMode(h.intensityAt(x + 0.5), h.intensityAt(y + 0.5), valueRange, diagonalFraction)) return cluster;
  auto distance2 = [&](const MeanShiftCluster& m) {
    const double dx = m.mode.x - (x + 0.5), dy = m.mode.y - (y + 0.5);
    return dx * dx + dy * dy;
  };
  // Squared distances: the boundary's mode must be kReclaimNearer times as near as the material's.
  double best = kReclaimNearer * kReclaimNearer * distance2(clusters[static_cast<std::size_t>(cluster)]);
  int into = cluster;
  for (const MeanShiftCluster& m : clusters)
    if (boundary[static_cast<std::size_t>(m.id)] && distance2(m) < best) best = distance2(m), into = m.id;
  return into;
}

std::vector<bool> boundaryClusters(const LhHistogram& h, const MeanShiftResult& r, double valueRange, double diagonalFraction) {
  std::vector<bool> boundary(r.clusters.size());
  for (const MeanShiftCluster& m : r.clusters)
    boundary[static_cast<std::size_t>(m.id)] =
        isBoundaryMode(h.intensityAt(m.mode.x), h.intensityAt(m.mode.y), valueRange, diagonalFraction);
  return boundary;
}

// The clusters' weights, bins and boxes from r's bins (after bins changed cluster).
void recountClusters(MeanShiftResult& r, const WeightedGrid2D& grid) {
  for (MeanShiftCluster& m : r.clusters) m.weight = 0, m.binCount = 0, m.box = {grid.width, grid.height, -1, -1};
  for (int y = 0; y < grid.height; ++y)
    for (int x = 0; x < grid.width; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * grid.width + x;
      if (r.binCluster[i] < 0) continue;
      MeanShiftCluster& m = r.clusters[static_cast<std::size_t>(r.binCluster[i])];
      m.weight += grid.weights[i];
      ++m.binCount;
      m.box = {std::min(m.box.minX, x), std::min(m.box.minY, y), std::max(m.box.maxX, x), std::max(m.box.maxY, y)};
    }
}

// Reclaims the boundary bins of r (a clustering of grid, the histogram h) and recounts the
// clusters' weights, bins and boxes.
void reclaimBoundaryBins(MeanShiftResult& r, const WeightedGrid2D& grid, const LhHistogram& h, double valueRange,
                         double diagonalFraction) {
  const std::vector<bool> boundary = boundaryClusters(h, r, valueRange, diagonalFraction);
  bool moved = false;
  for (int y = 0; y < grid.height; ++y)
    for (int x = 0; x < grid.width; ++x) {
      int32_t& b = r.binCluster[static_cast<std::size_t>(y) * grid.width + x];
      const int into = reclaimedCluster(h, r.clusters, boundary, valueRange, diagonalFraction, x, y, b);
      moved = moved || into != b;
      b = into;
    }
  if (moved) recountClusters(r, grid);
}

// ClassificationOptions::recoverBoundaries on r (mean shift on the whole grid of h): mean shift on
// each boundary part alone (above and below the diagonal), as separateDiagonal runs it; a cluster
// of a part whose mode is off the diagonal by the bandwidth or more (not a material's noise halo),
// lies in a material's basin of r and joins two of r's materials (its L and H each within
// diagonalFraction of the value range, isBoundaryMode's tolerance, of a different material's
// mode) is a boundary the material absorbed. It becomes a cluster of
// r (ids after r's, in the parts' order), with its mode, and takes its bins of the part that r gave
// to materials; bins in r's boundary clusters stay. recovered gets the parts (their clusters' ids
// in r, -1 for those not recovered), empty where nothing was recovered.
void recoverBoundaries(MeanShiftResult& r, const WeightedGrid2D& grid, const LhHistogram& h, double valueRange,
                       double diagonalFraction, const MeanShiftOptions& ms, std::vector<Classification::Part>* recovered) {
  const std::vector<int> partOf = binParts(grid, h, valueRange, diagonalFraction);
  const std::vector<bool> boundary = boundaryClusters(h, r, valueRange, diagonalFraction);
  const auto isMaterial = [&](int32_t c) { return c >= 0 && !boundary[static_cast<std::size_t>(c)]; };
  // The materials' values, and the one a value belongs to (-1: none within the tolerance). The
  // diagonal's own mean shift runs only for a candidate that got this far (most scans have none).
  std::vector<double> materialValue;
  for (const MeanShiftCluster& m : r.clusters)
    if (!boundary[static_cast<std::size_t>(m.id)]) materialValue.push_back(0.5 * (h.intensityAt(m.mode.x) + h.intensityAt(m.mode.y)));
  bool diagonalRun = false;
  const auto materialOf = [&](double v) {
    if (!diagonalRun) {
      diagonalRun = true;
      for (const MeanShiftCluster& m : meanShift(partGrid(grid, partOf, 0, ClassificationOptions::BoundaryWeighting::None), ms).clusters)
        materialValue.push_back(0.5 * (h.intensityAt(m.mode.x) + h.intensityAt(m.mode.y)));
    }
    int best = -1;
    for (std::size_t i = 0; i < materialValue.size(); ++i)
      if (std::abs(v - materialValue[i]) <= diagonalFraction * valueRange &&
          (best < 0 || std::abs(v - materialValue[i]) < std::abs(v - materialValue[static_cast<std::size_t>(best)])))
        best = static_cast<int>(i);
    return best;
  };
  std::vector<Classification::Part> parts(kParts);
  bool any = false;
  for (int p = 1; p < kParts; ++p) {
    Classification::Part& part = parts[static_cast<std::size_t>(p)];
    part.grid = partGrid(grid, partOf, p, ClassificationOptions::BoundaryWeighting::None);
    part.result = meanShift(part.grid, ms);
    part.clusterId.assign(part.result.clusters.size(), -1);
    for (const MeanShiftCluster& m : part.result.clusters) {
      if (std::abs(m.mode.y - m.mode.x) < part.result.bandwidthBins) continue;
      if (!isMaterial(clusterAt(grid, ms, r, m.mode))) continue;
      // Two different materials: the same one may be listed twice (the whole histogram's and the
      // diagonal's own mean shift), so their values must differ by more than the tolerance.
      const int a = materialOf(h.intensityAt(m.mode.x)), b = materialOf(h.intensityAt(m.mode.y));
      if (a < 0 || b < 0 ||
          std::abs(materialValue[static_cast<std::size_t>(a)] - materialValue[static_cast<std::size_t>(b)]) <= diagonalFraction * valueRange)
        continue;
      MeanShiftCluster n = m;
      n.id = static_cast<int>(r.clusters.size());
      n.color = paletteColor(n.id);
      r.clusters.push_back(n);
      r.modes.push_back({m.mode, n.id});
      part.clusterId[static_cast<std::size_t>(m.id)] = n.id;
      any = true;
    }
    for (std::size_t b = 0; b < grid.weights.size(); ++b) {
      const int32_t local = partOf[b] == p ? part.result.binCluster[b] : -1;
      if (local >= 0 && part.clusterId[static_cast<std::size_t>(local)] >= 0 && isMaterial(r.binCluster[b]))
        r.binCluster[b] = part.clusterId[static_cast<std::size_t>(local)];
    }
  }
  if (any) {
    sortModes(r.modes);
    recountClusters(r, grid);
  }
  if (recovered) *recovered = any ? std::move(parts) : std::vector<Classification::Part>{};
}

}  // namespace

std::vector<int> misplacedModeTargets(const MeanShiftResult& r, const WeightedGrid2D& grid, const std::vector<bool>& boundary) {
  const std::size_t k = r.clusters.size();
  std::vector<double> sx(k, 0.0), sy(k, 0.0), sw(k, 0.0);
  for (int y = 0; y < grid.height; ++y)
    for (int x = 0; x < grid.width; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * grid.width + x;
      const int32_t c = r.binCluster[i];
      if (c < 0) continue;
      const double w = grid.weights[i];
      sx[static_cast<std::size_t>(c)] += w * (x + 0.5), sy[static_cast<std::size_t>(c)] += w * (y + 0.5);
      sw[static_cast<std::size_t>(c)] += w;
    }
  std::vector<int> target(k);
  for (std::size_t i = 0; i < k; ++i) {
    target[i] = static_cast<int>(i);
    if (!boundary[i] || !(sw[i] > 0)) continue;
    const double cx = sx[i] / sw[i], cy = sy[i] / sw[i];
    auto distance2 = [&](const BinPoint& p) { return (p.x - cx) * (p.x - cx) + (p.y - cy) * (p.y - cy); };
    // Squared distances: the other mode must be kReclaimNearer times as near as the cluster's own.
    double best = kReclaimNearer * kReclaimNearer * distance2(r.clusters[i].mode);
    for (std::size_t j = 0; j < k; ++j)
      if (j != i && boundary[j] && distance2(r.clusters[j].mode) < best)
        best = distance2(r.clusters[j].mode), target[i] = static_cast<int>(j);
  }
  // Chains end at a cluster that stays; a cycle (two clusters' voxels at each other's modes) stays apart.
  std::vector<int> resolved(target);
  for (std::size_t i = 0; i < k; ++i) {
    int t = target[i];
    std::size_t steps = 0;
    while (target[static_cast<std::size_t>(t)] != t && steps++ <= k) t = target[static_cast<std::size_t>(t)];
    resolved[i] = target[static_cast<std::size_t>(t)] == t ? t : static_cast<int>(i);
  }
  return resolved;
}

double partitionAgreement(const std::vector<int32_t>& a, const std::vector<int32_t>& b, const std::vector<double>& weights) {
  if (a.size() != weights.size() || b.size() != weights.size())
    throw std::invalid_argument("partitionAgreement: the clusterings and the weights differ in size");
  int32_t ka = 0, kb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) ka = std::max(ka, a[i] + 1), kb = std::max(kb, b[i] + 1);
  std::vector<double> overlap(static_cast<std::size_t>(ka) * static_cast<std::size_t>(kb), 0.0);
  double total = 0;
  for (std::size_t i = 0; i < weights.size(); ++i) {
    total += weights[i];
    if (a[i] >= 0 && b[i] >= 0) overlap[static_cast<std::size_t>(a[i]) * kb + b[i]] += weights[i];
  }
  if (!(total > 0)) return 1;
  std::vector<std::size_t> order(overlap.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) { return overlap[x] > overlap[y]; });
  std::vector<bool> usedA(static_cast<std::size_t>(ka), false), usedB(static_cast<std::size_t>(kb), false);
  double matched = 0;
  for (std::size_t o : order) {
    if (!(overlap[o] > 0)) break;
    const std::size_t i = o / kb, j = o % kb;
    if (usedA[i] || usedB[j]) continue;
    usedA[i] = usedB[j] = true;
    matched += overlap[o];
  }
  return matched / total;
}

std::vector<int> materialHaloTargets(const MeanShiftResult& r, const WeightedGrid2D& grid, const LhHistogram& h,
                                     double valueRange, double diagonalFraction) {
  const std::size_t k = r.clusters.size();
  const std::vector<bool> boundary = boundaryClusters(h, r, valueRange, diagonalFraction);
  std::vector<double> sx(k, 0.0), sy(k, 0.0), sw(k, 0.0), diagonal(k, 0.0);
  for (int y = 0; y < grid.height; ++y)
    for (int x = 0; x < grid.width; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * grid.width + x;
      if (r.binCluster[i] < 0) continue;
      const auto c = static_cast<std::size_t>(r.binCluster[i]);
      const double w = grid.weights[i];
      sx[c] += w * (x + 0.5), sy[c] += w * (y + 0.5), sw[c] += w;
      if (!isBoundaryMode(h.intensityAt(x + 0.5), h.intensityAt(y + 0.5), valueRange, diagonalFraction)) diagonal[c] += w;
    }
  std::vector<int> target(k);
  for (std::size_t i = 0; i < k; ++i) {
    target[i] = static_cast<int>(i);
    if (!boundary[i] || !(sw[i] > 0) || diagonal[i] < kHaloDiagonalShare * sw[i]) continue;
    const double cx = sx[i] / sw[i], cy = sy[i] / sw[i];
    // Squared distances in bins: the material's mode within the bandwidth of the voxels' centre.
    double best = r.bandwidthBins * r.bandwidthBins;
    for (std::size_t j = 0; j < k; ++j) {
      if (boundary[j]) continue;
      const BinPoint& m = r.clusters[j].mode;
      const double d2 = (m.x - cx) * (m.x - cx) + (m.y - cy) * (m.y - cy);
      if (d2 <= best) best = d2, target[i] = static_cast<int>(j);
    }
  }
  return target;
}

namespace {

// Merges each cluster of r (a clustering of grid) into target[cluster] (itself: it stays; a target
// stays), renumbers the rest in their order and recounts them; the recovered parts' ids follow.
void mergeClusters(MeanShiftResult& r, const WeightedGrid2D& grid, const std::vector<int>& target,
                   std::vector<Classification::Part>* recovered) {
  const std::size_t k = r.clusters.size();
  std::vector<int32_t> newId(k, -1);
  std::vector<MeanShiftCluster> kept;
  for (std::size_t i = 0; i < k; ++i)
    if (target[i] == static_cast<int>(i)) {
      newId[i] = static_cast<int32_t>(kept.size());
      kept.push_back(r.clusters[i]);
      kept.back().id = newId[i];
      kept.back().color = paletteColor(newId[i]);
    }
  if (kept.size() == k) return;
  const auto remap = [&](int32_t c) { return c < 0 ? c : newId[static_cast<std::size_t>(target[static_cast<std::size_t>(c)])]; };
  for (int32_t& b : r.binCluster) b = remap(b);
  for (MeanShiftMode& m : r.modes) m.cluster = remap(m.cluster);
  if (recovered)
    for (Classification::Part& part : *recovered)
      for (int& id : part.clusterId) id = remap(id);
  r.clusters = std::move(kept);
  recountClusters(r, grid);
}

// What the options do to mean shift's clusters on the whole grid, in order: the absorbed
// boundaries recovered, the boundary bins reclaimed, the misplaced modes merged, the material halos folded (none with
// separateDiagonal). classifyHistogram and the bandwidth sweep both call it, so that the sweep
// counts the partition the classification gives.
void refineClusters(MeanShiftResult& r, const WeightedGrid2D& grid, const LhHistogram& h, double valueRange,
                    const ClassificationOptions& o, const MeanShiftOptions& ms, std::vector<Classification::Part>* recovered) {
  if (o.separateDiagonal) return;
  if (o.recoverBoundaries) recoverBoundaries(r, grid, h, valueRange, o.diagonalFraction, ms, recovered);
  if (o.reclaimBoundaryBins) reclaimBoundaryBins(r, grid, h, valueRange, o.diagonalFraction);
  if (o.mergeMisplacedModes)
    mergeClusters(r, grid, misplacedModeTargets(r, grid, boundaryClusters(h, r, valueRange, o.diagonalFraction)), recovered);
  if (o.foldMaterialHalos) mergeClusters(r, grid, materialHaloTargets(r, grid, h, valueRange, o.diagonalFraction), recovered);
}

// The clustering of the options: mean shift on the whole grid, or the parts apart.
MeanShiftResult clusterGrid(const WeightedGrid2D& grid, const LhHistogram& h, double valueRange,
                            const ClassificationOptions& o, const MeanShiftOptions& ms,
                            std::vector<Classification::Part>* parts) {
  if (!o.separateDiagonal) return meanShift(grid, ms);
  return separatedMeanShift(grid, h, valueRange, o, ms, parts);
}

// ClassificationOptions::stableBandwidth: the bandwidth whose partition survives the widest change
// of it. Kept apart from describeClusters, so that the plain path compiles as it did.
double stableBandwidth(const WeightedGrid2D& grid, const LhHistogram& histogram, double valueRange,
                       const ClassificationOptions& o) {
  // Thesis 5.1: the result depends mainly on the bandwidth; take the one whose partition survives
  // the widest change of it (from 0.05 to 0.3 of the side: the thesis' useful range and a margin).
  struct Point {
    double bandwidth;
    int clusters, boundaries;
    std::vector<int32_t> binCluster;
  };
  std::vector<Point> sweep;
  const int steps = static_cast<int>(std::floor((kStableBandwidthTo - kStableBandwidthFrom) / kStableBandwidthStep + 1e-9));
  static_assert(kStableBandwidthFrom < 0.2 && kStableBandwidthTo > 0.2);
  for (int i = 0; i <= steps; ++i) {
    MeanShiftOptions ms = o.meanShift;
    ms.bandwidth = kStableBandwidthFrom + i * kStableBandwidthStep;
    MeanShiftResult r = clusterGrid(grid, histogram, valueRange, o, ms, nullptr);
    // The partition the classification would give at this bandwidth (the reclaimed bins move bins
    // only, but the merge counts their voxels' centres).
    refineClusters(r, grid, histogram, valueRange, o, ms, nullptr);
    int boundaries = 0;
    for (const MeanShiftCluster& m : r.clusters)
      boundaries += isBoundaryMode(histogram.intensityAt(m.mode.x), histogram.intensityAt(m.mode.y), valueRange,
                                   o.diagonalFraction)
                        ? 1
                        : 0;
    sweep.push_back({ms.bandwidth, static_cast<int>(r.clusters.size()), boundaries, std::move(r.binCluster)});
  }
  // A run holds one partition: the same numbers of clusters and boundaries as its first bandwidth,
  // and its boundary bins (off the diagonal: the materials' peaks would outweigh them) put alike
  // (partitionAgreement, against the run's first, so that a run cannot drift).
  std::vector<double> offDiagonal(grid.weights.size(), 0.0);
  for (int y = 0; y < grid.height; ++y)
    for (int x = 0; x < grid.width; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * grid.width + x;
      if (isBoundaryMode(histogram.intensityAt(x + 0.5), histogram.intensityAt(y + 0.5), valueRange, o.diagonalFraction))
        offDiagonal[i] = grid.weights[i];
    }
  // Partitions with fewer than two boundaries are left out: at wide bandwidths everything merges
  // into one or two clusters, a partition that is stable and useless.
  std::size_t bestFirst = 0, bestLength = 0;
  for (std::size_t first = 0; first < sweep.size();) {
    std::size_t last = first;
    while (last + 1 < sweep.size() && sweep[last + 1].clusters == sweep[first].clusters &&
           sweep[last + 1].boundaries == sweep[first].boundaries &&
           partitionAgreement(sweep[first].binCluster, sweep[last + 1].binCluster, offDiagonal) >= kStablePartitionAgreement)
      ++last;
    if (sweep[first].boundaries >= 2 && last - first + 1 >= bestLength) bestFirst = first, bestLength = last - first + 1;
    first = last + 1;
  }
  if (bestLength == 0) {  // no such partition: the thesis' bandwidth
    bestFirst = static_cast<std::size_t>(std::lround((0.2 - kStableBandwidthFrom) / kStableBandwidthStep));
    bestLength = 1;
  }
  return sweep[bestFirst + (bestLength - 1) / 2].bandwidth;
}

}  // namespace

Classification classifyHistogram(const LhHistogram& full, double valueRange, const ClassificationOptions& o) {
  validate(o);
  Classification c;
  c.options = o;
  c.histogram = downsampleHistogram(full, std::min(o.histogramSize, full.bins));
  c.grid = toGrid(c.histogram);
  c.options.meanShift.bandwidth = o.stableBandwidth ? stableBandwidth(c.grid, c.histogram, valueRange, o) : o.meanShift.bandwidth;
  c.result = clusterGrid(c.grid, c.histogram, valueRange, c.options, c.options.meanShift, &c.parts);
  refineClusters(c.result, c.grid, c.histogram, valueRange, c.options, c.options.meanShift, &c.recovered);
  c.chosenBandwidth = c.options.meanShift.bandwidth;
  c.valueRange = valueRange;
  c.voxelCluster = nearestClusterFill(c.result.binCluster, c.histogram.bins);
  describeClusters(c, valueRange, o.diagonalFraction);
  return c;
}

std::vector<int> recoveredClusters(const Classification& c) {
  std::vector<int> ids;
  for (const Classification::Part& part : c.recovered)
    for (int id : part.clusterId)
      if (id >= 0 && std::find(ids.begin(), ids.end(), id) == ids.end()) ids.push_back(id);
  std::sort(ids.begin(), ids.end());
  return ids;
}

std::optional<double> materialBetween(const Classification& c, double low, double high) {
  const double margin = kThinLayerMargin * c.valueRange;
  std::optional<double> best;
  double weight = -1;
  for (const ClusterInfo& ci : c.clusters) {
    const double v = 0.5 * (ci.modeLow + ci.modeHigh);
    if (ci.boundary || !(v - low >= margin && high - v >= margin) || !(ci.histogramWeight > weight)) continue;
    best = v;
    weight = ci.histogramWeight;
  }
  return best;
}

std::string recoveredBoundariesNote(const Classification& c) {
  const std::vector<int> ids = recoveredClusters(c);
  if (ids.empty()) return {};
  std::string names;
  for (int id : ids) names += (names.empty() ? "" : ", ") + c.clusters[static_cast<std::size_t>(id)].name;
  return fmt::format("{} {} that materials' basins absorbed recovered by mean shift on the boundary bins alone: {} "
                     "(--no-recover-boundaries: the whole histogram's clusters alone)",
                     ids.size(), ids.size() == 1 ? "boundary" : "boundaries", names);
}

std::vector<int32_t> nearestClusterFill(const std::vector<int32_t>& binCluster, int side) {
  std::vector<int32_t> out = binCluster;
  // Breadth first from every bin with a cluster at once, in index order: deterministic.
  std::vector<int32_t> queue;
  queue.reserve(out.size());
  for (std::size_t b = 0; b < out.size(); ++b)
    if (out[b] >= 0) queue.push_back(static_cast<int32_t>(b));
  for (std::size_t q = 0; q < queue.size(); ++q) {
    const int32_t b = queue[q], x = b % side, y = b / side;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int32_t nx = x + dx, ny = y + dy;
        if ((dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= side || ny >= side) continue;
        const int32_t n = ny * side + nx;
        if (out[static_cast<std::size_t>(n)] >= 0) continue;
        out[static_cast<std::size_t>(n)] = out[static_cast<std::size_t>(b)];
        queue.push_back(n);
      }
  }
  return out;
}

void labelVoxels(Classification& c, const LhField& lh, const LhHistogram& full, const Dims& dims, const TaskContext& ctx) {
  const ClassificationOptions& o = c.options;
  if (o.mirrored && lh.secondDerivative.size() != lh.values.size())
    throw OptionError("ClassificationOptions.mirrored", "the mirrored LH values need the second directional derivative of every voxel");
  const auto n = static_cast<int64_t>(lh.values.size());
  c.labels.clear();
  resizeLarge(c.labels, static_cast<std::size_t>(n));
  c.labelInfo.clear();
  c.split = false;
  {
    // The label of every full-resolution bin pair, once (classifiedBin's rule): the voxel loop is
    // then two bin indices and one lookup.
    const int bins = full.bins;
    std::vector<uint16_t> labelOf(static_cast<std::size_t>(bins) * bins);
    for (int h = 0; h < bins; ++h)
      for (int l = 0; l < bins; ++l) {
        labelOf[static_cast<std::size_t>(h) * bins + l] =
            static_cast<uint16_t>(c.voxelCluster[static_cast<std::size_t>(clusteredBinIndex(c, full, l, h))] + 1);
      }
    const LhBinner binOf(full);
    const bool swapSides = o.mirrored;
    ProgressStage progress(ctx, "labels", static_cast<uint64_t>(n));
    parallelFor(0, n, 1 << 16, [&](int64_t b, int64_t e) {
      const std::size_t stride = static_cast<std::size_t>(bins);
      for (int64_t i = b; i < e; ++i) {
        const LhSample s = lh.values[static_cast<std::size_t>(i)];
        std::size_t l = static_cast<std::size_t>(binOf(s.low)), h = static_cast<std::size_t>(binOf(s.high));
        // Mirrored LH (thesis 4.4.2): L and H swapped where f'' > 0.
        if (swapSides && lh.secondDerivative[static_cast<std::size_t>(i)] > 0.0f) std::swap(l, h);
        c.labels[static_cast<std::size_t>(i)] = labelOf[h * stride + l];
      }
      progress.advance(static_cast<uint64_t>(e - b));
    });
    progress.finish();
  }
  if (!o.splitConnected && o.holdersApart) {
    c.labelInfo = clusterLabelInfo(c);
    fillLabelStats(c.labels, dims, c.labelInfo);
    c.holdersApart = separateHolders(c, dims, c.labels, c.labelInfo, ctx);
    c.labelled = true;
    return;
  }
  if (o.splitConnected) {
    ComponentOptions co;
    co.minVoxels = o.minComponentVoxels;
    ComponentLabels comp = splitComponents(dims, c.labels, co, ctx);
    if (o.splitHolderNecks) splitHolderNecks(c, comp, objectsOf(comp, dims), ctx);
    c.labels = std::move(comp.labels);
    c.split = true;
    // Objects of one cluster are numbered in label order: "boundary 20|100 #2".
    std::vector<int> seen(c.clusters.size(), 0);
    for (std::size_t l = 1; l < comp.sourceLabel.size(); ++l) {
      LabelInfo li;
      li.label = static_cast<uint16_t>(l);
      li.cluster = comp.sourceLabel[l] - 1;
      const ClusterInfo& ci = c.clusters[static_cast<std::size_t>(li.cluster)];
      li.name = fmt::format("{} #{}", ci.name, ++seen[static_cast<std::size_t>(li.cluster)]);
      li.color = seen[static_cast<std::size_t>(li.cluster)] == 1 ? ci.color : paletteColor(static_cast<int>(c.clusters.size() + l));
      c.labelInfo.push_back(li);
    }
  } else {
    c.labelInfo = clusterLabelInfo(c);
  }
  fillLabelStats(c.labels, dims, c.labelInfo);
  if (c.split) markHolders(c.labels, dims, c.labelInfo);
  c.labelled = true;
}

Classification classify(const LhField& lh, const LhHistogram& full, const Dims& dims, double valueRange,
                        const ClassificationOptions& o, const TaskContext& ctx) {
  Classification c = classifyHistogram(full, valueRange, o);
  labelVoxels(c, lh, full, dims, ctx);
  return c;
}

int clusterOfVoxel(const Classification& c, const LhHistogram& full, const LhTracer& tracer, const FloatField& d2,
                   int64_t i, int64_t j, int64_t k, LhTrace* trace) {
  LhTrace t = tracer.trace(i, j, k, trace != nullptr);
  LhSample s{t.low, t.high};
  if (c.options.mirrored && !d2.empty()) {
    // f'' at the voxel decides the side of the boundary (thesis 4.4.2).
    t.secondDerivative = d2[static_cast<std::size_t>(tracer.dims().index(i, j, k))];
    if (t.secondDerivative > 0) std::swap(s.low, s.high);
  }
  // The bin, then mean shift from it (thesis 4.4.5): the cluster of a non-empty bin is known;
  // clusterAt ascends from the bin centre otherwise.
  const int bl = downsampledBin(full.binOf(s.low), full.bins, c.histogram.bins);
  const int bh = downsampledBin(full.binOf(s.high), full.bins, c.histogram.bins);
  int cluster = -1;
  if (c.parts.empty()) {
    cluster = clusterAt(c.grid, c.options.meanShift, c.result, BinPoint{bl + 0.5, bh + 0.5});
    // A bin without a cluster whose ascent ends at a material: the recovered boundary whose part's
    // basin holds it, as recoverBoundaries gave the bins that have one.
    const int part = c.recovered.empty() ? 0 : partOfBin(c.histogram, bl, bh, c.valueRange, c.options.diagonalFraction);
    if (part > 0 && cluster >= 0 && !c.clusters[static_cast<std::size_t>(cluster)].boundary) {
      const Classification::Part& p = c.recovered[static_cast<std::size_t>(part)];
      const int local = clusterAt(p.grid, c.options.meanShift, p.result, BinPoint{bl + 0.5, bh + 0.5});
      if (local >= 0 && p.clusterId[static_cast<std::size_t>(local)] >= 0) cluster = p.clusterId[static_cast<std::size_t>(local)];
    }
    if (c.options.reclaimBoundaryBins)
      cluster = reclaimedCluster(c.histogram, c.result.clusters, boundaryClusters(c.histogram, c.result, c.valueRange, c.options.diagonalFraction),
                                 c.valueRange, c.options.diagonalFraction, bl, bh, cluster);
  } else {
    // separateDiagonal: mean shift within the part of the bin, as classifyHistogram ran it.
    const Classification::Part& part = c.parts[static_cast<std::size_t>(
        partOfBin(c.histogram, bl, bh, c.valueRange, c.options.diagonalFraction))];
    const int local = clusterAt(part.grid, c.options.meanShift, part.result, BinPoint{bl + 0.5, bh + 0.5});
    cluster = local < 0 ? -1 : part.clusterId[static_cast<std::size_t>(local)];
  }
  if (trace) *trace = std::move(t);
  return cluster;
}

}  // namespace lhvis
