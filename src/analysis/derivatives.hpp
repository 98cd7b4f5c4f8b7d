#pragma once
// First partial derivatives, gradient magnitude and second directional derivatives (thesis 4.1).
//
// Units: every derivative is per millimetre along the grid axes (a difference divided by the
// spacing), so anisotropic voxels give the true gradient direction in the grid's own orthonormal
// frame; the world gradient is direction * g.
//
// Borders: the thesis sets border derivatives to zero. lhvis instead extends the volume by point
// reflection about the border voxel, f(-k) = 2 f(0) - f(k). Every kernel is then exact on linear
// functions up to the border, and the central difference becomes the one-sided difference
// f(1) - f(0) there, so boundaries that touch the volume's edge keep their gradients.
#include <cstdint>
#include <functional>
#include <optional>
#include <string_view>
#include <vector>

#include "core/memory.hpp"
#include "core/progress.hpp"
#include "core/volume.hpp"

namespace lhvis {

enum class DerivativeKernel {
  CentralDifference,  // 1/2 [-1 0 1]             (thesis Eq. 4.1)
  Sobel,              // separable Sobel: 1/2 [-1 0 1] x 1/4 [1 2 1] x 1/4 [1 2 1]  (Eq. 4.2, 4.3)
  Gaussian,           // sampled Gaussian derivative (Eq. 4.4, 4.5), radius >= ceil(4 sigma)
};
std::string_view toString(DerivativeKernel k);
std::optional<DerivativeKernel> parseDerivativeKernel(std::string_view s);  // "central", "sobel", "gaussian"

enum class KernelUnits { Voxels, Millimetres, Auto };
std::string_view toString(KernelUnits u);                       // "voxels", "mm", "auto"
std::optional<KernelUnits> parseKernelUnits(std::string_view s);

struct DerivativeOptions {
  // Gaussian sigma 1 by default: on CT-like noise it keeps interior voxels homogeneous (central
  // differences amplify noise ~7x more; see tests/test_lh.cpp NestedSpheresPhantom...).
  DerivativeKernel kernel = DerivativeKernel::Gaussian;
  double sigma = 1.0;  // Gaussian only, in voxels
  int radius = 0;      // Gaussian only; 0 means ceil(4 sigma); smaller values are raised to it
  // Gaussian only (issue 13), what sigma is measured in on each axis:
  //   Voxels: sigma voxels on every axis (the thesis), which on thick slices blurs across them
  //           several times as far in mm as within them;
  //   Millimetres: voxels of the smallest spacing on every axis, isotropic in mm (an axis of
  //           spacing s gets sigma * smallest / s voxels, at least kMinSigma, and its own radius,
  //           never above radius);
  //   Auto: sigma * axisScale[axis] voxels, axisScale matched to the data's edges per axis
  //           (edge_width.hpp: between the two above; 1, the kernel in voxels, on equal spacing
  //           and where the data do not resolve a difference). lhOptionsFor sets axisScale from
  //           the volume; unset, Auto is Voxels.
  KernelUnits units = KernelUnits::Auto;
  Vec3d axisScale{1, 1, 1};  // Auto only; each in (0, 1]
  // This axis' kernel options for a grid of the given spacing (the options themselves for Voxels).
  DerivativeOptions forAxis(const Vec3d& spacing, int axis) const;
  int effectiveRadius() const;
};
// The kernel frames shade with where o is narrower on some axis than the kernel in voxels (the
// matched kernel across thick slices, or KernelUnits::Millimetres): o in voxels on every axis,
// whose normals are smooth across the slices; none where o already is that kernel (every axis in
// voxels, or not a Gaussian). Session::frameInputs uses it (docs/quality.md, "Other slice thicknesses").
std::optional<DerivativeOptions> shadingKernel(const DerivativeOptions& o, const Vec3d& spacing);

// The ranges: axisScale in (0, 1], sigma in [0.1, 16] voxels (below 0.1 the sampled Gaussian's moments underflow),
// radius 0 (automatic) up to 64 voxels (ceil(4 sigma) at the largest sigma). OptionError otherwise.
inline constexpr double kMinSigma = 0.1, kMaxSigma = 16;
inline constexpr int kMaxKernelRadius = 64;
void validate(const DerivativeOptions& o);

// One voxel's gradient (per mm) and its magnitude, packed for trilinear interpolation of all four.
struct alignas(16) GradientSample {
  float gx, gy, gz, magnitude;
};

struct GradientField {
  Dims dims;
  UninitVector<GradientSample> samples;  // x fastest; resize() leaves new samples uninitialized
  const GradientSample& at(int64_t i, int64_t j, int64_t k) const { return samples[static_cast<std::size_t>(dims.index(i, j, k))]; }
};

// Gradient of the volume (thesis Eq. 4.8, 4.9). Deterministic for any thread count.
GradientField computeGradient(const Volume& v, const DerivativeOptions& o, const TaskContext& ctx = {});
// The same into out, reusing its memory when it already has the size (a viewer switching kernels:
// no fresh pages to fault in).
void computeGradient(const Volume& v, const DerivativeOptions& o, GradientField& out, const TaskContext& ctx = {});

// The gradient magnitude as a float32 volume with v's geometry.
Volume gradientMagnitudeVolume(const GradientField& g, const Geometry& geometry);

enum class SecondDerivativeMethod {
  GradientOfMagnitude,  // (1/|g|) grad(|g|) . g   (thesis Eq. 4.6); grad(|g|) by central differences of |g|
  Hessian,              // g^T H g / |g|^2          (thesis Eq. 4.7, with d2f/dy2 in the middle; see notes)
};
std::string_view toString(SecondDerivativeMethod m);
std::optional<SecondDerivativeMethod> parseSecondDerivativeMethod(std::string_view s);  // "gradmag", "hessian"

// Second directional derivative along the gradient, per mm^2, one float per voxel (0 where the
// gradient vanishes). Hessian: the derivative kernel of o for every derivative involved;
// GradientOfMagnitude: central differences of the |g| that o's kernel produced.
UninitVector<float> secondDirectionalDerivative(const Volume& v, const GradientField& g, SecondDerivativeMethod m,
                                               const DerivativeOptions& o, const TaskContext& ctx = {});
// The same into result, reusing its memory when it has the size (the slabs of a streamed analysis).
void secondDirectionalDerivative(const Volume& v, const GradientField& g, SecondDerivativeMethod m, const DerivativeOptions& o,
                                 UninitVector<float>& result, const TaskContext& ctx = {});

// --- The separable filter bank underneath (exposed for tests and for other filters) ---

// A 1D kernel w[-r..r]: out(x) = sum_k w[k] f(x + k).
struct Kernel1D {
  int radius = 0;
  std::vector<float> taps;  // size 2 r + 1, taps[k + r] = w[k]
  bool operator==(const Kernel1D&) const = default;
};
Kernel1D identityKernel();
// Smoothing and derivative kernels of each type: derivative order 0, 1 or 2, per voxel (not per mm).
Kernel1D derivativeKernel(const DerivativeOptions& o, int order);

// One output of the bank: kernels along x, y, z, a scale, and where to write (out[idx * stride]);
// with out == nullptr the row is only handed to the epilogue.
struct SeparableOutput {
  Kernel1D kx, ky, kz;
  float scale = 1.0f;
  float* out = nullptr;
  int stride = 1;
};

// Called after every output of a row (voxels [base, base + n)) was computed, while it is in cache;
// rows[o] holds output o's n values (also those without an out pointer).
using RowEpilogue = std::function<void(int64_t base, int64_t n, const float* const* rows)>;

// Applies every output's separable 3D kernel to the grid (any voxel type, read as float), sharing the
// z and y passes between outputs with equal kernels; works slice by slice so temporaries stay in cache.
void applySeparable(const Volume& v, std::vector<SeparableOutput>& outputs, const TaskContext& ctx, const char* stage,
                    const RowEpilogue& epilogue = {});
void applySeparable(const float* data, const Dims& dims, std::vector<SeparableOutput>& outputs, const TaskContext& ctx,
                    const char* stage, const RowEpilogue& epilogue = {});

}  // namespace lhvis
