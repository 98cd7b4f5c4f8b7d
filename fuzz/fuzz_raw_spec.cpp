// Headerless raw volumes: the input's first line is a --raw spec (DIMS:TYPE[:little|big][:skip=N]),
// the rest the file it describes. parseRawSpec must answer every spec with a RawSpec or InputError;
// a parsed spec then reads the file.
#include "core/error.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace lhvis::fuzz;
  setUp();
  std::string_view text = asText(data, size);
  const auto nl = text.find('\n');
  const std::string_view spec = text.substr(0, nl);
  const std::string_view payload = nl == std::string_view::npos ? std::string_view() : text.substr(nl + 1);
  lhvis::ReadOptions options;
  try {
    options.raw = lhvis::parseRawSpec(spec);
  } catch (const lhvis::InputError& e) {
    note(e.what());
    return 0;
  }
  const auto file = scratch() / "in.raw";
  writeFile(file, payload);
  read(file, options);
  return 0;
}
