#pragma once
// Progress reporting and cancellation for long computations. The core library reports through a
// ProgressSink; the command line draws a bar, the viewer a widget. A computation that sees its
// CancelToken set throws CancelledError at its next check.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

namespace lhvis {

class ProgressSink {
 public:
  virtual ~ProgressSink() = default;
  // A named stage begins; total is its number of work units (0 if unknown).
  virtual void beginStage(const std::string& name, uint64_t total) = 0;
  // done of total work units are finished. Called from any thread, at most a few hundred times a second.
  virtual void update(uint64_t done, uint64_t total) = 0;
  // The stage finished (or was abandoned by an exception when completed is false).
  virtual void endStage(bool completed) = 0;
};

struct CancelToken {
  std::atomic<bool> cancelled{false};
  void cancel() { cancelled.store(true, std::memory_order_relaxed); }
  bool isCancelled() const { return cancelled.load(std::memory_order_relaxed); }
};

// What a long computation receives: both parts optional.
struct TaskContext {
  ProgressSink* progress = nullptr;
  const CancelToken* cancel = nullptr;
};

// RAII helper for one stage: thread-safe advance(n), throttled updates, cancellation checks.
class ProgressStage {
 public:
  ProgressStage(const TaskContext& ctx, const std::string& name, uint64_t total);
  ~ProgressStage();
  ProgressStage(const ProgressStage&) = delete;
  ProgressStage& operator=(const ProgressStage&) = delete;

  // Adds n finished units; throws CancelledError if cancellation was requested.
  void advance(uint64_t n);
  // Throws CancelledError if cancellation was requested.
  void checkCancel() const;
  // Marks the stage as completed successfully (otherwise the destructor reports it abandoned).
  void finish();

 private:
  TaskContext ctx_;
  uint64_t total_;
  std::atomic<uint64_t> done_{0};
  std::atomic<int64_t> lastReportNs_{0};
  bool finished_ = false;
};

}  // namespace lhvis
