// Derivative kernels against analytic fields (thesis 4.1).
#include <cmath>
#include <cstring>
#include <functional>

#include <gtest/gtest.h>

#include "analysis/derivatives.hpp"
#include "core/parallel.hpp"
#include "support.hpp"

namespace lhvis {
namespace {


DerivativeOptions kernelOptions(DerivativeKernel k) {
  DerivativeOptions o;
  o.kernel = k;
  o.sigma = 1.0;
  return o;
}

const DerivativeKernel kKernels[] = {DerivativeKernel::CentralDifference, DerivativeKernel::Sobel, DerivativeKernel::Gaussian};

TEST(Derivatives, ExactOnLinearRampEverywhereIncludingBorders) {
  // Point reflection at the borders keeps linear functions linear, so every kernel is exact up to
  // the border. Tolerance: float rounding of values up to ~100 (1e-4 relative).
  const Volume v = test::floatField({12, 10, 9}, {1, 1, 1}, [](double x, double y, double z) { return 3 * x - 2 * y + 0.5 * z + 7; });
  for (DerivativeKernel k : kKernels) {
    const GradientField g = computeGradient(v, kernelOptions(k));
    for (const auto& s : g.samples) {
      ASSERT_NEAR(s.gx, 3.0, 1e-4) << toString(k);
      ASSERT_NEAR(s.gy, -2.0, 1e-4) << toString(k);
      ASSERT_NEAR(s.gz, 0.5, 1e-4) << toString(k);
      ASSERT_NEAR(s.magnitude, std::sqrt(9 + 4 + 0.25), 1e-4);
    }
  }
}

TEST(Derivatives, ExactOnQuadraticInTheInterior) {
  // f = x^2 + 2 y^2 + x z: central differences are exact on quadratics; the Sobel and Gaussian
  // smoothing of a function linear in the other axes leaves it unchanged; the Gaussian derivative
  // taps are normalized so that sum k w(k) = 1 and odd symmetry kills the k^2 term.
  // Tolerance: float rounding of values up to ~600.
  const Volume v = test::floatField({24, 24, 24}, {1, 1, 1}, [](double x, double y, double z) { return x * x + 2 * y * y + x * z; });
  for (DerivativeKernel k : kKernels) {
    const GradientField g = computeGradient(v, kernelOptions(k));
    const int r = kernelOptions(k).effectiveRadius();
    for (int64_t z = r; z < 24 - r; ++z)
      for (int64_t y = r; y < 24 - r; ++y)
        for (int64_t x = r; x < 24 - r; ++x) {
          const auto& s = g.at(x, y, z);
          ASSERT_NEAR(s.gx, 2.0 * x + z, 2e-3) << toString(k) << " at " << x << "," << y << "," << z;
          ASSERT_NEAR(s.gy, 4.0 * y, 2e-3) << toString(k);
          ASSERT_NEAR(s.gz, double(x), 2e-3) << toString(k);
        }
  }
}

TEST(Derivatives, AnalyticGaussianBlob) {
  // f = 100 exp(-r^2 / (2 s^2)), s = 4 voxels. Central differences err by f''' h^2 / 6 (Taylor),
  // whose maximum here is 100 / s^3 * 1.38 / 6 = 0.36, 2.4% of the peak slope; the Gaussian kernel
  // differentiates the blob blurred by sigma = 1, which is again a Gaussian of variance s^2 + 1
  // scaled by (s^2 / (s^2 + 1))^(3/2).
  const double s = 4, c = 16;
  const Volume v = test::floatField({33, 33, 33}, {1, 1, 1}, [&](double x, double y, double z) {
    const double r2 = (x - c) * (x - c) + (y - c) * (y - c) + (z - c) * (z - c);
    return 100 * std::exp(-r2 / (2 * s * s));
  });
  const double peakSlope = 100 / s * std::exp(-0.5);
  {
    const GradientField g = computeGradient(v, kernelOptions(DerivativeKernel::CentralDifference));
    double maxErr = 0;
    for (int64_t x = 4; x < 29; ++x) {
      const double d = x - c;
      const double exact = -100 * d / (s * s) * std::exp(-d * d / (2 * s * s));
      maxErr = std::max(maxErr, std::abs(g.at(x, 16, 16).gx - exact));
    }
    const double truncation = 100 / (s * s * s) * 1.38 / 6;  // max |f'''| / 6
    EXPECT_LT(maxErr, 1.1 * truncation);
    EXPECT_GT(maxErr, 0.5 * truncation);  // the error is the predicted one, not zero by accident
  }
  {
    const GradientField g = computeGradient(v, kernelOptions(DerivativeKernel::Gaussian));
    const double s2 = s * s + 1.0, amp = 100 * std::pow(s * s / s2, 1.5);
    double maxErr = 0;
    for (int64_t x = 6; x < 27; ++x) {
      const double d = x - c;
      const double exact = -amp * d / s2 * std::exp(-d * d / (2 * s2));
      maxErr = std::max(maxErr, std::abs(g.at(x, 16, 16).gx - exact));
    }
    // The sampled, truncated kernel differs from the continuous blur by ~1% of the peak slope.
    EXPECT_LT(maxErr, 0.02 * peakSlope);
  }
}

TEST(Derivatives, SpacingGivesPhysicalUnits) {
  // The same index ramp f = i + j + k on 2 x 1 x 0.5 mm voxels has slopes 0.5, 1, 2 per mm.
  const Volume v = test::floatField({8, 8, 8}, {2, 1, 0.5}, [](double x, double y, double z) { return x + y + z; });
  for (DerivativeKernel k : kKernels) {
    const GradientField g = computeGradient(v, kernelOptions(k));
    EXPECT_NEAR(g.at(4, 4, 4).gx, 0.5, 1e-5);
    EXPECT_NEAR(g.at(4, 4, 4).gy, 1.0, 1e-5);
    EXPECT_NEAR(g.at(4, 4, 4).gz, 2.0, 1e-5);
  }
}

TEST(Derivatives, SecondDerivativeSignAcrossBlurredStep) {
  // A step blurred with sigma 2 along x: f'' > 0 on the low side (before the inflection point),
  // < 0 on the high side, 0 at the centre, for both methods of thesis 4.1.2. Its magnitude follows
  // -A d / sigma^3 phi(d / sigma): the Hessian's [1 -2 1] stencil is within 5% at d = -sigma; the
  // gradient-of-magnitude method differentiates twice with [-1 0 1] / 2, a stencil twice as wide
  // ([1 0 -2 0 1] / 4), which flattens the peak by about 15% on a 2-voxel blur: tolerance 20%.
  const double c = 20, sg = 2, A = 100;
  const Volume v = test::floatField({41, 6, 6}, {1, 1, 1}, [&](double x, double, double) { return A * 0.5 * std::erfc(-(x - c) / (sg * std::sqrt(2.0))); });
  const GradientField g = computeGradient(v, kernelOptions(DerivativeKernel::CentralDifference));
  for (SecondDerivativeMethod m : {SecondDerivativeMethod::GradientOfMagnitude, SecondDerivativeMethod::Hessian}) {
    const auto d2 = secondDirectionalDerivative(v, g, m, kernelOptions(DerivativeKernel::CentralDifference));
    auto at = [&](int64_t x) { return d2[static_cast<std::size_t>(v.dims().index(x, 3, 3))]; };
    for (int64_t x = 16; x < 20; ++x) EXPECT_GT(at(x), 0.0f) << toString(m) << " x=" << x;
    for (int64_t x = 21; x < 25; ++x) EXPECT_LT(at(x), 0.0f) << toString(m) << " x=" << x;
    EXPECT_NEAR(at(20), 0.0, 1e-3);
    const double phi = std::exp(-0.5) / std::sqrt(2 * 3.14159265358979);
    const double exact = A * 1.0 / (sg * sg) * phi;  // at d = -sigma
    const double tol = m == SecondDerivativeMethod::Hessian ? 0.05 : 0.20;
    EXPECT_NEAR(at(18), exact, tol * exact) << toString(m);
  }
}

TEST(Derivatives, IdenticalForOneAndTwoThreads) {
  const Volume v = test::floatField({40, 30, 20}, {1, 1, 1}, [](double x, double y, double z) { return std::sin(x * 0.3) * std::cos(y * 0.2) + z * z * 0.01; });
  for (DerivativeKernel k : kKernels) {
    const auto [a, b] = test::onOneThreadAndMany([&] { return computeGradient(v, kernelOptions(k)); }, 2);
    ASSERT_EQ(0, std::memcmp(a.samples.data(), b.samples.data(), a.samples.size() * sizeof(GradientSample))) << toString(k);
  }
}

TEST(Derivatives, GaussianKernelTapsAreNormalized) {
  DerivativeOptions o = kernelOptions(DerivativeKernel::Gaussian);
  o.sigma = 1.5;
  EXPECT_EQ(o.effectiveRadius(), 6);  // ceil(4 sigma)
  o.radius = 3;
  EXPECT_EQ(o.effectiveRadius(), 6);  // smaller radii are raised to ceil(4 sigma)
  const Kernel1D k0 = derivativeKernel(o, 0), k1 = derivativeKernel(o, 1), k2 = derivativeKernel(o, 2);
  double s0 = 0, m1 = 0, s2 = 0, m2 = 0;
  for (int t = -k0.radius; t <= k0.radius; ++t) {
    s0 += k0.taps[static_cast<std::size_t>(t + k0.radius)];
    m1 += t * k1.taps[static_cast<std::size_t>(t + k1.radius)];
    s2 += k2.taps[static_cast<std::size_t>(t + k2.radius)];
    m2 += t * t * k2.taps[static_cast<std::size_t>(t + k2.radius)];
  }
  EXPECT_NEAR(s0, 1.0, 1e-6);
  EXPECT_NEAR(m1, 1.0, 1e-6);
  EXPECT_NEAR(s2, 0.0, 1e-6);
  EXPECT_NEAR(m2, 2.0, 1e-5);
}

// Kernels in mm (KernelUnits::Millimetres, issue 13): on slices 2.5 times as thick the z
// kernel has sigma 0.4 voxels, x and y keep 1; on isotropic spacing nothing changes, bit for bit;
// every kernel stays exact on a linear ramp, so the gradient in physical units is the ramp's.
TEST(Derivatives, IsotropicKernelsInMm) {
  DerivativeOptions o;
  o.units = KernelUnits::Millimetres;
  const Vec3d thick{1, 1, 2.5};
  EXPECT_DOUBLE_EQ(o.forAxis(thick, 0).sigma, 1.0);
  EXPECT_DOUBLE_EQ(o.forAxis(thick, 1).sigma, 1.0);
  EXPECT_DOUBLE_EQ(o.forAxis(thick, 2).sigma, 0.4);
  EXPECT_LE(o.forAxis(thick, 2).effectiveRadius(), o.effectiveRadius());
  DerivativeOptions plain;
  plain.units = KernelUnits::Voxels;
  EXPECT_DOUBLE_EQ(plain.forAxis(thick, 2).sigma, 1.0);
  const Volume ramp = test::floatField({24, 24, 16}, thick, [](double x, double y, double z) { return 3 * x + 2 * y + 5 * 2.5 * z; });
  const GradientField g = computeGradient(ramp, o);
  const GradientSample s = g.samples[static_cast<std::size_t>(ramp.dims().index(12, 12, 8))];
  EXPECT_NEAR(s.gx, 3, 1e-4);
  EXPECT_NEAR(s.gy, 2, 1e-4);
  EXPECT_NEAR(s.gz, 5, 1e-4);
  const Volume iso = test::floatField({20, 18, 16}, {1, 1, 1}, [](double x, double y, double z) { return std::sin(x * 0.3) * y + z * z; });
  const GradientField a = computeGradient(iso, o), b = computeGradient(iso, plain);
  EXPECT_EQ(0, std::memcmp(a.samples.data(), b.samples.data(), a.samples.size() * sizeof(GradientSample)));
}

}  // namespace
}  // namespace lhvis
