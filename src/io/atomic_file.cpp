#include "io/atomic_file.hpp"

#include <atomic>
#include <cerrno>
#include <cstring>
#include <mutex>
#include <set>
#include <system_error>

#include <signal.h>
#include <unistd.h>

#include "core/error.hpp"

namespace lhvis {
namespace fs = std::filesystem;

namespace {

bool processAlive(long pid) {
  if (pid <= 0) return false;
  if (pid == static_cast<long>(::getpid())) return true;
  return ::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM;
}

// Each folder once per process: a scan per file written would cost a cache of many entries.
void removeStaleTemporariesOnce(const fs::path& dir) {
  static std::mutex mutex;
  static std::set<fs::path> done;
  std::error_code ec;
  fs::path key = fs::weakly_canonical(dir, ec);
  if (ec) key = dir;
  {
    std::lock_guard lock(mutex);
    if (!done.insert(key).second) return;
  }
  removeStaleTemporaries(dir);
}

}  // namespace

std::optional<long> temporaryFileOwner(std::string_view name) {
  if (name.size() < 2 || name[0] != '.') return std::nullopt;
  const std::size_t tmp = name.rfind(".tmp-");
  if (tmp == std::string_view::npos || tmp < 2) return std::nullopt;
  const std::string_view rest = name.substr(tmp + 5);  // PID-N
  const std::size_t dash = rest.find('-');
  if (dash == 0 || dash == std::string_view::npos || dash + 1 == rest.size() || dash > 12) return std::nullopt;
  long pid = 0;
  for (std::size_t i = 0; i < rest.size(); ++i) {
    if (i == dash) continue;
    if (rest[i] < '0' || rest[i] > '9') return std::nullopt;
    if (i < dash) pid = pid * 10 + (rest[i] - '0');
  }
  return pid;
}

int removeStaleTemporaries(const fs::path& dir, std::chrono::seconds maxAge) {
  int removed = 0;
  std::error_code ec;
  const auto now = fs::file_time_type::clock::now();
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    const std::optional<long> owner = temporaryFileOwner(name);
    if (!owner) continue;
    std::error_code e2;
    if (!it->is_regular_file(e2)) continue;
    bool stale = !processAlive(*owner);
    if (!stale) {
      const auto t = it->last_write_time(e2);
      stale = !e2 && now - t > maxAge;
    }
    if (stale && fs::remove(it->path(), e2)) ++removed;
  }
  return removed;
}

AtomicFile::AtomicFile(fs::path target) : target_(std::move(target)) {
  static std::atomic<unsigned> counter{0};
  fs::path dir = target_.parent_path();
  if (dir.empty()) dir = ".";
  if (!fs::is_directory(dir)) throw InputError(target_, "cannot write: folder " + dir.string() + " does not exist");
  removeStaleTemporariesOnce(dir);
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
