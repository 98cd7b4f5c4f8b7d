#include "quality_suite.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>

#include <fmt/format.h>

#include "analysis/classification.hpp"
#include "core/error.hpp"
#include "core/parallel.hpp"
#include "session/session.hpp"
#include "tf/transfer_function.hpp"
#include "tf/visibility_balance.hpp"

namespace lhvis::quality {
namespace {

uint64_t mix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}
double unit(uint64_t h) { return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0); }

QualityCase makeCase(std::string name, std::string description, PhantomKind kind, int side) {
  QualityCase c;
  c.name = std::move(name);
  c.description = std::move(description);
  c.phantom.kind = kind;
  c.phantom.dims = {side, side, side};
  return c;
}

}  // namespace

std::vector<QualityCase> suiteCases(int side) {
  std::vector<QualityCase> cases;
  // Noise as a fraction of the air-bone contrast: the phantom's default (0.015) and two louder.
  const double noise[3] = {0.015, 0.04, 0.08};
  const char* level[3] = {"low", "mid", "high"};
  for (int i = 0; i < 3; ++i) {
    QualityCase c =
        makeCase(fmt::format("nested-{}", level[i]), fmt::format("air, tissue, bone spheres; noise {}", noise[i]),
                 PhantomKind::NestedSpheres, side);
    c.phantom.noiseFraction = noise[i];
    cases.push_back(c);
  }
  cases.push_back(makeCase("container", "core in a denser shell, in a still denser holder touching the border",
                           PhantomKind::Container, side));
  {
    QualityCase c = makeCase("thinlayer", "bone under a 1.5-voxel skin", PhantomKind::ThinLayer, side);
    ThinLayer skin;
    skin.value = phantomMaterials(c.phantom)[1].value;  // the skin's own value, as a user would give it
    c.knownLayers.push_back(skin);
    cases.push_back(c);
  }
  cases.push_back(makeCase("junction", "air, tissue, bone meeting in a line", PhantomKind::Junction, side));
  {
    QualityCase c =
        makeCase("head", "a skull round a brain under a scalp 1.5 voxels thick on top, thicker below", PhantomKind::Head, side);
    ThinLayer scalp;
    scalp.value = phantomMaterials(c.phantom)[1].value;  // the tissue's value, as a user would give it
    c.knownLayers.push_back(scalp);
    cases.push_back(c);
  }
  cases.push_back(makeCase("five", "five materials; boundary sizes from 1% to 40%", PhantomKind::FiveMaterials, side));
  {
    QualityCase c =
        makeCase("anisotropic", "nested spheres, slices 2.5 times as thick", PhantomKind::NestedSpheres, side);
    c.phantom.dims.z = std::max(8, static_cast<int>(std::lround(side / 2.5)));
    c.phantom.spacing = {1, 1, 2.5};
    cases.push_back(c);
  }
  struct Tail {
    const char* name;
    VoxelType type;
    double max;
  };
  for (const Tail& t : {Tail{"tail-u8", VoxelType::UInt8, 255}, Tail{"tail-u16", VoxelType::UInt16, 65535},
                        Tail{"tail-hu", VoxelType::Int16, 20000}}) {
    QualityCase c =
        makeCase(t.name, fmt::format("nested spheres, {}, 0.05% bright outliers up to {}", toString(t.type), t.max),
                 PhantomKind::NestedSpheres, side);
    c.phantom.type = t.type;
    c.tailFraction = 0.0005;
    c.tailMax = t.max;
    cases.push_back(c);
  }
  return cases;
}

std::vector<QualityCase> extraCases(int side) {
  QualityCase c = makeCase("container-tilted", fmt::format("the container with its holder tilted by {} degrees", kExtraTilt),
                           PhantomKind::Container, side);
  c.phantom.tiltDegrees = kExtraTilt;
  return {c};
}

QualityCase suiteCase(const std::string& name, int side) {
  for (QualityCase& c : suiteCases(side))
    if (c.name == name) return c;
  for (QualityCase& c : extraCases(side))
    if (c.name == name) return c;
  throw InputError(name, "no such quality case");
}

