// A DICOM folder: the input is split (kSplit) into up to 8 slice files s0.dcm ... s7.dcm of one
// folder, which is read as a series.
#include <string>

#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace lhvis::fuzz;
  setUp();
  const auto parts = split(asText(data, size), 8);
  const auto dir = scratch() / "series";
  for (std::size_t i = 0; i < parts.size(); ++i) writeFile(dir / ("s" + std::to_string(i) + ".dcm"), parts[i]);
  read(dir);
  return 0;
}
