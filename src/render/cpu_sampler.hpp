#pragma once
// The CPU's data access for the ray march (ray_kernel.hpp's RaySampler): trilinear fetches from the
// volume's arrays, the gradient (interpolated from the precomputed field or differenced on the
// fly), the LH values, the table lookups, the brick maps and the nearest voxel's label and its
// style. The OpenGL ray caster's sampler reads textures and buffers instead and gives the same
// values (up to the GPU's filter weights; labels and styles exactly, by texelFetch): index p
// there is texture coordinate (p + 0.5) / n.
#include <algorithm>
#include <cstdint>
#include <cstring>

#include "core/vec.hpp"
#include "render/frame.hpp"
#include "tf/tf_lookup.hpp"

namespace lhvis {

struct GridDims {
  int nx = 0, ny = 0, nz = 0;  // each >= 2
  int64_t sy = 0, sz = 0;      // strides of y and z in voxels
};

// The cell containing a position (clamped into the volume) and the position inside it; base is
// the array offset of its lower corner voxel.
struct CpuCell {
  int i, j, k;
  int64_t base;
  float fx, fy, fz;
};

inline CpuCell locateCell(const GridDims& d, const Vec3f& p) {
  const float x = std::clamp(p.x, 0.0f, static_cast<float>(d.nx - 1));
  const float y = std::clamp(p.y, 0.0f, static_cast<float>(d.ny - 1));
  const float z = std::clamp(p.z, 0.0f, static_cast<float>(d.nz - 1));
  const int i = std::min(static_cast<int>(x), d.nx - 2);
  const int j = std::min(static_cast<int>(y), d.ny - 2);
  const int k = std::min(static_cast<int>(z), d.nz - 2);
  const float fx = x - static_cast<float>(i), fy = y - static_cast<float>(j), fz = z - static_cast<float>(k);
  return {i, j, k, i + j * d.sy + k * d.sz, fx, fy, fz};
}

// Trilinear interpolation of one scalar per voxel (the same weights as core/sampling.hpp).
template <class T>
inline float fetchScalar(const T* a, const GridDims& d, const CpuCell& c) {
  const T* p = a + c.base;
  const int64_t sy = d.sy, sz = d.sz;
  const float v000 = static_cast<float>(p[0]), v100 = static_cast<float>(p[1]);
  const float v010 = static_cast<float>(p[sy]), v110 = static_cast<float>(p[sy + 1]);
  const float v001 = static_cast<float>(p[sz]), v101 = static_cast<float>(p[sz + 1]);
  const float v011 = static_cast<float>(p[sz + sy]), v111 = static_cast<float>(p[sz + sy + 1]);
  const float c00 = v000 + c.fx * (v100 - v000), c10 = v010 + c.fx * (v110 - v010);
  const float c01 = v001 + c.fx * (v101 - v001), c11 = v011 + c.fx * (v111 - v011);
  const float c0 = c00 + c.fy * (c10 - c00), c1 = c01 + c.fy * (c11 - c01);
  return c0 + c.fz * (c1 - c0);
}

// Trilinear interpolation of N floats per voxel (N = 4: gradient texels, N = 2: LH texels).
template <int N>
inline void fetchVector(const float* a, const GridDims& d, const CpuCell& c, float* out) {
#if defined(__GNUC__)
  if constexpr (N == 4) {
    // The four channels at once (one 16-byte load per corner); the same arithmetic per channel.
    using F4 = float __attribute__((vector_size(16)));
    const float* p = a + c.base * 4;
    const int64_t sy = d.sy * 4, sz = d.sz * 4;
    auto at = [&](int64_t o) {
      F4 v;
      std::memcpy(&v, p + o, sizeof v);
      return v;
    };
    const F4 v000 = at(0), v100 = at(4), v010 = at(sy), v110 = at(sy + 4);
    const F4 v001 = at(sz), v101 = at(sz + 4), v011 = at(sz + sy), v111 = at(sz + sy + 4);
    const F4 c00 = v000 + c.fx * (v100 - v000), c10 = v010 + c.fx * (v110 - v010);
    const F4 c01 = v001 + c.fx * (v101 - v001), c11 = v011 + c.fx * (v111 - v011);
    const F4 c0 = c00 + c.fy * (c10 - c00), c1 = c01 + c.fy * (c11 - c01);
    const F4 r = c0 + c.fz * (c1 - c0);
    std::memcpy(out, &r, sizeof r);
    return;
  }
#endif
  const float* p = a + c.base * N;
  const int64_t sx = N, sy = d.sy * N, sz = d.sz * N;
  for (int n = 0; n < N; ++n) {
    const float c00 = p[n] + c.fx * (p[sx + n] - p[n]);
    const float c10 = p[sy + n] + c.fx * (p[sy + sx + n] - p[sy + n]);
    const float c01 = p[sz + n] + c.fx * (p[sz + sx + n] - p[sz + n]);
    const float c11 = p[sz + sy + n] + c.fx * (p[sz + sy + sx + n] - p[sz + sy + n]);
    const float c0 = c00 + c.fy * (c10 - c00), c1 = c01 + c.fy * (c11 - c01);
    out[n] = c0 + c.fz * (c1 - c0);
  }
}

// The arrays a CPU frame reads; every pointer borrows memory that outlives the frame.
template <class T>
struct CpuFrameData {
  const T* values = nullptr;  // one value per voxel, x fastest
  // 4 floats per voxel: gx, gy, gz (per mm, grid frame), |g|; read when FrameParams::precomputedGradient.
  const float* gradient = nullptr;
  const float* lh = nullptr;               // 2 floats per voxel: F_L, F_H (the LH transfer function only)
  const Color4* lutTexels = nullptr;       // the table of the frame's TF kind (lut1D or lut2D's size)
  const uint8_t* brickDistance = nullptr;  // per brick: Chebyshev distance to a brick that may contribute (0: may)
  const float* brickValueMax = nullptr;    // per brick maximum value, for MIP
  const uint32_t* cellMasks = nullptr;     // per brick, cellWords words (FrameParams::cellMasks)
  const uint16_t* labels = nullptr;        // one label per voxel, x fastest (read when FrameParams::labels)
  const Color4* labelStyles = nullptr;     // FrameParams::labelCount style texels (LutViewLabels)
};

// T is the voxel type (any arithmetic type, read as float). Build with makeCpuSampler.
template <class T>
struct CpuSampler {
  using Cell = CpuCell;

