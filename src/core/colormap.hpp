#pragma once
// Colour maps for histogram images.
#include <algorithm>

#include "core/canvas.hpp"

namespace lhvis {

// Viridis (perceptually uniform, colour-blind safe), from a degree-6 polynomial fit of the
// matplotlib table, accurate to about 1% (Matt Zucker's fit); t in [0, 1].
inline Rgb8 viridis(double t) {
  t = std::clamp(t, 0.0, 1.0);
  static constexpr double c[7][3] = {{0.2777273272234177, 0.005407344544966578, 0.3340998053353061},
                                     {0.1050930431085774, 1.404613529898575, 1.384590162594685},
                                     {-0.3308618287255563, 0.214847559468213, 0.09509516302823659},
                                     {-4.634230498983486, -5.799100973351585, -19.33244095627987},
                                     {6.228269936347081, 14.17993336680509, 56.69055260068105},
                                     {4.776384997670288, -13.74514537774601, -65.35303263337234},
                                     {-5.435455855934631, 4.645852612178535, 26.3124352495832}};
  double rgb[3];
  for (int k = 0; k < 3; ++k) {
    double v = c[6][k];
    for (int i = 5; i >= 0; --i) v = v * t + c[i][k];
    rgb[k] = std::clamp(v, 0.0, 1.0);
  }
  return {static_cast<uint8_t>(rgb[0] * 255 + 0.5), static_cast<uint8_t>(rgb[1] * 255 + 0.5),
          static_cast<uint8_t>(rgb[2] * 255 + 0.5)};
}

inline Rgb8 grayLevel(double t) {
  const auto v = static_cast<uint8_t>(std::clamp(t, 0.0, 1.0) * 255 + 0.5);
  return {v, v, v};
}

}  // namespace lhvis
