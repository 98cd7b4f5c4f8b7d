// `lhvis analyze` and `lhvis trace` through the real executable: outputs parse, with the input's grid.
#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <itkImageFileReader.h>
#include <itkImageIOBase.h>

#include "analysis/edge_width.hpp"
#include <itkNrrdImageIO.h>
#include <nlohmann/json.hpp>

#include "io/png.hpp"
#include "io/volume_io.hpp"
#include "session/session.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

itk::ImageIOBase::Pointer readInfo(const fs::path& p) {
  auto io = itk::NrrdImageIO::New();
  io->SetFileName(p.string());
  io->ReadImageInformation();
  return io;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

TEST(CliAnalyze, WritesEveryOutputWithTheInputsGrid) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "nested", "--size", "40,36,32", "--spacing", "0.5,0.5,1.25", "-o", phantom, "-q"}).exitCode, 0);
  const auto out = tmp / "out";
  const auto r = test::runLhvis({"analyze", phantom, "-o", out.string(), "--no-cache", "-q"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  for (const char* f : {"lh.nrrd", "gradient_magnitude.nrrd", "lh_histogram.nrrd", "lh_histogram_mirrored.nrrd",
                        "lh_histogram.png", "lh_histogram_gray.png", "lh_histogram_mirrored.png", "report.json"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  // lh.nrrd: float32, 2 components (L then H), the input's grid and spacing.
  auto io = readInfo(out / "lh.nrrd");
  EXPECT_EQ(io->GetNumberOfComponents(), 2u);
  EXPECT_EQ(io->GetComponentType(), itk::IOComponentEnum::FLOAT);
  ASSERT_EQ(io->GetNumberOfDimensions(), 3u);
  EXPECT_EQ(io->GetDimensions(0), 40u);
  EXPECT_EQ(io->GetDimensions(1), 36u);
  EXPECT_EQ(io->GetDimensions(2), 32u);
  EXPECT_DOUBLE_EQ(io->GetSpacing(0), 0.5);
  EXPECT_DOUBLE_EQ(io->GetSpacing(2), 1.25);
  // The gradient magnitude reads back as a volume on the same grid.
  const Volume gm = readVolume(out / "gradient_magnitude.nrrd");
  EXPECT_EQ(gm.dims(), (Dims{40, 36, 32}));
  EXPECT_EQ(gm.type(), VoxelType::Float32);
  EXPECT_DOUBLE_EQ(gm.geometry().spacing.z, 1.25);
  // The histogram: 2D counts with axis mins/maxs in intensity units, summing to the voxel count.
  const std::string h = slurp(out / "lh_histogram.nrrd");
  EXPECT_NE(h.find("axis mins:"), std::string::npos);
  EXPECT_NE(h.find("axis maxs:"), std::string::npos);
  auto hio = readInfo(out / "lh_histogram.nrrd");
  EXPECT_EQ(hio->GetNumberOfDimensions(), 2u);
  EXPECT_EQ(hio->GetDimensions(0), hio->GetDimensions(1));
  // report.json: input, parameters, cache hits, per-stage timings.
  const auto j = nlohmann::json::parse(slurp(out / "report.json"));
  EXPECT_EQ(j["input"]["dims"], nlohmann::json::array({40, 36, 32}));
  EXPECT_EQ(j["input"]["voxel_type"], "uint8");
  for (const char* stage : {"read", "derivatives", "lh", "histogram", "write"}) EXPECT_TRUE(j["timings_s"].contains(stage)) << stage;
  EXPECT_EQ(j["cache_hits"]["lh"], false);
  EXPECT_EQ(j["histogram"]["voxels"], 40 * 36 * 32);
  EXPECT_EQ(j["parameters"]["derivative"], "gaussian");
  const Image8 png = readPng(out / "lh_histogram.png");
  EXPECT_GT(png.width, 256);
}

TEST(CliAnalyze, BitIdenticalForOneAndTwoThreads) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "junction", "--size", "48", "-o", phantom, "-q"}).exitCode, 0);
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", (tmp / "t1").string(), "--no-cache", "-q", "--threads", "1"}).exitCode, 0);
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", (tmp / "t2").string(), "--no-cache", "-q", "--threads", "2"}).exitCode, 0);
  for (const char* f : {"lh.nrrd", "gradient_magnitude.nrrd", "lh_histogram.nrrd", "lh_histogram_mirrored.nrrd", "lh_histogram.png"})
    EXPECT_EQ(slurp(tmp / "t1" / f), slurp(tmp / "t2" / f)) << f;
}

TEST(CliAnalyze, CacheIsReusedAndReported) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "32", "-o", phantom, "-q"}).exitCode, 0);
  const std::string cache = (tmp / "cache").string();
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", (tmp / "a").string(), "--cache-dir", cache, "-q"}).exitCode, 0);
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", (tmp / "b").string(), "--cache-dir", cache, "-q"}).exitCode, 0);
  EXPECT_EQ(nlohmann::json::parse(slurp(tmp / "a" / "report.json"))["cache_hits"]["lh"], false);
  EXPECT_EQ(nlohmann::json::parse(slurp(tmp / "b" / "report.json"))["cache_hits"]["lh"], true);
  EXPECT_EQ(slurp(tmp / "a" / "lh.nrrd"), slurp(tmp / "b" / "lh.nrrd"));
}

