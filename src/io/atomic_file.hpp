#pragma once
// Output files are written under a temporary name in the target's folder and renamed on commit(),
// so an interrupted or failed run never leaves a half-written file behind.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string_view>

namespace lhvis {

class AtomicFile {
 public:
  // Opens a temporary file next to target. Throws InputError if the folder is not writable. The
  // first AtomicFile of a process in a folder removes that folder's stale temporaries first.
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
  // The temporary file's path (other writers, e.g. other processes, may open it to write parts).
  const std::filesystem::path& temporary() const { return temp_; }

 private:
  std::filesystem::path target_, temp_;
  std::FILE* file_ = nullptr;
  bool committed_ = false;
};

// The owner's process id when filename is an AtomicFile temporary (".NAME.tmp-PID-N").
std::optional<long> temporaryFileOwner(std::string_view filename);

// Removes the temporaries that a killed or crashed run left in dir (SIGKILL, power loss: no
// destructor ran): those whose owner process is no longer alive, and those not modified for
// maxAge (an owner id taken over by another process; a live writer touches its temporary all
// along). A temporary of a live process younger than that is never removed, so concurrent runs
// keep working. Returns how many were removed; errors (a vanished file, no permission) are ignored.
int removeStaleTemporaries(const std::filesystem::path& dir,
                           std::chrono::seconds maxAge = std::chrono::hours(1));

// Writes a whole file atomically.
void writeFileAtomically(const std::filesystem::path& target, std::string_view contents);

}  // namespace lhvis
