// The classification quality suite (issue 13; definitions in docs/quality.md): every case
// of quality_suite.hpp under every method, one analysis per case (the methods only re-cluster).
// Prints a summary table and a per-boundary table (Markdown) and writes both as JSON.
//
//   lhvis_quality [--side 64] [--cases a,b] [--methods thesis,default] [--json quality.json]
//                 [--markdown quality.md] [--pictures DIR] [--seed 1]
//   --seed N: the phantoms' noise and bright tails drawn with seed N instead of the suite's 1 (the
//             geometry and the truth stay; docs/quality.md, "Other noise draws")
//   --blur S: the phantoms' point spread sigma S voxels instead of 1 (the truth's bands, 3 sigma
//             wide, follow it; docs/quality.md, "Other point spreads")
//   --layer T: the thin layer's skin (and the head's scalp on top) T voxels thick instead of 1.5
//              (docs/quality.md, "Thin layers of other thicknesses", "Thin layer hints"; the
//              other cases do not change)
//   --slices R: the anisotropic spheres' slices R times as thick as the pixels instead of 2.5
//               (as many fewer slices; docs/quality.md, "Other slice thicknesses")
//   --noise-scale F: every case's noise F times its own (docs/quality.md, "Other noise levels")
//   --pictures DIR: also writes each case's automatic picture by each method, DIR/CASE_METHOD.png
//                   (192 x 192, azimuth 30, elevation 25: what `lhvis render --tf auto` draws)
//   lhvis_quality --ranges FILE...   (whether the default robust range narrows each volume's)
//   lhvis_quality --shares FILE...   (each boundary's opacity and share of the picture, unbalanced
//                                     and balanced)
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "io/png.hpp"
#include "io/volume_io.hpp"
#include "quality_suite.hpp"
#include "session/session.hpp"
#include "session/visibility_probe.hpp"

using namespace lhvis;
using namespace lhvis::quality;

