// MetaImage: an input without kSplit is one .mha file; with it, a .mhd header and its data file
// in.raw (the seeds name "ElementDataFile = in.raw"; in.zraw for compressed data).
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace lhvis::fuzz;
  setUp();
  const auto parts = split(asText(data, size), 3);
  const auto& dir = scratch();
  if (parts.size() == 1) {
    writeFile(dir / "in.mha", parts[0]);
    read(dir / "in.mha");
    return 0;
  }
  writeFile(dir / "in.mhd", parts[0]);
  writeFile(dir / "in.raw", parts[1]);
  writeFile(dir / "in.zraw", parts[1]);
  if (parts.size() > 2) writeFile(dir / "in.002", parts[2]);
  read(dir / "in.mhd");
  return 0;
}
