#pragma once
// Where derived data (gradients, second derivatives, LH values) is kept between runs. The analysis
// pipeline talks to this interface; io/disk_cache.hpp implements it on disk (thesis 4.4: derived
// data is stored once per data set and reused).
#include <cstddef>
#include <string>

namespace lhvis {

class ArtifactStore {
 public:
  virtual ~ArtifactStore() = default;
  // Fills dst with exactly bytes bytes stored under key; false when absent, of another size, or
  // corrupt (a corrupt entry is discarded, so the caller recomputes and stores it again).
  virtual bool load(const std::string& key, void* dst, std::size_t bytes) = 0;
  // True when an entry of exactly bytes bytes is stored under key (cheap: no payload is read), so a
  // caller allocates a buffer only for entries that exist.
  virtual bool contains(const std::string& key, std::size_t bytes) = 0;
  // Stores bytes under key, atomically: a reader never sees half an entry.
  virtual void store(const std::string& key, const void* data, std::size_t bytes) = 0;
};

}  // namespace lhvis
