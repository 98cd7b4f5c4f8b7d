#pragma once
// The on-disk cache of derived data. Location: $LHVIS_CACHE_DIR, else $XDG_CACHE_HOME/lhvis, else
// ~/.cache/lhvis. Each entry is one file named by its key: a header (magic, format version, key,
// payload size, payload hash) and the raw payload. Entries are written to a temporary name and
// renamed; a truncated or corrupt entry fails its size or hash check and is recomputed. When the
// folder grows beyond its limit the least recently used entries are removed: every file in the
// folder counts (temporaries included), only entries are removed. Opening a cache removes the
// temporaries a killed run left there (removeStaleTemporaries in io/atomic_file.hpp).
#include <cstdint>
#include <filesystem>

#include "core/artifact_store.hpp"

namespace lhvis {

class DiskCache final : public ArtifactStore {
 public:
  static constexpr uint32_t kFormatVersion = 2;  // 2: the payload at a page boundary
  // Creates the folder if needed; throws InputError if it cannot. maxBytes bounds the folder.
  explicit DiskCache(std::filesystem::path dir, uint64_t maxBytes = uint64_t{8} << 30);
  static std::filesystem::path defaultDirectory();

  bool contains(const std::string& key, std::size_t bytes) override;
  bool load(const std::string& key, void* dst, std::size_t bytes) override;
  void store(const std::string& key, const void* data, std::size_t bytes) override;
  const std::filesystem::path& directory() const { return dir_; }
  std::filesystem::path entryPath(const std::string& key) const;

 private:
  void evict();
  std::filesystem::path dir_;
  uint64_t maxBytes_;
};

}  // namespace lhvis
