#include "tf/paraview_preset.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/user_file.hpp"
#include "io/atomic_file.hpp"
#include "tf/tf_json_util.hpp"

namespace lhvis {

using nlohmann::json;
using nlohmann::ordered_json;
using namespace tfjson;

namespace {

constexpr int kPieces = 32;  // linear pieces per segment where the preset's curve is not linear
constexpr double kPi = std::numbers::pi;

struct Rgb {
  double r = 0, g = 0, b = 0;
  bool operator==(const Rgb&) const = default;
};
struct ColorNode {
  double x;
  Rgb c;
};
struct ScalarNode {
  double x, y;
};

enum class ColorSpace { Rgb, Step, Hsv, Lab, Diverging };

// --- colour spaces, after vtkMath and vtkColorTransferFunction ----------------------------------

Rgb toLab(const Rgb& in) {
  auto lin = [](double c) { return c > 0.04045 ? std::pow((c + 0.055) / 1.055, 2.4) : c / 12.92; };
  const double r = lin(in.r), g = lin(in.g), b = lin(in.b);
  double x = (r * 0.4124 + g * 0.3576 + b * 0.1805) / 0.9505;
  double y = r * 0.2126 + g * 0.7152 + b * 0.0722;
  double z = (r * 0.0193 + g * 0.1192 + b * 0.9505) / 1.089;
  auto f = [](double t) { return t > 0.008856 ? std::cbrt(t) : 7.787 * t + 16.0 / 116.0; };
  x = f(x), y = f(y), z = f(z);
  return {116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)};
}

Rgb fromLab(const Rgb& lab) {
  double y = (lab.r + 16.0) / 116.0;
  double x = lab.g / 500.0 + y;
  double z = y - lab.b / 200.0;
  auto f = [](double t) { return t * t * t > 0.008856 ? t * t * t : (t - 16.0 / 116.0) / 7.787; };
  x = 0.9505 * f(x), y = f(y), z = 1.089 * f(z);
  double r = x * 3.2406 + y * -1.5372 + z * -0.4986;
  double g = x * -0.9689 + y * 1.8758 + z * 0.0415;
  double b = x * 0.0557 + y * -0.2040 + z * 1.0570;
  auto gam = [](double c) { return std::clamp(c > 0.0031308 ? 1.055 * std::pow(c, 1 / 2.4) - 0.055 : 12.92 * c, 0.0, 1.0); };
  return {gam(r), gam(g), gam(b)};
}

Rgb labToMsh(const Rgb& lab) {
  const double m = std::sqrt(lab.r * lab.r + lab.g * lab.g + lab.b * lab.b);
  const double s = m > 0.001 ? std::acos(lab.r / m) : 0.0;
  const double h = s > 0.001 ? std::atan2(lab.b, lab.g) : 0.0;
  return {m, s, h};
}
Rgb mshToLab(const Rgb& msh) {
  return {msh.r * std::cos(msh.g), msh.r * std::sin(msh.g) * std::cos(msh.b), msh.r * std::sin(msh.g) * std::sin(msh.b)};
}
double angleDiff(double a, double b) {
  double d = std::abs(a - b);
  while (d >= 2 * kPi) d -= 2 * kPi;
  return d > kPi ? 2 * kPi - d : d;
}
double adjustHue(const Rgb& msh, double unsatM) {
  if (msh.r >= unsatM - 0.1) return msh.b;
  const double spin = msh.g * std::sqrt(unsatM * unsatM - msh.r * msh.r) / (msh.r * std::sin(msh.g));
  return msh.b > -0.3 * kPi ? msh.b + spin : msh.b - spin;
}

// Moreland's diverging interpolation (vtkColorTransferFunctionInterpolateDiverging).
Rgb divergingMix(const Rgb& c1, const Rgb& c2, double s) {
  Rgb m1 = labToMsh(toLab(c1)), m2 = labToMsh(toLab(c2));
  if (m1.g > 0.05 && m2.g > 0.05 && angleDiff(m1.b, m2.b) > 0.33 * kPi) {
    const double mid = std::max({m1.r, m2.r, 88.0});
    if (s < 0.5) m2 = {mid, 0, 0}, s = 2 * s;
    else m1 = {mid, 0, 0}, s = 2 * s - 1;
  }
  if (m1.g < 0.05 && m2.g > 0.05) m1.b = adjustHue(m2, m1.r);
  else if (m2.g < 0.05 && m1.g > 0.05) m2.b = adjustHue(m1, m2.r);
  const Rgb m{(1 - s) * m1.r + s * m2.r, (1 - s) * m1.g + s * m2.g, (1 - s) * m1.b + s * m2.b};
  return fromLab(mshToLab(m));
}

Rgb toHsv(const Rgb& c) {
  const double mx = std::max({c.r, c.g, c.b}), mn = std::min({c.r, c.g, c.b}), d = mx - mn;
  double h = 0;
  if (d > 0) {
    if (mx == c.r) h = (c.g - c.b) / d / 6.0;
    else if (mx == c.g) h = (2.0 + (c.b - c.r) / d) / 6.0;
    else h = (4.0 + (c.r - c.g) / d) / 6.0;
    if (h < 0) h += 1;
  }
  return {h, mx > 0 ? d / mx : 0, mx};
}
Rgb fromHsv(const Rgb& hsv) {
  const double h6 = (hsv.r - std::floor(hsv.r)) * 6.0, s = hsv.g, v = hsv.b;
  const int i = static_cast<int>(h6) % 6;
  const double f = h6 - std::floor(h6), p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  switch (i) {
    case 0: return {v, t, p};
    case 1: return {q, v, p};
    case 2: return {p, v, t};
    case 3: return {p, q, v};
    case 4: return {t, p, v};
    default: return {v, p, q};
  }
}

Rgb mix(ColorSpace cs, const Rgb& a, const Rgb& b, double t) {
  switch (cs) {
    case ColorSpace::Lab: {
      const Rgb la = toLab(a), lb = toLab(b);
      return fromLab({la.r + t * (lb.r - la.r), la.g + t * (lb.g - la.g), la.b + t * (lb.b - la.b)});
    }
    case ColorSpace::Diverging: return divergingMix(a, b, t);
    case ColorSpace::Hsv: {
      Rgb ha = toHsv(a), hb = toHsv(b);
      // The shorter way around the hue circle (VTK's HSVWrap, on by default).
      if (hb.r - ha.r > 0.5) ha.r += 1;
      else if (ha.r - hb.r > 0.5) hb.r += 1;
      return fromHsv({ha.r + t * (hb.r - ha.r), ha.g + t * (hb.g - ha.g), ha.b + t * (hb.b - ha.b)});
    }
    default: return {a.r + t * (b.r - a.r), a.g + t * (b.g - a.g), a.b + t * (b.b - a.b)};
  }
}

// vtkPiecewiseFunction's segment shape: midpoint moves the half-way point, sharpness bends the
// curve toward a step (0: linear, 1: step).
double opacityCurve(double y1, double y2, double mid, double sharp, double x) {
  x = x < mid ? 0.5 * x / mid : 0.5 + 0.5 * (x - mid) / (1.0 - mid);
  if (sharp > 0.99) return x < 0.5 ? y1 : y2;
  if (sharp < 0.01) return (1 - x) * y1 + x * y2;
  if (x < 0.5) x = 0.5 * std::pow(x * 2.0, 1.0 + 10.0 * sharp);
  else if (x > 0.5) x = 1.0 - 0.5 * std::pow((1.0 - x) * 2.0, 1.0 + 10.0 * sharp);
  const double xx = x * x, xxx = xx * x;
  const double h1 = 2 * xxx - 3 * xx + 1, h2 = -2 * xxx + 3 * xx, h3 = xxx - 2 * xx + x, h4 = xxx - xx;
  const double slope = (y2 - y1) * (1.0 - sharp);
  const double t = h1 * y1 + h2 * y2 + h3 * slope + h4 * slope;
  return std::clamp(t, std::min(y1, y2), std::max(y1, y2));
}

double lerpOf(double a, double b, double t) { return a + t * (b - a); }
Rgb lerpOf(const Rgb& a, const Rgb& b, double t) { return mix(ColorSpace::Rgb, a, b, t); }

// Values of a piecewise-linear node list just left and just right of x (they differ at a jump).
template <class Node, class Get>
auto leftLimit(const std::vector<Node>& n, double x, Get get) {
  if (x <= n.front().x) return get(n.front());
  const auto b = std::lower_bound(n.begin(), n.end(), x, [](const Node& q, double v) { return q.x < v; });
  if (b == n.end()) return get(n.back());
  if (b->x == x) return get(*b);  // the leftmost node at x (exactly, not a + 1 * (b - a))
  const Node& a = *(b - 1);
  const double t = (x - a.x) / (b->x - a.x);
  return lerpOf(get(a), get(*b), t);
}
template <class Node, class Get>
auto rightLimit(const std::vector<Node>& n, double x, Get get) {
  if (x >= n.back().x) return get(n.back());
  const auto b = std::upper_bound(n.begin(), n.end(), x, [](double v, const Node& q) { return v < q.x; });
  if (b == n.begin()) return get(n.front());
  const Node& a = *(b - 1);
  if (a.x == x) return get(a);  // the rightmost node at x
  const double t = (x - a.x) / (b->x - a.x);
  return lerpOf(get(a), get(*b), t);
}

std::vector<double> numbers(const Reader& r, const json& v, const std::string& ptr, std::size_t stride) {
  r.array(v, ptr);
  if (v.empty() || v.size() % stride != 0)
    r.fail(ptr, fmt::format("expected groups of {} numbers, got {} numbers", stride, v.size()));
  std::vector<double> out;
  for (std::size_t i = 0; i < v.size(); ++i) out.push_back(r.number(v[i], fmt::format("{}/{}", ptr, i)));
  for (std::size_t i = stride; i < out.size(); i += stride)
    if (out[i] < out[i - stride])
      r.fail(fmt::format("{}/{}", ptr, i), fmt::format("x values must not decrease ({} after {})", out[i], out[i - stride]));
  return out;
}

double unitValue(const Reader& r, double v, const std::string& ptr) {
  if (v < 0 || v > 1) r.fail(ptr, fmt::format("must lie in [0, 1], got {}", v));
  return v;
}

}  // namespace

