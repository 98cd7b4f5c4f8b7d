// Rendering benchmark (the TF and CPU renderer issue): lhvis' CPU ray caster against VTK's CPU ray
// caster (vtkFixedPointVolumeRayCastMapper, bench/peers/vtk_render.py) in the same run, on the
// same scans, with the same settings: 512x512 pixels, sample distance 1 voxel, trilinear
// interpolation, shading on, the 1D transfer function of the VTK script (same control points),
// perspective camera with VTK's default framing (30 degrees, the bounding sphere fits), median over
// 8 views around the volume (azimuth steps of 45 degrees about the view-up axis +y).
//
// usage: bench_render [--data DIR] [--sets engine,bonsai] [--frames 8] [--size 512] [--threads N]
//                     [--brick N] [--no-vtk] [--no-lh] [--no-labels] [--ablation] [--save DIR]
// --ablation adds rows without empty-space skipping, without early termination and with on-the-fly
// gradients; --save writes the first view of each configuration as PNG. With the LH rows come
// label rows (unless --no-labels): the classification's labels with the 26-connected split on the
// scene, the LH TF with styles that change nothing (the label lookup's own cost), with the largest
// object hidden and with every object recoloured, and the time of a restyle (setLabelStyles) and
// of prepareTransferFunction.
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "analysis/classification.hpp"
#include "analysis/derivatives.hpp"
#include "analysis/lh.hpp"
#include "analysis/lh_histogram.hpp"
#include "core/parallel.hpp"
#include "bench_support.hpp"
#include "io/png.hpp"
#include "io/volume_io.hpp"
#include "render/renderer.hpp"

using namespace lhvis;
namespace fs = std::filesystem;

namespace {

struct DataSet {
  std::string name, header, raw;
};
const std::vector<DataSet> kSets = {
    {"engine", "engine/engine_256x256x128_uint8.nhdr", "engine/engine_256x256x128_uint8.raw"},
    {"bonsai", "bonsai/bonsai_256x256x256_uint8.nhdr", "bonsai/bonsai_256x256x256_uint8.raw"},
    {"aneurism", "aneurism/aneurism_256x256x256_uint8.nhdr", "aneurism/aneurism_256x256x256_uint8.raw"},
    {"tooth", "tooth/tooth.nrrd", ""},
};

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }
// CPU time of the whole process (all threads): steadier than wall time on a shared machine.
double cpuNow() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n == 0 ? 0 : (n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]));
}

// The transfer function of /work/shared/peers/vtk_render.py over the volume's range [lo, hi]:
// colour (lo: black, lo + 0.3 R: (1, .5, .3), hi: white), opacity (lo: 0, lo + .25 R: 0,
// lo + .35 R: 0.4, hi: 0.9), merged onto the union of the positions.
TransferFunction1D vtkScriptTf(ValueRange r) {
  const double lo = r.min, R = r.width();
  auto color = [&](double x) {
    const double x1 = lo + 0.3 * R;
    if (x <= x1) {
      const float t = static_cast<float>((x - lo) / (x1 - lo));
      return Vec3f{t, 0.5f * t, 0.3f * t};
    }
    const float t = static_cast<float>((x - x1) / (r.max - x1));
    return Vec3f{1.0f, 0.5f + 0.5f * t, 0.3f + 0.7f * t};
  };
  auto opacity = [&](double x) {
    if (x <= lo + 0.25 * R) return 0.0f;
    if (x <= lo + 0.35 * R) return static_cast<float>(0.4 * (x - (lo + 0.25 * R)) / (0.1 * R));
    return static_cast<float>(0.4 + 0.5 * (x - (lo + 0.35 * R)) / (0.65 * R));
  };
  TransferFunction1D tf;
  tf.name = "vtk_render.py";
  for (double f : {0.0, 0.25, 0.3, 0.35, 1.0}) {
    const double x = lo + f * R;
    const Vec3f c = color(x);
    tf.points.push_back({x, {c.x, c.y, c.z, opacity(x)}});
  }
  return tf;
}

