#include "session/ranks.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "core/error.hpp"

namespace lhvis {
namespace {

class LocalFile final : public SharedFile {
 public:
  explicit LocalFile(const std::filesystem::path& path) : path_(path) {
    fd_ = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
    if (fd_ < 0) throw InputError(path, std::string("cannot open: ") + std::strerror(errno));
  }
  ~LocalFile() override { ::close(fd_); }
  void writeAt(uint64_t offset, const void* data, std::size_t bytes) override {
    const auto* p = static_cast<const char*>(data);
    while (bytes > 0) {
      const ssize_t n = ::pwrite(fd_, p, bytes, static_cast<off_t>(offset));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) throw InputError(path_, std::string("write failed: ") + std::strerror(errno));
      p += n, offset += static_cast<uint64_t>(n), bytes -= static_cast<std::size_t>(n);
    }
  }
  void readAt(uint64_t offset, void* data, std::size_t bytes) override {
    auto* p = static_cast<char*>(data);
    while (bytes > 0) {
      const ssize_t n = ::pread(fd_, p, bytes, static_cast<off_t>(offset));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) throw InputError(path_, std::string("cannot read back: ") + std::strerror(errno));
      p += n, offset += static_cast<uint64_t>(n), bytes -= static_cast<std::size_t>(n);
    }
  }

 private:
  std::filesystem::path path_;
  int fd_ = -1;
};

class SingleProcess final : public Ranks {
 public:
  int rank() const override { return 0; }
  int size() const override { return 1; }
  void sum(std::vector<uint64_t>&, bool) override {}
  void minimum(std::vector<double>&) override {}
  void maximum(std::vector<double>&) override {}
  void broadcast(std::vector<int32_t>&) override {}
  void broadcast(std::string&) override {}
  std::optional<std::pair<int, std::string>> agree(const std::string& error) override {
    if (error.empty()) return std::nullopt;
    return std::pair{0, error};
  }
  std::unique_ptr<SharedFile> open(const std::filesystem::path& path) override { return openLocalFile(path); }
};

}  // namespace

std::unique_ptr<SharedFile> openLocalFile(const std::filesystem::path& path) { return std::make_unique<LocalFile>(path); }

Ranks& singleProcess() {
  static SingleProcess p;
  return p;
}

}  // namespace lhvis
