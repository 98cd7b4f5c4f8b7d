// Hostile command lines (issue 12): every numeric flag of every subcommand given nan, inf, -inf,
// zero, negative, huge, tiny or text, work far beyond what is sane, files that are not files, and
// file system errors. Each must end at once with exit status 2 and exactly one line on stderr that
// names the flag or the file, through the real executable.
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "support.hpp"

namespace lhvis::test {
namespace {
namespace fs = std::filesystem;

// Each run is killed after this long (timeout's exit status 124 then fails the test).
constexpr const char* kTimeout = "timeout -s KILL 60";

struct Outcome {
  RunResult run;
  double seconds = 0;
};

Outcome run(const std::vector<std::string>& args) {
  const auto t0 = std::chrono::steady_clock::now();
  Outcome o;
  o.run = runLhvis(args, kTimeout);
  o.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return o;
}

std::string describe(const std::vector<std::string>& args) {
  std::string s = "lhvis";
  for (const auto& a : args) s += " " + a;
  return s;
}

// Exit 2, one line "lhvis: <subject>...", where the line starts with "lhvis: " + subject, within
// a few seconds (the inputs are tiny: anything slower did the work instead of refusing it).
void expectRefused(const std::vector<std::string>& args, const std::string& subject, double maxSeconds = 10) {
  const Outcome o = run(args);
  const std::string what = describe(args);
  EXPECT_EQ(o.run.exitCode, 2) << what << "\nstderr: " << o.run.err;
  ASSERT_FALSE(o.run.err.empty()) << what;
  EXPECT_EQ(o.run.err.back(), '\n') << what;
  EXPECT_EQ(o.run.err.find('\n'), o.run.err.size() - 1) << what << ": more than one line:\n" << o.run.err;
  EXPECT_EQ(o.run.err.rfind("lhvis: " + subject, 0), 0u) << what << "\nstderr: " << o.run.err;
  EXPECT_EQ(o.run.err.find("internal error"), std::string::npos) << what << "\nstderr: " << o.run.err;
  EXPECT_LT(o.seconds, maxSeconds) << what;
}

void expectContains(const std::vector<std::string>& args, const std::string& part) {
  const Outcome o = run(args);
  EXPECT_NE(o.run.err.find(part), std::string::npos) << describe(args) << "\nstderr: " << o.run.err;
}

class HostileCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    volume_ = (*dir_ / "p.nrrd").string();
    const RunResult p = runLhvis({"phantom", "--size", "24", "-q", "-o", volume_});
    ASSERT_EQ(p.exitCode, 0) << p.err;
    tf_ = (*dir_ / "tf.json").string();
    std::ofstream(tf_) << R"({"format":"lhvis-tf","version":1,"kind":"1d","points":[)"
                       << R"({"value":0,"color":[0,0,0],"opacity":0},{"value":255,"color":[1,1,1],"opacity":1}]})";
    analysis_ = (*dir_ / "an").string();
    const RunResult a = runLhvis({"analyze", volume_, "-o", analysis_, "-q", "--no-cache", "--outputs", "lh,labels,clusters,tf,report"});
    ASSERT_EQ(a.exitCode, 0) << a.err;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  std::string out(const std::string& name) const { return (*dir_ / name).string(); }