  CpuFrameData<T> data;
  GridDims dims;
  Vec3f halfInvSpacing;
  LutView1D lut1D;
  LutView2D lut2D;
  LutViewLabels labelStyles;

  Cell locate(const Vec3f& p) const { return locateCell(dims, p); }
  float value(const Cell& c) const { return fetchScalar(data.values, dims, c); }

  // Central differences of the interpolated field one voxel either side, per mm (on the fly,
  // thesis 4.5.3's second option). At voxel centres this equals the central-difference
  // GradientField inside.
  Vec3f gradientOnTheFly(const Vec3f& p) const {
    auto at = [&](const Vec3f& q) { return value(locate(q)); };
    const float dx = at({p.x + 1, p.y, p.z}) - at({p.x - 1, p.y, p.z});
    const float dy = at({p.x, p.y + 1, p.z}) - at({p.x, p.y - 1, p.z});
    const float dz = at({p.x, p.y, p.z + 1}) - at({p.x, p.y, p.z - 1});
    return {dx * halfInvSpacing.x, dy * halfInvSpacing.y, dz * halfInvSpacing.z};
  }
  // The gradient (per mm, grid frame) and its magnitude at p in cell c: interpolated from the
  // precomputed field when there is one (the magnitude channel is interpolated too, as a GPU
  // texture would), else on the fly.
  void gradient(const Cell& c, const Vec3f& p, Vec3f& g, float& magnitude) const {
    if (data.gradient) {
      float t[4];
      fetchVector<4>(data.gradient, dims, c, t);
      g = {t[0], t[1], t[2]};
      magnitude = t[3];
    } else {
      g = gradientOnTheFly(p);
      magnitude = length(g);
    }
  }
  void lh(const Cell& c, float& low, float& high) const {
    float t[2];
    fetchVector<2>(data.lh, dims, c, t);
    low = t[0], high = t[1];
  }

  Color4 lookup1D(float v) const { return lookup1DLinear(lut1D, v); }
  // Qualified: the members' names hide the free lookups of tf_lookup.hpp.
  Color4 lookup2DLinear(float x, float y) const { return ::lhvis::lookup2DLinear(lut2D, x, y); }
  Color4 lookup2DNearest(float x, float y) const { return ::lhvis::lookup2DNearest(lut2D, x, y); }

  int brickDistance(int64_t brick) const { return data.brickDistance[brick]; }
  float brickValueMax(int64_t brick) const { return data.brickValueMax[brick]; }
  uint32_t cellMaskWord(int64_t word) const { return data.cellMasks[word]; }

  // The nearest-voxel rule (ray_kernel.hpp) on the cell locate found: fx, fy, fz are the exact
  // x - c of that rule, since locateCell clamps x first and subtracts the integer corner.
  uint32_t label(const Cell& c) const {
    const int64_t v = c.base + (c.fx >= 0.5f ? 1 : 0) + (c.fy >= 0.5f ? dims.sy : 0) + (c.fz >= 0.5f ? dims.sz : 0);
    return data.labels[v];
  }
  Color4 labelStyle(uint32_t label) const { return lookupLabelStyle(labelStyles, label); }
};

// The CPU sampler of a frame: its grid, spacing and table domains from f, its arrays from d.
// Expects f from makeFrameParams and d from the same scene and prepared TF; without
// f.precomputedGradient the gradient pointer is dropped (the gradient is differenced on the fly).
template <class T>
CpuSampler<T> makeCpuSampler(const FrameParams& f, const CpuFrameData<T>& d) {
  CpuSampler<T> s;
  s.data = d;
  if (!f.precomputedGradient) s.data.gradient = nullptr;
  s.dims = {f.volumeX, f.volumeY, f.volumeZ, int64_t{f.volumeX}, int64_t{f.volumeX} * f.volumeY};
  s.halfInvSpacing = f.halfInvSpacing;
  s.labelStyles = {d.labelStyles, f.labelCount};
  const LutFilter filter = f.tfKind == LHVIS_TF_LH ? LutFilter::Nearest : LutFilter::Linear;
  if (f.tfKind == LHVIS_TF_INTENSITY_1D)
    s.lut1D = {d.lutTexels, f.lut1D.size, f.lut1D.lo, f.lut1D.hi, filter, f.lut1D.scale};
  else
    s.lut2D = {d.lutTexels, f.lut2D.width, f.lut2D.height, f.lut2D.xLo,    f.lut2D.xHi,
               f.lut2D.yLo, f.lut2D.yHi,   filter,         f.lut2D.xScale, f.lut2D.yScale};
  return s;
}

}  // namespace lhvis