bool looksLikeParaViewPreset(const json& j) { return j.is_array() || (j.is_object() && j.contains("RGBPoints")); }

TransferFunction1D importParaViewPreset(const json& j, const std::string& subject, const ParaViewImportOptions& options) {
  const Reader r(subject);
  // Find the preset and its JSON pointer.
  const json* preset = nullptr;
  std::string ptr;
  if (j.is_object()) {
    preset = &j;
  } else if (j.is_array()) {
    for (std::size_t i = 0; i < j.size() && !preset; ++i) {
      const json& p = j[i];
      if (!p.is_object() || !p.contains("RGBPoints")) continue;
      const std::string name = p.contains("Name") && p["Name"].is_string() ? p["Name"].get<std::string>() : "";
      if (options.name.empty() || name == options.name) preset = &p, ptr = fmt::format("/{}", i);
    }
    if (!preset)
      r.fail("", options.name.empty() ? std::string("no preset with \"RGBPoints\" in the list")
                                      : fmt::format("no preset named \"{}\" with \"RGBPoints\"", options.name));
  } else {
    r.fail("", "a ParaView preset must be a list of objects or an object with \"RGBPoints\"");
  }
  const json& p = *preset;
  TransferFunction1D tf;
  tf.name = p.contains("Name") ? r.string(p["Name"], ptr + "/Name") : std::string();

  ColorSpace cs = ColorSpace::Rgb;
  if (p.contains("ColorSpace")) {
    std::string s = r.string(p["ColorSpace"], ptr + "/ColorSpace");
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (s == "rgb") cs = ColorSpace::Rgb;
    else if (s == "step") cs = ColorSpace::Step;
    else if (s == "hsv") cs = ColorSpace::Hsv;
    else if (s == "lab" || s == "cielab" || s == "lab/ciede2000") cs = ColorSpace::Lab;
    else if (s == "diverging") cs = ColorSpace::Diverging;
    else r.fail(ptr + "/ColorSpace", fmt::format("unsupported colour space \"{}\" (RGB, Step, HSV, Lab, Diverging)", s));
  }

  const std::vector<double> rgb = numbers(r, r.at(p, ptr, "RGBPoints"), ptr + "/RGBPoints", 4);
  std::vector<ColorNode> colors;
  for (std::size_t i = 0; i < rgb.size(); i += 4) {
    const std::string q = fmt::format("{}/RGBPoints/{}", ptr, i);
    colors.push_back({rgb[i], {unitValue(r, rgb[i + 1], q), unitValue(r, rgb[i + 2], q), unitValue(r, rgb[i + 3], q)}});
  }
  std::vector<ScalarNode> opacity;
  if (p.contains("Points")) {
    const std::vector<double> pts = numbers(r, p["Points"], ptr + "/Points", 4);
    std::vector<ScalarNode> nodes;
    std::vector<double> mids, sharps;
    for (std::size_t i = 0; i < pts.size(); i += 4) {
      const std::string q = fmt::format("{}/Points/{}", ptr, i);
      nodes.push_back({pts[i], unitValue(r, pts[i + 1], q + " (opacity)")});
      const double mid = pts[i + 2], sharp = pts[i + 3];
      if (!(mid > 0 && mid < 1)) r.fail(q, fmt::format("midpoint must lie in (0, 1), got {}", mid));
      mids.push_back(mid);
      sharps.push_back(unitValue(r, sharp, q + " (sharpness)"));
    }
    for (std::size_t i = 0; i + 1 < nodes.size(); ++i) {
      opacity.push_back(nodes[i]);
      const bool linear = std::abs(mids[i] - 0.5) < 1e-9 && sharps[i] < 0.01;
      if (linear || nodes[i + 1].x == nodes[i].x) continue;
      for (int k = 1; k < kPieces; ++k) {
        const double t = static_cast<double>(k) / kPieces;
        opacity.push_back({nodes[i].x + t * (nodes[i + 1].x - nodes[i].x),
                           opacityCurve(nodes[i].y, nodes[i + 1].y, mids[i], sharps[i], t)});
      }
    }
    opacity.push_back(nodes.back());
  } else {
    opacity = {{colors.front().x, 0.0}, {colors.back().x, 1.0}};
  }

  // Colour segments as dense linear pieces where the preset's interpolation is not linear in RGB.
  std::vector<ColorNode> dense;
  for (std::size_t i = 0; i + 1 < colors.size(); ++i) {
    const ColorNode& a = colors[i];
    const ColorNode& b = colors[i + 1];
    dense.push_back(a);
    if (a.x == b.x) continue;
    if (cs == ColorSpace::Step) {
      dense.push_back({b.x, a.c});  // hold, then jump at b
    } else if (cs != ColorSpace::Rgb) {
      for (int k = 1; k < kPieces; ++k) {
        const double t = static_cast<double>(k) / kPieces;
        dense.push_back({a.x + t * (b.x - a.x), mix(cs, a.c, b.c, t)});
      }
    }
  }
  dense.push_back(colors.back());

  if (options.rescaleTo) {
    const double x0 = colors.front().x, x1 = colors.back().x;
    const ValueRange to = *options.rescaleTo;
    auto map = [&](double x) { return x1 > x0 ? to.min + (x - x0) / (x1 - x0) * to.width() : to.min; };
    for (ColorNode& n : dense) n.x = map(n.x);
    for (ScalarNode& n : opacity) n.x = map(n.x);
  }

  // Merge both functions onto the union of their x positions, keeping jumps as point pairs.
  std::vector<double> xs;
  for (const ColorNode& n : dense) xs.push_back(n.x);
  for (const ScalarNode& n : opacity) xs.push_back(n.x);
  std::sort(xs.begin(), xs.end());
  xs.erase(std::unique(xs.begin(), xs.end()), xs.end());
  auto getC = [](const ColorNode& n) { return n.c; };
  auto getO = [](const ScalarNode& n) { return n.y; };
  auto point = [](double x, const Rgb& c, double a) {
    auto f = [](double v) { return static_cast<float>(std::clamp(v, 0.0, 1.0)); };
    return TfPoint1D{x, {f(c.r), f(c.g), f(c.b), f(a)}};
  };
  for (double x : xs) {
    const Rgb cl = leftLimit(dense, x, getC), cr = rightLimit(dense, x, getC);
    const double ol = leftLimit(opacity, x, getO), orr = rightLimit(opacity, x, getO);
    tf.points.push_back(point(x, cl, ol));
    if (!(cl == cr) || ol != orr) tf.points.push_back(point(x, cr, orr));
  }
  validateTf1D(tf, subject);
  return tf;
}

