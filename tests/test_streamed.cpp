// The streamed analysis (issue 15): a volume cut into z-slabs and y-bands with halos gives the
// in-core analysis folder byte for byte (report.json apart), on phantoms of every kind of voxel,
// mirrored and gzip fields, anisotropic spacing, and two real scans; the plan keeps its working set
// within the limit; an interrupted run leaves no output under a final name.
#include <cstring>
#include <fstream>

#include <gtest/gtest.h>

#include "analysis/edge_width.hpp"
#include <nlohmann/json.hpp>

#include "core/phantom.hpp"
#include "io/slab_source.hpp"
#include "io/volume_io.hpp"
#include "io/writers.hpp"
#include "session/analysis_folder.hpp"
#include "session/session.hpp"
#include "session/streamed_analysis.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

namespace fs = std::filesystem;

std::string readAll(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The files of dir other than report.json, by name (the scratch files are hidden: none may remain).
std::vector<std::string> filesOf(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename() != "pyramid") names.push_back(e.path().filename().string());  // streamed runs only
  std::sort(names.begin(), names.end());
  return names;
}

void analyzeInCore(const fs::path& input, const AnalysisOptions& ao, const ClassificationOptions& co,
                   const AnalysisOutputs& outputs, const fs::path& dir) {
  Session s = Session::open(input, {}, nullptr);
  s.setAnalysisOptions(ao);
  s.setClassificationOptions(co);
  s.applyThinLayerHints();  // as `lhvis analyze` does
  fs::create_directories(dir);
  s.writeAnalysisFolder(dir, outputs);
}

StreamedAnalysisSummary analyzeInSlabs(const fs::path& input, const AnalysisOptions& ao, const ClassificationOptions& co,
                                       const AnalysisOutputs& outputs, const fs::path& dir, StreamingOptions so) {
  std::string why;
  ReadReport report;
  auto src = openSlabSource(input, {}, &why, &report);
  EXPECT_TRUE(src) << why;
  if (!src) return {};
  fs::create_directories(dir);
  return analyzeStreamed(*src, input.string(), report.format, ao, co, outputs, dir, so);
}

// Every file of a equals b's, byte for byte, except report.json; both hold the same names.
void expectSameFolders(const fs::path& a, const fs::path& b) {
  const auto names = filesOf(a);
  EXPECT_EQ(names, filesOf(b));
  for (const std::string& n : names) {
    if (n == "report.json") continue;
    EXPECT_TRUE(readAll(a / n) == readAll(b / n)) << n << " differs";
  }
}

struct Case {
  std::string name;
  PhantomOptions phantom;
  AnalysisOptions analysis;
  ClassificationOptions classification;
  AnalysisOutputs outputs;
  int64_t slabSlices = 0, bandRows = 0;
};

