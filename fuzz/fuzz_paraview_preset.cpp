// ParaView colour-map presets: parsed as JSON, imported (with and without rescaling), rasterized.
#include "core/error.hpp"
#include "fuzz_common.hpp"
#include "tf/paraview_preset.hpp"
#include "tf/tf_json_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace lhvis;
  fuzz::setUp();
  try {
    const auto j = tfjson::parseJsonText(fuzz::asText(data, size), "fuzz.json");
    (void)looksLikeParaViewPreset(j);
    const TransferFunction1D tf = importParaViewPreset(j, "fuzz.json");
    (void)rasterize1D(tf, ValueRange{0, 1000}, 64);
    (void)exportParaViewPreset(tf);
    ParaViewImportOptions rescale;
    rescale.rescaleTo = ValueRange{-1000, 3000};
    (void)importParaViewPreset(j, "fuzz.json", rescale);
    fuzz::note("ok");
  } catch (const InputError& e) {
    fuzz::note(e.what());
  }
  return 0;
}
