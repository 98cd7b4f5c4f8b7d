#include "core/volume.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <new>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "core/memory.hpp"
#include "core/parallel.hpp"

namespace lhvis {
namespace {
constexpr std::size_t kAlignment = 64;  // a cache line; also enough for any SIMD load
}

void Volume::AlignedFree::operator()(std::byte* p) const {
  if (!owner) std::free(p);
}

Volume::Volume(const Geometry& geometry, VoxelType type) : geometry_(geometry), type_(type) {
  LHVIS_ASSERT(geometry.dims.x > 0 && geometry.dims.y > 0 && geometry.dims.z > 0, "dims {}x{}x{}", geometry.dims.x,
               geometry.dims.y, geometry.dims.z);
  const std::size_t bytes = byteSize();
  const std::size_t rounded = (bytes + kAlignment - 1) / kAlignment * kAlignment;
  void* p = std::aligned_alloc(kAlignment, rounded);
  if (!p) throw std::bad_alloc();
  data_.reset(static_cast<std::byte*>(p));
  adviseHugePages(p, rounded);
  // Zero in parallel: first touch also spreads the pages over the threads that will use them.
  parallelFor(0, static_cast<int64_t>(rounded), 1 << 22, [&](int64_t b, int64_t e) {
    std::memset(data_.get() + b, 0, static_cast<std::size_t>(e - b));
  });
}

Volume::Volume(const Geometry& geometry, VoxelType type, std::byte* data, std::shared_ptr<const void> owner)
    : geometry_(geometry), type_(type), data_(data, AlignedFree{std::move(owner)}) {
  LHVIS_ASSERT(geometry.dims.x > 0 && geometry.dims.y > 0 && geometry.dims.z > 0, "dims {}x{}x{}", geometry.dims.x,
               geometry.dims.y, geometry.dims.z);
  LHVIS_ASSERT(data != nullptr && data_.get_deleter().owner != nullptr, "wrapped voxels need data and an owner");
}

Volume Volume::clone() const {
  Volume v(geometry_, type_);
  std::memcpy(v.data_.get(), data_.get(), byteSize());
  v.rangeCache_ = rangeCache_;
  return v;
}

void Volume::setGeometry(const Geometry& g) {
  LHVIS_ASSERT(g.dims == geometry_.dims, "new dims {}x{}x{} differ", g.dims.x, g.dims.y, g.dims.z);
  geometry_ = g;
}

double Volume::valueAt(int64_t i, int64_t j, int64_t k) const {
  LHVIS_ASSERT(dims().contains(i, j, k), "voxel ({}, {}, {}) outside", i, j, k);
  const int64_t idx = dims().index(i, j, k);
  return dispatchVoxelType(type_, [&](auto t) {
    using T = decltype(t);
    return static_cast<double>(data<T>()[idx]);
  });
}

ValueRange Volume::range() const {
  if (rangeCache_) return *rangeCache_;
  if (empty()) return {};
  const int64_t n = voxelCount();
  constexpr int64_t kGrain = 1 << 20;
  std::vector<ValueRange> partial(static_cast<std::size_t>(chunkCount(0, n, kGrain)));
  dispatchVoxelType(type_, [&](auto t) {
    using T = decltype(t);
    const T* d = data<T>();
    parallelForChunks(0, n, kGrain, [&](int64_t c, int64_t b, int64_t e) {
      T lo = d[b], hi = d[b];
      for (int64_t i = b; i < e; ++i) {
        lo = std::min(lo, d[i]);
        hi = std::max(hi, d[i]);
      }
      partial[static_cast<std::size_t>(c)] = {static_cast<double>(lo), static_cast<double>(hi)};
    });
  });
  ValueRange r = partial.front();
  for (const auto& p : partial) {
    r.min = std::min(r.min, p.min);
    r.max = std::max(r.max, p.max);
  }
  rangeCache_ = r;
  return r;
}

}  // namespace lhvis

namespace lhvis {
std::string axisCodes(const Mat3d& direction) {
  static constexpr char kPos[3] = {'L', 'P', 'S'}, kNeg[3] = {'R', 'A', 'I'};
  std::string s;
  for (int c = 0; c < 3; ++c) {
    const Vec3d col = direction.column(c);
    int best = 0;
    for (int r = 1; r < 3; ++r)
      if (std::abs(col[r]) > std::abs(col[best])) best = r;
    s += col[best] >= 0 ? kPos[best] : kNeg[best];
  }
  return s;
}

bool isOblique(const Mat3d& direction) {
  for (int c = 0; c < 3; ++c) {
    const Vec3d col = normalize(direction.column(c));
    const double m = std::max({std::abs(col.x), std::abs(col.y), std::abs(col.z)});
    if (m < std::cos(0.01 * 3.14159265358979323846 / 180.0)) return true;
  }
  return false;
}

std::optional<std::string> valueScaleProblem(const Volume& v) {
  if (v.empty()) return std::nullopt;
  return valueScaleProblem(v.range(), v.geometry());
}

std::optional<std::string> valueScaleProblem(const ValueRange& r, const Geometry& g) {
  const Vec3d& sp = g.spacing;
  const double h = std::min({sp.x, sp.y, sp.z});
  const double perMm = r.width() / h;
  if (perMm <= kMaxValueSpanPerMm) return std::nullopt;
  return fmt::format("values from {:g} to {:g} over voxels {:g} mm apart: gradients of up to {:.3g} per mm would overflow "
                     "32-bit floats (lhvis handles at most {:g} per mm; rescale the values)",
                     r.min, r.max, h, perMm, kMaxValueSpanPerMm);
}

}  // namespace lhvis
