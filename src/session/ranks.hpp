#pragma once
// The processes of one streamed analysis (issue 15): one (the default) or the ranks of an MPI job
// (src/mpi, `mpirun -np N lhvis analyze`). analyzeStreamed gives each rank a contiguous run of
// slabs and combines what the ranks found through this interface: sums and extrema of the
// statistics, the histograms reduced to rank 0, the clusters broadcast from it, and the parts of
// the raw outputs written by each rank at their offsets in one shared file. The session layer
// does not include MPI; the MPI implementation lives in src/mpi (library lhvis_mpi).
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace lhvis {

// A file the ranks write parts of (the temporary of a raw output, or a scratch file): opened by
// every rank, written at byte offsets, closed by every rank.
class SharedFile {
 public:
  virtual ~SharedFile() = default;
  virtual void writeAt(uint64_t offset, const void* data, std::size_t bytes) = 0;
  virtual void readAt(uint64_t offset, void* data, std::size_t bytes) = 0;
};

class Ranks {
 public:
  virtual ~Ranks() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  // Element-wise sums, the result on every rank (allreduce) or on rank 0 only (reduce; the others'
  // values are then unspecified).
  virtual void sum(std::vector<uint64_t>& values, bool everyRank) = 0;
  virtual void minimum(std::vector<double>& values) = 0;  // on every rank
  virtual void maximum(std::vector<double>& values) = 0;  // on every rank
  virtual void broadcast(std::vector<int32_t>& values) = 0;   // from rank 0 (sizes may differ before)
  virtual void broadcast(std::string& text) = 0;              // from rank 0
  // Every rank says whether it failed (error non-empty); all return the first failed rank and its
  // error, or nothing. Every rank must call it at the same points.
  virtual std::optional<std::pair<int, std::string>> agree(const std::string& error) = 0;
  // Opens path (every rank, collectively) for writing and reading at offsets; rank 0 created it.
  virtual std::unique_ptr<SharedFile> open(const std::filesystem::path& path) = 0;
};

// A local file opened for reading and writing at offsets (pread/pwrite): what one process' Ranks
// opens, and the streamed analysis' scratch files. Throws InputError naming the file.
std::unique_ptr<SharedFile> openLocalFile(const std::filesystem::path& path);

// One process: every operation is the identity.
Ranks& singleProcess();

}  // namespace lhvis
