#include "core/parallel.hpp"

#include <algorithm>
#include <atomic>
#include <exception>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

namespace lhvis {
namespace {
std::unique_ptr<tbb::global_control>& control() {
  static std::unique_ptr<tbb::global_control> c;
  return c;
}
int& requested() {
  static int n = 0;
  return n;
}
}  // namespace

void setThreadCount(int n) {
  control().reset();
  requested() = n > 0 ? n : 0;
  if (n > 0) control() = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, n);
}

int threadCount() {
  const int hw = tbb::this_task_arena::max_concurrency();
  return requested() > 0 ? std::min(requested(), hw) : hw;
}

void parallelForChunks(int64_t begin, int64_t end, int64_t grain,
                       const std::function<void(int64_t, int64_t, int64_t)>& body) {
  if (end <= begin) return;
  grain = std::max<int64_t>(grain, 1);
  const int64_t chunks = chunkCount(begin, end, grain);
  if (chunks == 1 || threadCount() == 1) {
    for (int64_t c = 0; c < chunks; ++c) body(c, begin + c * grain, std::min(end, begin + (c + 1) * grain));
    return;
  }
#if LHVIS_PARALLEL_STD_THREADS
  // The ThreadSanitizer build (see CMakeLists.txt): the same chunks, taken in turn by
  // threadCount() std::threads; the first exception is rethrown after the join.
  std::atomic<int64_t> next{0};
  std::exception_ptr error;
  std::mutex errorMutex;
  auto worker = [&] {
    for (int64_t c; (c = next.fetch_add(1)) < chunks;) {
      try {
        body(c, begin + c * grain, std::min(end, begin + (c + 1) * grain));
      } catch (...) {
        std::lock_guard lock(errorMutex);
        if (!error) error = std::current_exception();
        next.store(chunks);
      }
    }
  };
  std::vector<std::thread> threads;
  const int64_t n = std::min<int64_t>(threadCount(), chunks);
  for (int64_t t = 1; t < n; ++t) threads.emplace_back(worker);
  worker();
  for (auto& t : threads) t.join();
  if (error) std::rethrow_exception(error);
  return;
#endif
  tbb::parallel_for(
      tbb::blocked_range<int64_t>(0, chunks, 1),
      [&](const tbb::blocked_range<int64_t>& r) {
        for (int64_t c = r.begin(); c < r.end(); ++c) body(c, begin + c * grain, std::min(end, begin + (c + 1) * grain));
      },
      tbb::simple_partitioner());
}

void parallelFor(int64_t begin, int64_t end, int64_t grain, const std::function<void(int64_t, int64_t)>& body) {
  parallelForChunks(begin, end, grain, [&](int64_t, int64_t b, int64_t e) { body(b, e); });
}

struct TaskArena::Impl {
  explicit Impl(int n) : arena(n > 0 ? std::min(n, threadCount()) : threadCount()) {}
  tbb::task_arena arena;
};

TaskArena::TaskArena(int concurrency) : impl_(std::make_unique<Impl>(concurrency)) {}
TaskArena::~TaskArena() = default;

void TaskArena::execute(const std::function<void()>& work) { impl_->arena.execute(work); }

}  // namespace lhvis
