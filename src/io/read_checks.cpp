// Checks shared by every reader: dimensions, spacing, memory, finite voxels.
#include "io/read_checks.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/parallel.hpp"
#include "io/volume_io.hpp"

namespace lhvis::detail {
namespace fs = std::filesystem;

std::string dimsText(const Dims& d) { return fmt::format("{}x{}x{}", d.x, d.y, d.z); }

void checkDims(const fs::path& file, const Dims& dims, VoxelType type, bool boundByMemory) {
  if (dims.x < 1 || dims.y < 1 || dims.z < 1)
    throw InputError(file, fmt::format("dimensions {} must all be at least 1", dimsText(dims)));
  constexpr int64_t kMaxSide = int64_t{1} << 31;
  if (dims.x > kMaxSide || dims.y > kMaxSide || dims.z > kMaxSide)
    throw InputError(file, fmt::format("dimensions {} are absurd (a side above 2^31)", dimsText(dims)));
  const long double bytes = static_cast<long double>(dims.x) * dims.y * dims.z * voxelSize(type);
  if (boundByMemory && bytes > static_cast<long double>(maxVolumeBytes()))
    throw InputError(
        file,
        fmt::format("dimensions {} {} need {:.3g} bytes, more than the {:.3g} bytes of memory allowed", dimsText(dims),
                    toString(type), static_cast<double>(bytes), static_cast<double>(maxVolumeBytes())));
}

void checkSpacing(const fs::path& file, const Vec3d& s) {
  for (int a = 0; a < 3; ++a)
    if (!(std::isfinite(s[a]) && s[a] > 0))
      throw InputError(file, fmt::format("spacing {} {} {} must be positive", s.x, s.y, s.z));
}

void checkFinite(const fs::path& file, const Volume& v) {
  if (v.type() != VoxelType::Float32) return;
  checkFinite(file, v.data<float>(), v.voxelCount(), v.dims(), 0);
}

void checkFinite(const fs::path& file, const float* d, int64_t n, const Dims& dm, int64_t firstIndex) {
  std::atomic<int64_t> first{std::numeric_limits<int64_t>::max()};
  std::atomic<int64_t> count{0};
  parallelFor(0, n, 1 << 20, [&](int64_t b, int64_t e) {
    int64_t local = 0, localFirst = std::numeric_limits<int64_t>::max();
    for (int64_t i = b; i < e; ++i)
      if (!std::isfinite(d[i])) {
        ++local;
        localFirst = std::min(localFirst, i);
      }
    count += local;
    int64_t cur = first.load();
    while (localFirst < cur && !first.compare_exchange_weak(cur, localFirst)) {
    }
  });
  if (count > 0) {
    const int64_t i = first.load() + firstIndex;
    const int64_t bad = count.load();
    throw InputError(file, fmt::format("{} float voxel{} NaN or infinite (the first at x={} y={} z={})", bad,
                                       bad == 1 ? " is" : "s are", i % dm.x, (i / dm.x) % dm.y, i / (dm.x * dm.y)));
  }
}

}  // namespace lhvis::detail