// An LH function for the same material: the bins of boundaries from below the material's onset
// (F_L < lo + .3 R) into it (F_H > lo + .35 R), opacity 0.8, weighted by |g| (thesis 4.5.3).
LhTransferFunction boundaryLhTf(ValueRange r) {
  LhTransferFunction tf;
  tf.name = "air-material boundary";
  tf.grid = {128, 128, r, r};
  tf.binCluster.assign(128 * 128, -1);
  const double w = r.width() / 128;
  for (int j = 0; j < 128; ++j)
    for (int i = 0; i < 128; ++i) {
      const double l = r.min + (i + 0.5) * w, h = r.min + (j + 0.5) * w;
      if (l < r.min + 0.3 * r.width() && h > r.min + 0.35 * r.width()) tf.binCluster[static_cast<std::size_t>(i + 128 * j)] = 1;
    }
  tf.clusters = {{1, "boundary", {1.0f, 0.6f, 0.4f, 0.8f}, true, std::nullopt, std::nullopt}};
  tf.dilation = 3;
  return tf;
}

struct Timing {
  double medianMs = 0, minMs = 0, cpuMs = 0;
  RenderStats stats;
};

Timing timeFrames(const RenderScene& scene, const PreparedTf& tf, const RenderOptions& o, int frames, const fs::path& save,
                  const std::string& tag) {
  OrbitCamera cam;  // VTK's framing: eye on +z, view-up +y, 30 degrees, the bounding sphere fits
  cam.front = {0, 0, 1};
  cam.up = {0, 1, 0};
  cam.fovDeg = 30;
  render(scene, cam, tf, o);  // warm-up: page in the volume, start the threads
  std::vector<double> ms;
  Timing t;
  const double c0 = cpuNow();
  for (int f = 0; f < frames; ++f) {
    cam.azimuthDeg = 360.0 * (f + 1) / frames;
    const double t0 = now();
    RenderResult r = render(scene, cam, tf, o);
    ms.push_back(1000 * (now() - t0));
    if (f == 0) t.stats = r.stats;
    if (f == 0 && !save.empty()) writePng(save / (tag + ".png"), r.image);
  }
  t.cpuMs = 1000 * (cpuNow() - c0) / frames;
  t.medianMs = median(ms);
  t.minMs = *std::min_element(ms.begin(), ms.end());
  return t;
}

// Starts `Xvfb :77` when there is no display, for VTK; returns its pid (0: not started).
pid_t startXvfb() {
  if (std::getenv("DISPLAY")) return 0;
  const pid_t pid = fork();
  if (pid == 0) {
    std::freopen("/dev/null", "w", stderr);
    std::freopen("/dev/null", "w", stdout);
    execlp("Xvfb", "Xvfb", ":77", "-screen", "0", "1024x768x24", static_cast<char*>(nullptr));
    _exit(127);
  }
  if (pid > 0) {
    setenv("DISPLAY", ":77", 1);
    usleep(1500 * 1000);
  }
  return pid > 0 ? pid : 0;
}

// Runs the VTK script; returns its median ms per frame, or a negative number with the reason in why.
double runVtk(const fs::path& raw, const Dims& d, int size, int frames, const fs::path& png, std::string& why) {
  const std::string cmd = fmt::format("/usr/bin/python3 '{}/bench/peers/vtk_render.py' '{}' {} {} {} uint8 fixed {} {} {} 2>&1",
                                      LHVIS_SOURCE_DIR, raw.string(), d.x, d.y, d.z, size, frames,
                                      png.empty() ? std::string() : "'" + png.string() + "'");
  const std::string text = bench::commandOutput(cmd);
  const auto m = text.find("median ");
  if (m == std::string::npos) {
    why = text.empty() ? "no output" : text.substr(0, text.find('\n'));
    return -1;
  }
  return std::atof(text.c_str() + m + 7);
}

}  // namespace