TEST(CliAnalyze, BadParametersExitTwoWithOneLine) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "16", "-o", phantom, "-q"}).exitCode, 0);
  struct Case {
    std::vector<std::string> flags;
    std::string needle;
  } cases[] = {{{"--derivative", "box"}, "--derivative box"},
               {{"--kernel", "box"}, "--kernel box"},
               {{"--bandwidth", "0"}, "--bandwidth"},
               {{"--integrator", "rk4"}, "--integrator rk4"},
               {{"--step", "0"}, "--step"},
               {{"--histogram-size", "1000"}, "--histogram-size"},
               {{"--second-derivative", "laplace"}, "--second-derivative"},
               {{"--kernel-units", "inches"}, "--kernel-units inches"},
               {{"--relative-threshold", "1.5"}, "--relative-threshold"},
               {{"--tail-threshold", "2"}, "--tail-threshold"},
               {{"--tail-relative", "1"}, "--tail-relative"},
               {{"--balance-visibility", "5"}, "--balance-visibility"},
               {{"--mode-merge-distance", "-1"}, "--mode-merge-distance"}};
  for (const auto& c : cases) {
    std::vector<std::string> args = {"analyze", phantom, "-o", (tmp / "o").string(), "--no-cache", "-q"};
    args.insert(args.end(), c.flags.begin(), c.flags.end());
    const auto r = test::runLhvis(args);
    EXPECT_EQ(r.exitCode, 2) << c.needle;
    EXPECT_NE(r.err.find(c.needle), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
}

std::set<std::string> filesIn(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

TEST(CliAnalyze, ReportsSecondsPerFileWritten) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "32", "-o", phantom, "-q"}).exitCode, 0);
  const auto out = tmp / "out";
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", out.string(), "--no-cache", "-q"}).exitCode, 0);
  const auto j = nlohmann::json::parse(slurp(out / "report.json"));
  const auto& files = j["timings_s"]["write_files"];
  for (const std::string& f : filesIn(out)) {
    if (f == "report.json") continue;  // written after the timings are known
    ASSERT_TRUE(files.contains(f)) << f;
    EXPECT_GE(files[f].get<double>(), 0.0) << f;
  }
  EXPECT_EQ(files.size(), filesIn(out).size() - 1);
  EXPECT_TRUE(j["timings_s"].contains("write"));
  EXPECT_EQ(j["field_encoding"], "raw");
}

// --outputs classification: exactly the classification's files and the report, and `lhvis cluster`
// on that folder (LH values from a new trace, no lh.nrrd) writes what it writes on a full folder.
TEST(CliAnalyze, OutputsClassificationWritesOnlyThoseFilesAndClusterStillWorks) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "junction", "--size", "40", "-o", phantom, "-q"}).exitCode, 0);
  const auto some = tmp / "some", all = tmp / "all";
  auto r = test::runLhvis({"analyze", phantom, "-o", some.string(), "--no-cache", "-q", "--outputs", "classification"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_EQ(filesIn(some), (std::set<std::string>{"labels.nrrd", "labels.seg.nrrd", "labels.ctbl", "clusters.json",
                                                  "lh_clusters.png", "tf.json", "report.json"}));
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", all.string(), "--no-cache", "-q"}).exitCode, 0);
  for (const char* f : {"labels.nrrd", "labels.ctbl", "clusters.json", "lh_clusters.png", "tf.json"})
    EXPECT_EQ(slurp(some / f), slurp(all / f)) << f;
  for (const auto& dir : {some, all}) {
    r = test::runLhvis({"cluster", dir.string(), "--bandwidth", "0.15", "--no-cache", "-q"});
    ASSERT_EQ(r.exitCode, 0) << r.err;
  }
  for (const char* f : {"labels.nrrd", "clusters.json", "tf.json"}) EXPECT_EQ(slurp(some / f), slurp(all / f)) << f;
  const auto j = nlohmann::json::parse(slurp(some / "report.json"));
  EXPECT_EQ(j["outputs"], nlohmann::json::array({"labels", "clusters", "tf", "report"}));
}

// Balanced visibility and the faint tails (the defaults) re-cluster an analysis folder from its own
// files: the probe's |g| comes from gradient_magnitude.nrrd and the histograms (which count the
// tails as homogeneous) from lh_histogram*.nrrd, so the volume may be gone, and tf.json and the
// labels are analyze's. --method thesis turns both off (as --balance-visibility 0 and
// --tail-threshold 0 do), and the report says which. Without the histogram files the volume is
// needed, and its absence is one clear error.
TEST(CliAnalyze, BalancedVisibilityFromTheFolderAndOffForTheThesis) {
  test::TempDir tmp;
  const auto phantom = tmp / "p.nrrd";
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "junction", "--size", "40", "-o", phantom.string(), "-q"}).exitCode, 0);
  const auto dir = tmp / "a", thesis = tmp / "t", off = tmp / "off";
  ASSERT_EQ(test::runLhvis({"analyze", phantom.string(), "-o", dir.string(), "--no-cache", "-q"}).exitCode, 0);
  ASSERT_EQ(test::runLhvis({"analyze", phantom.string(), "-o", thesis.string(), "--method", "thesis", "--no-cache", "-q"}).exitCode, 0);
  ASSERT_EQ(test::runLhvis({"analyze", phantom.string(), "-o", off.string(), "--balance-visibility", "0", "--no-cache", "-q"}).exitCode, 0);
  const std::string tf = slurp(dir / "tf.json");
  EXPECT_NE(tf, slurp(off / "tf.json"));  // the junction's air|tissue boundary is lifted
  EXPECT_EQ(slurp(thesis / "tf.json"), slurp(off / "tf.json"));
  EXPECT_EQ(nlohmann::json::parse(slurp(dir / "report.json"))["parameters"]["balance_visibility"], 0.25);
  EXPECT_EQ(nlohmann::json::parse(slurp(thesis / "report.json"))["parameters"]["balance_visibility"], 0.0);
  EXPECT_EQ(nlohmann::json::parse(slurp(dir / "report.json"))["parameters"]["tail_threshold"], 0.01);
  EXPECT_EQ(nlohmann::json::parse(slurp(thesis / "report.json"))["parameters"]["tail_threshold"], 0.0);
  EXPECT_EQ(slurp(dir / "labels.nrrd"), slurp(off / "labels.nrrd"));     // the balance changes no label
  EXPECT_NE(slurp(thesis / "labels.nrrd"), slurp(off / "labels.nrrd"));  // the tails do
  const std::string labels = slurp(dir / "labels.nrrd");
  const auto bare = tmp / "bare";
  ASSERT_EQ(test::runLhvis({"analyze", phantom.string(), "-o", bare.string(), "--outputs", "lh,gradient_magnitude,labels",
                            "--no-cache", "-q"})
                .exitCode,
            0);
  fs::remove(phantom);
  const auto r = test::runLhvis({"cluster", dir.string(), "--no-cache", "-q"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_EQ(slurp(dir / "tf.json"), tf);
  EXPECT_EQ(slurp(dir / "labels.nrrd"), labels);
  const auto gone = test::runLhvis({"cluster", bare.string(), "--no-cache", "-q"});
  EXPECT_EQ(gone.exitCode, 2);
  EXPECT_NE(gone.err.find("the input volume of this analysis is gone"), std::string::npos) << gone.err;
  EXPECT_EQ(std::count(gone.err.begin(), gone.err.end(), '\n'), 1) << gone.err;
}

// The matched kernel (the default --kernel-units auto) says where it narrowed an axis, and
// report.json gives the sigma per axis; on equal spacing, and with --kernel-units voxels, it is
// silent and the sigma is 1 on every axis.
TEST(CliAnalyze, TheMatchedKernelSaysWhereItNarrowsAnAxis) {
  test::TempDir tmp;
  const auto thick = (tmp / "t.nrrd").string(), equal = (tmp / "e.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "64,64,26", "--spacing", "1,1,2.5", "-o", thick, "-q"}).exitCode, 0);
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "40", "-o", equal, "-q"}).exitCode, 0);
  const auto a = test::runLhvis({"analyze", thick, "-o", (tmp / "a").string(), "--no-cache", "--outputs", "classification"});
  ASSERT_EQ(a.exitCode, 0) << a.err;
  EXPECT_NE(a.err.find("note: the derivative kernel's sigma per axis: 1, 1, 0.4"), std::string::npos) << a.err;
  const auto ra = nlohmann::json::parse(slurp(tmp / "a" / "report.json"))["parameters"];
  EXPECT_EQ(ra["kernel_units"], "auto");
  EXPECT_EQ(ra["kernel_sigma_voxels"][0].get<double>(), 1.0);
  EXPECT_LT(ra["kernel_sigma_voxels"][2].get<double>(), 0.6);
  const auto v = test::runLhvis({"analyze", thick, "-o", (tmp / "v").string(), "--no-cache", "--outputs", "classification",
                                 "--kernel-units", "voxels"});
  ASSERT_EQ(v.exitCode, 0) << v.err;
  EXPECT_EQ(v.err.find("note: the derivative kernel"), std::string::npos) << v.err;
  EXPECT_EQ(nlohmann::json::parse(slurp(tmp / "v" / "report.json"))["parameters"]["kernel_sigma_voxels"][2].get<double>(), 1.0);
  const auto e = test::runLhvis({"analyze", equal, "-o", (tmp / "e").string(), "--no-cache", "--outputs", "classification"});
  ASSERT_EQ(e.exitCode, 0) << e.err;
  EXPECT_EQ(e.err.find("note: the derivative kernel"), std::string::npos) << e.err;
}

