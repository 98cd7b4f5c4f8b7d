#include "session/session.hpp"

#include "core/stopwatch.hpp"

#include <chrono>
#include <cmath>
#include <cstring>
#include <atomic>
#include <mutex>
#include <optional>
#include <thread>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/option_check.hpp"
#include "core/memory.hpp"
#include "io/volume_io.hpp"
#include "session/analysis_folder.hpp"
#include "session/frame_cache.hpp"
#include "session/visibility_probe.hpp"

namespace lhvis {
namespace fs = std::filesystem;

namespace {

bool sameOptions(const DerivativeOptions& a, const DerivativeOptions& b) {
  return a.kernel == b.kernel && a.sigma == b.sigma && a.effectiveRadius() == b.effectiveRadius() &&
         a.units == b.units && a.axisScale == b.axisScale;
}

bool sameOptions(const AnalysisOptions& a, const AnalysisOptions& b) {
  const LhOptions &x = a.lh, &y = b.lh;
  return sameOptions(x.derivatives, y.derivatives) && x.integrator == y.integrator && x.step == y.step &&
         x.maxLength == y.maxLength && x.gradientThreshold == y.gradientThreshold &&
         x.monotonicThreshold == y.monotonicThreshold && x.gradientRiseCriterion == y.gradientRiseCriterion &&
         x.gradientRiseThreshold == y.gradientRiseThreshold && x.secondDerivative == y.secondDerivative &&
         x.thresholdRange == y.thresholdRange && x.relativeGradientThreshold == y.relativeGradientThreshold &&
         x.tailGradientThreshold == y.tailGradientThreshold && x.tailRelativeThreshold == y.tailRelativeThreshold &&
         x.thinLayers == y.thinLayers &&
         a.lhBins == b.lhBins && a.histogramPercentile == b.histogramPercentile && a.tailFromNoise == b.tailFromNoise && a.despike == b.despike &&
         a.kernelFromSpread == b.kernelFromSpread;
}

bool sameOptions(const ClassificationOptions& a, const ClassificationOptions& b) { return a == b; }

// Forwards to the client's sink and keeps the latest state for polling.
class ProgressRecorder final : public ProgressSink {
 public:
  explicit ProgressRecorder(ProgressSink* forward) : forward_(forward) {}
  void beginStage(const std::string& name, uint64_t total) override {
    {
      std::lock_guard lock(mutex_);
      state_ = {name, 0, total};
    }
    if (forward_) forward_->beginStage(name, total);
  }
  void update(uint64_t done, uint64_t total) override {
    {
      std::lock_guard lock(mutex_);
      state_.done = done;
      state_.total = total;
    }
    if (forward_) forward_->update(done, total);
  }
  void endStage(bool completed) override {
    if (forward_) forward_->endStage(completed);
  }
  JobProgress state() const {
    std::lock_guard lock(mutex_);
    return state_;
  }

 private:
  ProgressSink* forward_;
  mutable std::mutex mutex_;
  JobProgress state_;
};

// The analysis on a thread of its own.
struct AnalysisJob {
  CancelToken cancel;
  std::unique_ptr<ProgressRecorder> progress;
  std::thread thread;
  std::mutex mutex;
  bool finished = false;
  std::optional<AnalysisResult> result;
  std::exception_ptr error;
  bool cancelled = false;

  bool isFinished() {
    std::lock_guard lock(mutex);
    return finished;
  }
};

// The per-voxel labelling on a thread of its own, on a copy of the classification.
struct LabelJob {
  CancelToken cancel;
  std::thread thread;
  std::atomic<bool> finished{false};
  std::shared_ptr<Classification> result;
  std::exception_ptr error;
  uint64_t classificationVersion = 0;
  double seconds = 0;
};


// The session loads f'' when something needs it (d2()), not with LH values and histograms that come
// from the cache.
AnalysisOptions lazyD2(AnalysisOptions o) {
  o.secondDerivativeWhenCached = false;
  return o;
}
}  // namespace

void validate(const BandwidthSweep& s) {
  const char* unit = "(fraction of the histogram side)";
  optcheck::real("BandwidthSweep.from", s.from, 0, 1, unit, true);
  optcheck::real("BandwidthSweep.to", s.to, s.from, 1, unit);
  optcheck::real("BandwidthSweep.by", s.by, 0, 1, unit, true);
  const double points = std::floor((s.to - s.from + 1e-9) / s.by) + 1;  // as sweepBandwidth counts them
  if (points > kMaxSweepPoints)
    throw OptionError("BandwidthSweep.by", fmt::format("{} from {} to {} are {:.0f} bandwidths; at most {} (take a larger step)",
                                                       s.by, s.from, s.to, std::floor((s.to - s.from) / s.by) + 1,
                                                       kMaxSweepPoints));
}

struct Session::Impl {
  SessionInput input;
  std::shared_ptr<const Volume> volume;
  Geometry geometry;
  ValueRange range;        // what the histograms span (histogramRange)
  ValueRange volumeRange;  // the volume's own
  std::shared_ptr<ArtifactStore> store;

