#pragma once
// Parallel loops over index ranges. Work is split into fixed chunks that do not depend on the
// thread count, so any reduction written against chunks gives identical results for 1 and N threads.
#include <cstdint>
#include <functional>
#include <memory>

namespace lhvis {

// Limits the worker threads of every later parallel loop (n <= 0: all hardware threads).
// Not thread-safe against concurrently running loops; call it at program start.
void setThreadCount(int n);
// The number of worker threads parallel loops may use.
int threadCount();

// Calls body(begin, end) for disjoint sub-ranges covering [begin, end) whose bounds are multiples
// of grain (counted from begin): the split is the same for any thread count.
void parallelFor(int64_t begin, int64_t end, int64_t grain, const std::function<void(int64_t, int64_t)>& body);

// Number of chunks parallelFor(begin, end, grain) uses, and chunk c's bounds: for per-chunk
// partial results that are then combined in chunk order (deterministic floating-point sums).
inline int64_t chunkCount(int64_t begin, int64_t end, int64_t grain) {
  return end > begin ? (end - begin + grain - 1) / grain : 0;
}
void parallelForChunks(int64_t begin, int64_t end, int64_t grain,
                       const std::function<void(int64_t chunk, int64_t b, int64_t e)>& body);

// A task arena of its own: the parallel loops of work run through execute() are picked up only by
// threads inside this arena, so a thread that waits in a parallel loop elsewhere (the viewer's
// frame loop refreshing a slice) never ends up running a piece of this work (a 3D frame's tiles)
// and stalling for it. The worker threads are shared; results are unchanged.
class TaskArena {
 public:
  // concurrency: the most threads its work uses (0: threadCount()).
  explicit TaskArena(int concurrency = 0);
  ~TaskArena();
  TaskArena(const TaskArena&) = delete;
  TaskArena& operator=(const TaskArena&) = delete;
  void execute(const std::function<void()>& work);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace lhvis
