#include "session/analysis_folder.hpp"


#include <chrono>
#include <fstream>
#include <functional>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "io/atomic_file.hpp"
#include "io/png.hpp"
#include "io/volume_io.hpp"
#include "io/writers.hpp"
#include "tf/tf_json.hpp"

namespace lhvis {
namespace fs = std::filesystem;

namespace {

// Times each file and advances the write stage: writers of large NRRD payloads advance it per
// block themselves, every other file counts one step when it is done.
class WriteLog {
 public:
  WriteLog(ProgressStage* progress, FileTimings* timings) : progress_(progress), timings_(timings) {}
  void file(const std::string& name, const std::function<void()>& write, bool advancesItself = false) {
    const auto start = std::chrono::steady_clock::now();
    write();
    if (timings_) (*timings_)[name] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (progress_ && !advancesItself) progress_->advance(1);
  }
  ProgressStage* progress() const { return progress_; }

 private:
  ProgressStage* progress_;
  FileTimings* timings_;
};

NrrdArray histogramArray(const LhHistogram& h, const std::string& content) {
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
  return a;
}

NrrdArray lhArray(const Geometry& g, const AnalysisResult& r, const std::string& name) {
  return lhNrrdArray(g, r.lh.values.data(), name);
}

// |g| is the fourth float of each 16-byte gradient texel: written with that stride, block by
// block, instead of first copying it into a volume of its own (a quarter of the field's size).
NrrdArray gradientMagnitudeArray(const Geometry& g, const AnalysisResult& r, const std::string& name) {
  LHVIS_ASSERT(static_cast<int64_t>(r.gradient.samples.size()) == g.dims.count(), "gradient samples {} for {} voxels",
               r.gradient.samples.size(), g.dims.count());
  return gradientMagnitudeNrrdArray(g, &r.gradient.samples.data()->magnitude, sizeof(GradientSample), name);
}

}  // namespace

NrrdArray lhNrrdArray(const Geometry& g, const LhSample* data, const std::string& name) {
  NrrdArray a = nrrdArrayOf(g, VoxelType::Float32, data);
  NrrdAxis comp;
  comp.size = 2;
  comp.kind = "vector";
  comp.label = "L,H";
  a.axes.insert(a.axes.begin(), comp);
  a.content = "LH values (L then H) of " + name;
  return a;
}

NrrdArray gradientMagnitudeNrrdArray(const Geometry& g, const float* data, std::size_t stride, const std::string& name) {
  NrrdArray a = nrrdArrayOf(g, VoxelType::Float32, data);
  a.stride = stride;
  a.content = "gradient magnitude per mm of " + name;
  return a;
}

std::string_view toString(AnalysisOutput o) {
  switch (o) {
    case AnalysisOutput::Lh:
      return "lh";
    case AnalysisOutput::GradientMagnitude:
      return "gradient_magnitude";
    case AnalysisOutput::Histograms:
      return "histograms";
    case AnalysisOutput::HistogramImages:
      return "histogram_images";
    case AnalysisOutput::Labels:
      return "labels";
    case AnalysisOutput::Clusters:
      return "clusters";
    case AnalysisOutput::Tf:
      return "tf";
    case AnalysisOutput::Report:
      return "report";
  }
  return "report";
}

std::optional<AnalysisOutput> parseAnalysisOutput(std::string_view s) {
  for (AnalysisOutput o : kAllAnalysisOutputs)
    if (toString(o) == s) return o;
  return std::nullopt;
}

const std::vector<std::string>& analysisOutputFiles(AnalysisOutput o) {
  static const std::map<AnalysisOutput, std::vector<std::string>> files = {
      {AnalysisOutput::Lh, {"lh.nrrd"}},
      {AnalysisOutput::GradientMagnitude, {"gradient_magnitude.nrrd"}},
      {AnalysisOutput::Histograms, {"lh_histogram.nrrd", "lh_histogram_mirrored.nrrd"}},
      {AnalysisOutput::HistogramImages, {"lh_histogram.png", "lh_histogram_gray.png", "lh_histogram_mirrored.png"}},
      {AnalysisOutput::Labels, {"labels.nrrd", "labels.seg.nrrd", "labels.ctbl"}},
      {AnalysisOutput::Clusters, {"clusters.json", "lh_clusters.png"}},
      {AnalysisOutput::Tf, {"tf.json"}},
      {AnalysisOutput::Report, {"report.json"}}};
  return files.at(o);
}

AnalysisOutputs AnalysisOutputs::classification() {
  AnalysisOutputs o;
  o.selected = {AnalysisOutput::Labels, AnalysisOutput::Clusters, AnalysisOutput::Tf, AnalysisOutput::Report};
  return o;
}

std::set<AnalysisOutput> parseAnalysisOutputs(std::string_view spec) {
  std::string known = "all, classification";
  for (AnalysisOutput o : kAllAnalysisOutputs) known += fmt::format(", {}", toString(o));
  std::set<AnalysisOutput> selected{AnalysisOutput::Report};
  std::size_t begin = 0;
  while (true) {
    const std::size_t comma = spec.find(',', begin);
    const std::string_view name =
        spec.substr(begin, comma == std::string_view::npos ? std::string_view::npos : comma - begin);
    // The two groups stand alone or in a list (classification,histogram_images).
    if (name == "all" || name == "classification") {
      const std::set<AnalysisOutput> group =
          name == "all" ? AnalysisOutputs::all().selected : AnalysisOutputs::classification().selected;
      selected.insert(group.begin(), group.end());
    } else {
      const auto o = parseAnalysisOutput(name);
      if (!o) {
        throw OptionError("AnalysisOutputs.selected",
                          name.empty()
                              ? fmt::format("'{}' has an empty name; give {} or a comma-separated list", spec, known)
                              : fmt::format("unknown output '{}' (known: {})", name, known));
      }
      selected.insert(*o);
    }
    if (comma == std::string_view::npos) break;
    begin = comma + 1;
  }
  return selected;
}

void writeHistogramNrrd(const fs::path& path, const LhHistogram& h, const std::string& content) {
  writeNrrd(path, histogramArray(h, content), true);
}

uint64_t analysisWriteSteps(const Geometry& g, const AnalysisResult& r, const AnalysisOutputs& o) {
  uint64_t steps = 0;
  if (o.has(AnalysisOutput::Lh)) steps += nrrdWriteSteps(lhArray(g, r, ""));
  if (o.has(AnalysisOutput::GradientMagnitude)) steps += nrrdWriteSteps(nrrdArrayOf(g, VoxelType::Float32, nullptr));
  if (o.has(AnalysisOutput::Histograms))
    steps += nrrdWriteSteps(histogramArray(r.histogram, "")) + nrrdWriteSteps(histogramArray(r.mirroredHistogram, ""));
  if (o.has(AnalysisOutput::HistogramImages)) steps += 3;
  if (o.has(AnalysisOutput::Labels)) steps += nrrdWriteSteps(nrrdArrayOf(g, VoxelType::UInt16, nullptr)) + 2;
  if (o.has(AnalysisOutput::Clusters)) steps += 2;
  if (o.has(AnalysisOutput::Tf)) steps += 1;
  return steps;
}

void writeAnalysisOutputs(const fs::path& dir, const Geometry& geometry, const AnalysisResult& r, const std::string& inputName,
                          const AnalysisOutputs& outputs, ProgressStage* progress, FileTimings* timings) {
  const std::string name = fs::path(inputName).filename().string();
  WriteLog log(progress, timings);
  const NrrdWriteOptions field{outputs.fieldEncoding, progress};
  const NrrdWriteOptions small{NrrdEncoding::Gzip, progress};
  if (outputs.has(AnalysisOutput::Lh))
    log.file(
        "lh.nrrd", [&] { writeNrrd(dir / "lh.nrrd", lhArray(geometry, r, name), field); }, true);
  if (outputs.has(AnalysisOutput::GradientMagnitude)) {
    log.file(
        "gradient_magnitude.nrrd",
        [&] { writeNrrd(dir / "gradient_magnitude.nrrd", gradientMagnitudeArray(geometry, r, name), field); },
        true);
  }
  if (outputs.has(AnalysisOutput::Histograms)) {
    log.file(
        "lh_histogram.nrrd",
        [&] { writeNrrd(dir / "lh_histogram.nrrd", histogramArray(r.histogram, "LH histogram of " + name), small); },
        true);
    log.file(
        "lh_histogram_mirrored.nrrd",
        [&] {
          writeNrrd(dir / "lh_histogram_mirrored.nrrd",
                    histogramArray(r.mirroredHistogram, "mirrored LH histogram of " + name), small);
        },
        true);
  }
  if (outputs.has(AnalysisOutput::HistogramImages)) {
    HistogramImageOptions io;
    io.title = "LH histogram (log) - " + name;
    log.file("lh_histogram.png", [&] { writePng(dir / "lh_histogram.png", renderHistogramImage(r.histogram, io)); });
    io.colors = HistogramColors::Gray;
    log.file("lh_histogram_gray.png",
             [&] { writePng(dir / "lh_histogram_gray.png", renderHistogramImage(r.histogram, io)); });
    io.colors = HistogramColors::Viridis;
    io.title = "mirrored LH histogram (log) - " + name;
    log.file("lh_histogram_mirrored.png",
             [&] { writePng(dir / "lh_histogram_mirrored.png", renderHistogramImage(r.mirroredHistogram, io)); });
  }
}

void removeUnselectedOutputs(const fs::path& dir, const AnalysisOutputs& outputs) {
  for (AnalysisOutput o : kAllAnalysisOutputs) {
    if (outputs.has(o)) continue;
    for (const std::string& f : analysisOutputFiles(o)) {
      std::error_code ec;
      fs::remove(dir / f, ec);
      if (ec) throw InputError(dir / f, "cannot remove the output of an earlier run: " + ec.message());
    }
  }
}

void removeAnalysisReport(const fs::path& dir) {
  std::error_code ec;
  fs::remove(dir / "report.json", ec);
  if (ec) throw InputError(dir / "report.json", "cannot remove the report of an earlier run: " + ec.message());
}

namespace {

// Whether dir holds anything an lhvis analyze writes (a file of an output, or a temporary of one).
bool hasAnalysisFiles(const fs::path& dir) {
  std::set<std::string> names;
  for (AnalysisOutput o : kAllAnalysisOutputs)
    for (const std::string& f : analysisOutputFiles(o)) names.insert(f);
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (names.count(name)) return true;
    if (temporaryFileOwner(name))
      for (const std::string& f : names)
        if (name.rfind("." + f + ".tmp-", 0) == 0) return true;
  }
  return false;
}

}  // namespace