Volume makeCaseVolume(const QualityCase& c) {
  Volume v = makePhantom(c.phantom);
  if (c.tailFraction <= 0) return v;
  const auto materials = phantomMaterials(c.phantom);
  double top = materials.front().value;
  for (const auto& m : materials) top = std::max(top, m.value);
  const int64_t n = v.dims().count();
  dispatchVoxelType(v.type(), [&](auto t) {
    using T = decltype(t);
    T* d = v.data<T>();
    for (int64_t i = 0; i < n; ++i) {
      const uint64_t h = mix(c.phantom.seed * 0x2545f4914f6cdd1dull ^ static_cast<uint64_t>(i));
      if (unit(h) >= c.tailFraction) continue;
      const double value = top + (c.tailMax - top) * unit(mix(h));
      d[i] = static_cast<T>(std::min(value, static_cast<double>(std::numeric_limits<T>::max())));
    }
  });
  return v;
}

Truth computeTruth(const PhantomOptions& p) {
  Truth t;
  const auto materials = phantomMaterials(p);
  t.materials = static_cast<int>(materials.size());
  for (const auto& m : materials) t.names.push_back(m.name);
  const double sigma = p.blurSigma * std::min({p.spacing.x, p.spacing.y, p.spacing.z});
  const double radius = kTruthRadiusSigmas * sigma;
  // The offsets (in voxels) searched for another material, nearest first: 10 radii up to the truth
  // radius along each of 128 directions spread evenly over the sphere (a Fibonacci lattice; the
  // largest angle between a direction and its nearest neighbour is about 0.2 rad, so a plane at
  // distance d < 0.98 radius is always found). Ties keep the generation order, so every voxel
  // searches in the same order.
  struct Offset {
    Vec3d voxels;
    double distance;
  };
  std::vector<Offset> offsets;
  constexpr int kDirections = 128, kRadii = 10;
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  for (int r = 1; r <= kRadii; ++r)
    for (int i = 0; i < kDirections; ++i) {
      const double z = 1.0 - (2.0 * i + 1.0) / kDirections, rho = std::sqrt(1.0 - z * z), phi = golden * i;
      const double dist = radius * r / kRadii;
      const Vec3d mm{dist * rho * std::cos(phi), dist * rho * std::sin(phi), dist * z};
      offsets.push_back({Vec3d{mm.x / p.spacing.x, mm.y / p.spacing.y, mm.z / p.spacing.z}, dist});
    }
  std::stable_sort(offsets.begin(), offsets.end(),
                   [](const Offset& a, const Offset& b) { return a.distance < b.distance; });

  const Dims d = p.dims;
  // The material at every voxel centre: a voxel whose box of centres reaching one voxel past the
  // radius holds its own material only is inside it (every region of the phantoms is at least one
  // voxel thick, so one within the radius has a centre in that box); the others are searched.
  std::vector<uint8_t> centre(static_cast<std::size_t>(d.count()));
  parallelFor(0, d.z, 1, [&](int64_t z0, int64_t z1) {
    for (int64_t z = z0; z < z1; ++z)
      for (int64_t y = 0; y < d.y; ++y)
        for (int64_t x = 0; x < d.x; ++x)
          centre[static_cast<std::size_t>(d.index(x, y, z))] =
              static_cast<uint8_t>(phantomMaterialAt(p, Vec3d{double(x), double(y), double(z)}));
  });
  const int64_t reach[3] = {static_cast<int64_t>(std::ceil(radius / p.spacing.x)) + 1,
                            static_cast<int64_t>(std::ceil(radius / p.spacing.y)) + 1,
                            static_cast<int64_t>(std::ceil(radius / p.spacing.z)) + 1};
  // Per voxel: material * 16 + the other material + 1 (0: none within the radius).
  std::vector<uint16_t> code(static_cast<std::size_t>(d.count()));
  parallelFor(0, d.z, 1, [&](int64_t z0, int64_t z1) {
    for (int64_t z = z0; z < z1; ++z)
      for (int64_t y = 0; y < d.y; ++y)
        for (int64_t x = 0; x < d.x; ++x) {
          const int m = centre[static_cast<std::size_t>(d.index(x, y, z))];
          bool mixed = false;
          for (int64_t k = std::max<int64_t>(0, z - reach[2]); k <= std::min(d.z - 1, z + reach[2]) && !mixed; ++k)
            for (int64_t j = std::max<int64_t>(0, y - reach[1]); j <= std::min(d.y - 1, y + reach[1]) && !mixed; ++j)
              for (int64_t i = std::max<int64_t>(0, x - reach[0]); i <= std::min(d.x - 1, x + reach[0]); ++i)
                if (centre[static_cast<std::size_t>(d.index(i, j, k))] != m) {
                  mixed = true;
                  break;
                }
          int other = -1;
          if (mixed) {
            const Vec3d c{double(x), double(y), double(z)};
            for (const Offset& o : offsets) {
              const int mo = phantomMaterialAt(p, c + o.voxels);
              if (mo != m) {
                other = mo;
                break;
              }
            }
          }
          code[static_cast<std::size_t>(d.index(x, y, z))] = static_cast<uint16_t>(m * 16 + other + 1);
        }
  });
  t.voxels.assign(t.names.size(), 0);
  t.label.resize(code.size());
  std::map<int, int> pairClass;
  for (std::size_t i = 0; i < code.size(); ++i) {
    const int m = code[i] / 16, other = code[i] % 16 - 1;
    int cls = m;
    if (other >= 0) {
      const int a = std::min(m, other), b = std::max(m, other);
      auto [it, added] = pairClass.try_emplace(a * 16 + b, static_cast<int>(t.names.size()));
      if (added) {
        t.names.push_back(materials[static_cast<std::size_t>(a)].name + "|" +
                          materials[static_cast<std::size_t>(b)].name);
        t.voxels.push_back(0);
      }
      cls = it->second;
    }
    t.label[i] = static_cast<uint8_t>(cls);
    ++t.voxels[static_cast<std::size_t>(cls)];
  }
  return t;
}

