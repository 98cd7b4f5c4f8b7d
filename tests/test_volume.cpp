// The volume model and trilinear sampling against analytic values.
#include <cmath>

#include <gtest/gtest.h>

#include "core/sampling.hpp"
#include "core/volume.hpp"

namespace lhvis {
namespace {

Volume linearVolume(VoxelType t, Dims d) {
  Geometry g;
  g.dims = d;
  Volume v(g, t);
  dispatchVoxelType(t, [&](auto tag) {
    using T = decltype(tag);
    T* p = v.data<T>();
    for (int64_t k = 0; k < d.z; ++k)
      for (int64_t j = 0; j < d.y; ++j)
        for (int64_t i = 0; i < d.x; ++i) p[d.index(i, j, k)] = static_cast<T>(1 + i + 2 * j + 3 * k);
  });
  return v;
}

TEST(Volume, NativeTypeSizeAndXFastest) {
  for (VoxelType t : kAllVoxelTypes) {
    Volume v = linearVolume(t, {5, 4, 3});
    EXPECT_EQ(v.byteSize(), 5u * 4u * 3u * voxelSize(t)) << toString(t);
    EXPECT_EQ(v.valueAt(1, 0, 0), 2.0);   // x fastest: index 1 is (1, 0, 0)
    EXPECT_EQ(v.valueAt(0, 1, 0), 3.0);
    EXPECT_EQ(v.valueAt(0, 0, 1), 4.0);
    EXPECT_EQ(v.range().min, 1.0);
    EXPECT_EQ(v.range().max, 1.0 + 4 + 6 + 6);
  }
}

TEST(Volume, TrilinearIsExactOnTrilinearFunctions) {
  // f = 1 + x + 2y + 3z is reproduced exactly by trilinear interpolation anywhere inside.
  Volume v = linearVolume(VoxelType::Float32, {6, 5, 4});
  for (double x : {0.0, 0.25, 2.5, 4.999})
    for (double y : {0.0, 1.75, 3.5})
      for (double z : {0.0, 0.5, 2.99}) EXPECT_NEAR(sampleTrilinear(v, {x, y, z}), 1 + x + 2 * y + 3 * z, 1e-5);
}

TEST(Volume, TrilinearOnProductTermAndClamping) {
  Geometry g;
  g.dims = {3, 3, 3};
  Volume v(g, VoxelType::Float32);
  float* p = v.data<float>();
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 3; ++i) p[g.dims.index(i, j, k)] = static_cast<float>(i * j * k);
  // xyz is trilinear within each cell.
  EXPECT_NEAR(sampleTrilinear(v, {0.5, 0.5, 0.5}), 0.125, 1e-6);
  EXPECT_NEAR(sampleTrilinear(v, {1.5, 1.25, 1.75}), 1.5 * 1.25 * 1.75, 1e-5);
  // Outside the grid the border value continues.
  EXPECT_NEAR(sampleTrilinear(v, {5.0, 2.0, 2.0}), 8.0, 1e-6);
  EXPECT_NEAR(sampleTrilinear(v, {-1.0, 1.0, 1.0}), 0.0, 1e-6);
}

TEST(Volume, IndexToWorldUsesSpacingDirectionOrigin) {
  Geometry g;
  g.dims = {2, 2, 2};
  g.spacing = {2, 3, 4};
  g.origin = {10, 20, 30};
  g.direction.setColumn(0, {0, 1, 0});
  g.direction.setColumn(1, {-1, 0, 0});
  g.direction.setColumn(2, {0, 0, 1});
  const Vec3d w = g.indexToWorld({1, 1, 1});
  EXPECT_DOUBLE_EQ(w.x, 10 - 3);
  EXPECT_DOUBLE_EQ(w.y, 20 + 2);
  EXPECT_DOUBLE_EQ(w.z, 30 + 4);
  EXPECT_EQ(axisCodes(g.direction), "PRS");
  EXPECT_FALSE(isOblique(g.direction));
}

}  // namespace
}  // namespace lhvis
