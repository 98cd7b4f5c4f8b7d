#include "cli/analysis_options.hpp"

#include "io/disk_cache.hpp"

namespace lhvis::cli {

void addAnalysisOptions(CLI::App* cmd, AnalysisCliOptions& o, FlagNames& names, const std::string& stepFlag) {
  const std::string g = "Analysis";
  LhOptions& lh = o.options.lh;
  cmd->add_option("--derivative", o.kernel, "Derivative kernel: central, sobel, gaussian (thesis 4.1.1)")->group(g)->capture_default_str();
  cmd->add_option("--sigma", lh.derivatives.sigma, "Gaussian kernel sigma in voxels")->group(g)->capture_default_str();
  cmd->add_option("--radius", lh.derivatives.radius, "Gaussian kernel radius in voxels (0: ceil(4 sigma))")->group(g)->capture_default_str();
  cmd->add_option("--integrator", o.integrator, "Path integrator: euler, rk2 (Ralston, thesis Eq. 4.11), heun")
      ->group(g)
      ->capture_default_str();
  cmd->add_option(stepFlag, lh.step, "Integration step h in voxels")->group(g)->capture_default_str();
  cmd->add_option("--max-length", lh.maxLength, "Maximum path length in voxels, each direction")->group(g)->capture_default_str();
  cmd->add_option("--gradient-threshold", lh.gradientThreshold,
                  "Homogeneous below this gradient magnitude (fraction of the value range per voxel)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--relative-threshold", lh.relativeGradientThreshold,
                  "Homogeneous also where a path meets a |g| above the voxel's own |g| divided by this: the faint tail "
                  "of a boundary, cut at this fraction of its own peak (0: off, the thesis)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--tail-threshold", lh.tailGradientThreshold,
                  "The faint tails: voxels with |g| between this and the gradient threshold are traced and labelled "
                  "by their L and H, but count as homogeneous in the histograms, so the clusters stay those of the "
                  "gradient threshold (fraction of the value range per voxel; 0: off, the thesis and --method thesis)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--tail-relative", lh.tailRelativeThreshold,
                  "With --tail-threshold: a tail voxel stays homogeneous where a path meets a |g| above its own divided "
                  "by this (0: no such cut)")
      ->group(g)
      ->capture_default_str();
  cmd->add_flag("--no-tail-from-noise", o.noTailFromNoise,
                "Keep --tail-threshold as given; by default it is lowered, down to half of it, to the 0.999-quantile "
                "of the |g| that the values' measured noise gives through the kernel (report.json: noise_sigma, "
                "tail_threshold_applied)")
      ->group(g);
  cmd->add_option("--despike", o.options.despike,
                  "Replace a voxel beyond all 26 neighbours by more than this fraction of the range by their median "
                  "before the derivatives: an isolated spike is no boundary, its halo would be (0: off, as --method thesis)")
      ->group(g)
      ->capture_default_str();
  cmd->add_flag("--no-kernel-from-spread", o.noKernelFromSpread,
                "Keep --sigma and --tail-relative as given; by default they follow the data's point spread, measured "
                "on a central block through a Gaussian of sigma 1 (equal spacing only): a spread wider than --sigma "
                "by a tenth widens the Gaussian kernel to it (at most 1.5 voxels; never narrowed; kept with --thin-layer), one sharper than "
                "0.9 raises the faint tails' cut up to 0.2 at 0.75, so that the labels' bands follow the "
                "partial-volume region; where the strongest edges are thin walls it is not measured and nothing "
                "changes; on thick slices the matched kernel narrows, the tails' cut follows the narrowed axis' "
                "edge width by the same rule (report.json: point_spread_voxels, kernel_sigma_voxels, "
                "tail_relative_applied)")
      ->group(g);
  cmd->add_option("--thin-layer", o.thinLayers,
                  "VALUE[:LOW:HIGH] (repeatable): a layer of this intensity thinner than the blur between materials LOW "
                  "and HIGH, such as a skin of one or two voxels over bone: voxels whose paths ran from nearer LOW than "
                  "VALUE to nearer HIGH than VALUE (without LOW and HIGH: past VALUE by a tenth of the histogram range on "
                  "both sides) get the layer's value as their H (own value below VALUE) or L (report.json: thin_layers)")
      ->group(g);
  cmd->add_flag("--no-thin-layer-hints", o.noThinLayerHints,
                "analyze, render and sweep: leave the thin layers the classification points at as notes; by default, where "
                "no --thin-layer is given and a boundary runs past a material's value with an edge 1.5 to 3 times as "
                "wide as that material's own boundaries (headsq's skin), the analysis runs again with that layer, as "
                "--thin-layer would (a note names it; report.json: thin_layers, thin_layer_hints_applied; off with "
                "--method thesis)")
      ->group(g);
  cmd->add_option("--kernel-units", o.kernelUnits,
                  "Gaussian sigma in voxels of each axis (voxels, the thesis and --method thesis), in mm (voxels of the "
                  "smallest spacing on every axis: isotropic on thick slices), or auto: in voxels, narrowed on an axis "
                  "of coarser spacing whose edges the data show sharper, down to mm (mm where they are sharp to a sample "
                  "beside resolved axes; pictures still shade with the kernel in voxels) (report.json: kernel_sigma_voxels)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--monotonic-threshold", lh.monotonicThreshold,
                  "Noise threshold of the monotonicity criterion (fraction of the value range)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--rise-threshold", lh.gradientRiseThreshold,
                  "Gradient-rise criterion: stop when |g| climbs this much above its minimum (fraction of range per voxel)")
      ->group(g)
      ->capture_default_str();
  cmd->add_flag("--no-rise-criterion", o.noRiseCriterion, "Disable the second stopping criterion (thesis figure 4.4)")->group(g);
  cmd->add_option("--second-derivative", o.secondDerivative, "f'' method: gradmag (thesis Eq. 4.6) or hessian (Eq. 4.7)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--lh-bins", o.options.lhBins, "LH histogram bins per axis (0: one per level up to 1024)")->group(g)->capture_default_str();
  cmd->add_option("--histogram-percentile", o.options.histogramPercentile,
                  "Robust LH histogram range: span the p- to (1-p)-quantile of the values plus a tenth on each side, when "
                  "a sparse tail would take more than half of the range (0: the whole range)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--method", o.method,
                  "default (lhvis' defaults, docs/quality.md) or thesis (the thesis' plain method: the whole value "
                  "range, the kernel in voxels, no tails, reclaimed bins, merged modes, holders apart or balance)")
      ->group(g)
      ->capture_default_str();
  cmd->add_flag("--no-cache", o.noCache, "Neither read nor write the cache of derived data")->group(g);
  cmd->add_option("--cache-dir", o.cacheDir, "Cache folder (default $LHVIS_CACHE_DIR, $XDG_CACHE_HOME/lhvis or ~/.cache/lhvis)")
      ->group(g);
  names.add("DerivativeOptions.sigma", "--sigma");
  names.add("DerivativeOptions.radius", "--radius");
  names.add("LhOptions.step", stepFlag);
  names.add("LhOptions.maxLength", "--max-length");
  names.add("LhOptions.gradientThreshold", "--gradient-threshold");
  names.add("LhOptions.relativeGradientThreshold", "--relative-threshold");
  names.add("LhOptions.tailGradientThreshold", "--tail-threshold");
  names.add("LhOptions.tailRelativeThreshold", "--tail-relative");
  names.add("LhOptions.monotonicThreshold", "--monotonic-threshold");
  names.add("LhOptions.gradientRiseThreshold", "--rise-threshold");
  names.add("AnalysisOptions.lhBins", "--lh-bins");
  names.add("AnalysisOptions.histogramPercentile", "--histogram-percentile");
  names.add("AnalysisOptions.despike", "--despike");
  names.add("LhOptions.thinLayers", "--thin-layer");
}

AnalysisOptions toAnalysisOptions(const AnalysisCliOptions& c) {
  AnalysisOptions o = c.options;
  const auto units = parseKernelUnits(c.kernelUnits);
  if (!units) throw InputError("--kernel-units " + c.kernelUnits, "unknown kernel units (auto, mm, voxels)");
  o.lh.derivatives.units = *units;
  if (c.method == "thesis")
    o.histogramPercentile = 0, o.lh.tailGradientThreshold = 0, o.tailFromNoise = false, o.despike = 0, o.lh.derivatives.units = KernelUnits::Voxels,
    o.kernelFromSpread = false, o.thinLayerHints = false;
  else if (c.method != "default") throw InputError("--method " + c.method, "unknown method (default, thesis)");
  const auto k = parseDerivativeKernel(c.kernel);
  if (!k) throw InputError("--derivative " + c.kernel, "unknown derivative kernel (central, sobel, gaussian)");
  o.lh.derivatives.kernel = *k;
  const auto integ = parseIntegrator(c.integrator);
  if (!integ) throw InputError("--integrator " + c.integrator, "unknown integrator (euler, rk2, heun)");
  o.lh.integrator = *integ;
  o.lh.gradientRiseCriterion = !c.noRiseCriterion;
  if (c.noTailFromNoise) o.tailFromNoise = false;
  if (c.noKernelFromSpread) o.kernelFromSpread = false;
  if (c.noThinLayerHints) o.thinLayerHints = false;
  const auto d2 = parseSecondDerivativeMethod(c.secondDerivative);
  if (!d2) throw InputError("--second-derivative " + c.secondDerivative, "unknown method (gradmag, hessian)");
  o.lh.secondDerivative = *d2;
  for (const std::string& text : c.thinLayers) {
    const std::optional<ThinLayer> layer = parseThinLayer(text);
    if (!layer) throw InputError("--thin-layer " + text, "not VALUE or VALUE:LOW:HIGH (numbers, e.g. 100 or 100:20:200)");
    o.lh.thinLayers.push_back(*layer);
  }
  return o;
}

std::shared_ptr<ArtifactStore> openCache(bool noCache, const std::string& cacheDir) {
  if (noCache) return nullptr;
  return std::make_shared<DiskCache>(cacheDir.empty() ? DiskCache::defaultDirectory() : std::filesystem::path(cacheDir));
}

void addClassifyOptions(CLI::App* cmd, ClassifyCliOptions& o, FlagNames& names, bool withHistogramFlags) {
  const std::string g = "Clustering";
  ClassificationOptions& c = o.options;
  cmd->add_option("--bandwidth", c.meanShift.bandwidth, "Mean shift bandwidth: fraction of the histogram side (thesis: 0.2)")
      ->group(g)
      ->capture_default_str();
  cmd->add_flag("--bandwidth-in-bins", o.bandwidthInBins, "Read --bandwidth in bins instead")->group(g);
  cmd->add_flag("--stable-bandwidth", c.stableBandwidth,
                "Choose the bandwidth per data set: the middle of the widest run of bandwidths from 0.05 to 0.3 that "
                "give the same clusters (clusters.json reports it); --bandwidth is then ignored")
      ->group(g);
  cmd->add_flag("--separate-diagonal", c.separateDiagonal,
                "Cluster the histogram's diagonal (materials) and its off-diagonal part (boundaries) apart")
      ->group(g);
  cmd->add_option("--boundary-weights", o.boundaryWeights,
                  "With --separate-diagonal: weigh each boundary bin by none (its count), sqrt or log (log(1 + count)), "
                  "so that small boundaries keep a cluster of their own")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--kernel", o.kernel, "Mean shift kernel: epanechnikov or normal (thesis Eq. 4.15-4.18)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--min-cluster-size", c.meanShift.minClusterSide,
                  "Thin clusters: merge a cluster whose bounding box is thinner than this many bins into the nearest "
                  "cluster within the bandwidth (thesis fig. 4.5; 0: off)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--mode-merge-distance", o.modeMergeDistance,
                  "Modes of mean shift closer than this many bins are one mode (default 2: the flat window's "
                  "neighbouring fixed points on one maximum; --method thesis: 1)")
      ->group(g);
  cmd->add_option("--min-cluster-voxels", c.meanShift.minClusterFraction,
                  "Merge clusters holding less than this fraction of the voxels into the nearest one within the bandwidth")
      ->group(g)
      ->capture_default_str();
  cmd->add_flag("--split-connected", c.splitConnected, "Give each 26-connected object of a cluster its own label")->group(g);
  cmd->add_flag("--no-holders-apart", o.noHoldersApart,
                "Keep one label per cluster even where one of a boundary cluster's objects runs through the volume (a "
                "holder, a table); by default such holders get labels of their own and are drawn faint (--method "
                "thesis keeps one label per cluster too)")
      ->group(g);
  cmd->add_flag("--no-reclaim-boundary-bins", o.noReclaim,
                "Keep mean shift's basins: by default a histogram bin off the diagonal that a material's basin took "
                "goes to the boundary cluster whose mode is nearer to it than the material's (--method thesis keeps "
                "the basins too)")
      ->group(g);
  cmd->add_flag("--no-merge-misplaced-modes", o.noMerge,
                "Keep every cluster mean shift found: by default a boundary cluster whose voxels lie at most half as "
                "far from another boundary cluster's mode as from its own (a mode the flat window left between a "
                "material's peak and a boundary) merges into that cluster (--method thesis keeps them too)")
      ->group(g);
  cmd->add_flag("--no-fold-material-halos", o.noFoldHalos,
                "Keep a material's halo as a boundary: by default a boundary cluster whose voxels lie mostly (3/4) on "
                "the diagonal, within the bandwidth of a material's mode (the material's own voxels at one side of "
                "its peak, drawn as speckle through it), folds into that material (--method thesis keeps them too)")
      ->group(g);
  cmd->add_flag("--no-split-holder-necks", o.noNecks,
                "With the holders apart or --split-connected: take each 26-connected object as a whole; by default a "
                "holder joined to what it holds by a neck one voxel thin (a specimen resting on it) is split there and "
                "each piece is tested as a holder alone (--method thesis splits nothing either)")
      ->group(g);
  cmd->add_flag("--no-recover-boundaries", o.noRecover,
                "Cluster the whole histogram alone: by default mean shift also runs on the boundary bins apart from "
                "the materials', and a boundary mode found there that lies in a material's basin (a heavy "
                "material absorbed the boundary beside it) becomes a boundary cluster of its own (--method thesis "
                "clusters the whole histogram alone too)")
      ->group(g);
  cmd->add_flag("--no-fade-occluders", o.noFadeOccluders,
                "With the balanced visibility: keep every boundary at half of its opacity or more; by default one in "
                "front of a boundary the balance lifts may fade further, by the share of that boundary's opacity it "
                "absorbs (a shell around a small inner boundary)")
      ->group(g);
  cmd->add_flag("--no-room-for-capped", o.noRoom,
                "With the balanced visibility: leave a lifted boundary at the largest opacity short of its floor; by "
                "default the boundaries not lifted go down together, within their bounds, until it reaches it")
      ->group(g);
  cmd->add_option("--holder-opacity", c.holderOpacity,
                  "Draw holders (objects that run through the volume, cut by two opposite faces with the same "
                  "cross-section all along) with this factor of their opacity in the automatic picture (1: off)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--opacity-by-size", c.opacitySizeExponent,
                  "Automatic opacity by boundary size: the largest opacity times (smallest / own voxels)^this (0: by "
                  "the upper intensity)")
      ->group(g)
      ->capture_default_str();
  cmd->add_option("--balance-visibility", o.balanceVisibility,
                  fmt::format("Balanced automatic opacity: every boundary gets at least half of its share of the picture "
                              "by voxel count to this power, the others keep their proportions (0: off, opacity by the "
                              "upper intensity; default {}, 0 with --method thesis)",
                              ClassificationOptions{}.visibilityExponent))
      ->group(g);
  cmd->add_option("--min-component-size", c.minComponentVoxels, "With --split-connected, and for finding holders: smaller fragments join their neighbour")
      ->group(g)
      ->capture_default_str();
  if (withHistogramFlags) {
    cmd->add_option("--histogram-size", c.histogramSize, "Side of the downsampled histogram that is clustered (<= 256)")
        ->group(g)
        ->capture_default_str();
    cmd->add_flag("--mirrored", c.mirrored, "Cluster the mirrored LH histogram (thesis 4.4.2)")->group(g);
  }
  names.add("MeanShiftOptions.bandwidth", "--bandwidth");
  names.add("MeanShiftOptions.modeMergeDistance", "--mode-merge-distance");
  names.add("MeanShiftOptions.minClusterSide", "--min-cluster-size");
  names.add("MeanShiftOptions.minClusterFraction", "--min-cluster-voxels");
  names.add("ClassificationOptions.minComponentVoxels", "--min-component-size");
  names.add("ClassificationOptions.holderOpacity", "--holder-opacity");
  names.add("ClassificationOptions.stableBandwidth", "--stable-bandwidth");
  names.add("ClassificationOptions.opacitySizeExponent", "--opacity-by-size");
  names.add("ClassificationOptions.visibilityExponent", "--balance-visibility");
  names.add("ClassificationOptions.separateDiagonal", "--separate-diagonal");
  names.add("ClassificationOptions.boundaryWeighting", "--boundary-weights");
  names.add("ClassificationOptions.histogramSize", "--histogram-size");
  names.add("ClassificationOptions.mirrored", "--mirrored");
}

