#pragma once
// Seconds since construction (steady clock): the stage timings of the reports.
#include <chrono>

namespace lhvis {

class Stopwatch {
 public:
  double seconds() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count(); }

 private:
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

}  // namespace lhvis
