#include "session/visibility_probe.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/error.hpp"
#include "session/ranks.hpp"

namespace lhvis {

ProbeSamples emptyProbeSamples(const Dims& volume) {
  ProbeSamples s;
  s.volume = volume;
  s.step = visibilityProbeStep(volume);
  s.dims = visibilityProbeDims(volume, s.step);
  const auto n = static_cast<std::size_t>(s.dims.count());
  s.lh.assign(n, LhSample{0, 0});
  s.positiveSecondDerivative.assign(n, 0);
  s.magnitude.assign(n, 0.0f);
  return s;
}

ProbeSamples probeSamples(const LhField& lh, const std::function<float(std::size_t)>& magnitude) {
  ProbeSamples s = emptyProbeSamples(lh.dims);
  const bool d2 = lh.secondDerivative.size() == lh.values.size();
  addProbeSamples(s, 0, lh.dims.y, 0, lh.dims.z, [&](int64_t x, int64_t y, int64_t z, LhSample& v, bool& positive, float& m) {
    const auto i = static_cast<std::size_t>(lh.dims.index(x, y, z));
    v = lh.values[i];
    positive = d2 && lh.secondDerivative[i] > 0.0f;
    m = magnitude(i);
  });
  return s;
}

void gatherProbeSamples(ProbeSamples& s, Ranks& ranks) {
  if (ranks.size() == 1) return;
  // Two words per sample: L and H's bits, and |g|'s bits with the side; sums of one non-zero term.
  std::vector<uint64_t> words(2 * s.lh.size());
  for (std::size_t i = 0; i < s.lh.size(); ++i) {
    uint32_t l, h, m;
    std::memcpy(&l, &s.lh[i].low, 4);
    std::memcpy(&h, &s.lh[i].high, 4);
    std::memcpy(&m, &s.magnitude[i], 4);
    words[2 * i] = (uint64_t{l} << 32) | h;
    words[2 * i + 1] = (uint64_t{m} << 1) | s.positiveSecondDerivative[i];
  }
  ranks.sum(words, false);
  if (ranks.rank() != 0) return;
  for (std::size_t i = 0; i < s.lh.size(); ++i) {
    const auto l = static_cast<uint32_t>(words[2 * i] >> 32), h = static_cast<uint32_t>(words[2 * i]);
    const auto m = static_cast<uint32_t>(words[2 * i + 1] >> 1);
    std::memcpy(&s.lh[i].low, &l, 4);
    std::memcpy(&s.lh[i].high, &h, 4);
    std::memcpy(&s.magnitude[i], &m, 4);
    s.positiveSecondDerivative[i] = static_cast<uint8_t>(words[2 * i + 1] & 1u);
  }
}

double probeGradientReference(const ProbeSamples& s, double percentile) {
  if (s.magnitude.empty()) return 0;
  std::vector<float> m(s.magnitude);
  const auto n = static_cast<double>(m.size());
  const auto k = static_cast<std::size_t>(std::clamp(std::ceil(percentile / 100.0 * n) - 1.0, 0.0, n - 1.0));
  std::nth_element(m.begin(), m.begin() + static_cast<std::ptrdiff_t>(k), m.end());
  return m[k];
}

VisibilityProbe visibilityProbe(const Classification& c, const LhHistogram& full, const ProbeSamples& s, double reference) {
  VisibilityProbe p;
  p.dims = s.dims;
  p.step = s.step;
  const std::size_t n = s.lh.size();
  p.cluster.resize(n);
  p.weight.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    LhSample v = s.lh[i];
    if (c.options.mirrored && s.positiveSecondDerivative[i]) std::swap(v.low, v.high);
    p.cluster[i] = c.voxelCluster[static_cast<std::size_t>(classifiedBin(c, full, v))];
    p.weight[i] = reference > 0 ? static_cast<float>(std::min(1.0, s.magnitude[i] / reference)) : 1.0f;
  }
  return p;
}

}  // namespace lhvis
