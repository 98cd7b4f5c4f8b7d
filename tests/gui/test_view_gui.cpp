// The viewer through its real window (needs an OpenGL context: run under Xvfb with Mesa's
// llvmpipe; CTest label "gl"). Each test plays a script with `lhvis view --script`, as a user's
// session would go, and checks the state files and the screenshots it wrote: the 3D view is not
// empty, a click shows the selected cluster's colour in the 3D view and in the slice overlay, and
// on the container phantom one click on the object (with the connected split) shows the object
// and hides its holder.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/phantom.hpp"
#include "io/png.hpp"
#include "io/writers.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

struct Played {
  test::RunResult run;
  fs::path dir;
};

// Plays a script in a 1280 x 800 window on an X server of Xvfb's (a fresh one per run).
Played play(const test::TempDir& tmp, const std::string& volume, const std::string& script) {
  // Files the script names with $D/ go into the test's folder.
  std::string text = script;
  for (std::size_t at; (at = text.find("$D/")) != std::string::npos;) text.replace(at, 3, tmp.path().string() + "/");
  const fs::path file = tmp / "script.txt";
  std::ofstream(file) << text;
  std::vector<std::string> args = {"-a", "-s", "-screen 0 1600x1200x24", "timeout", "300", LHVIS_EXE, "view"};
  if (!volume.empty()) args.push_back(volume);
  args.insert(args.end(), {"--script", file.string(), "--no-cache"});
  return {test::runUnderXvfb(args), tmp.path()};
}

nlohmann::json readJson(const fs::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

struct Hsv {
  double h, s, v;
};
Hsv hsv(double r, double g, double b) {
  const double mx = std::max({r, g, b}), mn = std::min({r, g, b}), d = mx - mn;
  double h = 0;
  if (d > 0) {
    if (mx == r) h = std::fmod((g - b) / d + 6, 6);
    else if (mx == g) h = (b - r) / d + 2;
    else h = (r - g) / d + 4;
  }
  return {h * 60, mx > 0 ? d / mx : 0, mx};
}

// The fraction of pixels with the hue of colour (within 12 degrees) and some saturation: shading
// and the grey the overlay is blended over change brightness and saturation, not the hue.
double fractionWithHue(const Image8& img, const std::vector<double>& colour, double minSaturation) {
  const Hsv want = hsv(colour[0], colour[1], colour[2]);
  int64_t hits = 0;
  const int64_t n = int64_t{img.width} * img.height;
  for (int64_t i = 0; i < n; ++i) {
    const uint8_t* p = img.pixels.data() + i * img.channels;
    const Hsv c = hsv(p[0] / 255.0, p[1] / 255.0, p[2] / 255.0);
    const double dh = std::abs(std::remainder(c.h - want.h, 360.0));
    if (c.s >= minSaturation && c.v > 0.08 && dh < 12) ++hits;
  }
  return double(hits) / double(n);
}

// The fraction of pixels that differ from the 3D view's background (about 18, 18, 20).
// The mean of R + G + B above the background's over a rectangle.
double brightness(const Image8& img, int x0, int y0, int x1, int y1) {
  double sum = 0;
  int64_t n = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x, ++n) {
      const uint8_t* p = img.at(x, y);
      sum += std::max(0, p[0] + p[1] + p[2] - 56);
    }
  return n ? sum / double(n) : 0;
}

double fractionLit(const Image8& img, int x0 = 0, int y0 = 0, int x1 = -1, int y1 = -1) {
  if (x1 < 0) x1 = img.width;
  if (y1 < 0) y1 = img.height;
  int64_t lit = 0, n = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const uint8_t* p = img.at(x, y);
      ++n;
      if (std::abs(p[0] - 18) + std::abs(p[1] - 18) + std::abs(p[2] - 20) > 24) ++lit;
    }
  return n ? double(lit) / double(n) : 0;
}

