#pragma once
// What the balanced visibility of the automatic transfer function (tf/visibility_balance.hpp,
// ClassificationOptions::visibilityExponent) needs of the analysis: the LH value, the sign of f''
// and |g| of every step-th voxel on each axis. Collected once per analysis, in core from the
// whole arrays or slab by slab (issue 15) from each slab's core voxels: the same samples either way.
#include <cstdint>
#include <functional>
#include <vector>

#include "analysis/classification.hpp"
#include "analysis/derivatives.hpp"
#include "analysis/lh.hpp"
#include "tf/visibility_balance.hpp"

namespace lhvis {

struct ProbeSamples {
  Dims volume;   // the whole grid
  int step = 1;  // visibilityProbeStep(volume)
  Dims dims;     // visibilityProbeDims(volume, step)
  std::vector<LhSample> lh;
  std::vector<uint8_t> positiveSecondDerivative;  // f'' > 0 (the mirrored histogram's side)
  std::vector<float> magnitude;                   // |g|
};

// Sized for a volume, every sample zero.
ProbeSamples emptyProbeSamples(const Dims& volume);
// Adds the samples that lie in whole-grid slices [z0, z1) and rows [y0, y1) (every x):
// at(x, y, z, lh, positiveSecondDerivative, magnitude) fills one voxel's values.
template <class At>
void addProbeSamples(ProbeSamples& s, int64_t y0, int64_t y1, int64_t z0, int64_t z1, const At& at) {
  const int64_t step = s.step;
  for (int64_t pz = (z0 + step - 1) / step; pz * step < z1; ++pz)
    for (int64_t py = (y0 + step - 1) / step; py * step < y1; ++py)
      for (int64_t px = 0; px * step < s.volume.x; ++px) {
        const auto i = static_cast<std::size_t>(s.dims.index(px, py, pz));
        bool positive = false;
        at(px * step, py * step, pz * step, s.lh[i], positive, s.magnitude[i]);
        s.positiveSecondDerivative[i] = positive ? 1 : 0;
      }
}
// The rank's samples into rank 0's (every sample comes from one rank, the others' are zero).
class Ranks;
void gatherProbeSamples(ProbeSamples& s, Ranks& ranks);
// The samples of a whole analysed volume: its LH values (with f'' where computed) and |g| of
// voxel i (x fastest) by magnitude(i).
ProbeSamples probeSamples(const LhField& lh, const std::function<float(std::size_t)>& magnitude);
inline ProbeSamples probeSamples(const LhField& lh, const GradientField& gradient) {
  return probeSamples(lh, [&](std::size_t i) { return gradient.samples[i].magnitude; });
}

// The reference of the gradient weighting for the balance: the percentile (in (0, 100]) of the
// samples' |g| (the nearest rank), the same in core and slab by slab.
double probeGradientReference(const ProbeSamples& s, double percentile);

// The probe of a classification: each sample's cluster (its bin's, by the classification's
// mirroring) and gradient weight min(1, |g| / reference) (1 everywhere when reference <= 0).
VisibilityProbe visibilityProbe(const Classification& c, const LhHistogram& full, const ProbeSamples& s, double reference);

}  // namespace lhvis
