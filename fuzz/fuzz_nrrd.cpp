// NRRD with an attached header (raw, gzip, ascii, hex payloads): the whole input is one .nrrd file.
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace lhvis::fuzz;
  setUp();
  const auto file = scratch() / "in.nrrd";
  writeFile(file, asText(data, size));
  read(file);
  return 0;
}
