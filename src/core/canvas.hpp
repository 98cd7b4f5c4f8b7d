#pragma once
// A small raster canvas for the diagnostic images lhvis writes (LH histograms with labelled axes,
// path profiles, bandwidth sweeps): filled rectangles, lines, a built-in 5x7 bitmap font, and
// plot axes with ticks. No dependencies; the colour maps live in colormap.hpp.
#include <string>
#include <string_view>
#include <vector>

#include "core/image.hpp"

namespace lhvis {

class Canvas {
 public:
  Canvas(int width, int height, Rgb8 background);
  int width() const { return image_.width; }
  int height() const { return image_.height; }
  const Image8& image() const { return image_; }
  Image8& image() { return image_; }

  void set(int x, int y, Rgb8 c);  // ignores pixels outside
  void blend(int x, int y, Rgb8 c, float alpha);
  void fillRect(int x0, int y0, int x1, int y1, Rgb8 c);  // inclusive corners, clipped
  void line(int x0, int y0, int x1, int y1, Rgb8 c, int thickness = 1);
  // Text with the 5x7 font (lower case is drawn as upper case); scale multiplies the glyph size.
  void text(int x, int y, std::string_view s, Rgb8 c, int scale = 1);
  static int textWidth(std::string_view s, int scale = 1) { return static_cast<int>(s.size()) * 6 * scale; }
  static int textHeight(int scale = 1) { return 7 * scale; }
  // Text rotated 90 degrees counter-clockwise (for y-axis labels), starting at (x, y) going up.
  void textVertical(int x, int y, std::string_view s, Rgb8 c, int scale = 1);

 private:
  Image8 image_;
};

// A plot area inside a canvas with linear axes; maps data to pixels.
struct PlotArea {
  int left = 0, top = 0, right = 0, bottom = 0;  // pixel rectangle of the data area
  double xmin = 0, xmax = 1, ymin = 0, ymax = 1;
  int px(double x) const;
  int py(double y) const;
};

// Draws the frame, ticks with "nice" round labels, and the axis titles.
void drawAxes(Canvas& c, const PlotArea& a, const std::string& xLabel, const std::string& yLabel, Rgb8 color);
// Round tick values covering [lo, hi] with about n ticks.
std::vector<double> niceTicks(double lo, double hi, int n);
std::string tickLabel(double v);

}  // namespace lhvis
