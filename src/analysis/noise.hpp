#pragma once
// The noise of a volume's values and the gradient magnitude it gives (issue 13's faint tails).
//
// The faint tails (LhOptions::tailGradientThreshold) trace voxels whose |g| lies below the
// thesis' gradient threshold, down to a fixed fraction of the value range (0.01 per voxel). On quiet
// data a weak boundary's blurred profile stays above the noise further out than that; on loud data
// the noise reaches it. AnalysisOptions::tailFromNoise lowers the tails' threshold to what the
// noise allows: the kNoiseGradientQuantile-quantile of the |g| that pure noise of the measured
// sigma gives through the derivative kernel as applied, never below kNoiseTailLowest of the
// options' tail threshold and never above it.
//
// The noise is measured on edge_width.hpp's central block (the same slices and columns, so that the
// in-core and the streamed analysis measure the same voxels): the block is cut into cubes of
// kNoiseCube^3 voxels; each cube's variance of the forward differences along x is twice the noise
// variance where the cube is homogeneous, more where an edge crosses it. The noise variance is the
// median of the cubes' (half) variances, corrected for the median of a chi-square of the cube's
// degrees of freedom: boundaries, however many, move it only where they cross more than half of the
// cubes. A cube whose values are all equal (padding, a masked background) says nothing of the
// noise and is left out. The model of the noise is white (uncorrelated between voxels); for
// correlated noise the differences' variance is smaller, and so is the derivative's.
#include <cstdint>
#include <string>

#include "analysis/derivatives.hpp"
#include "core/vec.hpp"
#include "core/volume.hpp"

namespace lhvis {

struct LhOptions;

inline constexpr int kNoiseCube = 4;                 // voxels a side of the cubes the noise is measured on
inline constexpr int64_t kMinNoiseCubes = 16;        // fewer cubes with differences: not measured
inline constexpr double kNoiseGradientQuantile = 0.999;
inline constexpr double kNoiseTailLowest = 0.5;      // the tails' threshold goes down to half of the options'

struct NoiseEstimate {
  double sigma = 0;   // the values' noise standard deviation, intensity units
  int64_t cubes = 0;  // the cubes it was taken over (those whose values differ)
  bool measured() const { return cubes >= kMinNoiseCubes; }
};

// The noise of slices [z0, z1) of v, their central columns (edgeWidthColumns). Deterministic.
NoiseEstimate estimateNoise(const Volume& v, int64_t z0, int64_t z1);
// The same on edgeWidthBlock's slices.
NoiseEstimate estimateNoise(const Volume& v);

// The kNoiseGradientQuantile-quantile of |g| (per mm) for white noise of this sigma through the
// derivative kernel as applied on this spacing (each component's variance sigma^2 times the sum
// of the squares of its separable taps, over the axis' spacing squared; the quantile of a sum of
// three scaled chi-squares by Satterthwaite's moment match and Wilson and Hilferty's cube root).
double noiseGradientQuantile(double sigma, const DerivativeOptions& applied, const Vec3d& spacing);

// The tails' threshold (a fraction of the range per voxel, as LhOptions::tailGradientThreshold)
// for this noise: noiseGradientQuantile in those units, within [kNoiseTailLowest, 1] times the
// options' own. `width` is the range the thresholds are fractions of. The options' own where the
// noise was not measured or the tails are off.
double noiseTailThreshold(const LhOptions& traced, const NoiseEstimate& noise, double width, const Vec3d& spacing);

// One line for the user where the noise lowered the tails' threshold ("the faint tails traced down
// to |g| 0.0066 of the range per voxel, the 0.999-quantile of the noise's (sigma 3.31)
// (--no-tail-from-noise: 0.01)"); empty where it is the requested one.
std::string noiseTailNote(double applied, double requested, const NoiseEstimate& noise);

}  // namespace lhvis