std::vector<Case> cases() {
  std::vector<Case> v;
  {
    Case c;
    c.name = "nested-uint16-bands";
    c.phantom.dims = {48, 44, 52};
    c.phantom.type = VoxelType::UInt16;
    c.phantom.noiseFraction = 0.03;
    c.slabSlices = 7;
    c.bandRows = 11;
    v.push_back(c);
  }
  {
    Case c;
    c.name = "container-int16-mirrored-gzip-fields";
    c.phantom.kind = PhantomKind::Container;
    c.phantom.dims = {40, 40, 46};
    c.phantom.type = VoxelType::Int16;
    c.classification.mirrored = true;
    c.outputs.fieldEncoding = NrrdEncoding::Gzip;
    c.slabSlices = 5;
    c.bandRows = 17;
    v.push_back(c);
  }
  {
    // The holders apart (on by default) take the whole label map at the end of pass 3.
    Case c;
    c.name = "container-uint8-holders-apart";
    c.phantom.kind = PhantomKind::Container;
    c.phantom.dims = {64, 64, 64};  // at 48 the object's boundary band touches the holder's: one object
    c.slabSlices = 8;
    v.push_back(c);
  }
  {
    // At 48 the object touches its holder: one object, split at its neck (the default) on the
    // whole label map, as in-core.
    Case c;
    c.name = "container-uint8-48-holder-neck";
    c.phantom.kind = PhantomKind::Container;
    c.phantom.dims = {48, 48, 48};
    c.slabSlices = 8;
    v.push_back(c);
  }
  {
    // Thick slices: the matched kernel (KernelUnits::Auto) measures the same block of slices, and
    // the tails' cut follows the narrowed axis (0.2) as in core.
    Case c;
    c.name = "nested-uint8-thick-slices-matched-kernel";
    c.phantom.dims = {64, 64, 26};
    c.phantom.spacing = {1, 1, 2.5};
    c.slabSlices = 5;
    v.push_back(c);
  }
  {
    // Slices wider than the measured columns: the streamed block keeps only the central ones.
    Case c;
    c.name = "nested-int16-wide-thick-slices-matched-kernel";
    c.phantom.dims = {300, 72, 26};
    c.phantom.spacing = {1, 1, 2.5};
    c.phantom.type = VoxelType::Int16;
    c.slabSlices = 6;
    v.push_back(c);
  }
  {
    Case c;
    c.name = "five-float32-anisotropic-short-paths";
    c.phantom.kind = PhantomKind::FiveMaterials;
    c.phantom.dims = {44, 40, 30};
    c.phantom.spacing = {0.7, 0.7, 1.8};
    c.phantom.type = VoxelType::Float32;
    c.analysis.lh.maxLength = 10;
    c.analysis.lh.integrator = Integrator::Euler;
    c.slabSlices = 3;
    c.bandRows = 9;
    v.push_back(c);
  }
  {
    // The tails from the noise (the default): the streamed run measures the noise on the matched kernel's block
    // (here read for the noise alone: equal spacing), slices wider than its columns.
    Case c;
    c.name = "nested-uint8-wide-tails-from-noise";
    c.phantom.dims = {300, 40, 36};
    c.analysis.tailFromNoise = true;
    c.slabSlices = 5;
    v.push_back(c);
  }
  {
    Case c;
    c.name = "nested-int16-thick-slices-matched-kernel-tails-from-noise";
    c.phantom.dims = {64, 64, 26};
    c.phantom.spacing = {1, 1, 2.5};
    c.phantom.type = VoxelType::Int16;
    c.analysis.tailFromNoise = true;
    c.slabSlices = 4;
    v.push_back(c);
  }
  {
    // The kernel from the point spread: the streamed run measures it on the block it reads for
    // the noise (equal spacing), and its tails' cut and report are the in-core run's (a sharp
    // phantom: the cut raised; the blurred one below: the kernel widened).
    Case c;
    c.name = "nested-uint8-blur075-kernel-from-spread";
    c.phantom.dims = {48, 48, 40};
    c.phantom.blurSigma = 0.75;
    c.analysis.tailFromNoise = true;
    c.analysis.kernelFromSpread = true;
    c.slabSlices = 6;
    v.push_back(c);
    c.name = "nested-uint8-blur15-kernel-from-spread";
    c.phantom.dims = {48, 48, 48};  // 40 slices hold too few edges this wide to measure
    c.phantom.blurSigma = 1.5;
    v.push_back(c);
  }
  {
    // The despike's spikes (the bright tail's isolated voxels) in slabs and bands: each window
    // despikes what it holds the neighbourhood of.
    Case c;
    c.name = "tail-uint8-despike-bands";
    c.phantom.dims = {36, 40, 30};
    c.slabSlices = 4;
    c.bandRows = 7;
    v.push_back(c);
  }
  {
    // The recovered boundaries (the default): at 96 a side the five materials' a|b and b|c lie in
    // materials' basins of the whole histogram (Classification.RecoveredBoundariesOfFiveMaterialsAt96);
    // the streamed run's one clustering recovers them as the in-core one does.
    Case c;
    c.name = "five-uint8-96-recovered-boundaries";
    c.phantom.kind = PhantomKind::FiveMaterials;
    c.phantom.dims = {96, 96, 96};
    c.slabSlices = 24;
    v.push_back(c);
  }
  {
    // A thin layer named by its value (LhOptions::thinLayers): each slab's tracer gets the sides
    // resolved from the whole volume's range, as in-core.
    Case c;
    c.name = "thinlayer-uint8-48-thin-layer";
    c.phantom.kind = PhantomKind::ThinLayer;
    c.phantom.dims = {48, 48, 48};
    c.analysis.lh.thinLayers = {ThinLayer{100, std::nullopt, std::nullopt}};
    c.slabSlices = 8;
    v.push_back(c);
  }
  {
    // The thin-layer hint (the head's scalp): the edge widths counted per histogram cell in the
    // slabs and bands give the in-core medians, the hint is the same and the analysis runs again
    // with its layer, as in core.
    Case c;
    c.name = "head-uint8-48-thin-layer-hint";
    c.phantom.kind = PhantomKind::Head;
    c.phantom.dims = {48, 48, 48};
    c.slabSlices = 8;
    c.bandRows = 20;
    v.push_back(c);
  }
  {
    Case c;
    c.name = "tail-uint8-robust-range-hessian-slabs";
    c.phantom.dims = {40, 36, 44};
    c.analysis.lh.secondDerivative = SecondDerivativeMethod::Hessian;
    c.analysis.lh.derivatives.kernel = DerivativeKernel::Sobel;
    c.slabSlices = 6;  // whole slices
    v.push_back(c);
  }
  return v;
}

