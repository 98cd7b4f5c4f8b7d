#pragma once
// The files `lhvis analyze` writes (shared with `lhvis cluster`).
#include <filesystem>
#include <string>

#include "analysis/pipeline.hpp"

namespace lhvis::cli {

// lh.nrrd, gradient_magnitude.nrrd, lh_histogram(.nrrd|.png|_gray.png), lh_histogram_mirrored(.nrrd|.png).
// progress (may be null) advances by one per file.
void writeAnalysisOutputs(const std::filesystem::path& dir, const Volume& v, const AnalysisResult& r,
                          const std::string& inputName, ProgressStage* progress = nullptr);
inline constexpr int kAnalysisOutputFiles = 7;
// A 2D NRRD of counts with axis mins/maxs in intensity units.
void writeHistogramNrrd(const std::filesystem::path& path, const LhHistogram& h, const std::string& content);
// The analysis options recorded in a report.json (the inverse of writeReport's "parameters").
AnalysisOptions analysisOptionsFromReport(const std::filesystem::path& reportPath);

// The input volume's path recorded in a report.json (absolute when it was recorded so).
std::string reportInputPath(const std::filesystem::path& reportPath);

// report.json
void writeReport(const std::filesystem::path& path, const std::string& input, const std::string& format, const Volume& v,
                 const AnalysisOptions& o, const AnalysisResult& r);

}  // namespace lhvis::cli
