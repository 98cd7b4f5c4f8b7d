// NRRD with a detached header: the input is split (fuzz_common.hpp's kSplit) into in.nhdr and the
// data files it may name: in.raw, in.raw.gz and in.002 (the seeds name "data file: in.raw").
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace lhvis::fuzz;
  setUp();
  const auto parts = split(asText(data, size), 4);
  const auto& dir = scratch();
  writeFile(dir / "in.nhdr", parts[0]);
  const char* names[] = {"in.raw", "in.raw.gz", "in.002"};
  for (std::size_t i = 1; i < parts.size(); ++i) writeFile(dir / names[i - 1], parts[i]);
  read(dir / "in.nhdr");
  return 0;
}