class StreamedFolder : public ::testing::TestWithParam<Case> {};

TEST_P(StreamedFolder, GivesTheInCoreFolderByteForByte) {
  const Case& c = GetParam();
  test::TempDir tmp;
  Volume v = makePhantom(c.phantom);
  if (c.name.starts_with("tail")) {
    // A sparse bright tail: the robust range narrows the histograms (issue 13).
    auto* d = v.data<uint8_t>();
    for (int64_t i = 0; i < v.voxelCount(); i += 997) d[i] = 255;
  }
  const fs::path input = tmp.path() / "p.nrrd";
  writeNrrd(input, nrrdArrayOf(v), true);
  analyzeInCore(input, c.analysis, c.classification, c.outputs, tmp.path() / "core");
  StreamingOptions so;
  so.slabSlices = c.slabSlices;
  so.bandRows = c.bandRows;
  const StreamedAnalysisSummary s = analyzeInSlabs(input, c.analysis, c.classification, c.outputs, tmp.path() / "slabs", so);
  EXPECT_GT(s.plan.slabs, 2);
  if (c.bandRows > 0) {
    EXPECT_GT(s.plan.bands, 1);
  }
  expectSameFolders(tmp.path() / "core", tmp.path() / "slabs");
  if (c.name.starts_with("head")) {
    ASSERT_EQ(s.hintLayers.size(), 1u);
    EXPECT_EQ(s.hintNotes.size(), 1u);
    std::ifstream in(tmp.path() / "slabs" / "report.json");
    const nlohmann::json report = nlohmann::json::parse(in);
    EXPECT_EQ(report["parameters"]["thin_layers"].size(), 1u);
    EXPECT_EQ(report["thin_layer_hints_applied"].size(), 1u);
  }
  if (c.name.find("holders-apart") != std::string::npos) {
    const auto clusters = nlohmann::json::parse(readAll(tmp.path() / "slabs" / "clusters.json"));
    EXPECT_TRUE(clusters["parameters"]["holders_apart"].get<bool>());
    EXPECT_EQ(clusters["labels"].size(), clusters["clusters"].size() + 1);
    EXPECT_TRUE(clusters["labels"].back()["holder"].get<bool>());
  }
  const auto report = nlohmann::json::parse(readAll(tmp.path() / "slabs" / "report.json"));
  if (c.name.find("matched-kernel") != std::string::npos) {
    EXPECT_LT(report["parameters"]["kernel_axis_scale"][2].get<double>(), 0.6);
  }
  if (c.name.starts_with("tail")) {
    EXPECT_GT(report["parameters"]["spikes_replaced"].get<int64_t>(), 30);  // one voxel in 997, most isolated
    EXPECT_EQ(report["parameters"]["despike"].get<double>(), 0.25);
  }
  if (c.name.find("tails-from-noise") != std::string::npos) {
    EXPECT_TRUE(report["parameters"]["tail_from_noise"].get<bool>());
    EXPECT_LT(report["parameters"]["tail_threshold_applied"].get<double>(), report["parameters"]["tail_threshold"].get<double>());
    EXPECT_GT(report["parameters"]["noise_sigma"].get<double>(), 0.0);
  }
  if (c.name.find("kernel-from-spread") != std::string::npos) {
    EXPECT_TRUE(report["parameters"]["kernel_from_spread"].get<bool>());
    const double spread = report["parameters"]["point_spread_voxels"].get<double>();
    const double blur = c.phantom.blurSigma;
    EXPECT_NEAR(spread, blur, 0.1);
    EXPECT_EQ(report["parameters"]["tail_relative_applied"].get<double>(), spreadTailCut(spread, 0.1));
    EXPECT_EQ(report["parameters"]["kernel_sigma_voxels"][0].get<double>(), spreadKernelSigma(spread, 1.0));
    EXPECT_NE(report["parameters"]["tail_relative_applied"].get<double>() == 0.1,
              report["parameters"]["kernel_sigma_voxels"][0].get<double>() == 1.0);  // one of the two changed
  }
  EXPECT_EQ(report["streaming"]["slabs"], s.plan.slabs);
  EXPECT_EQ(report["streaming"]["bands"], s.plan.bands);
  const auto core = nlohmann::json::parse(readAll(tmp.path() / "core" / "report.json"));
  EXPECT_EQ(report["parameters"], core["parameters"]);
  EXPECT_EQ(report["histogram"], core["histogram"]);
  EXPECT_EQ(report["input"]["range"], core["input"]["range"]);
  auto files = report["files"];
  files.erase("pyramid/level_1.nrrd");  // the streamed run's own
  EXPECT_EQ(files, core["files"]);
  EXPECT_EQ(report["streaming"]["pyramid_levels"], 1);
}

