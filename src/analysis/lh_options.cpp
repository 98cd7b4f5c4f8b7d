// The LH tracing's options and what is derived from them (analysis/lh.hpp): the names of the
// integrators and stop reasons, the thresholds in the data's units, the halo a slab needs, the
// validation; the tracer itself is analysis/lh.cpp.
#include <algorithm>
#include <charconv>
#include <cmath>

#include <fmt/format.h>

#include "analysis/lh.hpp"
#include "core/error.hpp"
#include "core/option_check.hpp"

namespace lhvis {

std::string_view toString(Integrator i) {
  switch (i) {
    case Integrator::Euler: return "euler";
    case Integrator::Ralston: return "rk2";
    case Integrator::Heun: return "heun";
  }
  return "heun";
}

namespace {
std::optional<double> parseNumber(std::string_view s) {
  double v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size() || s.empty() || !std::isfinite(v)) return std::nullopt;
  return v;
}
}  // namespace

std::optional<ThinLayer> parseThinLayer(std::string_view s) {
  ThinLayer layer;
  const std::size_t a = s.find(':');
  if (a == std::string_view::npos) {
    const std::optional<double> v = parseNumber(s);
    if (!v) return std::nullopt;
    layer.value = *v;
    return layer;
  }
  const std::size_t b = s.find(':', a + 1);
  if (b == std::string_view::npos || s.find(':', b + 1) != std::string_view::npos) return std::nullopt;
  const std::string_view lowText = s.substr(a + 1, b - a - 1), highText = s.substr(b + 1);
  const std::optional<double> v = parseNumber(s.substr(0, a));
  const std::optional<double> l = lowText == "min" ? std::optional<double>(0.0) : parseNumber(lowText);
  const std::optional<double> h = highText == "max" ? std::optional<double>(0.0) : parseNumber(highText);
  if (!v || !l || !h) return std::nullopt;
  layer.value = *v;
  if (lowText != "min") layer.low = *l;
  if (highText != "max") layer.high = *h;
  return layer;
}

std::string toString(const ThinLayer& layer) {
  if (!layer.low && !layer.high) return fmt::format("{}", layer.value);
  return fmt::format("{}:{}:{}", layer.value, layer.low ? fmt::format("{}", *layer.low) : std::string("min"),
                     layer.high ? fmt::format("{}", *layer.high) : std::string("max"));
}

std::vector<ThinLayer> resolveThinLayers(std::vector<ThinLayer> layers, double rangeWidth) {
  for (ThinLayer& l : layers) {
    if (!l.low) l.low = l.value - 2 * kThinLayerMargin * rangeWidth;
    if (!l.high) l.high = l.value + 2 * kThinLayerMargin * rangeWidth;
  }
  return layers;
}

LhSample applyThinLayers(LhSample s, float f, const std::vector<ThinLayer>& resolved) {
  for (const ThinLayer& l : resolved) {
    // ThinLayer's rule; the sides in double, as given, so that every caller decides alike.
    const double v = l.value, lowSide = 0.5 * (*l.low + v), highSide = 0.5 * (v + *l.high);
    if (!(s.low < s.high) || !(s.low <= lowSide) || !(s.high >= highSide)) continue;
    if (f < v)
      s.high = static_cast<float>(v);
    else
      s.low = static_cast<float>(v);
  }
  return s;
}

std::optional<Integrator> parseIntegrator(std::string_view s) {
  if (s == "euler") return Integrator::Euler;
  if (s == "rk2" || s == "ralston" || s == "runge-kutta") return Integrator::Ralston;
  if (s == "heun") return Integrator::Heun;
  return std::nullopt;
}

std::string_view toString(StopReason r) {
  switch (r) {
    case StopReason::Homogeneous: return "homogeneous";
    case StopReason::NotMonotonic: return "not-monotonic";
    case StopReason::GradientRises: return "gradient-rises";
    case StopReason::LeftVolume: return "left-volume";
    case StopReason::MaxLength: return "max-length";
    case StopReason::FaintTail: return "faint-tail";
  }
  return "homogeneous";
}

LhSample LhField::mirrored(int64_t index) const {
  const LhSample s = values[static_cast<std::size_t>(index)];
  if (!secondDerivative.empty() && secondDerivative[static_cast<std::size_t>(index)] > 0.0f) return {s.high, s.low};
  return s;
}

