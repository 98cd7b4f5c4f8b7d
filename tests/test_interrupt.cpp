// Interruption and crash consistency: SIGINT and SIGTERM stop a run with exit status 130 and leave
// no temporaries; after SIGKILL the next run removes the stale ones (never those of a live
// process); an analysis folder without its report.json (or missing a file the report lists) is
// reported as incomplete; the cache's size cap counts every file in its folder.
#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "io/atomic_file.hpp"
#include "io/disk_cache.hpp"
#include "session/session.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;
using namespace std::chrono_literals;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The names of the AtomicFile temporaries in dir.
std::vector<std::string> temporariesIn(const fs::path& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string n = it->path().filename().string();
    if (n.find(".tmp-") != std::string::npos) names.push_back(n);
  }
  std::sort(names.begin(), names.end());
  return names;
}

constexpr int kKilledBy = 1000;

// lhvis started in the background (fork and exec), its stdout and stderr in files.
class Background {
 public:
  Background(const std::vector<std::string>& args, const std::map<std::string, std::string>& env, const fs::path& logDir)
      : err_(logDir / "stderr") {
    const fs::path out = logDir / "stdout";
    pid_ = ::fork();
    if (pid_ == 0) {
      for (const auto& [k, v] : env) ::setenv(k.c_str(), v.c_str(), 1);
      const int o = ::open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      const int e = ::open(err_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      const int in = ::open("/dev/null", O_RDONLY);
      ::dup2(o, 1);
      ::dup2(e, 2);
      ::dup2(in, 0);
      std::vector<std::string> all{LHVIS_EXE};
      all.insert(all.end(), args.begin(), args.end());
      std::vector<char*> argv;
      for (auto& a : all) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(LHVIS_EXE, argv.data());
      ::_exit(127);
    }
  }
  ~Background() {
    if (pid_ > 0 && !reaped_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  pid_t pid() const { return pid_; }
  bool running() {
    if (reaped_) return false;
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      reaped_ = true;
      status_ = status;
      return false;
    }
    return true;
  }
  void signal(int sig) { ::kill(pid_, sig); }
  // The exit status; kKilledBy + the signal when one ended it (not the shell's 128 + signal, which
  // for SIGINT would read as the 130 an orderly interruption exits with).
  int wait() {
    if (!reaped_) {
      ::waitpid(pid_, &status_, 0);
      reaped_ = true;
    }
    return WIFEXITED(status_) ? WEXITSTATUS(status_) : kKilledBy + (WIFSIGNALED(status_) ? WTERMSIG(status_) : 0);
  }
  std::string err() const { return slurp(err_); }

 private:
  pid_t pid_ = -1;
  fs::path err_;
  bool reaped_ = false;
  int status_ = 0;
};

// Waits (up to a minute) until pred holds or the process ended; whether pred held.
template <class Pred>
bool waitFor(Background& p, Pred pred) {
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  while (std::chrono::steady_clock::now() < deadline) {
    if (pred()) return true;
    if (!p.running()) return pred();
    std::this_thread::sleep_for(1ms);
  }
  return false;
}

// A process id that is not alive: a child that has exited and was reaped.
long deadPid() {
  const pid_t p = ::fork();
  if (p == 0) ::_exit(0);
  ::waitpid(p, nullptr, 0);
  return p;
}

void touch(const fs::path& p, std::size_t bytes = 16) {
  std::ofstream(p, std::ios::binary) << std::string(bytes, 'x');
}

int lineCount(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

// One phantom large enough that an analysis takes seconds (256^3 voxels, one thread: about 4 s).
class Interrupt : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<test::TempDir>();
    phantom_ = (dir_->path() / "big.nrrd").string();
    const auto r = test::runLhvis({"phantom", "--size", "256", "-o", phantom_, "-q"});
    ASSERT_EQ(r.exitCode, 0) << r.err;
  }
  static void TearDownTestSuite() { dir_.reset(); }
  static std::unique_ptr<test::TempDir> dir_;
  static std::string phantom_;
};
std::unique_ptr<test::TempDir> Interrupt::dir_;
std::string Interrupt::phantom_;

TEST_F(Interrupt, SigintDuringTheAnalysisExits130WithOneLineAndNoTemporaries) {
  test::TempDir tmp;
  const fs::path out = tmp / "out", cache = tmp / "cache";
  Background p({"analyze", phantom_, "-o", out.string(), "--threads", "1"}, {{"LHVIS_CACHE_DIR", cache.string()}},
               tmp.path());
  // The cache folder is made just before the volume is read: the handlers are in place by then.
  ASSERT_TRUE(waitFor(p, [&] { return fs::exists(cache); }));
  std::this_thread::sleep_for(400ms);
  ASSERT_TRUE(p.running()) << "finished before the signal: " << p.err();
  p.signal(SIGINT);
  EXPECT_EQ(p.wait(), 130) << p.err();
  const std::string err = p.err();
  EXPECT_EQ(lineCount(err), 1) << err;
  EXPECT_EQ(err, "lhvis: interrupted by SIGINT; nothing half-written was left\n");
  EXPECT_TRUE(temporariesIn(out).empty());
  EXPECT_TRUE(temporariesIn(cache).empty());
  EXPECT_FALSE(fs::exists(out / "report.json"));
}

// SIGTERM while lh.nrrd is being written over an earlier complete analysis: the temporary goes,
// the old report.json is gone too, and `lhvis cluster` says the folder is incomplete.
TEST_F(Interrupt, SigtermDuringTheWriteLeavesAFolderThatSaysItIsIncomplete) {
  test::TempDir tmp;
  const fs::path out = tmp / "out", cache = tmp / "cache";
  const std::string env = "LHVIS_CACHE_DIR=" + cache.string();
  auto r = test::runLhvis({"analyze", phantom_, "-o", out.string(), "-q"}, env);
  ASSERT_EQ(r.exitCode, 0) << r.err;
  ASSERT_TRUE(fs::exists(out / "report.json"));
  ASSERT_EQ(test::runLhvis({"cluster", out.string(), "-q"}, env).exitCode, 0);

  // gzip: lh.nrrd takes seconds to write.
  Background p({"analyze", phantom_, "-o", out.string(), "--field-encoding", "gzip"}, {{"LHVIS_CACHE_DIR", cache.string()}},
               tmp.path());
  ASSERT_TRUE(waitFor(p, [&] { return !temporariesIn(out).empty(); })) << p.err();
  EXPECT_FALSE(fs::exists(out / "report.json")) << "the old report goes before the first file is written";
  p.signal(SIGTERM);
  EXPECT_EQ(p.wait(), 130) << p.err();
  EXPECT_EQ(lineCount(p.err()), 1) << p.err();
  EXPECT_NE(p.err().find("interrupted by SIGTERM"), std::string::npos) << p.err();
  EXPECT_TRUE(temporariesIn(out).empty());
  EXPECT_TRUE(temporariesIn(cache).empty());
  EXPECT_FALSE(fs::exists(out / "report.json"));

  r = test::runLhvis({"cluster", out.string(), "-q"}, env);
  EXPECT_EQ(r.exitCode, 2) << r.err;
  EXPECT_EQ(r.err, "lhvis: " + out.string() + ": incomplete analysis folder: no report.json (an interrupted lhvis analyze?)\n");
  try {
    Session::openAnalysisFolder(out);
    ADD_FAILURE() << "an incomplete folder opened";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), out.string());
    EXPECT_NE(e.problem().find("incomplete analysis folder"), std::string::npos) << e.what();
  }
}

