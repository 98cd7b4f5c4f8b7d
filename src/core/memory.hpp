#pragma once
// Large arrays (gradients, LH values: hundreds of MB) cost more in 4 KiB page faults than in
// arithmetic when first touched (measured: 744k faults, over half the gradient stage on bonsai).
// These helpers ask the kernel for transparent huge pages (2 MiB) before the memory is touched.
#include <cstddef>
#include <vector>

namespace lhvis {

// Advises huge pages for the 2 MiB-aligned interior of [p, p + bytes); no-op for small ranges or
// where the kernel does not support it.
void adviseHugePages(void* p, std::size_t bytes);

// v.resize(n) value-initialized, with its buffer advised for huge pages first when it is large.
template <class T>
void resizeLarge(std::vector<T>& v, std::size_t n) {
  if (n * sizeof(T) >= (std::size_t{4} << 20) && v.capacity() < n) {
    std::vector<T>().swap(v);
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