int64_t streamingHalo(const LhOptions& o, const Vec3d& spacing, int axis) {
  const double voxelMm = std::min({spacing.x, spacing.y, spacing.z});
  const double stepMm = o.step * voxelMm;
  const int maxSteps = std::max(1, static_cast<int>(std::floor(o.maxLength / o.step + 1e-9)));
  const double axisMm = axis == 0 ? spacing.x : axis == 1 ? spacing.y : spacing.z;
  // A path moves at most one step per step (its direction is normalised), its Runge-Kutta stage
  // point no further than the step's end.
  const auto reach = static_cast<int64_t>(std::ceil(maxSteps * stepMm / axisMm)) + 2;
  const int64_t radius = o.derivatives.kernel == DerivativeKernel::Gaussian ? o.derivatives.effectiveRadius() : 1;
  return reach + radius + 1;
}

LhThresholds lhThresholds(const LhOptions& o, const Volume& v) {
  return lhThresholds(o, o.thresholdRange > 0 ? o.thresholdRange : v.range().width(), v.geometry().spacing);
}

LhThresholds lhThresholds(const LhOptions& o, double width, const Vec3d& sp) {
  const double voxelMm = std::min({sp.x, sp.y, sp.z});
  LhThresholds t;
  t.gradient = static_cast<float>(o.gradientThreshold * width / voxelMm);
  t.tail = o.tails() ? static_cast<float>(o.tailGradientThreshold * width / voxelMm) : 0.0f;
  t.monotonic = static_cast<float>(o.monotonicThreshold * width);
  t.rise = static_cast<float>(o.gradientRiseThreshold * width / voxelMm);
  t.stepMm = o.step * voxelMm;
  t.maxSteps = std::max(1, static_cast<int>(std::floor(o.maxLength / o.step + 1e-9)));
  return t;
}

void validate(const LhOptions& o) {
  validate(o.derivatives);
  optcheck::real("LhOptions.step", o.step, kMinLhStep, kMaxLhStep, "voxels");
  optcheck::real("LhOptions.maxLength", o.maxLength, o.step, kMaxLhLength, "voxels (at least one step)");
  // The work per path is bounded by what was asked for: at most kMaxLhSteps steps each way.
  if (o.maxLength / o.step > kMaxLhSteps)
    throw OptionError("LhOptions.maxLength", fmt::format("{} voxels in steps of {} are {:.0f} steps per path; at most {} "
                                                         "(take a larger step or a shorter length)",
                                                         o.maxLength, o.step, std::ceil(o.maxLength / o.step), kMaxLhSteps));
  optcheck::real("LhOptions.gradientThreshold", o.gradientThreshold, 0, 1, "(fraction of the value range per voxel)");
  optcheck::real("LhOptions.monotonicThreshold", o.monotonicThreshold, 0, 1, "(fraction of the value range)");
  optcheck::real("LhOptions.gradientRiseThreshold", o.gradientRiseThreshold, 0, 1, "(fraction of the value range per voxel)");
  optcheck::real("LhOptions.thresholdRange", o.thresholdRange, 0, 1e300, "(intensity units; 0: the value range)");
  optcheck::real("LhOptions.relativeGradientThreshold", o.relativeGradientThreshold, 0, 0.999,
                 "(fraction of the largest |g| on the voxel's paths; 0: off)");
  optcheck::real("LhOptions.tailGradientThreshold", o.tailGradientThreshold, 0, 1,
                 "(fraction of the value range per voxel; 0: off, and off where not below the gradient threshold)");
  optcheck::real("LhOptions.tailRelativeThreshold", o.tailRelativeThreshold, 0, 0.999,
                 "(fraction of the largest |g| on a tail voxel's paths; 0: no cut)");
  if (o.thinLayers.size() > kMaxThinLayers)
    throw OptionError("LhOptions.thinLayers", fmt::format("{} thin layers; at most {}", o.thinLayers.size(), kMaxThinLayers));
  for (const ThinLayer& l : o.thinLayers) {
    if (!std::isfinite(l.value) || (l.low && !std::isfinite(*l.low)) || (l.high && !std::isfinite(*l.high)))
      throw OptionError("LhOptions.thinLayers", fmt::format("{}: every value must be a finite number", toString(l)));
    if ((l.low && !(*l.low < l.value)) || (l.high && !(l.value < *l.high)))
      throw OptionError("LhOptions.thinLayers",
                        fmt::format("{}: the layer's value must lie between its sides (value:low:high, low < value < high)",
                                    toString(l)));
  }
}

}  // namespace lhvis
