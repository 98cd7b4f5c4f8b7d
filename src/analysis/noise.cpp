#include "analysis/noise.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include <fmt/format.h>

#include "analysis/edge_width.hpp"
#include "analysis/lh.hpp"

namespace lhvis {
namespace {

// The differences a cube gives: along x, of disjoint pairs of voxels (x0, x0 + 1), (x0 + 2, x0 + 3),
// so that they are independent: kNoiseCube / 2 per row, kNoiseCube^2 rows.
constexpr int kPairsPerRow = kNoiseCube / 2;
constexpr int kCubeDifferences = kPairsPerRow * kNoiseCube * kNoiseCube;

// The median of a chi-square of k degrees of freedom over k (Wilson and Hilferty).
double chiSquareMedianOverDof(double k) { return std::pow(1 - 2 / (9 * k), 3); }

double sumOfSquares(const Kernel1D& k) {
  double s = 0;
  for (float w : k.taps) s += static_cast<double>(w) * w;
  return s;
}

}  // namespace

NoiseEstimate estimateNoise(const Volume& v, int64_t z0, int64_t z1) {
  NoiseEstimate e;
  const Dims& whole = v.dims();
  z0 = std::clamp<int64_t>(z0, 0, whole.z), z1 = std::clamp<int64_t>(z1, z0, whole.z);
  const EdgeColumns c = edgeWidthColumns(whole);
  const int64_t nx = c.nx / kNoiseCube, ny = c.ny / kNoiseCube, nz = (z1 - z0) / kNoiseCube;
  if (nx <= 0 || ny <= 0 || nz <= 0) return e;
  const int64_t sy = whole.x, sz = whole.x * whole.y;
  std::vector<double> variances;
  variances.reserve(static_cast<std::size_t>(nx * ny * nz));
  dispatchVoxelType(v.type(), [&](auto tag) {
    using T = decltype(tag);
    const T* f = v.data<T>() + z0 * sz + c.y0 * sy + c.x0;
    for (int64_t bz = 0; bz < nz; ++bz)
      for (int64_t by = 0; by < ny; ++by)
        for (int64_t bx = 0; bx < nx; ++bx) {
          double sum = 0;
          for (int z = 0; z < kNoiseCube; ++z)
            for (int y = 0; y < kNoiseCube; ++y) {
              const T* row = f + (bz * kNoiseCube + z) * sz + (by * kNoiseCube + y) * sy + bx * kNoiseCube;
              for (int p = 0; p < kPairsPerRow; ++p) {
                const double d = static_cast<double>(row[2 * p + 1]) - static_cast<double>(row[2 * p]);
                sum += d * d;
              }
            }
          // Non-finite values (a float volume's NaN) and constant cubes say nothing of the noise.
          if (sum > 0 && std::isfinite(sum)) variances.push_back(sum / (2.0 * kCubeDifferences));
        }
  });
  e.cubes = static_cast<int64_t>(variances.size());
  if (!e.measured()) return e;
  // The lower median: a value of the multiset.
  auto mid = variances.begin() + static_cast<std::ptrdiff_t>((variances.size() - 1) / 2);
  std::nth_element(variances.begin(), mid, variances.end());
  e.sigma = std::sqrt(*mid / chiSquareMedianOverDof(kCubeDifferences));
  return e;
}

NoiseEstimate estimateNoise(const Volume& v) {
  const auto [z0, z1] = edgeWidthBlock(v.dims());
  return estimateNoise(v, z0, z1);
}

double noiseGradientQuantile(double sigma, const DerivativeOptions& applied, const Vec3d& spacing) {
  double smooth[3], derivative[3];
  for (int a = 0; a < 3; ++a) {
    const DerivativeOptions axis = applied.forAxis(spacing, a);
    smooth[a] = sumOfSquares(derivativeKernel(axis, 0));
    derivative[a] = sumOfSquares(derivativeKernel(axis, 1));
  }
  // Each component's variance per sigma^2, per mm^2.
  double s2 = 0, s4 = 0;
  for (int a = 0; a < 3; ++a) {
    const double var = derivative[a] * smooth[(a + 1) % 3] * smooth[(a + 2) % 3] / (spacing[a] * spacing[a]);
    s2 += var, s4 += var * var;
  }
  if (!(s2 > 0)) return 0;
  // |g|^2 / sigma^2 = sum_a var_a X_a^2, X_a standard normal: about c chi-square(nu) with the same
  // mean and variance (Satterthwaite), its quantile by Wilson and Hilferty.
  const double nu = s2 * s2 / s4, c = s4 / s2;
  constexpr double z = 3.090232306167813;  // the standard normal's 0.999-quantile
  static_assert(kNoiseGradientQuantile == 0.999);
  const double h = 2 / (9 * nu);
  const double q = nu * std::pow(std::max(0.0, 1 - h + z * std::sqrt(h)), 3);
  return sigma * std::sqrt(c * q);
}

double noiseTailThreshold(const LhOptions& traced, const NoiseEstimate& noise, double width, const Vec3d& spacing) {
  const double own = traced.tailGradientThreshold;
  if (!traced.tails() || !noise.measured() || !(width > 0)) return own;
  const double voxelMm = std::min({spacing.x, spacing.y, spacing.z});
  const double fraction = noiseGradientQuantile(noise.sigma, traced.derivatives, spacing) * voxelMm / width;
  return std::clamp(fraction, kNoiseTailLowest * own, own);
}

std::string noiseTailNote(double applied, double requested, const NoiseEstimate& noise) {
  if (applied == requested || !noise.measured()) return {};
  return fmt::format("the faint tails traced down to |g| {:.4f} of the range per voxel, the {} quantile of the noise's "
                     "(sigma {:.3g}; --no-tail-from-noise: {})",
                     applied, kNoiseGradientQuantile, noise.sigma, requested);
}

}  // namespace lhvis
