#pragma once
// The analysis flags shared by analyze, trace, sweep and render --tf auto.
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "analysis/pipeline.hpp"
#include "core/artifact_store.hpp"

namespace lhvis::cli {

struct AnalysisCliOptions {
  std::string kernel = "gaussian";
  double sigma = 1.0;
  int radius = 0;
  std::string integrator = "heun";
  double step = 1.0;
  double maxLength = 32.0;
  double gradientThreshold = 0.02;
  double monotonicThreshold = 0.001;
  double riseThreshold = 0.005;
  bool noRiseCriterion = false;
  std::string secondDerivative = "gradmag";
  int lhBins = 0;
  int histogramSize = 128;
  bool mirrored = false;
  bool noCache = false;
  std::string cacheDir;
  std::string stepFlag = "--step";  // the flag's name, for messages
};

// stepFlag names the integration-step flag (render uses --step for its sample distance).
void addAnalysisOptions(CLI::App* cmd, AnalysisCliOptions& o, const std::string& stepFlag = "--step");
// Throws InputError naming the flag for unknown names.
AnalysisOptions toAnalysisOptions(const AnalysisCliOptions& o);
// The cache to use (null with --no-cache).
std::unique_ptr<ArtifactStore> openCache(const AnalysisCliOptions& o);

}  // namespace lhvis::cli