  AnalysisOptions analysisOptions;
  ClassificationOptions classificationOptions;

  // The analysis: complete (analyzeVolume) or, from an analysis folder, the LH values alone; the
  // parts it lacks are filled on demand.
  std::shared_ptr<AnalysisResult> analysis;
  bool complete = false;
  std::string lhSource = "computed";
  // Derivatives computed without a whole analysis (for a trace).
  std::shared_ptr<GradientField> gradient;
  // The frames' normals where the analysis' kernel narrowed an axis (frameGradient), once.
  std::shared_ptr<const GradientField> shading;
  std::optional<FloatField> secondDerivative;
  std::optional<LhTracer> tracer;
  std::optional<AnalysedVolume> analysed;  // analysedVolume(volume, analysisOptions), once per options
  std::optional<LhHistogram> builtHistogram[2];  // standard, mirrored (when the analysis lacks them)

  std::shared_ptr<const Classification> classification;
  uint64_t classificationVersion = 0;  // bumped whenever the classification is dropped
  std::optional<LhTransferFunction> automaticTf;
  std::shared_ptr<const ProbeSamples> probe;  // of the analysis, for balanced visibility
  fs::path folder;  // the analysis folder it was opened from, while its analysis is the folder's
  std::optional<TransferFunction> userTf;  // set by hand; the automatic one otherwise
  uint64_t tfVersion = 0;                  // bumped whenever the function frames use may change

  // The function frames use, as handed to render threads (rebuilt when tfVersion moves on).
  std::shared_ptr<const TransferFunction> frameTf;
  uint64_t frameTfVersion = ~uint64_t{0};
  FrameCache frames;  // the session's own render() calls

  std::map<std::string, double> timings;
  std::map<std::string, double> peaks;  // peakResidentMiB() at the end of each stage
  std::map<std::string, bool> cacheHits;

  std::unique_ptr<AnalysisJob> job;
  std::string jobError;
  std::unique_ptr<LabelJob> labelJob;
  std::vector<std::string> hintNotes;  // applyThinLayerHints' notes for the current options

  ~Impl() {
    stopJob();
    stopLabelJob();
  }

  void stopLabelJob() {
    if (!labelJob) return;
    labelJob->cancel.cancel();
    if (labelJob->thread.joinable()) labelJob->thread.join();
    labelJob.reset();
  }

  void stopJob() {
    if (!job) return;
    job->cancel.cancel();
    if (job->thread.joinable()) job->thread.join();
    job.reset();
  }

  const Volume& loadVolume() {
    if (volume) return *volume;
    if (input.path.empty()) throw InputError("session", "no volume");
    if (!fs::exists(input.path)) throw InputError(input.path, "the input volume of this analysis is gone; it is needed here");
    ReadReport report;
    Stopwatch sw;
    volume = std::make_shared<const Volume>(readVolume(input.path, input.read, &report));
    timings["read"] = sw.seconds();
    peaks["read"] = lhvis::peakResidentMiB();
    if (input.format.empty()) input.format = report.format;
    return *volume;
  }

  void dropRendering() { frames.clear(); }
  void dropClassification() {
    classification.reset();
    ++classificationVersion;
    automaticTf.reset();
    if (!userTf) ++tfVersion;  // frames use the automatic function: prepare it again
  }
  void dropAnalysis() {
    analysis.reset();
    complete = false;
    gradient.reset();
    shading.reset();
    secondDerivative.reset();
    tracer.reset();
    builtHistogram[0].reset();
    builtHistogram[1].reset();
    probe.reset();
    folder.clear();  // the folder's files no longer describe the analysis
    dropClassification();
    dropRendering();
  }

  void install(AnalysisResult r) {
    for (const auto& [k, v] : r.timings) timings[k] = v;
    for (const auto& [k, v] : r.peakResidentMiB) peaks[k] = v;
    for (const auto& [k, v] : r.cacheHits) cacheHits[k] = v;
    lhSource = r.cacheHits["lh"] ? "the cache" : "computed";
    dropAnalysis();
    analysis = std::make_shared<AnalysisResult>(std::move(r));
    complete = true;
  }

  // The analysis refuses values its float gradients cannot hold (valueScaleProblem); here the
  // message names the file they came from.
  void checkValueScale(const Volume& v) const {
    if (auto problem = valueScaleProblem(v)) throw InputError(input.path.empty() ? "volume" : input.path, *problem);
  }

  // A background analysis is waited for before anything else touches the analysis or the store.
  void settle() {
    if (job) finishJob();
  }

  const AnalysisResult& analyze(const TaskContext& ctx) {
    settle();
    if (analysis && complete) return *analysis;
    const Volume& v = loadVolume();
    checkValueScale(v);
    AnalysisResult r = analyzeVolume(v, analysedInput(), lazyD2(analysisOptions), store.get(), ctx);
    install(std::move(r));
    return *analysis;
  }

