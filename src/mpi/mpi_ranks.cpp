#include "mpi/mpi_ranks.hpp"

// The C interface only (OpenMPI and MPICH would otherwise pull in their deprecated C++ bindings).
#define OMPI_SKIP_MPICXX 1
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>

#include <algorithm>
#include <cstdlib>
#include <stdexcept>

#include <fmt/format.h>

#include "core/error.hpp"

namespace lhvis {
namespace {

void check(int rc, const char* what) {
  if (rc == MPI_SUCCESS) return;
  char text[MPI_MAX_ERROR_STRING];
  int n = 0;
  MPI_Error_string(rc, text, &n);
  throw std::runtime_error(fmt::format("{}: {}", what, std::string(text, static_cast<std::size_t>(n))));
}

// MPI counts are int: large buffers go in pieces.
constexpr std::size_t kPiece = std::size_t{1} << 30;

class MpiFile final : public SharedFile {
 public:
  explicit MpiFile(const std::filesystem::path& path) : path_(path) {
    check(MPI_File_open(MPI_COMM_WORLD, path.c_str(), MPI_MODE_RDWR, MPI_INFO_NULL, &file_), "MPI_File_open");
  }
  ~MpiFile() override { MPI_File_close(&file_); }
  void writeAt(uint64_t offset, const void* data, std::size_t bytes) override {
    const auto* p = static_cast<const char*>(data);
    for (std::size_t done = 0; done < bytes;) {
      const std::size_t n = std::min(kPiece, bytes - done);
      MPI_Status st;
      const int rc = MPI_File_write_at(file_, static_cast<MPI_Offset>(offset + done), p + done, static_cast<int>(n), MPI_BYTE, &st);
      if (rc != MPI_SUCCESS) throw InputError(path_, "MPI_File_write_at failed (disk full?)");
      done += n;
    }
  }
  void readAt(uint64_t offset, void* data, std::size_t bytes) override {
    auto* p = static_cast<char*>(data);
    for (std::size_t done = 0; done < bytes;) {
      const std::size_t n = std::min(kPiece, bytes - done);
      MPI_Status st;
      const int rc = MPI_File_read_at(file_, static_cast<MPI_Offset>(offset + done), p + done, static_cast<int>(n), MPI_BYTE, &st);
      if (rc != MPI_SUCCESS) throw InputError(path_, "MPI_File_read_at failed");
      done += n;
    }
  }

 private:
  std::filesystem::path path_;
  MPI_File file_ = MPI_FILE_NULL;
};

class MpiRanks final : public Ranks {
 public:
  MpiRanks() {
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
  }
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  void sum(std::vector<uint64_t>& v, bool everyRank) override {
    for (std::size_t at = 0; at < v.size(); at += kPiece / 8) {
      const int n = static_cast<int>(std::min(kPiece / 8, v.size() - at));
      if (everyRank)
        check(MPI_Allreduce(MPI_IN_PLACE, v.data() + at, n, MPI_UINT64_T, MPI_SUM, MPI_COMM_WORLD), "MPI_Allreduce");
      else if (rank_ == 0)
        check(MPI_Reduce(MPI_IN_PLACE, v.data() + at, n, MPI_UINT64_T, MPI_SUM, 0, MPI_COMM_WORLD), "MPI_Reduce");
      else
        check(MPI_Reduce(v.data() + at, nullptr, n, MPI_UINT64_T, MPI_SUM, 0, MPI_COMM_WORLD), "MPI_Reduce");
    }
  }
  void minimum(std::vector<double>& v) override {
    check(MPI_Allreduce(MPI_IN_PLACE, v.data(), static_cast<int>(v.size()), MPI_DOUBLE, MPI_MIN, MPI_COMM_WORLD), "MPI_Allreduce");
  }
  void maximum(std::vector<double>& v) override {
    check(MPI_Allreduce(MPI_IN_PLACE, v.data(), static_cast<int>(v.size()), MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD), "MPI_Allreduce");
  }
  void broadcast(std::vector<int32_t>& v) override {
    int64_t n = static_cast<int64_t>(v.size());
    check(MPI_Bcast(&n, 1, MPI_INT64_T, 0, MPI_COMM_WORLD), "MPI_Bcast");
    v.resize(static_cast<std::size_t>(n));
    check(MPI_Bcast(v.data(), static_cast<int>(n), MPI_INT32_T, 0, MPI_COMM_WORLD), "MPI_Bcast");
  }
  void broadcast(std::string& s) override {
    int64_t n = static_cast<int64_t>(s.size());
    check(MPI_Bcast(&n, 1, MPI_INT64_T, 0, MPI_COMM_WORLD), "MPI_Bcast");
    s.resize(static_cast<std::size_t>(n));
    check(MPI_Bcast(s.data(), static_cast<int>(n), MPI_CHAR, 0, MPI_COMM_WORLD), "MPI_Bcast");
  }
  std::optional<std::pair<int, std::string>> agree(const std::string& error) override {
    // The lowest failed rank speaks for all.
    int mine = error.empty() ? size_ : rank_, first = size_;
    check(MPI_Allreduce(&mine, &first, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD), "MPI_Allreduce");
    if (first == size_) return std::nullopt;
    std::string text = rank_ == first ? error : std::string();
    int64_t n = static_cast<int64_t>(text.size());
    check(MPI_Bcast(&n, 1, MPI_INT64_T, first, MPI_COMM_WORLD), "MPI_Bcast");
    text.resize(static_cast<std::size_t>(n));
    check(MPI_Bcast(text.data(), static_cast<int>(n), MPI_CHAR, first, MPI_COMM_WORLD), "MPI_Bcast");
    return std::pair{first, text};
  }
  std::unique_ptr<SharedFile> open(const std::filesystem::path& path) override { return std::make_unique<MpiFile>(path); }

 private:
  int rank_ = 0, size_ = 1;
};

}  // namespace

bool launchedByMpi() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "MPI_LOCALNRANKS"})
    if (std::getenv(v)) return true;
  return false;
}

struct MpiSession::Impl {
  MpiRanks ranks;
};

MpiSession::MpiSession() {
  int provided = 0;
  check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
  impl_ = std::make_unique<Impl>();
}

MpiSession::~MpiSession() {
  impl_.reset();
  MPI_Finalize();
}

Ranks& MpiSession::ranks() { return impl_->ranks; }

void MpiSession::abortAll(int status) {
  MPI_Abort(MPI_COMM_WORLD, status);
  std::_Exit(status);
}

}  // namespace lhvis