// A phantom of this kind analysed three ways into tmp: with the defaults (on), with offFlags (off)
// and with --method thesis (the classification outputs); the clusters.json parameter the flags
// turn off is checked: true, false and false.
struct ThreeWays {
  std::string phantom;
  fs::path on, off, thesis;
  nlohmann::json onClusters, offClusters;
};
ThreeWays analyzeThreeWays(const test::TempDir& tmp, const std::string& kind, const std::vector<std::string>& offFlags,
                           const std::string& parameter) {
  ThreeWays w{(tmp / (kind + ".nrrd")).string(), tmp / "on", tmp / "off", tmp / "thesis", {}, {}};
  EXPECT_EQ(test::runLhvis({"phantom", "--kind", kind, "--size", "64", "-o", w.phantom, "-q"}).exitCode, 0);
  EXPECT_EQ(test::runLhvis({"analyze", w.phantom, "-o", w.on.string(), "--no-cache", "-q"}).exitCode, 0);
  std::vector<std::string> off = {"analyze", w.phantom, "-o", w.off.string(), "--no-cache", "-q"};
  off.insert(off.end(), offFlags.begin(), offFlags.end());
  EXPECT_EQ(test::runLhvis(off).exitCode, 0);
  EXPECT_EQ(test::runLhvis({"analyze", w.phantom, "-o", w.thesis.string(), "--no-cache", "-q", "--method", "thesis",
                            "--outputs", "classification"}).exitCode, 0);
  w.onClusters = nlohmann::json::parse(slurp(w.on / "clusters.json"));
  w.offClusters = nlohmann::json::parse(slurp(w.off / "clusters.json"));
  EXPECT_TRUE(w.onClusters["parameters"][parameter].get<bool>()) << parameter;
  EXPECT_FALSE(w.offClusters["parameters"][parameter].get<bool>()) << parameter;
  EXPECT_FALSE(nlohmann::json::parse(slurp(w.thesis / "clusters.json"))["parameters"][parameter].get<bool>()) << parameter;
  return w;
}

// The reclaimed boundary bins (the default) on the five materials: the same clusters, more voxels
// of the boundaries beside material a's heavy peak in their labels; --no-reclaim-boundary-bins and
// --method thesis keep mean shift's basins.
TEST(CliAnalyze, ReclaimedBoundaryBinsByDefaultOffWithAFlagAndForTheThesis) {
  test::TempDir tmp;
  const ThreeWays w = analyzeThreeWays(tmp, "five", {"--no-reclaim-boundary-bins"}, "reclaim_boundary_bins");
  const nlohmann::json &a = w.onClusters, &b = w.offClusters;
  ASSERT_EQ(a["clusters"].size(), b["clusters"].size());
  double moved = 0;
  for (std::size_t k = 0; k < a["clusters"].size(); ++k) {
    EXPECT_EQ(a["clusters"][k]["mode"], b["clusters"][k]["mode"]) << k;
    if (a["clusters"][k]["kind"] == "boundary")
      moved += a["clusters"][k]["voxels"].get<double>() - b["clusters"][k]["voxels"].get<double>();
  }
  EXPECT_GT(moved, 1000);  // voxels that went from a material's label to a boundary's
  EXPECT_TRUE(slurp(w.on / "labels.nrrd") != slurp(w.off / "labels.nrrd"));
}

