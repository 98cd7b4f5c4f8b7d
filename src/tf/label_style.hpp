#pragma once
// Per-label styles over a transfer function (issue 10): with the classification's voxel labels
// (one label per cluster, or with the 26-connected split one per object of a cluster), a label
// can be hidden, faded or recoloured, so that two objects of one material, or an object and the
// holder it sits in, are shown apart although the transfer function cannot tell them apart.
//
// The ray casters apply a style after the transfer function (any kind, gradient weighting
// included): a hidden label makes the sample transparent; otherwise the opacity is multiplied by
// the style's factor and the style's colour replaces the sample's when it overrides; shading
// follows. A label beyond the table is drawn as a default LabelStyle (visible, factor 1, the
// transfer function's colour). See docs/rendering.md, "Labels".
#include <string>
#include <vector>

#include "core/vec.hpp"
#include "tf/tf_lookup.hpp"

namespace lhvis {

struct LabelStyle {
  bool visible = true;
  // Multiplies the transfer function's opacity (given per reference step, before the renderer
  // corrects it for its step), in [0, 1]: 0.5 on a homogeneous medium of opacity a gives the
  // absorption of a medium of opacity a / 2.
  float opacity = 1.0f;
  bool overrideColor = false;  // true: color replaces the transfer function's colour
  Vec3f color{1, 1, 1};        // straight RGB in [0, 1]
  bool operator==(const LabelStyle&) const = default;
};

// Styles indexed by label value: styles[v] is for the voxels of label v (0: voxels of no cluster).
struct LabelStyleTable {
  std::vector<LabelStyle> styles;
  bool operator==(const LabelStyleTable&) const = default;
};

// The most styles a table may hold: one per uint16 label value.
inline constexpr int kMaxLabelStyles = 65536;

// Throws InputError(subject, ...) naming the label for more than kMaxLabelStyles styles, or an
// opacity factor or colour channel outside [0, 1] (NaN included).
void validateLabelStyles(const LabelStyleTable& table, const std::string& subject);

// The texels the ray casters read (the encoding of LutViewLabels in tf_lookup.hpp): texel v is
// (r, g, b, factor), r = kLabelKeepColor when the label keeps the transfer function's colour,
// factor 0 for a hidden label. Trailing styles that change nothing are dropped, since a label
// beyond the table reads the neutral texel anyway: an all-default table gives no texels, which
// turns the label step off. Expects a valid table.
std::vector<Color4> labelStyleTexels(const LabelStyleTable& table);

}  // namespace lhvis
