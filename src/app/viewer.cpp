#include "app/viewer.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>

#include <fmt/format.h>

#include "analysis/lh_histogram.hpp"
#include "analysis/thin_layer_hints.hpp"
#include "app/slice_geometry.hpp"
#include "app/widget_logic.hpp"
#include "core/error.hpp"
#include "core/parallel.hpp"
#include "io/atomic_file.hpp"
#include "tf/tf_json.hpp"

namespace lhvis::app {
namespace fs = std::filesystem;

namespace {

// The one click's look (thesis 4.4.5): the selected clusters visible and clearly opaque, the others
// kept but faint, so the selection stands out while its surroundings stay readable.
constexpr float kSelectedOpacity = 0.5f;
constexpr float kOthersFactor = 0.12f;

// The 3D frames' threads: all of them. (Leaving one core of a 2-core machine to the frame loop
// was measured too: with the window redrawn only on change it made every figure of bench_viewer
// worse.) LHVIS_VIEW_RENDER_THREADS overrides, for such measurements.
int renderThreads() {
  if (const char* env = std::getenv("LHVIS_VIEW_RENDER_THREADS")) return std::max(1, std::atoi(env));
  return threadCount();
}

double msSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}

template <class... F>
struct Overloaded : F... {
  using F::operator()...;
};
template <class... F>
Overloaded(F...) -> Overloaded<F...>;

// A 1D function to look at a volume before its analysis is done: transparent below 40% of the
// range, then a ramp to a warm, half-transparent white.
TransferFunction1D defaultTf1D(ValueRange r) {
  TransferFunction1D tf;
  tf.name = "default";
  const double w = r.width() > 0 ? r.width() : 1;
  tf.points = {{r.min, {0, 0, 0, 0}},
               {r.min + 0.4 * w, {0.9f, 0.6f, 0.45f, 0.0f}},
               {r.min + 0.7 * w, {0.95f, 0.85f, 0.7f, 0.08f}},
               {r.max, {1, 1, 1, 0.3f}}};
  return tf;
}

TransferFunction2D defaultTf2D(ValueRange r, double gmax) {
  TransferFunction2D tf;
  tf.name = "default";
  const double w = r.width() > 0 ? r.width() : 1;
  PolygonWidget p;
  p.name = "boundaries";
  p.color = {0.9f, 0.75f, 0.6f, 0.25f};
  p.vertices = {{r.min + 0.35 * w, 0.15 * gmax}, {r.max, 0.15 * gmax}, {r.max, gmax}, {r.min + 0.35 * w, gmax}};
  tf.widgets.push_back(p);
  return tf;
}

bool validColor(const Color4& c) {
  for (float v : {c.r, c.g, c.b, c.a})
    if (!(v >= 0 && v <= 1)) return false;
  return true;
}

void checkColor(const Color4& c, const char* what) {
  if (!validColor(c)) throw InputError(what, "colour and opacity must lie in [0, 1]");
}

}  // namespace

Viewer::Viewer(std::shared_ptr<ArtifactStore> store, FrameBackendFactory backend)
    : store_(std::move(store)), backend_(std::move(backend)), worker_(std::make_unique<RenderWorker>(0.03, renderThreads(), backend_)) {
  state_.status = "no volume: open one (File > Open, drop a file, or lhvis view VOLUME)";
}

Viewer::~Viewer() {
  worker_.reset();
  if (reading_.valid()) reading_.wait();
  if (analysisImages_.valid()) analysisImages_.wait();
}

const Volume* Viewer::volume() const { return session_ ? &const_cast<Session&>(*session_).volume() : nullptr; }

bool Viewer::analysisDone() const { return session_ && state_.analysis == JobState::Done; }

bool Viewer::settled() const { return !state_.reading && state_.analysis != JobState::Running && !state_.labelling; }

bool Viewer::busy() const {
  return !settled() || worker_->busy() || analysisImages_.valid() ||
         (session_ && (shownGeneration_ != generation_ || !frame3DFull_));
}

const Classification* Viewer::classification() const {
  return analysisDone() && session_->hasClassification() ? session_->classificationShared().get() : nullptr;
}

const LhTransferFunction* Viewer::lhTransferFunction() const { return lhTf_ ? &*lhTf_ : nullptr; }

std::set<int> Viewer::selectedClusters() const {
  std::set<int> s;
  for (const ClickedVoxel& v : state_.selection)
    if (v.cluster >= 0) s.insert(v.cluster);
  return s;
}

const LhHistogram* Viewer::shownHistogram() const {
  if (!analysisDone()) return nullptr;
  return &const_cast<Session&>(*session_).fullHistogram(state_.lhMirrored);
}

void Viewer::setViewSize(int width, int height) {
  width = std::clamp(width, 16, 8192), height = std::clamp(height, 16, 8192);
  if (width == state_.viewWidth && height == state_.viewHeight) return;
  state_.viewWidth = width, state_.viewHeight = height;
  changed3D();
}

void Viewer::changed3D() { ++generation_; }

