#include "cli/classify_outputs.hpp"

#include <nlohmann/json.hpp>

#include "io/atomic_file.hpp"
#include "io/png.hpp"
#include "io/writers.hpp"
#include "tf/tf_json.hpp"

namespace lhvis::cli {
namespace fs = std::filesystem;

void addClassifyOptions(CLI::App* cmd, ClassifyCliOptions& o) {
  const std::string g = "Clustering";
  cmd->add_option("--bandwidth", o.bandwidth, "Mean shift bandwidth: fraction of the histogram side (thesis: 0.2)")
      ->group(g)
      ->capture_default_str();
  cmd->add_flag("--bandwidth-in-bins", o.bandwidthInBins, "Read --bandwidth in bins instead")->group(g);
  cmd->add_option("--kernel", o.kernel, "Mean shift kernel: epanechnikov or normal (thesis Eq. 4.15-4.18)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--min-cluster-size", o.minClusterSide,
                  "Thin clusters: merge a cluster whose bounding box is thinner than this many bins into the nearest "
                  "cluster within the bandwidth (thesis fig. 4.5; 0: off)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--min-cluster-voxels", o.minClusterVoxels,
                  "Merge clusters holding less than this fraction of the voxels into the nearest one within the bandwidth")
      ->group(g)
      ->capture_default_str();
  cmd->add_flag("--split-connected", o.splitConnected, "Give each 26-connected object of a cluster its own label")->group(g);
  cmd->add_option("--min-component-size", o.minComponentVoxels, "With --split-connected: smaller fragments join their neighbour")
      ->group(g)
      ->capture_default_str();
}

ClassificationOptions toClassificationOptions(const ClassifyCliOptions& c, bool mirrored, int64_t totalVoxels, int histogramSide) {
  ClassificationOptions o;
  const auto k = parseMeanShiftKernel(c.kernel);
  if (!k) throw InputError("--kernel " + c.kernel, "unknown mean shift kernel (epanechnikov, normal)");
  o.meanShift.kernel = *k;
  if (!(c.bandwidth > 0)) throw InputError("--bandwidth", "must be positive");
  if (!c.bandwidthInBins && c.bandwidth > 1) throw InputError("--bandwidth", "is a fraction of the histogram side: at most 1 (or use --bandwidth-in-bins)");
  o.meanShift.bandwidth = c.bandwidth;
  o.meanShift.lengthUnit = c.bandwidthInBins ? LengthUnit::Bins : LengthUnit::FractionOfSide;
  if (c.minClusterSide < 0) throw InputError("--min-cluster-size", "must not be negative");
  o.meanShift.minClusterSide = c.minClusterSide;
  if (c.minClusterVoxels < 0 || c.minClusterVoxels >= 1) throw InputError("--min-cluster-voxels", "must be a fraction in [0, 1)");
  o.meanShift.minClusterFraction = c.minClusterVoxels;
  (void)totalVoxels;
  (void)histogramSide;
  o.mirrored = mirrored;
  o.splitConnected = c.splitConnected;
  o.minComponentVoxels = c.minComponentVoxels;
  return o;
}

const LhHistogram& clusteredHistogram(const AnalysisOptions& ao, const AnalysisResult& r) {
  return ao.clusterMirrored ? r.mirroredHistogram : r.histogram;
}

Classification classifyAnalysis(const ClassifyCliOptions& o, const AnalysisOptions& ao, const Volume& v, const AnalysisResult& r,
                                const TaskContext& ctx) {
  const ClassificationOptions co = toClassificationOptions(o, ao.clusterMirrored, v.voxelCount(), r.clusterHistogram.bins);
  return classify(r.lh, clusteredHistogram(ao, r), r.clusterHistogram, v.dims(), v.range().width(), co, ctx);
}

LhTransferFunction automaticTransferFunction(const Classification& c) {
  LhGrid grid;
  grid.width = grid.height = c.histogram.bins;
  const double half = 0.5 * c.histogram.binWidth();
  grid.low = grid.high = ValueRange{c.histogram.min - half, c.histogram.max + half};
  std::vector<LhClusterSummary> summaries;
  for (const ClusterInfo& ci : c.clusters) summaries.push_back({ci.id, ci.modeLow, ci.modeHigh, ci.histogramWeight});
  AutoLhOptions ao;
  const double range = grid.low.max - grid.low.min;
  ao.diagonalFraction = range > 0 ? ClassificationOptions{}.diagonalFraction : ao.diagonalFraction;
  LhTransferFunction tf = makeAutomaticLhTf(grid, c.result.binCluster, summaries, ao);
  tf.histogram = c.mirrored ? LhHistogramKind::Mirrored : LhHistogramKind::Standard;
  // The clusters keep the colours they have in lh_clusters.png, and their names.
  for (ClusterStyle& s : tf.clusters)
    for (const ClusterInfo& ci : c.clusters)
      if (ci.id == s.id) {
        s.name = ci.name;
        s.color.r = ci.color.r / 255.0f;
        s.color.g = ci.color.g / 255.0f;
        s.color.b = ci.color.b / 255.0f;
        s.visible = ci.boundary;
      }
  return tf;
}

namespace {

std::string colorText(Rgb8 c) { return fmt::format("{:.6g} {:.6g} {:.6g}", c.r / 255.0, c.g / 255.0, c.b / 255.0); }

void writeLabels(const fs::path& dir, const Geometry& geometry, const Classification& c, const std::string& inputName) {
  NrrdArray a = nrrdArrayOf(geometry, VoxelType::UInt16, c.labels.data());
  a.content = "lhvis cluster labels of " + inputName;
  // 3D Slicer segmentation metadata (a labelmap with one layer): names, colours, label values.
  a.keyValues.push_back({"Segmentation_MasterRepresentation", "Binary labelmap"});
  a.keyValues.push_back({"Segmentation_ContainedRepresentationNames", "Binary labelmap|"});
  a.keyValues.push_back({"Segmentation_ReferenceImageExtentOffset", "0 0 0"});
  int n = 0;
  for (const LabelInfo& li : c.labelInfo) {
    if (li.voxels == 0) continue;
    const std::string p = fmt::format("Segment{}_", n++);
    a.keyValues.push_back({p + "ID", fmt::format("lhvis_{}", li.label)});
    a.keyValues.push_back({p + "Name", li.name});
    a.keyValues.push_back({p + "NameAutoGenerated", "0"});
    a.keyValues.push_back({p + "Color", colorText(li.color)});
    a.keyValues.push_back({p + "ColorAutoGenerated", "0"});
    a.keyValues.push_back({p + "LabelValue", std::to_string(li.label)});
    a.keyValues.push_back({p + "Layer", "0"});
    a.keyValues.push_back({p + "Extent", fmt::format("{} {} {} {} {} {}", li.extent[0], li.extent[1], li.extent[2], li.extent[3],
                                                     li.extent[4], li.extent[5])});
    a.keyValues.push_back({p + "Tags", "lhvis.cluster:" + std::to_string(li.cluster) + "|"});
  }
  writeNrrd(dir / "labels.nrrd", a, true);
  // The same file under the name Slicer recognizes as a segmentation.
  std::error_code ec;
  fs::remove(dir / "labels.seg.nrrd", ec);
  fs::create_hard_link(dir / "labels.nrrd", dir / "labels.seg.nrrd", ec);
  if (ec) writeNrrd(dir / "labels.seg.nrrd", a, true);
  // A colour table for loading labels.nrrd as a plain label map.
  // Slicer's discrete colour table: "index name R G B A", no spaces in names.
  std::string ctbl = fmt::format("# Color table file labels.ctbl (lhvis clusters of {})\n# {} values\n0 background 0 0 0 0\n",
                                 inputName, c.labelInfo.size() + 1);
  for (const LabelInfo& li : c.labelInfo) {
    std::string name = li.name;
    for (char& ch : name)
      if (ch == ' ') ch = '_';
      else if (ch == '|') ch = '-';
    ctbl += fmt::format("{} {} {} {} {} 255\n", li.label, name, li.color.r, li.color.g, li.color.b);
  }
  writeFileAtomically(dir / "labels.ctbl", ctbl);
}

nlohmann::ordered_json clustersJson(const Classification& c, const LhHistogram& full) {
  nlohmann::ordered_json j;
  j["format"] = "lhvis-clusters";
  j["version"] = 1;
  const MeanShiftOptions& m = c.meanShift;
  j["parameters"] = {{"kernel", std::string(toString(m.kernel))},
                     {"bandwidth", m.bandwidth},
                     {"bandwidth_unit", m.lengthUnit == LengthUnit::Bins ? "bins" : "fraction_of_side"},
                     {"bandwidth_bins", c.result.bandwidthBins},
                     {"histogram_size", c.histogram.bins},
                     {"lh_bins", full.bins},
                     {"mirrored", c.mirrored},
                     // clusters.json version 1 gives lengths in the bandwidth's unit, weights in voxels
                     {"min_cluster_side", m.lengthUnit == LengthUnit::Bins ? m.minClusterSide : m.minClusterSide / c.histogram.bins},
                     {"min_cluster_weight", m.minClusterFraction * static_cast<double>(c.histogram.total())},
                     {"mode_merge_distance", m.modeMergeDistance},
                     {"convergence_tolerance", m.convergenceTolerance},
                     {"split_connected", c.split}};
  j["histogram"] = {{"bins", c.histogram.bins}, {"first_bin_center", c.histogram.min}, {"last_bin_center", c.histogram.max}};
  j["clusters"] = nlohmann::json::array();
  for (const ClusterInfo& ci : c.clusters) {
    j["clusters"].push_back({{"id", ci.id},
                             {"label", ci.label},
                             {"name", ci.name},
                             {"kind", ci.boundary ? "boundary" : "material"},
                             {"mode", {{"low", ci.modeLow}, {"high", ci.modeHigh}}},
                             {"mode_bins", {ci.modeBins.x, ci.modeBins.y}},
                             {"voxels", static_cast<int64_t>(ci.histogramWeight)},
                             {"bins", ci.bins},
                             {"box_bins", {{"low", {ci.box.minX, ci.box.maxX}}, {"high", {ci.box.minY, ci.box.maxY}}}},
                             {"box", {{"low", {ci.lowMin, ci.lowMax}}, {"high", {ci.highMin, ci.highMax}}}},
                             {"color", {ci.color.r, ci.color.g, ci.color.b}}});
  }
  j["labels"] = nlohmann::json::array();
  for (const LabelInfo& li : c.labelInfo)
    j["labels"].push_back({{"label", li.label},
                           {"cluster", li.cluster},
                           {"name", li.name},
                           {"voxels", li.voxels},
                           {"extent", {li.extent[0], li.extent[1], li.extent[2], li.extent[3], li.extent[4], li.extent[5]}},
                           {"color", {li.color.r, li.color.g, li.color.b}}});
  return j;
}

}  // namespace

void writeClassificationOutputs(const fs::path& dir, const Geometry& geometry, const LhHistogram& full,
                                const Classification& c, const std::string& inputName) {
  const std::string name = fs::path(inputName).filename().string();
  writeFileAtomically(dir / "clusters.json", clustersJson(c, full).dump(2) + "\n");
  writeLabels(dir, geometry, c, name);
  // The full-resolution histogram with each bin in its cluster's colour (thesis figures 5.1-5.9).
  const LhHistogram& shown = full;
  HistogramImageOptions io;
  io.title = fmt::format("{}LH clusters - {} ({} clusters, bandwidth {:.3g})", c.mirrored ? "mirrored " : "", name,
                         c.clusters.size(), c.meanShift.bandwidth);
  io.overlay = [&](int l, int h) -> std::optional<Rgb8> {
    const int dl = downsampledBin(l, full.bins, c.histogram.bins), dh = downsampledBin(h, full.bins, c.histogram.bins);
    const int32_t cl = c.result.binCluster[static_cast<std::size_t>(dh * c.histogram.bins + dl)];
    if (cl < 0) return std::nullopt;
    const Rgb8 col = c.clusters[static_cast<std::size_t>(cl)].color;
    return Rgb8{col.r, col.g, col.b};
  };
  writePng(dir / "lh_clusters.png", renderHistogramImage(shown, io));
  saveTransferFunction(dir / "tf.json", automaticTransferFunction(c));
}

}  // namespace lhvis::cli