const nlohmann::json* cluster(const nlohmann::json& state, int id) {
  for (const auto& c : state["clusters"])
    if (c["id"].get<int>() == id) return &c;
  return nullptr;
}

TEST(ViewGui, OneClickOnTheNestedPhantomShowsTheClusterEverywhere) {
  test::TempDir tmp;
  const fs::path vol = tmp / "nested.nrrd";
  test::writePhantomFile(vol, PhantomKind::NestedSpheres, 80);
  // (13, 40, 40): on the air (20) | tissue (100) boundary of the 80^3 phantom (outer radius 28.8).
  const auto p = play(tmp, vol.string(),
                      "size 1280 800\nwait\nstate $D/s0.json\nscreenshot window $D/w0.png\nscreenshot 3d $D/a0.png\n"
                      "slice axial 40\nclick 12 40 40\nstate $D/s1.json\nscreenshot 3d $D/a1.png\nscreenshot axial $D/x1.png\n"
                      "screenshot lh $D/h1.png\nscreenshot window $D/w1.png\n"
                      "bandwidth 0.12\nstate $D/s2.json\norbit 60 30\nzoom 1.4\nscreenshot 3d $D/a2.png\nquit\n");
  ASSERT_EQ(p.run.exitCode, 0) << p.run.err;
  const auto s0 = readJson(p.dir / "s0.json"), s1 = readJson(p.dir / "s1.json"), s2 = readJson(p.dir / "s2.json");
  EXPECT_EQ(s0["analysis"]["state"], "done");
  EXPECT_GE(s0["clusters"].size(), 4u);
  const Image8 a0 = readPng(p.dir / "a0.png");
  EXPECT_GT(a0.width, 300);
  EXPECT_GT(fractionLit(a0), 0.05) << "the 3D view is empty";
  ASSERT_EQ(s1["selected"].size(), 1u) << s1.dump(2);
  const int id = s1["selected"][0].get<int>();
  const nlohmann::json* c = cluster(s1, id);
  ASSERT_NE(c, nullptr);
  EXPECT_TRUE((*c)["visible"].get<bool>());
  EXPECT_EQ((*c)["kind"], "boundary");
  const std::vector<double> colour = (*c)["color"].get<std::vector<double>>();
  // The selected cluster's colour in the 3D view and in the axial overlay.
  EXPECT_GT(fractionWithHue(readPng(p.dir / "a1.png"), colour, 0.25), 0.02) << "3D view";
  EXPECT_GT(fractionWithHue(readPng(p.dir / "x1.png"), colour, 0.12), 0.01) << "axial overlay";
  EXPECT_GT(fractionWithHue(readPng(p.dir / "h1.png"), colour, 0.25), 0.001) << "LH histogram";
  EXPECT_GE(s1["frame_times_ms"]["click_to_frame"].get<double>(), 0);
  // A new bandwidth re-clusters; the selection follows the clicked voxel.
  EXPECT_DOUBLE_EQ(s2["bandwidth"].get<double>(), 0.12);
  EXPECT_EQ(s2["selected"].size(), 1u);
  EXPECT_DOUBLE_EQ(s2["camera"]["zoom"].get<double>(), 1.0);  // recorded before the zoom
  EXPECT_GT(fractionLit(readPng(p.dir / "a2.png")), 0.05);
}

