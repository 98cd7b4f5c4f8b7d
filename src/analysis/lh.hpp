#pragma once
// LH values (thesis 2.5, 4.2, figure 4.4): for every voxel, the intensities F_L and F_H of the two
// materials whose boundary it lies on, found by following the normalized gradient field backward
// (to L) and forward (to H) from the voxel.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "analysis/derivatives.hpp"
#include "core/memory.hpp"
#include "core/progress.hpp"
#include "core/volume.hpp"

namespace lhvis {

enum class Integrator {
  Euler,   // y' = y + h g(y)                                     (thesis Eq. 4.10)
  Ralston, // the thesis' "two-stage explicit Runge-Kutta": k2 at y + 2/3 h k1, weights 1/4, 3/4 (Eq. 4.11)
  Heun,    // k2 at y + h k1, weights 1/2, 1/2                    (Eq. 4.12)
};
std::string_view toString(Integrator i);
std::optional<Integrator> parseIntegrator(std::string_view s);  // "euler", "rk2"/"ralston", "heun"

// Why a path stopped (thesis 4.2.2 plus the practical limits).
enum class StopReason : uint8_t {
  Homogeneous,         // the seed's gradient magnitude is below the threshold: L = H = f
  NotMonotonic,        // density no longer strictly increasing (H) / decreasing (L), beyond the noise threshold
  GradientRises,       // gradient magnitude rises again after falling (figure 4.4's flag)
  LeftVolume,          // the step leaves the grid (less than half of it stays inside when clamped to the faces)
  MaxLength,           // the path reached the maximum length
  FaintTail,           // the path meets a |g| above the seed's / relativeGradientThreshold: the seed lies in
                       // the faint tail of a boundary's gradient profile, L = H = f (LhOptions::relativeGradientThreshold)
};
std::string_view toString(StopReason r);

// A layer thinner than the blur (issue 13: headsq's skin, the quality suite's thin layer). Where a
// layer of material is thinner than about two sigmas of the point spread and the derivative kernel
// together, its two edges blur into one: |g| has one maximum across it, and every path runs from
// the material on one side straight to the one on the other (air to bone), past the layer's value.
// No clustering of such LH values can find the layer, and its value cannot be read from the data
// (a thinner, brighter layer blurs to the same profile), so the user gives it. A voxel whose paths
// ran from nearer `low` than `value` to nearer `high` than `value` (F_L <= (low + value) / 2 and
// F_H >= (value + high) / 2) lies on one of the layer's two boundaries: on low|value where its own
// value is below `value` (F_H becomes value), else on value|high (F_L becomes value).
struct ThinLayer {
  double value = 0;  // the layer's intensity
  // The materials on either side; none: value -/+ 2 kThinLayerMargin of the histogram's value
  // range, so that the rule reads F_L <= value - margin, F_H >= value + margin (lhOptionsFor
  // resolves them; a tracer given none takes its volume's range).
  std::optional<double> low, high;
  bool operator==(const ThinLayer&) const = default;
};
// "100", "100:20:200" (value:low:high; "min" and "max" for a side not given); nullopt for
// anything else. toString writes that form (parseThinLayer(toString(l)) == l).
std::optional<ThinLayer> parseThinLayer(std::string_view s);
std::string toString(const ThinLayer& layer);

// Every parameter of the tracing. Thresholds given as fractions scale with the data: a threshold
// in intensity units is fraction * (max - min) of the volume's value range.
struct LhOptions {
  DerivativeOptions derivatives;
  Integrator integrator = Integrator::Heun;
  double step = 1.0;                  // h, in voxels (of the smallest spacing)
  double maxLength = 32.0;            // maximum path length in voxels, each direction
  double gradientThreshold = 0.02;    // |g| below this (fraction of range per voxel) is homogeneous: L = H = f
  double monotonicThreshold = 0.001;  // a step must change f by more than this (fraction of range), else stop
  bool gradientRiseCriterion = true;  // the second criterion of thesis 4.2.2 (figure 4.4's flag)
  // Noise threshold of the second criterion (fraction of range per voxel): the |g| maximum counts as
  // passed once |g| is this much below it, and |g| rises when it climbs this much above the lowest
  // |g| met since; the value returned is f at that lowest point. 0 is the thesis' literal rule
  // (any fall sets the flag, any rise stops), which noise triggers early.
  double gradientRiseThreshold = 0.005;
  SecondDerivativeMethod secondDerivative = SecondDerivativeMethod::GradientOfMagnitude;
  // The intensity width the three thresholds above are fractions of; 0: the volume's value range.
  // The analysis sets it to the robust histogram range (AnalysisOptions::histogramPercentile), so
  // that a sparse bright tail does not raise the thresholds past the boundaries' gradients.
  double thresholdRange = 0;
  // The boundary's own threshold (issue 13), in [0, 1): a voxel is homogeneous (L = H = f) also when
  // either of its paths meets a |g| larger than the voxel's own |g| divided by this: it lies in the
  // faint tail of that boundary's blurred profile. gradientThreshold, a fraction of the value range,
  // cuts every boundary's profile at one |g|, so a strong boundary's band of boundary voxels is wide
  // and a weak one's narrow; this cuts each at a fraction of its own peak, so the band's width
  // depends on the blur, not on the contrast (for a Gaussian edge of width s, 0.1 keeps the voxels
  // within 2.15 s of the edge: the PSF's 3 sigmas for a PSF and a derivative kernel of one voxel
  // each). 0: off (the thesis).
  double relativeGradientThreshold = 0;
  // The faint tails (issue 13), in [0, gradientThreshold): voxels whose |g| lies between this and
  // gradientThreshold are traced too, and their L and H label them, but the LH histograms count
  // them as homogeneous (L = H = f, lh_histogram.hpp's tail rule), so the clusters are those of
  // gradientThreshold alone. A boundary's band of labelled voxels then reaches further into its
  // blurred profile (for a contrast of a quarter of the range, a PSF and a derivative kernel of one
  // voxel each, from about 1.7 to about 2.6 PSF sigmas). 0: off (the thesis).
  double tailGradientThreshold = 0.01;
  // A tail voxel stays homogeneous when one of its paths meets a |g| larger than its own |g|
  // divided by this, in (0, 1): it lies too far out in a much stronger boundary's profile (the rule
  // of relativeGradientThreshold, for the tail voxels alone). 0: no such cut.
  double tailRelativeThreshold = 0.1;
  bool tails() const { return tailGradientThreshold > 0 && tailGradientThreshold < gradientThreshold; }
  // Thin layers the user names (ThinLayer), applied in order to every traced voxel (traceAll,
  // traceBox and the one click's trace alike); none: the LH values as traced (the thesis).
  std::vector<ThinLayer> thinLayers;
};


// Throws OptionError naming the field when an option is out of range (a step that is not positive,
// a maximum length below one step, a negative threshold).
// The ranges: step in [0.001, 64] voxels, maxLength from one step to 10000 voxels and at most
// 100000 steps per path, the thresholds in [0, 1]; derivatives as validate(DerivativeOptions).
// At most kMaxThinLayers thin layers, each with low < value < high where given, all finite.
inline constexpr double kMinLhStep = 1e-3, kMaxLhStep = 64, kMaxLhLength = 10000, kMaxLhSteps = 100000;
inline constexpr std::size_t kMaxThinLayers = 16;
void validate(const LhOptions& o);

struct LhSample {
  float low, high;  // F_L <= F_H, in the input's intensity units
};

// A thin layer's sides where not given (ThinLayer::low, high): a path must run past its value by
// this fraction of the value range on both sides. The range's ends would ask too much where it
// reaches far beyond the materials (headsq: 0 to 3926, bone at 2100).
inline constexpr double kThinLayerMargin = 0.1;
// The thin layers with their missing sides set for a value range of this width (ThinLayer::low).
std::vector<ThinLayer> resolveThinLayers(std::vector<ThinLayer> layers, double rangeWidth);
// One voxel's LH value (F_L < F_H) through the resolved layers, f its own value (ThinLayer's rule).
LhSample applyThinLayers(LhSample s, float f, const std::vector<ThinLayer>& resolved);

// Per-voxel arrays: resize() leaves them uninitialized, and large ones are page blocks that the
// cache can map its entries into (core/memory.hpp).
using LhValues = UninitVector<LhSample>;
using FloatField = UninitVector<float>;

// LH values of every voxel plus what the mirrored histogram needs.
struct LhField {
  Dims dims;
  LhValues values;              // x fastest
  FloatField secondDerivative;  // f'' along the gradient per voxel (empty if not computed)
  // Mirrored LH (thesis 2.5, 4.4.2): L and H swapped where f'' > 0.
  LhSample mirrored(int64_t index) const;
};

}  // namespace lhvis