ordered_json exportParaViewPreset(const TransferFunction1D& tf, const std::string& name) {
  ordered_json p;
  p["Name"] = !name.empty() ? name : (!tf.name.empty() ? tf.name : "lhvis");
  p["Creator"] = "lhvis";
  p["ColorSpace"] = "RGB";
  ordered_json rgb = ordered_json::array(), pts = ordered_json::array();
  for (const TfPoint1D& q : tf.points) {
    rgb.push_back(q.value);
    rgb.push_back(shortFloat(q.color.r));
    rgb.push_back(shortFloat(q.color.g));
    rgb.push_back(shortFloat(q.color.b));
    pts.push_back(q.value);
    pts.push_back(shortFloat(q.color.a));
    pts.push_back(0.5);
    pts.push_back(0.0);
  }
  p["RGBPoints"] = rgb;
  p["Points"] = pts;
  return ordered_json::array({p});
}

TransferFunction1D loadParaViewPreset(const std::filesystem::path& path, const ParaViewImportOptions& options) {
  const std::string subject = path.string();
  const json j = parseJsonText(readUserFile(path, "ParaView preset"), subject);
  return readingJson(subject, [&] { return importParaViewPreset(j, subject, options); });
}

void saveParaViewPreset(const std::filesystem::path& path, const TransferFunction1D& tf, const std::string& name) {
  writeFileAtomically(path, exportParaViewPreset(tf, name).dump(2) + "\n");
}

}  // namespace lhvis
