// The viewer's state as JSON (`state FILE`, the tests' view of it) and its sessions: what
// File > Save session and `save-session FILE` write, and Open session / `load-session FILE` read
// back (docs/viewer.md).
#include <algorithm>
#include <cmath>
#include <fstream>

#include <fmt/format.h>

#include "app/viewer.hpp"
#include "core/error.hpp"
#include "io/atomic_file.hpp"
#include "tf/tf_json.hpp"

namespace lhvis::app {
namespace fs = std::filesystem;

namespace {
nlohmann::ordered_json colorJson(const Color4& c) { return {c.r, c.g, c.b}; }
}  // namespace

nlohmann::ordered_json Viewer::stateJson() const {
  nlohmann::ordered_json j;
  j["volume"] = state_.volumePath;
  if (session_) {
    const Dims d = session_->geometry().dims;
    j["dims"] = {d.x, d.y, d.z};
  }
  const char* analysis = "none";
  switch (state_.analysis) {
    case JobState::Idle: analysis = session_ ? "idle" : "none"; break;
    case JobState::Running: analysis = "running"; break;
    case JobState::Done: analysis = "done"; break;
    case JobState::Failed: analysis = "failed"; break;
    case JobState::Cancelled: analysis = "cancelled"; break;
  }
  j["reading"] = state_.reading;
  j["analysis"] = {{"state", analysis},
                   {"stage", state_.progress.stage},
                   {"progress", state_.progress.total ? double(state_.progress.done) / double(state_.progress.total) : 0.0}};
  j["labelling"] = state_.labelling;
  const MeanShiftOptions& m = state_.classification.meanShift;
  j["bandwidth"] = m.bandwidth;
  j["kernel"] = std::string(toString(m.kernel));
  j["mirrored"] = state_.classification.mirrored;
  j["split"] = state_.classification.splitConnected;
  j["holders_apart"] = state_.classification.holdersApart;
  j["thin_layers"] = nlohmann::json::array();
  for (const ThinLayer& l : state_.analysisOptions.lh.thinLayers) j["thin_layers"].push_back(toString(l));
  j["tf_mode"] = std::string(toString(state_.tfMode));
  const std::set<int> selected = selectedClusters();
  j["clusters"] = nlohmann::json::array();
  if (const Classification* c = classification(); c && lhTf_) {
    for (const ClusterStyle& s : lhTf_->clusters) {
      const ClusterInfo* ci = s.id >= 0 && s.id < static_cast<int>(c->clusters.size()) ? &c->clusters[static_cast<std::size_t>(s.id)] : nullptr;
      j["clusters"].push_back({{"id", s.id},
                               {"name", s.name},
                               {"kind", ci && ci->boundary ? "boundary" : "material"},
                               {"color", colorJson(s.color)},
                               {"opacity", s.color.a},
                               {"visible", s.visible},
                               {"voxels", ci ? static_cast<int64_t>(ci->histogramWeight) : 0},
                               {"selected", selected.count(s.id) > 0}});
    }
    if (c->labelled && c->split) {
      j["labels"] = nlohmann::json::array();
      for (const LabelInfo& li : c->labelInfo)
        j["labels"].push_back({{"label", li.label},
                               {"cluster", li.cluster},
                               {"name", li.name},
                               {"voxels", li.voxels},
                               {"visible", labelVisible_.empty() || labelVisible_[li.label] != 0}});
    }
  }
  j["selected"] = std::vector<int>(selected.begin(), selected.end());
  nlohmann::json clicks = nlohmann::json::array(), labels = nlohmann::json::array();
  for (const ClickedVoxel& v : state_.selection) {
    clicks.push_back({v.x, v.y, v.z});
    if (v.label > 0) labels.push_back(v.label);
  }
  j["clicks"] = clicks;
  j["selected_labels"] = labels;
  j["message"] = state_.message;
  j["thin_layer_suggestion"] = state_.thinLayerSuggestion ? nlohmann::json(*state_.thinLayerSuggestion) : nlohmann::json();
  j["error"] = state_.error;
  j["camera"] = {{"azimuth", state_.camera.azimuthDeg},
                 {"elevation", state_.camera.elevationDeg},
                 {"roll", state_.camera.rollDeg},
                 {"zoom", state_.camera.zoom}};
  if (state_.camera.lookAt) j["camera"]["look_at"] = {state_.camera.lookAt->x, state_.camera.lookAt->y, state_.camera.lookAt->z};
  j["mode"] = state_.mode == CompositingMode::MaximumIntensity ? "mip" : "dvr";
  j["shading"] = state_.shading;
  j["step"] = state_.step;
  j["slices"] = {{"axial", state_.slice[2]}, {"coronal", state_.slice[1]}, {"sagittal", state_.slice[0]}};
  j["window"] = {state_.windowWidth, state_.windowLevel};
  j["overlay"] = state_.overlayOpacity;
  j["frame"] = {{"width", frame3D_.image.width}, {"height", frame3D_.image.height}, {"full", frame3DFull_},
                {"view", {state_.viewWidth, state_.viewHeight}}};
  std::vector<double> gaps = timings_.frameGaps;
  double maxGap = 0, median = 0;
  if (!gaps.empty()) {
    maxGap = *std::max_element(gaps.begin(), gaps.end());
    std::nth_element(gaps.begin(), gaps.begin() + static_cast<std::ptrdiff_t>(gaps.size() / 2), gaps.end());
    median = gaps[gaps.size() / 2];
  }
  j["frame_times_ms"] = {{"frames", timings_.frameGaps.size() + (timings_.frameGaps.empty() ? 0 : 1)},
                         {"max_gap", maxGap},
                         {"median_gap", median},
                         {"click_to_frame", timings_.lastClickToFrame},
                         {"click_to_full_frame", timings_.lastClickToFullFrame},
                         {"clustering_to_update", timings_.lastClusteringToUpdate},
                         {"full_frame_render", timings_.lastFullFrameSeconds * 1000},
                         {"frames_rendered", timings_.framesRendered},
                         {"reduced_frames", timings_.reducedFrames}};
  return j;
}

void Viewer::saveSession(const fs::path& path) const {
  nlohmann::ordered_json j;
  j["format"] = "lhvis-viewer-session";
  j["version"] = 1;
  j["volume"] = state_.volumePath.empty() ? "" : fs::absolute(state_.volumePath).lexically_normal().string();
  const ClassificationOptions& c = state_.classification;
  j["classification"] = {{"bandwidth", c.meanShift.bandwidth},
                         {"bandwidth_in_bins", c.meanShift.lengthUnit == LengthUnit::Bins},
                         {"kernel", std::string(toString(c.meanShift.kernel))},
                         {"min_cluster_size", c.meanShift.minClusterSide},
                         {"min_cluster_voxels", c.meanShift.minClusterFraction},
                         {"mode_merge_distance", c.meanShift.modeMergeDistance},
                         {"histogram_size", c.histogramSize},
                         {"mirrored", c.mirrored},
                         {"split_connected", c.splitConnected},
                         {"holders_apart", c.holdersApart},
                         {"reclaim_boundary_bins", c.reclaimBoundaryBins},
                         {"merge_misplaced_modes", c.mergeMisplacedModes},
                         {"fold_material_halos", c.foldMaterialHalos},
                         {"recover_boundaries", c.recoverBoundaries},
                         {"split_holder_necks", c.splitHolderNecks},
                         {"fade_occluders", c.fadeOccluders},
                         {"room_for_capped", c.roomForCapped},
                         {"min_component_size", c.minComponentVoxels}};
  // The analysis options the viewer changes (the others are those it was opened with).
  j["analysis"] = {{"thin_layers", nlohmann::json::array()}};
  for (const ThinLayer& l : state_.analysisOptions.lh.thinLayers) j["analysis"]["thin_layers"].push_back(toString(l));
  j["analysis"]["thin_layer_hints"] = state_.analysisOptions.thinLayerHints;
  j["camera"] = {{"azimuth", state_.camera.azimuthDeg}, {"elevation", state_.camera.elevationDeg},
                 {"roll", state_.camera.rollDeg}, {"zoom", state_.camera.zoom}};
  if (state_.camera.lookAt) j["camera"]["look_at"] = {state_.camera.lookAt->x, state_.camera.lookAt->y, state_.camera.lookAt->z};
  j["render"] = {{"mode", state_.mode == CompositingMode::MaximumIntensity ? "mip" : "dvr"},
                 {"shading", state_.shading},
                 {"step", state_.step}};
  j["slices"] = {state_.slice[0], state_.slice[1], state_.slice[2]};
  j["window"] = {state_.windowWidth, state_.windowLevel};
  j["overlay"] = state_.overlayOpacity;
  j["lh_view"] = state_.lhMirrored ? "mirrored" : "standard";
  j["tf_mode"] = std::string(toString(state_.tfMode));
  j["tf1d"] = toJson(TransferFunction{state_.tf1D});
  j["tf2d"] = toJson(TransferFunction{state_.tf2D});
  if (state_.lhFromFile) j["lh_from_file"] = toJson(TransferFunction{*state_.lhFromFile});
  nlohmann::json edits = nlohmann::json::object();
  for (const auto& [id, e] : state_.clusterEdits) {
    nlohmann::json x = nlohmann::json::object();
    if (e.color) x["color"] = {e.color->r, e.color->g, e.color->b};
    if (e.opacity) x["opacity"] = *e.opacity;
    if (e.visible) x["visible"] = *e.visible;
    edits[std::to_string(id)] = x;
  }
  j["cluster_edits"] = edits;
  j["merges"] = state_.merges;
  j["dilation"] = state_.dilation;
  j["gradient_weighting"] = state_.gradientWeighting;
  nlohmann::json clicks = nlohmann::json::array();
  for (const ClickedVoxel& v : state_.selection) clicks.push_back({v.x, v.y, v.z});
  j["clicks"] = clicks;
  writeFileAtomically(path, j.dump(2) + "\n");
}

void Viewer::applySessionState(ViewerState s) {
  // The volume's own state stays; everything the user set comes from the session.
  s.volumePath = state_.volumePath;
  s.reading = state_.reading;
  s.analysis = state_.analysis;
  s.progress = state_.progress;
  s.labelling = state_.labelling;
  s.status = state_.status;
  s.viewWidth = state_.viewWidth, s.viewHeight = state_.viewHeight;
  s.windowWidthPx = state_.windowWidthPx, s.windowHeightPx = state_.windowHeightPx;
  const bool reanalyse = s.analysisOptions.lh.thinLayers != state_.analysisOptions.lh.thinLayers ||
                         s.analysisOptions.thinLayerHints != state_.analysisOptions.thinLayerHints;
  AnalysisOptions analysis = s.analysisOptions;
  s.analysisOptions = state_.analysisOptions;
  state_ = std::move(s);
  if (!session_) {
    state_.analysisOptions = analysis;
    return;
  }
  if (reanalyse) {
    // The clusters the edits and the selection refer to come with the new analysis.
    setAnalysis(analysis);
    session_->setClassificationOptions(state_.classification);
    keepEdits_ = true;
    return;
  }
  const Dims d = session_->geometry().dims;
  const int64_t n[3] = {d.x, d.y, d.z};
  for (int a = 0; a < 3; ++a) state_.slice[a] = std::clamp<int64_t>(state_.slice[a], 0, n[a] - 1);
  session_->setClassificationOptions(state_.classification);
  keepEdits_ = true;  // the edits and the selection refer to the clusters of these options
  if (analysisDone()) {
    if (state_.classification.splitConnected) {
      session_->startLabelling();
      state_.labelling = true;
    }
    changedClusters();
  } else {
    changedStyles();
  }
}

void Viewer::loadSession(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "no such file");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
    if (j.value("format", "") != "lhvis-viewer-session") throw InputError(path, "is not an lhvis viewer session");
    // Everything is read and checked first; the state changes only once all of it is good.
    ViewerState s = state_;
    ClassificationOptions& c = s.classification;
    const auto& jc = j.at("classification");
    c.meanShift.bandwidth = jc.at("bandwidth").get<double>();
    c.meanShift.lengthUnit = jc.value("bandwidth_in_bins", false) ? LengthUnit::Bins : LengthUnit::FractionOfSide;
    const auto k = parseMeanShiftKernel(jc.at("kernel").get<std::string>());
    if (!k) throw InputError(path, "unknown mean shift kernel");
    c.meanShift.kernel = *k;
    c.meanShift.minClusterSide = jc.value("min_cluster_size", c.meanShift.minClusterSide);
    c.meanShift.minClusterFraction = jc.value("min_cluster_voxels", c.meanShift.minClusterFraction);
    c.meanShift.modeMergeDistance = jc.value("mode_merge_distance", c.meanShift.modeMergeDistance);
    c.histogramSize = jc.value("histogram_size", c.histogramSize);
    c.mirrored = jc.value("mirrored", false);
    c.splitConnected = jc.value("split_connected", false);
    c.holdersApart = jc.value("holders_apart", ClassificationOptions{}.holdersApart);
    c.reclaimBoundaryBins = jc.value("reclaim_boundary_bins", ClassificationOptions{}.reclaimBoundaryBins);
    c.mergeMisplacedModes = jc.value("merge_misplaced_modes", ClassificationOptions{}.mergeMisplacedModes);
    c.foldMaterialHalos = jc.value("fold_material_halos", ClassificationOptions{}.foldMaterialHalos);
    c.recoverBoundaries = jc.value("recover_boundaries", ClassificationOptions{}.recoverBoundaries);
    c.splitHolderNecks = jc.value("split_holder_necks", ClassificationOptions{}.splitHolderNecks);
    c.fadeOccluders = jc.value("fade_occluders", ClassificationOptions{}.fadeOccluders);
    c.roomForCapped = jc.value("room_for_capped", ClassificationOptions{}.roomForCapped);
    c.minComponentVoxels = jc.value("min_component_size", c.minComponentVoxels);
    // Sessions from before the thin layers have none.
    s.analysisOptions.lh.thinLayers.clear();
    if (const auto ja = j.find("analysis"); ja != j.end() && ja->contains("thin_layers"))
      for (const auto& text : ja->at("thin_layers")) {
        const std::optional<ThinLayer> layer = parseThinLayer(text.get<std::string>());
        if (!layer) throw InputError(path, "thin layer \"" + text.get<std::string>() + "\" is not value[:low:high]");
        s.analysisOptions.lh.thinLayers.push_back(*layer);
      }
    // Sessions from before the hints were applied: on, as a new viewer has them.
    s.analysisOptions.thinLayerHints = AnalysisOptions{}.thinLayerHints;
    if (const auto ja = j.find("analysis"); ja != j.end() && ja->contains("thin_layer_hints"))
      s.analysisOptions.thinLayerHints = ja->at("thin_layer_hints").get<bool>();
    validate(c);
    const auto& cam = j.at("camera");
    s.camera = OrbitCamera{};
    s.camera.azimuthDeg = cam.at("azimuth").get<double>();
    s.camera.elevationDeg = cam.at("elevation").get<double>();
    s.camera.rollDeg = cam.value("roll", 0.0);
    s.camera.zoom = cam.value("zoom", 1.0);
    if (cam.contains("look_at"))
      s.camera.lookAt = Vec3d{cam["look_at"].at(0).get<double>(), cam["look_at"].at(1).get<double>(), cam["look_at"].at(2).get<double>()};
    validate(s.camera);
    const auto& r = j.at("render");
    s.mode = r.value("mode", "dvr") == "mip" ? CompositingMode::MaximumIntensity : CompositingMode::FrontToBack;
    s.shading = r.value("shading", true);
    s.step = r.value("step", 0.5);
    for (int a = 0; a < 3; ++a) s.slice[a] = j.at("slices").at(a).get<int64_t>();
    s.windowWidth = j.at("window").at(0).get<double>();
    s.windowLevel = j.at("window").at(1).get<double>();
    s.overlayOpacity = j.value("overlay", 0.5f);
    s.lhMirrored = j.value("lh_view", "standard") == "mirrored";
    const std::string mode = j.value("tf_mode", "lh");
    s.tfMode = mode == "1d" ? TfMode::Intensity1D : mode == "2d" ? TfMode::Intensity2D : TfMode::Lh;
    s.tf1D = std::get<TransferFunction1D>(transferFunctionFromJson(j.at("tf1d"), path.string() + " tf1d"));
    s.tf2D = std::get<TransferFunction2D>(transferFunctionFromJson(j.at("tf2d"), path.string() + " tf2d"));
    s.lhFromFile.reset();
    if (j.contains("lh_from_file"))
      s.lhFromFile = std::get<LhTransferFunction>(transferFunctionFromJson(j["lh_from_file"], path.string() + " lh_from_file"));
    s.clusterEdits.clear();
    // The edits held by name: items() of the temporary j.value() returns would outlive it.
    const nlohmann::json edits = j.value("cluster_edits", nlohmann::json::object());
    for (const auto& [id, e] : edits.items()) {
      ClusterEdit ce;
      if (e.contains("color")) ce.color = Color4{e["color"].at(0).get<float>(), e["color"].at(1).get<float>(), e["color"].at(2).get<float>(), 1};
      if (e.contains("opacity")) ce.opacity = e["opacity"].get<float>();
      if (e.contains("visible")) ce.visible = e["visible"].get<bool>();
      s.clusterEdits[std::stoi(id)] = ce;
    }
    s.merges = j.value("merges", std::vector<std::pair<int, int>>{});
    s.dilation = j.value("dilation", 3);
    s.gradientWeighting = j.value("gradient_weighting", true);
    s.selection.clear();
    for (const auto& p : j.value("clicks", nlohmann::json::array()))
      s.selection.push_back({p.at(0).get<int64_t>(), p.at(1).get<int64_t>(), p.at(2).get<int64_t>(), -1, 0});
    const std::string volumePath = j.at("volume").get<std::string>();
    const std::string current = state_.volumePath.empty() ? "" : fs::absolute(state_.volumePath).lexically_normal().string();
    if (!volumePath.empty() && volumePath != current) {
      // Another volume: read in the background like any other; the rest applies once it is there.
      open(volumePath);
      pendingSession_ = std::move(s);
      return;
    }
    applySessionState(std::move(s));
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path, std::string("is not a valid viewer session: ") + e.what());
  }
}

}  // namespace lhvis::app
