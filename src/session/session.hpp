#pragma once
// The session: the one library object that knows the order of the pipeline (thesis figure 4.1)
// and what each change invalidates:
//
//   volume -> analysis (derivatives, f'', LH values, histograms; each from the cache when there)
//          -> classification (mean shift on the downsampled histogram; per-voxel labels on demand)
//          -> transfer function (the automatic LH one of the classification, or one set by hand)
//          -> frame (the CPU ray caster)
//
// New analysis options drop the analysis and everything after it; new classification options
// re-cluster without tracing again; a new transfer function re-renders without re-clustering.
// Every stage runs when something asks for its result, so `lhvis render --tf FILE` with a 1D
// function never traces, and `lhvis cluster` never re-reads the volume when lh.nrrd is there.
//
// The command line, the viewer and the Python module are clients of this class; none of them
// orders stages itself. A Session is used from one thread; the analysis can run on a background
// thread of its own (startAnalysis), whose result the owning thread installs when it polls.
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "analysis/classification.hpp"
#include "analysis/pipeline.hpp"
#include "analysis/thin_layer_hints.hpp"
#include "core/artifact_store.hpp"
#include "core/progress.hpp"
#include "io/volume_io.hpp"
#include "render/renderer.hpp"
#include "session/frame_cache.hpp"
#include "tf/transfer_function.hpp"
#include "tf/visibility_balance.hpp"

namespace lhvis {

// Where a session's volume comes from.
struct SessionInput {
  std::string path;    // as the user gave it; empty for a volume made in memory
  std::string format;  // the reader's name for it ("NRRD", "DICOM series", ...; "memory")
  ReadOptions read;    // how to read it again (a session from an analysis folder reads it on demand)
};

// The label styles that draw holders faint (ClassificationOptions::holderOpacity): every holder
// label of a labelled classification (the holders apart, or objects of the split) at the holder
// opacity, except the labels in shown; nullopt when there is none to fade. The automatic picture
// (Session::frameInputs) and the viewer use it.
std::optional<LabelStyleTable> holderLabelStyles(const Classification& c, const std::set<uint16_t>& shown = {});

enum class JobState { Idle, Running, Done, Failed, Cancelled };

// A snapshot of a background job's progress.
struct JobProgress {
  std::string stage;  // the stage running now ("derivatives", "lh", ...), empty before the first
  uint64_t done = 0, total = 0;
};

// A bandwidth sweep (thesis 5.1: the result depends mainly on this one parameter): bandwidths
// from, from + by, ... up to to (fractions of the histogram side).
struct BandwidthSweep {
  double from = 0.05, to = 0.5, by = 0.025;
};
struct SweepPoint {
  double bandwidth = 0;
  int clusters = 0, boundaries = 0;
  double seconds = 0;  // mean shift and the cluster description
};
// Throws OptionError("BandwidthSweep", ...) unless 0 < from <= to <= 1, by > 0 and the sweep has
// at most kMaxSweepPoints points.
inline constexpr int kMaxSweepPoints = 1000;
void validate(const BandwidthSweep& sweep);

// The one click (thesis 4.4.5): the cluster of a voxel, and its trace.
struct VoxelClass {
  int cluster = -1;  // the cluster id in the classification, -1 when mean shift reaches none
  LhTrace trace;     // L, H, f'' and (when asked) both paths
};

// The automatic LH transfer function of a classification (thesis 4.4.5): every cluster in the
// colour and with the name the classification gave it, boundaries visible. With
// ClassificationOptions::visibilityExponent and a probe of the voxels, the boundaries' opacities
// are balanced (balanceVisibility); without a probe they stay those of makeAutomaticLhTf.
LhTransferFunction automaticTransferFunction(const Classification& c, const VisibilityProbe* probe = nullptr);

struct AnalysisOutputs;  // session/analysis_folder.hpp

class Session {
 public:
  // A session over a volume in memory. store (may be null: no cache) keeps derived arrays between
  // runs and may be shared between sessions.
  explicit Session(Volume volume, SessionInput input = {}, std::shared_ptr<ArtifactStore> store = nullptr);
  // Reads the volume (readVolume). Throws InputError naming the file.
  static Session open(const std::filesystem::path& path, const ReadOptions& read = {},
                      std::shared_ptr<ArtifactStore> store = nullptr, const TaskContext& ctx = {});
  // An analysis folder written by writeAnalysisFolder (`lhvis analyze`): the analysis and
  // classification options of its report.json, the LH values of its lh.nrrd (or, without one,
  // from the cache or a new trace of the input volume). The input volume is read when something
  // needs it (f'' for the mirrored histogram, tracing, rendering). Throws InputError naming the
  // file when the folder, its report or its LH values are missing or bad.
  static Session openAnalysisFolder(const std::filesystem::path& dir, std::shared_ptr<ArtifactStore> store = nullptr,
                                    const TaskContext& ctx = {});