INSTANTIATE_TEST_SUITE_P(Cases, StreamedFolder, ::testing::ValuesIn(cases()), [](const auto& param) {
  std::string n = param.param.name;
  for (char& ch : n)
    if (ch == '-') ch = '_';
  return n;
});

// The check can fail: a different option in the streamed run changes the files.
// Rendering in core holds the analysis' working set, and on unequal spacing with a kernel that
// may be narrowed the frames' shading gradient besides (16 bytes a voxel).
TEST(InCoreRender, CountsTheShadingGradientWhereTheKernelMayNarrow) {
  Geometry g;
  g.dims = {10, 20, 30};
  const AnalysisOutputs outputs = AnalysisOutputs::classification();
  const uint64_t base = inCoreWorkingSetBytes(g, VoxelType::UInt8, outputs);
  EXPECT_EQ(inCoreRenderBytes(g, VoxelType::UInt8, outputs), base);  // equal spacing
  g.spacing = {1, 1, 2.5};
  AnalysisOptions ao;
  EXPECT_EQ(inCoreRenderBytes(g, VoxelType::UInt8, outputs, ao), base + 6000 * sizeof(GradientSample));
  ao.lh.derivatives.units = KernelUnits::Millimetres;
  EXPECT_EQ(inCoreRenderBytes(g, VoxelType::UInt8, outputs, ao), base + 6000 * sizeof(GradientSample));
  ao.lh.derivatives.units = KernelUnits::Voxels;
  EXPECT_EQ(inCoreRenderBytes(g, VoxelType::UInt8, outputs, ao), base);
}

