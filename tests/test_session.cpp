// The session layer on its own: the whole chain from a file to a classified picture through the
// library alone (this binary links lhvis_core, no command-line code), what each change
// invalidates, the one click, the background analysis, analysis folders read back, and option
// errors that name their field.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <mutex>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "core/error.hpp"
#include "core/phantom.hpp"
#include "io/png.hpp"
#include "io/volume_io.hpp"
#include "io/writers.hpp"
#include "session/analysis_folder.hpp"
#include "session/session.hpp"
#include "support.hpp"
#include "tf/tf_json.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

// The nested phantom exactly as `lhvis phantom --kind nested --size 64` writes it.
fs::path writeNested(const test::TempDir& tmp) {
  const fs::path p = tmp / "nested.nrrd";
  writeVolume(p, makePhantom(PhantomOptions{}));
  return p;
}

// The library alone gives the command line's files, byte for byte (the large NRRDs value for value): the same baseline manifest
// (recorded with the program before the session layer) as test_cli_outputs.cpp.
TEST(Session, TheWholeChainThroughTheLibraryGivesTheCommandLinesFiles) {
  test::TempDir tmp;
  Session s = Session::open(writeNested(tmp));
  const fs::path dir = tmp / "a";
  fs::create_directories(dir);
  s.writeAnalysisFolder(dir);
  const auto want = test::readManifest(test::sourceDir() / "tests" / "golden" / "cli_outputs" / "nested.sha256");
  ASSERT_FALSE(want.empty());
  for (const char* f : {"clusters.json", "tf.json", "labels.nrrd", "labels.ctbl", "lh_clusters.png", "lh.nrrd",
                        "gradient_magnitude.nrrd", "lh_histogram.nrrd", "lh_histogram_mirrored.nrrd"})
    EXPECT_EQ(std::string_view(f).ends_with(".nrrd") && std::string_view(f).find("histogram") == std::string_view::npos
                  ? test::nrrdValueHash(dir / f)
                  : test::sha256(dir / f),
              want.at(std::string("analyze/") + f))
        << f;
  // `lhvis render --tf auto --size 96x96 --azimuth 30 --elevation 20`.
  OrbitCamera cam;
  cam.azimuthDeg = 30;
  cam.elevationDeg = 20;
  RenderOptions ro;
  ro.width = ro.height = 96;
  writePng(tmp / "auto.png", s.render(cam, ro).image);
  EXPECT_EQ(test::sha256(tmp / "auto.png"), want.at("render_auto/auto.png"));
  saveTransferFunction(tmp / "saved_tf.json", s.transferFunction());
  EXPECT_EQ(test::sha256(tmp / "saved_tf.json"), want.at("render_auto/saved_tf.json"));
  // report.json times the stages, mean shift and labelling apart.
  for (const char* stage : {"read", "derivatives", "second_derivative", "lh", "histogram", "mean_shift", "labels", "write"})
    EXPECT_EQ(s.timings().count(stage), 1u) << stage;
}

TEST(Session, ReclusteringNeverTracesAgain) {
  Session s(makePhantom(PhantomOptions{}));
  const AnalysisResult& a = s.analyze();
  const LhSample* values = a.lh.values.data();
  const double lhSeconds = s.timings().at("lh");
  const std::size_t firstClusters = s.cluster().clusters.size();
  ClassificationOptions co;
  co.meanShift.bandwidth = 0.1;
  co.meanShift.kernel = MeanShiftKernel::Normal;
  co.mirrored = true;
  co.splitConnected = true;
  co.minComponentVoxels = 20;
  s.setClassificationOptions(co);
  EXPECT_FALSE(s.hasClassification());
  const Classification& c = s.labelVoxels();
  EXPECT_TRUE(c.labelled);
  EXPECT_TRUE(c.split);
  EXPECT_TRUE(c.options.mirrored);
  // The same LH values, not traced again.
  ASSERT_TRUE(s.hasAnalysis());
  EXPECT_EQ(s.analyze().lh.values.data(), values);
  EXPECT_EQ(s.timings().at("lh"), lhSeconds);
  EXPECT_GT(firstClusters, 0u);
  // The same options again change nothing.
  s.setClassificationOptions(co);
  EXPECT_TRUE(s.hasClassification());
  // New analysis options drop the analysis and what follows it.
  AnalysisOptions ao;
  ao.lh.integrator = Integrator::Euler;
  s.setAnalysisOptions(ao);
  EXPECT_FALSE(s.hasAnalysis());
  EXPECT_FALSE(s.hasClassification());
}

