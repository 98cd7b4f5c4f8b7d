// The viewer's thin layers (cmd::ThinLayer, cmd::ClearThinLayers; LhOptions::thinLayers): a layer
// thinner than the blur named at a clicked boundary, and the analysis run again with it.
#include <string>

#include <fmt/format.h>

#include "app/viewer.hpp"
#include "core/error.hpp"

namespace lhvis::app {

void Viewer::setAnalysis(const AnalysisOptions& o) {
  validate(o);
  state_.analysisOptions = o;
  if (!session_) return;
  session_->setAnalysisOptions(o);  // stops an analysis of other options
  session_->startAnalysis();
  state_.analysis = JobState::Running;
  state_.labelling = false;
  state_.lhFromFile.reset();
  keepEdits_ = false;
  lhTf_.reset();
  sliceDirty_ = 7u, lhDirty_ = true;
  changed3D();
}

void Viewer::addThinLayer(const cmd::ThinLayer& t) {
  if (!session_) throw InputError("thin-layer", "no volume is open");
  ThinLayer layer;
  layer.value = t.value;
  if (t.voxel) {
    // The sides: the materials the clicked voxel's paths reached (its L and H as traced now).
    const auto [x, y, z] = *t.voxel;
    const std::string what = fmt::format("thin-layer {} {} {} {}", t.value, x, y, z);
    if (!analysisDone()) throw InputError(what, "the analysis is not done yet");
    const Dims d = session_->geometry().dims;
    if (!d.contains(x, y, z)) throw InputError(what, fmt::format("outside the volume ({}x{}x{})", d.x, d.y, d.z));
    const LhTrace tr = session_->traceVoxel(x, y, z);
    if (!(tr.low < t.value && t.value < tr.high))
      throw InputError(what, fmt::format("the voxel's paths run from {:.4g} to {:.4g}: a layer between them needs a value "
                                         "inside (click on the boundary the layer hides)",
                                         tr.low, tr.high));
    // Six digits, as the message shows them: the rule needs no more, and the session file stays legible.
    layer.low = std::stod(fmt::format("{:.6g}", tr.low));
    layer.high = std::stod(fmt::format("{:.6g}", tr.high));
  }
  AnalysisOptions x = state_.analysisOptions;
  x.lh.thinLayers.push_back(layer);
  setAnalysis(x);
  state_.message = fmt::format("thin layer {} added: analysing again", toString(layer));
}

}  // namespace lhvis::app