// SIGKILL runs no destructor: the temporary stays. The next run into the same folder and cache
// removes it and a dead process' cache temporary, and keeps those of a live process.
TEST_F(Interrupt, AfterSigkillTheNextRunRemovesStaleTemporariesOnly) {
  test::TempDir tmp;
  const fs::path out = tmp / "out", cache = tmp / "cache";
  const std::string env = "LHVIS_CACHE_DIR=" + cache.string();
  Background p({"analyze", phantom_, "-o", out.string(), "--field-encoding", "gzip"}, {{"LHVIS_CACHE_DIR", cache.string()}},
               tmp.path());
  ASSERT_TRUE(waitFor(p, [&] { return !temporariesIn(out).empty(); })) << p.err();
  p.signal(SIGKILL);
  EXPECT_EQ(p.wait(), kKilledBy + SIGKILL);
  const auto stale = temporariesIn(out);
  ASSERT_FALSE(stale.empty()) << "SIGKILL left no temporary: nothing tested";
  const std::string self = std::to_string(::getpid());
  const std::string dead = std::to_string(deadPid());
  touch(out / (".notes.txt.tmp-" + self + "-7"));  // a live process' temporaries: kept
  touch(cache / (".x.lhc.tmp-" + self + "-3"));
  touch(cache / (".y.lhc.tmp-" + dead + "-0"));  // a dead one's: removed
  touch(out / ".y.tmp-x-0");                     // not a temporary's name: kept

  const auto r = test::runLhvis({"analyze", phantom_, "-o", out.string(), "-q"}, env);
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_EQ(temporariesIn(out), (std::vector<std::string>{".notes.txt.tmp-" + self + "-7", ".y.tmp-x-0"}));
  EXPECT_EQ(temporariesIn(cache), (std::vector<std::string>{".x.lhc.tmp-" + self + "-3"}));
  EXPECT_EQ(test::runLhvis({"cluster", out.string(), "-q"}, env).exitCode, 0);
}