void Viewer::changedStyles() {
  rebuildLhFunction();
  sliceDirty_ = 7u, lhDirty_ = true;
  changed3D();
}

void Viewer::changedClusters() {
  if (!keepEdits_) {
    state_.clusterEdits.clear();
    state_.merges.clear();
  }
  if (analysisDone()) keepEdits_ = false;
  if (analysisDone()) {
    session_->cluster();
    resolveSelection();
  }
  changedStyles();
}

// ----------------------------------------------------------------------------------------------
// Commands

void Viewer::apply(const Command& c) {
  ++drawVersion_;
  std::visit(
      Overloaded{
          [&](const cmd::Open& o) { open(o.path); },
          [&](const cmd::Wait&) {},
          [&](const cmd::Cancel&) {
            if (session_ && state_.analysis == JobState::Running) {
              session_->cancelAnalysis();
              state_.analysis = JobState::Cancelled;
              state_.status = "analysis cancelled";
            }
          },
          [&](const cmd::Click& o) { click(o); },
          [&](const cmd::ClearSelection&) {
            state_.selection.clear();
            state_.message.clear();
            state_.thinLayerSuggestion.reset();
            changedStyles();
          },
          [&](const cmd::Bandwidth& o) {
            ClassificationOptions x = state_.classification;
            x.meanShift.bandwidth = o.value;
            setClassification(x);
          },
          [&](const cmd::Kernel& o) {
            ClassificationOptions x = state_.classification;
            x.meanShift.kernel = o.kernel;
            setClassification(x);
          },
          [&](const cmd::Mirrored& o) {
            ClassificationOptions x = state_.classification;
            x.mirrored = o.on;
            setClassification(x);
          },
          [&](const cmd::Split& o) {
            ClassificationOptions x = state_.classification;
            x.splitConnected = o.on;
            setClassification(x);
          },
          [&](const cmd::HoldersApart& o) {
            ClassificationOptions x = state_.classification;
            x.holdersApart = o.on;
            setClassification(x);
          },
          [&](const cmd::ThinLayer& o) { addThinLayer(o); },
          [&](const cmd::ClearThinLayers&) {
            AnalysisOptions x = state_.analysisOptions;
            if (x.lh.thinLayers.empty()) return;
            x.lh.thinLayers.clear();
            // Hints applied again would bring the layers back: cleared means none.
            x.thinLayerHints = false;
            setAnalysis(x);
            state_.message = "thin layers cleared: analysing again";
          },
          [&](const cmd::Orbit& o) {
            OrbitCamera cam = state_.camera;
            cam.azimuthDeg = o.azimuth;
            cam.elevationDeg = o.elevation;
            validate(cam);
            state_.camera = cam;
            changed3D();
          },
          [&](const cmd::Rotate& o) {
            OrbitCamera cam = state_.camera;
            cam.azimuthDeg = std::remainder(cam.azimuthDeg + o.dAzimuth, 360.0);
            cam.elevationDeg = std::clamp(cam.elevationDeg + o.dElevation, -89.0, 89.0);
            validate(cam);
            state_.camera = cam;
            changed3D();
          },
          [&](const cmd::Pan& o) {
            if (!session_) return;
            const Geometry& g = session_->geometry();
            const CameraFrame f = resolveCamera(state_.camera, g, state_.viewWidth, state_.viewHeight);
            const BoundingSphere bs = boundingSphere(g);
            // The look-at point moves in the view plane by fractions of the view's height there.
            const double height = 2 * bs.radius / state_.camera.zoom;
            const Vec3d lookAt = state_.camera.lookAt.value_or(bs.centre);
            const Vec3d right{f.right.x, f.right.y, f.right.z}, up{f.up.x, f.up.y, f.up.z};
            state_.camera.lookAt = lookAt - right * (o.dx * height) + up * (o.dy * height);
            changed3D();
          },
          [&](const cmd::Zoom& o) {
            OrbitCamera cam = state_.camera;
            cam.zoom = std::clamp(cam.zoom * o.factor, 0.05, 100.0);
            if (!(o.factor > 0)) throw InputError("zoom", "the factor must be positive");
            validate(cam);
            state_.camera = cam;
            changed3D();
          },
          [&](const cmd::ResetCamera&) {
            state_.camera = OrbitCamera{};
            changed3D();
          },
          [&](const cmd::Mode& o) {
            state_.mode = o.mode;
            changed3D();
          },
          [&](const cmd::Shading& o) {
            state_.shading = o.on;
            changed3D();
          },
          [&](const cmd::Step& o) {
            RenderOptions r = renderOptions();
            r.step = o.step;
            validate(r);
            state_.step = o.step;
            changed3D();
          },
          [&](const cmd::Slice& o) {
            if (!session_) throw InputError("slice", "no volume is open");
            const Dims d = session_->geometry().dims;
            const int a = static_cast<int>(o.axis);
            const int64_t n = a == 0 ? d.x : a == 1 ? d.y : d.z;
            if (o.position < 0 || o.position >= n)
              throw InputError(fmt::format("slice {} {}", toString(o.axis), o.position), fmt::format("outside 0..{}", n - 1));
            state_.slice[a] = o.position;
            sliceDirty_ |= 1u << a;
          },
          [&](const cmd::Window& o) {
            if (!(o.width > 0)) throw InputError("window", "the window width must be positive");
            state_.windowWidth = o.width;
            state_.windowLevel = o.level;
            sliceDirty_ = 7u;
          },
          [&](const cmd::Overlay& o) {
            if (!(o.opacity >= 0 && o.opacity <= 1)) throw InputError("overlay", "the opacity must lie in [0, 1]");
            state_.overlayOpacity = o.opacity;
            sliceDirty_ = 7u;
          },
          [&](const cmd::LhView& o) {
            state_.lhMirrored = o.mirrored;
            lhDirty_ = true;
          },
          [&](const cmd::LoadTf& o) {
            const TransferFunction tf = loadTransferFunction(o.path);
            switch (kindOf(tf)) {
              case TfKind::Intensity1D:
                state_.tf1D = std::get<TransferFunction1D>(tf);
                state_.tfMode = TfMode::Intensity1D;
                break;
              case TfKind::IntensityGradient2D:
                state_.tf2D = std::get<TransferFunction2D>(tf);
                state_.tfMode = TfMode::Intensity2D;
                break;
              case TfKind::Lh:
                state_.lhFromFile = std::get<LhTransferFunction>(tf);
                state_.tfMode = TfMode::Lh;
                state_.selection.clear();
                state_.clusterEdits.clear();
                state_.merges.clear();
                break;
            }
            changedStyles();
          },
          [&](const cmd::SaveTf& o) { saveTransferFunction(o.path, currentFunction()); },
          [&](const cmd::SetTfMode& o) {
            state_.tfMode = o.mode;
            if (o.mode == TfMode::Lh) state_.lhFromFile.reset();
            changedStyles();
          },
          [&](const cmd::Tf1DAdd& o) {
            checkColor(o.color, "tf1d-add");
            if (!std::isfinite(o.value)) throw InputError("tf1d-add", "the value must be finite");
            applyAdd1D(state_.tf1D, o.value, o.color);  // the editor's rule for where the point lands
            state_.tfMode = TfMode::Intensity1D;
            changed3D();
          },
          [&](const cmd::Tf1DMove& o) {
            auto& p = state_.tf1D.points;
            if (o.index < 0 || o.index >= static_cast<int>(p.size()))
              throw InputError(fmt::format("tf1d-move {}", o.index), fmt::format("no such point (0..{})", int(p.size()) - 1));
            if (!(o.opacity >= 0 && o.opacity <= 1)) throw InputError("tf1d-move", "the opacity must lie in [0, 1]");
            if (!std::isfinite(o.value)) throw InputError("tf1d-move", "the value must be finite");
            applyMove1D(state_.tf1D, o.index, o.value, o.opacity);
            changed3D();
          },
          [&](const cmd::Tf1DColor& o) {
            auto& p = state_.tf1D.points;
            if (o.index < 0 || o.index >= static_cast<int>(p.size()))
              throw InputError(fmt::format("tf1d-color {}", o.index), fmt::format("no such point (0..{})", int(p.size()) - 1));
            checkColor(o.color, "tf1d-color");
            p[static_cast<std::size_t>(o.index)].color = o.color;
            changed3D();
          },
          [&](const cmd::Tf1DDelete& o) {
            auto& p = state_.tf1D.points;
            if (o.index < 0 || o.index >= static_cast<int>(p.size()))
              throw InputError(fmt::format("tf1d-delete {}", o.index), fmt::format("no such point (0..{})", int(p.size()) - 1));
            p.erase(p.begin() + o.index);
            changed3D();
          },
          [&](const cmd::Tf2DAdd& o) {
            checkColor(o.color, "tf2d-add");
            PolygonWidget w;
            w.name = fmt::format("widget {}", state_.tf2D.widgets.size() + 1);
            w.color = o.color;
            w.vertices = o.vertices;
            TransferFunction2D tf = state_.tf2D;
            tf.widgets.push_back(w);
            validateTf2D(tf, "tf2d-add");
            state_.tf2D = std::move(tf);
            state_.tfMode = TfMode::Intensity2D;
            changed3D();
          },
          [&](const cmd::Tf2DMove& o) {
            auto& w = state_.tf2D.widgets;
            if (o.polygon < 0 || o.polygon >= static_cast<int>(w.size()))
              throw InputError(fmt::format("tf2d-move {}", o.polygon), "no such polygon");
            auto& v = w[static_cast<std::size_t>(o.polygon)].vertices;
            if (o.vertex < 0 || o.vertex >= static_cast<int>(v.size()))
              throw InputError(fmt::format("tf2d-move {} {}", o.polygon, o.vertex), "no such vertex");
            v[static_cast<std::size_t>(o.vertex)] = o.to;
            changed3D();
          },
          [&](const cmd::Tf2DColor& o) {
            auto& w = state_.tf2D.widgets;
            if (o.polygon < 0 || o.polygon >= static_cast<int>(w.size()))
              throw InputError(fmt::format("tf2d-color {}", o.polygon), "no such polygon");
            checkColor(o.color, "tf2d-color");
            w[static_cast<std::size_t>(o.polygon)].color = o.color;
            changed3D();
          },
          [&](const cmd::Tf2DDelete& o) {
            auto& w = state_.tf2D.widgets;
            if (o.polygon < 0 || o.polygon >= static_cast<int>(w.size()))
              throw InputError(fmt::format("tf2d-delete {}", o.polygon), "no such polygon");
            w.erase(w.begin() + o.polygon);
            changed3D();
          },
          [&](const cmd::ClusterVisible& o) {
            if (!lhTf_) throw InputError("cluster", "no clusters yet (the analysis is not done)");
            bool found = false;
            for (const ClusterStyle& s : lhTf_->clusters) found = found || s.id == o.cluster;
            if (!found) throw InputError(fmt::format("cluster {}", o.cluster), "no such cluster");
            state_.clusterEdits[o.cluster].visible = o.visible;
            changedStyles();
          },
          [&](const cmd::ClusterOpacity& o) {
            if (!lhTf_) throw InputError("cluster", "no clusters yet (the analysis is not done)");
            if (!(o.opacity >= 0 && o.opacity <= 1)) throw InputError(fmt::format("cluster {} opacity", o.cluster), "must lie in [0, 1]");
            bool found = false;
            for (const ClusterStyle& s : lhTf_->clusters) found = found || s.id == o.cluster;
            if (!found) throw InputError(fmt::format("cluster {}", o.cluster), "no such cluster");
            state_.clusterEdits[o.cluster].opacity = o.opacity;
            changedStyles();
          },
          [&](const cmd::ClusterColor& o) {
            if (!lhTf_) throw InputError("cluster", "no clusters yet (the analysis is not done)");
            const Color4 col{o.r, o.g, o.b, 1};
            checkColor(col, "cluster color");
            bool found = false;
            for (const ClusterStyle& s : lhTf_->clusters) found = found || s.id == o.cluster;
            if (!found) throw InputError(fmt::format("cluster {}", o.cluster), "no such cluster");
            state_.clusterEdits[o.cluster].color = col;
            changedStyles();
          },
          [&](const cmd::Merge& o) {
            if (!lhTf_) throw InputError("merge", "no clusters yet (the analysis is not done)");
            bool from = false, into = false;
            for (const ClusterStyle& s : lhTf_->clusters) from = from || s.id == o.from, into = into || s.id == o.into;
            if (!from || !into || o.from == o.into)
              throw InputError(fmt::format("merge {} {}", o.from, o.into), "needs two different existing clusters");
            state_.merges.push_back({o.from, o.into});
            for (ClickedVoxel& v : state_.selection)
              if (v.cluster == o.from) v.cluster = o.into;
            changedStyles();
          },
          [&](const cmd::Dilation& o) {
            if (o.size < 1 || o.size > 15 || o.size % 2 == 0) throw InputError(fmt::format("dilation {}", o.size), "must be odd, 1 to 15");
            state_.dilation = o.size;
            changedStyles();
          },
          [&](const cmd::GradientWeighting& o) {
            state_.gradientWeighting = o.on;
            changedStyles();
          },
          [&](const cmd::Screenshot&) {},
          [&](const cmd::State& o) { writeFileAtomically(o.path, stateJson().dump(2) + "\n"); },
          [&](const cmd::SaveSession& o) { saveSession(o.path); },
          [&](const cmd::LoadSession& o) { loadSession(o.path); },
          [&](const cmd::ExportLabels& o) {
            if (!analysisDone()) throw InputError("export-labels", "the analysis is not done yet");
            std::error_code ec;
            fs::create_directories(o.dir, ec);
            if (!fs::is_directory(o.dir)) throw InputError(o.dir, "cannot create the folder");
            session_->writeClassificationFiles(o.dir);
            state_.message = "wrote the labels to " + o.dir;
          },
          [&](const cmd::Size& o) {
            if (o.width < 320 || o.height < 240 || o.width > 8192 || o.height > 8192)
              throw InputError(fmt::format("size {} {}", o.width, o.height), "the window must be 320x240 to 8192x8192");
            state_.windowWidthPx = o.width;
            state_.windowHeightPx = o.height;
          },
          [&](const cmd::Quit&) { state_.quit = true; },
      },
      c);
  // A command that changed something succeeded: the last error is history. Commands that only
  // look (wait, state, screenshot, saving) leave it shown.
  const bool looks = std::holds_alternative<cmd::Wait>(c) || std::holds_alternative<cmd::State>(c) ||
                     std::holds_alternative<cmd::Screenshot>(c) || std::holds_alternative<cmd::SaveSession>(c) ||
                     std::holds_alternative<cmd::SaveTf>(c) || std::holds_alternative<cmd::Size>(c) ||
                     std::holds_alternative<cmd::Open>(c);
  if (!looks) state_.error.clear();
}

