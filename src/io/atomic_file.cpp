#include "io/atomic_file.hpp"

#include <atomic>
#include <cerrno>
#include <cstring>
#include <system_error>

#include <unistd.h>

#include "core/error.hpp"

namespace lhvis {
namespace fs = std::filesystem;

AtomicFile::AtomicFile(fs::path target) : target_(std::move(target)) {
  static std::atomic<unsigned> counter{0};
  fs::path dir = target_.parent_path();
  if (dir.empty()) dir = ".";
  if (!fs::is_directory(dir)) throw InputError(target_, "cannot write: folder " + dir.string() + " does not exist");
  temp_ = dir / fmt::format(".{}.tmp-{}-{}", target_.filename().string(), ::getpid(), counter.fetch_add(1));
  file_ = std::fopen(temp_.c_str(), "wb");
  if (!file_) throw InputError(target_, std::string("cannot write: ") + std::strerror(errno));
}

AtomicFile::~AtomicFile() {
  if (file_) std::fclose(file_);
  if (!committed_) {
    std::error_code ec;
    fs::remove(temp_, ec);
  }
}

void AtomicFile::write(const void* data, std::size_t bytes) {
  if (bytes && std::fwrite(data, 1, bytes, file_) != bytes)
    throw InputError(target_, std::string("write failed: ") + std::strerror(errno));
}

void AtomicFile::commit() {
  // No fsync: the rename makes the file appear whole or not at all for every reader and for a
  // killed or crashed process; only a power loss right after could leave it unwritten, as with
  // the files ITK and 3D Slicer write. fsync of the large fields cost seconds (the disk's speed:
  // 1.9 s for 900 MB on the 512 x 512 x 300 CT, against 0.3 s for the copy to the page cache).
  // Write errors surface in fwrite, fflush or fclose.
  bool ok = std::fflush(file_) == 0;
  int err = errno;
  if (std::fclose(file_) != 0 && ok) {
    ok = false;
    err = errno;
  }
  file_ = nullptr;
  // On failure the temporary goes at once: the caller may keep this object (and report the error)
  // for a while, and nothing can be written to it any more.
  std::error_code ec;
  if (!ok) {
    fs::remove(temp_, ec);
    throw InputError(target_, std::string("write failed: ") + std::strerror(err));
  }
  fs::rename(temp_, target_, ec);
  if (ec) {
    const std::string why = ec.message();
    fs::remove(temp_, ec);
    throw InputError(target_, "cannot rename the finished file into place: " + why);
  }
  committed_ = true;
}

void writeFileAtomically(const fs::path& target, std::string_view contents) {
  AtomicFile f(target);
  f.write(contents);
  f.commit();
}

}  // namespace lhvis
