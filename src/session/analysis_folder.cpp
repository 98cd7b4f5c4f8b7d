#include "session/analysis_folder.hpp"

#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "io/atomic_file.hpp"
#include "io/png.hpp"
#include "io/volume_io.hpp"
#include "io/writers.hpp"
#include "tf/tf_json.hpp"

namespace lhvis {
namespace fs = std::filesystem;

void writeHistogramNrrd(const fs::path& path, const LhHistogram& h, const std::string& content) {
  NrrdArray a;
  a.type = VoxelType::UInt32;
  a.data = h.counts.data();
  a.content = content;
  for (const char* label : {"F_L", "F_H"}) {
    NrrdAxis ax;
    ax.size = h.bins;
    ax.kind = "domain";
    ax.centering = "cell";
    ax.min = h.extent().min;
    ax.max = h.extent().max;
    ax.label = label;
    a.axes.push_back(ax);
  }
  writeNrrd(path, a, true);
}

void writeAnalysisOutputs(const fs::path& dir, const Volume& v, const AnalysisResult& r, const std::string& inputName,
                          ProgressStage* progress) {
  const std::string name = fs::path(inputName).filename().string();
  auto done = [progress] {
    if (progress) progress->advance(1);
  };
  {
    NrrdArray a = nrrdArrayOf(v);
    a.type = VoxelType::Float32;
    a.data = r.lh.values.data();
    NrrdAxis comp;
    comp.size = 2;
    comp.kind = "vector";
    comp.label = "L,H";
    a.axes.insert(a.axes.begin(), comp);
    a.content = "LH values (L then H) of " + name;
    writeNrrd(dir / "lh.nrrd", a, true);
    done();
  }
  {
    const Volume gm = gradientMagnitudeVolume(r.gradient, v.geometry());
    NrrdArray a = nrrdArrayOf(gm);
    a.content = "gradient magnitude per mm of " + name;
    writeNrrd(dir / "gradient_magnitude.nrrd", a, true);
    done();
  }
  writeHistogramNrrd(dir / "lh_histogram.nrrd", r.histogram, "LH histogram of " + name);
  done();
  writeHistogramNrrd(dir / "lh_histogram_mirrored.nrrd", r.mirroredHistogram, "mirrored LH histogram of " + name);
  done();
  HistogramImageOptions io;
  io.title = "LH histogram (log) - " + name;
  writePng(dir / "lh_histogram.png", renderHistogramImage(r.histogram, io));
  done();
  io.colors = HistogramColors::Gray;
  writePng(dir / "lh_histogram_gray.png", renderHistogramImage(r.histogram, io));
  done();
  io.colors = HistogramColors::Viridis;
  io.title = "mirrored LH histogram (log) - " + name;
  writePng(dir / "lh_histogram_mirrored.png", renderHistogramImage(r.mirroredHistogram, io));
  done();
}

AnalysisReport readAnalysisReport(const fs::path& reportPath) {
  std::ifstream in(reportPath);
  if (!in) throw InputError(reportPath, "not found: run lhvis analyze first");
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    const auto& p = j.at("parameters");
    AnalysisReport r;
    const auto k = parseDerivativeKernel(p.at("derivative").get<std::string>());
    const auto integ = parseIntegrator(p.at("integrator").get<std::string>());
    const auto d2 = parseSecondDerivativeMethod(p.at("second_derivative").get<std::string>());
    if (!k || !integ || !d2) throw InputError(reportPath, "unknown derivative, integrator or second-derivative method");
    AnalysisOptions& o = r.analysis;
    o.lh.derivatives.kernel = *k;
    o.lh.derivatives.sigma = p.at("sigma").get<double>();
    o.lh.derivatives.radius = p.at("radius").get<int>();
    o.lh.integrator = *integ;
    o.lh.step = p.at("step_voxels").get<double>();
    o.lh.maxLength = p.at("max_length_voxels").get<double>();
    o.lh.gradientThreshold = p.at("gradient_threshold").get<double>();
    o.lh.monotonicThreshold = p.at("monotonic_threshold").get<double>();
    o.lh.gradientRiseCriterion = p.at("rise_criterion").get<bool>();
    o.lh.gradientRiseThreshold = p.at("rise_threshold").get<double>();
    o.lh.secondDerivative = *d2;
    o.lhBins = p.at("lh_bins").get<int>();
    r.histogramSize = p.at("histogram_size").get<int>();
    r.mirrored = p.at("cluster_mirrored").get<bool>();
    const auto& input = j.at("input");
    r.inputPath = input.value("absolute_path", input.at("path").get<std::string>());
    r.format = input.value("format", std::string());
    r.range = {input.at("range").at(0).get<double>(), input.at("range").at(1).get<double>()};
    return r;
  } catch (const nlohmann::json::exception& e) {
    throw InputError(reportPath, std::string("is not an lhvis report: ") + e.what());
  }
}

