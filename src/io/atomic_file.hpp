#pragma once
// Output files are written under a temporary name in the target's folder and renamed on commit(),
// so an interrupted or failed run never leaves a half-written file behind.
#include <cstdio>
#include <filesystem>
#include <string_view>

namespace lhvis {

class AtomicFile {
 public:
  // Opens a temporary file next to target. Throws InputError if the folder is not writable.
  explicit AtomicFile(std::filesystem::path target);
  ~AtomicFile();  // removes the temporary file unless commit() succeeded
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  std::FILE* file() { return file_; }
  void write(const void* data, std::size_t bytes);  // throws InputError on a write error (disk full)
  void write(std::string_view s) { write(s.data(), s.size()); }
  // Flushes, closes and renames onto the target. Throws InputError on failure.
  void commit();
  const std::filesystem::path& target() const { return target_; }

 private:
  std::filesystem::path target_, temp_;
  std::FILE* file_ = nullptr;
  bool committed_ = false;
};

// Writes a whole file atomically.
void writeFileAtomically(const std::filesystem::path& target, std::string_view contents);

}  // namespace lhvis
