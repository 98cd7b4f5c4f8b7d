// The lhvis-tf JSON format and ParaView presets: round trips, compact LH maps, and the messages
// for bad files.
//
// Round trips through lhvis-tf are exact (==): values are written as doubles and colours with the
// shortest decimal that reads back as the same float. ParaView imports are compared at 1e-6 (a
// float read back from a double), except Moreland's diverging map, compared at 0.005 (the
// documented midpoint of "Cool to Warm" is given to 3 decimals).
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "support.hpp"
#include "tf/paraview_preset.hpp"
#include "tf/tf_json.hpp"

namespace lhvis {
namespace {

using nlohmann::json;

void writeText(const std::filesystem::path& p, const std::string& s) {
  std::ofstream out(p, std::ios::binary);
  out << s;
}

// The message InputError gives for parsing text (empty if it parses).
std::string errorOf(const std::string& text) {
  try {
    transferFunctionFromString(text, "tf.json");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TransferFunction1D sample1D() {
  TransferFunction1D tf;
  tf.name = "bone";
  tf.points = {{-1000, {0, 0, 0, 0}}, {200, {0.9f, 0.4f, 0.3f, 0.05f}}, {200, {1, 0.8f, 0.7f, 0.6f}}, {3071, {1, 1, 1, 0.9f}}};
  return tf;
}

LhTransferFunction sampleLh() {
  LhTransferFunction tf;
  tf.name = "automatic";
  tf.grid = {64, 32, {-10.5, 250}, {0, 255}};
  tf.histogram = LhHistogramKind::Mirrored;
  tf.binCluster.assign(64 * 32, -1);
  for (int j = 4; j < 20; ++j)
    for (int i = 2; i < 30; ++i) tf.binCluster[static_cast<std::size_t>(i + 64 * j)] = i < 15 ? 3 : 7;
  tf.clusters = {{3, "boundary 20-200", {0.95f, 0.5f, 0.2f, 0.5f}, true, Point2{20, 200}, 12345.0},
                 {7, "material 100", {0.75f, 0.75f, 0.75f, 0.5f}, false, std::nullopt, std::nullopt}};
  tf.dilation = 5;
  tf.edits = {{LhEditShape::Rectangle, {{10, 20}, {30, 40}}, {0, 1, 0, 0.25f}},
              {LhEditShape::Polygon, {{0, 0}, {50, 0}, {0, 50}}, {0, 0, 0, 0}}};
  tf.gradientWeighting = {true, 98.5, 0};
  return tf;
}

TEST(TfJson, OneDimensionalRoundTripIsExact) {
  const TransferFunction tf = sample1D();
  const std::string text = transferFunctionToString(tf);
  EXPECT_NE(text.find("\"format\": \"lhvis-tf\""), std::string::npos);
  EXPECT_NE(text.find("\"kind\": \"1d\""), std::string::npos);
  EXPECT_NE(text.find("\"opacity\": 0.05\n"), std::string::npos) << "floats should be written in their shortest form";
  EXPECT_EQ(transferFunctionFromString(text, "tf"), tf);
}

TEST(TfJson, TwoDimensionalRoundTripIsExact) {
  TransferFunction2D tf;
  tf.widgets.push_back({"arch", {{100, 0}, {180, 0}, {140, 55.5}}, {1, 1, 1, 0.3f}});
  tf.widgets.push_back({"", {{0, 0}, {10, 0}, {10, 10}, {0, 10}}, {0.1f, 0.2f, 0.3f, 1}});
  const TransferFunction any = tf;
  EXPECT_EQ(transferFunctionFromString(transferFunctionToString(any), "tf"), any);
}

TEST(TfJson, LhRoundTripIsExactAndTheMapIsRunLengthCoded) {
  const TransferFunction tf = sampleLh();
  const std::string text = transferFunctionToString(tf);
  EXPECT_EQ(transferFunctionFromString(text, "tf"), tf);
  // 2048 bins in 16 rows of two runs plus the gaps: about 50 runs, not 2048 numbers.
  const json j = json::parse(text);
  EXPECT_EQ(j["bins"]["encoding"], "rle");
  EXPECT_LT(j["bins"]["runs"].size(), 120u);
  EXPECT_EQ(j["histogram"], "mirrored");
}

TEST(TfJson, SaveAndLoadThroughAFile) {
  test::TempDir dir;
  const TransferFunction tf = sampleLh();
  saveTransferFunction(dir / "tf.json", tf);
  EXPECT_EQ(loadTransferFunction(dir / "tf.json"), tf);
  // A folder that does not exist: the writer says so.
  EXPECT_THROW(saveTransferFunction(dir / "missing" / "tf.json", tf), InputError);
}

TEST(TfJson, BadFilesGiveOneMessageNamingTheFileAndTheField) {
  test::TempDir dir;
  try {
    loadTransferFunction(dir / "nope.json");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), (dir / "nope.json").string() + ": no such file");
  }
  writeText(dir / "broken.json", "{\"format\": \"lhvis-tf\",\n \"version\": 1,,}");
  try {
    loadTransferFunction(dir / "broken.json");
    FAIL();
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind((dir / "broken.json").string() + ": not valid JSON: parse error at line 2", 0), 0u) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos);
  }
  const std::string head = R"({"format": "lhvis-tf", "version": 1, "kind": "1d", )";
  EXPECT_EQ(errorOf(R"({"version": 1})"), "tf.json: /format: must be \"lhvis-tf\" (is this a transfer function file?)");
  EXPECT_EQ(errorOf(R"({"format": "lhvis-tf", "version": 2, "kind": "1d"})"),
            "tf.json: /version: version 2 is not supported (this lhvis reads version 1)");
  EXPECT_EQ(errorOf(R"({"format": "lhvis-tf", "version": 1, "kind": "3d"})"),
            "tf.json: /kind: unknown kind \"3d\" (expected \"1d\", \"2d\" or \"lh\")");
  EXPECT_EQ(errorOf(head + R"("pints": []})"),
            "tf.json: /: unknown field \"pints\" (known: format, version, kind, name, metadata, points)");
  EXPECT_EQ(errorOf(head + R"("points": [{"value": 0, "color": [0, 0, 0], "opacity": 1.5}]})"),
            "tf.json: /points/0/opacity: must lie in [0, 1], got 1.5");
  EXPECT_EQ(errorOf(head + R"("points": [{"value": 0, "color": [0, 0], "opacity": 1}]})"),
            "tf.json: /points/0/color: expected [r, g, b], got 2 numbers");
  EXPECT_EQ(errorOf(head + R"("points": [{"value": "x", "color": [0, 0, 0], "opacity": 1}]})"),
            "tf.json: /points/0/value: expected a number, got string");
  EXPECT_EQ(errorOf(head + R"("points": [{"value": 5, "color": [0, 0, 0], "opacity": 1},
                                         {"value": 4, "color": [0, 0, 0], "opacity": 1}]})"),
            "tf.json: point 1: values must not decrease (4 after 5)");
  // The LH map must cover the grid exactly.
  json lh = toJson(sampleLh());
  lh["bins"]["runs"] = json::array({-1, 100});
  EXPECT_EQ(errorOf(lh.dump()), "tf.json: /bins/runs: the runs cover 100 bins, but the 64 x 32 grid has 2048");
  lh = toJson(sampleLh());
  lh["clusters"] = json::array();
  EXPECT_EQ(errorOf(lh.dump()), "tf.json: bins: cluster 3 has no style in \"clusters\"");
  lh = toJson(sampleLh());
  lh["dilation"] = 4;
  EXPECT_EQ(errorOf(lh.dump()), "tf.json: dilation: the structuring element must be odd and in [1, 63], got 4");
}

