#include "core/memory.hpp"

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <new>
#include <string>

#include <sys/mman.h>
#include <sys/resource.h>

namespace lhvis {

uint64_t availableMemoryBytes() {
  // Tests pretend to have less (the automatic switch to a streamed analysis).
  if (const char* e = std::getenv("LHVIS_AVAILABLE_MEMORY_BYTES")) return std::strtoull(e, nullptr, 10);
  std::ifstream in("/proc/meminfo");
  std::string key;
  uint64_t kib = 0;
  std::string unit;
  while (in >> key >> kib) {
    std::getline(in, unit);
    if (key == "MemAvailable:") return kib * 1024;
  }
  return 0;
}

void adviseHugePages(void* p, std::size_t bytes) {
  constexpr std::uintptr_t kHuge = std::uintptr_t{2} << 20;
  const auto begin = (reinterpret_cast<std::uintptr_t>(p) + kHuge - 1) & ~(kHuge - 1);
  const auto end = (reinterpret_cast<std::uintptr_t>(p) + bytes) & ~(kHuge - 1);
  if (end > begin) ::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
}

namespace {
std::size_t roundToPages(std::size_t bytes) { return (bytes + kPageBytes - 1) & ~(kPageBytes - 1); }
}  // namespace

double peakResidentMiB() {
  rusage u{};
  ::getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

void* allocatePages(std::size_t bytes) {
  void* p = ::mmap(nullptr, roundToPages(bytes), PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (p == MAP_FAILED) throw std::bad_alloc();
  return p;
}

void freePages(void* p, std::size_t bytes) noexcept {
  if (p) ::munmap(p, roundToPages(bytes));
}

bool mapFilePages(void* dst, std::size_t bytes, int fd, uint64_t offset) {
  if (bytes == 0 || bytes % kPageBytes || offset % kPageBytes || reinterpret_cast<std::uintptr_t>(dst) % kPageBytes) return false;
  // Mapped read-only with every page populated at once (the page cache's pages themselves, no copy,
  // one call instead of a fault per page), then made writable: a later write copies that page alone.
  void* p = ::mmap(dst, bytes, PROT_READ, MAP_PRIVATE | MAP_FIXED | MAP_POPULATE, fd, static_cast<off_t>(offset));
  if (p == dst && ::mprotect(dst, bytes, PROT_READ | PROT_WRITE) == 0) return true;
  // A failed MAP_FIXED may have dropped the range: put fresh memory back, so dst stays usable.
  ::mmap(dst, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_FIXED, -1, 0);
  return false;
}

}  // namespace lhvis