void writeReport(const fs::path& path, const std::string& input, const std::string& format, const Volume& v,
                 const AnalysisOptions& o, const AnalysisResult& r, const ClassificationOptions& co, int histogramBins,
                 const std::map<std::string, double>& timings) {
  nlohmann::ordered_json j;
  const Geometry& g = v.geometry();
  j["lhvis_report_version"] = 1;
  std::error_code ec;
  const std::string absolute = std::filesystem::absolute(input, ec).lexically_normal().string();
  j["input"] = {{"path", input},
                {"absolute_path", absolute},
                {"format", format},
                {"dims", {g.dims.x, g.dims.y, g.dims.z}},
                {"voxel_type", std::string(toString(v.type()))},
                {"spacing", {g.spacing.x, g.spacing.y, g.spacing.z}},
                {"range", {v.range().min, v.range().max}}};
  const LhThresholds th = lhThresholds(o.lh, v);
  j["parameters"] = {
      {"derivative", std::string(toString(o.lh.derivatives.kernel))},
      {"sigma", o.lh.derivatives.sigma},
      {"radius", o.lh.derivatives.effectiveRadius()},
      {"integrator", std::string(toString(o.lh.integrator))},
      {"step_voxels", o.lh.step},
      {"max_length_voxels", o.lh.maxLength},
      {"gradient_threshold", o.lh.gradientThreshold},
      {"gradient_threshold_per_mm", th.gradient},
      {"monotonic_threshold", o.lh.monotonicThreshold},
      {"monotonic_threshold_intensity", th.monotonic},
      {"rise_criterion", o.lh.gradientRiseCriterion},
      {"rise_threshold", o.lh.gradientRiseThreshold},
      {"rise_threshold_per_mm", th.rise},
      {"second_derivative", std::string(toString(o.lh.secondDerivative))},
      {"lh_bins", r.histogram.bins},
      {"histogram_size", histogramBins},
      {"cluster_mirrored", co.mirrored},
      {"canonical", fmt::format("{} histogram_size={} cluster_mirrored={}", describeParameters(o), co.histogramSize, co.mirrored)},
  };
  j["cache_hits"] = r.cacheHits;
  j["timings_s"] = timings;
  uint64_t onDiagonal = 0;
  for (int b = 0; b < r.histogram.bins; ++b) onDiagonal += r.histogram.at(b, b);
  j["histogram"] = {{"bins", r.histogram.bins},
                    {"min", r.histogram.min},
                    {"max", r.histogram.max},
                    {"voxels", r.histogram.total()},
                    {"on_diagonal", onDiagonal}};
  writeFileAtomically(path, j.dump(2) + "\n");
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
  const MeanShiftOptions& m = c.options.meanShift;
  j["parameters"] = {{"kernel", std::string(toString(m.kernel))},
                     {"bandwidth", m.bandwidth},
                     {"bandwidth_unit", m.lengthUnit == LengthUnit::Bins ? "bins" : "fraction_of_side"},
                     {"bandwidth_bins", c.result.bandwidthBins},
                     {"histogram_size", c.histogram.bins},
                     {"lh_bins", full.bins},
                     {"mirrored", c.options.mirrored},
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

void writeClassificationOutputs(const fs::path& dir, const Geometry& geometry, const LhHistogram& full, const Classification& c,
                                const LhTransferFunction& tf, const std::string& inputName) {
  const std::string name = fs::path(inputName).filename().string();
  writeFileAtomically(dir / "clusters.json", clustersJson(c, full).dump(2) + "\n");
  writeLabels(dir, geometry, c, name);
  // The full-resolution histogram with each bin in its cluster's colour (thesis figures 5.1-5.9).
  const LhHistogram& shown = full;
  HistogramImageOptions io;
  io.title = fmt::format("{}LH clusters - {} ({} clusters, bandwidth {:.3g})", c.options.mirrored ? "mirrored " : "", name,
                         c.clusters.size(), c.options.meanShift.bandwidth);
  io.overlay = [&](int l, int h) -> std::optional<Rgb8> {
    const int dl = downsampledBin(l, full.bins, c.histogram.bins), dh = downsampledBin(h, full.bins, c.histogram.bins);
    const int32_t cl = c.result.binCluster[static_cast<std::size_t>(dh * c.histogram.bins + dl)];
    if (cl < 0) return std::nullopt;
    return c.clusters[static_cast<std::size_t>(cl)].color;
  };
  writePng(dir / "lh_clusters.png", renderHistogramImage(shown, io));
  saveTransferFunction(dir / "tf.json", tf);
}

}  // namespace lhvis
