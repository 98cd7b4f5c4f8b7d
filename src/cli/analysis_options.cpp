#include "cli/analysis_options.hpp"

#include "io/disk_cache.hpp"

namespace lhvis::cli {

void addAnalysisOptions(CLI::App* cmd, AnalysisCliOptions& o, const std::string& stepFlag) {
  const std::string g = "Analysis";
  o.stepFlag = stepFlag;
  cmd->add_option("--derivative", o.kernel, "Derivative kernel: central, sobel, gaussian (thesis 4.1.1)")->group(g)->capture_default_str();
  cmd->add_option("--sigma", o.sigma, "Gaussian kernel sigma in voxels")->group(g)->capture_default_str();
  cmd->add_option("--radius", o.radius, "Gaussian kernel radius in voxels (0: ceil(4 sigma))")->group(g)->capture_default_str();
  cmd->add_option("--integrator", o.integrator, "Path integrator: euler, rk2 (Ralston, thesis Eq. 4.11), heun")
      ->group(g)
      ->capture_default_str();
  cmd->add_option(stepFlag, o.step, "Integration step h in voxels")->group(g)->capture_default_str();
  cmd->add_option("--max-length", o.maxLength, "Maximum path length in voxels, each direction")->group(g)->capture_default_str();
  cmd->add_option("--gradient-threshold", o.gradientThreshold,
                  "Homogeneous below this gradient magnitude (fraction of the value range per voxel)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--monotonic-threshold", o.monotonicThreshold,
                  "Noise threshold of the monotonicity criterion (fraction of the value range)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--rise-threshold", o.riseThreshold,
                  "Gradient-rise criterion: stop when |g| climbs this much above its minimum (fraction of range per voxel)")
      ->group(g)
      ->capture_default_str();
  cmd->add_flag("--no-rise-criterion", o.noRiseCriterion, "Disable the second stopping criterion (thesis figure 4.4)")->group(g);
  cmd->add_option("--second-derivative", o.secondDerivative, "f'' method: gradmag (thesis Eq. 4.6) or hessian (Eq. 4.7)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--lh-bins", o.lhBins, "LH histogram bins per axis (0: one per level up to 1024)")->group(g)->capture_default_str();
  cmd->add_option("--histogram-size", o.histogramSize, "Side of the downsampled histogram that is clustered (<= 256)")
      ->group(g)
      ->capture_default_str();
  cmd->add_flag("--mirrored", o.mirrored, "Cluster the mirrored LH histogram (thesis 4.4.2)")->group(g);
  cmd->add_flag("--no-cache", o.noCache, "Neither read nor write the cache of derived data")->group(g);
  cmd->add_option("--cache-dir", o.cacheDir, "Cache folder (default $LHVIS_CACHE_DIR, $XDG_CACHE_HOME/lhvis or ~/.cache/lhvis)")
      ->group(g);
}

AnalysisOptions toAnalysisOptions(const AnalysisCliOptions& c) {
  AnalysisOptions o;
  const auto k = parseDerivativeKernel(c.kernel);
  if (!k) throw InputError("--derivative " + c.kernel, "unknown derivative kernel (central, sobel, gaussian)");
  o.lh.derivatives.kernel = *k;
  o.lh.derivatives.sigma = c.sigma;
  o.lh.derivatives.radius = c.radius;
  const auto integ = parseIntegrator(c.integrator);
  if (!integ) throw InputError("--integrator " + c.integrator, "unknown integrator (euler, rk2, heun)");
  if (!(c.step > 0)) throw InputError(c.stepFlag, "the integration step must be positive");
  o.lh.integrator = *integ;
  o.lh.step = c.step;
  o.lh.maxLength = c.maxLength;
  o.lh.gradientThreshold = c.gradientThreshold;
  o.lh.monotonicThreshold = c.monotonicThreshold;
  o.lh.gradientRiseThreshold = c.riseThreshold;
  o.lh.gradientRiseCriterion = !c.noRiseCriterion;
  const auto d2 = parseSecondDerivativeMethod(c.secondDerivative);
  if (!d2) throw InputError("--second-derivative " + c.secondDerivative, "unknown method (gradmag, hessian)");
  o.lh.secondDerivative = *d2;
  o.lhBins = c.lhBins;
  o.histogramSize = c.histogramSize;
  o.clusterMirrored = c.mirrored;
  return o;
}

std::unique_ptr<ArtifactStore> openCache(const AnalysisCliOptions& o) {
  if (o.noCache) return nullptr;
  return std::make_unique<DiskCache>(o.cacheDir.empty() ? DiskCache::defaultDirectory() : std::filesystem::path(o.cacheDir));
}

}  // namespace lhvis::cli
