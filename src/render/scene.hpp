#pragma once
// What the ray casters render: the volume plus its optional precomputed fields and label volume,
// and what is worth computing once per volume rather than per frame (the min-max brick grid,
// gradient statistics, the mirrored LH copy). The transfer-function-dependent parts live in
// PreparedTf (renderer.hpp), the label styles among them.
#include <cstdint>
#include <memory>
#include <mutex>
#include <span>
#include <vector>

#include "analysis/derivatives.hpp"
#include "analysis/gradient_stats.hpp"
#include "analysis/lh.hpp"
#include "core/volume.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis {

struct SceneOptions {
  int brickSize = 4;  // cells per brick side: a power of two in [2, 64] (4 was fastest on engine and bonsai)
  LhHistogramKind lhHistogram = LhHistogramKind::Standard;  // which LH values the LH TF reads
};

// Per-brick ranges of everything a transfer function can be indexed by. Brick (bx, by, bz) covers
// the cells with lower corner in [b B, (b + 1) B - 1] per axis, hence the voxels [b B, b B + B]:
// every trilinear sample inside it lies within these voxels' [min, max].
struct BrickGrid {
  int nx = 0, ny = 0, nz = 0;
  int size = 8, shift = 3;
  std::vector<float> valueMin, valueMax;
  std::vector<float> gradientMin, gradientMax;  // |g| of the precomputed field (empty without one)
  std::vector<float> lowMin, lowMax, highMin, highMax;  // F_L, F_H (empty without an LH field)
  int64_t count() const { return int64_t{nx} * ny * nz; }
};

class RenderScene {
 public:
  // Borrows the volume and the optional fields: they must outlive the scene and stay unchanged.
  // gradient: a GradientField of the volume (per mm, e.g. computeGradient), used for shading and
  // the 2D TF instead of on-the-fly differences. lh: the LH values, needed by the LH TF.
  // Throws InputError("volume", ...) for a volume with a side shorter than 2 voxels or an empty one,
  // InputError("gradient", ...) / InputError("LH values", ...) for fields of other dimensions, and
  // for mirrored LH without the field's second derivative; InputError("brick size", ...) for a bad
  // brick size.
  explicit RenderScene(const Volume& volume, const GradientField* gradient = nullptr, const LhField* lh = nullptr,
                       const SceneOptions& options = {});
  RenderScene(const RenderScene&) = delete;
  RenderScene& operator=(const RenderScene&) = delete;

  const Volume& volume() const { return *volume_; }
  const Geometry& geometry() const { return volume_->geometry(); }
  ValueRange range() const { return range_; }
  const GradientField* gradient() const { return gradient_; }
  const LhField* lh() const { return lh_; }
  LhHistogramKind lhHistogram() const { return options_.lhHistogram; }
  const SceneOptions& options() const { return options_; }
  const BrickGrid& bricks() const { return bricks_; }
  // The same with gradientMin/gradientMax filled (of the precomputed field; empty without one):
  // computed on first use (thread-safe), since only the 2D function's empty-space test needs them.
  const BrickGrid& gradientRanges() const;

  // Borrows a label volume for the label styles (setLabelStyles, renderer.hpp): one uint16 label
  // per voxel, x fastest, on the volume's grid; the classification's labels (0: no cluster; with
  // the 26-connected split one label per object). An empty span removes it. The labels must stay
  // unchanged and alive while frames render from them; not to be called during a frame. Setting
  // them rebuilds nothing: no brick map depends on labels (a style only removes opacity), so a
  // re-clustering that relabels the voxels costs no scene. Throws InputError("labels", ...) when
  // dims is not the volume's or labels.size() != dims.count(); the scene is unchanged then.
  void setLabels(const Dims& dims, std::span<const uint16_t> labels);
  // The label volume, or null without one.
  const uint16_t* labels() const { return labels_; }

  // The LH values as 2 floats per voxel (F_L, F_H; mirrored ones swapped where f'' > 0), or null.
  const float* lhTexels() const;
  // The gradient as 4 floats per voxel (gx, gy, gz, |g|), or null without a precomputed field.
  const float* gradientTexels() const;

  // Gradient magnitude statistics over all voxels, per mm: of the precomputed field, else of
  // central differences. Computed on first use (thread-safe), deterministic for any thread count,
  // unless adopted.
  const GradientStatistics& gradientStatistics() const;
  // Takes statistics computed before (gradientStatistics(field), e.g. from the analysis' cache)
  // instead of computing them: they must be those of this scene's gradient field. No effect once
  // the statistics were used or adopted; not to be called during a frame.
  void adoptGradientStatistics(std::shared_ptr<const GradientStatistics> stats);
  double gradientMagnitudeMax() const;
  // The p-th percentile (p in (0, 100]) of |g|, to 1/4096 of the maximum (a histogram's bin edge).
  double gradientMagnitudePercentile(double p) const;

 private:

  const Volume* volume_;
  const GradientField* gradient_;
  const LhField* lh_;
  const uint16_t* labels_ = nullptr;
  SceneOptions options_;
  ValueRange range_;
  mutable BrickGrid bricks_;  // mutable: the gradient ranges come on demand
  mutable std::once_flag gradientRangesOnce_;
  LhValues mirroredLh_;

  mutable std::once_flag statsOnce_;
  mutable std::shared_ptr<const GradientStatistics> stats_;
};

}  // namespace lhvis
