#pragma once
// Shared by the fuzz harnesses (fuzz/fuzz_*.cpp): a per-process scratch folder the file readers
// read from, splitting one input into several files, and the bounds every harness runs under.
// A harness catches InputError (the readers' answer to bad input) and lets everything else escape:
// another exception type terminates the process, which libFuzzer (and the standalone driver, see
// standalone_main.cpp) reports as a crash.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "io/volume_io.hpp"

namespace lhvis::fuzz {

// Sets the bounds once per process: LHVIS_MAX_VOLUME_BYTES=64 MiB (the readers refuse larger
// claims before they allocate), one lhvis thread and one ITK thread (deterministic, cheap).
void setUp();

// An empty scratch folder of this process (created on first use, emptied on every call, removed
// at exit).
const std::filesystem::path& scratch();

// Writes bytes to a file (creating its folder).
void writeFile(const std::filesystem::path& path, std::string_view bytes);

// The separator that splits one input into several files: a detached header and its data, the
// slices of a DICOM folder. Seeds are made with it (fuzz/make_seeds.sh); mutations may remove it.
inline constexpr std::string_view kSplit = "\n--LHVIS-FUZZ-SPLIT--\n";
std::vector<std::string_view> split(std::string_view input, std::size_t maxParts);

// With LHVIS_FUZZ_VERBOSE set, prints what an input gave ("ok" or the InputError): shows
// whether seeds are valid.
void note(const char* what);

// readVolume(path, options); InputError is the expected answer to a bad file and is swallowed.
void read(const std::filesystem::path& path, const ReadOptions& options = {});

inline std::string_view asText(const uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

}  // namespace lhvis::fuzz
