// lhvis-tf transfer-function JSON (1d, 2d, lh): parsed and validated from text; a function that
// passes is rasterized (small tables), as the renderer would.
#include <variant>

#include "core/error.hpp"
#include "fuzz_common.hpp"
#include "tf/tf_json.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace lhvis;
  fuzz::setUp();
  try {
    const TransferFunction tf = transferFunctionFromString(fuzz::asText(data, size), "fuzz.json");
    if (const auto* f1 = std::get_if<TransferFunction1D>(&tf)) {
      (void)rasterize1D(*f1, ValueRange{0, 1000}, 64);
    } else if (const auto* f2 = std::get_if<TransferFunction2D>(&tf)) {
      (void)rasterize2D(*f2, ValueRange{0, 1000}, 100.0, 32, 32);
    } else if (const auto* lh = std::get_if<LhTransferFunction>(&tf)) {
      (void)rasterizeLh(*lh);
    }
    (void)transferFunctionToString(tf);
    fuzz::note("ok");
  } catch (const InputError& e) {
    fuzz::note(e.what());
  }
  return 0;
}
