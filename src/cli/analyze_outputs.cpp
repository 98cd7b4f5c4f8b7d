#include "cli/analyze_outputs.hpp"

#include <fstream>

#include <nlohmann/json.hpp>

#include "io/atomic_file.hpp"
#include "io/png.hpp"
#include "io/writers.hpp"

namespace lhvis::cli {
namespace fs = std::filesystem;

void writeHistogramNrrd(const fs::path& path, const LhHistogram& h, const std::string& content) {
  NrrdArray a;
  a.type = VoxelType::UInt32;
  a.data = h.counts.data();
  a.content = content;
  const double half = 0.5 * h.binWidth();
  for (const char* label : {"F_L", "F_H"}) {
    NrrdAxis ax;
    ax.size = h.bins;
    ax.kind = "domain";
    ax.centering = "cell";
    ax.min = h.min - half;
    ax.max = h.max + half;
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

AnalysisOptions analysisOptionsFromReport(const fs::path& reportPath) {
  std::ifstream in(reportPath);
  if (!in) throw InputError(reportPath, "not found: run lhvis analyze first");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
    const auto& p = j.at("parameters");
    AnalysisOptions o;
    const auto k = parseDerivativeKernel(p.at("derivative").get<std::string>());
    const auto integ = parseIntegrator(p.at("integrator").get<std::string>());
    const auto d2 = parseSecondDerivativeMethod(p.at("second_derivative").get<std::string>());
    if (!k || !integ || !d2) throw InputError(reportPath, "unknown derivative, integrator or second-derivative method");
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
    o.histogramSize = p.at("histogram_size").get<int>();
    o.clusterMirrored = p.at("cluster_mirrored").get<bool>();
    return o;
  } catch (const nlohmann::json::exception& e) {
    throw InputError(reportPath, std::string("is not an lhvis report: ") + e.what());
  }
}

std::string reportInputPath(const fs::path& reportPath) {
  std::ifstream in(reportPath);
  try {
    const auto j = nlohmann::json::parse(in);
    return j.at("input").value("absolute_path", j.at("input").at("path").get<std::string>());
  } catch (const nlohmann::json::exception& e) {
    throw InputError(reportPath, std::string("is not an lhvis report: ") + e.what());
  }
}

void writeReport(const fs::path& path, const std::string& input, const std::string& format, const Volume& v,
                 const AnalysisOptions& o, const AnalysisResult& r) {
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
      {"histogram_size", r.clusterHistogram.bins},
      {"cluster_mirrored", o.clusterMirrored},
      {"canonical", describeParameters(o)},
  };
  j["cache_hits"] = r.cacheHits;
  j["timings_s"] = r.timings;
  uint64_t onDiagonal = 0;
  for (int b = 0; b < r.histogram.bins; ++b) onDiagonal += r.histogram.at(b, b);
  j["histogram"] = {{"bins", r.histogram.bins},
                    {"min", r.histogram.min},
                    {"max", r.histogram.max},
                    {"voxels", r.histogram.total()},
                    {"on_diagonal", onDiagonal}};
  writeFileAtomically(path, j.dump(2) + "\n");
}

}  // namespace lhvis::cli
