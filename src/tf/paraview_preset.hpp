#pragma once
// ParaView colour-map presets (the JSON that ParaView's "Choose Preset" dialog imports and exports):
// a list of objects with "Name", "ColorSpace", "RGBPoints" [x, r, g, b, ...] and optionally
// "Points" [x, opacity, midpoint, sharpness, ...]. Imported as, and exported from, 1D transfer
// functions, so users bring their presets and take ours back.
#include <filesystem>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "tf/transfer_function.hpp"

namespace lhvis {

struct ParaViewImportOptions {
  std::string name;  // the preset to take by "Name"; empty: the first preset with "RGBPoints"
  // Map the preset's x range (its first to last RGBPoints x) linearly onto this range, as ParaView
  // does when it applies a preset to data; unset: keep the preset's x values as intensities.
  std::optional<ValueRange> rescaleTo;
};

// Converts a preset (or a list of presets) to a 1D transfer function. The colour function and the
// opacity function are merged onto the union of their x positions, so the result is the same
// piecewise-linear function. Colours interpolated in "RGB" and "Step" are exact; "HSV", "Lab",
// "Lab/CIEDE2000" and "Diverging" (Moreland's Msh) segments, and opacity segments with a midpoint
// other than 0.5 or a sharpness above 0, are approximated by 32 linear pieces each (VTK's
// formulas). Without "Points" the opacity ramps linearly from 0 to 1 over the RGBPoints range
// (ParaView's default). Throws InputError(subject, ...) for a missing preset, missing or malformed
// "RGBPoints"/"Points", decreasing x, or values outside [0, 1].
TransferFunction1D importParaViewPreset(const nlohmann::json& j, const std::string& subject,
                                        const ParaViewImportOptions& options = {});

// A list with one preset: "Name" (name, or tf.name, or "lhvis"), "ColorSpace": "RGB", "RGBPoints"
// and "Points" (midpoint 0.5, sharpness 0: linear) from tf's points. Expects a valid tf.
nlohmann::ordered_json exportParaViewPreset(const TransferFunction1D& tf, const std::string& name = "");

// File versions of the two above. Throw InputError naming the file.
TransferFunction1D loadParaViewPreset(const std::filesystem::path& path, const ParaViewImportOptions& options = {});
void saveParaViewPreset(const std::filesystem::path& path, const TransferFunction1D& tf, const std::string& name = "");

// True when a parsed JSON document looks like a ParaView preset (a list, or an object with
// "RGBPoints") rather than an lhvis-tf document.
bool looksLikeParaViewPreset(const nlohmann::json& j);

}  // namespace lhvis