  // Called once the job's thread has ended (or is known to have finished).
  JobState finishJob() {
    if (job->thread.joinable()) job->thread.join();
    JobState state = JobState::Done;
    if (job->cancelled) {
      state = JobState::Cancelled;
    } else if (job->error) {
      state = JobState::Failed;
      try {
        std::rethrow_exception(job->error);
      } catch (const std::exception& e) {
        jobError = e.what();
      }
    } else {
      install(std::move(*job->result));
    }
    job.reset();
    return state;
  }

  const GradientField& gradientField(const TaskContext& ctx) {
    settle();
    if (analysis && !analysis->gradient.samples.empty()) return analysis->gradient;
    if (!gradient) {
      bool hit = false;
      gradient = std::make_shared<GradientField>(gradientCached(analysedVolume(), tracing().derivatives, store.get(), ctx, &hit));
    }
    return *gradient;
  }

  // The gradient frames take for g, a field of the analysis' kernel (docs/quality.md, "Other slice
  // thicknesses"): g itself, except where that kernel is narrower on an axis than the kernel in
  // voxels (the matched kernel across thick slices, or --kernel-units mm). Across the slices it is
  // then nearly a central difference, whose normals show every slice as a ripple; frames take the
  // normals of the kernel in voxels (the thesis', smooth across the slices) with g's magnitudes,
  // so that the gradient weighting and the empty-space bricks stay what the classification saw.
  // 16 bytes a voxel more, built on the first frame that needs it.
  std::shared_ptr<const GradientField> frameGradient(std::shared_ptr<const GradientField> g, const TaskContext& ctx) {
    const std::optional<DerivativeOptions> smooth = shadingKernel(tracing().derivatives, geometry.spacing);
    if (!smooth) return g;
    if (!shading) {
      Stopwatch sw;
      bool hit = false;
      auto field = std::make_shared<GradientField>(gradientCached(analysedVolume(), *smooth, store.get(), ctx, &hit));
      for (std::size_t i = 0; i < field->samples.size(); ++i) field->samples[i].magnitude = g->samples[i].magnitude;
      timings["shading_gradient"] = sw.seconds();
      cacheHits["shading_gradient"] = hit;
      shading = std::move(field);
    }
    return shading;
  }

  const FloatField& d2(const TaskContext& ctx) {
    settle();
    if (analysis && analysis->lh.secondDerivative.size() == analysis->lh.values.size()) return analysis->lh.secondDerivative;
    if (!secondDerivative) {
      const GradientField& g = gradientField(ctx);
      Stopwatch sw;
      bool hit = false;
      secondDerivative = secondDerivativeCached(analysedVolume(), g, tracing(), store.get(), ctx, &hit);
      timings["second_derivative"] = sw.seconds();
      cacheHits["second_derivative"] = hit;
    }
    // An analysis from a folder gets the f'' it lacked (the mirrored LH values need it).
    if (analysis && analysis->lh.secondDerivative.empty()) {
      analysis->lh.secondDerivative = std::move(*secondDerivative);
      secondDerivative.reset();
      return analysis->lh.secondDerivative;
    }
    return *secondDerivative;
  }

  // The tracing options of the analysis (the kernel matched to the volume, the thresholds' range).
  const LhOptions& tracing() { return analysedInput().traced; }

  // What the analysis computes on, resolved once per options: the tracing options and the volume,
  // despiked where it has spikes (analysedVolume() below is that volume itself).
  const AnalysedVolume& analysedInput() {
    if (!analysed) analysed = lhvis::analysedVolume(loadVolume(), analysisOptions);
    return *analysed;
  }
  const Volume& analysedVolume() { return analysedInput().of(loadVolume()); }

  const LhTracer& lhTracer(const TaskContext& ctx) {
    if (!tracer) {
      const GradientField& g = gradientField(ctx);
      tracer.emplace(analysedVolume(), g, tracing(), ctx);
    }
    return *tracer;
  }

  // The analysis' LH values (a folder's, or a complete analysis).
  const AnalysisResult& lhValues(const TaskContext& ctx) {
    settle();
    if (analysis) return *analysis;
    return analyze(ctx);
  }

  int lhBins() {
    return analysisOptions.lhBins > 0 ? analysisOptions.lhBins : defaultLhBins(loadVolume());
  }

