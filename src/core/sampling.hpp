#pragma once
// Trilinear interpolation in voxel coordinates: voxel (i, j, k) sits at position (i, j, k).
// Positions outside [0, n-1] on an axis are clamped to the border (the value is continued flat).
#include <algorithm>
#include <cmath>

#include "core/volume.hpp"

namespace lhvis {

template <class T>
inline float sampleTrilinear(const GridView<T>& g, float x, float y, float z) {
  const float cx = std::clamp(x, 0.0f, static_cast<float>(g.dims.x - 1));
  const float cy = std::clamp(y, 0.0f, static_cast<float>(g.dims.y - 1));
  const float cz = std::clamp(z, 0.0f, static_cast<float>(g.dims.z - 1));
  // The lower corner is at most n-2 so that the upper one exists (n == 1 degenerates to one voxel).
  const int64_t i = std::min<int64_t>(static_cast<int64_t>(cx), std::max<int64_t>(g.dims.x - 2, 0));
  const int64_t j = std::min<int64_t>(static_cast<int64_t>(cy), std::max<int64_t>(g.dims.y - 2, 0));
  const int64_t k = std::min<int64_t>(static_cast<int64_t>(cz), std::max<int64_t>(g.dims.z - 2, 0));
  const float fx = cx - static_cast<float>(i), fy = cy - static_cast<float>(j), fz = cz - static_cast<float>(k);
  const int64_t sx = g.dims.x > 1 ? 1 : 0, sy = g.dims.y > 1 ? g.dims.x : 0,
                sz = g.dims.z > 1 ? g.dims.x * g.dims.y : 0;
  const T* p = g.data + g.dims.index(i, j, k);
  auto v = [&](int64_t o) { return static_cast<float>(p[o]); };
  const float c00 = v(0) + fx * (v(sx) - v(0));
  const float c10 = v(sy) + fx * (v(sy + sx) - v(sy));
  const float c01 = v(sz) + fx * (v(sz + sx) - v(sz));
  const float c11 = v(sz + sy) + fx * (v(sz + sy + sx) - v(sz + sy));
  const float c0 = c00 + fy * (c10 - c00);
  const float c1 = c01 + fy * (c11 - c01);
  return c0 + fz * (c1 - c0);
}

// Generic (dispatching) version for single lookups; use the typed one in loops.
inline float sampleTrilinear(const Volume& v, const Vec3d& p) {
  return dispatchVoxelType(v.type(), [&](auto t) {
    using T = decltype(t);
    return sampleTrilinear(view<T>(v), static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z));
  });
}

}  // namespace lhvis
