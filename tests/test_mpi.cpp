// `mpirun -np N lhvis analyze` (issue 15): 2 and 3 ranks (oversubscribed on CI's 2 cores) give the
// one-process folder byte for byte; a rank that fails (a payload corrupt in its slabs) or is
// killed ends every rank, with the failing rank's message and no file under a final name.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fstream>
#include <thread>

#include "core/phantom.hpp"
#include "io/writers.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

namespace fs = std::filesystem;

// Root may run mpirun in CI containers; oversubscription lets 3 ranks share 2 cores. Under the
// asan preset the ranks run without LeakSanitizer: OpenMPI leaks in MPI_Finalize from its
// dlopen'ed components, whose frames have no module name a suppression could match (memory
// errors are still reported).
const std::string kEnv =
    std::string("OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 "
                "OMPI_MCA_btl_vader_single_copy_mechanism=none") +
    (test::kSanitizerBuild ? " ASAN_OPTIONS=detect_leaks=0" : "");

#define LHVIS_REQUIRE_MPI()                                                                               \
  do {                                                                                                    \
    if (!LHVIS_TEST_MPI) GTEST_SKIP() << "lhvis was built without MPI (LHVIS_BUILD_MPI=OFF or no MPI)";   \
    if (std::system("command -v mpirun >/dev/null 2>&1") != 0) GTEST_SKIP() << "mpirun is not installed"; \
  } while (0)