// The container: an object inside a holder whose boundary with air falls into the object's
// cluster. With the holders apart (the default) the holder is faint and the object shows; with
// them off ("holders off") the automatic function shows the holder, which hides the object; one
// click on the object's outer boundary with the connected split shows the object and hides the
// holder.
TEST(ViewGui, OneClickOnTheContainersObjectHidesItsHolder) {
  test::TempDir tmp;
  const fs::path vol = tmp / "container.nrrd";
  const PhantomOptions po = test::writePhantomFile(vol, PhantomKind::Container, 80);
  // The object's outer boundary along +x at its core's height: the first air voxel from the core.
  const double cx = 39.5;
  int64_t z = 0;
  for (int64_t k = 0; k < 80; ++k)
    if (phantomMaterialAt(po, {cx, cx, double(k)}) == 1) z = k;
  z -= 3;
  int64_t x = 40;
  while (x < 79 && phantomMaterialAt(po, {double(x), cx, double(z)}) != 0) ++x;
  const std::string click = fmt::format("click {} 40 {}\n", x, z);
  const auto p = play(tmp, vol.string(),
                      "size 1280 800\nwait\norbit 0 10\nscreenshot 3d $D/apart.png\nholders off\nwait\nscreenshot 3d "
                      "$D/before.png\nstate $D/s0.json\nsplit on\nwait\n" +
                          click + "state $D/s1.json\nscreenshot 3d $D/after.png\nscreenshot axial $D/axial.png\nquit\n");
  ASSERT_EQ(p.run.exitCode, 0) << p.run.err;
  const auto s1 = readJson(p.dir / "s1.json");
  ASSERT_EQ(s1["selected"].size(), 1u) << s1.dump(2);
  const int id = s1["selected"][0].get<int>();
  int visible = 0, hidden = 0;
  for (const auto& l : s1["labels"]) {
    if (l["cluster"].get<int>() != id || l["voxels"].get<int64_t>() < 500) continue;
    (l["visible"].get<bool>() ? visible : hidden) += 1;
  }
  EXPECT_EQ(visible, 1) << "the object";
  EXPECT_GE(hidden, 1) << "the holder";
  // In the picture: the holder's walls fill the view's left and right edges before the click and
  // are gone after it; the object in the middle shows.
  const Image8 before = readPng(p.dir / "before.png"), after = readPng(p.dir / "after.png");
  // The volume's bounding sphere fills the square of the view's shorter side, centred; the tube's
  // walls seen from the front are the bands at about 0.2 and 0.8 of that square's width (its
  // outer half-width is 0.46 of the side, the sphere's radius 0.87).
  const int w = after.width, h = after.height, side = std::min(w, h), x0 = (w - side) / 2, y0 = (h - side) / 2;
  auto walls = [&](const Image8& img) {
    return 0.5 * (fractionLit(img, x0 + side * 22 / 100, y0 + side * 45 / 100, x0 + side * 26 / 100, y0 + side * 55 / 100) +
                  fractionLit(img, x0 + side * 74 / 100, y0 + side * 45 / 100, x0 + side * 78 / 100, y0 + side * 55 / 100));
  };
  const Image8 apart = readPng(p.dir / "apart.png");
  auto wallLight = [&](const Image8& img) {
    return brightness(img, x0 + side * 22 / 100, y0 + side * 45 / 100, x0 + side * 26 / 100, y0 + side * 55 / 100) +
           brightness(img, x0 + side * 74 / 100, y0 + side * 45 / 100, x0 + side * 78 / 100, y0 + side * 55 / 100);
  };
  std::printf("  the walls' light: %.1f with the holders apart, %.1f without\n", wallLight(apart), wallLight(before));
  EXPECT_LT(wallLight(apart), 0.6 * wallLight(before)) << "the holder apart is faint";  // 0.49
  EXPECT_GT(fractionLit(apart, w / 2 - side / 12, h / 2 - side / 12, w / 2 + side / 12, h / 2 + side / 12), 0.5)
      << "the object shows through it";
  EXPECT_FALSE(readJson(p.dir / "s0.json").value("holders_apart", true));
  EXPECT_GT(walls(before), 0.9) << "the holder shows before the click";
  EXPECT_LT(walls(after), 0.05) << "the holder is hidden after it";
  EXPECT_GT(fractionLit(after, w / 2 - side / 12, h / 2 - side / 12, w / 2 + side / 12, h / 2 + side / 12), 0.5) << "the object shows";
}