  Session(Session&&) noexcept;
  Session& operator=(Session&&) noexcept;
  ~Session();  // cancels and joins a background analysis

  // --- the volume
  const SessionInput& input() const;
  const Geometry& geometry() const;
  ValueRange range() const;  // the value range the histograms span
  // The volume, read from input().path first when the session does not hold it yet. Throws
  // InputError when it cannot be read.
  const Volume& volume();

  // --- analysis
  const AnalysisOptions& analysisOptions() const;
  // Validates (OptionError naming the field); when the options differ from the current ones the
  // analysis, the classification and the automatic transfer function are dropped.
  void setAnalysisOptions(const AnalysisOptions& options);
  // Runs the analysis (each array from the cache when there) unless it is done; a background
  // analysis that is running is waited for. Throws CancelledError when ctx's token is set.
  const AnalysisResult& analyze(const TaskContext& ctx = {});
  bool hasAnalysis() const;
  // Where the LH values came from: "computed", "the cache" or "lh.nrrd".
  const std::string& lhSource() const;

  // The analysis on a background thread, with progress sent to progress (may be null; called
  // from that thread) and kept for analysisProgress. Nothing happens when it is done already.
  void startAnalysis(ProgressSink* progress = nullptr);
  // Running until the job ends; then installs its result (Done), or reports Failed (its error in
  // analysisError) or Cancelled. Idle when no job was started since the last install.
  JobState pollAnalysis();
  JobProgress analysisProgress() const;
  std::string analysisError() const;
  // Cancels a running job and waits for it to end; its result is discarded even when it had
  // finished (nothing half-done reaches the cache either way).
  void cancelAnalysis();

  // The derivatives alone (the analysis' when there, else from the cache or computed): what one
  // trace needs. The full-resolution LH histogram of the standard or mirrored values.
  const GradientField& gradient(const TaskContext& ctx = {});
  const FloatField& secondDerivative(const TaskContext& ctx = {});
  const LhHistogram& fullHistogram(bool mirrored, const TaskContext& ctx = {});
  // The tracing thresholds in the data's units (for reports).
  LhThresholds lhThresholds();

  // --- classification
  const ClassificationOptions& classificationOptions() const;
  // Validates (OptionError naming the field); new options drop the classification (re-clustered
  // on demand, without tracing again) and the automatic transfer function.
  void setClassificationOptions(const ClassificationOptions& options);
  // Mean shift on the histogram, the clusters described; no voxel labels (all a transfer
  // function needs). Runs the analysis first when needed.
  const Classification& cluster(const TaskContext& ctx = {});
  // The same with a label for every voxel (and the connected split when the options ask for it).
  const Classification& labelVoxels(const TaskContext& ctx = {});
  bool hasClassification() const;
  // The thin layers the classification points at (analysis/thin_layer_hints.hpp: a boundary that
  // runs past a material's value, wider than that material's own boundaries), labelling the voxels
  // first (labelVoxels) and measuring each boundary's edge width on the volume's values, the
  // analysis' gradient and LH values. A hint changes nothing; applyThinLayerHints applies them.
  // Without labelling where no boundary could give one (thinLayerCandidates).
  std::vector<ThinLayerHint> thinLayerHints(const TaskContext& ctx = {});
  // Where AnalysisOptions::thinLayerHints is on and no thin layer is set: the hints of the
  // classification as the options are now, each hint's layer set as the analysis' thin layers
  // (setAnalysisOptions: the next analysis traces with them) and a note for each
  // (appliedThinLayerNote), which writeAnalysisFolder's report.json keeps. Returns the notes;
  // none: nothing changed. Once applied, the options have thin layers, so a second call does
  // nothing; setAnalysisOptions with other options forgets the notes.
  std::vector<std::string> applyThinLayerHints(const TaskContext& ctx = {});
  // The notes of the hints applied to the current options (applyThinLayerHints).
  const std::vector<std::string>& appliedThinLayerNotes() const;
  // labelVoxels on a background thread (the viewer's connected split): the classification as it
  // is now is labelled on a copy; pollLabelling installs the labels when they are done and still
  // belong to the current classification (Done), drops them otherwise (Cancelled). New
  // classification options cancel a running labelling.
  void startLabelling();
  JobState pollLabelling();
  // The complete analysis and the volume, owned jointly (for work on other threads), or null.
  std::shared_ptr<const AnalysisResult> analysisShared() const;
  std::shared_ptr<const Volume> volumeShared() const;
  // The current classification, owned jointly (a render thread may keep its labels), or null.
  std::shared_ptr<const Classification> classificationShared() const;