int main(int argc, char** argv) {
  fs::path data = fs::path(LHVIS_SOURCE_DIR) / ".." / "shared" / "data";
  std::vector<std::string> sets = {"engine", "bonsai"};
  int frames = 8, size = 512, threads = 0, brick = SceneOptions{}.brickSize;
  bool vtk = true, lh = true, labels = true, ablation = false;
  fs::path save;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
    if (a == "--data") data = next();
    else if (a == "--frames") frames = std::max(1, std::atoi(next().c_str()));
    else if (a == "--size") size = std::max(16, std::atoi(next().c_str()));
    else if (a == "--threads") threads = std::atoi(next().c_str());
    else if (a == "--brick") brick = std::atoi(next().c_str());
    else if (a == "--no-vtk") vtk = false;
    else if (a == "--no-lh") lh = false;
    else if (a == "--no-labels") labels = false;
    else if (a == "--ablation") ablation = true;
    else if (a == "--save") save = next();
    else if (a == "--sets") {
      sets.clear();
      const std::string s = next();
      for (std::size_t p = 0; p <= s.size();) {
        const std::size_t q = std::min(s.find(',', p), s.size());
        sets.push_back(s.substr(p, q - p));
        p = q + 1;
      }
    } else {
      std::fprintf(stderr, "usage: bench_render [--data DIR] [--sets engine,bonsai] [--frames N] [--size N] [--threads N] "
                           "[--no-vtk] [--no-lh] [--no-labels] [--ablation] [--save DIR]\n");
      return 2;
    }
  }
  if (!fs::is_directory(data)) {
    std::fprintf(stderr, "bench_render: %s not found; the benchmark runs on the real scans in ../shared/data\n", data.c_str());
    return 0;
  }
  if (!save.empty()) fs::create_directories(save);
  setThreadCount(threads);
  const pid_t xvfb = vtk ? startXvfb() : 0;

  std::printf("lhvis CPU ray caster vs VTK vtkFixedPointVolumeRayCastMapper: %dx%d, step 1 voxel, shading on, "
              "median of %d views, %d threads\n\n",
              size, size, frames, threadCount());
  std::printf("%-9s %-34s %10s %10s %9s %8s %11s %10s %8s %8s\n", "data set", "configuration", "lhvis ms", "VTK ms", "VTK/lhvis",
              "hit %", "samples/ray", "leaps/ray", "empty %", "cpu ms");
  for (const std::string& name : sets) {
    const auto it = std::find_if(kSets.begin(), kSets.end(), [&](const DataSet& d) { return d.name == name; });
    if (it == kSets.end()) {
      std::fprintf(stderr, "unknown data set %s\n", name.c_str());
      continue;
    }
    const Volume v = readVolume(data / it->header);
    const double g0 = now();
    const GradientField g = computeGradient(v, DerivativeOptions{});
    const double gradientS = now() - g0;
    RenderOptions o;
    o.width = o.height = size;
    o.step = 1.0;
    o.shading = true;

    double vtkMs = -1;
    std::string why = "not run";
    if (vtk && !it->raw.empty())
      vtkMs = runVtk(data / it->raw, v.dims(), size, frames, save.empty() ? fs::path() : save / (name + "_vtk.png"), why);

    auto row = [&](const std::string& config, const Timing& t, double peer) {
      const double hit = std::max<double>(1.0, static_cast<double>(t.stats.raysHit));
      const double empty = t.stats.bricks ? 100.0 * t.stats.bricksEmpty / t.stats.bricks : 0;
      std::printf("%-9s %-34s %10.1f %10s %9s %8.1f %11.1f %10.1f %8.1f %8.1f\n", name.c_str(), config.c_str(), t.medianMs,
                  peer > 0 ? fmt::format("{:.1f}", peer).c_str() : "-",
                  peer > 0 ? fmt::format("{:.2f}", peer / t.medianMs).c_str() : "-",
                  100.0 * t.stats.raysHit / std::max<int64_t>(1, t.stats.rays), t.stats.samples / hit, t.stats.leaps / hit, empty, t.cpuMs);
      std::fflush(stdout);
    };
    const TransferFunction tf1 = vtkScriptTf(v.range());
    {
      SceneOptions so;
      so.brickSize = brick;
      const RenderScene scene(v, &g, nullptr, so);
      const PreparedTf p = prepareTransferFunction(scene, tf1, o);
      row("1D TF (VTK's), precomputed gradient", timeFrames(scene, p, o, frames, save, name + "_1d"), vtkMs);
      if (ablation) {
        RenderOptions a = o;
        a.emptySpaceSkipping = false;
        row("  without empty-space skipping", timeFrames(scene, prepareTransferFunction(scene, tf1, a), a, frames, save, name + "_noess"), -1);
        a = o;
        a.earlyRayTermination = false;
        row("  without early ray termination", timeFrames(scene, prepareTransferFunction(scene, tf1, a), a, frames, save, name + "_noert"), -1);
        a = o;
        a.onTheFlyGradient = true;
        row("  gradient on the fly", timeFrames(scene, prepareTransferFunction(scene, tf1, a), a, frames, save, name + "_otf"), -1);
        a = o;
        a.shading = false;
        row("  no shading", timeFrames(scene, prepareTransferFunction(scene, tf1, a), a, frames, save, name + "_noshade"), -1);
      }
    }
    if (lh) {
      const double l0 = now();
      const LhField field = computeLh(v, g, LhOptions{});
      const double lhS = now() - l0;
      SceneOptions so;
      so.brickSize = brick;
      RenderScene scene(v, &g, &field, so);
      const TransferFunction tfl = boundaryLhTf(v.range());
      const PreparedTf p = prepareTransferFunction(scene, tfl, o);
      row("LH TF (boundary, |g|-weighted)", timeFrames(scene, p, o, frames, save, name + "_lh"), -1);
      std::printf("%-9s   (preprocessing, not in the frame times: gradient %.2f s, LH values %.2f s)\n", "", gradientS, lhS);
      if (labels) {
        // The labels the viewer's click restyles: the classification with the 26-connected split.
        const double c0 = now();
        ClassificationOptions co;
        co.splitConnected = true;
        const LhHistogram full = buildLhHistogram(field, false, defaultLhBins(v), v.range());
        const Classification cls = classify(field, full, v.dims(), v.range().width(), co);
        const double classifyS = now() - c0;
        scene.setLabels(v.dims(), cls.labels);
        const std::size_t count = cls.labelInfo.size();
        // The largest object of a boundary cluster: one the LH function shows (material clusters
        // lie on the diagonal, which it hides anyway).
        uint16_t hidden = 1;
        int64_t most = -1;
        for (const LabelInfo& li : cls.labelInfo)
          if (li.cluster >= 0 && cls.clusters[static_cast<std::size_t>(li.cluster)].boundary && li.voxels > most)
            most = li.voxels, hidden = li.label;
        LabelStyleTable neutral, hideLargest, recolour, fullTable;
        neutral.styles.resize(count + 2);
        neutral.styles.back().visible = false;  // a label no voxel has: the lookups run, nothing changes
        hideLargest.styles.resize(std::max<std::size_t>(count, hidden) + 1);
        hideLargest.styles[hidden].visible = false;
        recolour.styles.resize(count + 1);
        for (const LabelInfo& li : cls.labelInfo)
          recolour.styles[li.label] = {
              true, 1.0f, true, {li.color.r / 255.0f, li.color.g / 255.0f, li.color.b / 255.0f}};
        fullTable.styles.resize(kMaxLabelStyles);  // the largest table there is: a restyle's worst case
        fullTable.styles.back().overrideColor = true;
        PreparedTf styled = p;
        setLabelStyles(styled, neutral);
        row("  labels on, styles change nothing", timeFrames(scene, styled, o, frames, save, name + "_lh_neutral"), -1);
        setLabelStyles(styled, hideLargest);
        row("  largest boundary object hidden", timeFrames(scene, styled, o, frames, save, name + "_lh_hidden"), -1);
        setLabelStyles(styled, recolour);
        row("  every object recoloured", timeFrames(scene, styled, o, frames, save, name + "_lh_recolour"), -1);
        // A restyle (the viewer's click) against a prepare (a new transfer function): medians.
        std::vector<double> restyleUs, restyleFullUs, prepare1DMs, prepareLhMs;
        for (int r = 0; r < 201; ++r) {
          double t0 = now();
          setLabelStyles(styled, r % 2 ? hideLargest : recolour);
          restyleUs.push_back(1e6 * (now() - t0));
          t0 = now();
          setLabelStyles(styled, fullTable);
          restyleFullUs.push_back(1e6 * (now() - t0));
        }
        for (int r = 0; r < 5; ++r) {
          double t0 = now();
          const PreparedTf a = prepareTransferFunction(scene, tf1, o);
          prepare1DMs.push_back(1000 * (now() - t0));
          t0 = now();
          const PreparedTf b = prepareTransferFunction(scene, tfl, o);
          prepareLhMs.push_back(1000 * (now() - t0));
          if (a.bricksEmpty < 0 || b.bricksEmpty < 0) std::printf("?");  // keeps the calls
        }
        std::printf(
            "%-9s   (%zu labels from the classification with the 26-connected split, %.2f s; restyle "
            "(setLabelStyles) %.2f us, %.0f us with 65536 labels; prepareTransferFunction 1D %.1f ms, LH "
            "%.1f ms)\n",
            "", count, classifyS, median(restyleUs), median(restyleFullUs), median(prepare1DMs), median(prepareLhMs));
      }
    } else {
      std::printf("%-9s   (preprocessing, not in the frame times: gradient %.2f s)\n", "", gradientS);
    }
    if (vtk && vtkMs < 0) std::printf("%-9s   VTK: %s\n", "", why.c_str());
  }
  if (xvfb > 0) {
    kill(xvfb, SIGTERM);
    waitpid(xvfb, nullptr, 0);
  }
  std::printf("\nVTK/lhvis > 1: lhvis is faster. VTK's time includes its render window overhead (a few ms at 512x512).\n");
  return 0;
}