void Viewer::open(const std::string& path) {
  if (state_.reading) throw InputError(path, "another volume is being read; wait for it first");
  if (!fs::exists(path)) throw InputError(path, "no such file or folder");
  readingPath_ = path;
  state_.reading = true;
  state_.status = "reading " + path + " ...";
  reading_ = std::async(std::launch::async, [path] { return readVolume(path); });
}

void Viewer::installVolume(Volume v, const std::string& path) {
  worker_ = std::make_unique<RenderWorker>(0.03, renderThreads(), backend_);  // drops frames of the old volume
  if (analysisImages_.valid()) analysisImages_.get();  // the old volume's
  const ValueRange range = v.range();
  const Dims d = v.dims();
  intensityHistogram_ = computeIntensityHistogram(v, 256);
  session_.emplace(std::move(v), SessionInput{path, "", {}}, store_);
  session_->setAnalysisOptions(state_.analysisOptions);
  session_->setClassificationOptions(state_.classification);
  state_.volumePath = path;
  state_.slice[0] = d.x / 2, state_.slice[1] = d.y / 2, state_.slice[2] = d.z / 2;
  state_.windowWidth = range.width() > 0 ? range.width() : 1;
  state_.windowLevel = 0.5 * (range.min + range.max);
  state_.camera = OrbitCamera{};
  state_.selection.clear();
  state_.clusterEdits.clear();
  state_.merges.clear();
  state_.lhFromFile.reset();
  state_.tf1D = defaultTf1D(range);
  state_.tf2D = defaultTf2D(range, 1);
  state_.tfMode = TfMode::Lh;
  state_.message.clear();
  lhTf_.reset();
  frame3D_ = {Image8(), frame3D_.version + 1};
  frame3DFull_ = false;
  session_->startAnalysis();
  state_.analysis = JobState::Running;
  // The interface timings count from the moment a volume is on screen (not the program's start).
  timings_ = {};
  lastUpdate_ = {};
  sliceDirty_ = 7u, lhDirty_ = true;
  changed3D();
  if (pendingSession_) {
    ViewerState s = std::move(*pendingSession_);
    pendingSession_.reset();
    applySessionState(std::move(s));
  }
}

