#pragma once
// The data's resolution along each grid axis, measured from its edges (issue 13), and the kernel
// that follows it (KernelUnits::Auto of derivatives.hpp).
//
// A boundary seen through a Gaussian point spread of sigma s (in voxels along an axis) is a blurred
// step: across it the forward differences rise to a peak and fall again. For a step of height D
// centred between two samples the peak difference is D (2 Phi(1 / (2 s)) - 1), so the ratio
//   w = D / (peak sqrt(2 pi))
// is a function of s alone (w -> s for wide edges, w -> 1 / sqrt(2 pi) = 0.40 for a sharp step);
// edgeWidthSigma inverts it. Each axis' s is the median over the volume's strongest edges across
// that axis (edges whose difference along it is a local maximum, among the top kEdgeQuantile of
// differences, with the gradient's other components (per mm) below kEdgeDominance of it, D the
// rise of the monotone run around the peak down to a tenth of it on each side, at most
// kEdgeRunSteps). The strongest differences are those of steps centred between two samples,
// whence the model.
//
// The kernel in voxels (the thesis') blurs an axis of thick slices as far in voxels as the others,
// several times as far in mm; the kernel in mm assumes the point spread is isotropic in mm, which
// scanners seldom give (a slice profile usually matches its thickness). The matched kernel takes
// the measurement instead: an axis whose edges are sharper in voxels than the widest axis' gets
// a kernel that much narrower, down to the kernel in mm and never wider than in voxels; an axis
// sharp to a sample beside a resolved one gets the kernel in mm. Where the data do not resolve it
// (every axis' edges sharp to a sample, or too few edges) it is the kernel in voxels, bit for bit.
#include <array>
#include <string>
#include <cstdint>
#include <utility>

#include "analysis/derivatives.hpp"
#include "core/vec.hpp"
#include "core/volume.hpp"

