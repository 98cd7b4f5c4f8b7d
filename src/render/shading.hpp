#pragma once
// Blinn-Phong shading of a volume sample with the gradient as the surface normal (thesis 4.5.3,
// [Bli77]). Plain structs and one inline function, mirrored line for line by the GLSL ray caster.
#include <algorithm>
#include <cmath>

#include "core/vec.hpp"

namespace lhvis {

struct Material {
  float ambient = 0.25f;
  float diffuse = 0.7f;
  float specular = 0.3f;   // white highlights, added to the coloured part
  float shininess = 24.0f; // Blinn-Phong exponent
};

// The per-ray shading inputs, all unit vectors in the grid's own frame (the frame the gradient is
// given in): toLight and toEye point from the sample to the light and the eye, halfway is their
// normalized sum.
struct ShadingFrame {
  Vec3f toLight, toEye, halfway;
};

// x^n for x in [0, 1]: by repeated squaring when n is a whole number up to 1024 (the usual case:
// a few multiplications instead of a call to pow), else std::pow. Both agree to float rounding.
inline float specularPower(float x, float n) {
  const int whole = static_cast<int>(n);
  if (static_cast<float>(whole) != n || whole < 0 || whole > 1024) return std::pow(x, n);
  float r = 1.0f;
  for (int e = whole; e > 0; e >>= 1, x *= x)
    if (e & 1) r *= x;
  return r;
}

// Colour c lit by a white directional light. The normal is -gradient (pointing from dense to less
// dense material, i.e. out of the object), flipped toward the eye when it faces away, so that both
// sides of a boundary are lit (two-sided lighting). Where |gradient|^2 <= minGradient2 there is no
// surface to speak of and the sample gets ambient + diffuse, as if it faced the light.
inline Vec3f shadeBlinnPhong(const Vec3f& c, const Vec3f& gradient, const ShadingFrame& f, const Material& m,
                             float minGradient2) {
  const float g2 = dot(gradient, gradient);
  if (!(g2 > minGradient2)) return c * std::min(1.0f, m.ambient + m.diffuse);
  Vec3f n = gradient * (-1.0f / std::sqrt(g2));
  if (dot(n, f.toEye) < 0.0f) n = -n;
  const float diffuse = std::max(dot(n, f.toLight), 0.0f);
  const float nh = std::max(dot(n, f.halfway), 0.0f);
  const float specular = diffuse > 0.0f ? specularPower(nh, m.shininess) : 0.0f;
  const float k = m.ambient + m.diffuse * diffuse;
  const float s = m.specular * specular;
  return {std::min(c.x * k + s, 1.0f), std::min(c.y * k + s, 1.0f), std::min(c.z * k + s, 1.0f)};
}

}  // namespace lhvis