Method thesisMethod() {
  Method m;
  m.name = "thesis";
  m.analysis.histogramPercentile = 0;
  m.analysis.lh.tailGradientThreshold = 0;
  m.analysis.despike = 0;
  m.analysis.tailFromNoise = false;
  m.analysis.kernelFromSpread = false;
  m.analysis.thinLayerHints = false;
  m.analysis.lh.derivatives.units = KernelUnits::Voxels;
  m.options = thesisClassificationOptions();
  return m;
}

std::vector<Method> improvementMethods() {
  std::vector<Method> out;
  auto add = [&out](std::string name, auto change) { out.push_back(variantOf(thesisMethod(), std::move(name), change)); };
  add("robust-range", [](Method& m) { m.analysis.histogramPercentile = 0.001; });
  for (double e : {0.5, 1.0})
    add(fmt::format("opacity-size-{}", e), [e](Method& m) { m.options.opacitySizeExponent = e; });
  add("stable-bandwidth", [](Method& m) { m.options.stableBandwidth = true; });
  using W = ClassificationOptions::BoundaryWeighting;
  for (W w : {W::None, W::Sqrt, W::Log})
    add(fmt::format("offdiag-{}", toString(w)), [w](Method& m) {
      m.options.separateDiagonal = true;
      m.options.boundaryWeighting = w;
    });
  add("split-holders", [](Method& m) {
    m.options.splitConnected = true;
    m.options.holderOpacity = 0.15;
    m.options.minComponentVoxels = 200;
  });
  add("holders-apart", [](Method& m) { m.options.holdersApart = true; });
  add("holders-apart+necks", [](Method& m) { m.options.holdersApart = m.options.splitHolderNecks = true; });
  add("balanced", [](Method& m) { m.options.visibilityExponent = ClassificationOptions{}.visibilityExponent; });
  add("faint-tails", [](Method& m) {
    m.analysis.lh.gradientThreshold = 0.01;
    m.analysis.lh.relativeGradientThreshold = 0.1;
  });
  add("despike", [](Method& m) { m.analysis.despike = AnalysisOptions{}.despike; });
  add("tails", [](Method& m) { m.analysis.lh.tailGradientThreshold = LhOptions{}.tailGradientThreshold; });
  add("tails-from-noise", [](Method& m) {
    m.analysis.lh.tailGradientThreshold = LhOptions{}.tailGradientThreshold;
    m.analysis.tailFromNoise = true;
  });
  add("kernel-mm", [](Method& m) { m.analysis.lh.derivatives.units = KernelUnits::Millimetres; });
  add("reclaim-bins", [](Method& m) { m.options.reclaimBoundaryBins = true; });
  add("merge-misplaced", [](Method& m) { m.options.mergeMisplacedModes = true; });
  add("fold-halos", [](Method& m) { m.options.foldMaterialHalos = true; });
  add("recover-boundaries", [](Method& m) { m.options.recoverBoundaries = true; });
  add("kernel-auto", [](Method& m) { m.analysis.lh.derivatives.units = KernelUnits::Auto; });
  add("kernel-from-spread", [](Method& m) { m.analysis.kernelFromSpread = true; });
  add("thin-layer-hints", [](Method& m) { m.analysis.thinLayerHints = true; });
  add("modes-within-2", [](Method& m) { m.options.meanShift.modeMergeDistance = ClassificationOptions::kModeMergeDistance; });
  return out;
}

