// The viewer's scripts (lhvis view --script): the input is the script file, parsed by ScriptPlayer
// (every line through parseCommand) without playing it.
#include "app/script_player.hpp"
#include "core/error.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace lhvis;
  fuzz::setUp();
  const auto file = fuzz::scratch() / "run.txt";
  fuzz::writeFile(file, fuzz::asText(data, size));
  try {
    app::ScriptPlayer player(file);
    (void)player.quit();
    fuzz::note("ok");
  } catch (const InputError& e) {
    fuzz::note(e.what());
  }
  return 0;
}