// report.json names every file the analysis wrote, with its size; a listed file that is missing
// makes the folder incomplete.
TEST(AnalysisFolder, ReportListsEveryFileAndAMissingOneMakesTheFolderIncomplete) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "32", "-o", phantom, "-q"}).exitCode, 0);
  const fs::path out = tmp / "out";
  ASSERT_EQ(test::runLhvis({"analyze", phantom, "-o", out.string(), "--no-cache", "-q"}).exitCode, 0);
  const auto j = nlohmann::json::parse(slurp(out / "report.json"));
  ASSERT_TRUE(j.contains("files"));
  std::size_t n = 0;
  for (const auto& e : fs::directory_iterator(out)) {
    const std::string f = e.path().filename().string();
    if (f == "report.json") continue;
    ++n;
    ASSERT_TRUE(j["files"].contains(f)) << f;
    EXPECT_EQ(j["files"][f].get<uint64_t>(), fs::file_size(e.path())) << f;
  }
  EXPECT_EQ(j["files"].size(), n);
  // `lhvis cluster` rewrites the classification's files and their sizes in the report.
  ASSERT_EQ(test::runLhvis({"cluster", out.string(), "--no-cache", "-q", "--bandwidth", "0.35"}).exitCode, 0);
  const auto j2 = nlohmann::json::parse(slurp(out / "report.json"));
  EXPECT_NE(j2["files"]["clusters.json"], j["files"]["clusters.json"]) << "the test needs another clusters.json";
  EXPECT_EQ(j2["files"].size(), n);
  for (const auto& [f, bytes] : j2["files"].items()) EXPECT_EQ(bytes.get<uint64_t>(), fs::file_size(out / f)) << f;

  fs::remove(out / "lh_histogram.png");
  const auto r = test::runLhvis({"cluster", out.string(), "--no-cache", "-q"});
  EXPECT_EQ(r.exitCode, 2);
  EXPECT_EQ(r.err, "lhvis: " + out.string() + ": incomplete analysis folder: lh_histogram.png is missing (report.json lists it)\n");

  // A folder lhvis analyze never wrote into is not called incomplete.
  const auto r2 = test::runLhvis({"cluster", tmp.path().string(), "-q"});
  EXPECT_EQ(r2.exitCode, 2);
  EXPECT_NE(r2.err.find("no report.json: not an output folder of lhvis analyze"), std::string::npos) << r2.err;
  EXPECT_EQ(lineCount(r2.err), 1);
}

TEST(AtomicFile, TemporaryNamesAndTheirOwners) {
  EXPECT_EQ(temporaryFileOwner(".lh.nrrd.tmp-1234-0"), 1234);
  EXPECT_EQ(temporaryFileOwner(".k.lhc.tmp-7-12"), 7);
  EXPECT_FALSE(temporaryFileOwner("lh.nrrd.tmp-1234-0"));  // not hidden
  EXPECT_FALSE(temporaryFileOwner(".lh.nrrd.tmp-12a4-0"));
  EXPECT_FALSE(temporaryFileOwner(".lh.nrrd.tmp-1234-"));
  EXPECT_FALSE(temporaryFileOwner(".lh.nrrd.tmp--0"));
  EXPECT_FALSE(temporaryFileOwner(".lh.nrrd.tmp-1234"));
  EXPECT_FALSE(temporaryFileOwner(".tmp-1-2"));
  // An AtomicFile's own temporary parses to this process.
  test::TempDir tmp;
  AtomicFile f(tmp / "a.txt");
  const auto names = temporariesIn(tmp.path());
  ASSERT_EQ(names.size(), 1u);
  EXPECT_EQ(temporaryFileOwner(names[0]), static_cast<long>(::getpid()));
}

TEST(AtomicFile, RemovesTheTemporariesOfDeadProcessesAndOldOnes) {
  test::TempDir tmp;
  const std::string self = std::to_string(::getpid());
  const fs::path live = tmp / (".a.tmp-" + self + "-0"), old = tmp / (".b.tmp-" + self + "-1"),
                 dead = tmp / (".c.tmp-" + std::to_string(deadPid()) + "-0"), other = tmp / "c.tmp-1-0";
  for (const auto& p : {live, old, dead, other}) touch(p);
  fs::last_write_time(old, fs::file_time_type::clock::now() - 2h);
  EXPECT_EQ(removeStaleTemporaries(tmp.path()), 2);
  EXPECT_TRUE(fs::exists(live));
  EXPECT_FALSE(fs::exists(old));
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists(other));
}

// The cap counts every file in the cache folder, temporaries included (a live writer's are kept).
TEST(Cache, SizeCapCountsTemporaries) {
  test::TempDir tmp;
  const fs::path live = tmp / (".big.lhc.tmp-" + std::to_string(::getpid()) + "-0");
  const fs::path dead = tmp / (".gone.lhc.tmp-" + std::to_string(deadPid()) + "-0");
  touch(live, 10000);
  touch(dead, 10000);
  DiskCache cache(tmp.path(), 12000);
  EXPECT_FALSE(fs::exists(dead)) << "opening the cache removes a dead run's temporaries";
  std::vector<char> blob(1000, 'x');
  cache.store("a", blob.data(), blob.size());  // 4096 + 1000 bytes, with the 10000 of the temporary: over 12000
  EXPECT_FALSE(fs::exists(cache.entryPath("a")));
  EXPECT_TRUE(fs::exists(live));
  fs::remove(live);
  cache.store("b", blob.data(), blob.size());
  EXPECT_TRUE(fs::exists(cache.entryPath("b")));
}

}  // namespace
}  // namespace lhvis
