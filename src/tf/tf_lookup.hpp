#pragma once
// Transfer-function lookup tables as the renderers see them: flat float RGBA arrays with their
// domain, and the lookups. Shared by the CPU ray caster and (mirrored line for line in GLSL) the
// OpenGL one, so this header depends on nothing but the standard library.
//
// Addressing follows OpenGL textures with CLAMP_TO_EDGE, so a GLSL `texture()` call gives the same
// value: a table of n texels spans its domain [lo, hi]; texel i holds the function at the texel
// centre lo + (i + 0.5) (hi - lo) / n. Linear filtering interpolates between the two nearest texel
// centres and holds the edge texels beyond the outer centres; nearest filtering returns the texel
// whose cell [lo + i w, lo + (i + 1) w) contains the value (w = (hi - lo) / n).
#include <algorithm>
#include <cmath>
#include <cstdint>

namespace lhvis {

// Straight (not premultiplied) colour and opacity, each in [0, 1].
struct Color4 {
  float r = 0, g = 0, b = 0, a = 0;
  constexpr bool operator==(const Color4&) const = default;
};

constexpr Color4 lerp(const Color4& p, const Color4& q, float t) {
  return {p.r + t * (q.r - p.r), p.g + t * (q.g - p.g), p.b + t * (q.b - p.b), p.a + t * (q.a - p.a)};
}

// The kinds of transfer function, i.e. what a sample is classified by.
enum class TfKind : uint8_t {
  Intensity1D,          // intensity -> RGBA ("1d"; 1D table)
  IntensityGradient2D,  // intensity x gradient magnitude -> RGBA ("2d", Kindlmann; thesis 2.5, 4.4.4; 2D table)
  Lh,                   // (F_L, F_H) -> RGBA from clusters and edits ("lh"; thesis 4.4.5; 2D table)
};

enum class LutFilter : uint8_t {
  Linear,   // intensity and intensity x gradient-magnitude tables (smooth functions)
  Nearest,  // the LH table (cluster labels: a bin belongs to one cluster, no mixing of colours)
};

// texels per unit of the domain: n / (hi - lo), 0 for a degenerate domain (hi <= lo), which then
// maps every value to the first texel.
inline float lutScale(float lo, float hi, int n) { return hi > lo ? static_cast<float>(n) / (hi - lo) : 0.0f; }

// A 1D table over [lo, hi]; size >= 1 texels; scale = lutScale(lo, hi, size).
struct LutView1D {
  const Color4* texels = nullptr;
  int size = 0;
  float lo = 0, hi = 1;
  LutFilter filter = LutFilter::Linear;
  float scale = 0;
};

// A 2D table over [xLo, xHi] x [yLo, yHi], x fastest: texel (i, j) is texels[i + width * j];
// xScale = lutScale(xLo, xHi, width), yScale = lutScale(yLo, yHi, height).
struct LutView2D {
  const Color4* texels = nullptr;
  int width = 0, height = 0;
  float xLo = 0, xHi = 1, yLo = 0, yHi = 1;
  LutFilter filter = LutFilter::Linear;
  float xScale = 0, yScale = 0;
};

// The texel coordinate of a value: u * n - 0.5 with u = (v - lo) / (hi - lo), so texel i's centre
// is at coordinate i (scale = n / (hi - lo), from lutScale).
inline float lutCoordinate(float v, float lo, float scale) { return (v - lo) * scale - 0.5f; }

// The one texel nearest filtering reads for a coordinate c (from lutCoordinate), clamped.
inline int lutNearestIndex(float c, int n) {
  return std::clamp(static_cast<int>(std::floor(c + 0.5f)), 0, n - 1);
}

// The lower texel and weight of the upper one for linear filtering at coordinate c. Beyond the outer
// texel centres both indices are the edge texel (CLAMP_TO_EDGE).
struct LutLinearTap {
  int i0, i1;
  float t;
};
inline LutLinearTap lutLinearTap(float c, int n) {
  if (!(c > 0.0f)) return {0, 0, 0.0f};  // also NaN
  if (c >= static_cast<float>(n - 1)) return {n - 1, n - 1, 0.0f};
  const int i0 = static_cast<int>(c);
  return {i0, i0 + 1, c - static_cast<float>(i0)};
}

// Colour and opacity of the 1D table at v (any v; clamped to the table's edge), linear filtering.
inline Color4 lookup1DLinear(const LutView1D& lut, float v) {
  const LutLinearTap t = lutLinearTap(lutCoordinate(v, lut.lo, lut.scale), lut.size);
  return lerp(lut.texels[t.i0], lut.texels[t.i1], t.t);
}
inline Color4 lookup1DNearest(const LutView1D& lut, float v) {
  return lut.texels[lutNearestIndex(lutCoordinate(v, lut.lo, lut.scale), lut.size)];
}
// With the table's own filter.
inline Color4 lookup1D(const LutView1D& lut, float v) {
  return lut.filter == LutFilter::Nearest ? lookup1DNearest(lut, v) : lookup1DLinear(lut, v);
}

// Colour and opacity of the 2D table at (x, y), clamped to the edges: bilinear, nearest, or the
// table's own filter.
inline Color4 lookup2DLinear(const LutView2D& lut, float x, float y) {
  const LutLinearTap tx = lutLinearTap(lutCoordinate(x, lut.xLo, lut.xScale), lut.width);
  const LutLinearTap ty = lutLinearTap(lutCoordinate(y, lut.yLo, lut.yScale), lut.height);
  const Color4* row0 = lut.texels + lut.width * ty.i0;
  const Color4* row1 = lut.texels + lut.width * ty.i1;
  return lerp(lerp(row0[tx.i0], row0[tx.i1], tx.t), lerp(row1[tx.i0], row1[tx.i1], tx.t), ty.t);
}
inline Color4 lookup2DNearest(const LutView2D& lut, float x, float y) {
  const int i = lutNearestIndex(lutCoordinate(x, lut.xLo, lut.xScale), lut.width);
  const int j = lutNearestIndex(lutCoordinate(y, lut.yLo, lut.yScale), lut.height);
  return lut.texels[i + lut.width * j];
}
inline Color4 lookup2D(const LutView2D& lut, float x, float y) {
  return lut.filter == LutFilter::Nearest ? lookup2DNearest(lut, x, y) : lookup2DLinear(lut, x, y);
}

// Per-label styles as the renderers read them (labelStyleTexels, label_style.hpp): texel v is
// the style of label v as (r, g, b, a) = the colour that replaces the transfer function's, or
// r = kLabelKeepColor to keep it, and a = the factor on its opacity (0: the label is hidden).
// A label at or beyond size reads the neutral texel (visible, factor 1, the TF's colour), so a
// table need not cover every label. The GLSL version reads the texels with texelFetch from a
// texture of `size` texels and makes the same range check.
struct LutViewLabels {
  const Color4* texels = nullptr;
  int size = 0;
};

inline constexpr float kLabelKeepColor = -1.0f;  // any r < 0 keeps the colour; this is the one stored
inline constexpr Color4 kNeutralLabelTexel{kLabelKeepColor, kLabelKeepColor, kLabelKeepColor, 1.0f};

inline Color4 lookupLabelStyle(const LutViewLabels& styles, uint32_t label) {
  return label < static_cast<uint32_t>(styles.size) ? styles.texels[label] : kNeutralLabelTexel;
}

// The inclusive range of texels any value in [vLo, vHi] can read, for either filter: the basis of
// the empty-space test (a brick is empty when every texel in its range has zero opacity).
struct LutIndexRange {
  int first, last;
};
inline LutIndexRange lutIndexRange(float vLo, float vHi, float lo, float hi, int n) {
  const float scale = lutScale(lo, hi, n);
  const float c0 = lutCoordinate(vLo, lo, scale), c1 = lutCoordinate(vHi, lo, scale);
  // floor(c0) is the lowest linear tap and floor(c0 + 0.5) >= floor(c0) the nearest one; ceil(c1)
  // bounds the highest linear tap floor(c1) + 1 only when c1 is fractional, so take floor(c1) + 1.
  const int first = std::clamp(static_cast<int>(std::floor(c0)), 0, n - 1);
  const int last = std::clamp(static_cast<int>(std::floor(c1)) + 1, 0, n - 1);
  return {first, last};
}

}  // namespace lhvis
