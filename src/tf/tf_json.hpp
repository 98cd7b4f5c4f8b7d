#pragma once
// The one file format for every transfer function: versioned JSON,
//   {"format": "lhvis-tf", "version": 1, "kind": "1d" | "2d" | "lh", ...}
// described field by field in docs/tf_schema.json (JSON Schema) and docs/rendering.md. Readers
// check everything and throw InputError("<file>", "<json pointer>: <problem>").
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "tf/transfer_function.hpp"

namespace lhvis {

inline constexpr int kTfFormatVersion = 1;

// The JSON document of a transfer function (keys in a stable order). Expects a valid tf.
nlohmann::ordered_json toJson(const TransferFunction& tf);

// Parses and validates an lhvis-tf document. subject names its source in error messages. Throws
// InputError for a wrong "format", an unsupported "version", an unknown "kind", a missing, mistyped
// or unknown field, or values the kind's validate function rejects.
TransferFunction transferFunctionFromJson(const nlohmann::json& j, const std::string& subject);

// Text versions (pretty-printed, two-space indent, final newline) of the two above; fromString also
// throws InputError when the text is not JSON (with the line and column).
std::string transferFunctionToString(const TransferFunction& tf);
TransferFunction transferFunctionFromString(std::string_view text, const std::string& subject);

// Reads a transfer function file: an lhvis-tf document, or a ParaView colour-map preset (a JSON list
// of presets or one preset object with "RGBPoints"), which becomes a 1D function (see
// paraview_preset.hpp; presetName picks a preset by "Name", default the first). Throws InputError
// naming the file when it is missing, unreadable or invalid.
TransferFunction loadTransferFunction(const std::filesystem::path& path, const std::string& presetName = "");

// Writes tf as an lhvis-tf document, atomically. Throws InputError if the file cannot be written.
void saveTransferFunction(const std::filesystem::path& path, const TransferFunction& tf);

}  // namespace lhvis
