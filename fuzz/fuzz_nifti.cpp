// NIfTI: one .nii file (.nii.gz when the input starts with gzip's magic), or with kSplit an
// Analyze-style pair in.hdr + in.img.
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace lhvis::fuzz;
  setUp();
  const auto parts = split(asText(data, size), 2);
  const auto& dir = scratch();
  if (parts.size() == 2) {
    writeFile(dir / "in.hdr", parts[0]);
    writeFile(dir / "in.img", parts[1]);
    read(dir / "in.hdr");
    return 0;
  }
  const bool gz = size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
  const auto file = dir / (gz ? "in.nii.gz" : "in.nii");
  writeFile(file, parts[0]);
  read(file);
  return 0;
}
