#pragma once
// The viewer's logic, without a window: the state every panel draws, the commands that change it,
// and the background work (reading, analysis, labelling, 3D frames) that never blocks a frame.
// The GUI (app/gui) draws this state and turns mouse and keyboard into commands; the script
// player issues the same commands from a file. Tests drive it directly.
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <future>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "analysis/intensity_histogram.hpp"
#include "app/commands.hpp"
#include "app/render_worker.hpp"
#include "session/session.hpp"

namespace lhvis::app {

// One click of the selection: the voxel, and what it selected when it was last resolved.
struct ClickedVoxel {
  int64_t x = 0, y = 0, z = 0;
  int cluster = -1;    // in the current classification; -1: none (inside a material, or no cluster)
  uint16_t label = 0;  // its object's label with the connected split (0: not known yet)
};

// Edits of the automatic LH function by cluster id (valid for the classification they were made
// on; a new clustering starts them afresh, the selection is resolved again from its voxels).
struct ClusterEdit {
  std::optional<Color4> color;  // alpha unused
  std::optional<float> opacity;
  std::optional<bool> visible;
};

struct ViewerState {
  std::string volumePath;
  std::string status;   // one line for the status bar
  std::string error;    // the last error, shown until the next command succeeds
  std::string message;  // the last click's explanation ("inside a homogeneous material ...")
  // The last click's thin layer to suggest (materialBetween of its L and H): the value the
  // Classify tab's field starts at; none: the clicked voxel's own value.
  std::optional<double> thinLayerSuggestion;

  // The volume and its analysis.
  bool reading = false;
  JobState analysis = JobState::Idle;
  JobProgress progress;
  bool labelling = false;

  ClassificationOptions classification;
  AnalysisOptions analysisOptions;

  // The 3D view.
  OrbitCamera camera;
  CompositingMode mode = CompositingMode::FrontToBack;
  bool shading = true;
  double step = 0.5;
  int viewWidth = 640, viewHeight = 480;  // the 3D panel in pixels

  // The slice views.
  int64_t slice[3] = {0, 0, 0};  // x (sagittal), y (coronal), z (axial)
  double windowWidth = 1, windowLevel = 0;
  float overlayOpacity = 0.5f;
  bool lhMirrored = false;  // the histogram panel shows the mirrored LH histogram

  // Transfer functions.
  TfMode tfMode = TfMode::Lh;
  TransferFunction1D tf1D;
  TransferFunction2D tf2D;
  std::optional<LhTransferFunction> lhFromFile;  // an LH function loaded from a file replaces the automatic one
  std::map<int, ClusterEdit> clusterEdits;
  std::vector<std::pair<int, int>> merges;  // (from, into), applied in order
  int dilation = 3;
  bool gradientWeighting = true;

  // The one click.
  std::vector<ClickedVoxel> selection;

  int windowWidthPx = 1280, windowHeightPx = 800;
  bool quit = false;
};

// What the panels show, each with a version that changes when it does (the GUI uploads a texture
// only then).
struct PanelImage {
  Image8 image;  // RGBA
  uint64_t version = 0;
};

// Interface timings, for the state file and the viewer benchmark (milliseconds).
struct ViewerTimings {
  std::vector<double> frameGaps;      // between successive update() calls (the GUI's frames)
  double lastClickToFrame = -1;       // a click to the first 3D frame that shows it
  double lastClickToFullFrame = -1;   // ... at full resolution
  double lastClusteringToUpdate = -1; // a clustering change to the updated histogram and slices
  double lastFullFrameSeconds = -1;   // the last full-resolution render alone
  int framesRendered = 0, reducedFrames = 0;
};

// Hover information for a voxel.
struct VoxelInfo {
  bool inside = false;
  double value = 0;
  bool hasLh = false;
  float low = 0, high = 0;
  int cluster = -1;
  uint16_t label = 0;
  std::string clusterName;
};

class Viewer {
 public:
  // backend: the 3D frames' renderer other than the CPU's (RenderWorker, FrameBackend); empty: the CPU.
  explicit Viewer(std::shared_ptr<ArtifactStore> store = nullptr, FrameBackendFactory backend = {});
  ~Viewer();
  Viewer(const Viewer&) = delete;
  Viewer& operator=(const Viewer&) = delete;

  // Applies a command between frames. Throws InputError (bad file, bad value: OptionError naming
  // the field), ScriptError (a command the state cannot take); the state stays as it was. Wait,
  // Screenshot and Quit are the player's and the GUI's business: apply accepts and ignores them.
  void apply(const Command& c);
  // Once per frame (the GUI thread): installs finished background work (the volume read, the
  // analysis, the labelling, 3D frames), refreshes the panel images that changed and submits a
  // 3D frame when what it shows changed.
  void update();