void Viewer::setClassification(const ClassificationOptions& o) {
  ClassificationOptions checked = o;
  validate(checked);
  state_.classification = checked;
  if (!session_) return;
  session_->setClassificationOptions(checked);
  clusteringTime_ = std::chrono::steady_clock::now();
  clusteringPending_ = true;
  if (analysisDone()) {
    state_.lhFromFile.reset();
    if (checked.splitConnected || checked.holdersApart) {
      session_->startLabelling();
      state_.labelling = true;
    } else {
      state_.labelling = false;
    }
  }
  changedClusters();
}

void Viewer::click(const cmd::Click& c) {
  if (!session_) throw InputError("click", "no volume is open");
  if (!analysisDone()) throw InputError("click", "the analysis is not done yet");
  const Dims d = session_->geometry().dims;
  if (!d.contains(c.x, c.y, c.z))
    throw InputError(fmt::format("click {} {} {}", c.x, c.y, c.z), fmt::format("outside the volume ({}x{}x{})", d.x, d.y, d.z));
  const VoxelClass vc = session_->classifyVoxel(c.x, c.y, c.z);
  state_.thinLayerSuggestion.reset();
  if (vc.trace.lowReason == StopReason::Homogeneous) {
    state_.message = fmt::format("voxel ({}, {}, {}) lies inside a homogeneous material (value {:.4g}): click on a boundary", c.x,
                                 c.y, c.z, vc.trace.value);
    return;
  }
  if (vc.cluster < 0) {
    state_.message = fmt::format("voxel ({}, {}, {}): L = {:.4g}, H = {:.4g} belongs to no cluster", c.x, c.y, c.z, vc.trace.low,
                                 vc.trace.high);
    return;
  }
  state_.lhFromFile.reset();
  state_.tfMode = TfMode::Lh;
  ClickedVoxel v{c.x, c.y, c.z, vc.cluster, 0};
  if (!c.add) state_.selection.clear();
  state_.selection.push_back(v);
  resolveSelection();
  const Classification& cl = session_->cluster();
  const ClusterInfo& ci = cl.clusters[static_cast<std::size_t>(vc.cluster)];
  state_.message = fmt::format("voxel ({}, {}, {}): L = {:.4g}, H = {:.4g}: {} cluster {} ({})", c.x, c.y, c.z, vc.trace.low,
                               vc.trace.high, c.add ? "added" : "selected", ci.id, ci.name);
  // A material between the boundary's two ends: perhaps a layer too thin to resolve (headsq's skin).
  if (ci.boundary)
    if (const std::optional<double> m = materialBetween(cl, vc.trace.low, vc.trace.high)) {
      // The hints' width test where the boundary has both sides: one as wide as they are (engine's
      // air|cylinder past the housing) is a boundary of its own, and nothing is suggested.
      if (const std::optional<ThinLayerHint> h = measuredCandidate(ci.id); h && !passesWidthTest(*h)) {
        state_.message += fmt::format("; material {:.4g} lies between its L and H, but its edge is {:.2g} times as wide as the "
                                      "boundaries to that material, not the {:.2g} to {:.2g} times of a layer too thin to resolve: "
                                      "a boundary of its own (thin-layer {:.4g} {} {} {} would part it all the same)",
                                      *m, h->width / h->sidesWidth, kThinLayerWidthRatio, kThinLayerMaxWidthRatio, *m, c.x, c.y,
                                      c.z);
      } else {
        state_.thinLayerSuggestion = *m;
        state_.message += fmt::format("; material {:.4g} lies between its L and H: if a layer of it hides here, too thin "
                                      "to resolve (a skin over bone), thin-layer {:.4g} {} {} {} parts the boundary",
                                      *m, *m, c.x, c.y, c.z);
      }
    }
  // The object with the split; with the holders apart, only a holder's label says more than the cluster.
  if (const uint16_t l = state_.selection.back().label; l > 0) {
    const std::shared_ptr<const Classification> lc = session_->classificationShared();
    if (lc && lc->labelled && lc->split) state_.message += fmt::format(", object label {}", l);
    else if (lc && lc->labelled && l <= lc->labelInfo.size() && lc->labelInfo[l - 1u].holder)
      state_.message += fmt::format(", {} (label {})", lc->labelInfo[l - 1u].name, l);
  }
  changedStyles();
  clickTime_ = std::chrono::steady_clock::now();
  clickGeneration_ = generation_;
  clickPending_ = clickFullPending_ = true;
}

