// The noise of the values and the tails' threshold it gives (analysis/noise.hpp): the estimate
// against phantoms of known noise, the |g| quantile against white noise through each kernel, and
// what the analysis does with them (AnalysisOptions::tailFromNoise).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "analysis/lh.hpp"
#include "analysis/noise.hpp"
#include "analysis/pipeline.hpp"
#include "core/phantom.hpp"

namespace lhvis {
namespace {

Volume whiteNoise(Dims d, Vec3d spacing, double sigma) {
  Geometry g;
  g.dims = d;
  g.spacing = spacing;
  Volume v(g, VoxelType::Float32);
  float* f = v.data<float>();
  for (int64_t i = 0; i < d.count(); ++i) f[i] = static_cast<float>(100 + sigma * gaussianNoise(7, static_cast<uint64_t>(i)));
  return v;
}

// The 0.999-quantile of |g| over the voxels at least `margin` from every face.
double measuredQuantile(const Volume& v, const DerivativeOptions& o, int64_t margin) {
  const GradientField g = computeGradient(v, o);
  const Dims& d = v.dims();
  std::vector<double> m;
  for (int64_t z = margin; z < d.z - margin; ++z)
    for (int64_t y = margin; y < d.y - margin; ++y)
      for (int64_t x = margin; x < d.x - margin; ++x) m.push_back(g.samples[static_cast<std::size_t>(d.index(x, y, z))].magnitude);
  auto q = m.begin() + static_cast<std::ptrdiff_t>(0.999 * static_cast<double>(m.size()));
  std::nth_element(m.begin(), q, m.end());
  return *q;
}

// The phantoms' noise (Gaussian, noiseFraction of the air-bone contrast, in float so that no
// rounding adds to it), measured among their boundaries: within 6% on the nested spheres and on
// the five materials, whose boundary bands hold 30% of the voxels (the cubes they cross are the
// median's contamination: the estimate comes out 2-5% high).
TEST(Noise, EstimateMatchesThePhantomsNoise) {
  for (PhantomKind kind : {PhantomKind::NestedSpheres, PhantomKind::FiveMaterials})
    for (double fraction : {0.015, 0.04}) {
      PhantomOptions p;
      p.kind = kind;
      p.dims = {64, 64, 64};
      p.type = VoxelType::Float32;
      p.noiseFraction = fraction;
      const auto m = phantomMaterials(p);
      const double sigma = fraction * std::abs(m.back().value - m.front().value);
      const NoiseEstimate e = estimateNoise(makePhantom(p));
      ASSERT_TRUE(e.measured());
      EXPECT_EQ(e.cubes, 16 * 16 * 16);
      EXPECT_NEAR(e.sigma, sigma, 0.06 * sigma) << toString(kind) << " " << fraction;
      EXPECT_GT(e.sigma, 0.99 * sigma) << "the boundaries only add to it";
    }
}

// Constant values (a masked background, padding) say nothing of the noise; nor do volumes too small
// for a cube. Then the tails keep their threshold.
TEST(Noise, ConstantOrTinyVolumesAreNotMeasured) {
  Geometry g;
  g.dims = {40, 40, 40};
  Volume flat(g, VoxelType::UInt8);
  std::fill_n(flat.data<uint8_t>(), flat.voxelCount(), uint8_t{7});
  EXPECT_FALSE(estimateNoise(flat).measured());
  EXPECT_EQ(estimateNoise(flat).cubes, 0);
  const Volume tiny = whiteNoise({3, 40, 40}, {1, 1, 1}, 5);
  EXPECT_FALSE(estimateNoise(tiny).measured());
  LhOptions lh;
  EXPECT_EQ(noiseTailThreshold(lh, estimateNoise(flat), 200, {1, 1, 1}), lh.tailGradientThreshold);
  // A NaN in a float volume leaves its cube out, the others still count.
  Volume noisy = whiteNoise({40, 40, 40}, {1, 1, 1}, 5);
  noisy.data<float>()[100] = std::numeric_limits<float>::quiet_NaN();
  const NoiseEstimate e = estimateNoise(noisy);
  EXPECT_EQ(e.cubes, 10 * 10 * 10 - 1);
  EXPECT_NEAR(e.sigma, 5, 0.3);
}

// The |g| quantile of the model against white noise through the kernels as they are applied:
// the Gaussian in voxels, central differences, Sobel, and the Gaussian in mm on thick slices
// (unequal variances per component). Within 5%: the empirical quantile of 40^3 voxels has about
// 2% of sampling error.
TEST(Noise, GradientQuantileMatchesWhiteNoiseThroughTheKernel) {
  struct Kernel {
    const char* name;
    DerivativeKernel kernel;
    KernelUnits units;
    Vec3d spacing;
  };
  for (const Kernel& k : {Kernel{"gaussian", DerivativeKernel::Gaussian, KernelUnits::Voxels, {1, 1, 1}},
                          Kernel{"central", DerivativeKernel::CentralDifference, KernelUnits::Voxels, {1, 1, 1}},
                          Kernel{"sobel", DerivativeKernel::Sobel, KernelUnits::Voxels, {1, 1, 1}},
                          Kernel{"gaussian-mm-thick", DerivativeKernel::Gaussian, KernelUnits::Millimetres, {1, 1, 2.5}}}) {
    DerivativeOptions o;
    o.kernel = k.kernel;
    o.units = k.units;
    const double sigma = 5;
    const Volume v = whiteNoise({50, 50, 50}, k.spacing, sigma);
    const double model = noiseGradientQuantile(sigma, o, k.spacing);
    const double measured = measuredQuantile(v, o, 5);
    EXPECT_NEAR(model, measured, 0.05 * measured) << k.name;
  }
  // Four sigmas of a Maxwell distribution, as the 0.999-quantile of an isotropic |g| is (4.03).
  DerivativeOptions central;
  central.kernel = DerivativeKernel::CentralDifference;
  EXPECT_NEAR(noiseGradientQuantile(1, central, {1, 1, 1}) / std::sqrt(0.5), 4.03, 0.06);
  EXPECT_NEAR(noiseGradientQuantile(3, central, {1, 1, 1}), 3 * noiseGradientQuantile(1, central, {1, 1, 1}), 1e-12);
}

// The threshold: the quantile as a fraction of the range per voxel, within [half, all] of the
// options' own, and the options' own where the tails are off.
TEST(Noise, TailThresholdStaysWithinHalfAndTheOptionsOwn) {
  LhOptions lh;
  lh.derivatives.kernel = DerivativeKernel::CentralDifference;
  const double own = lh.tailGradientThreshold;
  const NoiseEstimate quiet{0.2, 1000}, loud{50, 1000};
  const double q = noiseGradientQuantile(0.2, lh.derivatives, {1, 1, 1});
  const double width = q / (0.7 * own);  // the quantile is 0.7 of the options' threshold
  EXPECT_NEAR(noiseTailThreshold(lh, quiet, width, {1, 1, 1}), 0.7 * own, 1e-12);
  EXPECT_EQ(noiseTailThreshold(lh, quiet, 100 * width, {1, 1, 1}), kNoiseTailLowest * own);
  EXPECT_EQ(noiseTailThreshold(lh, loud, width, {1, 1, 1}), own);
  // Per voxel of the smallest spacing, as the thresholds are: the same fraction on 0.5 mm voxels
  // whose |g| per mm is twice as large.
  EXPECT_NEAR(noiseTailThreshold(lh, quiet, width, {0.5, 0.5, 0.5}), 0.7 * own, 1e-12);
  LhOptions off = lh;
  off.tailGradientThreshold = 0;
  EXPECT_EQ(noiseTailThreshold(off, quiet, width, {1, 1, 1}), 0.0);
  EXPECT_FALSE(NoiseEstimate{}.measured());
}

// The analysis: with tailFromNoise (the default) the quiet nested spheres are traced down to the
// noise's quantile (0.006 of the range against 0.01), the loud ones keep 0.01, and the result says
// what it applied; the histograms (counting tail voxels as the thesis' threshold does) are those
// of the threshold as given.
TEST(Noise, TheAnalysisLowersTheTailsOnQuietData) {
  PhantomOptions p;
  p.dims = {48, 48, 48};
  const Volume quiet = makePhantom(p);
  AnalysisOptions o;
  EXPECT_TRUE(o.tailFromNoise);
  o.tailFromNoise = false;
  EXPECT_EQ(lhOptionsFor(quiet, o).tailGradientThreshold, 0.01);
  const AnalysisResult plain = analyzeVolume(quiet, o, nullptr, {});
  EXPECT_EQ(plain.tailThreshold, 0.01);
  EXPECT_FALSE(plain.noise.measured());
  o.tailFromNoise = true;
  NoiseEstimate e;
  const LhOptions traced = lhOptionsFor(quiet, o, &e);
  EXPECT_TRUE(e.measured());
  EXPECT_GT(traced.tailGradientThreshold, 0.005);
  EXPECT_LT(traced.tailGradientThreshold, 0.008);
  const AnalysisResult r = analyzeVolume(quiet, o, nullptr, {});
  EXPECT_EQ(r.tailThreshold, traced.tailGradientThreshold);
  EXPECT_EQ(r.noise.sigma, e.sigma);
  EXPECT_EQ(r.histogram.counts, plain.histogram.counts);
  int64_t moreTraced = 0;
  for (std::size_t i = 0; i < r.lh.values.size(); ++i)
    moreTraced += (r.lh.values[i].low != r.lh.values[i].high) && (plain.lh.values[i].low == plain.lh.values[i].high);
  EXPECT_GT(moreTraced, 500);
  p.noiseFraction = 0.08;
  EXPECT_EQ(lhOptionsFor(makePhantom(p), o).tailGradientThreshold, 0.01);
  // Without the tails there is nothing to lower.
  o.lh.tailGradientThreshold = 0;
  EXPECT_EQ(lhOptionsFor(quiet, o).tailGradientThreshold, 0.0);
}

}  // namespace
}  // namespace lhvis