ClassificationOptions toClassificationOptions(const ClassifyCliOptions& c, const std::string& method) {
  ClassificationOptions o = c.options;
  // The method's own settings (thesisClassificationOptions for --method thesis); the --no-... flags
  // turn them off.
  const ClassificationOptions m = method == "thesis" ? thesisClassificationOptions() : ClassificationOptions{};
  o.visibilityExponent = c.balanceVisibility >= 0 ? c.balanceVisibility : m.visibilityExponent;
  o.meanShift.modeMergeDistance = c.modeMergeDistance.value_or(m.meanShift.modeMergeDistance);
  o.holdersApart = !c.noHoldersApart && m.holdersApart;
  o.reclaimBoundaryBins = !c.noReclaim && m.reclaimBoundaryBins;
  o.mergeMisplacedModes = !c.noMerge && m.mergeMisplacedModes;
  o.foldMaterialHalos = !c.noFoldHalos && m.foldMaterialHalos;
  o.recoverBoundaries = !c.noRecover && m.recoverBoundaries;
  o.splitHolderNecks = !c.noNecks && m.splitHolderNecks;
  o.fadeOccluders = !c.noFadeOccluders && m.fadeOccluders;
  o.roomForCapped = !c.noRoom && m.roomForCapped;
  const auto k = parseMeanShiftKernel(c.kernel);
  if (!k) throw InputError("--kernel " + c.kernel, "unknown mean shift kernel (epanechnikov, normal)");
  o.meanShift.kernel = *k;
  const auto w = parseBoundaryWeighting(c.boundaryWeights);
  if (!w) throw InputError("--boundary-weights " + c.boundaryWeights, "unknown boundary weighting (none, sqrt, log)");
  o.boundaryWeighting = *w;
  o.meanShift.lengthUnit = c.bandwidthInBins ? LengthUnit::Bins : LengthUnit::FractionOfSide;
  return o;
}

}  // namespace lhvis::cli