TEST(StreamedAnalysis, ComparisonSeesADifferentRun) {
  test::TempDir tmp;
  PhantomOptions p;
  p.dims = {32, 32, 32};
  const fs::path input = tmp.path() / "p.nrrd";
  writeNrrd(input, nrrdArrayOf(makePhantom(p)), true);
  analyzeInCore(input, {}, {}, {}, tmp.path() / "core");
  AnalysisOptions other;
  other.lh.maxLength = 5;
  StreamingOptions so;
  so.slabSlices = 8;
  analyzeInSlabs(input, other, {}, {}, tmp.path() / "slabs", so);
  EXPECT_NE(readAll(tmp.path() / "core" / "lh.nrrd"), readAll(tmp.path() / "slabs" / "lh.nrrd"));
}

void realScan(const std::string& file, int64_t slabSlices, int64_t bandRows) {
  LHVIS_REQUIRE_DATA();
  test::TempDir tmp;
  const fs::path input = test::dataPath(file);
  analyzeInCore(input, {}, {}, {}, tmp.path() / "core");
  StreamingOptions so;
  so.slabSlices = slabSlices;
  so.bandRows = bandRows;
  const auto s = analyzeInSlabs(input, {}, {}, {}, tmp.path() / "slabs", so);
  EXPECT_GT(s.plan.slabs, 3);
  expectSameFolders(tmp.path() / "core", tmp.path() / "slabs");
}

TEST(StreamedRealScans, Tooth) { realScan("tooth/tooth.nrrd", 16, 40); }

// A DICOM series, read file by file: every slab is readVolume's, and the analysis in slabs gives
// the in-core folder (120 files of 512 x 512, uint16; classification outputs, to keep it short).
TEST(StreamedRealScans, DicomSeriesFileByFile) {
  LHVIS_REQUIRE_DATA();
  const fs::path folder = test::dataPath("vs_t1_mri_dicom/dicom");
  std::string why;
  ReadReport report;
  auto src = openSlabSource(folder, {}, &why, &report);
  ASSERT_TRUE(src) << why;
  EXPECT_EQ(report.format, "DICOM series");
  const Volume v = readVolume(folder);
  EXPECT_EQ(src->geometry(), v.geometry());
  EXPECT_EQ(src->type(), v.type());
  const std::size_t slice = src->sliceBytes();
  for (auto [z0, z1] : {std::pair<int64_t, int64_t>{0, 7}, {50, 51}, {113, 120}, {7, 50}}) {
    std::vector<std::byte> buf(static_cast<std::size_t>(z1 - z0) * slice);
    src->read(z0, z1, buf.data());
    EXPECT_EQ(std::memcmp(buf.data(), v.bytes() + static_cast<std::size_t>(z0) * slice, buf.size()), 0) << z0;
  }
  test::TempDir tmp;
  const AnalysisOutputs outputs = AnalysisOutputs::classification();
  analyzeInCore(folder, {}, {}, outputs, tmp.path() / "core");
  StreamingOptions so;
  so.slabSlices = 40;
  fs::create_directories(tmp.path() / "slabs");
  analyzeStreamed(*src, folder.string(), report.format, {}, {}, outputs, tmp.path() / "slabs", so);
  expectSameFolders(tmp.path() / "core", tmp.path() / "slabs");
}
TEST(StreamedRealScans, HeadsqAnisotropicInt16) { realScan("headsq/headsq_64x64x93_int16.nhdr", 9, 0); }