// The one click gives every voxel the label the whole-volume labelling gave it: the click traces
// the voxel alone and bit-identically (test_lh.cpp), and its bin holds at least that voxel.
TEST(Session, TheOneClickAgreesWithTheLabelOfEveryVoxelItTries) {
  Session s(makePhantom(PhantomOptions{}));
  const Classification& c = s.labelVoxels();
  const Dims d = s.geometry().dims;
  int boundaryHits = 0;
  for (int64_t k = 8; k < d.z; k += 9)
    for (int64_t j = 4; j < d.y; j += 7)
      for (int64_t i = 2; i < d.x; i += 5) {
        const VoxelClass v = s.classifyVoxel(i, j, k);
        ASSERT_EQ(v.cluster + 1, c.labels[static_cast<std::size_t>(d.index(i, j, k))]) << i << " " << j << " " << k;
        if (v.cluster >= 0 && c.clusters[static_cast<std::size_t>(v.cluster)].boundary) ++boundaryHits;
      }
  EXPECT_GT(boundaryHits, 10);
  // (8, 32, 32) lies on the air (20) | tissue (100) boundary of the 64^3 phantom.
  const VoxelClass withPaths = s.classifyVoxel(8, 32, 32, true);
  EXPECT_GE(withPaths.trace.highPath.size(), 2u);
  EXPECT_NEAR(withPaths.trace.low, 20, 8);
  EXPECT_NEAR(withPaths.trace.high, 100, 8);
  ASSERT_GE(withPaths.cluster, 0);
  EXPECT_TRUE(c.clusters[static_cast<std::size_t>(withPaths.cluster)].boundary);
  EXPECT_THROW(s.classifyVoxel(64, 0, 0), InputError);
}

TEST(Session, TheAutomaticFunctionShowsTheBoundariesInTheirColours) {
  Session s(makePhantom(PhantomOptions{}));
  const Classification& c = s.cluster();
  const LhTransferFunction& tf = s.automaticTransferFunction();
  ASSERT_EQ(tf.clusters.size(), c.clusters.size());
  int visible = 0;
  for (const ClusterStyle& st : tf.clusters) {
    const ClusterInfo& ci = c.clusters[static_cast<std::size_t>(st.id)];
    EXPECT_EQ(st.visible, ci.boundary);
    EXPECT_EQ(st.name, ci.name);
    EXPECT_EQ(st.color.r, ci.color.r / 255.0f);
    visible += st.visible;
  }
  EXPECT_EQ(visible, 2);  // air|tissue and tissue|bone
  EXPECT_EQ(kindOf(s.transferFunction()), TfKind::Lh);
}

// A transfer function set by hand re-renders without re-clustering; a 1D function never traces.
TEST(Session, AHandMadeFunctionNeedsNoAnalysis) {
  Session s(makePhantom(PhantomOptions{}));
  TransferFunction1D tf;
  tf.points = {{0, {0, 0, 0, 0}}, {150, {0, 0, 0, 0}}, {200, {1, 1, 1, 0.5f}}};
  s.setTransferFunction(tf);
  RenderOptions ro;
  ro.width = ro.height = 32;
  const RenderResult r = s.render(OrbitCamera{}, ro);
  EXPECT_GT(r.stats.samples, 0);
  EXPECT_FALSE(s.hasAnalysis());
  EXPECT_FALSE(s.hasClassification());
  // Back to the automatic function: now the analysis runs.
  s.useAutomaticTransferFunction();
  s.render(OrbitCamera{}, ro);
  EXPECT_TRUE(s.hasAnalysis());
  EXPECT_TRUE(s.hasClassification());
}

class StageRecorder final : public ProgressSink {
 public:
  void beginStage(const std::string& name, uint64_t) override {
    std::lock_guard lock(mutex_);
    stages_.push_back(name);
    if (token && name == cancelAt) token->cancel();
  }
  void update(uint64_t, uint64_t) override {}
  void endStage(bool) override {}
  std::vector<std::string> stages() {
    std::lock_guard lock(mutex_);
    return stages_;
  }
  std::string cancelAt;
  CancelToken* token = nullptr;

 private:
  std::mutex mutex_;
  std::vector<std::string> stages_;
};

JobState waitFor(Session& s) {
  for (int i = 0; i < 60000; ++i) {
    const JobState st = s.pollAnalysis();
    if (st != JobState::Running) return st;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return JobState::Running;
}

TEST(Session, TheAnalysisRunsInTheBackgroundAndIsInstalledWhenPolled) {
  Session s(makePhantom(PhantomOptions{}));
  StageRecorder sink;
  s.startAnalysis(&sink);
  EXPECT_FALSE(s.hasAnalysis());
  EXPECT_EQ(waitFor(s), JobState::Done);
  EXPECT_TRUE(s.hasAnalysis());
  EXPECT_EQ(s.pollAnalysis(), JobState::Idle);
  const auto stages = sink.stages();
  for (const char* st : {"gradient", "lh", "histogram"}) EXPECT_NE(std::find(stages.begin(), stages.end(), st), stages.end()) << st;
  // The result is the blocking analysis' result.
  Session t(makePhantom(PhantomOptions{}));
  const auto& a = s.analyze().lh.values;
  const auto& b = t.analyze().lh.values;
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(LhSample)));
}