Method defaultMethod() {
  Method m;
  m.name = "default";
  return m;
}

bool CaseResult::allOwn() const {
  return std::all_of(boundaries.begin(), boundaries.end(), [](const BoundaryScore& b) { return b.own; });
}
double CaseResult::minPurity() const {
  double v = 1;
  for (const auto& b : boundaries) v = std::min(v, b.purity);
  return v;
}
double CaseResult::minCoverage() const {
  double v = 1;
  for (const auto& b : boundaries) v = std::min(v, b.coverage);
  return v;
}
double CaseResult::minVisibility() const {
  double v = 1;
  for (const auto& b : boundaries) v = std::min(v, b.visibility);
  return v;
}

std::vector<double> visibilityShares(Session& session, const Truth& truth) {
  const AnalysisResult& a = session.analyze();
  const Classification& c = session.labelVoxels();
  const LhTransferFunction& tf = session.automaticTransferFunction();
  const LhHistogram& full = session.fullHistogram(c.options.mirrored);
  const Dims d = a.lh.dims;
  // Opacity per bin of the clustered histogram: the dilated cluster map (thesis 4.4.5, figure 4.9)
  // and each cluster's style.
  const std::vector<int32_t> map = dilateClusterMap(tf);
  std::map<int, float> opacityOf;
  for (const ClusterStyle& s : tf.clusters) opacityOf[s.id] = s.visible ? s.color.a : 0.0f;
  std::vector<float> binOpacity(map.size(), 0.0f);
  for (std::size_t b = 0; b < map.size(); ++b)
    if (map[b] >= 0) binOpacity[b] = opacityOf[map[b]];
  // The gradient weighting (thesis 4.5.3, figure 4.10) as the renderer applies it.
  double reference = tf.gradientWeighting.reference;
  if (reference <= 0 && a.gradientStatistics)
    reference = a.gradientStatistics->percentile(tf.gradientWeighting.percentile);
  const float holderFactor = c.split || c.holdersApart ? static_cast<float>(c.options.holderOpacity) : 1.0f;
  std::vector<float> alpha(static_cast<std::size_t>(d.count()));
  for (int64_t i = 0; i < d.count(); ++i) {
    LhSample s = a.lh.values[static_cast<std::size_t>(i)];
    if (c.options.mirrored && a.lh.secondDerivative[static_cast<std::size_t>(i)] > 0.0f) std::swap(s.low, s.high);
    float o = binOpacity[static_cast<std::size_t>(classifiedBin(c, full, s))];
    // Holders drawn fainter (ClassificationOptions::holderOpacity): the label style the session adds.
    if (holderFactor < 1 && c.labelled) {
      const uint16_t l = c.labels[static_cast<std::size_t>(i)];
      if (l > 0 && c.labelInfo[l - 1u].holder) o *= holderFactor;
    }
    if (tf.gradientWeighting.enabled && reference > 0)
      o *= static_cast<float>(std::min(1.0, a.gradient.samples[static_cast<std::size_t>(i)].magnitude / reference));
    alpha[static_cast<std::size_t>(i)] = o;
  }
  // Rays along each axis, both ways, through every voxel column (tf/visibility_balance.hpp).
  const std::vector<int32_t> cls(truth.label.begin(), truth.label.end());
  return rayShares(d, alpha, cls, static_cast<std::size_t>(truth.classes()));
}

