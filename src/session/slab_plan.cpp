// The slabs' plan (planSlabs) and the in-core estimates beside it (streamed_analysis.hpp): how much
// memory an analysis takes, in slabs or whole.
#include <algorithm>

#include <fmt/format.h>

#include "analysis/edge_width.hpp"
#include "analysis/thin_layer_hints.hpp"
#include "core/error.hpp"
#include "session/streamed_analysis.hpp"

namespace lhvis {

namespace {

// Bytes of the largest slab's buffers for core sizes (cz slices, cy rows).
struct Budget {
  const Geometry& g;
  std::size_t typeBytes;
  int64_t hz, hy;
  bool lh, gm, gzipFields, wideType;
  uint64_t histogramBytes;
  bool despike = false;  // AnalysisOptions::despike: a despiked copy of each band's window

  uint64_t bytes(int64_t cz, int64_t cy) const {
    const auto nx = static_cast<uint64_t>(g.dims.x), ny = static_cast<uint64_t>(g.dims.y);
    const uint64_t wz = static_cast<uint64_t>(std::min<int64_t>(g.dims.z, cz + 2 * hz));
    const uint64_t wy = static_cast<uint64_t>(std::min<int64_t>(g.dims.y, cy + 2 * hy));
    const bool banded = cy < g.dims.y;
    const uint64_t slabWindow = nx * ny * wz * typeBytes;  // the slab's volume window
    const uint64_t window = nx * wy * wz;                  // a band's window voxels
    uint64_t b = slabWindow + window * (sizeof(GradientSample) + sizeof(float));  // gradient, f''
    if (banded) b += window * typeBytes;                 // the band's copy of the volume
    if (wideType) b += window * sizeof(float);           // the tracer's float copy of 32-bit voxels
    if (despike) b += window * typeBytes;                // the despiked window
    const uint64_t core = nx * static_cast<uint64_t>(cy) * static_cast<uint64_t>(cz);
    b += core * (sizeof(LhSample) + sizeof(float) + sizeof(uint16_t) + sizeof(float));  // LH, f'', bins, |g|
    const uint64_t slabCore = nx * ny * static_cast<uint64_t>(cz);
    // Gzip fields are held in file order until their slab is complete.
    if (lh && gzipFields) b += slabCore * sizeof(LhSample);
    if (gm && gzipFields) b += slabCore * sizeof(float);
    return b + histogramBytes;
  }
};

// The process' own memory that no plan can shrink (code, libraries, the allocator's arenas).
constexpr uint64_t kBaselineBytes = uint64_t{160} << 20;

}  // namespace

uint64_t inCoreWorkingSetBytes(const Geometry& g, VoxelType type, const AnalysisOutputs& outputs, const AnalysisOptions& ao) {
  const auto n = static_cast<uint64_t>(g.dims.count());
  // The volume, the gradient texels, f'', the LH values and the labels, all held at once.
  uint64_t b = n * (voxelSize(type) + sizeof(GradientSample) + sizeof(float) + sizeof(LhSample));
  if (ao.despike > 0) b += n * voxelSize(type);  // the despiked copy
  if (outputs.needsLabels()) b += n * sizeof(uint16_t);
  return b + kBaselineBytes;
}

uint64_t inCoreRenderBytes(const Geometry& g, VoxelType type, const AnalysisOutputs& outputs, const AnalysisOptions& ao) {
  DerivativeOptions d = ao.lh.derivatives;
  if (d.units == KernelUnits::Millimetres) d.units = KernelUnits::Auto;  // narrows on unequal spacing alike
  const uint64_t shading = needsEdgeWidths(d, g.spacing) ? static_cast<uint64_t>(g.dims.count()) * sizeof(GradientSample) : 0;
  return inCoreWorkingSetBytes(g, type, outputs, ao) + shading;
}

std::optional<std::string> streamingProblem(const ClassificationOptions& co) {
  if (co.splitConnected)
    return std::string("--split-connected needs the whole label map in memory (26-connected objects across "
                       "slabs are not joined): analyse without a memory limit, or without the split");
  return std::nullopt;
}

SlabPlan planSlabs(const Geometry& g, VoxelType type, const AnalysisOptions& ao, const AnalysisOutputs& outputs,
                   const StreamingOptions& so) {
  const Dims& d = g.dims;
  if (so.slabSlices < 0 || so.slabSlices > d.z)
    throw OptionError("StreamingOptions.slabSlices", fmt::format("{} must be in [0, {}] (0: from the limit)", so.slabSlices, d.z));
  if (so.bandRows < 0 || so.bandRows > d.y)
    throw OptionError("StreamingOptions.bandRows", fmt::format("{} must be in [0, {}] (0: from the limit)", so.bandRows, d.y));
  const int bins = ao.lhBins > 0 ? ao.lhBins : 1024;
  Budget budget{g,
                voxelSize(type),
                // The despike needs each voxel's neighbours: one slice and one row more.
                streamingHalo(ao.lh, g.spacing, 2) + (ao.despike > 0 ? 1 : 0),
                streamingHalo(ao.lh, g.spacing, 1) + (ao.despike > 0 ? 1 : 0),
                outputs.has(AnalysisOutput::Lh),
                outputs.has(AnalysisOutput::GradientMagnitude),
                outputs.fieldEncoding == NrrdEncoding::Gzip,
                voxelSize(type) == 4 && type != VoxelType::Float32,
                // Two histograms of uint32 and their uint64 sums; the thin-layer hints' width
                // counts per clustered cell (at the default side, 128; 4 times as many at 256).
                static_cast<uint64_t>(bins) * bins * 2 * (sizeof(uint32_t) + sizeof(uint64_t)) +
                    (ao.thinLayerHints && ao.lh.thinLayers.empty()
                         ? uint64_t{128} * 128 * (kWidthLevels + 1) * sizeof(uint64_t)
                         : 0),
                ao.despike > 0};
  auto overhead = [&](int64_t cz, int64_t cy) {
    const double wz = static_cast<double>(std::min<int64_t>(d.z, cz + 2 * budget.hz));
    const double wy = static_cast<double>(std::min<int64_t>(d.y, cy + 2 * budget.hy));
    return wz * wy / (static_cast<double>(cz) * static_cast<double>(cy));
  };
  const uint64_t limit = so.memoryLimit;
  const uint64_t room = limit > kBaselineBytes ? limit - kBaselineBytes : 0;
  int64_t bestZ = 0, bestY = 0;
  double bestCost = 0;
  auto consider = [&](int64_t cz, int64_t cy) {
    if (limit > 0 && budget.bytes(cz, cy) > room) return;
    const double cost = overhead(cz, cy);
    // Fewer, larger pieces win ties (less per-slab work); within 1% the larger slab.
    if (bestZ == 0 || cost < bestCost * 0.99 || (cost <= bestCost * 1.01 && cz * cy > bestZ * bestY)) {
      bestZ = cz, bestY = cy, bestCost = cost;
    }
  };
  const std::vector<int64_t> zs = [&] {
    std::vector<int64_t> v;
    if (so.slabSlices > 0) return std::vector<int64_t>{so.slabSlices};
    const int64_t step = std::max<int64_t>(1, d.z / 256);
    for (int64_t z = step; z < d.z; z += step) v.push_back(z);
    v.push_back(d.z);
    return v;
  }();
  const std::vector<int64_t> ys = [&] {
    if (so.bandRows > 0) return std::vector<int64_t>{so.bandRows};
    std::vector<int64_t> v;
    const int64_t step = std::max<int64_t>(1, d.y / 64);
    for (int64_t y = step; y < d.y; y += step) v.push_back(y);
    v.push_back(d.y);
    return v;
  }();
  for (int64_t cz : zs)
    for (int64_t cy : ys) consider(cz, cy);
  if (bestZ == 0) {
    uint64_t least = UINT64_MAX;
    for (int64_t cz : zs)
      for (int64_t cy : ys) least = std::min(least, budget.bytes(cz, cy));
    throw InputError("--memory-limit", fmt::format("{} MiB is too small for a {}x{}x{} volume with these options: at least "
                                                   "{} MiB are needed",
                                                   limit >> 20, d.x, d.y, d.z, (least + kBaselineBytes + (1u << 20) - 1) >> 20));
  }
  SlabPlan p;
  p.slabSlices = bestZ;
  p.bandRows = bestY;
  p.haloSlices = budget.hz;
  p.haloRows = budget.hy;
  p.slabs = (d.z + bestZ - 1) / bestZ;
  p.bands = (d.y + bestY - 1) / bestY;
  p.workingSetBytes = budget.bytes(bestZ, bestY) + kBaselineBytes;
  p.windowOverhead = overhead(bestZ, bestY);
  return p;
}

}  // namespace lhvis
