// The viewer's thin layers (cmd::ThinLayer, cmd::ClearThinLayers; LhOptions::thinLayers): a layer
// thinner than the blur named at a clicked boundary, and the analysis run again with it; the
// hints' width test for a click's suggestion.
#include <algorithm>
#include <string>

#include <fmt/format.h>

#include "analysis/thin_layer_hints.hpp"
#include "app/viewer.hpp"
#include "core/error.hpp"

namespace lhvis::app {

std::optional<ThinLayerHint> Viewer::measuredCandidate(int cluster) {
  const std::shared_ptr<const Classification> lc = session_->classificationShared();
  if (!lc || !lc->labelled) return std::nullopt;
  const auto isIt = [cluster](const ThinLayerHint& h) { return h.cluster == cluster; };
  if (std::ranges::none_of(thinLayerCandidates(*lc), isIt)) return std::nullopt;  // no widths to measure
  const std::vector<double> w = boundaryEdgeWidths(*lc, session_->volume(), session_->gradient(), session_->analysisShared()->lh);
  for (const ThinLayerHint& h : thinLayerCandidates(*lc, &w))
    if (isIt(h)) return h;
  return std::nullopt;
}

void Viewer::applyPendingHint() {
  hintPending_ = false;
  std::vector<std::string> hinted;
  try {
    hinted = session_->applyThinLayerHints();
  } catch (const std::exception& e) {
    state_.error = e.what();  // the analysis stays as it is, without the hint
  }
  if (hinted.empty()) return;
  // A thin layer the classification points at (AnalysisOptions::thinLayerHints), parted as
  // `lhvis analyze` parts it: the session has the layer, the analysis runs again with it.
  setAnalysis(session_->analysisOptions());
  // The command line's way back is a flag; the viewer's is a button.
  std::string note = hinted.front();
  if (const std::size_t at = note.rfind(" (--no-thin-layer-hints"); at != std::string::npos) note.erase(at);
  state_.message = "thin layer hint applied, the analysis run again: " + note + " (clear thin layers: one boundary)";
}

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
