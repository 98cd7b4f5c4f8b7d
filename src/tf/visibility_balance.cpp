#include "tf/visibility_balance.hpp"

#include <algorithm>
#include <cmath>

#include "core/error.hpp"
#include "core/parallel.hpp"

namespace lhvis {

int visibilityProbeStep(const Dims& volume, int64_t maxSamples) {
  int step = 1;
  while (visibilityProbeDims(volume, step).count() > std::max<int64_t>(1, maxSamples)) ++step;
  return step;
}

Dims visibilityProbeDims(const Dims& volume, int step) {
  const auto side = [step](int64_t n) { return (n + step - 1) / step; };
  return Dims{side(volume.x), side(volume.y), side(volume.z)};
}

namespace {

// The rays of rayShares over a grid d: along +x, -x, +y, -y, +z and -z through every column, one
// sample per voxel, front to back. newRay() makes a ray's state; ray(acc, i) visits sample i (its
// index in d) and returns false to end the ray early; acc holds `width` partial sums, one set per
// line of columns (fixed chunks), added in order into the result: the same for any thread count.
template <class NewRay>
std::vector<double> sumAlongRays(const Dims& d, std::size_t width, NewRay newRay) {
  const int64_t sides[3] = {d.x, d.y, d.z};
  const int64_t stride[3] = {1, d.x, d.x * d.y};
  std::vector<double> sum(width, 0.0);
  for (int axis = 0; axis < 3; ++axis) {
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    std::vector<std::vector<double>> part(static_cast<std::size_t>(sides[v]), std::vector<double>(width, 0.0));
    parallelFor(0, sides[v], 1, [&](int64_t v0, int64_t v1) {
      for (int64_t iv = v0; iv < v1; ++iv) {
        std::vector<double>& acc = part[static_cast<std::size_t>(iv)];
        for (int64_t iu = 0; iu < sides[u]; ++iu)
          for (int dir = 0; dir < 2; ++dir) {
            auto ray = newRay();
            for (int64_t s = 0; s < sides[axis]; ++s) {
              const int64_t w = dir == 0 ? s : sides[axis] - 1 - s;
              if (!ray(acc, static_cast<std::size_t>(iu * stride[u] + iv * stride[v] + w * stride[axis]))) break;
            }
          }
      }
    });
    for (const auto& p : part)
      for (std::size_t x = 0; x < width; ++x) sum[x] += p[x];
  }
  return sum;
}

}  // namespace

std::vector<double> rayShares(const Dims& d, const std::vector<float>& alpha, const std::vector<int32_t>& cls,
                              std::size_t classes) {
  [[maybe_unused]] const auto n = static_cast<std::size_t>(d.count());
  LHVIS_ASSERT(alpha.size() == n && cls.size() == n, "{} voxels, {} opacities, {} classes", n, alpha.size(), cls.size());
  std::vector<double> share = sumAlongRays(d, classes, [&] {
    return [&, transmittance = 1.0](std::vector<double>& acc, std::size_t i) mutable {
      const double a = alpha[i];
      if (a > 0 && cls[i] >= 0 && static_cast<std::size_t>(cls[i]) < classes) {
        acc[static_cast<std::size_t>(cls[i])] += transmittance * a;
        transmittance *= 1 - a;
      }
      return transmittance > 1e-4;
    };
  });
  double total = 0;
  for (double x : share) total += x;
  if (total > 0)
    for (double& x : share) x /= total;
  return share;
}

namespace {

// Each probe sample's opacity for a ray through step voxels of it.
std::vector<float> sampleOpacities(const VisibilityProbe& probe, const std::vector<float>& opacity) {
  const auto n = static_cast<std::size_t>(probe.dims.count());
  LHVIS_ASSERT(probe.cluster.size() == n && probe.weight.size() == n, "probe of {} samples, {} clusters, {} weights", n,
               probe.cluster.size(), probe.weight.size());
  const std::size_t k = opacity.size();
  std::vector<float> alpha(n, 0.0f);
  for (std::size_t i = 0; i < n; ++i) {
    const int32_t c = probe.cluster[i];
    if (c < 0 || static_cast<std::size_t>(c) >= k) continue;
    const double a = std::clamp(static_cast<double>(opacity[static_cast<std::size_t>(c)]) * probe.weight[i], 0.0, 1.0);
    double t = 1;  // (1 - a)^step, by multiplication (step is a small integer)
    for (int s = 0; s < probe.step; ++s) t *= 1 - a;
    alpha[i] = static_cast<float>(1 - t);
  }
  return alpha;
}

}  // namespace

std::vector<double> hiddenShares(const VisibilityProbe& probe, const std::vector<float>& opacity, const std::vector<bool>& of) {
  const std::size_t k = opacity.size();
  LHVIS_ASSERT(of.size() == k, "{} opacities, {} flags", k, of.size());
  const std::vector<float> alpha = sampleOpacities(probe, opacity);
  // sums[c * k + j]: what j absorbed in front of c's samples, times their opacity; sums[k * k + c]
  // (potential): their opacity.
  const std::vector<double> sums = sumAlongRays(probe.dims, k * k + k, [&] {
    return [&, absorbed = std::vector<double>(k, 0.0), transmittance = 1.0](std::vector<double>& acc,
                                                                            std::size_t i) mutable {
      const double a = alpha[i];
      if (a <= 0 || probe.cluster[i] < 0 || static_cast<std::size_t>(probe.cluster[i]) >= k) return true;
      const auto c = static_cast<std::size_t>(probe.cluster[i]);
      if (of[c]) {
        acc[k * k + c] += a;
        for (std::size_t j = 0; j < k; ++j) acc[c * k + j] += a * absorbed[j];
      }
      absorbed[c] += transmittance * a;
      transmittance *= 1 - a;
      return true;
    };
  });
  const double* lost = sums.data();
  const double* potential = sums.data() + k * k;
  std::vector<double> hidden(k, 0.0);
  for (std::size_t c = 0; c < k; ++c)
    if (of[c] && potential[c] > 0)
      for (std::size_t j = 0; j < k; ++j)
        if (j != c) hidden[j] = std::max(hidden[j], lost[c * k + j] / potential[c]);
  return hidden;
}

std::vector<double> visibilityShares(const VisibilityProbe& probe, const std::vector<float>& opacity) {
  const std::vector<float> alpha = sampleOpacities(probe, opacity);
  return rayShares(probe.dims, alpha, probe.cluster, opacity.size());
}

void balanceVisibility(const VisibilityProbe& probe, const std::vector<double>& voxels, const std::vector<bool>& balanced,
                       std::vector<float>& opacity, const VisibilityBalanceOptions& o) {
  const std::size_t k = opacity.size();
  LHVIS_ASSERT(voxels.size() == k && balanced.size() == k, "{} opacities, {} sizes, {} flags", k, voxels.size(),
               balanced.size());
  // A cluster the probe does not see (smaller than its step), or one of less than minFraction of
  // the balanced clusters' voxels (a few voxels of noise no opacity makes a part of the picture),
  // is not balanced: it keeps its opacity and takes no part.
  std::vector<bool> take(balanced);
  {
    std::vector<float> probeOpacity(opacity);
    for (std::size_t c = 0; c < k; ++c)
      if (balanced[c]) probeOpacity[c] = o.maxOpacity;
    const std::vector<double> seen = visibilityShares(probe, probeOpacity);
    double all = 0;
    for (std::size_t c = 0; c < k; ++c)
      if (balanced[c]) all += voxels[c];
    for (std::size_t c = 0; c < k; ++c)
      take[c] = balanced[c] && voxels[c] > o.minFraction * all && seen[c] > 0;
  }
  // The floors: half of each cluster's share by w^exponent.
  std::vector<double> floor(k, 0.0);
  double sum = 0;
  for (std::size_t c = 0; c < k; ++c)
    if (take[c]) sum += floor[c] = std::pow(voxels[c], o.exponent);
  if (sum <= 0) return;
  for (double& f : floor) f *= o.floorFraction / sum;
  // The targets: the shares the opacities give now, with every cluster below its floor lifted to it
  // and the others scaled down together to make room (their proportions, the automatic function's
  // choice, kept); repeated until no scaled cluster falls below its floor (water filling).
  const std::vector<double> start = visibilityShares(probe, opacity);
  double startTotal = 0;
  for (std::size_t c = 0; c < k; ++c)
    if (take[c]) startTotal += start[c];
  if (startTotal <= 0) return;
  std::vector<double> target(k, 0.0);
  std::vector<bool> lifted(k, false);
  for (std::size_t round = 0; round <= k; ++round) {
    double liftedMass = 0, restMass = 0;
    for (std::size_t c = 0; c < k; ++c) {
      if (!take[c]) continue;
      if (lifted[c]) liftedMass += floor[c];
      else restMass += start[c] / startTotal;
    }
    bool changed = false;
    for (std::size_t c = 0; c < k; ++c) {
      if (!take[c]) continue;
      target[c] = lifted[c] ? floor[c] : (restMass > 0 ? start[c] / startTotal * (1 - liftedMass) / restMass : 0);
      if (!lifted[c] && target[c] < floor[c]) lifted[c] = changed = true;
    }
    if (!changed) break;
  }
  // Every cluster at or above its floor: the opacities stay exactly as they were.
  if (std::none_of(lifted.begin(), lifted.end(), [](bool b) { return b; })) return;
  const std::vector<float> given = opacity;
  // A cluster that hides lifted ones may fade further: its bound, keepFraction of its opacity, is
  // lowered by the largest part of a lifted cluster's opacity it absorbs in front of it (the
  // shell around a small inner boundary fades; a boundary beside it, which hides nothing, keeps
  // its bound).
  const std::vector<double> hidden = o.hiddenFade ? hiddenShares(probe, given, lifted) : std::vector<double>(k, 0.0);
  std::vector<float> lowest(k);
  for (std::size_t c = 0; c < k; ++c) {
    const double keep = o.keepFraction * (1 - hidden[c]);
    lowest[c] = std::min(given[c], std::max(o.minOpacity, static_cast<float>(given[c] * keep)));
  }
  // The balanced clusters' part of the picture (the others keep what they have).
  auto inBalanceOf = [&](const std::vector<double>& share) {
    double part = 0;
    for (std::size_t c = 0; c < k; ++c)
      if (take[c]) part += share[c];
    return part;
  };
  for (int it = 0; it < o.iterations; ++it) {
    const std::vector<double> share = visibilityShares(probe, opacity);
    const double inBalance = inBalanceOf(share);
    if (inBalance <= 0) return;
    // Every share within 2% of its target: done (the picture cannot tell the rest).
    bool close = true;
    for (std::size_t c = 0; c < k; ++c)
      if (take[c] && std::abs(share[c] / inBalance - target[c]) > 0.02 * target[c]) close = false;
    if (close) break;
    bool moved = false;
    for (std::size_t c = 0; c < k; ++c) {
      if (!take[c]) continue;
      const double s = share[c] / inBalance;
      // By the odds (share / (1 - share)): a large cluster's share near 1 moves as fast as a small
      // one's near 0. A cluster with no share at all is raised by the most one step allows.
      const auto odds = [](double x) { return x / std::max(1e-12, 1 - x); };
      const double ratio = s > 0 ? std::clamp(odds(target[c]) / odds(s), 1.0 / 16, 16.0) : 16.0;
      const float next =
          std::clamp(static_cast<float>(opacity[c] * std::sqrt(ratio)), lowest[c], std::max(lowest[c], o.maxOpacity));
      if (std::abs(next - opacity[c]) > 1e-3f * opacity[c]) moved = true;
      opacity[c] = next;
    }
    if (!moved) break;  // every opacity at its bound or settled
  }
  if (!o.makeRoom) return;
  // A lifted cluster at the largest opacity can still be short of its floor. Then the clusters
  // that were not lifted go down together, by one factor (each no lower than its bound), until the
  // shortest such cluster reaches its floor or they are all at their bounds; the lifted clusters
  // keep their opacities (their shares only grow). Bisection on the factor: a fixed number of
  // steps, deterministic.
  auto shortest = [&](const std::vector<float>& op) {
    const std::vector<double> share = visibilityShares(probe, op);
    const double inBalance = inBalanceOf(share);
    double least = 1;
    for (std::size_t c = 0; c < k; ++c)
      if (take[c] && lifted[c] && op[c] >= o.maxOpacity && target[c] > 0 && inBalance > 0)
        least = std::min(least, share[c] / inBalance / target[c]);
    return least;
  };
  if (shortest(opacity) >= 0.98) return;
  const std::vector<float> settled = opacity;
  auto scaled = [&](double f) {
    std::vector<float> op(settled);
    for (std::size_t c = 0; c < k; ++c)
      if (take[c] && !lifted[c]) op[c] = std::min(settled[c], std::max(lowest[c], static_cast<float>(settled[c] * f)));
    return op;
  };
  double lo = 0, hi = 1;  // shortest(scaled(hi)) < 1; scaled(lo): every such cluster at its bound
  if (shortest(scaled(lo)) < 1) {
    opacity = scaled(lo);
    return;
  }
  for (int step = 0; step < 12; ++step) {
    const double mid = 0.5 * (lo + hi);
    (shortest(scaled(mid)) < 1 ? hi : lo) = mid;
  }
  opacity = scaled(lo);
}

}  // namespace lhvis
