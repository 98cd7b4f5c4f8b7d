// Connected components by union-find over runs: a run is a maximal stretch of equal non-zero labels
// along x in one row. Two runs of the same label in neighbouring rows are connected when their x
// ranges overlap (faces) or come within one voxel (26-connectivity: edges and corners too); runs in
// one row never touch a run of the same label, since runs are maximal. A 256^3 label volume has a
// few hundred thousand runs instead of 16.7 M voxels, so the unions are cheap.
//
// Determinism: runs are numbered in x-fastest order of their first voxel, and every union makes the
// lower run the root, so each component's root is its first run whatever order the unions come in.
// Rows are split into z slabs for the parallel unions; the links across slab borders follow
// sequentially. New labels are numbered by root, i.e. by each component's first voxel.
#include "analysis/components.hpp"

#include <algorithm>
#include <limits>
#include <numeric>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/parallel.hpp"
#include "core/union_find.hpp"

namespace lhvis {
namespace {

using Index = std::size_t;
constexpr Index at(int64_t v) { return static_cast<Index>(v); }

struct Run {
  int32_t x0, x1;  // inclusive
  uint16_t label;
};

int64_t overlap(int64_t a0, int64_t a1, int64_t b0, int64_t b1) { return std::max<int64_t>(0, std::min(a1, b1) - std::max(a0, b0) + 1); }

// The neighbouring rows (dy, dz) of a row: all eight for 26-connectivity, the four face ones for 6.
// The first half are the "backward" ones (earlier in x-fastest order), which the unions use.
struct RowOffset {
  int dy, dz;
};
constexpr RowOffset kRows26[8] = {{-1, 0}, {-1, -1}, {0, -1}, {1, -1}, {1, 0}, {1, 1}, {0, 1}, {-1, 1}};
constexpr RowOffset kRows6[4] = {{-1, 0}, {0, -1}, {1, 0}, {0, 1}};

class Runs {
 public:
  Runs(const Dims& d, std::span<const uint16_t> labels, ProgressStage& stage) : dims_(d) {
    const int64_t rows = d.y * d.z;
    start_.assign(at(rows) + 1, 0);
    constexpr int64_t kGrain = 256;
    parallelFor(0, rows, kGrain, [&](int64_t rb, int64_t re) {
      for (int64_t r = rb; r < re; ++r) {
        const uint16_t* v = labels.data() + r * d.x;
        int64_t n = 0;
        for (int64_t x = 0; x < d.x; ++x) n += v[x] != 0 && (x == 0 || v[x] != v[x - 1]);
        start_[at(r) + 1] = n;
      }
      stage.advance(static_cast<uint64_t>(re - rb));
    });
    for (int64_t r = 0; r < rows; ++r) start_[at(r) + 1] += start_[at(r)];
    if (start_.back() > std::numeric_limits<int32_t>::max())
      throw Error(fmt::format("{} runs of equal labels; at most {} are supported", start_.back(), std::numeric_limits<int32_t>::max()));
    runs_.resize(at(start_.back()));
    parallelFor(0, rows, kGrain, [&](int64_t rb, int64_t re) {
      for (int64_t r = rb; r < re; ++r) {
        const uint16_t* v = labels.data() + r * d.x;
        Index k = at(start_[at(r)]);
        for (int64_t x = 0; x < d.x;) {
          if (v[x] == 0) {
            ++x;
            continue;
          }
          int64_t e = x;
          while (e + 1 < d.x && v[e + 1] == v[x]) ++e;
          runs_[k++] = {static_cast<int32_t>(x), static_cast<int32_t>(e), v[x]};
          x = e + 1;
        }
      }
    });
  }
  int64_t count() const { return static_cast<int64_t>(runs_.size()); }
  const Run& operator[](int64_t i) const { return runs_[at(i)]; }
  const Run* data() const { return runs_.data(); }
  int64_t row(int64_t y, int64_t z) const { return y + dims_.y * z; }
  int64_t begin(int64_t r) const { return start_[at(r)]; }
  int64_t end(int64_t r) const { return start_[at(r) + 1]; }
  const Dims& dims() const { return dims_; }