TEST(Session, ACancelledBackgroundAnalysisLeavesNothingBehind) {
  Session s(makePhantom(PhantomOptions{}));
  s.startAnalysis();
  s.cancelAnalysis();
  EXPECT_FALSE(s.hasAnalysis());
  EXPECT_EQ(s.pollAnalysis(), JobState::Idle);
  // Starting again completes, and a blocking call after a start waits for the job.
  s.startAnalysis();
  EXPECT_GT(s.analyze().lh.values.size(), 0u);
  EXPECT_TRUE(s.hasAnalysis());
}

TEST(Session, AnAnalysisFolderComesBackWithItsOptionsAndLabels) {
  test::TempDir tmp;
  const fs::path dir = tmp / "a";
  fs::create_directories(dir);
  ClassificationOptions co;
  co.histogramSize = 64;
  co.mirrored = true;
  co.meanShift.bandwidth = 0.25;
  std::vector<uint16_t> labels;
  {
    Session s = Session::open(writeNested(tmp));
    s.setClassificationOptions(co);
    s.writeAnalysisFolder(dir);
    labels = s.labelVoxels().labels;
  }
  Session f = Session::openAnalysisFolder(dir);
  EXPECT_EQ(f.lhSource(), "lh.nrrd");
  EXPECT_EQ(f.classificationOptions().histogramSize, 64);
  EXPECT_TRUE(f.classificationOptions().mirrored);
  EXPECT_EQ(f.geometry().dims, (Dims{64, 64, 64}));
  // The bandwidth is not in the report: the same clustering with it set again.
  ClassificationOptions again = f.classificationOptions();
  again.meanShift.bandwidth = 0.25;
  f.setClassificationOptions(again);
  EXPECT_EQ(f.labelVoxels().labels, labels);
  EXPECT_THROW(Session::openAnalysisFolder(tmp / "nothing"), InputError);
}

// Library errors name the option's field; the command line maps fields to its flags.
TEST(Session, BadOptionsNameTheirField) {
  Session s(makePhantom(PhantomOptions{}));
  auto field = [](auto&& f) -> std::string {
    try {
      f();
    } catch (const OptionError& e) {
      return e.field();
    }
    return "no error";
  };
  ClassificationOptions co;
  co.meanShift.bandwidth = 0;
  EXPECT_EQ(field([&] { s.setClassificationOptions(co); }), "MeanShiftOptions.bandwidth");
  co = {};
  co.histogramSize = 1000;
  EXPECT_EQ(field([&] { s.setClassificationOptions(co); }), "ClassificationOptions.histogramSize");
  co = {};
  co.meanShift.minClusterFraction = 1;
  EXPECT_EQ(field([&] { s.setClassificationOptions(co); }), "MeanShiftOptions.minClusterFraction");
  AnalysisOptions ao;
  ao.lh.step = 0;
  EXPECT_EQ(field([&] { s.setAnalysisOptions(ao); }), "LhOptions.step");
  ao = {};
  ao.lhBins = 3;
  EXPECT_EQ(field([&] { s.setAnalysisOptions(ao); }), "AnalysisOptions.lhBins");
  EXPECT_EQ(field([&] { s.sweepBandwidth({0.1, 0.2, 1e-9}); }), "BandwidthSweep.by");
  // A bad value leaves the session as it was.
  EXPECT_EQ(s.classificationOptions().meanShift.bandwidth, ClassificationOptions{}.meanShift.bandwidth);
}

// The library's defaults are the command line's (one place for each default).
TEST(Session, DefaultsAreTheCommandLines) {
  const ClassificationOptions co;
  EXPECT_EQ(co.meanShift.bandwidth, 0.2);
  EXPECT_EQ(co.meanShift.minClusterSide, 3.0);
  EXPECT_EQ(co.histogramSize, 128);
  EXPECT_EQ(co.minComponentVoxels, 1000);
  const auto r = test::runLhvis({"analyze", "--help"});
  EXPECT_NE(r.out.find("--min-cluster-size FLOAT=3"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("--bandwidth FLOAT=0.2"), std::string::npos);
  EXPECT_NE(r.out.find("--histogram-size INT=128"), std::string::npos);
}

TEST(Session, TheSweepCountsClustersAndBoundaries) {
  Session s(makePhantom(PhantomOptions{}));
  const std::vector<SweepPoint> pts = s.sweepBandwidth({0.1, 0.3, 0.1});
  ASSERT_EQ(pts.size(), 3u);
  for (const SweepPoint& p : pts) {
    EXPECT_GE(p.clusters, p.boundaries);
    EXPECT_GE(p.boundaries, 1);
  }
  // At the default bandwidth the sweep and the classification agree.
  const Classification& c = s.cluster();
  const std::vector<SweepPoint> one = s.sweepBandwidth({0.2, 0.2, 0.1});
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].clusters, static_cast<int>(c.clusters.size()));
}

}  // namespace
}  // namespace lhvis

