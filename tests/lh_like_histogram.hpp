#pragma once
// Synthetic LH histograms (thesis 2.5, 4.2) for the mean shift tests and benchmarks: the structure of
// the downsampled LH histogram of a CT scan, with known materials, made without tracing a volume.
//
// - Homogeneous voxels (L = H = f) lie exactly on the diagonal: a heavy peak at each material's
//   intensity, spread along the diagonal by the noise.
// - Boundary voxels between materials a < b lie above the diagonal around (F_L, F_H) = (a, b):
//   elongated blobs (the thesis' tooth and hand clusters are elongated), compact ones (engine),
//   and faint streaks from each boundary blob to the diagonal where paths stopped early.
// - Sparse bins with one to three voxels anywhere above the diagonal: the noise of a real scan.
// Expected counts are rounded stochastically with a counter-based hash, so the same options give
// the same histogram on any machine and the counts are integers (voxel counts).
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "analysis/mean_shift.hpp"

namespace lhvis::test {

struct LhLikeHistogramOptions {
  int size = 128;             // bins per side
  double totalWeight = 4e6;   // voxels (the sum of the expected counts, noise voxels not counted)
  double noiseFraction = 0.04;  // share of the bins above the diagonal that get noise voxels
  uint64_t seed = 1;
};

// Uniform [0, 1) from a 64-bit hash of (seed, index) (splitmix64's finalizer).
inline double hashUniform(uint64_t seed, uint64_t index) {
  uint64_t z = seed * 0x9E3779B97F4A7C15ull + index + 0x632BE59BD9B4E019ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * 0x1.0p-53;
}

// A 2D Gaussian in side fractions: centre, standard deviations along its own axes, rotation of the
// first axis from +x, and its share of the total weight.
struct LhLikeBlob {
  double cx, cy, s1, s2, angle, share;
};

// The boundary blobs of the synthetic scan (materials at 0.10, 0.32, 0.58, 0.86 of the range).
inline std::vector<LhLikeBlob> lhLikeBoundaryBlobs() {
  constexpr double kPi = 3.14159265358979323846;
  return {
      {0.10, 0.32, 0.050, 0.012, kPi / 2, 0.060},  // air | tissue, elongated along H
      {0.32, 0.58, 0.045, 0.012, 0.0, 0.040},      // tissue | dentine, elongated along L
      {0.58, 0.86, 0.015, 0.015, 0.0, 0.030},      // dentine | enamel, compact
      {0.10, 0.58, 0.040, 0.010, kPi / 4, 0.030},  // air | dentine, elongated toward the diagonal
      {0.10, 0.86, 0.012, 0.012, 0.0, 0.012},      // air | enamel, small and compact
  };
}

// Relative shares of the parts: homogeneous voxels per material; each boundary blob has its share
// in lhLikeBoundaryBlobs() and its streaks kLhLikeStreakShare of that.
inline constexpr std::array<double, 4> kLhLikeHomogeneous{0.36, 0.22, 0.11, 0.07};
inline constexpr double kLhLikeStreakShare = 0.08;

inline double lhLikeShareSum() {
  double s = 0;
  for (double h : kLhLikeHomogeneous) s += h;
  for (const LhLikeBlob& b : lhLikeBoundaryBlobs()) s += b.share * (1 + kLhLikeStreakShare);
  return s;
}

// The fraction of the (expected, noise-free) voxels that are homogeneous, on the diagonal.
inline double lhLikeHomogeneousFraction() {
  double s = 0;
  for (double h : kLhLikeHomogeneous) s += h;
  return s / lhLikeShareSum();
}

inline WeightedGrid2D makeLhLikeHistogram(const LhLikeHistogramOptions& o) {
  const int n = o.size;
  WeightedGrid2D g;
  g.width = g.height = n;
  std::vector<double> expected(static_cast<std::size_t>(n) * n, 0.0);
  // Each part is normalized over the grid so that it adds exactly its share of the total.
  const double shareSum = lhLikeShareSum();
  auto addPart = [&](double share, auto&& density) {
    std::vector<double> part(expected.size(), 0.0);
    double sum = 0;
    for (int j = 0; j < n; ++j)
      for (int i = j; i >= 0; --i) {  // on and above the diagonal only: F_L <= F_H
        const double v = density((i + 0.5) / n, (j + 0.5) / n, i, j);
        part[static_cast<std::size_t>(j) * n + i] = v;
        sum += v;
      }
    if (sum <= 0) return;
    for (std::size_t b = 0; b < part.size(); ++b) expected[b] += part[b] * share / shareSum * o.totalWeight / sum;
  };
  constexpr std::array<double, 4> kMaterial{0.10, 0.32, 0.58, 0.86};
  for (std::size_t m = 0; m < kMaterial.size(); ++m)
    addPart(kLhLikeHomogeneous[m], [&](double x, double y, int i, int j) {
      if (i != j) return 0.0;
      const double d = (x + y) / 2 - kMaterial[m];
      return std::exp(-d * d / (2 * 0.015 * 0.015));
    });
  for (const LhLikeBlob& b : lhLikeBoundaryBlobs()) {
    const double c = std::cos(b.angle), s = std::sin(b.angle);
    addPart(b.share, [&](double x, double y, int, int) {
      const double u = (x - b.cx) * c + (y - b.cy) * s, v = -(x - b.cx) * s + (y - b.cy) * c;
      return std::exp(-(u * u) / (2 * b.s1 * b.s1) - (v * v) / (2 * b.s2 * b.s2));
    });
    // Streaks to the diagonal: L fixed at a with H between a and b, and H fixed at b with L
    // between a and b, fading away from the blob.
    addPart(b.share * kLhLikeStreakShare, [&](double x, double y, int, int) {
      const double w = 0.006;
      double v = 0;
      if (y > b.cx && y < b.cy) v += std::exp(-(x - b.cx) * (x - b.cx) / (2 * w * w) - (b.cy - y) / 0.08);
      if (x > b.cx && x < b.cy) v += std::exp(-(y - b.cy) * (y - b.cy) / (2 * w * w) - (x - b.cx) / 0.08);
      return v;
    });
  }
  g.weights.assign(expected.size(), 0.0);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i <= j; ++i) {
      const auto b = static_cast<std::size_t>(j) * n + i;
      double count = std::floor(expected[b] + hashUniform(o.seed, 2 * b));
      if (i < j && hashUniform(o.seed, 2 * b + 1) < o.noiseFraction) count += 1 + std::floor(3 * hashUniform(o.seed + 7, b));
      g.weights[b] = count;
    }
  return g;
}

}  // namespace lhvis::test
