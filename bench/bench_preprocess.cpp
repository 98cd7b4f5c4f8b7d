// Preprocessing benchmark (the LH issue): each stage on tooth, engine and bonsai, normalized to
// 128^3 voxels as in thesis chapter 5.2, next to the thesis' figures and, in the same run, the peers
// a user would otherwise use (numpy.gradient, scipy.ndimage, VTK's vtkImageGradient).
//
// usage: bench_preprocess [--data DIR] [--repeats N] [--threads N] [--no-peers] [--sets tooth,engine,bonsai]
//        [--only lh]
// Times are the minimum over the repeats (the machines are shared and noisy; the minimum is the
// least disturbed run). Ratios compare runs made back to back in this process.
#include <chrono>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "analysis/derivatives.hpp"
#include "analysis/edge_width.hpp"
#include "analysis/despike.hpp"
#include "analysis/noise.hpp"
#include "analysis/pipeline.hpp"
#include "analysis/lh.hpp"
#include "analysis/lh_histogram.hpp"
#include "core/parallel.hpp"
#include "bench_support.hpp"
#include "io/volume_io.hpp"

using namespace lhvis;
namespace fs = std::filesystem;

namespace {

struct DataSet {
  std::string name, file;
};
const std::vector<DataSet> kSets = {{"tooth", "tooth/tooth.nrrd"},
                                    {"engine", "engine/engine_256x256x128_uint8.nhdr"},
                                    {"bonsai", "bonsai/bonsai_256x256x256_uint8.nhdr"},
                                    {"aneurism", "aneurism/aneurism_256x256x256_uint8.nhdr"},
                                    {"headsq", "headsq/headsq_64x64x93_int16.nhdr"},
                                    {"lidc2", "lidc2_chest_ct/LIDC2.mha"},
                                    {"vs_t1", "vs_t1_mri_dicom/dicom"}};

double processCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + ts.tv_nsec * 1e-9;
}

// CPU seconds (all threads) of the run with the least wall time: on a shared, loaded machine the
// CPU time is the steadier figure; wall time is what a user waits on an idle one.
std::map<std::string, double> gCpu;
std::string gCurrent;

double best(int repeats, const std::function<void()>& f) {
  double t = 1e30, cpu = 0;
  for (int r = 0; r < repeats; ++r) {
    const double c0 = processCpuSeconds();
    const auto t0 = std::chrono::steady_clock::now();
    f();
    const double w = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (w < t) {
      t = w;
      cpu = processCpuSeconds() - c0;
    }
  }
  gCpu[gCurrent] = cpu;
  return t;
}

nlohmann::json runPeers(const Volume& v, int repeats) {
  const fs::path raw = fs::temp_directory_path() / "lhvis_bench_peer.raw";
  {
    std::ofstream out(raw, std::ios::binary);
    out.write(reinterpret_cast<const char*>(v.bytes()), static_cast<std::streamsize>(v.byteSize()));
  }
  const std::string type = v.type() == VoxelType::UInt8 ? "uint8" : v.type() == VoxelType::Int16 ? "int16" : v.type() == VoxelType::UInt16 ? "uint16" : "float32";
  const std::string cmd = fmt::format("/usr/bin/python3 {}/bench/peers/peer_preprocess.py {} {} {} {} {} {}", LHVIS_SOURCE_DIR,
                                      raw.string(), v.dims().x, v.dims().y, v.dims().z, type, repeats);
  const std::string text = bench::commandOutput(cmd);
  fs::remove(raw);
  try {
    return nlohmann::json::parse(text);
  } catch (...) {
    return nlohmann::json::object();
  }
}

}  // namespace

