#pragma once
// The preprocessing pipeline of thesis figure 4.1 up to the LH histograms: derivatives, second
// directional derivatives, LH values, histograms. Each derived array is taken from the artifact
// store when the same input and parameters were seen before, else computed and stored.
#include <map>
#include <string>
#include <vector>

#include "analysis/derivatives.hpp"
#include "analysis/lh.hpp"
#include "analysis/lh_histogram.hpp"
#include "core/artifact_store.hpp"
#include "core/progress.hpp"
#include "core/volume.hpp"

namespace lhvis {

struct AnalysisOptions {
  LhOptions lh;
  int lhBins = 0;           // full-resolution bins per axis; 0: defaultLhBins(volume)
  int histogramSize = 128;  // the downsampled histogram that is clustered (at most 256)
  bool clusterMirrored = false;  // cluster the mirrored histogram instead of the standard one
};

struct AnalysisResult {
  GradientField gradient;
  LhField lh;                    // with f'' per voxel
  LhHistogram histogram;         // full resolution, standard
  LhHistogram mirroredHistogram; // full resolution, mirrored (thesis 4.4.2)
  LhHistogram clusterHistogram;  // downsampled copy of the one to cluster
  std::map<std::string, double> timings;  // seconds per stage: derivatives, second_derivative, lh, histogram
  std::map<std::string, bool> cacheHits;  // gradient, second_derivative, lh
};

// A canonical text of every parameter that affects the arrays (part of the cache keys and report).
std::string describeParameters(const AnalysisOptions& o);

// The gradient (from the store when there, else computed and stored); hit reports which.
GradientField gradientCached(const Volume& v, const DerivativeOptions& o, ArtifactStore* store, const TaskContext& ctx,
                             bool* hit = nullptr);
// f'' along the gradient per voxel, likewise cached.
std::vector<float> secondDerivativeCached(const Volume& v, const GradientField& g, const LhOptions& o, ArtifactStore* store,
                                          const TaskContext& ctx, bool* hit = nullptr);

// Runs the pipeline. store may be null (no cache). Throws InputError for bad options,
// CancelledError when ctx's token is set.
AnalysisResult analyzeVolume(const Volume& v, const AnalysisOptions& o, ArtifactStore* store, const TaskContext& ctx = {});

}  // namespace lhvis