CaseResult evaluate(Session& session, const QualityCase& qc, const Truth& truth, const Method& method) {
  AnalysisOptions analysis = method.analysis;
  if (method.knownLayers)
    analysis.lh.thinLayers.insert(analysis.lh.thinLayers.end(), qc.knownLayers.begin(), qc.knownLayers.end());
  session.setAnalysisOptions(analysis);
  session.setClassificationOptions(method.options);
  // A thin layer the classification points at, parted as `lhvis analyze` parts it.
  session.applyThinLayerHints();
  const Classification& c = session.labelVoxels();
  CaseResult r;
  r.caseName = qc.name;
  r.method = method.name;
  r.clusters = static_cast<int>(c.clusters.size());
  for (const ClusterInfo& ci : c.clusters) r.boundaryClusters += ci.boundary ? 1 : 0;
  r.bandwidth = c.chosenBandwidth;
  r.histogramBins = c.histogram.bins;
  r.rangeLow = c.histogram.extent().min;
  r.rangeHigh = c.histogram.extent().max;
  // Voxels per (label, class).
  const int classes = truth.classes();
  const std::size_t labels = c.labelInfo.size() + 1;
  std::vector<int64_t> joint(labels * static_cast<std::size_t>(classes), 0), perLabel(labels, 0);
  for (std::size_t i = 0; i < c.labels.size(); ++i) {
    const std::size_t l = std::min<std::size_t>(c.labels[i], labels - 1);
    ++joint[l * static_cast<std::size_t>(classes) + truth.label[i]];
    ++perLabel[l];
  }
  const std::vector<double> share = visibilityShares(session, truth);
  for (int k = 0; k < truth.materials; ++k) r.materialVisibility += share[static_cast<std::size_t>(k)];
  for (int k = truth.materials; k < classes; ++k) {
    BoundaryScore b;
    b.name = truth.names[static_cast<std::size_t>(k)];
    b.voxels = truth.voxels[static_cast<std::size_t>(k)];
    double bestJaccard = 0;
    for (std::size_t l = 1; l < labels; ++l) {
      const int64_t both = joint[l * static_cast<std::size_t>(classes) + static_cast<std::size_t>(k)];
      if (both == 0) continue;
      const double jaccard = static_cast<double>(both) / static_cast<double>(perLabel[l] + b.voxels - both);
      if (jaccard > bestJaccard) {
        bestJaccard = jaccard;
        b.bestLabel = static_cast<int>(l);
        b.purity = static_cast<double>(both) / static_cast<double>(perLabel[l]);
        b.coverage = static_cast<double>(both) / static_cast<double>(b.voxels);
      }
    }
    if (b.bestLabel > 0) b.bestName = c.labelInfo[static_cast<std::size_t>(b.bestLabel - 1)].name;
    std::vector<std::pair<int64_t, std::size_t>> held;
    for (std::size_t l = 0; l < labels; ++l)
      if (const int64_t n = joint[l * static_cast<std::size_t>(classes) + static_cast<std::size_t>(k)]; n > 0)
        held.emplace_back(-n, l);
    std::sort(held.begin(), held.end());
    for (std::size_t j = 0; j < std::min<std::size_t>(4, held.size()); ++j)
      b.spread.emplace_back(held[j].second == 0 ? std::string("unlabelled") : c.labelInfo[held[j].second - 1].name,
                            static_cast<double>(-held[j].first) / static_cast<double>(b.voxels));
    b.visibility = share[static_cast<std::size_t>(k)];
    r.boundaries.push_back(b);
  }
  for (BoundaryScore& b : r.boundaries)
    b.own = b.bestLabel > 0 && std::count_if(r.boundaries.begin(), r.boundaries.end(),
                                             [&](const BoundaryScore& o) { return o.bestLabel == b.bestLabel; }) == 1;
  return r;
}

}  // namespace lhvis::quality
