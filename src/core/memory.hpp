#pragma once
// Large arrays (gradients, LH values: hundreds of MB) cost more in 4 KiB page faults than in
// arithmetic when first touched (measured: 744k faults, over half the gradient stage on bonsai).
// These helpers ask the kernel for transparent huge pages (2 MiB) before the memory is touched.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace lhvis {

// Advises huge pages for the 2 MiB-aligned interior of [p, p + bytes); no-op for small ranges or
// where the kernel does not support it.
void adviseHugePages(void* p, std::size_t bytes);

// Large blocks (kPageBlockBytes or more) are mapped from the kernel directly, page-aligned, and
// given back by unmapping: such a block can have a file mapped over its pages (mapFilePages), so
// that an array loaded from the cache is read from the page cache instead of copied into fresh
// memory, which the kernel must clear first (on this class of VM that clearing costs more than
// the read).
inline constexpr std::size_t kPageBlockBytes = std::size_t{1} << 20;
inline constexpr std::size_t kPageBytes = 4096;
// The process' peak resident memory so far in MiB (getrusage's ru_maxrss): recorded at the end of
// each stage, it tells which stage set the peak.
double peakResidentMiB();
// The memory available to a new allocation now (MemAvailable of /proc/meminfo, bytes; the
// environment variable LHVIS_AVAILABLE_MEMORY_BYTES overrides it); 0 when unknown.
uint64_t availableMemoryBytes();

void* allocatePages(std::size_t bytes);  // throws std::bad_alloc
void freePages(void* p, std::size_t bytes) noexcept;

// Maps bytes (a multiple of kPageBytes) of file descriptor fd from offset (a multiple of
// kPageBytes) over [dst, dst + bytes), copy-on-write: dst must be page-aligned and lie inside a
// block of allocatePages. Returns false (and changes nothing) where the kernel refuses.
bool mapFilePages(void* dst, std::size_t bytes, int fd, uint64_t offset);

// An allocator whose resize() leaves trivial elements uninitialized: for arrays that are written in
// full right after allocation, so that the (parallel) writer touches the fresh pages first instead of
// a single-threaded zero fill. Blocks of kPageBlockBytes or more come from allocatePages.
template <class T>
struct DefaultInitAllocator : std::allocator<T> {
  using value_type = T;
  template <class U>
  struct rebind {
    using other = DefaultInitAllocator<U>;
  };
  DefaultInitAllocator() = default;
  template <class U>
  DefaultInitAllocator(const DefaultInitAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) {
    if (n * sizeof(T) >= kPageBlockBytes) return static_cast<T*>(allocatePages(n * sizeof(T)));
    return std::allocator<T>::allocate(n);
  }
  void deallocate(T* p, std::size_t n) noexcept {
    if (n * sizeof(T) >= kPageBlockBytes) freePages(p, n * sizeof(T));
    else std::allocator<T>::deallocate(p, n);
  }
  template <class U>
  bool operator==(const DefaultInitAllocator<U>&) const noexcept {
    return true;
  }
  template <class U>
  void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

template <class T>
using UninitVector = std::vector<T, DefaultInitAllocator<T>>;

// v.resize(n), with its buffer advised for huge pages first when it is large.
template <class T, class A>
void resizeLarge(std::vector<T, A>& v, std::size_t n) {
  if (n * sizeof(T) >= (std::size_t{4} << 20) && v.capacity() < n) {
    std::vector<T, A>().swap(v);
    v.reserve(n);
    adviseHugePages(v.data(), n * sizeof(T));
  }
  v.resize(n);
}

template <class T>
std::vector<T> makeLarge(std::size_t n) {
  std::vector<T> v;
  resizeLarge(v, n);
  return v;
}

}  // namespace lhvis
