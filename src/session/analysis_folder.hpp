#pragma once
// The analysis folder: the files `lhvis analyze` writes (LH values, gradient magnitude, histograms
// and their pictures, clusters, labels for 3D Slicer, the automatic transfer function, the report),
// and reading its report back (what `lhvis cluster` and Session::openAnalysisFolder need). The
// Session calls these; they are public for tests and tools that write single files.
#include <filesystem>
#include <map>
#include <string>

#include "analysis/classification.hpp"
#include "analysis/pipeline.hpp"
#include "core/progress.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis {

// lh.nrrd, gradient_magnitude.nrrd, lh_histogram(.nrrd|.png|_gray.png), lh_histogram_mirrored(.nrrd|.png):
// kAnalysisOutputFiles files; progress (may be null) advances by one per file. inputName names
// the input in the files' content fields (its file name is used).
void writeAnalysisOutputs(const std::filesystem::path& dir, const Volume& v, const AnalysisResult& r,
                          const std::string& inputName, ProgressStage* progress = nullptr);
inline constexpr int kAnalysisOutputFiles = 7;

// A 2D NRRD of counts with axis mins/maxs in intensity units (the histogram's extent).
void writeHistogramNrrd(const std::filesystem::path& path, const LhHistogram& h, const std::string& content);

// clusters.json, labels.nrrd (a Slicer segmentation, also as labels.seg.nrrd), labels.ctbl,
// lh_clusters.png and tf.json (tf). Expects a labelled classification of full (the histogram it
// clustered, at full resolution).
void writeClassificationOutputs(const std::filesystem::path& dir, const Geometry& geometry, const LhHistogram& full,
                                const Classification& c, const LhTransferFunction& tf, const std::string& inputName);

// report.json: the input, every analysis and classification parameter (histogramBins: the side
// actually clustered), the cache hits and the seconds per stage.
void writeReport(const std::filesystem::path& path, const std::string& input, const std::string& format, const Volume& v,
                 const AnalysisOptions& o, const AnalysisResult& r, const ClassificationOptions& co, int histogramBins,
                 const std::map<std::string, double>& timings);

// What a report.json records, as options again.
struct AnalysisReport {
  std::string inputPath;  // absolute when it was recorded so
  std::string format;
  AnalysisOptions analysis;  // lhBins: the bins the histograms were built with
  int histogramSize = 128;   // the side that was clustered
  bool mirrored = false;
  ValueRange range;          // the input's value range (the histograms span it)
};
// Throws InputError naming the file when it is missing or not an lhvis report.
AnalysisReport readAnalysisReport(const std::filesystem::path& reportPath);

}  // namespace lhvis