// The misplaced mode merged (the default) on the five materials: one boundary cluster fewer (the
// stray 19|31), and the balance past its bound: the automatic function differs. The flags turn
// each off, --method thesis the merge, and report.json and clusters.json say which were on.
TEST(CliAnalyze, MergedModesAndTheBalancePastItsBoundByDefaultOffWithFlags) {
  test::TempDir tmp;
  const ThreeWays w = analyzeThreeWays(tmp, "five", {"--no-merge-misplaced-modes", "--no-fade-occluders", "--no-room-for-capped"},
                                       "merge_misplaced_modes");
  EXPECT_EQ(w.onClusters["clusters"].size() + 1, w.offClusters["clusters"].size());
  const auto ra = nlohmann::json::parse(slurp(w.on / "report.json")), rb = nlohmann::json::parse(slurp(w.off / "report.json"));
  EXPECT_TRUE(ra["parameters"]["fade_occluders"].get<bool>());
  EXPECT_TRUE(ra["parameters"]["room_for_capped"].get<bool>());
  EXPECT_FALSE(rb["parameters"]["fade_occluders"].get<bool>());
  EXPECT_FALSE(rb["parameters"]["room_for_capped"].get<bool>());
  EXPECT_TRUE(slurp(w.on / "tf.json") != slurp(w.off / "tf.json"));
}

// The material halos folded (the default) on the five materials: at 64 a side the cluster at about
// 85|120, b's own voxels below its peak, folds into material b: one boundary cluster fewer, and the
// labels differ; --no-fold-material-halos and --method thesis keep it, and clusters.json says so.
TEST(CliAnalyze, MaterialHalosFoldedByDefaultOffWithAFlagAndForTheThesis) {
  test::TempDir tmp;
  const ThreeWays w = analyzeThreeWays(tmp, "five", {"--no-fold-material-halos"}, "fold_material_halos");
  auto boundaries = [](const nlohmann::json& c) {
    std::set<std::string> names;
    for (const auto& k : c["clusters"])
      if (k["kind"] == "boundary") names.insert(k["name"].get<std::string>());
    return names;
  };
  const std::set<std::string> on = boundaries(w.onClusters), off = boundaries(w.offClusters);
  ASSERT_EQ(on.size() + 1, off.size());
  std::vector<std::string> gone;
  std::set_difference(off.begin(), off.end(), on.begin(), on.end(), std::back_inserter(gone));
  ASSERT_EQ(gone.size(), 1u);
  EXPECT_EQ(gone[0].rfind("boundary 8", 0), 0u) << gone[0];  // 85|120 or near
  EXPECT_TRUE(slurp(w.on / "labels.nrrd") != slurp(w.off / "labels.nrrd"));
}

// The recovered boundaries (the default) on the five materials at 96 a side: three boundary clusters
// more than the whole histogram's, named on stderr and counted in clusters.json;
// --no-recover-boundaries and --method thesis cluster the whole histogram alone.
TEST(CliAnalyze, RecoveredBoundariesByDefaultOffWithAFlagAndForTheThesis) {
  test::TempDir tmp;
  const std::string phantom = (tmp / "five96.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "five", "--size", "96", "-o", phantom, "-q"}).exitCode, 0);
  const auto on = test::runLhvis({"analyze", phantom, "-o", (tmp / "on").string(), "--no-cache", "--outputs", "classification"});
  ASSERT_EQ(on.exitCode, 0) << on.err;
  EXPECT_NE(on.err.find("note: 3 boundaries that materials' basins absorbed recovered"), std::string::npos) << on.err;
  EXPECT_NE(on.err.find("boundary 68|121"), std::string::npos) << on.err;
  const auto off = test::runLhvis({"analyze", phantom, "-o", (tmp / "off").string(), "--no-cache", "--outputs", "classification",
                                   "--no-recover-boundaries"});
  ASSERT_EQ(off.exitCode, 0) << off.err;
  EXPECT_EQ(off.err.find("recovered"), std::string::npos) << off.err;
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", (tmp / "thesis").string(), "--no-cache", "-q", "--outputs", "classification",
                            "--method", "thesis"})
                .exitCode,
            0);
  const auto a = nlohmann::json::parse(slurp(tmp / "on" / "clusters.json"));
  const auto b = nlohmann::json::parse(slurp(tmp / "off" / "clusters.json"));
  const auto t = nlohmann::json::parse(slurp(tmp / "thesis" / "clusters.json"));
  EXPECT_EQ(a["clusters"].size(), b["clusters"].size() + 3);
  EXPECT_TRUE(a["parameters"]["recover_boundaries"].get<bool>());
  EXPECT_EQ(a["parameters"]["boundaries_recovered"].get<int>(), 3);
  EXPECT_FALSE(b["parameters"]["recover_boundaries"].get<bool>());
  EXPECT_EQ(b["parameters"]["boundaries_recovered"].get<int>(), 0);
  EXPECT_FALSE(t["parameters"]["recover_boundaries"].get<bool>());
  EXPECT_TRUE(slurp(tmp / "on" / "labels.nrrd") != slurp(tmp / "off" / "labels.nrrd"));
}

