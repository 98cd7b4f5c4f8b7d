// A classification's automatic LH transfer function (thesis 4.4.5) with its opacities balanced,
// and the faint holders' label styles: what the session's frames draw a classification with.
#include <algorithm>
#include <set>
#include <vector>

#include "session/session.hpp"
#include "tf/visibility_balance.hpp"

namespace lhvis {

std::optional<LabelStyleTable> holderLabelStyles(const Classification& c, const std::set<uint16_t>& shown) {
  if (!c.labelled || !(c.split || c.holdersApart) || !(c.options.holderOpacity < 1)) return std::nullopt;
  std::optional<LabelStyleTable> table;
  for (const LabelInfo& li : c.labelInfo)
    if (li.holder && !shown.count(li.label)) {
      if (!table) table.emplace().styles.resize(c.labelInfo.size() + 1);
      table->styles[li.label].opacity = static_cast<float>(c.options.holderOpacity);
    }
  return table;
}

LhTransferFunction automaticTransferFunction(const Classification& c, const VisibilityProbe* probe) {
  LhGrid grid;
  grid.width = grid.height = c.histogram.bins;
  grid.low = grid.high = c.histogram.extent();
  std::vector<LhClusterSummary> summaries;
  for (const ClusterInfo& ci : c.clusters)
    summaries.push_back({ci.id, ci.modeLow, ci.modeHigh, ci.histogramWeight, ci.boundary, ci.name, ci.color});
  AutoLhOptions autoOptions;
  autoOptions.sizeExponent = c.options.opacitySizeExponent;
  LhTransferFunction tf = makeAutomaticLhTf(grid, c.result.binCluster, summaries, autoOptions);
  tf.histogram = c.options.mirrored ? LhHistogramKind::Mirrored : LhHistogramKind::Standard;
  if (probe && c.options.visibilityExponent > 0) {
    int32_t ids = 0;
    for (const ClusterStyle& s : tf.clusters) ids = std::max(ids, s.id + 1);
    std::vector<float> opacity(static_cast<std::size_t>(ids), 0.0f);
    std::vector<double> voxels(static_cast<std::size_t>(ids), 0.0);
    std::vector<bool> balanced(static_cast<std::size_t>(ids), false);
    for (const ClusterStyle& s : tf.clusters) {
      const auto id = static_cast<std::size_t>(s.id);
      opacity[id] = s.visible ? s.color.a : 0.0f;
      voxels[id] = s.weight.value_or(0.0);
      balanced[id] = s.visible;
    }
    VisibilityBalanceOptions bo;
    bo.exponent = c.options.visibilityExponent;
    bo.hiddenFade = c.options.fadeOccluders;
    bo.makeRoom = c.options.roomForCapped;
    bo.maxOpacity = autoOptions.boundaryOpacity;
    balanceVisibility(*probe, voxels, balanced, opacity, bo);
    for (ClusterStyle& s : tf.clusters)
      if (s.visible) s.color.a = opacity[static_cast<std::size_t>(s.id)];
  }
  return tf;
}

}  // namespace lhvis
