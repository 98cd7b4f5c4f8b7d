#include "analysis/despike.hpp"

#include <algorithm>
#include <cstring>
#include <vector>

#include <fmt/format.h>

#include "core/parallel.hpp"

namespace lhvis {

int64_t despikeWindow(const Volume& v, double threshold, std::byte* out, const Dims& whole, int64_t wy0, int64_t wz0,
                      int64_t cy0, int64_t cy1, int64_t cz0, int64_t cz1) {
  const Dims& d = v.dims();
  std::memcpy(out, v.bytes(), v.byteSize());
  if (!(threshold > 0) || d.count() == 0) return 0;
  const int64_t nx = d.x, ny = d.y, nz = d.z, sy = nx, sz = nx * ny;
  return dispatchVoxelType(v.type(), [&](auto tag) -> int64_t {
    using T = decltype(tag);
    const T* f = v.data<T>();
    T* o = reinterpret_cast<T*>(out);
    std::vector<int64_t> counts(static_cast<std::size_t>(chunkCount(0, nz, 1)), 0);
    parallelForChunks(0, nz, 1, [&](int64_t chunk, int64_t z0, int64_t z1) {
      double around[26];
      int64_t replaced = 0;
      for (int64_t z = z0; z < z1; ++z)
        for (int64_t y = 0; y < ny; ++y) {
          const int64_t gy = wy0 + y, gz = wz0 + z;
          for (int64_t x = 0; x < nx; ++x) {
            const int64_t i = z * sz + y * sy + x;
            const double c = static_cast<double>(f[i]);
            // Most voxels are settled by one neighbour: within the threshold of it, no spike.
            if (nx > 1) {
              const double first = static_cast<double>(f[x + 1 < nx ? i + 1 : i - 1]);
              if (!(c - first > threshold || first - c > threshold)) continue;
            }
            bool known = true, above = true, below = true;
            int n = 0;
            for (int dz = -1; dz <= 1 && known; ++dz)
              for (int dy = -1; dy <= 1 && known; ++dy)
                for (int dx = -1; dx <= 1; ++dx) {
                  if (dx == 0 && dy == 0 && dz == 0) continue;
                  const int64_t xx = x + dx, wy = gy + dy, wz = gz + dz;
                  if (xx < 0 || xx >= nx || wy < 0 || wy >= whole.y || wz < 0 || wz >= whole.z) continue;  // off the grid
                  if (y + dy < 0 || y + dy >= ny || z + dz < 0 || z + dz >= nz) {
                    known = false;  // in the grid, not in the window
                    break;
                  }
                  const double w = static_cast<double>(f[i + dz * sz + dy * sy + dx]);
                  above = above && c - w > threshold;
                  below = below && w - c > threshold;
                  around[n++] = w;
                }
            if (!known || n == 0 || !(above || below)) continue;
            // The lower median: a value of the neighbours, exact in T.
            std::nth_element(around, around + (n - 1) / 2, around + n);
            o[i] = static_cast<T>(around[(n - 1) / 2]);
            if (gy >= cy0 && gy < cy1 && gz >= cz0 && gz < cz1) ++replaced;
          }
        }
      counts[static_cast<std::size_t>(chunk)] = replaced;
    });
    int64_t total = 0;
    for (int64_t c : counts) total += c;
    return total;
  });
}

std::optional<Volume> despiked(const Volume& v, double threshold, int64_t* count) {
  if (count) *count = 0;
  if (!(threshold > 0) || v.voxelCount() == 0) return std::nullopt;
  Volume out(v.geometry(), v.type());
  const Dims& d = v.dims();
  const int64_t n = despikeWindow(v, threshold, out.mutableBytes(), d, 0, 0, 0, d.y, 0, d.z);
  if (count) *count = n;
  if (n == 0) return std::nullopt;
  return out;
}

std::string despikeNote(int64_t spikes, double fraction) {
  return fmt::format("{} isolated voxel{} (beyond all 26 neighbours by more than {} of the range) replaced by their "
                     "neighbours' median before the derivatives (--despike 0: kept)",
                     spikes, spikes == 1 ? "" : "s", fraction);
}

}  // namespace lhvis