  const ViewerState& state() const { return state_; }
  // What renders the 3D frames (RenderWorker::backendDescription): "CPU", "GPU: ...", or the CPU
  // with the reason the GPU could not be used.
  std::string rendererDescription() const { return worker_ ? worker_->backendDescription() : std::string(); }
  // An error from outside apply (the GUI's own), shown like the viewer's.
  void reportError(std::string message) {
    state_.error = std::move(message);
    ++drawVersion_;
  }
  // Changes whenever anything the window shows may have changed (a command, a new image, the
  // status line, the progress): the GUI redraws only then, or on input.
  uint64_t drawVersion() const { return drawVersion_; }
  // The volume once it is read (the slice views work from then on), else null.
  const Volume* volume() const;
  bool analysisDone() const;
  // Something the current state needs is still coming: the read, the analysis, a labelling, or a
  // full-resolution 3D frame of the current state.
  bool busy() const;
  // What a `wait` waits for: the read, the analysis and a pending labelling are done (or failed).
  bool settled() const;

  const PanelImage& frame3D() const { return frame3D_; }
  bool frame3DFull() const { return frame3DFull_; }
  const PanelImage& slice(SliceAxis axis) const { return slices_[static_cast<int>(axis)]; }
  const PanelImage& lhHistogram() const { return lhImage_; }
  const PanelImage& histogram2D() const { return histogram2DImage_; }
  const IntensityHistogram& intensityHistogram() const { return intensityHistogram_; }
  double gradientMax() const { return gradientMax_; }
  // The LH function the 3D view uses in LH mode (the automatic one with edits and selection), and
  // the current classification (null before the analysis).
  const LhTransferFunction* lhTransferFunction() const;
  const Classification* classification() const;
  std::set<int> selectedClusters() const;
  // The full-resolution LH histogram the histogram panel shows (null before the analysis).
  const LhHistogram* shownHistogram() const;

  VoxelInfo voxelInfo(int64_t x, int64_t y, int64_t z) const;
  // The cluster of a histogram bin of shownHistogram() (full resolution), -1 for none.
  int clusterOfHistogramBin(int l, int h) const;

  nlohmann::ordered_json stateJson() const;
  const ViewerTimings& timings() const { return timings_; }

  // The GUI tells the viewer about the user's camera drags, so a drag renders progressively.
  void setViewSize(int width, int height);

 private:
  void open(const std::string& path);
  void installVolume(Volume v, const std::string& path);
  void click(const cmd::Click& c);
  void resolveSelection();
  void setClassification(const ClassificationOptions& o);
  // New analysis options (the thin layers): the session analyses again, from its cache where the
  // derivatives are there; the selection is resolved again from its voxels when it is done.
  void setAnalysis(const AnalysisOptions& o);
  void addThinLayer(const cmd::ThinLayer& t);
  // The thin-layer hints of the analysis just done (Session::applyThinLayerHints): where one
  // applies, the analysis again with its layer and a message.
  void applyPendingHint();
  // A boundary that could hide a thin layer, with its and its sides' edge widths measured
  // (thinLayerCandidates; the hints' test is passesWidthTest), where the voxels are labelled.
  std::optional<ThinLayerHint> measuredCandidate(int cluster);
  void changed3D();         // the 3D frame must be redrawn
  void changedStyles();     // the LH function (colours, visibility, selection) changed
  void changedClusters();   // a new classification
  void rebuildLhFunction();
  void refreshSlices();
  void refreshLhImage();
  void refreshAnalysisImages();
  void submitFrame();
  void saveSession(const std::filesystem::path& path) const;
  void loadSession(const std::filesystem::path& path);
  void applySessionState(ViewerState s);
  RenderOptions renderOptions() const;
  TransferFunction currentFunction() const;

  std::shared_ptr<ArtifactStore> store_;
  ViewerState state_;
  std::optional<Session> session_;
  std::future<Volume> reading_;
  std::future<std::pair<Image8, double>> analysisImages_;  // the 2D histogram and max |g|
  std::string readingPath_;
  FrameBackendFactory backend_;
  std::unique_ptr<RenderWorker> worker_;
  std::optional<ViewerState> pendingSession_;  // a loaded session waiting for its volume
  bool keepEdits_ = false;                      // the next clustering keeps the edits (a loaded session)
  bool hintPending_ = false;                    // the thin-layer hints to check once the labels are there

  std::optional<LhTransferFunction> lhTf_;  // the automatic function with edits and selection
  std::vector<uint8_t> labelVisible_;       // per label value (with the split): shown or hidden
  std::optional<LabelStyleTable> holderStyles_;  // the holders drawn faint (holderLabelStyles); none: no holder

  PanelImage frame3D_, slices_[3], lhImage_, histogram2DImage_;
  bool frame3DFull_ = false;
  IntensityHistogram intensityHistogram_;
  double gradientMax_ = 1;

  uint64_t generation_ = 0, submitted_ = 0, shownGeneration_ = 0;
  unsigned sliceDirty_ = 7u;  // one bit per slice view (bit = SliceAxis value)
  bool lhDirty_ = true;
  std::chrono::steady_clock::time_point lastUpdate_{}, clickTime_{}, clusteringTime_{};
  uint64_t clickGeneration_ = 0;
  bool clickPending_ = false, clickFullPending_ = false, clusteringPending_ = false;
  ViewerTimings timings_;
  uint64_t drawVersion_ = 0;
  std::string drawnSignature_;
};

}  // namespace lhvis::app