namespace {

std::vector<std::string> splitList(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

// The methods the suite compares, by name: the thesis' baseline, each option of issue 13 alone on
// top of it, and lhvis' defaults.
std::vector<Method> allMethods() {
  std::vector<Method> m;
  m.push_back(thesisMethod());
  for (const Method& x : improvementMethods()) m.push_back(x);
  m.push_back(defaultMethod());
  // The best combination: the defaults with the connected split and faded holders.
  Method holders = defaultMethod();
  holders.name = "default+split-holders";
  holders.options.splitConnected = true;
  holders.options.holderOpacity = 0.15;
  holders.options.minComponentVoxels = 200;
  m.push_back(holders);
  // The diagonal apart on top of the defaults, with and without the split.
  using W = ClassificationOptions::BoundaryWeighting;
  for (W w : {W::None, W::Sqrt, W::Log}) {
    Method d = defaultMethod();
    d.name = fmt::format("default+offdiag-{}", toString(w));
    d.options.separateDiagonal = true;
    d.options.boundaryWeighting = w;
    m.push_back(d);
    d = holders;
    d.name = fmt::format("default+split-holders+offdiag-{}", toString(w));
    d.options.separateDiagonal = true;
    d.options.boundaryWeighting = w;
    m.push_back(d);
  }
  // The relative threshold for every voxel (not only the tails) on top of the defaults, with and
  // without the split.
  for (const Method& base : {defaultMethod(), holders}) {
    Method f = base;
    f.name = base.name + "+faint-tails";
    f.analysis.lh.gradientThreshold = 0.01;
    f.analysis.lh.relativeGradientThreshold = 0.1;
    m.push_back(f);
  }
  for (double t : {0.005, 0.0075, 0.015}) {
    Method x = defaultMethod();
    x.name = fmt::format("default+tail-{}", t);
    x.analysis.lh.tailGradientThreshold = t;
    x.analysis.tailFromNoise = false;
    m.push_back(x);
  }
  for (double r : {0.05, 0.2}) {
    Method x = defaultMethod();
    x.name = fmt::format("default+tail-relative-{}", r);
    x.analysis.lh.tailRelativeThreshold = r;
    m.push_back(x);
  }
  // The defaults with their classification options changed: without one of them, or with one more.
  auto variant = [&m](const char* name, auto change) {
    m.push_back(variantOf(defaultMethod(), name, [&change](Method& x) { change(x.options); }));
  };
  m.push_back(variantOf(defaultMethod(), "default-no-kernel-from-spread", [](Method& x) { x.analysis.kernelFromSpread = false; }));
  m.push_back(variantOf(defaultMethod(), "default-no-tail-from-noise", [](Method& x) { x.analysis.tailFromNoise = false; }));
  m.push_back(variantOf(defaultMethod(), "default-no-despike", [](Method& x) { x.analysis.despike = 0; }));
  m.push_back(variantOf(defaultMethod(), "default-no-thin-layer-hints", [](Method& x) { x.analysis.thinLayerHints = false; }));
  m.push_back(variantOf(defaultMethod(), "default-no-despike-no-tail-from-noise", [](Method& x) {
    x.analysis.despike = 0;
    x.analysis.tailFromNoise = false;
  }));
  for (double f : {0.1, 0.5})
    m.push_back(variantOf(defaultMethod(), fmt::format("default+despike-{}", f), [f](Method& x) { x.analysis.despike = f; }));
  variant("default-no-recover-boundaries", [](ClassificationOptions& o) { o.recoverBoundaries = false; });
  variant("default-no-split-holder-necks", [](ClassificationOptions& o) { o.splitHolderNecks = false; });
  variant("default-no-merge-misplaced", [](ClassificationOptions& o) { o.mergeMisplacedModes = false; });
  variant("default-no-fold-halos", [](ClassificationOptions& o) { o.foldMaterialHalos = false; });
  variant("default-no-fade-occluders", [](ClassificationOptions& o) { o.fadeOccluders = false; });
  variant("default-no-room-for-capped", [](ClassificationOptions& o) { o.roomForCapped = false; });
  variant("default-no-fade-no-room", [](ClassificationOptions& o) { o.fadeOccluders = o.roomForCapped = false; });
  variant("default+stable-bandwidth", [](ClassificationOptions& o) { o.stableBandwidth = true; });
  variant("default-modes-within-1", [](ClassificationOptions& o) { o.meanShift.modeMergeDistance = MeanShiftOptions{}.modeMergeDistance; });
  // The user's one parameter where the data cannot tell: the thin layers' values (--thin-layer),
  // on the thesis' method and on the defaults.
  m.push_back(variantOf(thesisMethod(), "thesis+known-layers", [](Method& x) { x.knownLayers = true; }));
  m.push_back(variantOf(defaultMethod(), "default+known-layers", [](Method& x) { x.knownLayers = true; }));
  m.push_back(variantOf(defaultMethod(), "default-no-kernel-from-spread+known-layers", [](Method& x) {
    x.knownLayers = true;
    x.analysis.kernelFromSpread = false;
  }));
  // Everything that wins a case, together: how far the options reach.
  Method all = holders;
  all.name = "default+all";
  all.options.separateDiagonal = true;
  all.analysis.lh.gradientThreshold = 0.01;
  all.analysis.lh.relativeGradientThreshold = 0.1;
  all.analysis.lh.derivatives.units = KernelUnits::Millimetres;
  m.push_back(all);
  return m;
}

}  // namespace

int run(int argc, char** argv) {
  int side = 64;
  uint64_t seed = PhantomOptions{}.seed;
  double blur = PhantomOptions{}.blurSigma;
  double layer = PhantomOptions{}.layerVoxels;
  double slices = 0;  // 0: the suite's own
  double noiseScale = 1;
  std::string caseList, methodList, jsonPath = "quality.json", markdownPath, picturesDir;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--side")
      side = std::stoi(next());
    else if (a == "--seed")
      seed = std::stoull(next());
    else if (a == "--blur")
      blur = std::stod(next());
    else if (a == "--layer")
      layer = std::stod(next());
    else if (a == "--slices")
      slices = std::stod(next());
    else if (a == "--noise-scale")
      noiseScale = std::stod(next());
    else if (a == "--cases")
      caseList = next();
    else if (a == "--methods")
      methodList = next();
    else if (a == "--json")
      jsonPath = next();
    else if (a == "--markdown")
      markdownPath = next();
    else if (a == "--pictures")
      picturesDir = next();
    else if (a == "--ranges") {
      // The real scans' check: does the default robust range narrow a scan's histogram range?
      for (++i; i < argc; ++i) {
        const Volume v = readVolume(argv[i]);
        const ValueRange r = histogramRange(v, AnalysisOptions{});
        std::printf("%s: values %g .. %g, histogram %g .. %g%s\n", argv[i], v.range().min, v.range().max, r.min, r.max,
                    r.min == v.range().min && r.max == v.range().max ? "" : "  (narrowed)");
      }
      return 0;
    } else if (a == "--shares") {
      // The real scans' balance: each visible boundary's opacity and share of the picture (on the
      // balance's probe), by the thesis' opacities and by the defaults' balanced ones.
      for (++i; i < argc; ++i) {
        std::printf("%s\n", argv[i]);
        for (const double e : {0.0, ClassificationOptions{}.visibilityExponent}) {
          Session session = Session::open(argv[i]);
          ClassificationOptions co;
          co.visibilityExponent = e;
          session.setClassificationOptions(co);
          const LhTransferFunction& tf = session.automaticTransferFunction();
          const Classification& c = session.labelVoxels();
          const AnalysisResult& r = session.analyze();
          const ProbeSamples samples = probeSamples(r.lh, r.gradient);
          const VisibilityProbe probe = visibilityProbe(c, fullHistogram(r, c.options.mirrored), samples,
                                                        probeGradientReference(samples, GradientWeighting{}.percentile));
          int32_t ids = 0;
          for (const ClusterStyle& st : tf.clusters) ids = std::max(ids, st.id + 1);
          std::vector<float> opacity(static_cast<std::size_t>(ids), 0.0f);
          for (const ClusterStyle& st : tf.clusters)
            if (st.visible) opacity[static_cast<std::size_t>(st.id)] = st.color.a;
          const std::vector<double> share = visibilityShares(probe, opacity);
          std::printf("  %s:", e > 0 ? "balanced" : "thesis  ");
          for (const ClusterStyle& st : tf.clusters)
            if (st.visible) std::printf("  %s %.3f (%.1f%%)", st.name.c_str(), st.color.a, 100 * share[static_cast<std::size_t>(st.id)]);
          std::printf("\n");
        }
      }
      return 0;
    } else {
      std::fprintf(stderr,
                   "usage: lhvis_quality [--side N] [--seed N] [--blur S] [--layer T] [--slices R] [--noise-scale F] [--cases a,b] [--methods m,n] [--json FILE] [--markdown FILE]\n"
                   "       lhvis_quality --ranges FILE... | --shares FILE...\n");
      return 2;
    }
  }
  if (!picturesDir.empty() && !std::filesystem::is_directory(picturesDir))
    throw InputError(picturesDir, "--pictures: no such folder");
  std::vector<QualityCase> cases = suiteCases(side);
  if (!caseList.empty()) {
    std::vector<QualityCase> chosen;
    for (const std::string& n : splitList(caseList)) chosen.push_back(suiteCase(n, side));
    cases = chosen;
  }
  for (QualityCase& qc : cases) {
    qc.phantom.seed = seed, qc.phantom.blurSigma = blur;
    qc.phantom.noiseFraction *= noiseScale;
    if (qc.phantom.kind == PhantomKind::ThinLayer) {
      qc.phantom.layerVoxels = layer;
      if (layer != PhantomOptions{}.layerVoxels) qc.description = fmt::format("bone under a {}-voxel skin", layer);
    }
    if (qc.phantom.kind == PhantomKind::Head) {
      qc.phantom.layerVoxels = layer;
      if (layer != PhantomOptions{}.layerVoxels)
        qc.description = fmt::format("a skull round a brain under a scalp {} voxels thick on top, thicker below", layer);
    }
    if (slices > 0 && qc.name == "anisotropic") {
      qc.phantom.spacing.z = slices;
      qc.phantom.dims.z = std::max<int64_t>(8, std::lround(side / slices));
      qc.description = fmt::format("nested spheres, slices {} times as thick", slices);
    }
  }
  std::vector<Method> methods = allMethods();
  if (!methodList.empty()) {
    std::vector<Method> chosen;
    for (const std::string& n : splitList(methodList)) {
      bool found = false;
      for (const Method& m : methods)
        if (m.name == n) chosen.push_back(m), found = true;
      if (!found) {
        std::fprintf(stderr, "unknown method %s\n", n.c_str());
        return 2;
      }
    }
    methods = chosen;
  }