namespace lhvis {

// Thresholds of LhOptions turned into the data's units, and the step in grid coordinates.
struct LhThresholds {
  float gradient = 0;   // per mm
  float tail = 0;       // per mm (LhOptions::tailGradientThreshold; 0: no tails)
  float monotonic = 0;  // intensity units
  float rise = 0;       // per mm
  double stepMm = 1;    // physical step length
  int maxSteps = 32;
};
LhThresholds lhThresholds(const LhOptions& o, const Volume& v);
// The same for the width the thresholds are fractions of and the grid's spacing.
LhThresholds lhThresholds(const LhOptions& o, double rangeWidth, const Vec3d& spacing);

// One traced path, for the viewer's click and `lhvis trace`.
struct LhPathPoint {
  Vec3d position;  // voxel coordinates
  float density = 0;
  float gradientMagnitude = 0;
};
struct LhTrace {
  float low = 0, high = 0, value = 0;
  float secondDerivative = 0;  // f'' at the seed (0 if not available)
  StopReason lowReason = StopReason::Homogeneous, highReason = StopReason::Homogeneous;
  std::vector<LhPathPoint> lowPath, highPath;  // seed first; filled when paths are requested
};

// Where a tracer's arrays lie in a larger grid (a slab with its halo, issue 15): the volume and the
// gradient it is given hold the voxels [0, whole.x) x [y0, y0 + ny) x [z0, z0 + nz) of a grid of
// dims whole (x is never cut). Positions, the faces a path may leave by and every value are those
// of the whole grid, so a voxel's LH value is bit for bit the whole volume's as long as its paths
// stay inside the arrays (the caller's halo: streamingHalo in session/streamed_analysis.hpp).
struct LhWindow {
  Dims whole;
  int64_t y0 = 0, z0 = 0;
};

// The halo a window needs along axis (0 x, 1 y, 2 z), in voxels of that axis, so that its core
// voxels get the whole grid's LH values, gradients and f'': the longest path (maxLength in the
// smallest spacing's voxels, converted to this axis' spacing), one cell for the interpolation and
// one for rounding, the derivative kernel's radius, and one for f'' (central differences of |g|).
int64_t streamingHalo(const LhOptions& o, const Vec3d& spacing, int axis);

// The tracer: prepared once per volume, then callable for one voxel (the viewer's click, well under
// a millisecond) or for all voxels. Both use the same code, so a click gives exactly the value the
// whole-volume run gives. It keeps references to the volume and the gradient field, which must
// outlive it. Along a path the gradient magnitude is that of the interpolated gradient.
class LhTracer {
 public:
  // Expects g computed from v. Throws InputError for invalid options.
  LhTracer(const Volume& v, const GradientField& g, const LhOptions& o, const TaskContext& ctx = {});
  // The same over a window of a larger grid; v's own range is not used (o.thresholdRange must be
  // set: the whole volume's). Only traceBox may be called.
  LhTracer(const Volume& v, const GradientField& g, const LhOptions& o, const LhWindow& window, const TaskContext& ctx = {});
  ~LhTracer();
  LhTracer(LhTracer&&) noexcept;
  LhTracer& operator=(LhTracer&&) noexcept;

