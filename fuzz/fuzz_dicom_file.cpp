// One DICOM file: the whole input is in.dcm.
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace lhvis::fuzz;
  setUp();
  const auto file = scratch() / "in.dcm";
  writeFile(file, asText(data, size));
  read(file);
  return 0;
}