TEST(TfParaView, ImportMergesColourAndOpacityPoints) {
  // Colour at 0, 100; opacity at 0, 50, 100: the union 0, 50, 100 with both functions evaluated.
  const json preset = json::parse(R"([{"Name": "test", "ColorSpace": "RGB",
      "RGBPoints": [0, 0, 0, 1,  100, 1, 0, 0],
      "Points": [0, 0, 0.5, 0,  50, 0.8, 0.5, 0,  100, 0.2, 0.5, 0]}])");
  const TransferFunction1D tf = importParaViewPreset(preset, "p.json");
  EXPECT_EQ(tf.name, "test");
  ASSERT_EQ(tf.points.size(), 3u);
  EXPECT_EQ(tf.points[1].value, 50);
  EXPECT_NEAR(tf.points[1].color.r, 0.5f, 1e-6);
  EXPECT_NEAR(tf.points[1].color.b, 0.5f, 1e-6);
  EXPECT_NEAR(tf.points[1].color.a, 0.8f, 1e-6);
  EXPECT_NEAR(tf.points[2].color.a, 0.2f, 1e-6);
}

TEST(TfParaView, ExportThenImportGivesTheSameFunction) {
  const TransferFunction1D tf = sample1D();
  const json exported = exportParaViewPreset(tf);
  ASSERT_TRUE(exported.is_array());
  EXPECT_EQ(exported[0]["Name"], "bone");
  EXPECT_EQ(exported[0]["RGBPoints"].size(), 16u);
  EXPECT_EQ(exported[0]["Points"].size(), 16u);
  const TransferFunction1D back = importParaViewPreset(exported, "p");
  EXPECT_EQ(back, tf);
  // And through a file, as a user would.
  test::TempDir dir;
  saveParaViewPreset(dir / "preset.json", tf);
  EXPECT_EQ(loadParaViewPreset(dir / "preset.json"), tf);
  EXPECT_EQ(std::get<TransferFunction1D>(loadTransferFunction(dir / "preset.json")), tf);  // detected as ParaView
}