// The holders split at their necks (the default) on the container at 48 a side, whose object
// touches its holder's floor: the holder gets a label of its own and the object keeps the
// cluster's; --no-split-holder-necks leaves them one object, a holder throughout, and --method
// thesis neither parts nor splits; clusters.json says which.
TEST(CliAnalyze, HolderNecksSplitByDefaultOffWithAFlagAndForTheThesis) {
  test::TempDir tmp;
  const std::string phantom = (tmp / "container48.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "container", "--size", "48", "-o", phantom, "-q"}).exitCode, 0);
  for (const char* dir : {"on", "off", "thesis"}) {
    std::vector<std::string> args = {"analyze", phantom, "-o", (tmp / dir).string(), "--no-cache", "-q", "--outputs", "classification"};
    if (std::string(dir) == "off") args.push_back("--no-split-holder-necks");
    if (std::string(dir) == "thesis") args.insert(args.end(), {"--method", "thesis"});
    ASSERT_EQ(test::runLhvis(args).exitCode, 0) << dir;
  }
  const auto a = nlohmann::json::parse(slurp(tmp / "on" / "clusters.json"));
  const auto b = nlohmann::json::parse(slurp(tmp / "off" / "clusters.json"));
  const auto t = nlohmann::json::parse(slurp(tmp / "thesis" / "clusters.json"));
  EXPECT_TRUE(a["parameters"]["split_holder_necks"].get<bool>());
  EXPECT_FALSE(b["parameters"]["split_holder_necks"].get<bool>());
  EXPECT_FALSE(t["parameters"]["split_holder_necks"].get<bool>());
  ASSERT_EQ(a["labels"].size(), b["labels"].size() + 1);
  EXPECT_NE(a["labels"].back()["name"].get<std::string>().find(" holder"), std::string::npos);
  EXPECT_TRUE(a["labels"].back()["holder"].get<bool>());
  EXPECT_FALSE(a["labels"][0]["holder"].get<bool>()) << a["labels"][0]["name"];
  EXPECT_TRUE(b["labels"][0]["holder"].get<bool>()) << b["labels"][0]["name"];  // one holder throughout
  EXPECT_TRUE(slurp(tmp / "on" / "labels.nrrd") != slurp(tmp / "off" / "labels.nrrd"));
}

// The holders apart (the default) on the container phantom: one more label, the holder's, and the
// automatic picture draws it faint; --no-holders-apart and --method thesis keep one label per
// cluster and the holder as opaque as the object.
TEST(CliAnalyze, HoldersApartByDefaultOffWithAFlagAndForTheThesis) {
  test::TempDir tmp;
  const ThreeWays w = analyzeThreeWays(tmp, "container", {"--no-holders-apart"}, "holders_apart");
  const std::string& phantom = w.phantom;
  const fs::path &apart = w.on, &together = w.off;
  const nlohmann::json &a = w.onClusters, &t = w.offClusters;
  EXPECT_EQ(a["labels"].size(), t["labels"].size() + 1);
  EXPECT_TRUE(a["labels"].back()["holder"].get<bool>());
  EXPECT_NE(a["labels"].back()["name"].get<std::string>().find(" holder"), std::string::npos);
  EXPECT_TRUE(slurp(apart / "labels.nrrd") != slurp(together / "labels.nrrd"));
  // Slicer's files name the holder's segment.
  EXPECT_NE(slurp(apart / "labels.ctbl").find("holder"), std::string::npos);
  const auto faint = tmp / "faint.png", opaque = tmp / "opaque.png";
  ASSERT_EQ(test::runLhvis({"render", phantom, "--tf", "auto", "-o", faint.string(), "--size", "96x96", "--no-cache", "-q"}).exitCode, 0);
  ASSERT_EQ(test::runLhvis({"render", phantom, "--tf", "auto", "-o", opaque.string(), "--size", "96x96", "--no-cache", "-q",
                            "--no-holders-apart"})
                .exitCode,
            0);
  EXPECT_TRUE(slurp(faint) != slurp(opaque));
}

TEST(CliAnalyze, OutputsListWritesThoseAndRemovesWhatAnEarlierRunLeft) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "24", "-o", phantom, "-q"}).exitCode, 0);
  const auto out = tmp / "out";
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", out.string(), "--no-cache", "-q"}).exitCode, 0);
  std::ofstream(out / "notes.txt") << "mine";
  const auto r = test::runLhvis({"analyze", phantom, "-o", out.string(), "--no-cache", "-q", "--outputs", "lh,tf,histograms"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  // The stale gradient_magnitude.nrrd, labels and pictures are gone; a file that is not an output stays.
  EXPECT_EQ(filesIn(out), (std::set<std::string>{"lh.nrrd", "tf.json", "lh_histogram.nrrd", "lh_histogram_mirrored.nrrd",
                                                 "report.json", "notes.txt"}));
  const auto j = nlohmann::json::parse(slurp(out / "report.json"));
  EXPECT_EQ(j["outputs"], nlohmann::json::array({"lh", "histograms", "tf", "report"}));
  EXPECT_EQ(j["timings_s"]["write_files"].size(), 4u);
}

// The groups stand in a list as well as alone: `classification` (labels, clusters, tf, report) with
// one more output. (They were accepted alone only, while the message for a list named them known.)
TEST(CliAnalyze, OutputsListMayHoldAGroup) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "20", "-o", phantom, "-q"}).exitCode, 0);
  const auto out = tmp / "out";
  const auto r = test::runLhvis(
      {"analyze", phantom, "-o", out.string(), "--no-cache", "-q", "--outputs", "classification,histogram_images"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_EQ(filesIn(out), (std::set<std::string>{"labels.nrrd", "labels.seg.nrrd", "labels.ctbl", "clusters.json",
                                                 "lh_clusters.png", "tf.json", "report.json", "lh_histogram.png",
                                                 "lh_histogram_gray.png", "lh_histogram_mirrored.png"}));
  const auto all = tmp / "all";
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", all.string(), "--no-cache", "-q", "--outputs", "lh,all"}).exitCode, 0);
  const auto every = tmp / "every";
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", every.string(), "--no-cache", "-q"}).exitCode, 0);
  EXPECT_EQ(filesIn(all), filesIn(every));
}

TEST(CliAnalyze, FieldEncodingGzipHoldsTheSameValues) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "balls", "--size", "36", "-o", phantom, "-q"}).exitCode, 0);
  const auto raw = tmp / "raw", gz = tmp / "gz";
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", raw.string(), "--no-cache", "-q"}).exitCode, 0);
  const auto r = test::runLhvis({"analyze", phantom, "-o", gz.string(), "--no-cache", "-q", "--field-encoding", "gzip"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  for (const char* f : {"lh.nrrd", "gradient_magnitude.nrrd"}) {
    EXPECT_NE(slurp(raw / f).find("encoding: raw\n"), std::string::npos) << f;
    EXPECT_NE(slurp(gz / f).find("encoding: gzip\n"), std::string::npos) << f;
    EXPECT_LT(fs::file_size(gz / f), fs::file_size(raw / f)) << f;
  }
  EXPECT_EQ(readVectorVolume(raw / "lh.nrrd", 2).data, readVectorVolume(gz / "lh.nrrd", 2).data);
  const Volume a = readVolume(raw / "gradient_magnitude.nrrd"), b = readVolume(gz / "gradient_magnitude.nrrd");
  ASSERT_EQ(a.byteSize(), b.byteSize());
  EXPECT_EQ(0, std::memcmp(a.bytes(), b.bytes(), a.byteSize()));
}

TEST(CliAnalyze, BadOutputsOrEncodingExitTwoWithOneLine) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "16", "-o", phantom, "-q"}).exitCode, 0);
  struct Case {
    std::vector<std::string> flags;
    std::vector<std::string> needles;
  } cases[] = {{{"--outputs", "lh,bogus"}, {"--outputs", "bogus"}},
               {{"--outputs", "lh,,tf"}, {"--outputs", "empty"}},
               {{"--outputs", "everything"}, {"--outputs", "everything"}},
               {{"--field-encoding", "zstd"}, {"--field-encoding zstd"}}};
  for (const auto& c : cases) {
    const auto out = tmp / "o";
    std::vector<std::string> args = {"analyze", phantom, "-o", out.string(), "--no-cache", "-q"};
    args.insert(args.end(), c.flags.begin(), c.flags.end());
    const auto r = test::runLhvis(args);
    EXPECT_EQ(r.exitCode, 2) << c.flags[1];
    for (const auto& n : c.needles) EXPECT_NE(r.err.find(n), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists(out / "report.json")) << "the flag is checked before any work";
  }
}

