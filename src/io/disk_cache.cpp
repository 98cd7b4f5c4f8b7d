#include "io/disk_cache.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <vector>

#include "core/error.hpp"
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

}  // namespace

DiskCache::DiskCache(fs::path dir, uint64_t maxBytes) : dir_(std::move(dir)), maxBytes_(maxBytes) {
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (ec || !fs::is_directory(dir_)) throw InputError(dir_, "cannot create the cache folder: " + ec.message());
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
  return fs::file_size(entryPath(key), ec) == sizeof(EntryHeader) + bytes && !ec;
}

bool DiskCache::load(const std::string& key, void* dst, std::size_t bytes) {
  const fs::path p = entryPath(key);
  std::ifstream in(p, std::ios::binary);
  if (!in) return false;
  auto discard = [&] {
    in.close();
    std::error_code ec;
    fs::remove(p, ec);
    return false;
  };
  EntryHeader h{};
  in.read(reinterpret_cast<char*>(&h), sizeof h);
  if (in.gcount() != sizeof h || std::memcmp(h.magic, kMagic, 8) != 0 || h.version != kFormatVersion ||
      h.keyLength != key.size() || key.size() > sizeof h.key || std::memcmp(h.key, key.data(), key.size()) != 0)
    return discard();
  if (h.payloadBytes != bytes) return false;  // another size was asked for: not corrupt, just not this
  std::error_code ec;
  if (fs::file_size(p, ec) != sizeof h + bytes) return discard();
  in.read(static_cast<char*>(dst), static_cast<std::streamsize>(bytes));
  if (static_cast<std::size_t>(in.gcount()) != bytes || hashBytes(dst, bytes) != h.payloadHash) return discard();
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
  for (const auto& e : fs::directory_iterator(dir_, ec)) {
    if (!e.is_regular_file(ec) || e.path().extension() != ".lhc") continue;
    const uint64_t s = e.file_size(ec);
    entries.push_back({e.path(), s, e.last_write_time(ec)});
    total += s;
  }
  if (total <= maxBytes_) return;
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.time < b.time; });
  for (const auto& e : entries) {
    if (total <= maxBytes_) break;
    fs::remove(e.path, ec);
    total -= e.size;
  }
}

}  // namespace lhvis