AnalysisReport readAnalysisReport(const fs::path& reportPath) {
  const fs::path dir = reportPath.has_parent_path() ? reportPath.parent_path() : fs::path(".");
  std::ifstream in(reportPath);
  if (!in) {
    std::error_code ec;
    if (fs::exists(reportPath, ec)) throw InputError(reportPath, "cannot be read");
    if (hasAnalysisFiles(dir))
      throw InputError(dir, "incomplete analysis folder: no report.json (an interrupted lhvis analyze?)");
    throw InputError(dir, "no report.json: not an output folder of lhvis analyze (run lhvis analyze VOLUME -o DIR first)");
  }
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    // report.json is written last and lists every file written before it (reports from before
    // the list have none): a file missing means the folder was changed after, or partly deleted.
    if (const auto f = j.find("files"); f != j.end()) {
      for (const auto& [name, bytes] : f->items()) {
        std::error_code ec;
        if (!fs::is_regular_file(dir / name, ec))
          throw InputError(dir, fmt::format("incomplete analysis folder: {} is missing (report.json lists it)", name));
      }
    }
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
    // Reports from before issue 13's options have neither: the thesis' values.
    o.lh.relativeGradientThreshold = p.value("relative_threshold", 0.0);
    o.lh.tailGradientThreshold = p.value("tail_threshold", 0.0);
    o.lh.tailRelativeThreshold = p.value("tail_relative", LhOptions{}.tailRelativeThreshold);
    // Reports from before the tails from the noise traced the tails as given.
    o.tailFromNoise = p.value("tail_from_noise", false);
    // Reports from before the despike analysed the values as they were.
    o.despike = p.value("despike", 0.0);
    // Written where it was on (the default since 2026-12-25); reports from before, or of
    // --no-kernel-from-spread or --method thesis, have none: the kernel and the cut as given.
    o.kernelFromSpread = p.value("kernel_from_spread", false);
    // Reports from before the thin layers have none.
    if (const auto layers = p.find("thin_layers"); layers != p.end())
      for (const auto& text : *layers) {
        const std::optional<ThinLayer> layer = parseThinLayer(text.get<std::string>());
        if (!layer) throw InputError(reportPath, "thin layer \"" + text.get<std::string>() + "\" is not value[:low:high]");
        o.lh.thinLayers.push_back(*layer);
      }
    r.tailThresholdApplied = p.value("tail_threshold_applied", o.lh.tails() ? o.lh.tailGradientThreshold : 0.0);
    r.noise = NoiseEstimate{p.value("noise_sigma", 0.0), p.value("noise_cubes", int64_t{0})};
    // Reports from before the matched kernel name mm or voxels.
    const std::string unitsName = p.value("kernel_units", std::string("voxels"));
    const auto units = parseKernelUnits(unitsName);
    if (!units) throw InputError(reportPath, "unknown kernel_units \"" + unitsName + "\" (auto, mm, voxels)");
    o.lh.derivatives.units = *units;
    if (const auto scale = p.find("kernel_axis_scale"); scale != p.end())
      for (int a = 0; a < 3; ++a) r.kernelAxisScale[a] = scale->at(static_cast<std::size_t>(a)).get<double>();
    o.lh.secondDerivative = *d2;
    o.lhBins = p.at("lh_bins").get<int>();
    r.histogramSize = p.at("histogram_size").get<int>();
    r.mirrored = p.at("cluster_mirrored").get<bool>();
    const auto& input = j.at("input");
    r.inputPath = input.value("absolute_path", input.at("path").get<std::string>());
    r.format = input.value("format", std::string());
    r.range = {input.at("range").at(0).get<double>(), input.at("range").at(1).get<double>()};
    r.histogramRange = r.range;
    if (p.contains("histogram_percentile")) {
      o.histogramPercentile = p.at("histogram_percentile").get<double>();
      r.histogramRange = {p.at("histogram_range").at(0).get<double>(), p.at("histogram_range").at(1).get<double>()};
    }
    return r;
  } catch (const nlohmann::json::exception& e) {
    throw InputError(reportPath, std::string("is not an lhvis report: ") + e.what());
  }
}

