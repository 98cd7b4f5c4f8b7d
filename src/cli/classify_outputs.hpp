#pragma once
// The classification files `lhvis analyze` and `lhvis cluster` write: clusters.json, labels.nrrd
// (a Slicer segmentation; also as labels.seg.nrrd, with labels.ctbl), lh_clusters.png, tf.json.
#include <filesystem>
#include <string>

#include <CLI/CLI.hpp>

#include "analysis/classification.hpp"
#include "analysis/pipeline.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis::cli {

struct ClassifyCliOptions {
  double bandwidth = 0.2;
  bool bandwidthInBins = false;
  std::string kernel = "epanechnikov";
  double minClusterSide = 3;       // bins of the clustered histogram
  double minClusterVoxels = 0;     // fraction of all voxels
  bool splitConnected = false;
  int64_t minComponentVoxels = 1000;
};
void addClassifyOptions(CLI::App* cmd, ClassifyCliOptions& o);
// totalVoxels turns the --min-cluster-voxels fraction into a count.
// histogramSide converts --min-cluster-size (bins) to the bandwidth's unit.
ClassificationOptions toClassificationOptions(const ClassifyCliOptions& o, bool mirrored, int64_t totalVoxels, int histogramSide);

// The full-resolution histogram an analysis clusters: the mirrored one with --mirrored.
const LhHistogram& clusteredHistogram(const AnalysisOptions& ao, const AnalysisResult& r);
// Clusters an analysis of v with these flags and labels its voxels.
Classification classifyAnalysis(const ClassifyCliOptions& o, const AnalysisOptions& ao, const Volume& v, const AnalysisResult& r,
                                const TaskContext& ctx);

// The automatic LH transfer function of a classification (thesis 4.4.5), in the clusters' colours.
LhTransferFunction automaticTransferFunction(const Classification& c);

void writeClassificationOutputs(const std::filesystem::path& dir, const Geometry& geometry, const LhHistogram& full,
                                const Classification& c, const std::string& inputName);

}  // namespace lhvis::cli
