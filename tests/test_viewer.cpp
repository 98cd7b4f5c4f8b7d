// The viewer's logic without a window: the script language, and the one click on the container
// phantom driven through the same commands a user or a script issues (the GUI tests under Xvfb,
// tests/test_view_gui.cpp, play whole scripts through the real window).
#include <chrono>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "app/commands.hpp"
#include "app/slice_geometry.hpp"
#include "app/viewer.hpp"
#include "core/error.hpp"
#include "core/phantom.hpp"
#include "io/writers.hpp"
#include "support.hpp"

namespace lhvis::app {
namespace {
namespace fs = std::filesystem;

TEST(ViewerScript, EveryCommandRoundTripsThroughItsScriptLine) {
  const char* lines[] = {"open \"/tmp/a b/c.nrrd\"", "wait", "cancel", "click 1 2 3", "shift-click 4 5 6", "clear-selection",
                         "bandwidth 0.15", "kernel normal", "mirrored on", "split off", "holders off", "thin-layer 100",
                         "thin-layer 40.5 10 20 30", "clear-thin-layers", "orbit 30 -20", "rotate 5 1",
                         "pan 0.1 -0.2", "zoom 1.5", "reset-camera", "mode mip", "shading off", "step 0.25", "slice coronal 12",
                         "window 200 100", "overlay 0.3", "lh-view mirrored", "tf x.json", "save-tf y.json", "tf-mode 2d",
                         "tf1d-add 100 1 0 0 0.5", "tf1d-move 2 120 0.25", "tf1d-color 1 0 1 0 1", "tf1d-delete 0",
                         "tf2d-add 1 1 1 0.5 0 0 10 0 5 8", "tf2d-move 0 1 3 4", "tf2d-color 0 0 0 1 0.2", "tf2d-delete 0",
                         "cluster 3 visible off", "cluster 3 opacity 0.25", "cluster 2 color 1 0.5 0", "merge 4 1", "dilation 5",
                         "gradient-weighting off", "screenshot axial out.png", "state s.json", "save-session a.json",
                         "load-session a.json", "export-labels out", "size 1280 800", "quit"};
  for (const char* l : lines) {
    const auto c = parseCommand(l);
    ASSERT_TRUE(c.has_value()) << l;
    EXPECT_EQ(toScriptLine(*c), l);
    EXPECT_EQ(parseCommand(toScriptLine(*c))->index(), c->index()) << l;
  }
  EXPECT_FALSE(parseCommand("").has_value());
  EXPECT_FALSE(parseCommand("   # a comment").has_value());
  for (const char* bad : {"clik 1 2 3", "click 1 2", "click 1 2 x", "bandwidth", "bandwidth nan", "split maybe", "holders maybe", "mode xray",
                          "screenshot front a.png", "tf2d-add 1 1 1 1 0 0 1 1", "cluster 1 size 3", "open \"unclosed",
                          "thin-layer", "thin-layer skin", "thin-layer 100 1 2", "clear-thin-layers 3"}) {
    EXPECT_THROW(parseCommand(bad), ScriptError) << bad;
  }
}

// Runs the viewer's frame loop until it has nothing left to do (or a minute passes).
void settle(Viewer& v) {
  const auto t0 = std::chrono::steady_clock::now();
  do {
    v.update();
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  } while (v.busy() && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60));
  ASSERT_FALSE(v.busy()) << "still busy after a minute";
}

// The voxel on the object's outer boundary: the first change of material along +x from the
// object's centre (the shell meets the air), at the object's height.
VoxelIndex objectBoundary(const PhantomOptions& o) {
  const double cx = (o.dims.x - 1) * 0.5, cy = (o.dims.y - 1) * 0.5;
  int64_t z = 0;
  for (int64_t k = 0; k < o.dims.z; ++k)
    if (phantomMaterialAt(o, {cx, cy, double(k)}) == 1) z = k;  // the top of the core
  z -= 3;
  for (int64_t x = static_cast<int64_t>(cx); x < o.dims.x; ++x)
    if (phantomMaterialAt(o, {double(x), cy, double(z)}) == 0) return {x, static_cast<int64_t>(cy), z};
  return {};
}

TEST(Viewer, OneClickOnTheObjectShowsItAndHidesTheHolderWithTheSplit) {
  test::TempDir tmp;
  const fs::path file = tmp / "container.nrrd";
  const PhantomOptions po = test::writePhantomFile(file, PhantomKind::Container, 64);
  Viewer v;
  v.apply(cmd::Open{file.string()});
  v.apply(cmd::Size{1280, 800});
  v.setViewSize(160, 120);
  settle(v);
  ASSERT_TRUE(v.analysisDone());
  ASSERT_NE(v.classification(), nullptr);
  EXPECT_GT(v.frame3D().image.width, 0);
  // Before the click both boundaries with air share one visible cluster.
  const VoxelIndex p = objectBoundary(po);
  v.apply(cmd::Split{true});
  settle(v);
  v.apply(cmd::Click{p.x, p.y, p.z, false});
  settle(v);
  const auto s = v.stateJson();
  ASSERT_EQ(s["selected"].size(), 1u) << s.dump(2);
  EXPECT_EQ(s["selected_labels"].size(), 1u);
  const int selected = s["selected"][0].get<int>();
  // The clicked object is visible, the holder (another object of the same cluster) is not.
  int visibleObjects = 0, hiddenObjects = 0;
  for (const auto& l : s["labels"]) {
    if (l["cluster"].get<int>() != selected || l["voxels"].get<int64_t>() < 500) continue;
    (l["visible"].get<bool>() ? visibleObjects : hiddenObjects) += 1;
  }
  EXPECT_EQ(visibleObjects, 1) << s["labels"].dump(2);
  EXPECT_GE(hiddenObjects, 1);
  EXPECT_NE(s["message"].get<std::string>().find("selected cluster"), std::string::npos);
  EXPECT_GE(s["frame_times_ms"]["click_to_frame"].get<double>(), 0.0);
  // A click inside a homogeneous material says so and changes nothing.
  const int64_t cx = po.dims.x / 2;
  v.apply(cmd::Click{cx, cx, 2, false});
  EXPECT_NE(v.state().message.find("homogeneous"), std::string::npos) << v.state().message;
  EXPECT_EQ(v.stateJson()["selected"].size(), 1u);
  // A click outside the volume is an error, and the state stays.
  EXPECT_THROW(v.apply(cmd::Click{999, 0, 0, false}), InputError);
  EXPECT_EQ(v.stateJson()["selected"].size(), 1u);
}

// The thin layer from the viewer (cmd::ThinLayer): a click on the thin layer phantom's skin gives
// its one boundary cluster, air|bone; "thin-layer 100 X Y Z" takes the voxel's traced L and H as
// the layer's sides and analyses again: two boundary clusters, the selection resolved again from
// its voxel; a value outside the voxel's L and H is the user's error and changes nothing; the
// session file keeps the layer, and "clear-thin-layers" goes back to the one cluster.
TEST(Viewer, AThinLayerAtAClickedBoundaryPartsItInTwo) {
  test::TempDir tmp;
  const fs::path file = tmp / "thin.nrrd";
  const PhantomOptions po = test::writePhantomFile(file, PhantomKind::ThinLayer, 48);
  Viewer v;
  v.apply(cmd::Open{file.string()});
  v.setViewSize(96, 72);
  settle(v);
  ASSERT_TRUE(v.analysisDone());
  auto boundaries = [&v] {
    std::vector<std::string> names;
    const auto state = v.stateJson();
    for (const auto& c : state["clusters"])
      if (c["name"].get<std::string>().rfind("boundary", 0) == 0) names.push_back(c["name"].get<std::string>());
    std::sort(names.begin(), names.end());
    return names;
  };
  ASSERT_EQ(boundaries().size(), 1u);
  // A voxel of the skin by the sharp geometry, on the +x axis through the centre.
  const int64_t c = po.dims.y / 2;
  int64_t x = c;
  while (x < po.dims.x && phantomMaterialAt(po, {double(x), double(c), double(c)}) != 1) ++x;
  ASSERT_LT(x, po.dims.x);
  v.apply(cmd::Click{x, c, c, false});
  settle(v);
  ASSERT_EQ(v.stateJson()["selected"].size(), 1u);
  // No material lies between air and bone here (the skin never reaches its value): no suggestion.
  EXPECT_TRUE(v.stateJson()["thin_layer_suggestion"].is_null());
  EXPECT_THROW(v.apply(cmd::ThinLayer{300, std::array<int64_t, 3>{x, c, c}}), InputError);
  EXPECT_TRUE(v.stateJson()["thin_layers"].empty());
  v.apply(cmd::ThinLayer{100, std::array<int64_t, 3>{x, c, c}});
  settle(v);
  ASSERT_TRUE(v.analysisDone());
  const auto s = v.stateJson();
  ASSERT_EQ(s["thin_layers"].size(), 1u);
  EXPECT_EQ(s["thin_layers"][0].get<std::string>().rfind("100:", 0), 0u);
  const std::vector<std::string> two = boundaries();
  ASSERT_EQ(two.size(), 2u) << s["clusters"].dump(2);
  EXPECT_EQ(s["selected"].size(), 1u);
  const fs::path session = tmp / "session.json";
  v.apply(cmd::SaveSession{session.string()});
  v.apply(cmd::ClearThinLayers{});
  settle(v);
  EXPECT_TRUE(v.stateJson()["thin_layers"].empty());
  EXPECT_EQ(boundaries().size(), 1u);
  v.apply(cmd::LoadSession{session.string()});
  settle(v);
  EXPECT_EQ(v.stateJson()["thin_layers"], s["thin_layers"]);
  EXPECT_EQ(boundaries(), two);
}

// headsq's thin skin: the viewer applies the hint itself (AnalysisOptions::thinLayerHints): the
// analysis runs again with the soft tissue's layer, and no boundary runs past a material. Cleared,
// the layer stays away (the hints off), and a click on the air|bone cluster's voxel (paths from
// air straight to bone) suggests the soft tissue's value as a thin layer (materialBetween), in the
// message and in the state; applying it takes the air|bone cluster away again.
TEST(Viewer, HeadsqsSkinIsPartedByItsHintAndByAClick) {
  LHVIS_REQUIRE_DATA();
  Viewer v;
  v.apply(cmd::Open{test::dataPath("headsq/headsq_64x64x93_int16.nhdr").string()});
  v.setViewSize(96, 72);
  settle(v);
  ASSERT_TRUE(v.analysisDone());
  auto pastAMaterial = [&v] {
    int n = 0;
    for (const ClusterInfo& ci : v.classification()->clusters) n += ci.boundary && materialBetween(*v.classification(), ci.modeLow, ci.modeHigh);
    return n;
  };
  {
    const auto s = v.stateJson();
    ASSERT_EQ(s["thin_layers"].size(), 1u) << s["message"];
    EXPECT_EQ(s["thin_layers"][0], "1106:176:2164");
    EXPECT_NE(s["message"].get<std::string>().find("thin layer hint applied"), std::string::npos) << s["message"];
    EXPECT_NE(s["message"].get<std::string>().find("(clear thin layers: one boundary)"), std::string::npos) << s["message"];
    ASSERT_NE(v.classification(), nullptr);
    EXPECT_EQ(pastAMaterial(), 0);
  }
  v.apply(cmd::ClearThinLayers{});
  settle(v);
  ASSERT_TRUE(v.analysisDone());
  EXPECT_TRUE(v.stateJson()["thin_layers"].empty());
  ASSERT_GE(pastAMaterial(), 1);  // air|bone, as before the hint
  const Classification* c = v.classification();
  ASSERT_NE(c, nullptr);
  ASSERT_TRUE(c->labelled);
  // The boundary cluster with a material between its ends, and a voxel of its label.
  int airBone = -1;
  for (const ClusterInfo& ci : c->clusters)
    if (ci.boundary && materialBetween(*c, ci.modeLow, ci.modeHigh) && (airBone < 0 || ci.histogramWeight > c->clusters[airBone].histogramWeight))
      airBone = ci.id;
  ASSERT_GE(airBone, 0);
  ASSERT_NE(v.volume(), nullptr);
  const Dims d = v.volume()->dims();
  int64_t at = -1;
  for (std::size_t i = c->labels.size() / 2; i < c->labels.size() && at < 0; ++i) {
    const uint16_t l = c->labels[i];
    if (l > 0 && c->labelInfo[l - 1u].cluster == airBone) at = static_cast<int64_t>(i);
  }
  ASSERT_GE(at, 0);
  const int64_t x = at % d.x, y = (at / d.x) % d.y, z = at / (d.x * d.y);
  v.apply(cmd::Click{x, y, z, false});
  settle(v);
  const auto s = v.stateJson();
  ASSERT_FALSE(s["thin_layer_suggestion"].is_null()) << s["message"];
  const double tissue = s["thin_layer_suggestion"].get<double>();
  EXPECT_NEAR(tissue, 1106, 30);
  EXPECT_NE(s["message"].get<std::string>().find("thin-layer 1106"), std::string::npos) << s["message"];
  v.apply(cmd::ThinLayer{tissue, std::array<int64_t, 3>{x, y, z}});
  settle(v);
  ASSERT_TRUE(v.analysisDone());
  const Classification* after = v.classification();
  ASSERT_NE(after, nullptr);
  for (const ClusterInfo& ci : after->clusters)
    EXPECT_FALSE(ci.boundary && materialBetween(*after, ci.modeLow, ci.modeHigh)) << ci.name;
}

// Engine's air|cylinder runs past the housing's value with boundaries to both its ends, but its
// edge is no wider than theirs (1.1 times: the hints' test): a click on it says it is a boundary
// of its own and suggests no thin layer (before, the housing's 142 filled the field).
TEST(Viewer, AClickOnEnginesAirCylinderSuggestsNoThinLayer) {
  LHVIS_REQUIRE_DATA();
  Viewer v;
  v.apply(cmd::Open{test::dataPath("engine/engine_256x256x128_uint8.nhdr").string()});
  v.setViewSize(96, 72);
  settle(v);
  ASSERT_TRUE(v.analysisDone());
  v.apply(cmd::Click{100, 147, 64, false});
  settle(v);
  const auto s = v.stateJson();
  EXPECT_NE(s["message"].get<std::string>().find("boundary 3|242"), std::string::npos) << s["message"];
  EXPECT_NE(s["message"].get<std::string>().find("1.1 times as wide"), std::string::npos) << s["message"];
  EXPECT_NE(s["message"].get<std::string>().find("a boundary of its own"), std::string::npos) << s["message"];
  EXPECT_TRUE(s["thin_layer_suggestion"].is_null());
  EXPECT_TRUE(s["thin_layers"].empty());  // and no hint applied
}

TEST(Viewer, ABadFileIsAnErrorAndTheViewerKeepsWhatItHad) {
  test::TempDir tmp;
  const fs::path good = tmp / "p.nrrd", bad = tmp / "bad.nrrd";
  test::writePhantomFile(good, PhantomKind::NestedSpheres, 32);
  std::ofstream(bad) << "NRRD0004\ntype: float\ndimension: 3\nsizes: 1000 1000 1000\nencoding: raw\n\n";
  Viewer v;
  v.apply(cmd::Open{good.string()});
  settle(v);
  v.apply(cmd::Open{bad.string()});
  settle(v);
  EXPECT_NE(v.state().error.find("bad.nrrd"), std::string::npos) << v.state().error;
  EXPECT_EQ(v.state().volumePath, good.string());
  EXPECT_TRUE(v.analysisDone());
  EXPECT_THROW(v.apply(cmd::Open{(tmp / "none.nrrd").string()}), InputError);
}

TEST(Viewer, ASavedSessionComesBack) {
  test::TempDir tmp;
  const fs::path file = tmp / "p.nrrd";
  test::writePhantomFile(file, PhantomKind::NestedSpheres, 40);
  Viewer v;
  v.apply(cmd::Open{file.string()});
  settle(v);
  v.apply(cmd::Bandwidth{0.15});
  v.apply(cmd::Orbit{40, 15});
  v.apply(cmd::Slice{SliceAxis::Axial, 7});
  v.apply(cmd::Click{5, 20, 20, false});
  settle(v);
  const auto before = v.stateJson();
  ASSERT_EQ(before["selected"].size(), 1u) << before.dump(2);
  v.apply(cmd::SaveSession{(tmp / "s.json").string()});
  Viewer w;
  w.apply(cmd::LoadSession{(tmp / "s.json").string()});
  settle(w);
  const auto after = w.stateJson();
  EXPECT_EQ(after["bandwidth"], before["bandwidth"]);
  EXPECT_EQ(after["camera"], before["camera"]);
  EXPECT_EQ(after["slices"], before["slices"]);
  EXPECT_EQ(after["selected"], before["selected"]);
  EXPECT_EQ(after["clusters"], before["clusters"]);
  // The clustering's options travel with the session (the reclaimed bins among them).
  std::ifstream in(tmp / "s.json");
  const auto saved = nlohmann::json::parse(in);
  EXPECT_TRUE(saved["classification"]["reclaim_boundary_bins"].get<bool>());
  EXPECT_TRUE(saved["classification"]["holders_apart"].get<bool>());
}

}  // namespace
}  // namespace lhvis::app