namespace lhvis {

struct LhOptions;

inline constexpr double kEdgeQuantile = 0.002;    // the strongest 0.2% of an axis' differences
inline constexpr double kEdgeDominance = 0.3;     // the gradient's other components (per mm) below 0.3 of it
inline constexpr int kEdgeRunSteps = 8;           // a run longer than this is no edge of the block
inline constexpr int64_t kMinEdgeSamples = 20;    // fewer: the axis is not measured
// An axis' sigma below this is not measured: w is within 10% of a sharp step's 0.40.
inline constexpr double kMeasurableSigma = 0.3;
// The widest axis' sigma below this: the data are sharp to a sample on every axis (no ratio of
// widths to follow) and the kernel stays in voxels.
inline constexpr double kResolvedSigma = 0.7;
// Scales above this are 1 (the kernel in voxels): a difference the measurement cannot tell.
inline constexpr double kScaleTolerance = 0.9;

struct EdgeWidths {
  std::array<double, 3> sigma{0, 0, 0};     // point spread sigma per axis, voxels; 0: not measured
  std::array<int64_t, 3> edges{0, 0, 0};    // edge samples the median was taken over
};

// The sigma of a Gaussian step whose w (above) is this; 0 at or below a sharp step's.
double edgeWidthSigma(double w);

// The slices both the in-core and the streamed analysis measure: the central block of at most 64
// slices (fewer for large slices, at least 24, all of them for thinner volumes).
std::pair<int64_t, int64_t> edgeWidthBlock(const Dims& d);
// Of those slices, the central kEdgeBlockSide x kEdgeBlockSide columns are measured: x in
// [x0, x0 + nx), y in [y0, y0 + ny) (a volume of at most that size: all of it).
inline constexpr int64_t kEdgeBlockSide = 256;
struct EdgeColumns {
  int64_t x0 = 0, nx = 0, y0 = 0, ny = 0;
};
EdgeColumns edgeWidthColumns(const Dims& d);

// The widths of the edges in slices [z0, z1) of a volume (the block above; its central columns).
// Deterministic.
EdgeWidths measureEdgeWidths(const Volume& v, int64_t z0, int64_t z1);

// The factor on the kernel's sigma per axis (DerivativeOptions::axisScale) for these widths on
// this spacing: in [smallest spacing / the axis' spacing, 1], all 1 where the data do not resolve
// a difference.
Vec3d matchedAxisScale(const EdgeWidths& w, const Vec3d& spacing);

// Whether these options on a grid of this spacing need the measurement: a Gaussian kernel in
// KernelUnits::Auto on spacing that differs between axes (on equal spacing the matched kernel is
// the kernel in voxels, whatever the widths).
bool needsEdgeWidths(const DerivativeOptions& o, const Vec3d& spacing);

// The options with axisScale matched to the volume (lhOptionsFor's kernel): o itself unless
// needsEdgeWidths. The second form takes widths already measured on edgeWidthBlock's slices.
DerivativeOptions matchedKernel(const Volume& v, const DerivativeOptions& o);
DerivativeOptions matchedKernel(const DerivativeOptions& o, const Vec3d& spacing, const EdgeWidths& w);

// The faint tails' cut where the matched kernel narrowed an axis (thick slices resolved): across
// the slices the kernel is nearly a central difference, which reaches a whole slice past an edge,
// so the cut follows the narrowed axes' sharpest width in voxels by spreadTailCut's rule (a
// width of 0.43 voxels across 2.5 mm slices: 0.2). requested elsewhere.
double matchedTailCut(const EdgeWidths& w, const DerivativeOptions& matched, double requested);
// The user's note on it (empty where the cut is the requested one, or there are no tails).
std::string matchedTailNote(const LhOptions& applied, double requested);

// Whether axis a's width was measured: at least kMinEdgeSamples edges, sigma at least
// kMeasurableSigma (matchedAxisScale leaves the kernel in voxels otherwise).
bool axisMeasured(const EdgeWidths& w, int axis);
// Whether axis a's edges are sharp to a sample: at least kMinEdgeSamples edges, sigma below
// kMeasurableSigma. Beside a resolved axis (the widest at least kResolvedSigma) such an axis counts
// as width 0 in matchedAxisScale and matchedTailCut: thick slices whose profile is narrower than
// one slice (the suite's spheres from 3.5 mm on, the MRI series' 1.5 mm slices under 0.41 mm
// pixels) get the kernel in mm across them, not the kernel in voxels.
bool axisSharp(const EdgeWidths& w, int axis);

// One line for the user where the matched kernel narrowed an axis ("the derivative kernel's sigma
// per axis: 1, 1, 0.44 voxels, matched to the edges' widths (--kernel-units voxels: 1 on every
// axis)"); empty where the kernel is the options' own on every axis.
std::string matchedKernelNote(const DerivativeOptions& applied, const Vec3d& spacing);

// --- The point spread through the analysis' Gaussian (issue 13, docs/quality.md "How sharp the
// real scans are") ---
//
// measureEdgeWidths' raw forward differences let the noise end a run before it falls to a tenth
// of its peak, so noisy or wide edges read narrow (0.34 for a spread of 1 at a noise of 0.03 of
// the contrast). measurePointSpread takes the same rule through a Gaussian of sigma
// kSpreadKernelSigma voxels: along each axis, the strongest kEdgeQuantile of the smoothed
// derivative's magnitudes |d| (at least kSpreadMinCandidates of them) that are local maxima along
// it, with the other components below kEdgeDominance of it; around each, the run down to a tenth
// of its peak on each side (at most kSpreadRunSteps voxels; a run that meets the opposite slope
// within 3 voxels past its end, a thin wall's other side, is left out, and so is one that rises
// again by more than a tenth of the peak, a second edge of the same sign: a layer 4 to 6 voxels
// thick, whose two edges one run would read as one edge 3 voxels wide); the rise D over it, the
// trapezoids of d (the smoothed values' difference); the peak from a parabola through the
// logarithms of |d| at the three samples around it (exact for a Gaussian, wherever the edge lies
// between samples). A blurred step of sigma s seen through the kernel of sigma k has
// D / (sqrt(2 pi) peak) = sqrt(s^2 + k^2) (the run's ends, the first samples below a tenth, hold
// nearly all of the step), so s = sqrt(sigma_e^2 - k^2), sigma_e the lower median over every
// axis' edges. On the phantoms (tests/test_edge_width.cpp; docs/quality.md) it is right to 0.05
// at low noise from 0.5 to 2 voxels; it reads 0 where the strongest edges are thin walls (the
// container's holder, 2.6 voxels thick; aneurism's vessels), which is why a 0 is "not measured",
// not "sharp".
inline constexpr double kSpreadKernelSigma = 1.0;
inline constexpr int kSpreadRunSteps = 12;
// At least this many of the strongest |d| per axis are candidates (a small block's top 0.2% holds
// too few edges once the local maxima are taken).
inline constexpr int64_t kSpreadMinCandidates = 2048;
// Below this the spread is not measured (the kernel dominates sigma_e: a few per cent of it).
inline constexpr double kMeasurableSpread = 0.3;

struct PointSpread {
  double sigma = 0;                       // voxels, the median of the measured axes; 0: not measured
  std::array<double, 3> axis{0, 0, 0};    // per axis; 0: not measured (fewer than kMinEdgeSamples edges)
  std::array<int64_t, 3> edges{0, 0, 0};  // edges per axis
  bool measured() const { return sigma >= kMeasurableSpread; }
};

// The spread of the edges in slices [z0, z1) of a volume (edgeWidthBlock's slices, edgeWidthColumns'
// columns). Deterministic for any thread count.
PointSpread measurePointSpread(const Volume& v, int64_t z0, int64_t z1);
// Slices [z0, z1) of v, their edgeWidthColumns, as a volume of their own (v's type and geometry but
// the dims; a side that would be empty is 1 voxel, zero-filled).
Volume edgeBlockVolume(const Volume& v, int64_t z0, int64_t z1);

// AnalysisOptions::kernelFromSpread, for a measured spread s (voxels) and the requested kernel's
// sigma and tails' relative cut (LhOptions::tailRelativeThreshold); the quality suite's best
// cells (docs/quality.md "Other point spreads"):
//  - blurrier than the kernel by more than a tenth (s > kSpreadTolerance * sigma): the kernel's
//    sigma s, at most kSpreadLargestSigma; never narrower than requested, since a narrower kernel
//    is noisier and its histogram merges boundaries the requested one keeps apart (bonsai's
//    124|152 and 101|178 at 0.64);
//  - sharper than kSpreadSharp: the cut raised linearly from the requested one at kSpreadSharp to
//    kSpreadSharpestCut at kSpreadSharpest and below, so that a boundary's band ends nearer its
//    edge (the cut counts the tails' voxels as homogeneous in the histograms either way, so the
//    clusters stay those of the requested cut); never lowered.
inline constexpr double kSpreadTolerance = 1.1;
inline constexpr double kSpreadLargestSigma = 1.5;
inline constexpr double kSpreadSharp = 0.9, kSpreadSharpest = 0.75, kSpreadSharpestCut = 0.2;
double spreadKernelSigma(double s, double requested);
double spreadTailCut(double s, double requested);

}  // namespace lhvis