 private:
  Dims dims_;
  std::vector<int64_t> start_;  // runs of row r: [start_[r], start_[r + 1])
  std::vector<Run> runs_;
};

// Unites the runs of rows ra and rb (neighbours) that have the same label and touch. `reach` is 1
// when corners and edges count (26-connectivity), 0 for faces only.
void uniteRows(const Runs& runs, int64_t ra, int64_t rb, int reach, UnionFind& uf) {
  int64_t first = runs.begin(rb);
  const int64_t je = runs.end(rb);
  for (int64_t i = runs.begin(ra); i < runs.end(ra); ++i) {
    const Run& a = runs[i];
    while (first < je && runs[first].x1 < a.x0 - reach) ++first;  // runs of rb wholly left of a
    for (int64_t j = first; j < je && runs[j].x0 <= a.x1 + reach; ++j)
      if (runs[j].label == a.label) uf.unite(static_cast<int32_t>(i), static_cast<int32_t>(j));
  }
}

}  // namespace

ComponentLabels splitComponents(const Dims& dims, std::span<const uint16_t> labels, const ComponentOptions& options,
                                const TaskContext& ctx) {
  if (dims.x < 1 || dims.y < 1 || dims.z < 1)
    throw InputError("labels", fmt::format("{}x{}x{} voxels; every side must be >= 1", dims.x, dims.y, dims.z));
  if (static_cast<int64_t>(labels.size()) != dims.count())
    throw InputError("labels", fmt::format("{} labels, but {}x{}x{} voxels need {}", labels.size(), dims.x, dims.y, dims.z, dims.count()));
  if (options.minVoxels < 0) throw InputError("minimum component size", fmt::format("{} must be >= 0", options.minVoxels));

  ProgressStage stage(ctx, "connected components", static_cast<uint64_t>(dims.y * dims.z));
  const Runs runs(dims, labels, stage);
  const int64_t n = runs.count();
  const bool full = options.connectivity == Connectivity::Full26;
  const int reach = full ? 1 : 0;
  const std::span<const RowOffset> offsets = full ? std::span<const RowOffset>(kRows26) : std::span<const RowOffset>(kRows6);
  const std::span<const RowOffset> backward = offsets.first(offsets.size() / 2);

  // Unions: z slabs in parallel (every union inside a slab touches only that slab's runs), then
  // the links from each slab's first slice to the slice before it.
  UnionFind uf(n);
  constexpr int64_t kSlab = 4;
  parallelFor(0, dims.z, kSlab, [&](int64_t zb, int64_t ze) {
    for (int64_t z = zb; z < ze; ++z)
      for (int64_t y = 0; y < dims.y; ++y)
        for (const RowOffset& o : backward) {
          const int64_t ny = y + o.dy, nz = z + o.dz;
          if (ny < 0 || ny >= dims.y || nz < zb) continue;
          uniteRows(runs, runs.row(y, z), runs.row(ny, nz), reach, uf);
        }
  });
  stage.checkCancel();
  for (int64_t z = kSlab; z < dims.z; z += kSlab)
    for (int64_t y = 0; y < dims.y; ++y)
      for (const RowOffset& o : backward) {
        const int64_t ny = y + o.dy;
        if (o.dz == 0 || ny < 0 || ny >= dims.y) continue;
        uniteRows(runs, runs.row(y, z), runs.row(ny, z - 1), reach, uf);
      }

  // Every parent is a lower run, so one ascending pass gives each run its root.
  std::vector<int32_t> root(at(n));
  std::vector<int64_t> size(at(n), 0);
  for (int64_t r = 0; r < n; ++r) {
    const int32_t p = uf.parent(static_cast<int32_t>(r));
    root[at(r)] = p == r ? static_cast<int32_t>(r) : root[at(p)];
    size[at(root[at(r)])] += runs[r].x1 - runs[r].x0 + 1;
  }
  uf = UnionFind(0);  // frees the parents: the roots are all that is needed from here on
  auto kept = [&](int32_t c) { return size[at(c)] >= options.minVoxels; };

  // Small components: their runs grouped by component, then each one's contacts with kept ones.
  std::vector<int32_t> smallRuns;
  for (int64_t r = 0; r < n; ++r)
    if (!kept(root[at(r)])) smallRuns.push_back(static_cast<int32_t>(r));
  std::stable_sort(smallRuns.begin(), smallRuns.end(), [&](int32_t a, int32_t b) { return root[at(a)] < root[at(b)]; });
  std::vector<int64_t> groupStart;
  for (Index k = 0; k < smallRuns.size(); ++k)
    if (k == 0 || root[at(smallRuns[k])] != root[at(smallRuns[k - 1])]) groupStart.push_back(static_cast<int64_t>(k));
  groupStart.push_back(static_cast<int64_t>(smallRuns.size()));
  const auto groups = static_cast<int64_t>(groupStart.size()) - 1;
  std::vector<int32_t> absorbInto(at(std::max<int64_t>(groups, 0)), -1);
  parallelFor(0, groups, 64, [&](int64_t gb, int64_t ge) {
    std::vector<std::pair<int32_t, int64_t>> contacts;
    for (int64_t g = gb; g < ge; ++g) {
      contacts.clear();
      auto add = [&](int32_t other, int64_t count) {
        if (count <= 0 || !kept(root[at(other)])) return;
        const int32_t c = root[at(other)];
        auto it = std::find_if(contacts.begin(), contacts.end(), [&](const auto& e) { return e.first == c; });
        if (it == contacts.end()) contacts.emplace_back(c, count);
        else it->second += count;
      };
      for (int64_t k = groupStart[at(g)]; k < groupStart[at(g) + 1]; ++k) {
        const int32_t ri = smallRuns[at(k)];
        const Run& a = runs[ri];
        // Which row is this run in? Rows are contiguous blocks of runs; search the row starts.
        int64_t lo = 0, hi = dims.y * dims.z - 1;
        while (lo < hi) {
          const int64_t mid = (lo + hi + 1) / 2;
          if (runs.begin(mid) <= ri) lo = mid;
          else hi = mid - 1;
        }
        const int64_t y = lo % dims.y, z = lo / dims.y;
        if (ri > runs.begin(lo) && runs[ri - 1].x1 + 1 == a.x0) add(ri - 1, 1);  // face contact along x
        if (ri + 1 < runs.end(lo) && runs[ri + 1].x0 == a.x1 + 1) add(ri + 1, 1);
        for (const RowOffset& o : offsets) {
          const int64_t ny = y + o.dy, nz = z + o.dz;
          if (ny < 0 || ny >= dims.y || nz < 0 || nz >= dims.z) continue;
          const int64_t nr = runs.row(ny, nz);
          const bool faceRow = std::abs(o.dy) + std::abs(o.dz) == 1;
          // First run of that row that can touch a, then along it while they still can.
          const Run* base = runs.data();
          const Run* first = std::lower_bound(base + runs.begin(nr), base + runs.end(nr), a.x0 - 1,
                                              [](const Run& b, int64_t x) { return b.x1 < x; });
          for (int64_t j = first - base; j < runs.end(nr) && runs[j].x0 <= a.x1 + 1; ++j) {
            const Run& b = runs[j];
            int64_t pairs = overlap(a.x0, a.x1, b.x0, b.x1);  // the voxel straight across
            if (full) pairs += overlap(a.x0, a.x1, b.x0 + 1, b.x1 + 1) + overlap(a.x0, a.x1, b.x0 - 1, b.x1 - 1);
            else if (!faceRow) pairs = 0;
            add(static_cast<int32_t>(j), pairs);
          }
        }
      }
      int32_t best = -1;
      int64_t bestCount = 0;
      for (const auto& [c, count] : contacts)
        if (count > bestCount || (count == bestCount && c < best)) {
          best = c;
          bestCount = count;
        }
      absorbInto[at(g)] = best;
    }
  });
  stage.checkCancel();

  // New labels by root order (each component's first voxel); absorbed roots take their target's.
  ComponentLabels out;
  out.dims = dims;
  out.sourceLabel.push_back(0);
  std::vector<uint16_t> finalOfRoot(at(n), 0);
  for (int64_t r = 0; r < n; ++r) {
    if (root[at(r)] != r || !kept(static_cast<int32_t>(r))) continue;
    if (out.sourceLabel.size() > std::numeric_limits<uint16_t>::max())
      throw Error(fmt::format("more than {} connected components of at least {} voxels; raise the minimum size",
                              std::numeric_limits<uint16_t>::max(), options.minVoxels));
    finalOfRoot[at(r)] = static_cast<uint16_t>(out.sourceLabel.size());
    out.sourceLabel.push_back(runs[r].label);
  }
  for (int64_t g = 0; g < groups; ++g) {
    const int32_t c = root[at(smallRuns[at(groupStart[at(g)])])];
    finalOfRoot[at(c)] = absorbInto[at(g)] >= 0 ? finalOfRoot[at(absorbInto[at(g)])] : 0;
  }
  out.voxelCount.assign(out.sourceLabel.size(), 0);
  out.labels.assign(labels.size(), 0);
  for (int64_t r = 0; r < n; ++r) out.voxelCount[finalOfRoot[at(root[at(r)])]] += runs[r].x1 - runs[r].x0 + 1;
  out.voxelCount[0] = dims.count() - std::accumulate(out.voxelCount.begin() + 1, out.voxelCount.end(), int64_t{0});
  parallelFor(0, dims.y * dims.z, 256, [&](int64_t rb, int64_t re) {
    for (int64_t row = rb; row < re; ++row)
      for (int64_t r = runs.begin(row); r < runs.end(row); ++r) {
        const uint16_t v = finalOfRoot[at(root[at(r)])];
        std::fill(out.labels.begin() + row * dims.x + runs[r].x0, out.labels.begin() + row * dims.x + runs[r].x1 + 1, v);
      }
  });
  stage.finish();
  return out;
}

int splitAtNecks(ComponentLabels& c, std::span<const uint16_t> objects, int64_t minVoxels, const TaskContext& ctx) {
  if (objects.empty()) return 0;
  const Dims d = c.dims;
  std::vector<bool> chosen(c.sourceLabel.size(), false);
  for (uint16_t o : objects)
    if (o > 0 && o < chosen.size()) chosen[o] = true;
  // The chosen components eroded by one voxel.
  std::vector<uint16_t> eroded(c.labels.size(), 0);
  parallelFor(0, d.z, 1, [&](int64_t z0, int64_t z1) {
    for (int64_t z = z0; z < z1; ++z)
      for (int64_t y = 0; y < d.y; ++y)
        for (int64_t x = 0; x < d.x; ++x) {
          const uint16_t l = c.labels[at(d.index(x, y, z))];
          if (!chosen[l]) continue;
          bool inner = true;
          for (int64_t k = std::max<int64_t>(0, z - 1); k <= std::min(d.z - 1, z + 1) && inner; ++k)
            for (int64_t j = std::max<int64_t>(0, y - 1); j <= std::min(d.y - 1, y + 1) && inner; ++j)
              for (int64_t i = std::max<int64_t>(0, x - 1); i <= std::min(d.x - 1, x + 1); ++i)
                if (c.labels[at(d.index(i, j, k))] != l) {
                  inner = false;
                  break;
                }
          if (inner) eroded[at(d.index(x, y, z))] = l;
        }
  });
  ComponentOptions co;
  co.minVoxels = minVoxels;
  const ComponentLabels pieces = splitComponents(d, eroded, co, ctx);
  // Per component, its pieces (in the order of their first voxels); the largest keeps the label.
  std::vector<std::vector<uint16_t>> piecesOf(c.sourceLabel.size());
  for (std::size_t p = 1; p < pieces.sourceLabel.size(); ++p) piecesOf[pieces.sourceLabel[p]].push_back(static_cast<uint16_t>(p));
  std::vector<uint16_t> labelOfPiece(pieces.sourceLabel.size(), 0);
  int added = 0;
  for (std::size_t o = 1; o < piecesOf.size(); ++o) {
    const std::vector<uint16_t>& ps = piecesOf[o];
    if (ps.size() < 2) continue;
    const auto keeper = *std::max_element(ps.begin(), ps.end(), [&](uint16_t a, uint16_t b) {
      return pieces.voxelCount[a] < pieces.voxelCount[b];
    });
    for (uint16_t p : ps) {
      if (p == keeper) {
        labelOfPiece[p] = static_cast<uint16_t>(o);
        continue;
      }
      if (c.sourceLabel.size() > std::numeric_limits<uint16_t>::max())
        throw Error(fmt::format("more than {} objects after splitting them at their necks", std::numeric_limits<uint16_t>::max()));
      labelOfPiece[p] = static_cast<uint16_t>(c.sourceLabel.size());
      c.sourceLabel.push_back(c.sourceLabel[o]);
      c.voxelCount.push_back(0);
      ++added;
    }
  }
  if (added == 0) return 0;
  // Breadth first from every piece of a split component at once, within its component.
  ProgressStage stage(ctx, "necks", 1);
  std::vector<uint16_t> next(c.labels.size(), 0);
  std::vector<int64_t> queue;
  for (int64_t i = 0; i < d.count(); ++i)
    if (const uint16_t p = pieces.labels[at(i)]; p && labelOfPiece[p]) {  // a piece of a split component
      next[at(i)] = labelOfPiece[p];
      queue.push_back(i);
    }
  for (std::size_t head = 0; head < queue.size(); ++head) {
    if ((head & 0xFFFFF) == 0) stage.checkCancel();
    const int64_t i = queue[head];
    const int64_t x = i % d.x, y = i / d.x % d.y, z = i / (d.x * d.y);
    const uint16_t own = c.labels[at(i)];
    for (int64_t k = std::max<int64_t>(0, z - 1); k <= std::min(d.z - 1, z + 1); ++k)
      for (int64_t j = std::max<int64_t>(0, y - 1); j <= std::min(d.y - 1, y + 1); ++j)
        for (int64_t n = std::max<int64_t>(0, x - 1); n <= std::min(d.x - 1, x + 1); ++n) {
          const int64_t q = d.index(n, j, k);
          if (c.labels[at(q)] == own && next[at(q)] == 0) {
            next[at(q)] = next[at(i)];
            queue.push_back(q);
          }
        }
  }
  for (std::size_t i = 0; i < next.size(); ++i)
    if (next[i] && next[i] != c.labels[i]) {
      --c.voxelCount[c.labels[i]];
      ++c.voxelCount[next[i]];
      c.labels[i] = next[i];
    }
  stage.advance(1);
  stage.finish();
  return added;
}

}  // namespace lhvis
