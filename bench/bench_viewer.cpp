// How direct the viewer feels (issue 10, item 3): a scripted session replayed through the real
// window (`lhvis view --script` under Xvfb, the CPU ray caster, a 1280 x 800 window) on real scans:
// load, wait for the analysis, a camera drag of 60 small steps, clicks on boundaries, bandwidth
// changes, the connected split. It reports, from the viewer's own state file:
//   - the longest gap between two drawn frames (target: at most 50 ms),
//   - a click to the first updated 3D frame and to the full-resolution one (target: 150 ms),
//   - a bandwidth change to the updated histogram and slices (target: within one frame),
//   - the full-resolution frame's render time and how many frames were drawn reduced first.
// No peer has a one click to compare with (Slicer and ParaView have no LH classification); the
// figures are against the targets.
//
//   bench_viewer [--sets engine,bonsai,tooth] [--size 1280x800] [--lhvis PATH]
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include "bench_support.hpp"

namespace fs = std::filesystem;

namespace {

struct DataSet {
  std::string name, file;
  int clicks[3][3];  // voxels of high |grad f| (boundaries, checked with lhvis trace)
};

nlohmann::json readJson(const fs::path& p) {
  std::ifstream in(p);
  if (!in) return {};
  return nlohmann::json::parse(in, nullptr, false);
}

}  // namespace

int main(int argc, char** argv) {
  std::string sets = "engine,bonsai,tooth", size = "1280x800";
  std::string lhvis = std::string(LHVIS_SOURCE_DIR) + "/build/release/src/lhvis";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--sets") sets = argv[i + 1];
    else if (a == "--size") size = argv[i + 1];
    else if (a == "--lhvis") lhvis = argv[i + 1];
  }
  const fs::path data = fs::path(LHVIS_SOURCE_DIR) / ".." / "shared" / "data";
  if (!fs::is_directory(data)) {
    std::printf("../shared/data not found: nothing to measure\n");
    return 0;
  }
  const std::vector<DataSet> all = {
      {"engine", "engine/engine_256x256x128_uint8.nhdr", {{153, 124, 30}, {138, 120, 79}, {140, 93, 108}}},
      {"bonsai", "bonsai/bonsai_256x256x256_uint8.nhdr", {{77, 48, 101}, {147, 2, 116}, {128, 128, 128}}},
      {"tooth", "tooth/tooth.nrrd", {{30, 47, 80}, {51, 47, 140}, {30, 47, 60}}},
  };
  const fs::path tmp = fs::temp_directory_path() / fmt::format("lhvis_bench_viewer_{}", ::getpid());
  fs::create_directories(tmp);
  std::printf("%-8s %8s %10s %12s %14s %16s %12s %8s\n", "data", "frames", "max gap", "click->frame", "click->full",
              "bandwidth->update", "full render", "reduced");
  std::printf("%-8s %8s %10s %12s %14s %16s %12s %8s\n", "", "", "(ms)", "(ms, worst)", "(ms, worst)", "(ms, worst)", "(ms)", "");
  for (const DataSet& d : all) {
    if (sets.find(d.name) == std::string::npos) continue;
    std::ostringstream script;
    script << "size " << size.substr(0, size.find('x')) << " " << size.substr(size.find('x') + 1) << "\nwait\n";
    // A camera drag: 60 small steps, one per frame, as the mouse would issue them.
    for (int i = 0; i < 60; ++i) script << "rotate 3 " << (i < 30 ? 0.5 : -0.5) << "\n";
    script << "state " << (tmp / (d.name + "_drag.json")).string() << "\n";
    for (int k = 0; k < 3; ++k) {
      script << "click " << d.clicks[k][0] << " " << d.clicks[k][1] << " " << d.clicks[k][2] << "\n";
      script << "state " << (tmp / fmt::format("{}_click{}.json", d.name, k)).string() << "\n";
    }
    for (double b : {0.15, 0.1, 0.25}) {
      script << "bandwidth " << b << "\n";
      script << "state " << (tmp / fmt::format("{}_bw{}.json", d.name, b)).string() << "\n";
    }
    script << "split on\nwait\nclick " << d.clicks[0][0] << " " << d.clicks[0][1] << " " << d.clicks[0][2] << "\n";
    script << "state " << (tmp / (d.name + "_split.json")).string() << "\nquit\n";
    const fs::path file = tmp / (d.name + ".txt");
    std::ofstream(file) << script.str();
    const std::string cmd = fmt::format("xvfb-run -a -s '-screen 0 1920x1200x24' '{}' view '{}' --script '{}' --no-cache 2>&1", lhvis,
                                        (data / d.file).string(), file.string());
    const std::string out = lhvis::bench::commandOutput(cmd);
    const nlohmann::json end = readJson(tmp / (d.name + "_split.json"));
    if (end.is_discarded() || end.empty()) {
      std::printf("%-8s failed: %s\n", d.name.c_str(), out.c_str());
      continue;
    }
    double clickFrame = 0, clickFull = 0, bandwidth = 0;
    for (int k = 0; k < 3; ++k) {
      const nlohmann::json s = readJson(tmp / fmt::format("{}_click{}.json", d.name, k));
      clickFrame = std::max(clickFrame, s["frame_times_ms"]["click_to_frame"].get<double>());
      clickFull = std::max(clickFull, s["frame_times_ms"]["click_to_full_frame"].get<double>());
    }
    for (double b : {0.15, 0.1, 0.25}) {
      const nlohmann::json s = readJson(tmp / fmt::format("{}_bw{}.json", d.name, b));
      bandwidth = std::max(bandwidth, s["frame_times_ms"]["clustering_to_update"].get<double>());
    }
    const auto& t = end["frame_times_ms"];
    std::printf("%-8s %8d %10.1f %12.1f %14.1f %16.1f %12.1f %8d\n", d.name.c_str(), t["frames"].get<int>(),
                t["max_gap"].get<double>(), clickFrame, clickFull, bandwidth, t["full_frame_render"].get<double>(),
                t["reduced_frames"].get<int>());
  }
  std::printf("targets: max gap <= 50 ms; click -> updated frame <= 150 ms; bandwidth -> histogram and slices within one frame\n");
  fs::remove_all(tmp);
  return 0;
}
