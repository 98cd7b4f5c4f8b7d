#pragma once
// Balanced visibility (issue 13): the automatic transfer function's boundary opacities chosen so
// that each boundary cluster gets its share of the picture, instead of the outer, large boundaries
// hiding the small inner ones behind them.
//
// A boundary's share of the picture is its part of the opacity accumulated by rays through the
// volume: rays along +x, -x, +y, -y, +z and -z through every column of a probe grid (every step-th
// voxel on each axis), emission-absorption front to back, a sample of opacity a behind
// transmittance T contributing T a to its cluster. The balance gives every boundary i at least a
// floor, half of its share by w_i^exponent (w_i its voxel count): with 0.25, a boundary of 1% of
// the voxels next to one of 65% is sure of about 7% of the picture instead of the 1-2% the
// opacities by intensity leave it; boundaries above their floors keep the proportions the automatic function
// gave them, scaled down together to make room. It is computed on the data's own clusters only:
// nothing here knows a truth.
#include <cstdint>
#include <vector>

#include "core/volume.hpp"

namespace lhvis {

// The probe: per sample (x fastest) the cluster id of its voxel (-1: none, or a cluster that is not
// drawn) and the voxel's gradient weight in [0, 1] (thesis 4.5.3: the renderer's min(1, |g| / ref)).
struct VisibilityProbe {
  Dims dims;     // the probe grid
  int step = 1;  // voxels between neighbouring samples, on every axis
  std::vector<int32_t> cluster;
  std::vector<float> weight;
};

// The step of the probe of a volume: the least one that keeps the probe within maxSamples (at least 1).
inline constexpr int64_t kVisibilityProbeSamples = int64_t{64} * 64 * 64;
int visibilityProbeStep(const Dims& volume, int64_t maxSamples = kVisibilityProbeSamples);
// The probe's sides for a volume and a step: ceil(side / step).
Dims visibilityProbeDims(const Dims& volume, int step);

// The share of each class (cls: per voxel of a grid of dims d, x fastest; -1: none) of the opacity
// accumulated by rays along +x, -x, +y, -y, +z and -z through every column, one sample of opacity
// alpha per voxel, front to back (a sample behind transmittance T contributes T alpha); the
// shares sum to 1 (all 0 when nothing is opaque). The quality suite's visibility score is this
// with the truth's classes.
std::vector<double> rayShares(const Dims& d, const std::vector<float>& alpha, const std::vector<int32_t>& cls,
                              std::size_t classes);

// Each cluster's share (index: cluster id, ids in [0, clusterCount)) of the accumulated opacity,
// where cluster id has opacity opacity[id] per voxel (0: not drawn); one sample stands for step
// voxels, so its opacity is 1 - (1 - a w)^step. The shares sum to 1 (all 0 when nothing is opaque).
std::vector<double> visibilityShares(const VisibilityProbe& probe, const std::vector<float>& opacity);

// How much each cluster hides of the clusters flagged in `of`: for every ray of the probe (as
// visibilityShares casts them, cluster id with opacity opacity[id]), a sample of a flagged
// cluster c with opacity a would contribute a with nothing in front of it; each cluster j in
// front has absorbed a part of the light, its own contribution so far, and takes that part of
// a. Per cluster j the largest, over the flagged clusters c other than j, of what j takes of c's
// opacity over what c's samples would contribute alone, in [0, 1]: 0 for a cluster in front of
// none of them, near 1 for a shell that encloses one.
std::vector<double> hiddenShares(const VisibilityProbe& probe, const std::vector<float>& opacity, const std::vector<bool>& of);

struct VisibilityBalanceOptions {
  // Floors: boundary i gets at least floorFraction * voxels_i^exponent / sum_j voxels_j^exponent of
  // the picture; the others keep the proportions the automatic function gave them.
  double exponent = 0.25;
  double floorFraction = 0.5;
  double minFraction = 0.005;  // smaller clusters (fraction of the balanced clusters' voxels) are left alone
  // No cluster is drawn with less than this fraction of its given opacity (nor below minOpacity):
  // the automatic function's picture stays recognisable (at 0.25 aneurism's main vessels faded to
  // a quarter for the small vessels' speckle; docs/quality.md), at the price of floors not reached.
  double keepFraction = 0.5;
  // keepFraction lowered for a cluster that hides lifted ones: to keepFraction (1 - h), h the
  // largest share of a lifted cluster's opacity that it absorbs in front of it (hiddenShares).
  // false: keepFraction for every cluster.
  bool hiddenFade = true;
  // After the balance, a lifted cluster at maxOpacity still short of its floor gets room: the
  // clusters not lifted go down by one factor, within their bounds, until it reaches the floor.
  // false: such a cluster stays short.
  bool makeRoom = true;
  float maxOpacity = 0.6f;  // the largest opacity any balanced cluster gets (the automatic function's)
  float minOpacity = 0.01f;
  int iterations = 32;
};

// Balances opacity[id] for the clusters with balanced[id] set (sizes: the cluster count), whose
// voxel counts are voxels[id]; the others keep theirs, and so does a balanced cluster the probe
// does not see and one below minFraction. The targets are the shares the given opacities give, with
// the clusters below their floors lifted to them and the others scaled down together (water
// filling); each iteration multiplies every opacity by the square root of its target's odds over its
// share's (odds: x / (1 - x)), within [minOpacity,
// maxOpacity]. When no cluster is below its floor the opacities stay as given. Deterministic (a
// fixed number of iterations, sums in a fixed order).
void balanceVisibility(const VisibilityProbe& probe, const std::vector<double>& voxels, const std::vector<bool>& balanced,
                       std::vector<float>& opacity, const VisibilityBalanceOptions& options = {});

}  // namespace lhvis