VolumeSummary volumeSummary(const Volume& v, const AnalysisOptions& o) {
  return VolumeSummary{v.geometry(), v.type(), v.range(), histogramRange(v, o)};
}

void writeReport(const fs::path& path, const std::string& input, const std::string& format, const VolumeSummary& v,
                 const AnalysisOptions& o, const AnalysisResult& r, const ClassificationOptions& co, int histogramBins,
                 const std::map<std::string, double>& timings, const FileTimings& writeFiles,
                 const AnalysisOutputs& outputs, const std::map<std::string, double>& peakResidentMiB,
                 const nlohmann::ordered_json* extra) {
  nlohmann::ordered_json j;
  const Geometry& g = v.geometry;
  j["lhvis_report_version"] = 1;
  std::error_code ec;
  const std::string absolute = std::filesystem::absolute(input, ec).lexically_normal().string();
  j["input"] = {{"path", input},
                {"absolute_path", absolute},
                {"format", format},
                {"dims", {g.dims.x, g.dims.y, g.dims.z}},
                {"voxel_type", std::string(toString(v.type))},
                {"spacing", {g.spacing.x, g.spacing.y, g.spacing.z}},
                {"range", {v.range.min, v.range.max}}};
  // The robust range only where it narrowed the histograms' range: elsewhere the arrays are those of
  // the whole range, and so is the report.
  const ValueRange hr = v.histogramRange;
  const bool narrowed = hr.min != v.range.min || hr.max != v.range.max;
  // lhOptionsFor's rule: the thresholds are fractions of the robust width where it is narrower.
  LhOptions traced = o.lh;
  if (o.histogramPercentile > 0 && traced.thresholdRange <= 0 && hr.width() < v.range.width()) traced.thresholdRange = hr.width();
  const LhThresholds th = lhThresholds(traced, traced.thresholdRange > 0 ? traced.thresholdRange : v.range.width(), g.spacing);
  AnalysisOptions described = o;
  if (!narrowed) described.histogramPercentile = 0;
  // The kernel as applied (AnalysisResult::derivatives): the matched one's scales are the volume's.
  const DerivativeOptions& kernel = r.derivatives;
  if (o.lh.derivatives.units == KernelUnits::Auto) described.lh.derivatives.axisScale = kernel.axisScale;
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
      {"relative_threshold", o.lh.relativeGradientThreshold},
      {"tail_threshold", o.lh.tails() ? o.lh.tailGradientThreshold : 0.0},
      {"tail_relative", o.lh.tailRelativeThreshold},
      {"tail_from_noise", o.tailFromNoise},
      {"tail_threshold_applied", r.tailThreshold},
      {"despike", o.despike},
      {"spikes_replaced", r.spikes},
      {"kernel_units", std::string(toString(o.lh.derivatives.units))},
      {"second_derivative", std::string(toString(o.lh.secondDerivative))},
      {"lh_bins", r.histogram.bins},
      {"histogram_size", histogramBins},
      {"cluster_mirrored", co.mirrored},
      {"balance_visibility", co.visibilityExponent},
      {"fade_occluders", co.fadeOccluders},
      {"room_for_capped", co.roomForCapped},
      {"canonical", fmt::format("{} histogram_size={} cluster_mirrored={}", describeParameters(described), co.histogramSize, co.mirrored)},
  };
  // Only where there are some, so that the reports of analyses without are as before.
  if (!o.lh.thinLayers.empty()) {
    auto& layers = j["parameters"]["thin_layers"] = nlohmann::json::array();
    for (const ThinLayer& l : o.lh.thinLayers) layers.push_back(toString(l));
    auto& applied = j["parameters"]["thin_layers_applied"] = nlohmann::json::array();
    for (const ThinLayer& l : resolveThinLayers(o.lh.thinLayers, hr.width())) applied.push_back(toString(l));
  }
  if (kernel.kernel == DerivativeKernel::Gaussian) {
    j["parameters"]["kernel_sigma_voxels"] = nlohmann::json::array();
    for (int a = 0; a < 3; ++a) j["parameters"]["kernel_sigma_voxels"].push_back(kernel.forAxis(g.spacing, a).sigma);
    if (o.lh.derivatives.units == KernelUnits::Auto)
      j["parameters"]["kernel_axis_scale"] = {kernel.axisScale.x, kernel.axisScale.y, kernel.axisScale.z};
  }
  if (o.kernelFromSpread) {
    j["parameters"]["kernel_from_spread"] = true;
    j["parameters"]["point_spread_voxels"] =
        r.pointSpread && r.pointSpread->measured() ? nlohmann::ordered_json(r.pointSpread->sigma) : nlohmann::ordered_json();
    j["parameters"]["tail_relative_applied"] = r.tailRelativeApplied;
  }
  if (r.noise.measured()) {
    j["parameters"]["noise_sigma"] = r.noise.sigma;
    j["parameters"]["noise_cubes"] = r.noise.cubes;
  }
  if (narrowed) {
    j["parameters"]["histogram_percentile"] = o.histogramPercentile;
    j["parameters"]["histogram_range"] = {hr.min, hr.max};
  }
  j["outputs"] = nlohmann::json::array();
  for (AnalysisOutput out : kAllAnalysisOutputs)
    if (outputs.has(out)) j["outputs"].push_back(std::string(toString(out)));
  // Every file written before the report, with its size: what makes the folder complete.
  j["files"] = nlohmann::ordered_json::object();
  for (const auto& [name, seconds] : writeFiles) {
    std::error_code fe;
    const auto bytes = fs::file_size(path.parent_path() / name, fe);
    if (fe) throw InputError(path.parent_path() / name, "written but gone before report.json: " + fe.message());
    j["files"][name] = static_cast<uint64_t>(bytes);
  }
  j["field_encoding"] = std::string(toString(outputs.fieldEncoding));
  j["cache_hits"] = r.cacheHits;
  j["timings_s"] = timings;
  // report.json itself is not among them: it is written after they are known.
  j["timings_s"]["write_files"] = writeFiles;
  j["peak_resident_mib"] = peakResidentMiB;
  uint64_t onDiagonal = 0;
  for (int b = 0; b < r.histogram.bins; ++b) onDiagonal += r.histogram.at(b, b);
  j["histogram"] = {{"bins", r.histogram.bins},
                    {"min", r.histogram.min},
                    {"max", r.histogram.max},
                    {"voxels", r.histogram.total()},
                    {"on_diagonal", onDiagonal}};
  if (extra)
    for (auto it = extra->begin(); it != extra->end(); ++it) j[it.key()] = *it;
  writeFileAtomically(path, j.dump(2) + "\n");
}