// Pyramid level K: the mean of each block of 2^K voxels a side (fewer at the far faces), rounded
// for integers, on a grid with 2^K times the spacing whose origin is the first block's centre.
TEST(StreamedPyramid, LevelsAreBlockMeans) {
  test::TempDir tmp;
  PhantomOptions p;
  p.dims = {37, 30, 41};  // odd sides: partial blocks
  p.spacing = {0.5, 0.5, 1.25};
  p.type = VoxelType::Int16;
  const Volume v = makePhantom(p);
  const fs::path input = tmp.path() / "p.nrrd";
  writeNrrd(input, nrrdArrayOf(v), true);
  StreamingOptions so;
  so.slabSlices = 5;
  analyzeInSlabs(input, {}, {}, AnalysisOutputs::classification(), tmp.path() / "o", so);
  EXPECT_EQ(pyramidLevelsIn(tmp.path() / "o"), std::vector<int>{1});
  const Volume l1 = readVolume(pyramidFile(tmp.path() / "o", 1));
  ASSERT_EQ(l1.dims(), (Dims{19, 15, 21}));
  EXPECT_EQ(l1.geometry().spacing, (Vec3d{1, 1, 2.5}));
  EXPECT_EQ(l1.geometry().origin, v.geometry().indexToWorld({0.5, 0.5, 0.5}));
  for (auto [x, y, z] : {std::array<int64_t, 3>{0, 0, 0}, {9, 7, 10}, {18, 14, 20}, {18, 0, 3}}) {
    double s = 0;
    int n = 0;
    for (int64_t k = 2 * z; k < std::min<int64_t>(41, 2 * z + 2); ++k)
      for (int64_t j = 2 * y; j < std::min<int64_t>(30, 2 * y + 2); ++j)
        for (int64_t i = 2 * x; i < std::min<int64_t>(37, 2 * x + 2); ++i, ++n) s += v.valueAt(i, j, k);
    EXPECT_EQ(l1.valueAt(x, y, z), std::round(s / n)) << x << " " << y << " " << z;
  }
  // Levels down to 256^3: a 2048^3 volume has four.
  EXPECT_EQ(pyramidLevels({2048, 2048, 2048}).size(), 3u);
  EXPECT_EQ(pyramidLevels({2048, 2048, 2048}).back(), (Dims{256, 256, 256}));
}

TEST(SlabPlan, StaysWithinTheLimitAtTheLeastOverhead) {
  Geometry g;
  g.dims = {512, 512, 400};
  const AnalysisOutputs outputs = AnalysisOutputs::classification();
  StreamingOptions so;
  so.memoryLimit = uint64_t{2} << 30;
  const SlabPlan p = planSlabs(g, VoxelType::UInt16, {}, outputs, so);
  EXPECT_LE(p.workingSetBytes, so.memoryLimit);
  EXPECT_LT(p.windowOverhead, 1.8);
  EXPECT_EQ(p.slabs, (400 + p.slabSlices - 1) / p.slabSlices);
  EXPECT_EQ(p.bands, (512 + p.bandRows - 1) / p.bandRows);
  // Without a limit: one slab, one band.
  so.memoryLimit = 0;
  const SlabPlan all = planSlabs(g, VoxelType::UInt16, {}, outputs, so);
  EXPECT_EQ(all.slabs, 1);
  EXPECT_EQ(all.bands, 1);
  EXPECT_DOUBLE_EQ(all.windowOverhead, 1.0);
  // At 1 GiB whole slices would leave slabs thinner than their halos: bands cost less.
  so.memoryLimit = uint64_t{1} << 30;
  const SlabPlan q = planSlabs(g, VoxelType::UInt16, {}, outputs, so);
  EXPECT_LE(q.workingSetBytes, so.memoryLimit);
  EXPECT_LT(q.windowOverhead, 2.6);  // 2.52 (2.50 before the thin-layer hints' 17 MB of width counts)
  // 2048^2 slices under 4 GiB: the halo of 39 slices alone would not fit whole slices; bands.
  g.dims = {2048, 2048, 2048};
  so.memoryLimit = uint64_t{4} << 30;
  const SlabPlan big = planSlabs(g, VoxelType::UInt16, {}, outputs, so);
  EXPECT_LE(big.workingSetBytes, so.memoryLimit);
  EXPECT_GT(big.bands, 1);
  EXPECT_LT(big.windowOverhead, 3.0);
  // Too little: the message names the flag and the least limit that works.
  so.memoryLimit = uint64_t{200} << 20;
  try {
    planSlabs(g, VoxelType::UInt16, {}, outputs, so);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--memory-limit"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("at least"), std::string::npos) << e.what();
  }
  so = {};
  so.slabSlices = 5000;
  EXPECT_THROW(planSlabs(g, VoxelType::UInt16, {}, outputs, so), OptionError);
}

