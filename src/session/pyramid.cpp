#include "session/pyramid.hpp"

#include <fmt/format.h>

namespace lhvis {
namespace fs = std::filesystem;

std::vector<Dims> pyramidLevels(const Dims& d) {
  std::vector<Dims> levels;
  for (int64_t f = 2;; f *= 2) {
    const Dims l{(d.x + f - 1) / f, (d.y + f - 1) / f, (d.z + f - 1) / f};
    levels.push_back(l);
    if (l.count() <= kPyramidSmallestVoxels || (l.x == 1 && l.y == 1 && l.z == 1)) break;
  }
  return levels;
}

Geometry pyramidGeometry(const Geometry& g, int level) {
  const double f = static_cast<double>(int64_t{1} << level);
  Geometry l = g;
  l.dims = pyramidLevels(g.dims).at(static_cast<std::size_t>(level - 1));
  l.spacing = g.spacing * f;
  l.origin = g.indexToWorld(Vec3d{(f - 1) / 2, (f - 1) / 2, (f - 1) / 2});
  return l;
}

fs::path pyramidFile(const fs::path& dir, int level) { return dir / "pyramid" / fmt::format("level_{}.nrrd", level); }

std::vector<int> pyramidLevelsIn(const fs::path& dir) {
  std::vector<int> levels;
  for (int k = 1; k < 32; ++k)
    if (fs::exists(pyramidFile(dir, k))) levels.push_back(k);
  return levels;
}

}  // namespace lhvis
