// Byte-for-byte identity of the command line's outputs with a recorded baseline: every file that
// `lhvis analyze`, `cluster`, `sweep`, `render` and `trace` write, on three phantoms and (when
// ../shared/data is there) three real scans, hashed with SHA-256 and compared with
// tests/golden/cli_outputs/NAME.sha256.
//
// The baselines were written by the program as it was before the session layer (issue 9), so
// this test proves that moving the pipeline into the library changed no output. A change that
// means to change an output updates the baseline in the same commit, and says why.
//
// lh.nrrd, gradient_magnitude.nrrd and labels.nrrd are compared by their values, not their bytes
// (valueHash): since issue 11 the first two are written raw by default and large label volumes are
// compressed with ISA-L instead of zlib, which changes their bytes and nothing they hold. Their
// entries were recorded after checking that the baseline program's files give the same value
// hashes as the new program's (LHVIS_GOLDEN_EXE=<the earlier build>, then the new one).
//
// A missing or differing entry fails and writes the candidate manifest to
// <build>/golden/cli_outputs/NAME.sha256. LHVIS_UPDATE_GOLDEN=1 writes the baselines in place;
// LHVIS_GOLDEN_EXE=/path/to/lhvis runs another build of the program instead (to record a baseline
// with an earlier build).
#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

std::string sha256OfText(const std::string& text, const fs::path& scratch) {
  std::ofstream(scratch, std::ios::binary) << text;
  return test::sha256(scratch);
}

// The files compared by their values (test::nrrdValueHash), not their bytes.
const std::set<std::string> kValueHashed = {"lh.nrrd", "gradient_magnitude.nrrd", "labels.nrrd"};

// Drops the lines of s that contain any of the words (timings, temporary paths).
std::string withoutLines(const std::string& s, const std::vector<std::string>& words) {
  std::istringstream in(s);
  std::string line, out;
  while (std::getline(in, line)) {
    bool drop = false;
    for (const auto& w : words) drop = drop || line.find(w) != std::string::npos;
    if (!drop) out += line + "\n";
  }
  return out;
}

struct DataSet {
  std::string name;
  std::string input;                 // relative to ../shared/data; empty for a phantom
  std::vector<std::string> phantom;  // `lhvis phantom` arguments (without -o)
  std::array<int, 3> traceVoxel;
};

std::vector<DataSet> dataSets() {
  return {
      {"nested", "", {"--kind", "nested", "--size", "64"}, {20, 32, 32}},
      {"balls", "", {"--kind", "balls", "--size", "48,40,36", "--spacing", "1,1.2,1.5"}, {12, 20, 18}},
      {"junction_hu", "", {"--kind", "junction", "--size", "40", "--type", "int16"}, {20, 10, 20}},
      {"tooth", "tooth/tooth.nrrd", {}, {30, 47, 80}},
      {"engine", "engine/engine_256x256x128_uint8.nhdr", {}, {60, 128, 64}},
      {"headsq", "headsq/headsq_64x64x93_int16.nhdr", {}, {32, 10, 46}},
  };
}

class CliOutputs : public ::testing::TestWithParam<DataSet> {};