TEST(StreamedAnalysis, SplitConnectedIsRefusedWithAReason) {
  ClassificationOptions co;
  co.splitConnected = true;
  ASSERT_TRUE(streamingProblem(co));
  EXPECT_NE(streamingProblem(co)->find("--split-connected"), std::string::npos);
  EXPECT_FALSE(streamingProblem({}));
}

// An interrupted run: no report.json, no output under its final name, no scratch file.
TEST(StreamedAnalysis, CancelledRunLeavesNoFinalFile) {
  test::TempDir tmp;
  PhantomOptions p;
  p.dims = {40, 40, 60};
  const fs::path input = tmp.path() / "p.nrrd";
  writeNrrd(input, nrrdArrayOf(makePhantom(p)), true);
  struct CancelAt : ProgressSink {
    CancelToken token;
    std::string stage;
    // Once the LH pass began: lh.nrrd, gradient_magnitude.nrrd and the bins are open by then.
    void beginStage(const std::string& name, uint64_t) override {
      stage = name;
      if (name == "lh") token.cancel();
    }
    void update(uint64_t, uint64_t) override {}
    void endStage(bool) override {}
  } sink;
  std::string why;
  auto src = openSlabSource(input, {}, &why);
  ASSERT_TRUE(src);
  const fs::path dir = tmp.path() / "out";
  fs::create_directories(dir);
  StreamingOptions so;
  so.slabSlices = 4;
  EXPECT_THROW(analyzeStreamed(*src, input.string(), "NRRD", {}, {}, {}, dir, so, TaskContext{&sink, &sink.token}),
               CancelledError);
  EXPECT_TRUE(filesOf(dir).empty()) << fmt::format("{}", fmt::join(filesOf(dir), " "));
}

TEST(CliStreamed, MemoryLimitFlagAndItsErrors) {
  test::TempDir tmp;
  PhantomOptions p;
  p.dims = {40, 40, 48};
  const fs::path input = tmp.path() / "p.nrrd";
  writeNrrd(input, nrrdArrayOf(makePhantom(p)), true);
  const std::string in = input.string();
  auto ok = test::runLhvis({"analyze", in, "-o", (tmp.path() / "a").string(), "--no-cache", "--memory-limit", "512M"});
  ASSERT_EQ(ok.exitCode, 0) << ok.err;
  EXPECT_NE(ok.err.find("in slabs"), std::string::npos) << ok.err;
  EXPECT_EQ(ok.err.find("does not use the cache"), std::string::npos) << ok.err;  // --no-cache: no note
  const auto report = nlohmann::json::parse(readAll(tmp.path() / "a" / "report.json"));
  EXPECT_EQ(report["streaming"]["memory_limit_bytes"], uint64_t{512} << 20);
  for (const char* bad : {"abc", "-1G", "4X", "0"}) {
    const auto r = test::runLhvis({"analyze", in, "-o", (tmp.path() / "b").string(), "--memory-limit", bad});
    EXPECT_EQ(r.exitCode, 2) << bad;
    EXPECT_NE(r.err.find("--memory-limit"), std::string::npos) << r.err;
  }
  const auto small = test::runLhvis({"analyze", in, "-o", (tmp.path() / "c").string(), "--memory-limit", "1M"});
  EXPECT_EQ(small.exitCode, 2);
  EXPECT_NE(small.err.find("at least"), std::string::npos) << small.err;
  const auto split = test::runLhvis({"analyze", in, "-o", (tmp.path() / "d").string(), "--memory-limit", "1G", "--split-connected"});
  EXPECT_EQ(split.exitCode, 2);
  EXPECT_NE(split.err.find("--split-connected"), std::string::npos) << split.err;
  EXPECT_FALSE(fs::exists(tmp.path() / "c" / "report.json"));
}