void Viewer::resolveSelection() {
  if (!analysisDone()) return;
  std::shared_ptr<const Classification> c = session_->classificationShared();
  const Dims d = session_->geometry().dims;
  for (ClickedVoxel& v : state_.selection) {
    v.cluster = session_->classifyVoxel(v.x, v.y, v.z).cluster;
    for (const auto& [from, into] : state_.merges)
      if (v.cluster == from) v.cluster = into;
    v.label = c && c->labelled ? c->labels[static_cast<std::size_t>(d.index(v.x, v.y, v.z))] : 0;
  }
}

void Viewer::rebuildLhFunction() {
  if (!analysisDone()) {
    lhTf_.reset();
    return;
  }
  LhTransferFunction tf = state_.lhFromFile ? *state_.lhFromFile : session_->automaticTransferFunction();
  if (!state_.lhFromFile) {
    for (const auto& [from, into] : state_.merges) {
      for (int32_t& b : tf.binCluster)
        if (b == from) b = into;
      std::erase_if(tf.clusters, [from = from](const ClusterStyle& s) { return s.id == from; });
    }
  }
  tf.dilation = state_.dilation;
  tf.gradientWeighting.enabled = state_.gradientWeighting;
  const std::set<int> selected = selectedClusters();
  for (ClusterStyle& s : tf.clusters) {
    if (!selected.empty()) {
      if (selected.count(s.id)) {
        s.visible = true;
        s.color.a = std::max(s.color.a, kSelectedOpacity);
      } else {
        s.color.a *= kOthersFactor;
      }
    }
    const auto e = state_.clusterEdits.find(s.id);
    if (e != state_.clusterEdits.end()) {
      if (e->second.color) s.color.r = e->second.color->r, s.color.g = e->second.color->g, s.color.b = e->second.color->b;
      if (e->second.opacity) s.color.a = *e->second.opacity;
      if (e->second.visible) s.visible = *e->second.visible;
    }
  }
  // With the connected split, the clicked objects of a selected cluster alone are shown.
  labelVisible_.clear();
  std::shared_ptr<const Classification> c = session_->classificationShared();
  if (c && c->labelled && c->split) {
    labelVisible_.assign(c->labelInfo.size() + 1, 1);
    std::set<uint16_t> labels;
    for (const ClickedVoxel& v : state_.selection)
      if (v.label > 0) labels.insert(v.label);
    if (!labels.empty())
      for (const LabelInfo& li : c->labelInfo)
        if (selected.count(li.cluster) && !labels.count(li.label)) labelVisible_[li.label] = 0;
  }
  // Holders (apart, or objects of the split) are drawn at the holder opacity, as in the automatic
  // picture, unless a click landed on one.
  holderStyles_.reset();
  if (c) {
    std::set<uint16_t> clicked;
    for (const ClickedVoxel& v : state_.selection)
      if (v.label > 0) clicked.insert(v.label);
    holderStyles_ = holderLabelStyles(*c, clicked);
  }
  lhTf_ = std::move(tf);
}

