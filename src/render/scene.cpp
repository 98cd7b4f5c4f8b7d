#include "render/scene.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/parallel.hpp"
#include "render/ray_constants.h"

namespace lhvis {

// The kernels read the fields as flat float arrays (4 and 2 floats per voxel, like RGBA32F and
// RG32F textures); these structs must have exactly that layout.
static_assert(sizeof(GradientSample) == 4 * sizeof(float) && offsetof(GradientSample, gx) == 0 &&
              offsetof(GradientSample, magnitude) == 3 * sizeof(float));
static_assert(sizeof(LhSample) == 2 * sizeof(float) && offsetof(LhSample, low) == 0 &&
              offsetof(LhSample, high) == sizeof(float));

namespace {

template <class T>
void valueRanges(const Volume& v, BrickGrid& b) {
  const T* d = v.data<T>();
  const Dims n = v.dims();
  parallelFor(0, b.nz, 1, [&](int64_t z0, int64_t z1) {
    for (int64_t bz = z0; bz < z1; ++bz)
      for (int64_t by = 0; by < b.ny; ++by)
        for (int64_t bx = 0; bx < b.nx; ++bx) {
          const int64_t x0 = bx * b.size, y0 = by * b.size, zz0 = bz * b.size;
          const int64_t x1 = std::min(x0 + b.size, n.x - 1), y1 = std::min(y0 + b.size, n.y - 1),
                        zz1 = std::min(zz0 + b.size, n.z - 1);
          float lo = std::numeric_limits<float>::infinity(), hi = -lo;
          for (int64_t z = zz0; z <= zz1; ++z)
            for (int64_t y = y0; y <= y1; ++y) {
              const T* row = d + n.index(0, y, z);
              for (int64_t x = x0; x <= x1; ++x) {
                const float f = static_cast<float>(row[x]);
                lo = std::min(lo, f);
                hi = std::max(hi, f);
              }
            }
          const std::size_t i = static_cast<std::size_t>(bx + b.nx * (by + b.ny * bz));
          b.valueMin[i] = lo;
          b.valueMax[i] = hi;
        }
  });
}

// Per-brick min and max of C channels of texels with `stride` floats per voxel (channels
// first..first+C-1), all in one pass: each brick's voxels are visited row by row, each row once per
// brick column through a pointer (no index arithmetic per voxel).
template <int C>
void fieldRanges(const float* texels, int stride, int first, const Dims& n, const BrickGrid& b, std::vector<float>* mins,
                 std::vector<float>* maxs) {
  for (int c = 0; c < C; ++c) {
    mins[c].assign(static_cast<std::size_t>(b.count()), 0.0f);
    maxs[c].assign(static_cast<std::size_t>(b.count()), 0.0f);
  }
  parallelFor(0, b.nz, 1, [&](int64_t z0, int64_t z1) {
    for (int64_t bz = z0; bz < z1; ++bz)
      for (int64_t by = 0; by < b.ny; ++by)
        for (int64_t bx = 0; bx < b.nx; ++bx) {
          const int64_t x0 = bx * b.size, y0 = by * b.size, zz0 = bz * b.size;
          const int64_t x1 = std::min(x0 + b.size, n.x - 1), y1 = std::min(y0 + b.size, n.y - 1),
                        zz1 = std::min(zz0 + b.size, n.z - 1);
          float lo[C], hi[C];
          for (int c = 0; c < C; ++c) lo[c] = std::numeric_limits<float>::infinity(), hi[c] = -lo[c];
          for (int64_t z = zz0; z <= zz1; ++z)
            for (int64_t y = y0; y <= y1; ++y) {
              const float* row = texels + n.index(x0, y, z) * stride + first;
              for (int64_t x = 0; x <= x1 - x0; ++x, row += stride)
                for (int c = 0; c < C; ++c) {
                  lo[c] = std::min(lo[c], row[c]);
                  hi[c] = std::max(hi[c], row[c]);
                }
            }
          const std::size_t i = static_cast<std::size_t>(bx + b.nx * (by + b.ny * bz));
          for (int c = 0; c < C; ++c) mins[c][i] = lo[c], maxs[c][i] = hi[c];
        }
  });
}

// |g| of the central differences at voxel (x, y, z), per mm, neighbours clamped at the border
// (what the kernel's on-the-fly gradient gives at a voxel centre).
template <class T>
float centralMagnitude(const T* d, const Dims& n, const Vec3d& halfInv, int64_t x, int64_t y, int64_t z) {
  auto at = [&](int64_t i, int64_t j, int64_t k) {
    i = std::clamp<int64_t>(i, 0, n.x - 1), j = std::clamp<int64_t>(j, 0, n.y - 1),
    k = std::clamp<int64_t>(k, 0, n.z - 1);
    return static_cast<double>(d[n.index(i, j, k)]);
  };
  const double gx = (at(x + 1, y, z) - at(x - 1, y, z)) * halfInv.x;
  const double gy = (at(x, y + 1, z) - at(x, y - 1, z)) * halfInv.y;
  const double gz = (at(x, y, z + 1) - at(x, y, z - 1)) * halfInv.z;
  return static_cast<float>(std::sqrt(gx * gx + gy * gy + gz * gz));
}

}  // namespace

RenderScene::RenderScene(const Volume& volume, const GradientField* gradient, const LhField* lh,
                         const SceneOptions& options)
    : volume_(&volume), gradient_(gradient), lh_(lh), options_(options) {
  const Dims n = volume.dims();
  if (volume.empty()) throw InputError("volume", "is empty");
  if (n.x < 2 || n.y < 2 || n.z < 2)
    throw InputError("volume",
                     fmt::format("{}x{}x{} voxels: rendering needs at least 2 along every axis", n.x, n.y, n.z));
  if (n.x > (1 << 30) || n.y > (1 << 30) || n.z > (1 << 30))
    throw InputError("volume", fmt::format("{}x{}x{} voxels: a side is too long to render", n.x, n.y, n.z));
  const int bs = options.brickSize;
  constexpr int kMinBrick = 1 << LHVIS_BRICK_SHIFT_MIN, kMaxBrick = 1 << LHVIS_BRICK_SHIFT_MAX;
  if (bs < kMinBrick || bs > kMaxBrick || (bs & (bs - 1)) != 0)
    throw InputError("brick size", fmt::format("must be a power of two in [{}, {}], got {}", kMinBrick, kMaxBrick, bs));
  if (gradient && (!(gradient->dims == n) || gradient->samples.size() != static_cast<std::size_t>(n.count())))
    throw InputError("gradient", fmt::format("the gradient field is {}x{}x{}, the volume {}x{}x{}", gradient->dims.x,
                                             gradient->dims.y, gradient->dims.z, n.x, n.y, n.z));
  if (lh && (!(lh->dims == n) || lh->values.size() != static_cast<std::size_t>(n.count())))
    throw InputError("LH values", fmt::format("the LH field is {}x{}x{}, the volume {}x{}x{}", lh->dims.x, lh->dims.y,
                                              lh->dims.z, n.x, n.y, n.z));
  range_ = volume.range();

  bricks_.size = bs;
  bricks_.shift = 0;
  while ((1 << bricks_.shift) < bs) ++bricks_.shift;
  // Cells run from 0 to n - 2 on each axis.
  bricks_.nx = static_cast<int>(((n.x - 2) >> bricks_.shift) + 1);
  bricks_.ny = static_cast<int>(((n.y - 2) >> bricks_.shift) + 1);
  bricks_.nz = static_cast<int>(((n.z - 2) >> bricks_.shift) + 1);
  bricks_.valueMin.resize(static_cast<std::size_t>(bricks_.count()));
  bricks_.valueMax.resize(static_cast<std::size_t>(bricks_.count()));
  dispatchVoxelType(volume.type(), [&](auto t) { valueRanges<decltype(t)>(volume, bricks_); });
  // The gradient's ranges serve the 2D function only: computed when one is prepared
  // (gradientRanges()).
  if (lh) {
    if (options.lhHistogram == LhHistogramKind::Mirrored) {
      if (lh->secondDerivative.size() != lh->values.size())
        throw InputError("LH values", "mirrored LH values need the second directional derivative of every voxel");
      // Mirrored LH (thesis 4.4.2): swap L and H where f'' > 0, the low side of a boundary.
      mirroredLh_ = lh->values;
      for (std::size_t i = 0; i < mirroredLh_.size(); ++i)
        if (lh->secondDerivative[i] > 0) std::swap(mirroredLh_[i].low, mirroredLh_[i].high);
    }
    std::vector<float> mins[2], maxs[2];
    fieldRanges<2>(lhTexels(), 2, 0, n, bricks_, mins, maxs);
    bricks_.lowMin = std::move(mins[0]), bricks_.lowMax = std::move(maxs[0]);
    bricks_.highMin = std::move(mins[1]), bricks_.highMax = std::move(maxs[1]);
  }
}

const BrickGrid& RenderScene::gradientRanges() const {
  std::call_once(gradientRangesOnce_, [&] {
    if (!gradient_) return;
    std::vector<float> mins[1], maxs[1];
    fieldRanges<1>(gradientTexels(), 4, 3, volume_->dims(), bricks_, mins, maxs);
    bricks_.gradientMin = std::move(mins[0]);
    bricks_.gradientMax = std::move(maxs[0]);
  });
  return bricks_;
}

void RenderScene::setLabels(const Dims& dims, std::span<const uint16_t> labels) {
  if (labels.empty()) {
    labels_ = nullptr;
    return;
  }
  const Dims n = volume_->dims();
  if (!(dims == n))
    throw InputError("labels", fmt::format("the label volume is {}x{}x{}, the volume {}x{}x{}", dims.x, dims.y, dims.z,
                                           n.x, n.y, n.z));
  if (labels.size() != static_cast<std::size_t>(n.count()))
    throw InputError("labels",
                     fmt::format("{} labels for the {} voxels of {}x{}x{}", labels.size(), n.count(), n.x, n.y, n.z));
  labels_ = labels.data();
}

const float* RenderScene::lhTexels() const {
  if (!lh_) return nullptr;
  const LhValues& v = options_.lhHistogram == LhHistogramKind::Mirrored ? mirroredLh_ : lh_->values;
  return reinterpret_cast<const float*>(v.data());
}

const float* RenderScene::gradientTexels() const {
  return gradient_ ? reinterpret_cast<const float*>(gradient_->samples.data()) : nullptr;
}

const GradientStatistics& RenderScene::gradientStatistics() const {
  std::call_once(statsOnce_, [&] {
    if (gradient_) {
      stats_ = std::make_shared<const GradientStatistics>(lhvis::gradientStatistics(*gradient_));
      return;
    }
    const Dims n = volume_->dims();
    const Geometry& g = volume_->geometry();
    const Vec3d halfInv{0.5 / g.spacing.x, 0.5 / g.spacing.y, 0.5 / g.spacing.z};
    dispatchVoxelType(volume_->type(), [&](auto t) {
      using T = decltype(t);
      const T* d = volume_->data<T>();
      stats_ = std::make_shared<const GradientStatistics>(magnitudeStatistics(n.count(), [&](int64_t i) {
        const int64_t x = i % n.x, y = (i / n.x) % n.y, z = i / (n.x * n.y);
        return centralMagnitude(d, n, halfInv, x, y, z);
      }));
    });
  });
  return *stats_;
}

void RenderScene::adoptGradientStatistics(std::shared_ptr<const GradientStatistics> stats) {
  LHVIS_ASSERT(stats && stats->histogram.size() == GradientStatistics::kBins, "adopted gradient statistics");
  std::call_once(statsOnce_, [&] { stats_ = std::move(stats); });
}

double RenderScene::gradientMagnitudeMax() const { return gradientStatistics().max; }

double RenderScene::gradientMagnitudePercentile(double p) const { return gradientStatistics().percentile(p); }

}  // namespace lhvis