TEST_P(CliOutputs, AreByteIdenticalToTheBaseline) {
  const DataSet& ds = GetParam();
  if (!ds.input.empty()) LHVIS_REQUIRE_DATA();
  const char* exeEnv = std::getenv("LHVIS_GOLDEN_EXE");
  const std::string exe = exeEnv ? exeEnv : LHVIS_EXE;
  test::TempDir tmp;
  const fs::path w = tmp.path();
  const std::string cache = (w / "cache").string();
  std::string input = ds.input.empty() ? (w / (ds.name + ".nrrd")).string() : test::dataPath(ds.input).string();

  std::map<std::string, std::string> got;  // "step/file" -> sha256
  auto run = [&](const std::string& step, std::vector<std::string> args, const std::vector<std::string>& files,
                 const fs::path& dir) {
    args.push_back("--quiet");
    const test::RunResult r = test::runProgram(exe, args);
    EXPECT_EQ(r.exitCode, 0) << step << ": " << r.err;
    for (const auto& f : files)
      got[step + "/" + f] = kValueHashed.count(f) ? test::nrrdValueHash(dir / f) : test::sha256(dir / f);
    return r;
  };
  if (ds.input.empty()) {
    std::vector<std::string> args = {"phantom"};
    args.insert(args.end(), ds.phantom.begin(), ds.phantom.end());
    args.insert(args.end(), {"-o", input});
    run("phantom", args, {ds.name + ".nrrd"}, w);
  }
  const std::vector<std::string> classified = {"clusters.json", "tf.json", "labels.nrrd", "labels.ctbl", "lh_clusters.png"};
  std::vector<std::string> analyzed = classified;
  analyzed.insert(analyzed.end(), {"lh.nrrd", "gradient_magnitude.nrrd", "lh_histogram.nrrd", "lh_histogram_mirrored.nrrd",
                                   "lh_histogram.png", "lh_histogram_gray.png", "lh_histogram_mirrored.png"});
  const fs::path a = w / "a", b = w / "b";
  run("analyze", {"analyze", input, "-o", a.string(), "--cache-dir", cache}, analyzed, a);
  run("analyze_variant",
      {"analyze", input, "-o", b.string(), "--cache-dir", cache, "--mirrored", "--kernel", "normal", "--bandwidth", "0.15",
       "--split-connected", "--min-component-size", "50", "--min-cluster-voxels", "0.001", "--min-cluster-size", "2",
       "--derivative", "sobel", "--integrator", "rk2"},
      classified, b);
  run("render_auto",
      {"render", input, "--tf", "auto", "-o", (w / "auto.png").string(), "--size", "96x96", "--azimuth", "30", "--elevation",
       "20", "--save-tf", (w / "saved_tf.json").string(), "--cache-dir", cache},
      {"auto.png", "saved_tf.json"}, w);
  run("render_auto_mirrored_mip",
      {"render", input, "--tf", "auto", "--mirrored", "--mode", "mip", "-o", (w / "mip.png").string(), "--size", "64x64",
       "--bandwidth", "0.25", "--cache-dir", cache},
      {"mip.png"}, w);
  run("render_lh_file",
      {"render", input, "--tf", (a / "tf.json").string(), "-o", (w / "lhfile.png").string(), "--size", "80x64", "--mode", "btf",
       "--no-shading", "--elevation", "-15", "--cache-dir", cache},
      {"lhfile.png"}, w);
  run("cluster_split", {"cluster", a.string(), "--bandwidth", "0.1", "--split-connected", "--cache-dir", cache}, classified, a);
  run("cluster_mirrored_bins",
      {"cluster", a.string(), "--mirrored", "--bandwidth-in-bins", "--bandwidth", "20", "--histogram-size", "64",
       "--min-cluster-size", "4", "--cache-dir", cache},
      classified, a);
  {
    const auto r = run("sweep",
                       {"sweep", input, "-o", (w / "sweep.png").string(), "--json", "--from", "0.1", "--to", "0.3", "--by", "0.1",
                        "--cache-dir", cache},
                       {"sweep.png"}, w);
    got["sweep/stdout"] = sha256OfText(withoutLines(r.out, {"\"seconds\""}), w / "stdout.txt");
  }
  {
    const std::string x = std::to_string(ds.traceVoxel[0]), y = std::to_string(ds.traceVoxel[1]),
                      z = std::to_string(ds.traceVoxel[2]);
    const auto r = run("trace", {"trace", input, x, y, z, "-o", (w / "trace.png").string(), "--json", "--cache-dir", cache},
                       {"trace.png"}, w);
    got["trace/stdout"] = sha256OfText(withoutLines(r.out, {"\"plot\""}), w / "stdout.txt");
    const auto t = test::runProgram(exe, {"trace", input, x, y, z, "-o", (w / "trace.png").string(), "--cache-dir", cache});
    ASSERT_EQ(t.exitCode, 0) << t.err;
    got["trace/stdout_text"] = sha256OfText(withoutLines(t.out, {"profile plot:"}), w / "stdout.txt");
  }
  if (HasFailure()) return;

  std::string manifest;
  for (const auto& [k, v] : got) manifest += v + "  " + k + "\n";
  const fs::path baseline = test::sourceDir() / "tests" / "golden" / "cli_outputs" / (ds.name + ".sha256");
  if (std::getenv("LHVIS_UPDATE_GOLDEN")) {
    fs::create_directories(baseline.parent_path());
    std::ofstream(baseline) << manifest;
    GTEST_SKIP() << "wrote " << baseline;
  }
  const std::map<std::string, std::string> want = test::readManifest(baseline);
  if (test::kSanitizerBuild) {
    // The baselines hold the release build's floating-point results; an instrumented build
    // (other optimisation) runs every command under the sanitizer and checks that it wrote every
    // file the baseline lists, but not their bytes.
    for (const auto& [k, v] : want) EXPECT_TRUE(got.count(k)) << ds.name << ": " << k << " was not written";
    for (const auto& [k, v] : got) EXPECT_NE(v, "missing") << ds.name << ": " << k;
    if (!HasFailure()) GTEST_SKIP() << "sanitizer build: every command ran and wrote its files; bytes are compared by release builds";
    return;
  }
  bool same = want.size() == got.size();
  for (const auto& [k, v] : got) {
    const auto it = want.find(k);
    if (it == want.end()) {
      ADD_FAILURE() << ds.name << ": " << k << " has no baseline";
      same = false;
    } else if (it->second != v) {
      ADD_FAILURE() << ds.name << ": " << k << " differs from the baseline";
      same = false;
    }
  }
  EXPECT_EQ(want.size(), got.size()) << "entries in " << baseline;
  if (!same) {
    const fs::path out = fs::path(LHVIS_BINARY_DIR) / "golden" / "cli_outputs";
    fs::create_directories(out);
    std::ofstream(out / (ds.name + ".sha256")) << manifest;
    std::printf("candidate manifest: %s\n", (out / (ds.name + ".sha256")).c_str());
  }
}

INSTANTIATE_TEST_SUITE_P(Baseline, CliOutputs, ::testing::ValuesIn(dataSets()),
                         [](const ::testing::TestParamInfo<DataSet>& i) { return i.param.name; });

}  // namespace
}  // namespace lhvis
