// Holders (issue 13; analysis/holders.hpp): which objects of a label map run through the volume,
// their split at necks, and the holders apart (classification.hpp's separateHolders).
#include "analysis/holders.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

#include <fmt/format.h>

#include "analysis/palette.hpp"
#include "core/error.hpp"
#include "core/parallel.hpp"

namespace lhvis {
namespace {

// Holders (ClassificationOptions::holderOpacity): an object that runs through the volume along an
// axis, a tube, a rod or a table:
// - it touches both faces across that axis, and its cut by each of them holds at least kHolderCut
//   of its voxels per slice on average (a prism's cut is one slice of it): an object that only
//   grazes a face, as a head does a field of view that it fills, is cut by a few voxels there;
// - its cross-section stays the same along the axis: the cuts by five slices evenly spaced across
//   it, each against the next, overlap by a Jaccard index of at least kHolderSameCut, in place or
//   with the next cut moved onto the one before by their centroids' offset (a holder that runs
//   askew: a tube tilted in the scanner, a table's fragments). A chest CT's body also runs through
//   the field of view along z, but its boundary's cross-section (skin, lungs, vessels) changes
//   from slice to slice: 0.08 on LIDC2 in place, 0.10 moved, where the container phantom's holder,
//   noisy thin walls and all, keeps 0.44, and tilted by 12 degrees 0.31 in place and 0.57 moved at
//   256 voxels a side.
constexpr double kHolderCut = 0.5, kHolderSameCut = 0.25;
// The Jaccard index of two cuts (nu x nv masks), the second moved by (du, dv) onto the first: its
// voxels moved out of the frame count as unmatched.
double jaccard(const std::vector<bool>& first, const std::vector<bool>& second, int64_t nu, int64_t nv, int64_t du, int64_t dv) {
  int64_t both = 0, either = 0;
  for (int64_t j = 0; j < nv; ++j)
    for (int64_t i = 0; i < nu; ++i) {
      const bool p = first[static_cast<std::size_t>(j * nu + i)];
      const int64_t i2 = i + du, j2 = j + dv;
      const bool q = i2 >= 0 && i2 < nu && j2 >= 0 && j2 < nv && second[static_cast<std::size_t>(j2 * nu + i2)];
      both += p && q;
      either += p || q;
      // A voxel of second that the move takes out of the frame (second's (i, j), moved to (i - du, j - dv)).
      const int64_t i0 = i - du, j0 = j - dv;
      if ((i0 < 0 || i0 >= nu || j0 < 0 || j0 >= nv) && second[static_cast<std::size_t>(j * nu + i)]) ++either;
    }
  return either > 0 ? static_cast<double>(both) / static_cast<double>(either) : 0.0;
}
// The mean position of a cut's voxels (u, v); the frame's origin for an empty cut.
std::pair<double, double> centroid(const std::vector<bool>& m, int64_t nu, int64_t nv) {
  double su = 0, sv = 0, n = 0;
  for (int64_t j = 0; j < nv; ++j)
    for (int64_t i = 0; i < nu; ++i)
      if (m[static_cast<std::size_t>(j * nu + i)]) su += static_cast<double>(i), sv += static_cast<double>(j), n += 1;
  return n > 0 ? std::pair<double, double>{su / n, sv / n} : std::pair<double, double>{0, 0};
}
// The least Jaccard index between the object's cuts by five slices evenly spaced across axis a,
// each pair's the larger of in place and moved by the centroids' offset.
double crossSectionSimilarity(const std::vector<uint16_t>& labels, const Dims& d, int a, uint16_t label) {
  const int64_t sides[3] = {d.x, d.y, d.z};
  const int u = (a + 1) % 3, v = (a + 2) % 3;
  auto cut = [&](int64_t at) {
    std::vector<bool> m(static_cast<std::size_t>(sides[u] * sides[v]));
    int64_t p[3];
    p[a] = at;
    for (p[v] = 0; p[v] < sides[v]; ++p[v])
      for (p[u] = 0; p[u] < sides[u]; ++p[u])
        m[static_cast<std::size_t>(p[v] * sides[u] + p[u])] = labels[static_cast<std::size_t>(d.index(p[0], p[1], p[2]))] == label;
    return m;
  };
  const int64_t nu = sides[u], nv = sides[v];
  double least = 1;
  std::vector<bool> prev = cut(0);
  std::pair<double, double> prevCentre = centroid(prev, nu, nv);
  for (int k = 1; k <= 4; ++k) {
    std::vector<bool> next = cut((sides[a] - 1) * k / 4);
    const std::pair<double, double> nextCentre = centroid(next, nu, nv);
    const int64_t du = std::lround(nextCentre.first - prevCentre.first), dv = std::lround(nextCentre.second - prevCentre.second);
    double same = jaccard(prev, next, nu, nv, 0, 0);
    if (du != 0 || dv != 0) same = std::max(same, jaccard(prev, next, nu, nv, du, dv));
    least = std::min(least, same);
    prev = std::move(next);
    prevCentre = nextCentre;
  }
  return least;
}
bool sameCrossSection(const std::vector<uint16_t>& labels, const Dims& d, int a, uint16_t label) {
  return crossSectionSimilarity(labels, d, a, label) >= kHolderSameCut;
}

}  // namespace

void markHolders(const std::vector<uint16_t>& labels, const Dims& d, std::vector<LabelInfo>& info) {
  const int64_t sides[3] = {d.x, d.y, d.z};
  for (int a = 0; a < 3; ++a) {
    if (sides[a] < 2) continue;
    // Voxels of each label in the first and in the last slice across axis a.
    std::vector<int64_t> first(info.size() + 1, 0), last(info.size() + 1, 0);
    const int u = (a + 1) % 3, v = (a + 2) % 3;
    for (int end = 0; end < 2; ++end) {
      std::vector<int64_t>& count = end == 0 ? first : last;
      int64_t p[3];
      p[a] = end == 0 ? 0 : sides[a] - 1;
      for (p[v] = 0; p[v] < sides[v]; ++p[v])
        for (p[u] = 0; p[u] < sides[u]; ++p[u]) {
          const uint16_t l = labels[static_cast<std::size_t>(d.index(p[0], p[1], p[2]))];
          if (l > 0 && l <= info.size()) ++count[l];
        }
    }
    for (LabelInfo& li : info) {
      if (li.voxels <= 0) continue;
      const double perSlice = static_cast<double>(li.voxels) / static_cast<double>(sides[a]);
      if (first[li.label] >= kHolderCut * perSlice && last[li.label] >= kHolderCut * perSlice &&
          sameCrossSection(labels, d, a, li.label))
        li.holder = true;
    }
  }
}

// The objects of comp (one per component, its cluster the source label's), their counts, extents
// and which are holders.
std::vector<LabelInfo> objectsOf(const ComponentLabels& comp, const Dims& dims) {
  std::vector<LabelInfo> objects;
  for (std::size_t l = 1; l < comp.sourceLabel.size(); ++l) {
    LabelInfo li;
    li.label = static_cast<uint16_t>(l);
    li.cluster = comp.sourceLabel[l] - 1;
    objects.push_back(li);
  }
  addLabelStats(comp.labels.data(), dims, 0, dims.z, objects);
  markHolders(comp.labels, dims, objects);
  return objects;
}

// ClassificationOptions::splitHolderNecks: the boundary holders among objects (of comp) split at
// their necks one voxel thin (splitAtNecks), so that a specimen resting on its holder, their
// blurred boundaries touching, is tested apart from it. Whether any was split (objects are then
// stale).
bool splitHolderNecks(const Classification& c, ComponentLabels& comp, const std::vector<LabelInfo>& objects, const TaskContext& ctx) {
  std::vector<uint16_t> holders;
  for (const LabelInfo& o : objects)
    if (o.holder && o.cluster >= 0 && c.clusters[static_cast<std::size_t>(o.cluster)].boundary) holders.push_back(o.label);
  return splitAtNecks(comp, holders, c.options.minComponentVoxels, ctx) > 0;
}

bool mayHaveHolders(const Classification& c, const Dims& dims, const std::vector<LabelInfo>& info) {
  // A holder spans the volume along an axis, and an object lies within its cluster's extent.
  const int64_t sides[3] = {dims.x, dims.y, dims.z};
  for (std::size_t k = 0; k < c.clusters.size() && k < info.size(); ++k)
    if (c.clusters[k].boundary && info[k].voxels > 0)
      for (int a = 0; a < 3; ++a)
        if (sides[a] >= 2 && info[k].extent[2 * a] == 0 && info[k].extent[2 * a + 1] == sides[a] - 1) return true;
  return false;
}

bool separateHolders(const Classification& c, const Dims& dims, std::span<uint16_t> labels, std::vector<LabelInfo>& info,
                     const TaskContext& ctx) {
  if (!mayHaveHolders(c, dims, info)) return false;
  // The objects of every cluster (small fragments absorbed, as the split absorbs them) and which
  // of them are holders.
  ComponentOptions co;
  co.minVoxels = c.options.minComponentVoxels;
  ComponentLabels comp = splitComponents(dims, labels, co, ctx);
  std::vector<LabelInfo> objects = objectsOf(comp, dims);
  if (c.options.splitHolderNecks && splitHolderNecks(c, comp, objects, ctx)) objects = objectsOf(comp, dims);
  // Per boundary cluster, its holder objects and whether it has voxels outside them.
  const std::size_t clusters = c.clusters.size();
  std::vector<std::vector<uint16_t>> holders(clusters);
  std::vector<int64_t> held(clusters, 0);
  for (const LabelInfo& o : objects)
    if (o.holder && o.cluster >= 0 && c.clusters[static_cast<std::size_t>(o.cluster)].boundary) {
      holders[static_cast<std::size_t>(o.cluster)].push_back(o.label);
      held[static_cast<std::size_t>(o.cluster)] += o.voxels;
    }
  // Holders are drawn faint to show what they hold: where every boundary runs through the volume
  // (a stack of slabs, the junction phantom's prisms) there is nothing to show, and nothing is apart.
  int64_t free = 0;
  for (std::size_t k = 0; k < clusters; ++k)
    if (c.clusters[k].boundary) free += std::max<int64_t>(0, info[k].voxels - held[k]);
  if (free < std::max<int64_t>(1, c.options.minComponentVoxels)) return false;
  std::vector<uint16_t> newLabel(comp.sourceLabel.size(), 0);  // per object: its holder label, 0: none
  std::vector<LabelInfo> added;
  bool changed = false;
  for (std::size_t k = 0; k < clusters; ++k) {
    if (holders[k].empty()) continue;
    LabelInfo& own = info[k];
    changed = true;
    if (held[k] >= own.voxels) {  // the cluster is one holder throughout (absorbed fragments aside)
      own.holder = true;
      continue;
    }
    int n = 0;
    for (uint16_t obj : holders[k]) {
      LabelInfo li;
      li.label = static_cast<uint16_t>(info.size() + added.size() + 1);
      li.cluster = static_cast<int>(k);
      li.name = holders[k].size() == 1 ? own.name + " holder" : fmt::format("{} holder #{}", own.name, ++n);
      li.color = paletteColor(static_cast<int>(clusters + added.size() + 1));
      li.holder = true;
      newLabel[obj] = li.label;
      added.push_back(li);
    }
  }
  if (!changed) return false;
  if (info.size() + added.size() > 65535) throw Error(fmt::format("{} labels with the holders apart: more than 65535", info.size() + added.size()));
  // A voxel of a holder object takes the holder's label if it is of the holder's cluster (a
  // fragment of another cluster absorbed into the object keeps its own).
  if (!added.empty()) {
    const auto n = static_cast<int64_t>(labels.size());
    parallelFor(0, n, 1 << 16, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        const uint16_t obj = comp.labels[static_cast<std::size_t>(i)];
        const uint16_t to = newLabel[obj];
        if (to && labels[static_cast<std::size_t>(i)] == comp.sourceLabel[obj]) labels[static_cast<std::size_t>(i)] = to;
      }
    });
  }
  const LabelInfo empty;
  for (LabelInfo& li : info) li.voxels = 0, std::copy(empty.extent, empty.extent + 6, li.extent);
  for (LabelInfo& li : added) info.push_back(li);
  addLabelStats(labels.data(), dims, 0, dims.z, info);
  return true;
}

}  // namespace lhvis