  static TempDir* dir_;
  static std::string volume_, tf_, analysis_;
};
TempDir* HostileCli::dir_ = nullptr;
std::string HostileCli::volume_, HostileCli::tf_, HostileCli::analysis_;

const std::vector<std::string> kBadReals = {"nan", "inf", "-inf", "-4", "1e300", "abc"};

// --- 1. one validation of every numeric option --------------------------------------------------

TEST_F(HostileCli, AnalysisFlagsRefuseNonFiniteAndOutOfRangeValues) {
  const std::vector<std::string> flags = {"--sigma", "--step", "--max-length", "--gradient-threshold",
                                          "--monotonic-threshold", "--rise-threshold", "--bandwidth",
                                          "--min-cluster-size", "--min-cluster-voxels"};
  for (const std::string& flag : flags)
    for (const std::string& v : kBadReals)
      expectRefused({"analyze", volume_, "-o", out("a1"), "-q", "--no-cache", flag, v}, flag);
  // Integers: text, fractions and out-of-range values.
  for (const std::string flag : {"--radius", "--lh-bins", "--histogram-size", "--min-component-size", "--threads"})
    for (const std::string v : {"nan", "abc", "1e-12", "-4"}) {
      if (v == std::string("-4") && flag == std::string("--min-component-size")) continue;  // tested below
      expectRefused({"analyze", volume_, "-o", out("a1"), "-q", "--no-cache", flag, v}, flag);
    }
  expectRefused({"analyze", volume_, "-o", out("a1"), "-q", "--no-cache", "--min-component-size", "-4"}, "--min-component-size");
  EXPECT_FALSE(fs::exists(out("a1"))) << "nothing is written for a refused option";
}

TEST_F(HostileCli, MessagesSayWhatIsWrongWithTheValueAsTyped) {
  auto a = [&](const std::string& flag, const std::string& v) {
    return std::vector<std::string>{"analyze", volume_, "-o", out("a2"), "-q", "--no-cache", flag, v};
  };
  expectContains(a("--sigma", "nan"), "--sigma: nan is not a number; expected [0.1, 16] voxels");
  expectContains(a("--sigma", "inf"), "--sigma: inf is not finite; expected [0.1, 16] voxels");
  expectContains(a("--sigma", "1e-12"), "--sigma: 1e-12 is outside [0.1, 16] voxels");
  expectContains(a("--radius", "-4"), "--radius: -4 is outside 0..64 voxels");
  expectContains(a("--bandwidth", "nan"), "--bandwidth: nan is not a number");
  expectContains(a("--step", "1e300"), "--step: 1e+300 is outside [0.001, 64] voxels");
  expectContains(a("--threads", "-4"), "--threads: -4 is outside 0..1024 threads");
  expectContains({"phantom", "--seed", "-4", "-q", "-o", out("s.nrrd")}, "--seed: -4 must not be negative");
  expectContains({"phantom", "--kind", "container", "--tilt", "20", "-q", "-o", out("t.nrrd")}, "--tilt: 20 is outside [0, 12] degrees");
  expectContains({"phantom", "--kind", "nested", "--tilt", "5", "-q", "-o", out("t.nrrd")}, "--tilt: only the container's holder can be tilted");
  expectContains({"phantom", "--kind", "thinlayer", "--layer", "0.5", "-q", "-o", out("t.nrrd")}, "--layer: 0.5 is outside [1, 16] voxels");
  expectContains({"phantom", "--kind", "nested", "--layer", "4", "-q", "-o", out("t.nrrd")}, "--layer: only the thin layer and the head have a skin");
  EXPECT_FALSE(fs::exists(out("t.nrrd")));
}

TEST_F(HostileCli, RenderFlagsRefuseNonFiniteAndOutOfRangeValues) {
  auto r = [&](const std::string& flag, const std::string& v) {
    return std::vector<std::string>{"render", volume_, "--tf", tf_, "-o", out("r.png"), "-q", "--no-cache", "--size", "16x16", flag, v};
  };
  for (const std::string flag : {"--azimuth", "--elevation", "--roll", "--zoom", "--fov", "--step", "--lh-step"})
    for (const std::string& v : kBadReals) {
      const bool angle = flag == "--azimuth" || flag == "--elevation" || flag == "--roll";
      if (!(angle && v == "-4")) expectRefused(r(flag, v), flag);  // -4 degrees is a fine angle
    }
  // Values that are finite and of the right sign but not sane: a blank or degenerate picture before.
  for (const auto& [flag, v] : std::vector<std::pair<std::string, std::string>>{
           {"--zoom", "1e-12"}, {"--zoom", "1e300"}, {"--fov", "1e-12"}, {"--azimuth", "1e300"}, {"--step", "1e-12"}})
    expectRefused(r(flag, v), flag);
  for (const std::string v : {"nan,0,1", "inf,0,1", "1e300,1e300,1e300", "0,0,0"}) expectRefused(r("--light", v), "--light");
  for (const std::string v : {"nan,0,1", "1e300,1e300,1e300"}) expectRefused(r("--front", v), "--front");
  for (const std::string v : {"nan", "-4", "abc", "1e300"}) expectRefused(r("--turntable", v), "--turntable");
  for (const std::string v : {"0x16", "-4x16", "nanx16", "16x", "99999999999x16"}) expectRefused(r("--size", v), "--size");
  EXPECT_FALSE(fs::exists(out("r.png")));
}

TEST_F(HostileCli, SweepFlagsAreNamedOneByOne) {
  for (const std::string flag : {"--from", "--to", "--by"})
    for (const std::string& v : kBadReals)
      expectRefused({"sweep", volume_, "-o", out("s.png"), "-q", "--no-cache", flag, v}, flag);
  expectRefused({"sweep", volume_, "-o", out("s.png"), "-q", "--no-cache", "--by", "0"}, "--by");
  expectRefused({"sweep", volume_, "-o", out("s.png"), "-q", "--no-cache", "--from", "0.5", "--to", "0.2"}, "--to");
}

TEST_F(HostileCli, ClusterRefusesOutOfRangeHistogramSizesInsteadOfUsingThem) {
  for (const std::string v : {"-4", "4", "1000", "nan", "abc"})
    expectRefused({"cluster", analysis_, "-q", "--no-cache", "--histogram-size", v}, "--histogram-size");
  for (const std::string& v : kBadReals) expectRefused({"cluster", analysis_, "-q", "--no-cache", "--bandwidth", v}, "--bandwidth");
  expectRefused({"cluster", analysis_, "-q", "--no-cache", "--min-cluster-size", "1e300"}, "--min-cluster-size");
}

TEST_F(HostileCli, PhantomTraceInfoAndViewFlags) {
  for (const std::string flag : {"--blur", "--noise"})
    for (const std::string& v : kBadReals) expectRefused({"phantom", "-q", "--size", "8", "-o", out("ph.nrrd"), flag, v}, flag);
  for (const std::string v : {"nan,1,1", "inf,1,1", "0,1,1", "1e300,1,1"})
    expectRefused({"phantom", "-q", "--size", "8", "-o", out("ph.nrrd"), "--spacing", v}, "--spacing");
  for (const std::string v : {"-4", "nan", "1e300", "3000000000,3000000000,3000000000"})
    expectRefused({"phantom", "-q", "-o", out("ph.nrrd"), "--size", v}, "--size");
  expectRefused({"phantom", "-q", "--size", "8", "-o", out("ph.nrrd"), "--seed", "-4"}, "--seed");
  EXPECT_FALSE(fs::exists(out("ph.nrrd")));
  expectRefused({"trace", volume_, "nan", "3", "3", "-q", "--no-cache", "-o", out("t.png")}, "");
  expectRefused({"trace", volume_, "3", "3", "3", "-q", "--no-cache", "-o", out("t.png"), "--max-length", "inf"}, "--max-length");
  for (const std::string v : {"nan", "0", "-4", "100000"}) expectRefused({"info", volume_, "--bins", v}, "--bins");
  for (const std::string v : {"nanx800", "0x800", "-4x800", "99999x800"}) expectRefused({"view", volume_, "--size", v}, "--size");
  expectRefused({"view", volume_, "--threads", "-4"}, "--threads");
}

// --- 2. work bounded by what the user asked for ----------------------------------------------------

TEST_F(HostileCli, WorkIsBoundedWithAClearRefusal) {
  expectRefused({"sweep", volume_, "-o", out("s.png"), "-q", "--no-cache", "--by", "1e-12"}, "--by");
  expectRefused({"sweep", volume_, "-o", out("s.png"), "-q", "--no-cache", "--from", "0.2", "--to", "0.2", "--by", "1e-300"}, "--by");
  expectRefused({"render", volume_, "--tf", tf_, "-o", out("r.png"), "-q", "--size", "8x8", "--turntable", "100000000"}, "--turntable");
  expectRefused({"render", volume_, "--tf", tf_, "-o", out("r.png"), "-q", "--size", "16384x16384"}, "--size");
  expectRefused({"render", volume_, "--tf", tf_, "-o", out("r.png"), "-q", "--size", "8x8", "--step", "1e300"}, "--step");
  expectRefused({"analyze", volume_, "-o", out("a3"), "-q", "--no-cache", "--radius", "1000000"}, "--radius");
  expectRefused({"analyze", volume_, "-o", out("a3"), "-q", "--no-cache", "--sigma", "1e-6"}, "--sigma");
  expectRefused({"analyze", volume_, "-o", out("a3"), "-q", "--no-cache", "--step", "1e-12"}, "--step");
  expectRefused({"analyze", volume_, "-o", out("a3"), "-q", "--no-cache", "--step", "0.001", "--max-length", "1000"},
                "--max-length");
  expectRefused({"analyze", volume_, "-o", out("a3"), "-q", "--no-cache", "--threads", "100000000"}, "--threads");
  EXPECT_FALSE(fs::exists(out("a3")));
}

TEST_F(HostileCli, TransferFunctionMustBeASmallRegularFile) {
  auto r = [&](const std::string& tf) {
    return std::vector<std::string>{"render", volume_, "--tf", tf, "-o", out("r.png"), "-q", "--size", "8x8"};
  };
  expectRefused(r("/dev/zero"), "/dev/zero: is not a regular file");
  const std::string fifo = out("fifo.json");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  expectRefused(r(fifo), fifo + ": is not a regular file");
  const std::string big = out("big.json");
  {
    std::ofstream f(big);
    f.seekp((std::streamoff{64} << 20) + 1);
    f << ' ';
  }
  expectRefused(r(big), big + ": 64.0 MiB is too large for a transfer function file");
  expectRefused(r(analysis_), analysis_ + ": is a folder");
  EXPECT_FALSE(fs::exists(out("r.png")));
}

TEST_F(HostileCli, ViewerScriptMustBeASmallRegularFile) {
  expectRefused({"view", volume_, "--script", "/dev/zero"}, "/dev/zero: is not a regular file");
}

// --- 3. exit status 2 for every user-caused error ------------------------------------------------

TEST_F(HostileCli, JsonNumbersOutOfRangeAreTheFilesFault) {
  const std::string lhvisTf = out("overflow.json");
  std::ofstream(lhvisTf) << R"({"format":"lhvis-tf","version":1e999,"kind":"1d"})";
  expectRefused({"render", volume_, "--tf", lhvisTf, "-o", out("r.png"), "-q", "--size", "8x8"}, lhvisTf + ": not valid JSON");
  const std::string preset = out("preset.json");
  std::ofstream(preset) << R"([{"Name":"x","RGBPoints":[0,1e999,0,0]}])";
  expectRefused({"render", volume_, "--tf", preset, "-o", out("r.png"), "-q", "--size", "8x8"}, preset + ": not valid JSON");
  const std::string deep = out("deep.json");
  std::ofstream(deep) << R"({"format":"lhvis-tf","version":1,"kind":"1d","points":[{"value":18446744073709551616,"color":[0,0,0],"opacity":0}]})";
  const Outcome o = run({"render", volume_, "--tf", deep, "-o", out("r.png"), "-q", "--size", "8x8"});
  EXPECT_NE(o.run.exitCode, 1) << o.run.err;
}

TEST_F(HostileCli, FileSystemErrorsEndWithExitTwoNamingThePath) {
  const std::string longName(300, 'a');
  const std::string loop1 = out("loop1"), loop2 = out("loop2");
  ASSERT_EQ(::symlink(loop2.c_str(), loop1.c_str()), 0);
  ASSERT_EQ(::symlink(loop1.c_str(), loop2.c_str()), 0);
  // Output paths: a name too long, a folder inside a symlink loop or a regular file.
  expectRefused({"render", volume_, "--tf", tf_, "-o", out(longName) + "/x.png", "-q", "--size", "8x8"}, out(longName));
  expectRefused({"analyze", volume_, "-o", out(longName), "-q", "--no-cache"}, out(longName));
  expectRefused({"analyze", volume_, "-o", loop1, "-q", "--no-cache"}, loop1);
  expectRefused({"analyze", volume_, "-o", volume_, "-q", "--no-cache"}, volume_);
  expectRefused({"analyze", volume_, "-o", out("a4"), "-q", "--cache-dir", out(longName)}, out(longName));
  // Inputs: a folder name too long, a loop.
  expectRefused({"cluster", out(longName), "-q"}, out(longName));
  expectRefused({"render", volume_, "--tf", loop1, "-o", out("r.png"), "-q", "--size", "8x8"}, loop1);
  expectRefused({"render", volume_, "--tf", out(longName), "-o", out("r.png"), "-q", "--size", "8x8"}, out(longName));
  expectRefused({"info", loop1}, loop1);
  // --save-tf into a folder that is a file.
  expectRefused({"render", volume_, "--tf", "auto", "--no-cache", "-o", out("r.png"), "-q", "--size", "8x8", "--save-tf",
                 volume_ + "/auto.json"},
                volume_ + "/auto.json");
}

TEST_F(HostileCli, PermissionDeniedIsTheUsersError) {
  if (::geteuid() == 0) GTEST_SKIP() << "root reads and writes everything";
  const std::string locked = out("locked");
  fs::create_directory(locked);
  const std::string tf = locked + "/tf.json";
  fs::copy_file(tf_, tf);
  ::chmod(locked.c_str(), 0);
  expectRefused({"render", volume_, "--tf", tf, "-o", out("r.png"), "-q", "--size", "8x8"}, tf);
  expectRefused({"analyze", volume_, "-o", locked + "/out", "-q", "--no-cache"}, locked + "/out");
  ::chmod(locked.c_str(), 0700);
}

}  // namespace
}  // namespace lhvis::test
