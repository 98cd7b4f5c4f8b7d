// `lhvis render` as a user runs it: a picture from a TF file, turntables, ParaView presets, and
// every bad-input case ending with exit status 2 and one line that names the culprit.
#include <fstream>

#include <gtest/gtest.h>

#include "core/phantom.hpp"
#include "io/png.hpp"
#include "io/writers.hpp"
#include "support.hpp"
#include "tf/paraview_preset.hpp"
#include "tf/tf_json.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

struct CliFixture {
  test::TempDir dir;
  fs::path volume = dir / "phantom.nrrd";
  fs::path tf = dir / "tf.json";
  CliFixture() {
    PhantomOptions p;
    p.dims = {32, 32, 32};
    writeVolume(volume, makePhantom(p));
    TransferFunction1D t;  // uint8 phantom: air 20, tissue 100, bone 200
    t.points = {{0, {0, 0, 0, 0}}, {60, {0, 0, 0, 0}}, {100, {1, 0.6f, 0.3f, 0.1f}}, {200, {1, 1, 1, 0.9f}}};
    saveTransferFunction(tf, t);
  }
};

void writeText(const fs::path& p, const std::string& s) {
  std::ofstream out(p, std::ios::binary);
  out << s;
}

bool oneLine(const std::string& s) { return !s.empty() && s.find('\n') == s.size() - 1; }

// Pixels that differ from the (black, opaque) background.
int coloured(const Image8& im) {
  int n = 0;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) n += im.at(x, y)[0] + im.at(x, y)[1] + im.at(x, y)[2] > 0;
  return n;
}

