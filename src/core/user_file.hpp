#pragma once
// Reading a small text file a user named (a transfer function, a preset, a viewer script): only a
// regular file, of bounded size, checked with stat before it is opened, so that /dev/zero, a FIFO
// or a huge file is refused at once instead of read forever. Every failure is InputError(path, ...).
#include <cstdint>
#include <filesystem>
#include <string>

namespace lhvis {

inline constexpr std::uintmax_t kMaxUserFileBytes = std::uintmax_t{64} << 20;  // 64 MiB

// The whole file. `what` names the kind of file for the messages ("transfer function file").
std::string readUserFile(const std::filesystem::path& path, const std::string& what,
                         std::uintmax_t maxBytes = kMaxUserFileBytes);

}  // namespace lhvis