TEST(TfParaView, ImportThenExportKeepsTheFunction) {
  const json preset = json::parse(R"([{"Name": "p", "ColorSpace": "RGB",
      "RGBPoints": [-1, 0, 0, 0,  0.25, 0.2, 0.8, 0.1,  1, 1, 1, 1],
      "Points": [-1, 0, 0.5, 0,  0.5, 0.7, 0.5, 0,  1, 1, 0.5, 0]}])");
  const TransferFunction1D once = importParaViewPreset(preset, "p");
  const TransferFunction1D twice = importParaViewPreset(exportParaViewPreset(once), "p");
  for (double x = -1.2; x <= 1.2; x += 0.01) {
    const Color4 a = evaluate(once, x), b = evaluate(twice, x);
    EXPECT_NEAR(a.r, b.r, 1e-6);
    EXPECT_NEAR(a.a, b.a, 1e-6);
  }
  // The original curves at a point between their nodes: colour at 0.625 (RGB, linear), opacity at 0.75.
  const Color4 c = evaluate(once, 0.625);
  EXPECT_NEAR(c.g, 0.8f + 0.5f * (1 - 0.8f), 1e-6);
  EXPECT_NEAR(evaluate(once, 0.75).a, 0.85f, 1e-6);
}

TEST(TfParaView, DivergingCoolToWarmHasItsGreyMidpoint) {
  // ParaView's default map; Moreland's paper gives the midpoint as (221, 221, 221) / 255 = 0.867.
  const json preset = json::parse(R"({"Name": "Cool to Warm", "ColorSpace": "Diverging",
      "RGBPoints": [0, 0.231373, 0.298039, 0.752941, 1, 0.705882, 0.0156863, 0.14902]})");
  const TransferFunction1D tf = importParaViewPreset(preset, "p");
  const Color4 mid = evaluate(tf, 0.5);
  EXPECT_NEAR(mid.r, 0.865f, 0.005f);
  EXPECT_NEAR(mid.g, 0.865f, 0.005f);
  EXPECT_NEAR(mid.b, 0.865f, 0.005f);
  EXPECT_NEAR(evaluate(tf, 0).b, 0.752941f, 1e-5);
  // No "Points": the opacity ramps from 0 to 1 over the colour range.
  EXPECT_NEAR(evaluate(tf, 0.25).a, 0.25f, 1e-6);
}

TEST(TfParaView, StepMidpointAndRescale) {
  const json step = json::parse(R"({"ColorSpace": "Step", "RGBPoints": [0, 1, 0, 0,  10, 0, 0, 1]})");
  const TransferFunction1D s = importParaViewPreset(step, "p");
  EXPECT_NEAR(evaluate(s, 9.9).r, 1.0f, 1e-6);  // held until the next node
  EXPECT_NEAR(evaluate(s, 10).b, 1.0f, 1e-6);
  // Midpoint 0.25: the curve reaches half way a quarter of the way along (VTK's piecewise function).
  const json mid = json::parse(R"({"RGBPoints": [0, 1, 1, 1,  100, 1, 1, 1], "Points": [0, 0, 0.25, 0,  100, 1, 0.5, 0]})");
  const TransferFunction1D m = importParaViewPreset(mid, "p");
  EXPECT_NEAR(evaluate(m, 25).a, 0.5f, 1e-6);
  EXPECT_NEAR(evaluate(m, 62.5).a, 0.75f, 1e-6);
  // Rescaled onto the data range [1000, 3000].
  ParaViewImportOptions o;
  o.rescaleTo = ValueRange{1000, 3000};
  const TransferFunction1D r = importParaViewPreset(mid, "p", o);
  EXPECT_EQ(r.points.front().value, 1000);
  EXPECT_EQ(r.points.back().value, 3000);
  EXPECT_NEAR(evaluate(r, 1500).a, 0.5f, 1e-6);
}

TEST(TfParaView, BadPresetsAreNamed) {
  auto err = [](const std::string& text, const std::string& name = "") {
    try {
      ParaViewImportOptions o;
      o.name = name;
      importParaViewPreset(json::parse(text), "p.json", o);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_EQ(err(R"([{"Name": "a"}])"), "p.json: /: no preset with \"RGBPoints\" in the list");
  EXPECT_EQ(err(R"([{"Name": "a", "RGBPoints": [0, 0, 0, 0]}])", "b"), "p.json: /: no preset named \"b\" with \"RGBPoints\"");
  EXPECT_EQ(err(R"({"RGBPoints": [0, 0, 0]})"), "p.json: /RGBPoints: expected groups of 4 numbers, got 3 numbers");
  EXPECT_EQ(err(R"({"RGBPoints": [0, 0, 0, 2]})"), "p.json: /RGBPoints/0: must lie in [0, 1], got 2");
  EXPECT_EQ(err(R"({"RGBPoints": [1, 0, 0, 0,  0, 0, 0, 0]})"),
            "p.json: /RGBPoints/4: x values must not decrease (0 after 1)");
  EXPECT_EQ(err(R"({"RGBPoints": [0, 0, 0, 0], "ColorSpace": "Lch"})"),
            "p.json: /ColorSpace: unsupported colour space \"lch\" (RGB, Step, HSV, Lab, Diverging)");
}

}  // namespace
}  // namespace lhvis