  const auto start = std::chrono::steady_clock::now();
  std::vector<CaseResult> results;
  nlohmann::json json = nlohmann::json::array();
  for (const QualityCase& qc : cases) {
    const Truth truth = computeTruth(qc.phantom);
    Session session(makeCaseVolume(qc));
    for (const Method& m : methods) {
      const CaseResult r = evaluate(session, qc, truth, m);
      results.push_back(r);
      if (!picturesDir.empty()) {
        session.useAutomaticTransferFunction();
        RenderOptions ro;
        ro.width = ro.height = 192;
        OrbitCamera camera;
        camera.azimuthDeg = 30;
        camera.elevationDeg = 25;
        writePng(std::filesystem::path(picturesDir) / fmt::format("{}_{}.png", qc.name, m.name), session.render(camera, ro).image);
      }
      nlohmann::json j{{"case", r.caseName},
                       {"method", r.method},
                       {"clusters", r.clusters},
                       {"boundary_clusters", r.boundaryClusters},
                       {"bandwidth", r.bandwidth},
                       {"all_own", r.allOwn()},
                       {"histogram_bins", r.histogramBins},
                       {"histogram_range", {r.rangeLow, r.rangeHigh}},
                       {"min_purity", r.minPurity()},
                       {"min_coverage", r.minCoverage()},
                       {"min_visibility", r.minVisibility()},
                       {"material_visibility", r.materialVisibility}};
      for (const BoundaryScore& b : r.boundaries)
        j["boundaries"].push_back({{"name", b.name},
                                   {"voxels", b.voxels},
                                   {"best", b.bestName},
                                   {"purity", b.purity},
                                   {"coverage", b.coverage},
                                   {"own", b.own},
                                   {"visibility", b.visibility},
                                   {"spread", b.spread}});
      json.push_back(j);
    }
    std::fprintf(stderr, "%s done\n", qc.name.c_str());
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  std::string md;
  md += fmt::format("Quality suite: {} cases at {} voxels per side, {} methods{}, {:.1f} s.\n\n", cases.size(), side,
                    methods.size(),
                    (seed == PhantomOptions{}.seed ? std::string() : fmt::format(", noise seed {}", seed)) +
                        (blur == PhantomOptions{}.blurSigma ? std::string() : fmt::format(", point spread sigma {}", blur)) +
                        (layer == PhantomOptions{}.layerVoxels ? std::string() : fmt::format(", thin layer {} voxels", layer)) +
                        (slices > 0 ? fmt::format(", slices {} times as thick", slices) : std::string()) +
                        (noiseScale != 1 ? fmt::format(", noise {} times the cases'", noiseScale) : std::string()),
                    seconds);
  md +=
      "| case | method | bins (range) | bandwidth | clusters | own / boundaries | min purity | min coverage | min "
      "visibility | materials' share |\n";
  md += "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const CaseResult& r : results) {
    int own = 0;
    for (const auto& b : r.boundaries) own += b.own;
    md += fmt::format(
        "| {} | {} | {} ({:.0f} to {:.0f}) | {:.3f} | {} ({} boundary) | {} / {} | {:.2f} | {:.2f} | {:.3f} | {:.3f} "
        "|\n",
        r.caseName, r.method, r.histogramBins, r.rangeLow, r.rangeHigh, r.bandwidth, r.clusters, r.boundaryClusters,
        own, r.boundaries.size(), r.minPurity(), r.minCoverage(), r.minVisibility(), r.materialVisibility);
  }
  md +=
      "\n| case | method | true boundary | voxels | best label | purity | coverage | own | visibility | where its "
      "voxels went |\n";
  md += "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const CaseResult& r : results)
    for (const auto& b : r.boundaries) {
      std::string spread;
      for (const auto& [name, fraction] : b.spread)
        spread += fmt::format("{}{} {:.2f}", spread.empty() ? "" : ", ", name, fraction);
      md += fmt::format("| {} | {} | {} | {} | {} | {:.2f} | {:.2f} | {} | {:.3f} | {} |\n", r.caseName, r.method,
                        b.name, b.voxels, b.bestName, b.purity, b.coverage, b.own ? "yes" : "no", b.visibility, spread);
    }
  std::cout << md;
  if (!markdownPath.empty()) std::ofstream(markdownPath) << md;
  std::ofstream(jsonPath) << json.dump(1) << "\n";
  return 0;
}

// Bad input (a file that cannot be read or written, a bad option): one message and exit status 2.
int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const InputError& e) {
    std::fprintf(stderr, "lhvis_quality: %s\n", e.what());
    return 2;
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "lhvis_quality: not a number (%s)\n", e.what());
    return 2;
  }
}
