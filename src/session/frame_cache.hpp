#pragma once
// What a frame is made of, and the cache that turns it into pictures. The session hands out
// FrameInputs (immutable parts owned jointly), so that a render thread can keep rendering them
// while the session goes on (a new bandwidth, a new analysis); a FrameCache on that thread builds
// the scene (brick ranges, the mirrored LH copy) once per set of fields and the prepared tables
// (rasterized transfer function, empty-space maps) once per transfer function, and renders.
#include <cstdint>
#include <memory>

#include "analysis/derivatives.hpp"
#include "analysis/lh.hpp"
#include "core/volume.hpp"
#include "render/renderer.hpp"
#include "tf/label_style.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis {

struct FrameInputs {
  std::shared_ptr<const Volume> volume;
  std::shared_ptr<const GradientField> gradient;  // null: shading and 2D functions differentiate on the fly
  // gradient's statistics when known (the analysis caches them); null: the scene computes them.
  std::shared_ptr<const GradientStatistics> gradientStatistics;
  std::shared_ptr<const LhField> lh;              // the LH values an LH function reads (null otherwise)
  std::shared_ptr<const TransferFunction> tf;
  // The scene's LH values: standard or mirrored (the LH function's histogram kind).
  LhHistogramKind lhKind = LhHistogramKind::Standard;
  // Per-voxel labels (the classification's, on the volume's grid) and their styles (hidden,
  // faded, recoloured objects: the viewer's one click with the connected split); both or neither.
  std::shared_ptr<const std::vector<uint16_t>> labels;
  std::shared_ptr<const LabelStyleTable> labelStyles;
};

// One thread at a time. Keeps the parts of the latest inputs alive while their scene is cached.
class FrameCache {
 public:
  // Builds the scene when the inputs' fields differ from the cached ones (by identity), and the
  // prepared tables when the function or the options that shape them (on-the-fly gradient, table
  // sizes) differ; new labels or label styles only swap the labels and restyle (microseconds).
  // Throws what RenderScene, prepareTransferFunction, setLabels and setLabelStyles throw.
  void prepare(const FrameInputs& in, const RenderOptions& options);
  // prepare, then one frame (render()).
  RenderResult render(const FrameInputs& in, const OrbitCamera& camera, const RenderOptions& options);
  // The cached scene, or null before the first prepare.
  const RenderScene* scene() const { return scene_.get(); }
  // The cached prepared tables (styled), or null before the first prepare (the GL ray caster
  // renders them).
  const PreparedTf* prepared() const { return prepared_.get(); }
  // Drops the scene and tables (and the parts they keep alive).
  void clear();

 private:
  FrameInputs sceneInputs_;  // what scene_ was built from
  std::unique_ptr<RenderScene> scene_;
  std::shared_ptr<const TransferFunction> preparedTf_;
  bool preparedOnTheFly_ = false;
  int preparedLut1D_ = 0, preparedLut2D_ = 0;
  std::unique_ptr<PreparedTf> prepared_;
  std::shared_ptr<const std::vector<uint16_t>> labels_;  // what the scene borrows
  std::shared_ptr<const LabelStyleTable> styles_;        // what prepared_ is styled with
};

}  // namespace lhvis
