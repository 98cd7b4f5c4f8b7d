#include "io/disk_cache.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <vector>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/error.hpp"
#include "core/memory.hpp"
#include "core/hash.hpp"
#include "io/atomic_file.hpp"

namespace lhvis {
namespace fs = std::filesystem;
namespace {

constexpr char kMagic[8] = {'L', 'H', 'V', 'I', 'S', 'C', 'A', 'C'};

struct EntryHeader {
  char magic[8];
  uint32_t version;
  uint32_t keyLength;
  uint64_t payloadBytes;
  uint64_t payloadHash;
  char key[96];
};
static_assert(sizeof(EntryHeader) == 128);
// The payload starts on a page boundary, so that a load can map it (format version 2).
constexpr std::size_t kPayloadOffset = kPageBytes;

}  // namespace

DiskCache::DiskCache(fs::path dir, uint64_t maxBytes) : dir_(std::move(dir)), maxBytes_(maxBytes) {
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (ec || !fs::is_directory(dir_)) throw InputError(dir_, "cannot create the cache folder: " + ec.message());
  // Entries half-written by a run that was killed (no destructor removed them) would otherwise
  // stay for ever and count against the cap.
  removeStaleTemporaries(dir_);
}

fs::path DiskCache::defaultDirectory() {
  if (const char* d = std::getenv("LHVIS_CACHE_DIR"); d && *d) return d;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return fs::path(x) / "lhvis";
  if (const char* h = std::getenv("HOME"); h && *h) return fs::path(h) / ".cache" / "lhvis";
  return fs::temp_directory_path() / "lhvis-cache";
}

fs::path DiskCache::entryPath(const std::string& key) const { return dir_ / (key + ".lhc"); }

bool DiskCache::contains(const std::string& key, std::size_t bytes) {
  std::error_code ec;
  return fs::file_size(entryPath(key), ec) == kPayloadOffset + bytes && !ec;
}

bool DiskCache::load(const std::string& key, void* dst, std::size_t bytes) {
  const fs::path p = entryPath(key);
  const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  auto discard = [&] {
    std::error_code ec;
    fs::remove(p, ec);
    return false;
  };
  EntryHeader h{};
  if (::pread(fd, &h, sizeof h, 0) != static_cast<ssize_t>(sizeof h) || std::memcmp(h.magic, kMagic, 8) != 0 ||
      h.version != kFormatVersion || h.keyLength != key.size() || key.size() > sizeof h.key ||
      std::memcmp(h.key, key.data(), key.size()) != 0)
    return discard();
  if (h.payloadBytes != bytes) return false;  // another size was asked for: not corrupt, just not this
  struct stat st {};
  if (::fstat(fd, &st) != 0 || static_cast<uint64_t>(st.st_size) != kPayloadOffset + bytes) return discard();
  // The whole pages of a large payload are mapped from the file (read from the page cache, copy
  // on write) when dst is a page block of allocatePages; the rest is read. Entries are replaced
  // by renaming a new file over them and evicted by unlinking, never truncated in place, so a
  // mapping stays valid for as long as it lives.
  std::size_t done = 0;
  const std::size_t pages = bytes & ~(kPageBytes - 1);
  if (bytes >= kPageBlockBytes && reinterpret_cast<std::uintptr_t>(dst) % kPageBytes == 0 &&
      mapFilePages(dst, pages, fd, kPayloadOffset))
    done = pages;
  while (done < bytes) {
    const ssize_t r = ::pread(fd, static_cast<char*>(dst) + done, bytes - done, static_cast<off_t>(kPayloadOffset + done));
    if (r <= 0) return discard();
    done += static_cast<std::size_t>(r);
  }
  if (hashBytes(dst, bytes) != h.payloadHash) return discard();
  std::error_code ec;
  fs::last_write_time(p, fs::file_time_type::clock::now(), ec);  // LRU: mark as recently used
  return true;
}

void DiskCache::store(const std::string& key, const void* data, std::size_t bytes) {
  LHVIS_ASSERT(key.size() <= 96, "cache key too long: {}", key);
  EntryHeader h{};
  std::memcpy(h.magic, kMagic, 8);
  h.version = kFormatVersion;
  h.keyLength = static_cast<uint32_t>(key.size());
  h.payloadBytes = bytes;
  h.payloadHash = hashBytes(data, bytes);
  std::memcpy(h.key, key.data(), key.size());
  try {
    AtomicFile f(entryPath(key));
    f.write(&h, sizeof h);
    static const std::vector<char> pad(kPayloadOffset - sizeof h, 0);
    f.write(pad.data(), pad.size());
    f.write(data, bytes);
    f.commit();
  } catch (const InputError& e) {
    // A full disk or read-only cache must not stop the analysis; the result is just not kept.
    std::fprintf(stderr, "lhvis: warning: cache entry not written (%s)\n", e.what());
    return;
  }
  evict();
}

void DiskCache::evict() {
  struct Entry {
    fs::path path;
    uint64_t size;
    fs::file_time_type time;
  };
  std::vector<Entry> entries;
  uint64_t total = 0;
  std::error_code ec;
  // Everything in the folder counts against the cap (the temporaries of entries being written by
  // this or a concurrent run, anything else put there); only entries are evicted.
  for (const auto& e : fs::directory_iterator(dir_, ec)) {
    std::error_code fe;
    if (!e.is_regular_file(fe)) continue;
    const uint64_t s = e.file_size(fe);
    if (fe) continue;  // gone meanwhile (renamed into place or evicted by another run)
    total += s;
    if (e.path().extension() == ".lhc") entries.push_back({e.path(), s, e.last_write_time(fe)});
  }
  if (total <= maxBytes_) return;
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.time < b.time; });
  for (const auto& e : entries) {
    if (total <= maxBytes_) break;
    std::error_code re;
    fs::remove(e.path, re);
    total -= e.size;
  }
}

}  // namespace lhvis