void updateReportFiles(const fs::path& dir, const std::vector<std::string>& drop, const std::vector<std::string>& add) {
  const fs::path path = dir / "report.json";
  std::ifstream in(path);
  if (!in) return;
  nlohmann::ordered_json j;
  try {
    j = nlohmann::ordered_json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path, std::string("is not an lhvis report: ") + e.what());
  }
  in.close();
  if (!j.is_object()) throw InputError(path, "is not an lhvis report");
  auto& files = j["files"];
  if (!files.is_object()) files = nlohmann::ordered_json::object();
  for (const std::string& f : drop) files.erase(f);
  for (const std::string& f : add) {
    std::error_code ec;
    const auto bytes = fs::file_size(dir / f, ec);
    if (!ec) files[f] = static_cast<uint64_t>(bytes);
  }
  writeFileAtomically(path, j.dump(2) + "\n");
}

namespace {

std::string colorText(Rgb8 c) { return fmt::format("{:.6g} {:.6g} {:.6g}", c.r / 255.0, c.g / 255.0, c.b / 255.0); }

}  // namespace

NrrdArray labelsNrrdArray(const Geometry& geometry, const std::vector<LabelInfo>& info, const uint16_t* data,
                          const std::string& inputName) {
  NrrdArray a = nrrdArrayOf(geometry, VoxelType::UInt16, data);
  a.content = "lhvis cluster labels of " + inputName;
  // 3D Slicer segmentation metadata (a labelmap with one layer): names, colours, label values.
  a.keyValues.push_back({"Segmentation_MasterRepresentation", "Binary labelmap"});
  a.keyValues.push_back({"Segmentation_ContainedRepresentationNames", "Binary labelmap|"});
  a.keyValues.push_back({"Segmentation_ReferenceImageExtentOffset", "0 0 0"});
  int n = 0;
  for (const LabelInfo& li : info) {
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
  return a;
}

namespace {

void writeLabels(const fs::path& dir, const Geometry& geometry, const Classification& c, const std::string& inputName,
                 WriteLog& log, const LabelsFileWriter* streamed) {
  const NrrdArray a = labelsNrrdArray(geometry, c.labelInfo, c.labels.data(), inputName);
  log.file(
      "labels.nrrd",
      [&] {
        if (streamed) (*streamed)(a);
        else writeNrrd(dir / "labels.nrrd", a, NrrdWriteOptions{NrrdEncoding::Gzip, log.progress()});
      },
      true);
  // The same file under the name Slicer recognizes as a segmentation.
  log.file("labels.seg.nrrd", [&] {
    std::error_code ec;
    fs::remove(dir / "labels.seg.nrrd", ec);
    fs::create_hard_link(dir / "labels.nrrd", dir / "labels.seg.nrrd", ec);
    if (ec) fs::copy_file(dir / "labels.nrrd", dir / "labels.seg.nrrd", fs::copy_options::overwrite_existing, ec);
    if (ec) throw InputError(dir / "labels.seg.nrrd", "cannot be written: " + ec.message());
  });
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
  log.file("labels.ctbl", [&] { writeFileAtomically(dir / "labels.ctbl", ctbl); });
}

}  // namespace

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
                     {"split_connected", c.split},
                     {"holders_apart", c.holdersApart},
                     {"split_holder_necks", c.options.splitHolderNecks && (c.options.holdersApart || c.options.splitConnected)},
                     {"reclaim_boundary_bins", c.options.reclaimBoundaryBins && !c.options.separateDiagonal},
                     {"merge_misplaced_modes", c.options.mergeMisplacedModes && !c.options.separateDiagonal},
                     {"fold_material_halos", c.options.foldMaterialHalos && !c.options.separateDiagonal},
                     {"recover_boundaries", c.options.recoverBoundaries && !c.options.separateDiagonal},
                     {"boundaries_recovered", recoveredClusters(c).size()}};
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
  for (const LabelInfo& li : c.labelInfo) {
    j["labels"].push_back({{"label", li.label},
                           {"cluster", li.cluster},
                           {"name", li.name},
                           {"voxels", li.voxels},
                           {"extent", {li.extent[0], li.extent[1], li.extent[2], li.extent[3], li.extent[4], li.extent[5]}},
                           {"color", {li.color.r, li.color.g, li.color.b}}});
    // Objects (split labels, or the holders apart) say whether they run through the volume
    // (ClassificationOptions::holderOpacity).
    if (c.split || c.holdersApart) j["labels"].back()["holder"] = li.holder;
  }
  return j;
}