std::string readAll(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The files under dir (the pyramid's folder included), relative; hidden: temporaries too.
std::vector<std::string> namesIn(const fs::path& dir, bool hidden) {
  std::vector<std::string> v;
  if (!fs::exists(dir)) return v;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (e.is_regular_file() && (hidden || n[0] != '.')) v.push_back(fs::relative(e.path(), dir).string());
  }
  std::sort(v.begin(), v.end());
  return v;
}

test::RunResult mpirun(int ranks, std::vector<std::string> args) {
  std::vector<std::string> all = {"-np", std::to_string(ranks), LHVIS_EXE};
  all.insert(all.end(), args.begin(), args.end());
  return test::runProgram("mpirun", all, kEnv);
}

// b may hold a pyramid that a (an in-core run) does not.
void expectSameFolders(const fs::path& a, const fs::path& b) {
  const auto names = namesIn(a, true);
  auto other = namesIn(b, true);
  std::erase_if(other, [](const std::string& n) { return n.starts_with("pyramid/"); });
  EXPECT_EQ(names, other);
  for (const std::string& n : names) {
    if (n != "report.json") {
      EXPECT_TRUE(readAll(a / n) == readAll(b / n)) << n << " differs";
    }
  }
}

fs::path phantomFile(const fs::path& dir, Dims dims, VoxelType type = VoxelType::UInt16,
                     PhantomKind kind = PhantomKind::NestedSpheres) {
  PhantomOptions p;
  p.kind = kind;
  p.dims = dims;
  p.type = type;
  p.noiseFraction = 0.03;
  const fs::path f = dir / "p.nrrd";
  writeNrrd(f, nrrdArrayOf(makePhantom(p)), true);
  return f;
}

TEST(MpiRanks, TwoRanksGiveTheOneProcessFolder) {
  LHVIS_REQUIRE_MPI();
  test::TempDir tmp;
  const fs::path in = phantomFile(tmp.path(), {48, 44, 60});
  ASSERT_EQ(test::runLhvis({"analyze", in.string(), "-o", (tmp.path() / "one").string(), "-q", "--no-cache"}).exitCode, 0);
  const auto r = mpirun(2, {"analyze", in.string(), "-o", (tmp.path() / "two").string(), "--no-cache"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_NE(r.err.find("on rank 0 of 2"), std::string::npos) << r.err;
  expectSameFolders(tmp.path() / "one", tmp.path() / "two");
  const auto report = nlohmann::json::parse(readAll(tmp.path() / "two" / "report.json"));
  EXPECT_EQ(report["streaming"]["ranks"], 2);
  EXPECT_EQ(report["streaming"]["slabs"], 2);
  // The pyramid the two ranks made together is the one process' streamed one.
  ASSERT_EQ(test::runLhvis({"analyze", in.string(), "-o", (tmp.path() / "slabs").string(), "-q", "--no-cache", "--slab-slices", "7"})
                .exitCode,
            0);
  ASSERT_TRUE(fs::exists(tmp.path() / "two" / "pyramid" / "level_1.nrrd"));
  EXPECT_TRUE(readAll(tmp.path() / "two" / "pyramid" / "level_1.nrrd") == readAll(tmp.path() / "slabs" / "pyramid" / "level_1.nrrd"));
}

TEST(MpiRanks, ThreeRanksWithBandsAndMirroredLabels) {
  LHVIS_REQUIRE_MPI();
  test::TempDir tmp;
  const fs::path in = phantomFile(tmp.path(), {40, 48, 52}, VoxelType::Int16);
  ASSERT_EQ(test::runLhvis({"analyze", in.string(), "-o", (tmp.path() / "one").string(), "-q", "--no-cache", "--mirrored"})
                .exitCode,
            0);
  const auto r = mpirun(3, {"analyze", in.string(), "-o", (tmp.path() / "three").string(), "--no-cache", "--mirrored",
                            "--slab-slices", "5", "--band-rows", "17"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  expectSameFolders(tmp.path() / "one", tmp.path() / "three");
  const auto report = nlohmann::json::parse(readAll(tmp.path() / "three" / "report.json"));
  EXPECT_EQ(report["streaming"]["ranks"], 3);
  EXPECT_GT(report["streaming"]["bands"].get<int>(), 1);
}

// The holders apart (on by default): rank 0 reads every rank's labels back and parts the holder.
TEST(MpiRanks, TwoRanksPartTheContainersHolderAsOneProcessDoes) {
  LHVIS_REQUIRE_MPI();
  test::TempDir tmp;
  const fs::path in = phantomFile(tmp.path(), {64, 64, 64}, VoxelType::UInt8, PhantomKind::Container);
  ASSERT_EQ(test::runLhvis({"analyze", in.string(), "-o", (tmp.path() / "one").string(), "-q", "--no-cache"}).exitCode, 0);
  const auto r = mpirun(2, {"analyze", in.string(), "-o", (tmp.path() / "two").string(), "--no-cache", "--slab-slices", "8"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  expectSameFolders(tmp.path() / "one", tmp.path() / "two");
  const auto clusters = nlohmann::json::parse(readAll(tmp.path() / "two" / "clusters.json"));
  EXPECT_TRUE(clusters["parameters"]["holders_apart"].get<bool>());
  EXPECT_TRUE(clusters["labels"].back()["holder"].get<bool>());
}

TEST(MpiRanks, RealScanTwoRanks) {
  LHVIS_REQUIRE_MPI();
  LHVIS_REQUIRE_DATA();
  test::TempDir tmp;
  const std::string in = test::dataPath("headsq/headsq_64x64x93_int16.nhdr").string();
  // headsq's skin hint, applied by the two ranks as in one process (the widths counted per
  // histogram cell, summed on rank 0): the same folder.
  ASSERT_EQ(test::runLhvis({"analyze", in, "-o", (tmp.path() / "one").string(), "-q", "--no-cache"}).exitCode, 0);
  const auto r = mpirun(2, {"analyze", in, "-o", (tmp.path() / "two").string(), "--no-cache", "--slab-slices", "10"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_NE(r.err.find("parted as --thin-layer 1106:176:2164 parts it"), std::string::npos) << r.err;
  expectSameFolders(tmp.path() / "one", tmp.path() / "two");
}

// The payload is corrupt only where rank 1's slabs are: rank 0 reads its part fine, and still
// every rank stops with rank 1's message, status 2, and the folder holds nothing.
TEST(MpiRanks, ARankWithABadPayloadEndsEveryRank) {
  LHVIS_REQUIRE_MPI();
  test::TempDir tmp;
  const fs::path good = phantomFile(tmp.path(), {48, 44, 60});
  std::string bytes = readAll(good);
  const std::size_t payload = bytes.find("\n\n") + 2, n = bytes.size() - payload;
  for (std::size_t k = payload + n * 7 / 10; k < payload + n * 7 / 10 + 64; ++k) bytes[k] = static_cast<char>(bytes[k] ^ 0x5a);
  const fs::path bad = tmp.path() / "bad.nrrd";
  std::ofstream(bad, std::ios::binary) << bytes;
  const fs::path out = tmp.path() / "out";
  const auto r = mpirun(2, {"analyze", bad.string(), "-o", out.string(), "--no-cache"});
  EXPECT_EQ(r.exitCode, 2) << r.err;
  EXPECT_NE(r.err.find("rank 1: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("bad.nrrd"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("corrupt"), std::string::npos) << r.err;
  EXPECT_TRUE(namesIn(out, true).empty()) << fmt::format("{}", fmt::join(namesIn(out, true), " "));
}

// SIGKILL of one rank while the LH pass runs: mpirun ends the job, nonzero; no file under a final
// name (a killed process leaves its temporaries, which the next run in the folder removes).
TEST(MpiRanks, AKilledRankEndsTheJobWithoutFinalFiles) {
  LHVIS_REQUIRE_MPI();
  test::TempDir tmp;
  const fs::path in = phantomFile(tmp.path(), {96, 96, 160});
  const fs::path out = tmp.path() / "out";
  const std::string script = fmt::format(
      "{} mpirun -np 2 '{}' analyze '{}' -o '{}' -q --no-cache --slab-slices 4 --band-rows 24 & job=$!; "
      "for i in $(seq 1 600); do ls -a '{}' 2>/dev/null | grep -q '^\\.lh\\.nrrd\\.tmp' && break; sleep 0.05; done; "
      "sleep 0.3; victim=$(pgrep -P $job -f 'lhvis' | tail -n 1); echo victim $victim; kill -9 $victim; wait $job; "
      "echo status $?",
      kEnv, LHVIS_EXE, in.string(), out.string(), out.string());
  const auto r = test::runProgram("bash", {"-c", script});
  EXPECT_NE(r.out.find("victim "), std::string::npos) << r.out << r.err;
  EXPECT_EQ(r.out.find("status 0"), std::string::npos) << r.out << r.err;
  EXPECT_TRUE(namesIn(out, false).empty()) << fmt::format("{}", fmt::join(namesIn(out, false), " "));
  // The next run in the folder cleans up and succeeds.
  const auto again = mpirun(2, {"analyze", in.string(), "-o", out.string(), "-q", "--no-cache", "--outputs", "classification"});
  ASSERT_EQ(again.exitCode, 0) << again.err;
  EXPECT_TRUE(fs::exists(out / "labels.nrrd"));
}

TEST(MpiRanks, GzipFieldsAreRefusedWithSeveralRanks) {
  LHVIS_REQUIRE_MPI();
  test::TempDir tmp;
  const fs::path in = phantomFile(tmp.path(), {32, 32, 32});
  const auto r = mpirun(2, {"analyze", in.string(), "-o", (tmp.path() / "o").string(), "--no-cache", "--field-encoding", "gzip"});
  EXPECT_EQ(r.exitCode, 2) << r.err;
  EXPECT_NE(r.err.find("--field-encoding"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace lhvis