  const LhHistogram& histogram(bool mirrored, const TaskContext& ctx) {
    const AnalysisResult& a = lhValues(ctx);
    const LhHistogram& h = lhvis::fullHistogram(a, mirrored);
    if (h.bins > 0) return h;
    auto& cached = builtHistogram[mirrored ? 1 : 0];
    // With the faint tails the LH values alone cannot make the histograms (lh_histogram.hpp): an
    // analysis folder's histogram files are read instead, while the analysis is the folder's.
    if (!cached && analysisOptions.lh.tails() && !folder.empty()) {
      if (auto counts = readHistogramCounts(folder / (mirrored ? "lh_histogram_mirrored.nrrd" : "lh_histogram.nrrd"), lhBins())) {
        LhHistogram read = histogramShape(lhBins(), range);
        read.counts = std::move(*counts);
        cached = std::move(read);
      }
    }
    if (!cached) {
      if (mirrored) d2(ctx);
      // The faint tails count as homogeneous: their |g| and f come from the volume.
      TailValue tails;
      if (analysisOptions.lh.tails())
        tails = tailValue(analysedVolume(), gradientField(ctx), tracing());
      Stopwatch sw;
      cached = buildLhHistogram(analysis->lh, mirrored, lhBins(), range, ctx, tails);
      timings["histogram"] = sw.seconds();
      peaks["histogram"] = lhvis::peakResidentMiB();
    }
    return *cached;
  }

  const Classification& cluster(const TaskContext& ctx) {
    if (classification) return *classification;
    const LhHistogram& full = histogram(classificationOptions.mirrored, ctx);
    Stopwatch sw;
    Classification c = classifyHistogram(full, range.width(), classificationOptions);
    timings["mean_shift"] = sw.seconds();
    classification = std::make_shared<const Classification>(std::move(c));
    return *classification;
  }

  const Classification& labelled(const TaskContext& ctx) {
    cluster(ctx);
    if (classification->labelled) return *classification;
    const LhHistogram& full = histogram(classificationOptions.mirrored, ctx);
    if (classificationOptions.mirrored) d2(ctx);
    Stopwatch sw;
    // A new object: render threads may hold the unlabelled one.
    auto c = std::make_shared<Classification>(*classification);
    lhvis::labelVoxels(*c, analysis->lh, full, geometry.dims, ctx);
    timings["labels"] = sw.seconds();
    peaks["labels"] = lhvis::peakResidentMiB();
    classification = std::move(c);
    return *classification;
  }

  const LhTransferFunction& automatic(const TaskContext& ctx) {
    if (automaticTf) return *automaticTf;
    const Classification& c = cluster(ctx);
    if (c.options.visibilityExponent <= 0) {
      automaticTf = lhvis::automaticTransferFunction(c);
      return *automaticTf;
    }
    // Balanced visibility needs the voxels: the probe of the analysis, once per analysis.
    Stopwatch sw;
    const LhHistogram& full = histogram(c.options.mirrored, ctx);
    if (c.options.mirrored) d2(ctx);
    if (!probe) probe = std::make_shared<const ProbeSamples>(makeProbe(ctx));
    const double reference = probeGradientReference(*probe, GradientWeighting{}.percentile);
    const VisibilityProbe p = visibilityProbe(c, full, *probe, reference);
    automaticTf = lhvis::automaticTransferFunction(c, &p);
    timings["balance_visibility"] = sw.seconds();
    return *automaticTf;
  }

  // The probe's |g|: the analysis' gradient, else an analysis folder's gradient_magnitude.nrrd
  // (so that re-clustering a folder does not need its volume), else the volume's gradient.
  ProbeSamples makeProbe(const TaskContext& ctx) {
    if (analysis->gradient.samples.empty() && !folder.empty() && fs::exists(folder / "gradient_magnitude.nrrd")) {
      const Volume gm = readVolume(folder / "gradient_magnitude.nrrd");
      if (gm.dims() == analysis->lh.dims && gm.type() == VoxelType::Float32) {
        const float* m = gm.data<float>();
        return probeSamples(analysis->lh, [m](std::size_t i) { return m[i]; });
      }
    }
    return probeSamples(analysis->lh, gradientField(ctx));
  }

