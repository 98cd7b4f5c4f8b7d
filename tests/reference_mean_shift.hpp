#pragma once
// The plain mean shift of thesis 4.3, written for clarity only, as the reference that the fast
// implementation (src/analysis/mean_shift*.cpp) is checked against: continuous positions, every
// iteration sums over all bins (Eq. 4.13 with g from Eq. 4.16 or 4.18), no memo, no grid tricks.
// Empty bins add zero to both sums of Eq. 4.13, so the loop visits the non-empty ones only.
#include <cmath>
#include <cstdint>
#include <vector>

#include "analysis/mean_shift.hpp"
#include "core/parallel.hpp"

namespace lhvis::test {

struct ReferenceMeanShift {
  std::vector<BinPoint> endpoint;  // per bin: where its ascent converged (NaN for empty bins)
  std::vector<BinPoint> modes;     // distinct modes: endpoints closer than the merge distance are one
  std::vector<double> modeWeight;  // voxels per mode
  std::vector<int> binMode;        // per bin: index into modes, -1 for empty bins
};

// Ascent from every non-empty bin's centre (bin coordinates: centre of bin i at i + 0.5) until a step
// is shorter than tol. Endpoints join the first earlier mode closer than mergeDistance, in bin order.
inline ReferenceMeanShift referenceMeanShift(const WeightedGrid2D& g, MeanShiftKernel kernel, double hBins,
                                             double tol = 1e-5, int maxIterations = 20000, double mergeDistance = 1.0) {
  struct Point {
    int i, j;
    double x, y, w;
  };
  std::vector<Point> points;
  for (int j = 0; j < g.height; ++j)
    for (int i = 0; i < g.width; ++i) {
      const double w = g.weights[static_cast<std::size_t>(j) * g.width + i];
      if (w > 0) points.push_back({i, j, i + 0.5, j + 0.5, w});
    }
  const double h2 = hBins * hBins;
  // Epanechnikov: g = -k'_E = 1 inside the window (Eq. 4.16). Normal: g proportional to -k'_N
  // (Eq. 4.18), exp(-|d|^2 / 2h^2), taken as exp(-dx^2 / 2h^2) exp(-dy^2 / 2h^2) so that a step
  // needs width + height exponentials instead of one per bin.
  auto mean = [&](double x, double y, double& mx, double& my) {
    std::vector<double> gx, gy;
    if (kernel == MeanShiftKernel::Normal) {
      for (int i = 0; i < g.width; ++i) gx.push_back(std::exp(-((i + 0.5) - x) * ((i + 0.5) - x) / (2 * h2)));
      for (int j = 0; j < g.height; ++j) gy.push_back(std::exp(-((j + 0.5) - y) * ((j + 0.5) - y) / (2 * h2)));
    }
    double s0 = 0, sx = 0, sy = 0;
    for (const Point& p : points) {
      const double dx = p.x - x, dy = p.y - y;
      const double k = kernel == MeanShiftKernel::Epanechnikov ? (dx * dx + dy * dy <= h2 ? 1.0 : 0.0)
                                                               : gx[static_cast<std::size_t>(p.i)] * gy[static_cast<std::size_t>(p.j)];
      s0 += p.w * k;
      sx += p.w * k * p.x;
      sy += p.w * k * p.y;
    }
    if (!(s0 > 0)) return false;
    mx = sx / s0;
    my = sy / s0;
    return true;
  };
  ReferenceMeanShift r;
  const double nan = std::nan("");
  r.endpoint.assign(g.weights.size(), {nan, nan});
  // Each ascent is independent of the others; parallelFor only shares them out.
  parallelFor(0, static_cast<int64_t>(g.weights.size()), 16, [&](int64_t b0, int64_t e0) {
    for (int64_t b = b0; b < e0; ++b) {
      if (!(g.weights[static_cast<std::size_t>(b)] > 0)) continue;
      double x = static_cast<double>(b % g.width) + 0.5, y = static_cast<double>(b / g.width) + 0.5;
      for (int k = 0; k < maxIterations; ++k) {
        double mx = 0, my = 0;
        if (!mean(x, y, mx, my)) break;
        const double step2 = (mx - x) * (mx - x) + (my - y) * (my - y);
        x = mx;
        y = my;
        if (step2 < tol * tol) break;
      }
      r.endpoint[static_cast<std::size_t>(b)] = {x, y};
    }
  });
  r.binMode.assign(g.weights.size(), -1);
  for (std::size_t b = 0; b < g.weights.size(); ++b) {
    if (!(g.weights[b] > 0)) continue;
    const BinPoint e = r.endpoint[b];
    int found = -1;
    for (std::size_t m = 0; m < r.modes.size() && found < 0; ++m)
      if (std::hypot(r.modes[m].x - e.x, r.modes[m].y - e.y) < mergeDistance) found = static_cast<int>(m);
    if (found < 0) {
      found = static_cast<int>(r.modes.size());
      r.modes.push_back(e);
      r.modeWeight.push_back(0.0);
    }
    r.binMode[b] = found;
    r.modeWeight[static_cast<std::size_t>(found)] += g.weights[b];
  }
  return r;
}

}  // namespace lhvis::test