// A volume whose in-core analysis would not fit in the memory available is analysed in slabs
// without being asked, with the same files.
TEST(CliStreamed, SlabsWhenTheInCoreAnalysisWouldNotFit) {
  test::TempDir tmp;
  PhantomOptions p;
  p.dims = {160, 160, 200};  // about 150 MiB in core besides the process' own 160 MiB
  const fs::path input = tmp.path() / "p.nrrd";
  writeNrrd(input, nrrdArrayOf(makePhantom(p)), true);
  const std::string in = input.string();
  ASSERT_EQ(test::runLhvis({"analyze", in, "-o", (tmp.path() / "core").string(), "-q", "--no-cache"}).exitCode, 0);
  const auto r = test::runLhvis({"analyze", in, "-o", (tmp.path() / "auto").string(), "--no-cache"},
                                "LHVIS_AVAILABLE_MEMORY_BYTES=300000000");
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_NE(r.err.find("would need"), std::string::npos) << r.err;
  expectSameFolders(tmp.path() / "core", tmp.path() / "auto");
}

// A file that cannot be read slab by slab (NIfTI) is read whole and analysed in slabs, saying so.
TEST(CliStreamed, UnstreamableFileIsReadWhole) {
  LHVIS_REQUIRE_DATA();
  test::TempDir tmp;
  const std::string in = test::dataPath("chris_t1_mri/chris_t1.nii.gz").string();
  const auto r = test::runLhvis({"analyze", in, "-o", (tmp.path() / "o").string(), "--no-cache", "--outputs", "classification",
                                 "--memory-limit", "2G"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_NE(r.err.find("cannot be read slab by slab"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(tmp.path() / "o" / "labels.nrrd"));
}

// A volume whose render would not fit: without --pyramid an error saying what to give, with it
// the finest level that fits, named in a message; never an allocation failure.
TEST(CliStreamed, RenderUsesAPyramidLevelWhenTheVolumeDoesNotFit) {
  test::TempDir tmp;
  PhantomOptions p;
  p.dims = {96, 96, 120};
  const fs::path input = tmp.path() / "q.nrrd";
  writeNrrd(input, nrrdArrayOf(makePhantom(p)), true);
  const std::string in = input.string(), dir = (tmp.path() / "a").string(), png = (tmp.path() / "q.png").string();
  ASSERT_EQ(test::runLhvis({"analyze", in, "-o", dir, "-q", "--no-cache", "--outputs", "classification", "--memory-limit", "1G"})
                .exitCode,
            0);
  const std::string small = "LHVIS_AVAILABLE_MEMORY_BYTES=180000000";  // the volume needs about 190 MiB, level 1 165
  const auto none = test::runLhvis({"render", in, "--tf", "auto", "-o", png, "--size", "64x64"}, small);
  EXPECT_EQ(none.exitCode, 2);
  EXPECT_NE(none.err.find("--pyramid"), std::string::npos) << none.err;
  EXPECT_FALSE(fs::exists(png));
  const auto level = test::runLhvis({"render", in, "--tf", "auto", "-o", png, "--size", "64x64", "--pyramid", dir}, small);
  ASSERT_EQ(level.exitCode, 0) << level.err;
  EXPECT_NE(level.err.find("rendering level 1 of its pyramid (1/2, 48x48x60)"), std::string::npos) << level.err;
  EXPECT_TRUE(fs::exists(png));
  // Enough memory: the volume itself, even with --pyramid.
  const auto whole = test::runLhvis({"render", in, "--tf", "auto", "-o", png, "--size", "64x64", "--pyramid", dir});
  ASSERT_EQ(whole.exitCode, 0) << whole.err;
  EXPECT_EQ(whole.err.find("pyramid"), std::string::npos) << whole.err;
}

}  // namespace
}  // namespace lhvis
