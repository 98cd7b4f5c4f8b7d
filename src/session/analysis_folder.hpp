#pragma once
// The analysis folder: the files `lhvis analyze` writes (LH values, gradient magnitude, histograms
// and their pictures, clusters, labels for 3D Slicer, the automatic transfer function, the report),
// and reading its report back (what `lhvis cluster` and Session::openAnalysisFolder need). The
// Session calls these; they are public for tests and tools that write single files.
#include <filesystem>
#include <functional>
#include <iterator>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "analysis/classification.hpp"
#include "analysis/pipeline.hpp"
#include "core/progress.hpp"
#include "io/writers.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis {

// What `lhvis analyze` writes, in groups of files (report.json is always written):
enum class AnalysisOutput {
  Lh,                 // lh.nrrd
  GradientMagnitude,  // gradient_magnitude.nrrd
  Histograms,         // lh_histogram.nrrd, lh_histogram_mirrored.nrrd
  HistogramImages,    // lh_histogram.png, lh_histogram_gray.png, lh_histogram_mirrored.png
  Labels,             // labels.nrrd, labels.seg.nrrd, labels.ctbl
  Clusters,           // clusters.json, lh_clusters.png
  Tf,                 // tf.json
  Report,             // report.json
};
inline constexpr AnalysisOutput kAllAnalysisOutputs[] = {AnalysisOutput::Lh,         AnalysisOutput::GradientMagnitude,
                                                         AnalysisOutput::Histograms, AnalysisOutput::HistogramImages,
                                                         AnalysisOutput::Labels,     AnalysisOutput::Clusters,
                                                         AnalysisOutput::Tf,         AnalysisOutput::Report};
// "lh", "gradient_magnitude", "histograms", "histogram_images", "labels", "clusters", "tf", "report".
std::string_view toString(AnalysisOutput o);
std::optional<AnalysisOutput> parseAnalysisOutput(std::string_view s);
// The files of an output, in the order they are written.
const std::vector<std::string>& analysisOutputFiles(AnalysisOutput o);

struct AnalysisOutputs {
  std::set<AnalysisOutput> selected{std::begin(kAllAnalysisOutputs), std::end(kAllAnalysisOutputs)};
  // lh.nrrd and gradient_magnitude.nrrd, the large per-voxel float fields. Raw by default: on a
  // 512 x 512 x 300 CT, gzip (even in parallel) took seconds for these two against a fraction of a
  // second raw, for 47% and 88% of the raw size (docs/performance.md, "Writing the analysis folder").
  NrrdEncoding fieldEncoding = NrrdEncoding::Raw;
  // Whether the output is written; report.json always is.
  bool has(AnalysisOutput o) const { return o == AnalysisOutput::Report || selected.count(o) > 0; }
  // Whether any output needs a label per voxel (labels, clusters.json's voxel counts).
  bool needsLabels() const { return has(AnalysisOutput::Labels) || has(AnalysisOutput::Clusters); }
  static AnalysisOutputs all() { return {}; }
  // labels, clusters, tf and report: what `render --tf auto` and Slicer need, without the large fields.
  static AnalysisOutputs classification();
};
// "all", "classification", or a comma-separated list of output names ("lh,labels,tf"; report is
// always added). Throws OptionError("AnalysisOutputs.selected", ...) naming an unknown or missing name.
std::set<AnalysisOutput> parseAnalysisOutputs(std::string_view spec);

// Seconds spent writing each file, by file name.
using FileTimings = std::map<std::string, double>;

// The progress steps of writing outputs (writeAnalysisOutputs and writeClassificationOutputs
// together, report.json not counted): one per file plus one per 4 MiB block of the large payloads,
// so that the bar moves in proportion to the bytes.
uint64_t analysisWriteSteps(const Geometry& geometry, const AnalysisResult& r, const AnalysisOutputs& outputs);

// The selected ones of lh.nrrd, gradient_magnitude.nrrd, lh_histogram(.nrrd|.png|_gray.png) and
// lh_histogram_mirrored(.nrrd|.png). gradient_magnitude.nrrd is written straight from the
// gradient texels' |g| channel (no copy of the field). progress (may be null) advances as
// analysisWriteSteps counts; timings (may be null) gets each file's seconds. inputName names the
// input in the files' content fields (its file name is used). Throws InputError when a file cannot
// be written, CancelledError when the progress stage's token is set.
void writeAnalysisOutputs(const std::filesystem::path& dir, const Geometry& g, const AnalysisResult& r,
                          const std::string& inputName, const AnalysisOutputs& outputs = {},
                          ProgressStage* progress = nullptr, FileTimings* timings = nullptr);

// Removes from dir the files of the outputs not selected that an earlier run left there, so that a
// folder describes one run (a stale lh.nrrd would otherwise be read back by `lhvis cluster`).
// Other files are left alone. Throws InputError when one cannot be removed.
void removeUnselectedOutputs(const std::filesystem::path& dir, const AnalysisOutputs& outputs);

// A 2D NRRD of counts with axis mins/maxs in intensity units (the histogram's extent).
void writeHistogramNrrd(const std::filesystem::path& path, const LhHistogram& h, const std::string& content);