void writeClassificationOutputs(const fs::path& dir, const Geometry& geometry, const LhHistogram& full,
                                const Classification& c, const LhTransferFunction& tf, const std::string& inputName,
                                const AnalysisOutputs& outputs, ProgressStage* progress, FileTimings* timings,
                                const LabelsFileWriter* streamedLabels) {
  const std::string name = fs::path(inputName).filename().string();
  WriteLog log(progress, timings);
  if (outputs.has(AnalysisOutput::Clusters))
    log.file("clusters.json",
             [&] { writeFileAtomically(dir / "clusters.json", clustersJson(c, full).dump(2) + "\n"); });
  if (outputs.has(AnalysisOutput::Labels)) writeLabels(dir, geometry, c, name, log, streamedLabels);
  if (outputs.has(AnalysisOutput::Clusters)) {
    // The full-resolution histogram with each bin in its cluster's colour (thesis figures 5.1-5.9).
    const LhHistogram& shown = full;
    HistogramImageOptions io;
    io.title = fmt::format("{}LH clusters - {} ({} clusters, bandwidth {:.3g})", c.options.mirrored ? "mirrored " : "",
                           name, c.clusters.size(), c.options.meanShift.bandwidth);
    io.overlay = [&](int l, int h) -> std::optional<Rgb8> {
      const int32_t cl = c.result.binCluster[static_cast<std::size_t>(clusteredBinIndex(c, full, l, h))];
      if (cl < 0) return std::nullopt;
      return c.clusters[static_cast<std::size_t>(cl)].color;
    };
    log.file("lh_clusters.png", [&] { writePng(dir / "lh_clusters.png", renderHistogramImage(shown, io)); });
  }
  if (outputs.has(AnalysisOutput::Tf)) log.file("tf.json", [&] { saveTransferFunction(dir / "tf.json", tf); });
}

nlohmann::ordered_json traceJson(const LhTrace& t, int64_t i, int64_t j, int64_t k) {
  nlohmann::ordered_json o;
  const bool mirrored = t.secondDerivative > 0;
  o["voxel"] = {i, j, k};
  o["value"] = t.value;
  o["low"] = t.low;
  o["high"] = t.high;
  o["second_derivative"] = t.secondDerivative;
  o["mirrored"] = {mirrored ? t.high : t.low, mirrored ? t.low : t.high};
  o["low_stop"] = std::string(toString(t.lowReason));
  o["high_stop"] = std::string(toString(t.highReason));
  auto path = [](const std::vector<LhPathPoint>& p) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& q : p)
      a.push_back(
          {{"position", {q.position.x, q.position.y, q.position.z}}, {"f", q.density}, {"gm", q.gradientMagnitude}});
    return a;
  };
  o["low_path"] = path(t.lowPath);
  o["high_path"] = path(t.highPath);
  return o;
}

}  // namespace lhvis