TransferFunction Viewer::currentFunction() const {
  switch (state_.tfMode) {
    case TfMode::Intensity1D: return state_.tf1D;
    case TfMode::Intensity2D: return state_.tf2D;
    case TfMode::Lh:
      if (lhTf_) return *lhTf_;
      return state_.tf1D;
  }
  return state_.tf1D;
}

RenderOptions Viewer::renderOptions() const {
  RenderOptions o;
  o.width = state_.viewWidth;
  o.height = state_.viewHeight;
  o.mode = state_.mode;
  o.shading = state_.shading;
  o.step = state_.step;
  o.background = {0.07f, 0.07f, 0.08f, 1.0f};
  return o;
}

void Viewer::submitFrame() {
  if (!session_ || submitted_ == generation_) return;
  RenderOptions o = renderOptions();
  TransferFunction tf = currentFunction();
  // Until the analysis is done the view differentiates on the fly: asking the session for its
  // gradient or LH values would wait for the analysis, and the frame loop never waits.
  if (!analysisDone()) {
    if (kindOf(tf) != TfKind::Intensity1D) tf = state_.tf1D;
    o.onTheFlyGradient = true;
  }
  session_->setTransferFunction(std::move(tf));
  RenderRequest r;
  r.inputs = session_->frameInputs(o);
  // The clicked objects alone of a selected cluster (the connected split): the others hidden; the
  // holders faint.
  const bool hiding = !labelVisible_.empty() && std::find(labelVisible_.begin(), labelVisible_.end(), 0) != labelVisible_.end();
  if (analysisDone() && state_.tfMode == TfMode::Lh && (hiding || holderStyles_)) {
    std::shared_ptr<const Classification> c = session_->classificationShared();
    if (c && c->labelled && c->labels.size() == static_cast<std::size_t>(session_->geometry().dims.count())) {
      auto styles = std::make_shared<LabelStyleTable>(holderStyles_.value_or(LabelStyleTable{}));
      styles->styles.resize(c->labelInfo.size() + 1);
      for (std::size_t l = 0; l < labelVisible_.size() && l < styles->styles.size(); ++l)
        styles->styles[l].visible = labelVisible_[l] != 0;
      r.inputs.labels = std::shared_ptr<const std::vector<uint16_t>>(c, &c->labels);
      r.inputs.labelStyles = std::move(styles);
    }
  }
  r.camera = state_.camera;
  r.options = o;
  r.generation = generation_;
  worker_->submit(std::move(r));
  submitted_ = generation_;
}