namespace lhvis {
namespace {

// A render thread keeps drawing what it was given while the session moves on: frame inputs own
// their parts, and a FrameCache of the caller's draws the same picture as the session.
TEST(Session, FrameInputsOutliveTheSessionsAnalysis) {
  Session s(makePhantom(PhantomOptions{}));
  RenderOptions ro;
  ro.width = ro.height = 40;
  OrbitCamera cam;
  cam.azimuthDeg = 20;
  const Image8 direct = s.render(cam, ro).image;
  const FrameInputs in = s.frameInputs(ro);
  ASSERT_TRUE(in.lh && in.gradient && in.volume && in.tf);
  AnalysisOptions ao;
  ao.lh.integrator = Integrator::Euler;
  s.setAnalysisOptions(ao);  // drops the analysis the inputs point into
  EXPECT_FALSE(s.hasAnalysis());
  FrameCache cache;
  std::thread worker([&] { EXPECT_EQ(cache.render(in, cam, ro).image.pixels, direct.pixels); });
  worker.join();
}

// Where the matched kernel narrows the thick slices' axis, frames shade with the normals of the
// kernel in voxels (smooth across the slices; a kernel of 0.4 voxels there shows every slice as a
// ripple) and keep the analysis' magnitudes (the gradient weighting the classification saw);
// elsewhere they take the analysis' own field, not a copy.
TEST(Session, FramesShadeThickSlicesWithTheKernelInVoxels) {
  PhantomOptions p;
  p.dims = {64, 64, 26};
  p.spacing = {1, 1, 2.5};  // a PSF of 1 mm: 0.4 voxels across the slices
  p.blurSigma = 1.0;
  Session s(makePhantom(p));
  const AnalysisResult& r = s.analyze();
  ASSERT_LT(r.derivatives.axisScale.z, 0.5);
  const FrameInputs in = s.frameInputs(RenderOptions{});
  ASSERT_TRUE(in.gradient);
  EXPECT_NE(in.gradient.get(), &r.gradient);
  DerivativeOptions voxels = r.derivatives;
  voxels.units = KernelUnits::Voxels;
  voxels.axisScale = {1, 1, 1};
  const GradientField smooth = computeGradient(s.volume(), voxels);
  ASSERT_EQ(in.gradient->samples.size(), smooth.samples.size());
  std::size_t differ = 0;
  for (std::size_t i = 0; i < smooth.samples.size(); ++i) {
    const GradientSample& a = in.gradient->samples[i];
    const GradientSample& b = smooth.samples[i];
    ASSERT_TRUE(a.gx == b.gx && a.gy == b.gy && a.gz == b.gz) << i;
    ASSERT_EQ(a.magnitude, r.gradient.samples[i].magnitude) << i;
    differ += b.gz != r.gradient.samples[i].gz;
  }
  EXPECT_GT(differ, smooth.samples.size() / 4);  // the two kernels do differ across the slices
  EXPECT_EQ(s.frameInputs(RenderOptions{}).gradient.get(), in.gradient.get());  // built once
  RenderOptions onTheFly;
  onTheFly.onTheFlyGradient = true;  // the renderers difference the volume: the analysis' field
  EXPECT_EQ(s.frameInputs(onTheFly).gradient.get(), &r.gradient);
  // A 1D function with shading takes the same field.
  TransferFunction1D tf1;
  tf1.points = {{0, {1, 1, 1, 0}}, {255, {1, 1, 1, 1}}};
  s.setTransferFunction(tf1);
  EXPECT_EQ(s.frameInputs(RenderOptions{}).gradient.get(), in.gradient.get());
  // The kernel in voxels (asked for), or equal spacing: the analysis' field itself.
  AnalysisOptions ao;
  ao.lh.derivatives.units = KernelUnits::Voxels;
  s.setAnalysisOptions(ao);
  s.useAutomaticTransferFunction();
  EXPECT_EQ(s.frameInputs(RenderOptions{}).gradient.get(), &s.analyze().gradient);
  PhantomOptions equal;
  equal.dims = {32, 32, 32};
  Session e(makePhantom(equal));
  EXPECT_EQ(e.frameInputs(RenderOptions{}).gradient.get(), &e.analyze().gradient);
}

}  // namespace
}  // namespace lhvis
