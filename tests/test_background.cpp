// The analysis as the viewer will run it: on a background thread, reporting its stages and
// progress, and cancellable. A cancelled run stores nothing half-done in the cache.
#include <algorithm>
#include <cstring>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "analysis/pipeline.hpp"
#include "core/error.hpp"
#include "core/phantom.hpp"
#include "io/disk_cache.hpp"
#include "support.hpp"

namespace lhvis {
namespace {

// Records every call; cancels the token when the stage named `cancelAt` begins.
class RecordingSink final : public ProgressSink {
 public:
  struct Stage {
    std::string name;
    uint64_t total = 0;
    std::vector<uint64_t> updates;
    bool ended = false, completed = false;
  };
  std::string cancelAt;
  CancelToken* token = nullptr;

  void beginStage(const std::string& name, uint64_t total) override {
    std::lock_guard lock(mutex_);
    stages_.push_back({name, total, {}, false, false});
    if (token && name == cancelAt) token->cancel();
  }
  void update(uint64_t done, uint64_t total) override {
    std::lock_guard lock(mutex_);
    ASSERT_FALSE(stages_.empty());
    EXPECT_EQ(total, stages_.back().total);
    stages_.back().updates.push_back(done);
  }
  void endStage(bool completed) override {
    std::lock_guard lock(mutex_);
    ASSERT_FALSE(stages_.empty());
    stages_.back().ended = true;
    stages_.back().completed = completed;
  }
  std::vector<Stage> stages() {
    std::lock_guard lock(mutex_);
    return stages_;
  }

 private:
  std::mutex mutex_;
  std::vector<Stage> stages_;
};

Volume phantom() {
  PhantomOptions po;
  po.dims = {64, 64, 64};
  return makePhantom(po);
}

TEST(BackgroundAnalysis, ReportsEveryStageWithMonotonicProgress) {
  const Volume v = phantom();
  RecordingSink sink;
  CancelToken token;
  AnalysisResult r;
  std::thread job([&] { r = analyzeVolume(v, AnalysisOptions{}, nullptr, TaskContext{&sink, &token}); });
  job.join();
  const auto stages = sink.stages();
  std::vector<std::string> names;
  for (const auto& s : stages) {
    names.push_back(s.name);
    EXPECT_TRUE(s.ended && s.completed) << s.name;
    EXPECT_GT(s.total, 0u) << s.name;
    ASSERT_FALSE(s.updates.empty()) << s.name;  // finish() reports the whole stage at least
    EXPECT_TRUE(std::is_sorted(s.updates.begin(), s.updates.end())) << s.name;
    EXPECT_EQ(s.updates.back(), s.total) << s.name;
  }
  for (const char* expected : {"gradient", "lh", "histogram"})
    EXPECT_NE(std::find(names.begin(), names.end(), expected), names.end()) << expected;
  EXPECT_EQ(r.lh.values.size(), static_cast<std::size_t>(v.voxelCount()));
}

TEST(BackgroundAnalysis, CancelStopsTheJobAndLeavesNoEntryBehind) {
  const Volume v = phantom();
  test::TempDir dir;
  DiskCache cache(dir / "cache");
  RecordingSink sink;
  CancelToken token;
  sink.token = &token;
  sink.cancelAt = "lh";  // cancel as soon as the tracing begins
  bool cancelled = false;
  std::thread job([&] {
    try {
      analyzeVolume(v, AnalysisOptions{}, &cache, TaskContext{&sink, &token});
    } catch (const CancelledError&) {
      cancelled = true;
    }
  });
  job.join();
  EXPECT_TRUE(cancelled);
  const auto stages = sink.stages();
  ASSERT_FALSE(stages.empty());
  EXPECT_EQ(stages.back().name, "lh");
  EXPECT_TRUE(stages.back().ended);
  EXPECT_FALSE(stages.back().completed);  // abandoned, not finished
  for (const auto& s : stages)
    if (s.name == "histogram") ADD_FAILURE() << "a stage after the cancelled one ran";
  // The stages before the cancel were stored; the LH values were not, so the next run computes
  // them (and takes the gradient from the cache).
  const AnalysisResult again = analyzeVolume(v, AnalysisOptions{}, &cache);
  EXPECT_TRUE(again.cacheHits.at("gradient"));
  EXPECT_FALSE(again.cacheHits.at("lh"));
  // A run that is not cancelled gives the values an uncached run gives.
  const AnalysisResult plain = analyzeVolume(v, AnalysisOptions{}, nullptr);
  ASSERT_EQ(again.lh.values.size(), plain.lh.values.size());
  EXPECT_EQ(0, std::memcmp(again.lh.values.data(), plain.lh.values.data(), plain.lh.values.size() * sizeof(LhSample)));
}

}  // namespace
}  // namespace lhvis
