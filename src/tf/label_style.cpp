#include "tf/label_style.hpp"

#include <fmt/format.h>

#include "core/error.hpp"

namespace lhvis {

void validateLabelStyles(const LabelStyleTable& table, const std::string& subject) {
  if (table.styles.size() > static_cast<std::size_t>(kMaxLabelStyles))
    throw InputError(subject,
                     fmt::format("{} styles, but labels are 16-bit: at most {}", table.styles.size(), kMaxLabelStyles));
  for (std::size_t v = 0; v < table.styles.size(); ++v) {
    const LabelStyle& s = table.styles[v];
    if (!(s.opacity >= 0.0f && s.opacity <= 1.0f))
      throw InputError(subject, fmt::format("label {}: the opacity factor must lie in [0, 1], got {}", v, s.opacity));
    for (float c : {s.color.x, s.color.y, s.color.z})
      if (!(c >= 0.0f && c <= 1.0f))
        throw InputError(subject, fmt::format("label {}: colour channels must lie in [0, 1], got ({}, {}, {})", v,
                                              s.color.x, s.color.y, s.color.z));
  }
}

std::vector<Color4> labelStyleTexels(const LabelStyleTable& table) {
  std::vector<Color4> texels(table.styles.size());
  std::size_t used = 0;
  for (std::size_t v = 0; v < table.styles.size(); ++v) {
    const LabelStyle& s = table.styles[v];
    // A hidden label and a factor of 0 are the same rule (the sample is transparent), so one
    // channel holds both and the kernel tests one number.
    const float factor = s.visible ? s.opacity : 0.0f;
    texels[v] = s.overrideColor ? Color4{s.color.x, s.color.y, s.color.z, factor}
                                : Color4{kLabelKeepColor, kLabelKeepColor, kLabelKeepColor, factor};
    if (!(texels[v] == kNeutralLabelTexel)) used = v + 1;
  }
  texels.resize(used);
  return texels;
}

}  // namespace lhvis