// The selected ones of clusters.json, labels.nrrd (a Slicer segmentation, also as labels.seg.nrrd),
// labels.ctbl, lh_clusters.png and tf.json (tf). Expects a classification of full (the histogram
// it clustered, at full resolution), labelled when labels or clusters are selected. progress and
// timings as for writeAnalysisOutputs.
// streamedLabels (may be null): writes labels.nrrd with the header it is given, its payload made
// elsewhere (a streamed analysis: c.labels is empty, c.labelInfo filled).
using LabelsFileWriter = std::function<void(const NrrdArray& header)>;
void writeClassificationOutputs(const std::filesystem::path& dir, const Geometry& geometry, const LhHistogram& full,
                                const Classification& c, const LhTransferFunction& tf, const std::string& inputName,
                                const AnalysisOutputs& outputs = {}, ProgressStage* progress = nullptr,
                                FileTimings* timings = nullptr, const LabelsFileWriter* streamedLabels = nullptr);

// The NRRD descriptions of lh.nrrd (L and H per voxel), gradient_magnitude.nrrd (stride: bytes from
// one |g| to the next, 0: packed floats) and labels.nrrd (with the Slicer segment of each label
// of info that has voxels); inputName names the input in their content fields. data may be null
// (a header for a payload written in pieces).
NrrdArray lhNrrdArray(const Geometry& g, const LhSample* data, const std::string& inputName);
NrrdArray gradientMagnitudeNrrdArray(const Geometry& g, const float* data, std::size_t stride, const std::string& inputName);
NrrdArray labelsNrrdArray(const Geometry& g, const std::vector<LabelInfo>& info, const uint16_t* data,
                          const std::string& inputName);

// The content of clusters.json: the parameters, the clustered histogram's extent, the clusters
// and (when c is labelled) the labels. The Python module gives the same to its users.
nlohmann::ordered_json clustersJson(const Classification& c, const LhHistogram& full);

// What `lhvis trace --json` prints about voxel (i, j, k)'s trace, without the plot's file name:
// its value, L, H, f'', the mirrored pair, why each path stopped, and both paths' points.
nlohmann::ordered_json traceJson(const LhTrace& t, int64_t i, int64_t j, int64_t k);

// Removes dir/report.json (InputError when it cannot): done before the files of a new analysis are
// written, so that an interrupted rewrite does not leave a folder that reads as complete.
void removeAnalysisReport(const std::filesystem::path& dir);

// report.json, written last: "files", every file written before it (the keys of writeFiles) with its
// size in bytes, the input, every analysis and classification parameter (histogramBins: the side
// actually clustered), the outputs written, the cache hits and the seconds per stage (timings) and
// per file written (writeFiles, as timings_s.write_files), and the process' peak resident memory in
// MiB at the end of each stage (peak_resident_mib).
// What the report says about the input volume: its grid, type, value range and the histograms' range.
struct VolumeSummary {
  Geometry geometry;
  VoxelType type = VoxelType::UInt8;
  ValueRange range, histogramRange;
};
VolumeSummary volumeSummary(const Volume& v, const AnalysisOptions& o);
// extra (may be null): more top-level fields (a streamed analysis' "streaming").
void writeReport(const std::filesystem::path& path, const std::string& input, const std::string& format,
                 const VolumeSummary& v, const AnalysisOptions& o, const AnalysisResult& r, const ClassificationOptions& co,
                 int histogramBins, const std::map<std::string, double>& timings, const FileTimings& writeFiles = {},
                 const AnalysisOutputs& outputs = {}, const std::map<std::string, double>& peakResidentMiB = {},
                 const nlohmann::ordered_json* extra = nullptr);

// Rewrites the "files" list of dir/report.json (when there is one): the names in drop leave it,
// those in add come in with their current sizes. `lhvis cluster` drops the classification's files
// before rewriting them and adds them back after, so that an interrupted re-clustering leaves a
// report that lists no file it does not describe. Throws InputError when the report cannot be
// read or written.
void updateReportFiles(const std::filesystem::path& dir, const std::vector<std::string>& drop,
                       const std::vector<std::string>& add);

// What a report.json records, as options again.
struct AnalysisReport {
  std::string inputPath;  // absolute when it was recorded so
  std::string format;
  AnalysisOptions analysis;  // lhBins: the bins the histograms were built with
  int histogramSize = 128;   // the side that was clustered
  bool mirrored = false;
  ValueRange range;          // the input's value range
  ValueRange histogramRange; // the range the histograms span (range unless analysis.histogramPercentile)
  Vec3d kernelAxisScale{1, 1, 1};  // the matched kernel's scales as applied (KernelUnits::Auto)
  double tailThresholdApplied = 0;  // the faint tails' threshold as applied (AnalysisOptions::tailFromNoise); 0: none
  NoiseEstimate noise;              // the noise it was taken from (not measured: cubes 0)
};
// Throws InputError naming the file when it is not an lhvis report, and naming the folder when the
// folder is incomplete: no report.json ("incomplete analysis folder: no report.json (an interrupted
// lhvis analyze?)" when other analysis files are there), or a file the report lists is missing.
AnalysisReport readAnalysisReport(const std::filesystem::path& reportPath);

}  // namespace lhvis
