#pragma once
// The flags of the analysis (analyze, trace, sweep, render --tf auto) and of the clustering
// (analyze, cluster, sweep, render --tf auto), bound to the library's option structs: their
// defaults are the library's, and the library validates every value (FlagNames maps its fields
// back to these flags).
#include <memory>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "analysis/classification.hpp"
#include "analysis/pipeline.hpp"
#include "cli/cli_common.hpp"
#include "core/artifact_store.hpp"

namespace lhvis::cli {

struct AnalysisCliOptions {
  AnalysisOptions options;  // numbers bound to the flags directly
  // Names of the enumerations, parsed by toAnalysisOptions (defaults: the library's).
  std::string kernel = std::string(toString(DerivativeOptions{}.kernel));
  std::string integrator = std::string(toString(LhOptions{}.integrator));
  std::string secondDerivative = std::string(toString(LhOptions{}.secondDerivative));
  bool noRiseCriterion = !LhOptions{}.gradientRiseCriterion;
  bool noTailFromNoise = !AnalysisOptions{}.tailFromNoise;
  bool noKernelFromSpread = !AnalysisOptions{}.kernelFromSpread;
  bool noThinLayerHints = !AnalysisOptions{}.thinLayerHints;
  std::string kernelUnits = std::string(toString(DerivativeOptions{}.units));
  std::vector<std::string> thinLayers;  // --thin-layer, parsed by toAnalysisOptions (parseThinLayer)
  bool noCache = false;
  std::string cacheDir;
  // "default" (lhvis' defaults) or "thesis" (the thesis' plain method: the whole value range; the
  // clustering flags' defaults are the thesis' already), parsed by toAnalysisOptions.
  std::string method = "default";
};

// stepFlag names the integration-step flag (render uses --step for its sample distance).
void addAnalysisOptions(CLI::App* cmd, AnalysisCliOptions& o, FlagNames& names, const std::string& stepFlag = "--step");
// The options with the enumerations parsed; throws InputError naming the flag for unknown names.
AnalysisOptions toAnalysisOptions(const AnalysisCliOptions& o);
// The cache to use (null with --no-cache).
std::shared_ptr<ArtifactStore> openCache(bool noCache, const std::string& cacheDir);
inline std::shared_ptr<ArtifactStore> openCache(const AnalysisCliOptions& o) { return openCache(o.noCache, o.cacheDir); }

struct ClassifyCliOptions {
  ClassificationOptions options;  // numbers and switches bound to the flags directly
  std::string kernel = std::string(toString(MeanShiftOptions{}.kernel));
  bool bandwidthInBins = false;
  std::string boundaryWeights = std::string(toString(ClassificationOptions{}.boundaryWeighting));
  // --balance-visibility; negative: the method's (lhvis' default, 0 for --method thesis).
  double balanceVisibility = -1;
  std::optional<double> modeMergeDistance;  // unset: the method's (2 bins; --method thesis: 1)
  bool noHoldersApart = false;  // --no-holders-apart (off with --method thesis too)
  bool noReclaim = false;       // --no-reclaim-boundary-bins (off with --method thesis too)
  bool noMerge = false;         // --no-merge-misplaced-modes (off with --method thesis too)
  bool noFoldHalos = false;     // --no-fold-material-halos (off with --method thesis too)
  bool noRecover = false;       // --no-recover-boundaries (off with --method thesis too)
  bool noNecks = false;         // --no-split-holder-necks (off with --method thesis too)
  bool noFadeOccluders = false;  // --no-fade-occluders
  bool noRoom = false;           // --no-room-for-capped
};

// The clustering flags. withHistogramFlags adds --histogram-size and --mirrored (analyze, sweep,
// render); `lhvis cluster` has its own, which default to the analysis folder's.
void addClassifyOptions(CLI::App* cmd, ClassifyCliOptions& o, FlagNames& names, bool withHistogramFlags = true);
// The options with the kernel parsed and the bandwidth's unit set; throws InputError naming
// --kernel for an unknown name. method: --method's value ("thesis": the options lhvis added to
// the thesis' method are off unless given).
ClassificationOptions toClassificationOptions(const ClassifyCliOptions& o, const std::string& method = "default");

}  // namespace lhvis::cli
