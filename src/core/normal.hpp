#pragma once
// The standard normal distribution's CDF, Phi(t): the phantoms' blurred shapes and the edge
// widths' model of a blurred step (analysis/edge_width.hpp) both integrate a Gaussian point spread.
#include <cmath>
#include <numbers>

namespace lhvis {

inline double normalCdf(double t) { return 0.5 * std::erfc(-t / std::numbers::sqrt2); }

}  // namespace lhvis