  // One voxel, with both paths when recordPaths. Expects (i, j, k) inside the grid.
  LhTrace trace(int64_t i, int64_t j, int64_t k, bool recordPaths = false) const;
  // LH values of every voxel (thesis 4.2.2), in parallel; bit-identical for any thread count.
  // secondDerivative (f'' per voxel, may be empty) is moved into the field for the mirrored histogram.
  LhField traceAll(FloatField secondDerivative = {}, const TaskContext& ctx = {}) const;
  // LH values of the voxels [0, whole.x) x [y0, y1) x [z0, z1) (whole-grid coordinates) into out,
  // packed (x fastest), in parallel: the values traceAll gives them. Expects the box inside the
  // arrays (for a tracer without a window: inside the grid).
  void traceBox(int64_t y0, int64_t y1, int64_t z0, int64_t z1, LhSample* out, const TaskContext& ctx = {}) const;
  const LhThresholds& thresholds() const;
  const Dims& dims() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Convenience: builds a tracer and traces one voxel (for repeated clicks keep an LhTracer).
LhTrace traceVoxel(const Volume& v, const GradientField& g, const LhOptions& o, int64_t i, int64_t j, int64_t k,
                   bool recordPaths = false);

// Convenience: builds a tracer and traces every voxel.
// How many paths traceAll runs in the lanes of one vector register: 16 (AVX-512), 8 (AVX2) or 0
// (eight interleaved scalar paths, the portable code); the default is the widest the build and
// the CPU have. Every choice gives the same bits; the switch is for benchmarks and tests, and is
// process-wide. setLhVectorLanes returns the width it set (lanes rounded down to 16, 8 or 0, and
// capped at lhMaxVectorLanes()).
int setLhVectorLanes(int lanes);
int lhVectorLanes();
int lhMaxVectorLanes();

LhField computeLh(const Volume& v, const GradientField& g, const LhOptions& o, FloatField secondDerivative = {},
                  const TaskContext& ctx = {});

}  // namespace lhvis