// The thin layer phantom's skin (1.5 voxels) and bone share one boundary cluster, air|bone. A click
// on the skin and "thin-layer 100 X Y Z" at that voxel (the Classify tab's button) analyse again:
// air|skin and skin|bone. The same click then selects the bone's boundary, whose colour fills the
// 3D view inside the skin's outline.
TEST(ViewGui, AThinLayerAtTheClickedSkinShowsTheBoneBeneathIt) {
  test::TempDir tmp;
  const fs::path vol = tmp / "thin.nrrd";
  const PhantomOptions po = test::writePhantomFile(vol, PhantomKind::ThinLayer, 64);
  int64_t x = 32;
  while (x < 63 && phantomMaterialAt(po, {double(x), 31.5, 31.5}) != 1) ++x;
  const std::string at = fmt::format("{} 32 32", x);
  const auto p = play(tmp, vol.string(),
                      "size 1280 800\nwait\nclick " + at + "\nstate $D/s0.json\nscreenshot 3d $D/a0.png\nthin-layer 100 " + at +
                          "\nwait\nclick " + at + "\nstate $D/s1.json\nscreenshot 3d $D/a1.png\nscreenshot window $D/w1.png\nquit\n");
  ASSERT_EQ(p.run.exitCode, 0) << p.run.err;
  const auto s0 = readJson(p.dir / "s0.json"), s1 = readJson(p.dir / "s1.json");
  auto boundaries = [](const nlohmann::json& s) {
    int n = 0;
    for (const auto& c : s["clusters"]) n += c["kind"] == "boundary";
    return n;
  };
  EXPECT_EQ(boundaries(s0), 1);
  EXPECT_EQ(boundaries(s1), 2) << s1.dump(2);
  ASSERT_EQ(s1["thin_layers"].size(), 1u);
  ASSERT_EQ(s1["selected"].size(), 1u);
  const nlohmann::json* c = cluster(s1, s1["selected"][0].get<int>());
  ASSERT_NE(c, nullptr);
  EXPECT_EQ((*c)["name"].get<std::string>().rfind("boundary 100|", 0), 0u) << (*c)["name"];
  const double bone = fractionWithHue(readPng(p.dir / "a1.png"), (*c)["color"].get<std::vector<double>>(), 0.12);
  std::printf("  the bone's colour: %.3f of the 3D view\n", bone);
  EXPECT_GT(bone, 0.05);
}

TEST(ViewGui, ABadScriptLineIsAnErrorNamingTheLine) {
  test::TempDir tmp;
  const auto p = play(tmp, "", "size 1280 800\nbandwidht 0.1\n");
  EXPECT_EQ(p.run.exitCode, 2);
  EXPECT_NE(p.run.err.find("script.txt:2: unknown command 'bandwidht'"), std::string::npos) << p.run.err;
  const auto q = play(tmp, "", "slice axial 3\n");
  EXPECT_EQ(q.run.exitCode, 2);
  EXPECT_NE(q.run.err.find("script.txt:1: slice: no volume is open"), std::string::npos) << q.run.err;
}

TEST(ViewGui, ABadFileShowsItsErrorAndTheViewerKeepsRunning) {
  test::TempDir tmp;
  const fs::path vol = tmp / "p.nrrd", bad = tmp / "bad.nrrd";
  test::writePhantomFile(vol, PhantomKind::NestedSpheres, 32);
  std::ofstream(bad) << "NRRD0004\ntype: short\ndimension: 3\nsizes: 4000 4000 4000\nencoding: raw\n\n";
  const auto p = play(tmp, vol.string(), "wait\nopen " + bad.string() + "\nwait\nstate $D/s.json\nscreenshot window $D/w.png\nquit\n");
  ASSERT_EQ(p.run.exitCode, 0) << p.run.err;
  const auto s = readJson(p.dir / "s.json");
  EXPECT_NE(s["error"].get<std::string>().find("bad.nrrd"), std::string::npos) << s.dump(2);
  EXPECT_EQ(s["volume"], vol.string());
  EXPECT_EQ(s["analysis"]["state"], "done");
}

}  // namespace
}  // namespace lhvis
