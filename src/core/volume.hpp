#pragma once
// The volume model: a 3D scalar grid in its native voxel type, x fastest, with the physical
// geometry (spacing, origin, direction cosines) that maps grid indices to world (LPS, millimetres).
#include <cstddef>
#include <memory>
#include <optional>
#include <string>

#include "core/error.hpp"
#include "core/vec.hpp"
#include "core/voxel_type.hpp"

namespace lhvis {

// Where the grid lies in the world: world = origin + direction * (spacing ⊙ index).
// direction's columns are the unit world directions of the grid axes i, j, k.
struct Geometry {
  Dims dims;
  Vec3d spacing{1, 1, 1};
  Vec3d origin{0, 0, 0};
  Mat3d direction = Mat3d::identity();

  Vec3d indexToWorld(const Vec3d& ijk) const { return origin + direction * mul(spacing, ijk); }
  bool operator==(const Geometry&) const = default;
};

struct ValueRange {
  double min = 0, max = 0;
  double width() const { return max - min; }
};

class Volume {
 public:
  Volume() = default;
  // Allocates a zero-filled grid. Expects dims with every side >= 1; the caller has checked sizes
  // against memory (io does that for files). Throws std::bad_alloc when memory runs out.
  Volume(const Geometry& geometry, VoxelType type);
  // Wraps voxels it does not own, without a copy (the Python module's numpy arrays, and several
  // sessions over one volume): data holds geometry.dims.count() voxels of type, x fastest, and
  // stays valid while owner lives; the volume keeps owner until it is destroyed.
  Volume(const Geometry& geometry, VoxelType type, std::byte* data, std::shared_ptr<const void> owner);

  Volume(Volume&&) noexcept = default;
  Volume& operator=(Volume&&) noexcept = default;
  Volume(const Volume&) = delete;
  Volume& operator=(const Volume&) = delete;
  Volume clone() const;

  const Geometry& geometry() const { return geometry_; }
  void setGeometry(const Geometry& g);  // dims must stay the same
  const Dims& dims() const { return geometry_.dims; }
  VoxelType type() const { return type_; }
  int64_t voxelCount() const { return geometry_.dims.count(); }
  std::size_t byteSize() const { return static_cast<std::size_t>(voxelCount()) * voxelSize(type_); }
  bool empty() const { return !data_; }

  // Typed access; T must match type() (asserted).
  template <class T>
  const T* data() const {
    LHVIS_ASSERT(voxelTypeOf<T>() == type_, "requested {} from a {} volume", toString(voxelTypeOf<T>()),
                 toString(type_));
    return reinterpret_cast<const T*>(data_.get());
  }
  template <class T>
  T* data() {
    LHVIS_ASSERT(voxelTypeOf<T>() == type_, "requested {} from a {} volume", toString(voxelTypeOf<T>()),
                 toString(type_));
    rangeCache_.reset();
    return reinterpret_cast<T*>(data_.get());
  }
  const std::byte* bytes() const { return data_.get(); }
  std::byte* mutableBytes() {
    rangeCache_.reset();
    return data_.get();
  }

  // The value of one voxel as double (slow: dispatches on the type; for tests and single lookups).
  double valueAt(int64_t i, int64_t j, int64_t k) const;
  // Minimum and maximum voxel value (computed once, in parallel, and cached until data is mutated).
  ValueRange range() const;

 private:
  // Frees memory the volume allocated; memory it wraps is released with its owner instead.
  struct AlignedFree {
    std::shared_ptr<const void> owner;
    void operator()(std::byte* p) const;
  };
  Geometry geometry_;
  VoxelType type_ = VoxelType::UInt8;
  std::unique_ptr<std::byte, AlignedFree> data_;
  mutable std::optional<ValueRange> rangeCache_;
};

// A read-only typed view of a grid, for hot loops (no dispatch per voxel).
template <class T>
struct GridView {
  const T* data = nullptr;
  Dims dims;
  T at(int64_t i, int64_t j, int64_t k) const { return data[dims.index(i, j, k)]; }
};

template <class T>
GridView<T> view(const Volume& v) {
  return {v.data<T>(), v.dims()};
}

}  // namespace lhvis

namespace lhvis {
// The world directions (LPS: +x left, +y posterior, +z superior) the grid axes i, j, k point
// toward, as three letters, e.g. "LPS" for an identity direction matrix, "LAS" when j points anterior.
std::string axisCodes(const Mat3d& direction);
// True when an axis is not within 0.01 degrees of a world axis.
bool isOblique(const Mat3d& direction);

// The largest span of values per millimetre of the smallest spacing that the derivatives' 32-bit
// float arithmetic holds: |g|^2 of three components must stay finite (FLT_MAX = 3.4e38, so
// |g| < 1.06e19), with a margin of ten for the kernels' weights.
inline constexpr double kMaxValueSpanPerMm = 1e18;
// Why the volume's gradients would overflow float (its values span more than kMaxValueSpanPerMm
// times its smallest spacing), nullopt when they cannot. The analysis refuses such volumes (the
// session naming their file); reading them is fine.
std::optional<std::string> valueScaleProblem(const Volume& v);
// The same for a volume known by its range and grid (a streamed one).
std::optional<std::string> valueScaleProblem(const ValueRange& r, const Geometry& g);
}  // namespace lhvis