int main(int argc, char** argv) {
  fs::path data = fs::path(LHVIS_SOURCE_DIR) / ".." / "shared" / "data";
  int repeats = 3, threads = 0;
  bool peers = true;
  std::string only;
  std::vector<std::string> sets = {"tooth", "engine", "bonsai"};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
    if (a == "--data") data = next();
    else if (a == "--repeats") repeats = std::atoi(next().c_str());
    else if (a == "--threads") threads = std::atoi(next().c_str());
    else if (a == "--no-peers") peers = false;
    else if (a == "--only") only = next();
    else if (a == "--sets") {
      sets.clear();
      std::string s = next();
      for (std::size_t p = 0; p <= s.size();) {
        const std::size_t q = std::min(s.find(',', p), s.size());
        sets.push_back(s.substr(p, q - p));
        p = q + 1;
      }
    } else {
      std::fprintf(stderr, "unknown argument %s\n", a.c_str());
      return 2;
    }
  }
  if (!fs::is_directory(data)) {
    std::fprintf(stderr, "bench_preprocess: %s not found; the benchmark runs on the real scans in ../shared/data\n",
                 data.c_str());
    return 0;
  }
  setThreadCount(threads);
  std::printf("lhvis preprocessing benchmark: %d threads, minimum of %d runs; 'per 128^3' scales by voxel count like thesis 5.2\n\n",
              threadCount(), repeats);
  for (const auto& name : sets) {
    const auto it = std::find_if(kSets.begin(), kSets.end(), [&](const DataSet& d) { return d.name == name; });
    if (it == kSets.end()) continue;
    const Volume v = readVolume(data / it->file);
    const double scale = 128.0 * 128.0 * 128.0 / static_cast<double>(v.voxelCount());
    std::map<std::string, double> t;
    DerivativeOptions central, sobel, gauss;
    central.kernel = DerivativeKernel::CentralDifference;
    sobel.kernel = DerivativeKernel::Sobel;
    gauss.kernel = DerivativeKernel::Gaussian;
    gauss.sigma = 1.0;
    GradientField g = computeGradient(v, gauss);  // the default kernel, for the LH stages
    if (only.empty() || only == "gradient") {
      gCurrent = "gradient central";
      t[gCurrent] = best(repeats, [&] { g = computeGradient(v, central); });
      gCurrent = "gradient central (into existing buffer)";
      t[gCurrent] = best(repeats, [&] { computeGradient(v, central, g); });
      gCurrent = "gradient gaussian s=1 (into existing buffer)";
      t[gCurrent] = best(repeats, [&] { computeGradient(v, gauss, g); });
      gCurrent = "gradient sobel";
      t[gCurrent] = best(repeats, [&] { computeGradient(v, sobel); });
      gCurrent = "gradient gaussian s=1";
      t[gCurrent] = best(repeats, [&] { computeGradient(v, gauss); });
      // KernelUnits::Auto's measurement (on anisotropic spacing only; timed here on every set).
      gCurrent = "edge widths (the matched kernel's block)";
      t[gCurrent] = best(repeats, [&] {
        const auto [z0, z1] = edgeWidthBlock(v.dims());
        (void)measureEdgeWidths(v, z0, z1);
      });
      // AnalysisOptions::kernelFromSpread's measurement (on equal spacing), on the same block
      // (copied and despiked first, as the analysis does).
      gCurrent = "point spread (the kernel from the spread, same block)";
      t[gCurrent] = best(repeats, [&] { (void)analysisPointSpread(v, AnalysisOptions{}, LhOptions{}); });
      // AnalysisOptions::tailFromNoise's measurement, on the same block.
      gCurrent = "noise (the tails from the noise, same block)";
      t[gCurrent] = best(repeats, [&] { (void)estimateNoise(v); });
      // AnalysisOptions::despike's pass (at its default, a quarter of the range).
      gCurrent = "despike (a quarter of the range)";
      t[gCurrent] = best(repeats, [&] { (void)despiked(v, 0.25 * v.range().width()); });
      gCurrent = "f'' gradmag";
      t[gCurrent] = best(repeats, [&] { secondDirectionalDerivative(v, g, SecondDerivativeMethod::GradientOfMagnitude, gauss); });
      gCurrent = "f'' hessian";
      t[gCurrent] = best(repeats, [&] { secondDirectionalDerivative(v, g, SecondDerivativeMethod::Hessian, gauss); });
    }
    LhField lh;
    if (only.empty() || only == "lh") {
      for (Integrator integ : {Integrator::Euler, Integrator::Ralston, Integrator::Heun}) {
        LhOptions o;
        o.integrator = integ;
        gCurrent = fmt::format("lh {} h=1", toString(integ));
      t[gCurrent] = best(repeats, [&] { lh = computeLh(v, g, o); });
      }
      // The faint tails (on by default) trace more voxels: the thesis' homogeneity threshold alone.
      LhOptions thesis;
      thesis.tailGradientThreshold = 0;
      gCurrent = "lh heun h=1 without tails";
      t[gCurrent] = best(repeats, [&] { computeLh(v, g, thesis); });
      LhOptions o;
      o.step = 0.25;
      gCurrent = "lh heun h=0.25";
      t[gCurrent] = best(repeats, [&] { computeLh(v, g, o); });
      o.step = 1;
      const LhTracer tracer(v, g, o);
      gCurrent = "lh tracer setup";
      t[gCurrent] = best(repeats, [&] { LhTracer tmp(v, g, o); });
      // The default width of the vector lanes, then the others the build has, down to eight
      // interleaved scalar paths (the portable code).
      const int standard = lhVectorLanes();
      auto label = [](int lanes) {
        return lanes ? fmt::format("lh heun h=1 (trace only, {} lanes)", lanes) : std::string("lh heun h=1 (trace only, scalar paths)");
      };
      gCurrent = label(standard);
      t[gCurrent] = best(repeats, [&] { lh = tracer.traceAll(); });
      for (int lanes : {16, 8, 0}) {
        if (lanes == standard || lanes > lhMaxVectorLanes()) continue;
        setLhVectorLanes(lanes);
        gCurrent = label(lanes);
        t[gCurrent] = best(repeats, [&] { tracer.traceAll(); });
      }
      setLhVectorLanes(standard);
      // The one click: one voxel on a boundary, traced alone.
      const Dims d = v.dims();
      int64_t seed = 0;
      for (int64_t i = d.count() / 2; i < d.count(); ++i)
        if (g.samples[static_cast<std::size_t>(i)].magnitude > 20) {
          seed = i;
          break;
        }
      gCurrent = "one voxel traced, paths recorded (x1000)";
      const double click = best(repeats, [&] {
        for (int r = 0; r < 1000; ++r) tracer.trace(seed % d.x, (seed / d.x) % d.y, seed / (d.x * d.y), true);
      });
      t["one voxel traced, paths recorded (x1000)"] = click;
    }
    if (only.empty() || only == "histogram") {
      if (lh.values.empty()) lh = computeLh(v, g, LhOptions{});
      gCurrent = "histogram";
      t[gCurrent] = best(repeats, [&] { buildLhHistogram(lh, false, defaultLhBins(v), v.range()); });
    }
    nlohmann::json p = peers && only.empty() ? runPeers(v, repeats) : nlohmann::json::object();
    std::printf("%s: %lldx%lldx%lld %s (%.1f Mvoxels)\n", name.c_str(), static_cast<long long>(v.dims().x),
                static_cast<long long>(v.dims().y), static_cast<long long>(v.dims().z), std::string(toString(v.type())).c_str(),
                v.voxelCount() / 1e6);
    std::printf("  %-44s %10s %14s %10s\n", "stage", "seconds", "per 128^3 (s)", "cpu s");
    for (const auto& [k, s] : t) std::printf("  %-44s %10.4f %14.4f %10.4f\n", k.c_str(), s, s * scale, gCpu[k]);
    auto ratio = [&](const char* peer, const char* ours) {
      if (p.contains(peer) && t.count(ours))
        std::printf("  %-44s %10.4f   lhvis %s is %.1fx faster\n", peer, p[peer].get<double>(), ours,
                    p[peer].get<double>() / t[ours]);
    };
    ratio("numpy_gradient", "gradient central");
    ratio("vtk_image_gradient", "gradient central");
    ratio("vtk_image_gradient_warm", "gradient central (into existing buffer)");
    ratio("scipy_sobel", "gradient sobel");
    ratio("scipy_gaussian", "gradient gaussian s=1");
    if (p.contains("vtk_error")) std::printf("  vtk: %s\n", p["vtk_error"].get<std::string>().c_str());
    std::printf("\n");
  }
  std::printf("thesis 5.2 (AMD Athlon64 X2, per 128^3): gradients 0.4 s (central) to 2.5 s (Gaussian size 7); LH with Heun\n"
              "h=1 18-40 s (Euler ~20 s, RK2/Heun ~30 s; h=0.25 ~56 s)\n");
  return 0;
}
