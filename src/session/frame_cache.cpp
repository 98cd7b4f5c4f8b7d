#include "session/frame_cache.hpp"

#include <span>

#include "core/error.hpp"

namespace lhvis {

void FrameCache::prepare(const FrameInputs& in, const RenderOptions& options) {
  LHVIS_ASSERT(in.volume && in.tf, "frame inputs without {}", in.volume ? "a transfer function" : "a volume");
  const bool sameScene = scene_ && sceneInputs_.volume == in.volume && sceneInputs_.gradient == in.gradient &&
                         sceneInputs_.lh == in.lh && sceneInputs_.lhKind == in.lhKind;
  if (!sameScene) {
    clear();
    SceneOptions so;
    so.lhHistogram = in.lhKind;
    scene_ = std::make_unique<RenderScene>(*in.volume, in.gradient.get(), in.lh.get(), so);
    if (in.gradient && in.gradientStatistics) scene_->adoptGradientStatistics(in.gradientStatistics);
    sceneInputs_ = in;
    sceneInputs_.tf.reset();
  }
  if (labels_ != in.labels) {
    const Volume& v = *in.volume;
    if (in.labels) scene_->setLabels(v.dims(), std::span<const uint16_t>(in.labels->data(), in.labels->size()));
    else scene_->setLabels(v.dims(), {});
    labels_ = in.labels;
  }
  bool restyle = styles_ != in.labelStyles;
  if (!prepared_ || preparedTf_ != in.tf || preparedOnTheFly_ != options.onTheFlyGradient ||
      preparedLut1D_ != options.lutSize1D || preparedLut2D_ != options.lutSize2D) {
    // The previous tables of this scene and options let a change of colours or of opacities that
    // stay above zero reuse the empty-space maps.
    const bool sameOptions = prepared_ && preparedOnTheFly_ == options.onTheFlyGradient && preparedLut1D_ == options.lutSize1D &&
                             preparedLut2D_ == options.lutSize2D;
    auto next = std::make_unique<PreparedTf>(prepareTransferFunction(*scene_, *in.tf, options, sameOptions ? prepared_.get() : nullptr));
    prepared_ = std::move(next);
    preparedTf_ = in.tf;
    preparedOnTheFly_ = options.onTheFlyGradient;
    preparedLut1D_ = options.lutSize1D;
    preparedLut2D_ = options.lutSize2D;
    restyle = true;  // a new table starts without styles
  }
  if (restyle) {
    setLabelStyles(*prepared_, in.labelStyles ? *in.labelStyles : LabelStyleTable{});
    styles_ = in.labelStyles;
  }
}

RenderResult FrameCache::render(const FrameInputs& in, const OrbitCamera& camera, const RenderOptions& options) {
  prepare(in, options);
  return lhvis::render(*scene_, camera, *prepared_, options);
}

void FrameCache::clear() {
  prepared_.reset();
  styles_.reset();
  labels_.reset();
  preparedTf_.reset();
  scene_.reset();
  sceneInputs_ = {};
}

}  // namespace lhvis
