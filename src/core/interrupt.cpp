#include "core/interrupt.hpp"

#include <atomic>
#include <csignal>

#include <unistd.h>

#include "core/error.hpp"

namespace lhvis {
namespace {

CancelToken gToken;
std::atomic<int> gSignal{0};
static_assert(std::atomic<bool>::is_always_lock_free && std::atomic<int>::is_always_lock_free,
              "the signal handler needs lock-free atomics");

extern "C" void onInterrupt(int sig) {
  int expected = 0;
  if (!gSignal.compare_exchange_strong(expected, sig)) {
    // The second signal: the user does not want to wait for the job to unwind.
    static const char msg[] = "lhvis: interrupted again, exiting at once\n";
    [[maybe_unused]] const ssize_t n = ::write(STDERR_FILENO, msg, sizeof msg - 1);
    ::_exit(130);
  }
  gToken.cancelled.store(true, std::memory_order_relaxed);
}

}  // namespace

CancelToken& processCancelToken() { return gToken; }

void checkInterrupted() {
  if (gToken.isCancelled()) throw CancelledError();
}

int interruptSignal() { return gSignal.load(std::memory_order_relaxed); }

void installInterruptHandlers() {
  struct sigaction sa {};
  sa.sa_handler = onInterrupt;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;  // reads and writes go on; the job sees the token at its next check
  ::sigaction(SIGINT, &sa, nullptr);
  ::sigaction(SIGTERM, &sa, nullptr);
}

}  // namespace lhvis