TEST(RenderCli, WritesThePictureOfTheRequestedSize) {
  CliFixture f;
  const auto out = f.dir / "out.png";
  const auto r = test::runLhvis({"render", f.volume.string(), "--tf", f.tf.string(), "-o", out.string(), "--size", "48x40",
                                 "--azimuth", "30", "--elevation", "10", "--quiet"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;  // --quiet
  const Image8 im = readPng(out);
  EXPECT_EQ(im.width, 48);
  EXPECT_EQ(im.height, 40);
  EXPECT_EQ(im.channels, 4);
  // The outer sphere (radius 0.36 * 32 mm) is 0.43 of the bounding sphere that fills the 40 rows:
  // a disc of about pi (0.43 * 20)^2 = 230 pixels; fewer than 150 means it is missing or cut.
  EXPECT_GT(coloured(im), 150);
  // Every mode and the shading switch run; a white background shows through the empty corners.
  for (const char* mode : {"btf", "mip"}) {
    const auto rm = test::runLhvis({"render", f.volume.string(), "--tf", f.tf.string(), "-o", out.string(), "--size", "24x24",
                                    "--mode", mode, "--no-shading", "--background", "white", "--threads", "1"});
    ASSERT_EQ(rm.exitCode, 0) << mode << ": " << rm.err;
    EXPECT_TRUE(oneLine(rm.err)) << rm.err;  // the summary
    EXPECT_EQ(readPng(out).at(0, 0)[0], 255);
  }
}

TEST(RenderCli, TurntableWritesNumberedFrames) {
  CliFixture f;
  const auto r = test::runLhvis({"render", f.volume.string(), "--tf", f.tf.string(), "-o", (f.dir / "spin.png").string(),
                                 "--size", "16x16", "--turntable", "3", "--quiet"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  for (const char* name : {"spin_000.png", "spin_001.png", "spin_002.png"}) EXPECT_TRUE(fs::exists(f.dir / name)) << name;
  EXPECT_FALSE(fs::exists(f.dir / "spin.png"));
  EXPECT_FALSE(fs::exists(f.dir / "spin_003.png"));
}

TEST(RenderCli, AcceptsParaViewPresets) {
  CliFixture f;
  TransferFunction1D t = std::get<TransferFunction1D>(loadTransferFunction(f.tf));
  t.name = "mine";
  saveParaViewPreset(f.dir / "preset.json", t);
  const auto r = test::runLhvis({"render", f.volume.string(), "--tf", (f.dir / "preset.json").string(), "--preset", "mine", "-o",
                                 (f.dir / "p.png").string(), "--size", "16x16", "-q"});
  EXPECT_EQ(r.exitCode, 0) << r.err;
  const auto missing = test::runLhvis({"render", f.volume.string(), "--tf", (f.dir / "preset.json").string(), "--preset",
                                       "other", "-o", (f.dir / "p.png").string(), "-q"});
  EXPECT_EQ(missing.exitCode, 2);
  EXPECT_NE(missing.err.find("no preset named \"other\""), std::string::npos) << missing.err;
}

// One command from a scan to a classified picture: the analysis, the clustering and the automatic LH
// transfer function (thesis 4.4.5). Saved and read back, that function gives the same picture.
TEST(RenderCli, AutomaticTransferFunctionShowsTheBoundariesAndRoundTrips) {
  CliFixture f;
  const auto a = f.dir / "auto.png", b = f.dir / "again.png", saved = f.dir / "auto_tf.json";
  const auto r = test::runLhvis({"render", f.volume.string(), "--tf", "auto", "--save-tf", saved.string(), "-o", a.string(),
                                 "--size", "48x48", "--quiet"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  const TransferFunction tf = loadTransferFunction(saved);
  ASSERT_EQ(kindOf(tf), TfKind::Lh);
  // The nested-spheres phantom has two boundaries (air|tissue, tissue|bone): both visible.
  const auto& lh = std::get<LhTransferFunction>(tf);
  int visible = 0;
  for (const ClusterStyle& s : lh.clusters) visible += s.visible;
  EXPECT_GE(visible, 2);
  const Image8 im = readPng(a);
  EXPECT_GT(coloured(im), 150);  // the outer sphere's disc, as in the 1D test above
  const auto again = test::runLhvis({"render", f.volume.string(), "--tf", saved.string(), "-o", b.string(), "--size", "48x48", "--quiet"});
  ASSERT_EQ(again.exitCode, 0) << again.err;
  const Image8 im2 = readPng(b);
  EXPECT_EQ(im.pixels, im2.pixels);
  // It is the function `lhvis analyze` writes as tf.json (render clusters without labelling voxels).
  const auto dir = f.dir / "analysis";
  const auto an = test::runLhvis({"analyze", f.volume.string(), "-o", dir.string(), "--quiet"});
  ASSERT_EQ(an.exitCode, 0) << an.err;
  auto slurp = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
  };
  EXPECT_EQ(slurp(dir / "tf.json"), slurp(saved));
}

TEST(RenderCli, BadInputEndsWithStatusTwoAndOneLine) {
  CliFixture f;
  const std::string out = (f.dir / "out.png").string();
  writeText(f.dir / "broken.json", "{\"format\": \"lhvis-tf\", \"version\": 1, \"kind\": \"1d\", \"points\": [");
  writeText(f.dir / "badvalue.json",
            R"({"format": "lhvis-tf", "version": 1, "kind": "1d", "points": [{"value": 0, "color": [0, 0, 0], "opacity": 2}]})");
  struct Case {
    std::vector<std::string> args;
    std::string mention;  // what the one line must name
  };
  const std::string vol = f.volume.string(), tf = f.tf.string();
  const std::vector<Case> cases = {
      {{"render", vol, "--tf", (f.dir / "none.json").string(), "-o", out}, (f.dir / "none.json").string() + ": no such file"},
      {{"render", vol, "--tf", (f.dir / "broken.json").string(), "-o", out}, (f.dir / "broken.json").string() + ": not valid JSON"},
      {{"render", vol, "--tf", (f.dir / "badvalue.json").string(), "-o", out}, "/points/0/opacity: must lie in [0, 1]"},
      {{"render", vol, "--tf", "auto", "-o", out, "--lh-step", "0"}, "--lh-step: 0 is outside [0.001, 64] voxels"},
      {{"render", vol, "--tf", "auto", "-o", out, "--bandwidth", "2"}, "--bandwidth"},
      {{"render", vol, "--tf", "auto", "-o", out, "--derivative", "laplace"}, "--derivative laplace"},
      {{"render", (f.dir / "none.nrrd").string(), "--tf", tf, "-o", out}, "none.nrrd"},
      {{"render", vol, "--tf", tf, "-o", out, "--size", "12"}, "--size 12: expected WIDTHxHEIGHT"},
      {{"render", vol, "--tf", tf, "-o", out, "--size", "0x5"}, "--size: image size 0x5 must lie in [1, 16384] pixels per side"},
      {{"render", vol, "--tf", tf, "-o", out, "--mode", "xray"}, "--mode xray: unknown mode"},
      {{"render", vol, "--tf", tf, "-o", out, "--background", "pink"}, "--background pink"},
      {{"render", vol, "--tf", tf, "-o", out, "--step", "0"}, "--step: 0 is outside [0.001, 1000] voxels"},
      {{"render", vol, "--tf", tf, "-o", out, "--zoom", "-1"}, "--zoom: -1 is outside [0.001, 1000]"},
      {{"render", vol, "--tf", tf, "-o", out, "--gradient", "sobel"}, "--gradient sobel"},
      {{"render", vol, "--tf", tf, "-o", out, "--up", "0,0,1", "--front", "0,0,2"}, "--front/--up: front and up directions must be non-zero"},
      {{"render", vol, "--tf", tf, "-o", out, "--turntable", "-2"}, "--turntable"},
      {{"render", vol, "--tf", tf, "-o", out, "--azimuth", "nan"}, "--azimuth: nan is not a number; expected [-1000000, 1000000] degrees"},
      {{"render", vol, "--tf", tf, "-o", out, "--fov", "180"}, "--fov: 180 is outside [0.1, 179] degrees"},
      {{"render", vol, "--tf", tf, "-o", out, "--background", "1,2,0"}, "--background: background colour and opacity must lie in [0, 1]"},
      {{"render", vol, "--tf", tf, "-o", out, "--light", "0,0,0"}, "--light: the light direction (0, 0, 0) must be finite and not zero"},
      {{"render", vol, "--tf", tf, "-o", (f.dir / "out.jpg").string()}, "the output must be a .png file"},
      {{"render", vol, "--tf", tf, "-o", (f.dir / "no" / "out.png").string()}, "out.png"},
      {{"render", vol, "-o", out}, "--tf"},
  };
  for (const Case& c : cases) {
    const auto r = test::runLhvis(c.args);
    EXPECT_EQ(r.exitCode, 2) << c.mention << ": " << r.err;
    EXPECT_TRUE(oneLine(r.err)) << r.err;
    EXPECT_NE(r.err.find(c.mention), std::string::npos) << "expected \"" << c.mention << "\" in: " << r.err;
  }
  EXPECT_FALSE(fs::exists(out));  // nothing half-written
}

}  // namespace
}  // namespace lhvis