  // One voxel traced, with both paths when recordPaths, and f'' at the voxel. Throws InputError
  // when (i, j, k) lies outside the volume.
  LhTrace traceVoxel(int64_t i, int64_t j, int64_t k, bool recordPaths = true, const TaskContext& ctx = {});
  // The one click: trace the voxel, find its bin, follow mean shift to its cluster.
  VoxelClass classifyVoxel(int64_t i, int64_t j, int64_t k, bool recordPaths = false, const TaskContext& ctx = {});

  // The cluster counts of a bandwidth sweep with the other classification options as set.
  std::vector<SweepPoint> sweepBandwidth(const BandwidthSweep& sweep, const TaskContext& ctx = {});

  // --- transfer functions
  // The automatic LH function of cluster().
  const LhTransferFunction& automaticTransferFunction(const TaskContext& ctx = {});
  // The function frames are rendered with: the automatic one until another is set.
  void setTransferFunction(TransferFunction tf);
  void useAutomaticTransferFunction();
  const TransferFunction& transferFunction(const TaskContext& ctx = {});

  // --- frames
  // One frame with the current transfer function. An LH function runs the analysis (for the LH
  // values); shading and the 2D function use the analysis' gradient, else the gradient alone.
  // Throws what render() and prepareTransferFunction() throw.
  RenderResult render(const OrbitCamera& camera, const RenderOptions& options, const TaskContext& ctx = {});
  // What render() draws from, for a render thread of the caller's (with a FrameCache of its own):
  // the current function and the fields it needs, each owned jointly, so they stay valid while
  // the session goes on. Runs the analysis when an LH function needs it.
  FrameInputs frameInputs(const RenderOptions& options, const TaskContext& ctx = {});

  // --- reports and files
  // Seconds per stage so far: read, derivatives, second_derivative, lh, histogram, mean_shift,
  // labels, write.
  const std::map<std::string, double>& timings() const;
  const std::map<std::string, bool>& cacheHits() const;
  // The process' peak resident memory (MiB) at the end of each stage that ran, by stage name.
  const std::map<std::string, double>& peakResidentMiB() const;
  // What `lhvis analyze` writes into dir (the folder must exist): the selected outputs (all by
  // default: the analysis outputs and the classification's files, labelling the voxels first when
  // a file needs the labels) and report.json, each file atomically; the files of outputs not
  // selected are removed when an earlier run left them. Throws InputError when a file cannot be
  // written, CancelledError when ctx's token is set.
  void writeAnalysisFolder(const std::filesystem::path& dir, const AnalysisOutputs& outputs, const TaskContext& ctx = {});
  // All outputs.
  void writeAnalysisFolder(const std::filesystem::path& dir, const TaskContext& ctx = {});
  // The classification's files alone (what `lhvis cluster` rewrites): clusters.json, labels.nrrd,
  // labels.seg.nrrd, labels.ctbl, lh_clusters.png, tf.json.
  void writeClassificationFiles(const std::filesystem::path& dir, const TaskContext& ctx = {});

 private:
  struct Impl;
  explicit Session(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace lhvis