TEST(CliTrace, PrintsBothPathsAndWritesPlot) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "48", "--noise", "0", "-o", phantom, "-q"}).exitCode, 0);
  // (40, 24, 24) lies on the air|tissue interface of the 48^3 nested phantom (outer radius 17.3).
  const auto png = (tmp / "t.png").string();
  const auto r = test::runLhvis({"trace", phantom, "40", "24", "24", "-o", png, "--json", "--no-cache", "-q"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_NEAR(j["low"].get<double>(), 20.0, 6.0);
  EXPECT_NEAR(j["high"].get<double>(), 100.0, 6.0);
  EXPECT_GE(j["low_path"].size(), 2u);
  EXPECT_GE(j["high_path"].size(), 2u);
  EXPECT_TRUE(fs::exists(png));
  const auto bad = test::runLhvis({"trace", phantom, "99", "0", "0", "--no-cache", "-q"});
  EXPECT_EQ(bad.exitCode, 2);
  EXPECT_NE(bad.err.find("outside the volume"), std::string::npos);
}

// The kernel from the spread (the default; --no-kernel-from-spread turns it off): on a phantom
// blurred by 0.75 voxels the faint tails' cut follows the measured spread (report.json and a note
// say so; the kernel is never narrowed), the labels change, the histograms do not, and the folder
// opened again gives the option back; on a phantom blurred by 1.5 the kernel widens; on the
// container, whose strongest edges are the holder's thin walls, the spread is not measured and
// the analysis is the plain one's; on thick slices the spread is not measured (the matched kernel
// narrows z) and the tails' cut follows the narrowed axis' width instead (0.2, with a note).
TEST(CliAnalyze, KernelFromSpreadFollowsTheMeasuredSpreadByDefault) {
  test::TempDir tmp;
  const std::string phantom = (tmp / "sharp.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "48", "--blur", "0.75", "-o", phantom, "-q"}).exitCode, 0);
  const test::RunResult plain =
      test::runLhvis({"analyze", phantom, "-o", (tmp / "plain").string(), "--no-cache", "--no-kernel-from-spread"});
  ASSERT_EQ(plain.exitCode, 0) << plain.err;
  EXPECT_EQ(plain.err.find("point spread"), std::string::npos) << plain.err;
  const test::RunResult matched = test::runLhvis({"analyze", phantom, "-o", (tmp / "matched").string(), "--no-cache"});
  ASSERT_EQ(matched.exitCode, 0) << matched.err;
  EXPECT_NE(matched.err.find("note: the faint tails' cut 0.1"), std::string::npos) << matched.err;
  EXPECT_NE(matched.err.find("following the measured point spread of 0.7"), std::string::npos) << matched.err;
  const auto a = nlohmann::json::parse(slurp(tmp / "plain" / "report.json"))["parameters"];
  const auto b = nlohmann::json::parse(slurp(tmp / "matched" / "report.json"))["parameters"];
  EXPECT_FALSE(a.contains("kernel_from_spread"));
  EXPECT_FALSE(a.contains("point_spread_voxels"));
  EXPECT_EQ(a["kernel_sigma_voxels"][0].get<double>(), 1.0);
  EXPECT_TRUE(b["kernel_from_spread"].get<bool>());
  const double spread = b["point_spread_voxels"].get<double>();
  EXPECT_NEAR(spread, 0.75, 0.08);
  EXPECT_EQ(b["sigma"].get<double>(), 1.0);  // the requested one
  for (int i = 0; i < 3; ++i) EXPECT_EQ(b["kernel_sigma_voxels"][i].get<double>(), 1.0);  // never narrowed
  EXPECT_EQ(b["tail_relative_applied"].get<double>(), spreadTailCut(spread, 0.1));
  EXPECT_GT(spreadTailCut(spread, 0.1), 0.15);
  EXPECT_NE(b["canonical"].get<std::string>().find("kernel_from_spread=true"), std::string::npos);
  // The cut leaves the histograms and so the clusters as they were, and narrows the labels.
  EXPECT_TRUE(slurp(tmp / "plain" / "lh_histogram.nrrd") == slurp(tmp / "matched" / "lh_histogram.nrrd"));
  EXPECT_TRUE(slurp(tmp / "plain" / "labels.nrrd") != slurp(tmp / "matched" / "labels.nrrd"));
  Session s = Session::openAnalysisFolder(tmp / "matched");
  EXPECT_TRUE(s.analysisOptions().kernelFromSpread);
  EXPECT_EQ(s.analyze().derivatives.sigma, 1.0);
  EXPECT_EQ(s.analyze().tailRelativeApplied, b["tail_relative_applied"].get<double>());
  ASSERT_TRUE(s.analyze().pointSpread.has_value());
  EXPECT_EQ(s.analyze().pointSpread->sigma, spread);

  const std::string wide = (tmp / "wide.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "48", "--blur", "1.5", "-o", wide, "-q"}).exitCode, 0);
  const test::RunResult blurred =
      test::runLhvis({"analyze", wide, "-o", (tmp / "wide").string(), "--no-cache"});
  ASSERT_EQ(blurred.exitCode, 0) << blurred.err;
  const auto wb = nlohmann::json::parse(slurp(tmp / "wide" / "report.json"))["parameters"];
  EXPECT_NEAR(wb["point_spread_voxels"].get<double>(), 1.5, 0.1);
  EXPECT_EQ(wb["kernel_sigma_voxels"][0].get<double>(), std::min(1.5, wb["point_spread_voxels"].get<double>()));
  EXPECT_EQ(wb["tail_relative_applied"].get<double>(), 0.1);
  EXPECT_NE(blurred.err.find("note: the derivative kernel's sigma 1."), std::string::npos) << blurred.err;

  const std::string container = (tmp / "container.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "container", "--size", "48", "-o", container, "-q"}).exitCode, 0);
  const test::RunResult walls =
      test::runLhvis({"analyze", container, "-o", (tmp / "walls").string(), "--no-cache"});
  ASSERT_EQ(walls.exitCode, 0) << walls.err;
  EXPECT_EQ(walls.err.find("point spread"), std::string::npos) << walls.err;  // nothing changed, nothing said
  const auto w = nlohmann::json::parse(slurp(tmp / "walls" / "report.json"))["parameters"];
  EXPECT_TRUE(w["point_spread_voxels"].is_null());
  EXPECT_EQ(w["kernel_sigma_voxels"][0].get<double>(), 1.0);
  EXPECT_EQ(w["tail_relative_applied"].get<double>(), 0.1);

  const std::string thick = (tmp / "thick.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "48,48,20", "--spacing", "1,1,2.5", "-o", thick, "-q"}).exitCode, 0);
  const test::RunResult slices =
      test::runLhvis({"analyze", thick, "-o", (tmp / "thick").string(), "--no-cache"});
  ASSERT_EQ(slices.exitCode, 0) << slices.err;
  EXPECT_EQ(slices.err.find("point spread"), std::string::npos) << slices.err;
  const auto t = nlohmann::json::parse(slurp(tmp / "thick" / "report.json"))["parameters"];
  EXPECT_EQ(t["sigma"].get<double>(), 1.0);
  // There the tails' cut follows the width across the slices the matched kernel narrowed.
  EXPECT_NE(slices.err.find("note: the faint tails' cut 0.2, following the edges' width across the slices"), std::string::npos)
      << slices.err;
  EXPECT_DOUBLE_EQ(t["tail_relative_applied"].get<double>(), 0.2);
  EXPECT_LT(t["kernel_axis_scale"][2].get<double>(), 0.6);
  const test::RunResult kept =
      test::runLhvis({"analyze", thick, "-o", (tmp / "thick-kept").string(), "--no-cache", "--no-kernel-from-spread"});
  ASSERT_EQ(kept.exitCode, 0) << kept.err;
  EXPECT_EQ(kept.err.find("faint tails' cut"), std::string::npos) << kept.err;
  EXPECT_TRUE(slurp(tmp / "thick" / "labels.nrrd") != slurp(tmp / "thick-kept" / "labels.nrrd"));
}

// The tails from the noise (the default): the tails' threshold is lowered on the five materials
// (noise 0.015 of the air-d contrast) and the command says so on stderr; --no-tail-from-noise keeps
// it. report.json keeps the requested threshold, the one applied and the noise it came from, and
// the folder opened again gives them back. The histograms, which count the tail voxels as the
// thesis' threshold does, are the same; the labels are not (b|c, the weakest boundary, reaches
// further out; on the nested spheres, whose boundaries are twice as strong, the relative cut keeps
// every label).
TEST(CliAnalyze, TailsFromTheNoiseByDefaultOffWithAFlag) {
  test::TempDir tmp;
  const std::string phantom = (tmp / "five.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "five", "--size", "48", "-o", phantom, "-q"}).exitCode, 0);
  const test::RunResult plain =
      test::runLhvis({"analyze", phantom, "-o", (tmp / "plain").string(), "--no-cache", "--no-tail-from-noise"});
  ASSERT_EQ(plain.exitCode, 0) << plain.err;
  EXPECT_EQ(plain.err.find("faint tails"), std::string::npos) << plain.err;
  const test::RunResult noise = test::runLhvis({"analyze", phantom, "-o", (tmp / "noise").string(), "--no-cache"});
  ASSERT_EQ(noise.exitCode, 0) << noise.err;
  EXPECT_NE(noise.err.find("note: the faint tails traced down to |g| 0.00"), std::string::npos) << noise.err;
  const auto a = nlohmann::json::parse(slurp(tmp / "plain" / "report.json"))["parameters"];
  const auto b = nlohmann::json::parse(slurp(tmp / "noise" / "report.json"))["parameters"];
  EXPECT_FALSE(a["tail_from_noise"].get<bool>());
  EXPECT_EQ(a["tail_threshold_applied"].get<double>(), 0.01);
  EXPECT_FALSE(a.contains("noise_sigma"));
  EXPECT_TRUE(b["tail_from_noise"].get<bool>());
  EXPECT_EQ(b["tail_threshold"].get<double>(), 0.01);
  EXPECT_GT(b["tail_threshold_applied"].get<double>(), 0.005);
  EXPECT_LT(b["tail_threshold_applied"].get<double>(), 0.0085);
  // The phantom's noise: 0.015 of the air-d contrast (210), with the rounding to uint8: 3.16; the
  // boundaries' cubes add a few percent.
  EXPECT_NEAR(b["noise_sigma"].get<double>(), 3.16 * 1.04, 0.2);
  EXPECT_NE(b["canonical"].get<std::string>().find("tail_from_noise=true"), std::string::npos);
  EXPECT_EQ(a["canonical"].get<std::string>().find("tail_from_noise"), std::string::npos);
  EXPECT_TRUE(slurp(tmp / "plain" / "lh_histogram.nrrd") == slurp(tmp / "noise" / "lh_histogram.nrrd"));
  EXPECT_TRUE(slurp(tmp / "plain" / "labels.nrrd") != slurp(tmp / "noise" / "labels.nrrd"));
  Session s = Session::openAnalysisFolder(tmp / "noise");
  EXPECT_TRUE(s.analysisOptions().tailFromNoise);
  EXPECT_EQ(s.analysisOptions().lh.tailGradientThreshold, 0.01);
  EXPECT_EQ(s.analyze().tailThreshold, b["tail_threshold_applied"].get<double>());
  EXPECT_EQ(s.analyze().noise.sigma, b["noise_sigma"].get<double>());
  // --method thesis has no tails to lower.
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", (tmp / "thesis").string(), "--no-cache", "-q", "--method", "thesis",
                            "--outputs", "classification"}).exitCode, 0);
  const auto t = nlohmann::json::parse(slurp(tmp / "thesis" / "report.json"))["parameters"];
  EXPECT_FALSE(t["tail_from_noise"].get<bool>());
  EXPECT_EQ(t["tail_threshold_applied"].get<double>(), 0.0);
  EXPECT_EQ(t["despike"].get<double>(), 0.0);
  // A despike outside [0, 1]: one message naming the flag, exit status 2, no folder.
  const test::RunResult bad = test::runLhvis({"analyze", phantom, "-o", (tmp / "bad").string(), "--no-cache", "--despike", "2"});
  EXPECT_EQ(bad.exitCode, 2);
  EXPECT_NE(bad.err.find("--despike"), std::string::npos) << bad.err;
  EXPECT_FALSE(fs::exists(tmp / "bad" / "report.json"));
}

}  // namespace
// --thin-layer: the thin layer phantom's one air|bone cluster becomes air|skin and skin|bone;
// report.json records the layer as given and as applied, `lhvis cluster` on the folder keeps it,
// and a layer that is not a number, or outside its sides, is the user's error (exit 2, naming the
// flag).
TEST(CliAnalyze, ThinLayerSplitsTheSkinsBoundaryAndBadOnesAreRefused) {
  test::TempDir tmp;
  const std::string phantom = (tmp / "thin48.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--kind", "thinlayer", "--size", "48", "-o", phantom, "-q"}).exitCode, 0);
  const auto plain = test::runLhvis({"analyze", phantom, "-o", (tmp / "plain").string(), "--no-cache", "-q", "--outputs", "classification"});
  ASSERT_EQ(plain.exitCode, 0) << plain.err;
  const auto layered = test::runLhvis({"analyze", phantom, "-o", (tmp / "layer").string(), "--no-cache", "-q", "--outputs",
                                       "classification", "--thin-layer", "100"});
  ASSERT_EQ(layered.exitCode, 0) << layered.err;
  auto boundaries = [](const nlohmann::json& clusters) {
    std::vector<std::string> names;
    for (const auto& c : clusters["clusters"])
      if (c["name"].get<std::string>().rfind("boundary", 0) == 0) names.push_back(c["name"].get<std::string>());
    std::sort(names.begin(), names.end());
    return names;
  };
  const auto a = nlohmann::json::parse(slurp(tmp / "plain" / "clusters.json"));
  const auto b = nlohmann::json::parse(slurp(tmp / "layer" / "clusters.json"));
  ASSERT_EQ(boundaries(a).size(), 1u);
  EXPECT_EQ(boundaries(b), (std::vector<std::string>{"boundary 100|201", "boundary 18|100"}));
  const auto ra = nlohmann::json::parse(slurp(tmp / "plain" / "report.json"));
  const auto rb = nlohmann::json::parse(slurp(tmp / "layer" / "report.json"));
  // The skin's one blurred edge measures a spread of 1.3, which widens the kernel, but not where
  // the layer is named: its width is the layer's as much as the blur's.
  EXPECT_GT(ra["parameters"]["point_spread_voxels"].get<double>(), 1.2);
  EXPECT_GT(ra["parameters"]["kernel_sigma_voxels"][0].get<double>(), 1.2);
  EXPECT_EQ(rb["parameters"]["point_spread_voxels"], ra["parameters"]["point_spread_voxels"]);
  EXPECT_EQ(rb["parameters"]["kernel_sigma_voxels"][0].get<double>(), 1.0);
  EXPECT_FALSE(ra["parameters"].contains("thin_layers"));
  EXPECT_EQ(rb["parameters"]["thin_layers"], nlohmann::json::array({"100"}));
  ASSERT_EQ(rb["parameters"]["thin_layers_applied"].size(), 1u);
  EXPECT_EQ(rb["parameters"]["thin_layers_applied"][0].get<std::string>().rfind("100:", 0), 0u);
  // Re-clustered in the folder: the LH values are the layered ones, and the report keeps the layer.
  const auto again = test::runLhvis({"cluster", (tmp / "layer").string(), "-q"});
  ASSERT_EQ(again.exitCode, 0) << again.err;
  EXPECT_EQ(boundaries(nlohmann::json::parse(slurp(tmp / "layer" / "clusters.json"))), boundaries(b));
  EXPECT_EQ(nlohmann::json::parse(slurp(tmp / "layer" / "report.json"))["parameters"]["thin_layers"], rb["parameters"]["thin_layers"]);
  const auto word = test::runLhvis({"analyze", phantom, "-o", (tmp / "w").string(), "--no-cache", "--thin-layer", "skin"});
  EXPECT_EQ(word.exitCode, 2);
  EXPECT_NE(word.err.find("--thin-layer skin"), std::string::npos) << word.err;
  EXPECT_FALSE(fs::exists(tmp / "w" / "clusters.json"));
  const auto outside = test::runLhvis({"analyze", phantom, "-o", (tmp / "o").string(), "--no-cache", "--thin-layer", "100:150:200"});
  EXPECT_EQ(outside.exitCode, 2);
  EXPECT_NE(outside.err.find("--thin-layer"), std::string::npos) << outside.err;
  EXPECT_NE(outside.err.find("between its sides"), std::string::npos) << outside.err;
}

}  // namespace lhvis
