#include "core/progress.hpp"

#include "core/error.hpp"
#include "core/interrupt.hpp"

namespace lhvis {
namespace {
int64_t nowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
constexpr int64_t kReportIntervalNs = 50'000'000;  // 20 updates a second are plenty for a bar
}  // namespace

ProgressStage::ProgressStage(const TaskContext& ctx, const std::string& name, uint64_t total)
    : ctx_(ctx), total_(total) {
  checkCancel();
  if (ctx_.progress) ctx_.progress->beginStage(name, total);
  lastReportNs_.store(nowNs());
}

ProgressStage::~ProgressStage() {
  if (ctx_.progress) ctx_.progress->endStage(finished_);
}

void ProgressStage::checkCancel() const {
  // The process' token too (SIGINT, SIGTERM: core/interrupt.hpp), so that every stage of every
  // program stops on Ctrl-C, whatever token its caller passed.
  if ((ctx_.cancel && ctx_.cancel->isCancelled()) || processInterrupted()) throw CancelledError();
}

void ProgressStage::advance(uint64_t n) {
  const uint64_t done = done_.fetch_add(n, std::memory_order_relaxed) + n;
  checkCancel();
  if (!ctx_.progress) return;
  const int64_t t = nowNs();
  int64_t last = lastReportNs_.load(std::memory_order_relaxed);
  if (t - last >= kReportIntervalNs && lastReportNs_.compare_exchange_strong(last, t)) ctx_.progress->update(done, total_);
}

void ProgressStage::finish() {
  if (ctx_.progress) ctx_.progress->update(total_, total_);
  finished_ = true;
}

}  // namespace lhvis