  const TransferFunction& currentTf(const TaskContext& ctx) {
    if (userTf) return *userTf;
    automatic(ctx);
    if (!automaticVariant || automaticVariantVersion != tfVersion) {
      automaticVariant = TransferFunction{*automaticTf};
      automaticVariantVersion = tfVersion;
    }
    return *automaticVariant;
  }
  std::optional<TransferFunction> automaticVariant;  // the automatic function as a TransferFunction
  uint64_t automaticVariantVersion = 0;
};

Session::Session(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Session::Session(Volume volume, SessionInput input, std::shared_ptr<ArtifactStore> store) : impl_(std::make_unique<Impl>()) {
  impl_->input = std::move(input);
  if (impl_->input.format.empty()) impl_->input.format = "memory";
  impl_->geometry = volume.geometry();
  impl_->volumeRange = volume.range();
  impl_->range = histogramRange(volume, impl_->analysisOptions);
  impl_->volume = std::make_shared<const Volume>(std::move(volume));
  impl_->store = std::move(store);
}

Session Session::open(const fs::path& path, const ReadOptions& read, std::shared_ptr<ArtifactStore> store,
                      const TaskContext& ctx) {
  Stopwatch sw;
  ReadReport report;
  Volume v = readVolume(path, read, &report, ctx);
  const double seconds = sw.seconds();
  Session s(std::move(v), SessionInput{path.string(), report.format, read}, std::move(store));
  s.impl_->timings["read"] = seconds;
  s.impl_->peaks["read"] = lhvis::peakResidentMiB();
  return s;
}

Session Session::openAnalysisFolder(const fs::path& dir, std::shared_ptr<ArtifactStore> store, const TaskContext& ctx) {
  if (!fs::is_directory(dir)) throw InputError(dir, "no such folder (give the output folder of lhvis analyze)");
  const AnalysisReport report = readAnalysisReport(dir / "report.json");
  auto impl = std::make_unique<Impl>();
  impl->input = SessionInput{report.inputPath, report.format, {}};
  impl->folder = dir;
  impl->store = std::move(store);
  impl->analysisOptions = report.analysis;
  impl->classificationOptions.histogramSize = report.histogramSize;
  impl->classificationOptions.mirrored = report.mirrored;
  impl->volumeRange = report.range;
  impl->range = report.histogramRange;
  if (fs::exists(dir / "lh.nrrd")) {
    const VectorVolume vv = readVectorVolume(dir / "lh.nrrd", 2);
    AnalysisResult r;
    r.derivatives = report.analysis.lh.derivatives;
    r.derivatives.axisScale = report.kernelAxisScale;
    r.tailThreshold = report.tailThresholdApplied;
    r.noise = report.noise;
    r.lh.dims = vv.geometry.dims;
    r.lh.values.resize(static_cast<std::size_t>(vv.geometry.dims.count()));
    std::memcpy(r.lh.values.data(), vv.data.data(), vv.data.size() * sizeof(float));
    impl->geometry = vv.geometry;
    impl->analysis = std::make_shared<AnalysisResult>(std::move(r));
    impl->lhSource = "lh.nrrd";
  } else {
    impl->analyze(ctx);
    impl->lhSource = impl->cacheHits["lh"] ? "the cache" : "a new trace (not in the cache)";
    impl->geometry = impl->volume->geometry();
  }
  return Session(std::move(impl));
}

Session::Session(Session&&) noexcept = default;
Session& Session::operator=(Session&&) noexcept = default;
Session::~Session() = default;

const SessionInput& Session::input() const { return impl_->input; }
const Geometry& Session::geometry() const { return impl_->geometry; }
ValueRange Session::range() const { return impl_->range; }
const Volume& Session::volume() { return impl_->loadVolume(); }

const AnalysisOptions& Session::analysisOptions() const { return impl_->analysisOptions; }

void Session::setAnalysisOptions(const AnalysisOptions& options) {
  validate(options);
  impl_->analysisOptions.thinLayerHints = options.thinLayerHints;  // read by applyThinLayerHints alone
  if (sameOptions(options, impl_->analysisOptions)) return;
  impl_->hintNotes.clear();
  impl_->stopJob();
  impl_->stopLabelJob();
  impl_->analysisOptions = options;
  impl_->analysed.reset();
  // The histograms' range follows the options (AnalysisOptions::histogramPercentile); a session
  // from an analysis folder without its volume reads it when it needs it.
  impl_->range = options.histogramPercentile > 0 ? histogramRange(impl_->loadVolume(), options) : impl_->volumeRange;
  impl_->dropAnalysis();
}

const AnalysisResult& Session::analyze(const TaskContext& ctx) { return impl_->analyze(ctx); }
bool Session::hasAnalysis() const { return impl_->analysis && impl_->complete; }
const std::string& Session::lhSource() const { return impl_->lhSource; }

void Session::startAnalysis(ProgressSink* progress) {
  Impl& m = *impl_;
  if (m.job || (m.analysis && m.complete)) return;
  m.loadVolume();
  m.checkValueScale(*m.volume);
  std::shared_ptr<const Volume> v = m.volume;
  const AnalysedVolume analysed = m.analysedInput();
  m.jobError.clear();
  m.job = std::make_unique<AnalysisJob>();
  AnalysisJob* job = m.job.get();
  job->progress = std::make_unique<ProgressRecorder>(progress);
  const AnalysisOptions options = lazyD2(m.analysisOptions);
  ArtifactStore* store = m.store.get();
  job->thread = std::thread([job, v, analysed, options, store] {
    std::optional<AnalysisResult> result;
    std::exception_ptr error;
    bool cancelled = false;
    try {
      result = analyzeVolume(*v, analysed, options, store, TaskContext{job->progress.get(), &job->cancel});
    } catch (const CancelledError&) {
      cancelled = true;
    } catch (...) {
      error = std::current_exception();
    }
    std::lock_guard lock(job->mutex);
    job->result = std::move(result);
    job->error = error;
    job->cancelled = cancelled;
    job->finished = true;
  });
}

JobState Session::pollAnalysis() {
  Impl& m = *impl_;
  if (!m.job) return JobState::Idle;
  if (!m.job->isFinished()) return JobState::Running;
  return m.finishJob();
}

JobProgress Session::analysisProgress() const {
  return impl_->job ? impl_->job->progress->state() : JobProgress{};
}

std::string Session::analysisError() const { return impl_->jobError; }

void Session::cancelAnalysis() { impl_->stopJob(); }

const GradientField& Session::gradient(const TaskContext& ctx) { return impl_->gradientField(ctx); }
const FloatField& Session::secondDerivative(const TaskContext& ctx) { return impl_->d2(ctx); }
const LhHistogram& Session::fullHistogram(bool mirrored, const TaskContext& ctx) { return impl_->histogram(mirrored, ctx); }
LhThresholds Session::lhThresholds() {
  return lhvis::lhThresholds(impl_->tracing(), impl_->loadVolume());
}

const ClassificationOptions& Session::classificationOptions() const { return impl_->classificationOptions; }

void Session::setClassificationOptions(const ClassificationOptions& options) {
  validate(options);
  if (sameOptions(options, impl_->classificationOptions)) return;
  impl_->stopLabelJob();
  impl_->classificationOptions = options;
  impl_->dropClassification();
}

const Classification& Session::cluster(const TaskContext& ctx) { return impl_->cluster(ctx); }

void Session::startLabelling() {
  Impl& m = *impl_;
  const Classification& c = m.cluster({});
  if (c.labelled || (m.labelJob && m.labelJob->classificationVersion == m.classificationVersion)) return;
  m.stopLabelJob();
  const LhHistogram& full = m.histogram(c.options.mirrored, {});
  if (c.options.mirrored) m.d2({});
  auto job = std::make_unique<LabelJob>();
  job->classificationVersion = m.classificationVersion;
  job->result = std::make_shared<Classification>(c);
  LabelJob* j = job.get();
  std::shared_ptr<const AnalysisResult> analysis = m.analysis;
  // The histogram lives in the analysis or in the session; a copy keeps the job independent.
  auto fullCopy = std::make_shared<const LhHistogram>(full);
  const Dims dims = m.geometry.dims;
  job->thread = std::thread([j, analysis, fullCopy, dims] {
    Stopwatch sw;
    try {
      lhvis::labelVoxels(*j->result, analysis->lh, *fullCopy, dims, TaskContext{nullptr, &j->cancel});
    } catch (...) {
      j->error = std::current_exception();
    }
    j->seconds = sw.seconds();
    j->finished.store(true);
  });
  m.labelJob = std::move(job);
}

JobState Session::pollLabelling() {
  Impl& m = *impl_;
  if (!m.labelJob) return JobState::Idle;
  if (!m.labelJob->finished.load()) return JobState::Running;
  m.labelJob->thread.join();
  std::unique_ptr<LabelJob> job = std::move(m.labelJob);
  if (job->classificationVersion != m.classificationVersion) return JobState::Cancelled;  // stale
  if (job->error) {
    try {
      std::rethrow_exception(job->error);
    } catch (const CancelledError&) {
      return JobState::Cancelled;
    } catch (const std::exception& e) {
      m.jobError = e.what();
      return JobState::Failed;
    }
  }
  m.classification = std::move(job->result);
  m.timings["labels"] = job->seconds;
  m.peaks["labels"] = lhvis::peakResidentMiB();
  return JobState::Done;
}

std::shared_ptr<const Classification> Session::classificationShared() const { return impl_->classification; }
std::shared_ptr<const AnalysisResult> Session::analysisShared() const {
  return impl_->complete ? impl_->analysis : nullptr;
}
std::shared_ptr<const Volume> Session::volumeShared() const { return impl_->volume; }
const Classification& Session::labelVoxels(const TaskContext& ctx) { return impl_->labelled(ctx); }
bool Session::hasClassification() const { return impl_->classification != nullptr; }

std::vector<ThinLayerHint> Session::thinLayerHints(const TaskContext& ctx) {
  if (thinLayerCandidates(impl_->cluster(ctx)).empty()) return {};
  const Classification& c = impl_->labelled(ctx);
  const GradientField& g = impl_->gradientField(ctx);
  return lhvis::thinLayerHints(c, boundaryEdgeWidths(c, impl_->loadVolume(), g, impl_->analysis->lh));
}

std::vector<std::string> Session::applyThinLayerHints(const TaskContext& ctx) {
  if (!impl_->analysisOptions.thinLayerHints || !impl_->analysisOptions.lh.thinLayers.empty()) return {};
  const std::vector<ThinLayerHint> hints = thinLayerHints(ctx);
  if (hints.empty()) return {};
  std::vector<std::string> notes;
  AnalysisOptions o = impl_->analysisOptions;
  for (const ThinLayerHint& h : hints) {
    notes.push_back(appliedThinLayerNote(*impl_->classification, h));
    o.lh.thinLayers.push_back(h.layer);
  }
  setAnalysisOptions(o);
  impl_->hintNotes = notes;
  return notes;
}

const std::vector<std::string>& Session::appliedThinLayerNotes() const { return impl_->hintNotes; }

LhTrace Session::traceVoxel(int64_t i, int64_t j, int64_t k, bool recordPaths, const TaskContext& ctx) {
  const Dims d = impl_->geometry.dims;
  if (!d.contains(i, j, k))
    throw InputError(fmt::format("voxel {} {} {}", i, j, k), fmt::format("outside the volume ({}x{}x{})", d.x, d.y, d.z));
  const FloatField& d2 = impl_->d2(ctx);
  LhTrace t = impl_->lhTracer(ctx).trace(i, j, k, recordPaths);
  t.secondDerivative = d2[static_cast<std::size_t>(d.index(i, j, k))];
  return t;
}

VoxelClass Session::classifyVoxel(int64_t i, int64_t j, int64_t k, bool recordPaths, const TaskContext& ctx) {
  const Dims d = impl_->geometry.dims;
  if (!d.contains(i, j, k))
    throw InputError(fmt::format("voxel {} {} {}", i, j, k), fmt::format("outside the volume ({}x{}x{})", d.x, d.y, d.z));
  const Classification& c = impl_->cluster(ctx);
  const LhHistogram& full = impl_->histogram(c.options.mirrored, ctx);
  const FloatField& d2 = impl_->d2(ctx);
  VoxelClass out;
  out.cluster = clusterOfVoxel(c, full, impl_->lhTracer(ctx), d2, i, j, k, &out.trace);
  if (!recordPaths) {
    out.trace.lowPath.clear();
    out.trace.highPath.clear();
  }
  out.trace.secondDerivative = d2[static_cast<std::size_t>(d.index(i, j, k))];
  return out;
}

std::vector<SweepPoint> Session::sweepBandwidth(const BandwidthSweep& sweep, const TaskContext& ctx) {
  validate(sweep);
  const LhHistogram& full = impl_->histogram(impl_->classificationOptions.mirrored, ctx);
  std::vector<SweepPoint> points;
  ClassificationOptions o = impl_->classificationOptions;
  o.stableBandwidth = false;  // the sweep sets the bandwidth itself
  uint64_t count = 0;
  for (double b = sweep.from; b <= sweep.to + 1e-9; b += sweep.by) ++count;
  // Up to kMaxSweepPoints mean shifts: a step each, so that the sweep can be cancelled.
  ProgressStage stage(ctx, "sweep", count);
  for (double b = sweep.from; b <= sweep.to + 1e-9; b += sweep.by) {
    o.meanShift.bandwidth = b;
    Stopwatch sw;
    const Classification c = classifyHistogram(full, impl_->range.width(), o);
    SweepPoint p{b, static_cast<int>(c.clusters.size()), 0, sw.seconds()};
    for (const ClusterInfo& ci : c.clusters) p.boundaries += ci.boundary;
    points.push_back(p);
    stage.advance(1);
  }
  stage.finish();
  return points;
}

const LhTransferFunction& Session::automaticTransferFunction(const TaskContext& ctx) { return impl_->automatic(ctx); }

void Session::setTransferFunction(TransferFunction tf) {
  impl_->userTf = std::move(tf);
  ++impl_->tfVersion;
}

void Session::useAutomaticTransferFunction() {
  if (!impl_->userTf) return;
  impl_->userTf.reset();
  ++impl_->tfVersion;
}

const TransferFunction& Session::transferFunction(const TaskContext& ctx) { return impl_->currentTf(ctx); }

FrameInputs Session::frameInputs(const RenderOptions& options, const TaskContext& ctx) {
  Impl& m = *impl_;
  m.currentTf(ctx);
  if (!m.frameTf || m.frameTfVersion != m.tfVersion) {
    m.frameTf = std::make_shared<const TransferFunction>(m.currentTf(ctx));
    m.frameTfVersion = m.tfVersion;
  }
  FrameInputs in;
  in.tf = m.frameTf;
  m.loadVolume();
  in.volume = m.volume;
  const TfKind kind = kindOf(*in.tf);
  // An LH function reads the LH values, and the analysis' gradient is there anyway; otherwise a
  // precomputed gradient costs one pass over the volume and makes every shaded sample cheaper.
  if (kind == TfKind::Lh) {
    m.analyze(ctx);
    in.lhKind = std::get<LhTransferFunction>(*in.tf).histogram;
    if (in.lhKind == LhHistogramKind::Mirrored) m.d2(ctx);
    // (On the fly the renderers difference the volume themselves: no shading field to build.)
    const std::shared_ptr<const GradientField> own(m.analysis, &m.analysis->gradient);
    in.gradient = options.onTheFlyGradient ? own : m.frameGradient(own, ctx);
    in.gradientStatistics = m.analysis->gradientStatistics;
    in.lh = std::shared_ptr<const LhField>(m.analysis, &m.analysis->lh);
    // The automatic picture fades holders (ClassificationOptions::holderOpacity) by a label style.
    const ClassificationOptions& co = m.classificationOptions;
    // Only where there is a holder: otherwise the labels would cost a texture and change nothing.
    if (!m.userTf && (co.splitConnected || co.holdersApart) && co.holderOpacity < 1) {
      m.labelled(ctx);
      const std::shared_ptr<const Classification> c = m.classification;
      if (std::optional<LabelStyleTable> table = holderLabelStyles(*c)) {
        in.labels = std::shared_ptr<const std::vector<uint16_t>>(c, &c->labels);
        in.labelStyles = std::make_shared<const LabelStyleTable>(std::move(*table));
      }
    }
  } else if ((options.shading || kind != TfKind::Intensity1D) && !options.onTheFlyGradient) {
    const GradientField& g = m.gradientField(ctx);
    const bool analysed = m.analysis && &g == &m.analysis->gradient;
    in.gradient = m.frameGradient(analysed ? std::shared_ptr<const GradientField>(m.analysis, &g)
                                           : std::shared_ptr<const GradientField>(m.gradient),
                                  ctx);
    if (analysed) in.gradientStatistics = m.analysis->gradientStatistics;
  }
  return in;
}

RenderResult Session::render(const OrbitCamera& camera, const RenderOptions& options, const TaskContext& ctx) {
  return impl_->frames.render(frameInputs(options, ctx), camera, options);
}

const std::map<std::string, double>& Session::timings() const { return impl_->timings; }
const std::map<std::string, bool>& Session::cacheHits() const { return impl_->cacheHits; }
const std::map<std::string, double>& Session::peakResidentMiB() const { return impl_->peaks; }

void Session::writeAnalysisFolder(const fs::path& dir, const TaskContext& ctx) {
  writeAnalysisFolder(dir, AnalysisOutputs::all(), ctx);
}

void Session::writeAnalysisFolder(const fs::path& dir, const AnalysisOutputs& outputs, const TaskContext& ctx) {
  Impl& m = *impl_;
  const AnalysisResult& r = m.analyze(ctx);
  // A label per voxel only when a file shows it; the report and tf.json need the clusters alone.
  const Classification& c = outputs.needsLabels() ? m.labelled(ctx) : m.cluster(ctx);
  const LhTransferFunction& tf = m.automatic(ctx);
  const Volume& v = m.loadVolume();
  Stopwatch sw;
  FileTimings files;
  {
    // report.json goes first and comes back last, naming every file: a folder that has one is complete.
    removeAnalysisReport(dir);
    removeUnselectedOutputs(dir, outputs);
    ProgressStage writing(ctx, "write", analysisWriteSteps(v.geometry(), r, outputs));
    writeAnalysisOutputs(dir, v.geometry(), r, m.input.path, outputs, &writing, &files);
    writeClassificationOutputs(dir, v.geometry(), lhvis::fullHistogram(r, c.options.mirrored), c, tf, m.input.path, outputs,
                               &writing, &files);
    writing.finish();
  }
  m.timings["write"] = sw.seconds();
  m.peaks["write"] = lhvis::peakResidentMiB();
  // The thin layers the hints set (applyThinLayerHints), beside the options' thin_layers.
  nlohmann::ordered_json extra;
  if (!m.hintNotes.empty()) extra["thin_layer_hints_applied"] = m.hintNotes;
  writeReport(dir / "report.json", m.input.path, m.input.format, volumeSummary(v, m.analysisOptions), m.analysisOptions, r, c.options, c.histogram.bins,
              m.timings, files, outputs, m.peaks, m.hintNotes.empty() ? nullptr : &extra);
}

void Session::writeClassificationFiles(const fs::path& dir, const TaskContext& ctx) {
  Impl& m = *impl_;
  const Classification& c = m.labelled(ctx);
  const LhHistogram& full = m.histogram(c.options.mirrored, ctx);
  const LhTransferFunction& tf = m.automatic(ctx);
  // The report lists these files only while they are the ones it describes: not while they are
  // being replaced (an interrupted re-clustering leaves a mix of old and new).
  std::vector<std::string> names;
  for (AnalysisOutput o : {AnalysisOutput::Labels, AnalysisOutput::Clusters, AnalysisOutput::Tf})
    for (const std::string& f : analysisOutputFiles(o)) names.push_back(f);
  updateReportFiles(dir, names, {});
  FileTimings written;
  writeClassificationOutputs(dir, m.geometry, full, c, tf, m.input.path, AnalysisOutputs{}, nullptr, &written);
  std::vector<std::string> added;
  for (const auto& [name, seconds] : written) added.push_back(name);
  updateReportFiles(dir, {}, added);
}

}  // namespace lhvis
