// The tracer over a window of a larger grid (LhWindow, issue 15): a slab or band with the halo of
// streamingHalo gives every core voxel the LH value, gradient and f'' of the whole volume, bit for
// bit, for every voxel type, spacing and vector width; a halo too small does not.
#include <cstring>

#include <gtest/gtest.h>

#include "analysis/derivatives.hpp"
#include "analysis/lh.hpp"
#include "core/phantom.hpp"
#include "fmt/format.h"
#include "support.hpp"

namespace lhvis {
namespace {

// The rows [y0, y1) of slices [z0, z1) of v, as a volume of their own.
Volume window(const Volume& v, int64_t y0, int64_t y1, int64_t z0, int64_t z1) {
  Geometry g = v.geometry();
  g.dims = Dims{v.dims().x, y1 - y0, z1 - z0};
  Volume w(g, v.type());
  const std::size_t vs = voxelSize(v.type()), row = static_cast<std::size_t>(v.dims().x) * vs;
  for (int64_t z = z0; z < z1; ++z)
    for (int64_t y = y0; y < y1; ++y)
      std::memcpy(w.mutableBytes() + static_cast<std::size_t>(((z - z0) * (y1 - y0) + (y - y0))) * row,
                  v.bytes() + static_cast<std::size_t>(v.dims().index(0, y, z)) * vs, row);
  return w;
}

struct Mismatches {
  int64_t lh = 0, gradient = 0, d2 = 0;
};

// Traces the core [y0, y1) x [z0, z1) through a window with the given halos and counts the core
// voxels whose values differ (in bits) from the whole volume's.
// trace false: the derivatives only (a window too small for the paths must not be traced: its
// paths would read outside the arrays, which the halo exists to prevent).
Mismatches compareCore(const Volume& v, const LhOptions& o, int64_t y0, int64_t y1, int64_t z0, int64_t z1, int64_t haloY,
                       int64_t haloZ, bool trace = true) {
  const Dims& d = v.dims();
  const GradientField g = computeGradient(v, o.derivatives);
  const FloatField d2 = secondDirectionalDerivative(v, g, o.secondDerivative, o.derivatives);
  const LhField whole = trace ? LhTracer(v, g, o).traceAll() : LhField{};
  const int64_t wy0 = std::max<int64_t>(0, y0 - haloY), wy1 = std::min(d.y, y1 + haloY);
  const int64_t wz0 = std::max<int64_t>(0, z0 - haloZ), wz1 = std::min(d.z, z1 + haloZ);
  const Volume w = window(v, wy0, wy1, wz0, wz1);
  const GradientField gw = computeGradient(w, o.derivatives);
  const FloatField d2w = secondDirectionalDerivative(w, gw, o.secondDerivative, o.derivatives);
  std::vector<LhSample> core(static_cast<std::size_t>(d.x * (y1 - y0) * (z1 - z0)));
  if (trace) LhTracer(w, gw, o, LhWindow{d, wy0, wz0}).traceBox(y0, y1, z0, z1, core.data());
  Mismatches m;
  for (int64_t z = z0; z < z1; ++z)
    for (int64_t y = y0; y < y1; ++y)
      for (int64_t x = 0; x < d.x; ++x) {
        const auto i = static_cast<std::size_t>(d.index(x, y, z));
        const auto c = static_cast<std::size_t>(x + d.x * ((y - y0) + (y1 - y0) * (z - z0)));
        const auto wi = static_cast<std::size_t>(x + d.x * ((y - wy0) + (wy1 - wy0) * (z - wz0)));
        if (trace) m.lh += std::memcmp(&whole.values[i], &core[c], sizeof(LhSample)) != 0;
        m.gradient += std::memcmp(&g.samples[i], &gw.samples[wi], sizeof(GradientSample)) != 0;
        m.d2 += std::memcmp(&d2[i], &d2w[wi], sizeof(float)) != 0;
      }
  return m;
}

PhantomOptions phantom(VoxelType t, Vec3d spacing, Dims dims = {40, 36, 44}) {
  PhantomOptions p;
  p.dims = dims;
  p.spacing = spacing;
  p.type = t;
  p.noiseFraction = 0.03;
  return p;
}

LhOptions wholeRange(const Volume& v, LhOptions o = {}) {
  o.thresholdRange = v.range().width();
  return o;
}

class WindowedTracer : public ::testing::TestWithParam<int> {
 protected:
  void SetUp() override { saved_ = setLhVectorLanes(GetParam()); }
  void TearDown() override { setLhVectorLanes(saved_); }
  int saved_ = 0;
};

TEST_P(WindowedTracer, SlabsAndBandsWithTheHaloGiveTheWholeVolumesBits) {
  for (VoxelType t : {VoxelType::UInt8, VoxelType::Int16, VoxelType::Int32, VoxelType::Float32}) {
    for (Vec3d sp : {Vec3d{1, 1, 1}, Vec3d{0.8, 0.8, 2.0}}) {
      SCOPED_TRACE(fmt::format("{} spacing z {}", toString(t), sp.z));
      const Volume v = makePhantom(phantom(t, sp));
      const LhOptions o = wholeRange(v);
      const int64_t hy = streamingHalo(o, sp, 1), hz = streamingHalo(o, sp, 2);
      const Dims& d = v.dims();
      // A middle slab, the first and the last (clipped at the faces), and a band of a slab.
      for (auto [y0, y1, z0, z1] : {std::array<int64_t, 4>{0, d.y, 17, 23}, {0, d.y, 0, 5}, {0, d.y, d.z - 3, d.z},
                                    {11, 19, 20, 29}}) {
        const Mismatches m = compareCore(v, o, y0, y1, z0, z1, hy, hz);
        EXPECT_EQ(m.lh, 0) << "y " << y0 << ".." << y1 << " z " << z0 << ".." << z1;
        EXPECT_EQ(m.gradient, 0);
        EXPECT_EQ(m.d2, 0);
      }
    }
  }
}

// Short paths: windows well inside the grid on both cut axes (no window starts at row or slice 0).
TEST_P(WindowedTracer, WindowsInsideTheGrid) {
  const Volume v = makePhantom(phantom(VoxelType::UInt16, {1, 1, 1}, {48, 64, 72}));
  LhOptions o;
  o.maxLength = 6;
  o = wholeRange(v, o);
  const int64_t hy = streamingHalo(o, {1, 1, 1}, 1), hz = streamingHalo(o, {1, 1, 1}, 2);
  ASSERT_EQ(hz, 13);
  for (auto [y0, y1, z0, z1] : {std::array<int64_t, 4>{20, 37, 30, 41}, {40, 64, 50, 72}, {17, 18, 33, 34}}) {
    const Mismatches m = compareCore(v, o, y0, y1, z0, z1, hy, hz);
    EXPECT_EQ(m.lh, 0) << "y " << y0 << ".." << y1 << " z " << z0 << ".." << z1;
    EXPECT_EQ(m.gradient, 0);
    EXPECT_EQ(m.d2, 0);
  }
}

TEST_P(WindowedTracer, TheHessianAndCentralDifferencesToo) {
  const Volume v = makePhantom(phantom(VoxelType::UInt16, {1, 1, 1}));
  for (DerivativeKernel k : {DerivativeKernel::CentralDifference, DerivativeKernel::Sobel}) {
    LhOptions o;
    o.derivatives.kernel = k;
    o.secondDerivative = SecondDerivativeMethod::Hessian;
    o.integrator = Integrator::Euler;
    o = wholeRange(v, o);
    const Mismatches m = compareCore(v, o, 5, 30, 14, 26, streamingHalo(o, {1, 1, 1}, 1), streamingHalo(o, {1, 1, 1}, 2));
    EXPECT_EQ(m.lh, 0);
    EXPECT_EQ(m.d2, 0);
  }
}

// The check can fail: a halo of two voxels leaves the Gaussian kernel's reflection at the window's
// faces inside the core (its derivatives differ; tracing such a window is not allowed).
TEST_P(WindowedTracer, AHaloTooSmallChangesValues) {
  const Volume v = makePhantom(phantom(VoxelType::UInt16, {1, 1, 1}));
  const LhOptions o = wholeRange(v);
  const Mismatches m = compareCore(v, o, 0, v.dims().y, 16, 28, 2, 2, false);
  EXPECT_GT(m.gradient, 0);
  EXPECT_GT(m.d2, 0);
}

INSTANTIATE_TEST_SUITE_P(Lanes, WindowedTracer, ::testing::Values(0, 16), [](const auto& lanes) {
  return lanes.param == 0 ? std::string("Scalar") : std::string("Widest");
});

TEST(StreamingHalo, CoversTheLongestPathInEachAxisSpacing) {
  LhOptions o;  // 32 voxels of the smallest spacing, Gaussian sigma 1 (radius 4)
  EXPECT_EQ(streamingHalo(o, {1, 1, 1}, 2), 32 + 2 + 4 + 1);
  EXPECT_EQ(streamingHalo(o, {0.5, 0.5, 2}, 2), 8 + 2 + 4 + 1);  // 32 x 0.5 mm over 2 mm slices
  o.maxLength = 8;
  o.derivatives.kernel = DerivativeKernel::CentralDifference;
  EXPECT_EQ(streamingHalo(o, {1, 1, 1}, 1), 8 + 2 + 1 + 1);
}

}  // namespace
}  // namespace lhvis