// ----------------------------------------------------------------------------------------------
// The frame loop's side

void Viewer::update() {
  const auto now = std::chrono::steady_clock::now();
  if (lastUpdate_.time_since_epoch().count() != 0) {
    timings_.frameGaps.push_back(std::chrono::duration<double, std::milli>(now - lastUpdate_).count());
    if (timings_.frameGaps.size() > 100000) timings_.frameGaps.erase(timings_.frameGaps.begin(), timings_.frameGaps.begin() + 50000);
  }
  lastUpdate_ = now;

  if (state_.reading && reading_.valid() && reading_.wait_for(std::chrono::seconds(0)) == std::future_status::ready) {
    state_.reading = false;
    try {
      installVolume(reading_.get(), readingPath_);
    } catch (const std::exception& e) {
      state_.error = e.what();
      state_.status = session_ ? "kept " + state_.volumePath : "no volume";
    }
  }
  static const bool profile = std::getenv("LHVIS_VIEW_PROFILE") != nullptr;
  auto tp = std::chrono::steady_clock::now();
  auto mark = [&](const char* what) {
    const auto t = std::chrono::steady_clock::now();
    const double ms = std::chrono::duration<double, std::milli>(t - tp).count();
    if (profile && ms > 5) std::fprintf(stderr, "  update: %s %.1f ms\n", what, ms);
    tp = t;
  };
  mark("read");
  if (session_ && state_.analysis == JobState::Running) {
    const JobState st = session_->pollAnalysis();
    state_.progress = session_->analysisProgress();
    if (st != JobState::Running) {
      state_.analysis = st;
      if (st == JobState::Failed) state_.error = session_->analysisError();
      if (st == JobState::Done) {
        refreshAnalysisImages();
        if (state_.classification.splitConnected || state_.classification.holdersApart) {
          session_->startLabelling();
          state_.labelling = true;
        }
        changedClusters();
        // The thin-layer hints, on the labels: those of the background labelling once it is done,
        // so that the window does not wait for them.
        hintPending_ = state_.analysisOptions.thinLayerHints && state_.analysisOptions.lh.thinLayers.empty();
        if (hintPending_ && !state_.labelling) applyPendingHint();
      }
    }
  }
  mark("analysis");
  if (session_ && state_.labelling) {
    const JobState st = session_->pollLabelling();
    if (st != JobState::Running) {
      state_.labelling = false;
      if (st == JobState::Failed) state_.error = session_->analysisError();
      resolveSelection();
      changedStyles();
      if (st == JobState::Done && hintPending_) applyPendingHint();
    }
  }
  mark("labelling");
  if (std::optional<RenderedFrame> f = worker_->poll()) {
    if (!f->error.empty()) {
      state_.error = f->error;
    } else {
      frame3D_.image = std::move(f->image);
      ++frame3D_.version;
      frame3DFull_ = f->full;
      ++timings_.framesRendered;
      if (!f->full) ++timings_.reducedFrames;
      if (f->full) timings_.lastFullFrameSeconds = f->seconds;
    }
    shownGeneration_ = f->generation;
    if (clickPending_ && f->generation >= clickGeneration_) {
      timings_.lastClickToFrame = std::chrono::duration<double, std::milli>(f->finished - clickTime_).count();
      clickPending_ = false;
    }
    if (clickFullPending_ && f->full && f->generation >= clickGeneration_) {
      timings_.lastClickToFullFrame = std::chrono::duration<double, std::milli>(f->finished - clickTime_).count();
      clickFullPending_ = false;
    }
  }
  mark("frame");
  if (analysisImages_.valid() && analysisImages_.wait_for(std::chrono::seconds(0)) == std::future_status::ready) {
    auto [image, gmax] = analysisImages_.get();
    histogram2DImage_.image = std::move(image);
    ++histogram2DImage_.version;
    gradientMax_ = gmax;
    if (state_.tf2D.name == "default") state_.tf2D = defaultTf2D(session_->range(), gradientMax_);
  }
  mark("analysis images");
  if (session_ && sliceDirty_) refreshSlices();
  mark("slices");
  if (session_ && lhDirty_) refreshLhImage();
  mark("lh image");
  if (clusteringPending_) {
    timings_.lastClusteringToUpdate = msSince(clusteringTime_);
    clusteringPending_ = false;
  }
  submitFrame();
  mark("submit");

  if (state_.reading) {
    state_.status = "reading " + readingPath_ + " ...";
  } else if (session_) {
    const Dims d = session_->geometry().dims;
    std::string s = fmt::format("{} ({}x{}x{})", fs::path(state_.volumePath).filename().string(), d.x, d.y, d.z);
    if (state_.analysis == JobState::Running) {
      const JobProgress& p = state_.progress;
      s += fmt::format(" - analysing: {} {:.0f}%", p.stage.empty() ? "starting" : p.stage,
                       p.total ? 100.0 * double(p.done) / double(p.total) : 0.0);
    } else if (state_.analysis == JobState::Cancelled) {
      s += " - analysis cancelled";
    } else if (state_.analysis == JobState::Failed) {
      s += " - analysis failed";
    } else if (const Classification* c = classification()) {
      s += fmt::format(" - {} clusters at bandwidth {:.3g}", c->clusters.size(), state_.classification.meanShift.bandwidth);
      if (state_.labelling) s += " - labelling objects ...";
    }
    state_.status = s;
  }
  // What the window shows, in short: a change means a redraw.
  const std::string signature =
      fmt::format("{}|{}|{}|{}|{}|{}|{}|{}|{}|{}|{}|{}", state_.status, state_.error, state_.message, frame3D_.version,
                  slices_[0].version, slices_[1].version, slices_[2].version, lhImage_.version, histogram2DImage_.version,
                  static_cast<int>(state_.analysis), state_.labelling, frame3DFull_);
  if (signature != drawnSignature_) {
    drawnSignature_ = signature;
    ++drawVersion_;
  }
}

