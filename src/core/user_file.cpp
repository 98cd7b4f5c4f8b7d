#include "core/user_file.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fmt/format.h>

#include "core/error.hpp"

namespace lhvis {

namespace {
std::string mib(std::uintmax_t bytes) { return fmt::format("{:.1f} MiB", static_cast<double>(bytes) / 1048576.0); }
}  // namespace

std::string readUserFile(const std::filesystem::path& path, const std::string& what, std::uintmax_t maxBytes) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    const int e = errno;
    if (e == ENOENT) throw InputError(path, "no such file");
    throw InputError(path, fmt::format("cannot read the {}: {}", what, std::strerror(e)));
  }
  if (S_ISDIR(st.st_mode)) throw InputError(path, fmt::format("is a folder, not a {}", what));
  if (!S_ISREG(st.st_mode))
    throw InputError(path, fmt::format("is not a regular file (a device, a pipe or a socket), not a {}", what));
  if (static_cast<std::uintmax_t>(st.st_size) > maxBytes)
    throw InputError(path, fmt::format("{} is too large for a {} (at most {})", mib(static_cast<std::uintmax_t>(st.st_size)),
                                       what, mib(maxBytes)));
  // O_NONBLOCK: should the file have been swapped for a FIFO since the stat, open does not wait.
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) throw InputError(path, fmt::format("cannot read the {}: {}", what, std::strerror(errno)));
  struct stat st2 {};
  if (::fstat(fd, &st2) != 0 || !S_ISREG(st2.st_mode)) {
    ::close(fd);
    throw InputError(path, fmt::format("is not a regular file, not a {}", what));
  }
  std::string text;
  char buf[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int e = errno;
      ::close(fd);
      throw InputError(path, fmt::format("cannot read the {}: {}", what, std::strerror(e)));
    }
    if (n == 0) break;
    text.append(buf, static_cast<std::size_t>(n));
    // A file that grows while it is read is still bounded.
    if (text.size() > maxBytes) {
      ::close(fd);
      throw InputError(path, fmt::format("is too large for a {} (at most {})", what, mib(maxBytes)));
    }
  }
  ::close(fd);
  return text;
}

}  // namespace lhvis
