#pragma once
// What the benchmarks share: running a peer's script and reading what it prints.
#include <cstdio>
#include <string>

namespace lhvis::bench {

// The standard output of a shell command (empty if it cannot be started).
inline std::string commandOutput(const std::string& cmd) {
  std::string text;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[4096];
    while (fgets(buf, sizeof buf, p)) text += buf;
    pclose(p);
  }
  return text;
}

}  // namespace lhvis::bench