// ----------------------------------------------------------------------------------------------
// Panel images

VoxelInfo Viewer::voxelInfo(int64_t x, int64_t y, int64_t z) const {
  VoxelInfo info;
  if (!session_) return info;
  const Geometry& g = session_->geometry();
  if (!g.dims.contains(x, y, z)) return info;
  info.inside = true;
  Session& s = const_cast<Session&>(*session_);
  info.value = s.volume().valueAt(x, y, z);
  if (!analysisDone()) return info;
  const AnalysisResult& a = s.analyze();
  const std::size_t i = static_cast<std::size_t>(g.dims.index(x, y, z));
  info.hasLh = true;
  info.low = a.lh.values[i].low;
  info.high = a.lh.values[i].high;
  std::shared_ptr<const Classification> c = s.classificationShared();
  if (!c) return info;
  const LhSample sample = c->options.mirrored ? a.lh.mirrored(static_cast<int64_t>(i)) : a.lh.values[i];
  info.cluster = c->voxelCluster[static_cast<std::size_t>(classifiedBin(*c, s.fullHistogram(c->options.mirrored), sample))];
  for (const auto& [from, into] : state_.merges)
    if (info.cluster == from) info.cluster = into;
  if (c->labelled) info.label = c->labels[i];
  if (info.cluster >= 0) info.clusterName = c->clusters[static_cast<std::size_t>(info.cluster)].name;
  return info;
}

int Viewer::clusterOfHistogramBin(int l, int h) const {
  const LhHistogram* full = shownHistogram();
  const Classification* c = classification();
  if (!full || !c || c->options.mirrored != state_.lhMirrored || l < 0 || h < 0 || l >= full->bins || h >= full->bins) return -1;
  const int dl = downsampledBin(l, full->bins, c->histogram.bins), dh = downsampledBin(h, full->bins, c->histogram.bins);
  int cl = c->result.binCluster[static_cast<std::size_t>(dh * c->histogram.bins + dl)];
  for (const auto& [from, into] : state_.merges)
    if (cl == from) cl = into;
  return cl;
}

}  // namespace lhvis::app

