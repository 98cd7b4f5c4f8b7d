// The automatic classification on phantoms with known materials and on the engine scan.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <array>
#include <algorithm>

#include <gtest/gtest.h>
#include <itkNrrdImageIO.h>
#include <nlohmann/json.hpp>

#include "analysis/classification.hpp"
#include "analysis/pipeline.hpp"
#include "core/phantom.hpp"
#include "io/volume_io.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

struct Classified {
  Volume volume;
  AnalysisResult analysis;
  Classification classes;
};

// The thesis' homogeneity threshold alone unless tails: the faint tails (LhOptions::
// tailGradientThreshold) label voxels 3 to 4 voxels from an interface as boundary, where the tests
// below count interiors.
Classified classifyVolume(Volume v, double bandwidth, bool split = false, bool tails = false) {
  AnalysisOptions ao;
  if (!tails) ao.lh.tailGradientThreshold = 0;
  AnalysisResult r = analyzeVolume(v, ao, nullptr);
  ClassificationOptions co;
  co.meanShift.bandwidth = bandwidth;
  co.splitConnected = split;
  co.minComponentVoxels = 50;
  Classification c = classify(r.lh, r.histogram, v.dims(), v.range().width(), co);
  return {std::move(v), std::move(r), std::move(c)};
}

// The cluster whose mode is nearest to (low, high), and its distance.
std::pair<int, double> nearestCluster(const Classification& c, double low, double high) {
  int best = -1;
  double d = 1e30;
  for (const auto& ci : c.clusters) {
    const double e = std::hypot(ci.modeLow - low, ci.modeHigh - high);
    if (e < d) d = e, best = ci.id;
  }
  return {best, d};
}

// The one click's thin-layer suggestion (materialBetween): on the nested spheres the tissue (100)
// lies between air (20) and bone (200), a fifth of the range and more from each; nothing lies
// between air and tissue or tissue and bone, and a material too near an end does not count.
TEST(Classification, MaterialBetweenABoundarysEndsSuggestsAThinLayer) {
  PhantomOptions po;
  po.dims = {48, 48, 48};
  const Classified r = classifyVolume(makePhantom(po), 0.2);
  const std::optional<double> m = materialBetween(r.classes, 20, 200);
  ASSERT_TRUE(m);
  EXPECT_NEAR(*m, 100, 5);
  EXPECT_FALSE(materialBetween(r.classes, 20, 100));
  EXPECT_FALSE(materialBetween(r.classes, 100, 200));
  const double range = r.classes.valueRange;
  EXPECT_FALSE(materialBetween(r.classes, *m - 0.05 * range, 200));  // closer than the margin on the low side
  EXPECT_TRUE(materialBetween(r.classes, *m - 0.11 * range, *m + 0.11 * range));
}

TEST(Classification, NestedSpheresBoundariesAndMaterialsApartWithMatchingLabels) {
  PhantomOptions po;
  po.dims = {64, 64, 64};
  const Classified r = classifyVolume(makePhantom(po), 0.2);
  const auto& c = r.classes;
  // Every expected cluster exists, within 10% of the contrast (18 units) of its true (L, H):
  // air 20, tissue 100, bone 200 on the diagonal; air|tissue and tissue|bone above it.
  struct Expect {
    double low, high;
    const char* what;
  } expect[] = {{20, 20, "air"}, {100, 100, "tissue"}, {200, 200, "bone"}, {20, 100, "air|tissue"}, {100, 200, "tissue|bone"}};
  int ids[5];
  for (int e = 0; e < 5; ++e) {
    const auto [id, dist] = nearestCluster(c, expect[e].low, expect[e].high);
    EXPECT_LT(dist, 18.0) << expect[e].what;
    ids[e] = id;
  }
  for (int a = 0; a < 5; ++a)
    for (int b = a + 1; b < 5; ++b) EXPECT_NE(ids[a], ids[b]) << expect[a].what << " and " << expect[b].what << " share a cluster";
  EXPECT_TRUE(c.clusters[static_cast<std::size_t>(ids[3])].boundary);
  EXPECT_FALSE(c.clusters[static_cast<std::size_t>(ids[0])].boundary);
  // Overlap with the known geometry: the recall of each region, the fraction of its voxels that
  // carry the region's cluster label. Interiors (more than 3 voxels from an interface) must be at
  // least 99% right; the voxels within half a voxel of an interface at least 90% (partial volume
  // and noise put a few on neighbouring bins that belong to the material clusters).
  const Dims d = r.volume.dims();
  const double R1 = 0.36 * 64, R2 = 0.18 * 64;
  const Vec3d centre{31.5, 31.5, 31.5};
  int64_t n[5] = {}, ok[5] = {};
  for (int64_t z = 0; z < d.z; ++z)
    for (int64_t y = 0; y < d.y; ++y)
      for (int64_t x = 0; x < d.x; ++x) {
        const double rr = length(Vec3d{double(x), double(y), double(z)} - centre);
        int region = -1;
        if (std::abs(rr - R1) < 0.5) region = 3;
        else if (std::abs(rr - R2) < 0.5) region = 4;
        else if (rr > R1 + 3) region = 0;
        else if (rr < R1 - 3 && rr > R2 + 3) region = 1;
        else if (rr < R2 - 3) region = 2;
        if (region < 0) continue;
        ++n[region];
        if (c.labels[static_cast<std::size_t>(d.index(x, y, z))] == ids[region] + 1) ++ok[region];
      }
  for (int e = 0; e < 5; ++e) {
    const double recall = double(ok[e]) / double(n[e]);
    std::printf("  %-12s recall %.4f of %lld voxels\n", expect[e].what, recall, static_cast<long long>(n[e]));
    EXPECT_GE(recall, e < 3 ? 0.99 : 0.90) << expect[e].what;
  }
}

// The faint tails label the voxels 2 to 3 voxels from an interface by their boundary, where the
// thesis' threshold left 40% of them to the materials; the clusters stay the thesis' ones.
TEST(Classification, FaintTailsWidenTheBoundaryLabelsAndKeepTheClusters) {
  PhantomOptions po;
  po.dims = {64, 64, 64};
  const Classified thesis = classifyVolume(makePhantom(po), 0.2, false, false);
  const Classified tails = classifyVolume(makePhantom(po), 0.2, false, true);
  ASSERT_EQ(thesis.classes.clusters.size(), tails.classes.clusters.size());
  for (std::size_t k = 0; k < thesis.classes.clusters.size(); ++k) {
    EXPECT_EQ(thesis.classes.clusters[k].name, tails.classes.clusters[k].name);
    EXPECT_EQ(thesis.classes.clusters[k].histogramWeight, tails.classes.clusters[k].histogramWeight);
  }
  const auto air = nearestCluster(tails.classes, 20, 100).first, bone = nearestCluster(tails.classes, 100, 200).first;
  const Dims d = tails.volume.dims();
  const double R1 = 0.36 * 64, R2 = 0.18 * 64;
  const Vec3d centre{31.5, 31.5, 31.5};
  int64_t n = 0, before = 0, after = 0;
  for (int64_t z = 0; z < d.z; ++z)
    for (int64_t y = 0; y < d.y; ++y)
      for (int64_t x = 0; x < d.x; ++x) {
        const double rr = length(Vec3d{double(x), double(y), double(z)} - centre);
        int want = -1;
        if (std::abs(std::abs(rr - R1) - 2.5) < 0.5) want = air;
        else if (std::abs(std::abs(rr - R2) - 2.5) < 0.5) want = bone;
        if (want < 0) continue;
        const std::size_t i = static_cast<std::size_t>(d.index(x, y, z));
        ++n;
        before += thesis.classes.labels[i] == want + 1;
        after += tails.classes.labels[i] == want + 1;
      }
  std::printf("  2 to 3 voxels out: %lld voxels, on their boundary %.3f (thesis) and %.3f (tails)\n",
              static_cast<long long>(n), double(before) / double(n), double(after) / double(n));
  EXPECT_LT(double(before) / double(n), 0.7);  // 0.61
  EXPECT_GT(double(after) / double(n), 0.85);  // 0.92
}

TEST(Classification, TwoBallsOneClusterTwoObjectsWhenSplit) {
  PhantomOptions po;
  po.kind = PhantomKind::TwoBalls;
  po.dims = {72, 48, 48};
  const Classified plain = classifyVolume(makePhantom(po), 0.2);
  const auto [bone, d1] = nearestCluster(plain.classes, 200, 200);
  const auto [shell, d2] = nearestCluster(plain.classes, 20, 200);
  EXPECT_LT(d1, 18.0);
  EXPECT_LT(d2, 18.0);
  // Without the split each cluster is one label for both balls.
  EXPECT_EQ(plain.classes.labelInfo.size(), plain.classes.clusters.size());
  const Classified split = classifyVolume(makePhantom(po), 0.2, true);
  // With it, the bone material and the air|bone boundary each give two labels, one per ball
  // (x < centre and x > centre), and no label spans both.
  for (int cluster : {bone, shell}) {
    int objects = 0;
    for (const auto& li : split.classes.labelInfo) {
      if (li.cluster != cluster) continue;
      ++objects;
      const bool left = li.extent[1] < 36, right = li.extent[0] > 36;
      EXPECT_TRUE(left || right) << li.name << " spans both balls";
    }
    EXPECT_EQ(objects, 2) << split.classes.clusters[static_cast<std::size_t>(cluster)].name;
  }
}

TEST(Classification, OneClickFindsTheBoundaryCluster) {
  PhantomOptions po;
  po.dims = {64, 64, 64};
  const Classified r = classifyVolume(makePhantom(po), 0.2);
  const LhTracer tracer(r.volume, r.analysis.gradient, LhOptions{});
  // (54, 31, 31) lies on the air|tissue interface (radius 23.04 from the centre 31.5).
  LhTrace t;
  const int cl = clusterOfVoxel(r.classes, r.analysis.histogram, tracer, r.analysis.lh.secondDerivative, 54, 31, 31, &t);
  const auto [id, dist] = nearestCluster(r.classes, 20, 100);
  EXPECT_EQ(cl, id);
  EXPECT_EQ(cl + 1, r.classes.labels[static_cast<std::size_t>(r.volume.dims().index(54, 31, 31))]);
  EXPECT_NEAR(t.low, 20, 18);
  EXPECT_NEAR(t.high, 100, 18);
}

// ClassificationOptions::separateDiagonal: the one click follows mean shift in the part of the
// voxel's bin, so it finds the cluster the voxel is labelled with; every non-empty bin has a
// cluster, the clusters' voxel counts sum to the histogram's, the boundary bins' clusters are
// boundaries, and the option off gives the thesis' clusters bit for bit.
TEST(Classification, OffDiagonalApartClickAgreesWithLabels) {
  PhantomOptions po;
  po.dims = {48, 48, 48};
  const Volume v = makePhantom(po);
  const AnalysisResult r = analyzeVolume(v, AnalysisOptions{}, nullptr);
  ClassificationOptions co;
  const Classification plain = classify(r.lh, r.histogram, v.dims(), v.range().width(), co);
  EXPECT_TRUE(plain.parts.empty());
  co.separateDiagonal = true;
  co.boundaryWeighting = ClassificationOptions::BoundaryWeighting::Sqrt;
  const Classification c = classify(r.lh, r.histogram, v.dims(), v.range().width(), co);
  ASSERT_EQ(c.parts.size(), 3u);
  double total = 0, clustered = 0;
  for (std::size_t b = 0; b < c.grid.weights.size(); ++b) {
    total += c.grid.weights[b];
    if (c.grid.weights[b] > 0) {
      EXPECT_GE(c.result.binCluster[b], 0) << b;
    }
  }
  int boundaries = 0;
  for (const ClusterInfo& ci : c.clusters) clustered += ci.histogramWeight, boundaries += ci.boundary ? 1 : 0;
  EXPECT_DOUBLE_EQ(clustered, total);
  EXPECT_GE(boundaries, 2);  // air|tissue and tissue|bone
  const LhTracer tracer(v, r.gradient, LhOptions{});
  int checked = 0;
  for (int64_t i = 0; i < 48; i += 3)
    for (int64_t k = 20; k < 28; k += 3) {
      const int cl = clusterOfVoxel(c, r.histogram, tracer, r.lh.secondDerivative, i, 24, k);
      EXPECT_EQ(cl + 1, c.labels[static_cast<std::size_t>(v.dims().index(i, 24, k))]) << i << " " << k;
      ++checked;
    }
  EXPECT_GT(checked, 40);
  // Off: the plain mean shift, as before the option.
  const MeanShiftResult whole = meanShift(toGrid(plain.histogram), co.meanShift);
  EXPECT_EQ(plain.result.binCluster, whole.binCluster);
  EXPECT_EQ(plain.result.clusters, whole.clusters);
}

TEST(Classification, EngineHasTheBoundariesOfThesisFigure54) {
  LHVIS_REQUIRE_DATA();
  Volume v = readVolume(test::dataPath("engine/engine_256x256x128_uint8.nhdr"));
  AnalysisResult r = analyzeVolume(v, AnalysisOptions{}, nullptr);
  // Thesis figure 5.4: air|housing, air|cylinder and housing|cylinder boundaries. Here air is
  // about 0-10, the housing about 140-150, the cylinders about 235-255 (8-bit engine).
  struct Expect {
    double low, high;
    const char* what;
  } expect[] = {{5, 145, "air|housing"}, {5, 242, "air|cylinder"}, {140, 235, "housing|cylinder"}};
  std::printf("  engine clusters (boundaries) by bandwidth:");
  for (double bw : {0.1, 0.2, 0.3, 0.4, 0.5}) {
    ClassificationOptions co;
    co.meanShift.bandwidth = bw;
      const Classification c = classify(r.lh, r.histogram, v.dims(), 255, co);
    int boundaries = 0;
    for (const auto& ci : c.clusters) boundaries += ci.boundary;
    std::printf(" %.0f%%: %zu (%d)", bw * 100, c.clusters.size(), boundaries);
    if (bw == 0.2 || bw == 0.3) {
      for (const auto& e : expect) {
        const auto [id, dist] = nearestCluster(c, e.low, e.high);
        // Within 12 intensity levels (two bins of the 128-bin histogram plus the plateaus' spread).
        EXPECT_LT(dist, 12.0) << e.what << " at bandwidth " << bw;
        EXPECT_TRUE(c.clusters[static_cast<std::size_t>(id)].boundary) << e.what;
      }
    }
  }
  std::printf("\n");
}

TEST(CliClassification, ClustersJsonAndLabelsMatchTheGrid) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "48,40,36", "--spacing", "0.8,0.8,1.6", "-o", phantom, "-q"}).exitCode, 0);
  const auto out = tmp / "out";
  auto r = test::runLhvis({"analyze", phantom, "-o", out.string(), "--no-cache", "-q"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  for (const char* f : {"clusters.json", "labels.nrrd", "labels.seg.nrrd", "labels.ctbl", "lh_clusters.png", "tf.json"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  std::ifstream in(out / "clusters.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["format"], "lhvis-clusters");
  EXPECT_GE(j["clusters"].size(), 5u);
  int64_t total = 0;
  for (const auto& l : j["labels"]) total += l["voxels"].get<int64_t>();
  EXPECT_EQ(total, 48 * 40 * 36);  // every voxel of the phantom lies in a cluster
  // labels.nrrd: uint16 on the input's grid, readable by ITK, with Slicer's segment metadata.
  const Volume labels = readVolume(out / "labels.nrrd");
  EXPECT_EQ(labels.type(), VoxelType::UInt16);
  EXPECT_EQ(labels.dims(), (Dims{48, 40, 36}));
  EXPECT_DOUBLE_EQ(labels.geometry().spacing.z, 1.6);
  std::ifstream hdr(out / "labels.seg.nrrd", std::ios::binary);
  std::string header(4096, '\0');
  hdr.read(header.data(), 4096);
  EXPECT_NE(header.find("Segment0_LabelValue:="), std::string::npos);
  EXPECT_NE(header.find("Segment0_Color:="), std::string::npos);
  EXPECT_NE(header.find("Segment0_Name:=material"), std::string::npos);
  // Re-clustering from DIR without tracing, with a wider bandwidth and the component split.
  r = test::runLhvis({"cluster", out.string(), "--bandwidth", "0.3", "--split-connected", "--no-cache"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_NE(r.err.find("from lh.nrrd"), std::string::npos) << r.err;
  std::ifstream in2(out / "clusters.json");
  const auto j2 = nlohmann::json::parse(in2);
  EXPECT_DOUBLE_EQ(j2["parameters"]["bandwidth"].get<double>(), 0.3);
  EXPECT_EQ(j2["parameters"]["split_connected"], true);
  // A folder that is not an analysis.
  r = test::runLhvis({"cluster", tmp.path().string()});
  EXPECT_EQ(r.exitCode, 2);
  EXPECT_NE(r.err.find("report.json"), std::string::npos);
}

TEST(CliClassification, SweepPrintsAndPlots) {
  test::TempDir tmp;
  const auto phantom = (tmp / "p.nrrd").string();
  ASSERT_EQ(test::runLhvis({"phantom", "--size", "40", "-o", phantom, "-q"}).exitCode, 0);
  const auto png = (tmp / "s.png").string();
  const auto r = test::runLhvis({"sweep", phantom, "-o", png, "--json", "--no-cache", "-q"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j.size(), 19u);  // 5% to 50% by 2.5%
  EXPECT_DOUBLE_EQ(j[0]["bandwidth"].get<double>(), 0.05);
  // Fewer or equal clusters at the widest bandwidth than at the narrowest.
  EXPECT_LE(j[18]["clusters"].get<int>(), j[0]["clusters"].get<int>());
  EXPECT_TRUE(fs::exists(png));
}

}  // namespace
}  // namespace lhvis

namespace lhvis {
namespace {

// The container phantom's point: the object's boundary with air (20|180) and the holder's
// (20|220) lie within the default bandwidth of each other and fall into one cluster; with the
// connected split that cluster gives the holder (a label touching the volume's border) and the
// object (a label that does not) apart.
TEST(Classification, ContainerObjectAndHolderShareAClusterAndSplitApart) {
  PhantomOptions po;
  po.kind = PhantomKind::Container;
  po.dims = {96, 96, 96};
  const Classified split = classifyVolume(makePhantom(po), 0.2, true);
  const auto [objectBoundary, d1] = nearestCluster(split.classes, 20, 180);
  const auto [holderBoundary, d2] = nearestCluster(split.classes, 20, 220);
  ASSERT_GE(objectBoundary, 0);
  EXPECT_LT(d1, 30.0);
  EXPECT_LT(d2, 30.0);
  EXPECT_EQ(objectBoundary, holderBoundary) << "the motivating case: one cluster for both boundaries";
  const Dims d = split.volume.dims();
  int touching = 0, inside = 0;
  for (const LabelInfo& li : split.classes.labelInfo) {
    if (li.cluster != objectBoundary || li.voxels < 1000) continue;
    const bool border = li.extent[0] == 0 || li.extent[2] == 0 || li.extent[4] == 0 || li.extent[1] == d.x - 1 ||
                        li.extent[3] == d.y - 1 || li.extent[5] == d.z - 1;
    (border ? touching : inside) += 1;
  }
  EXPECT_EQ(touching, 1) << "the holder";
  EXPECT_EQ(inside, 1) << "the object";
}

// The holders apart (ClassificationOptions::holdersApart, the default): the container's one
// cluster for the object's and the holder's boundaries with air becomes two labels, the holder's
// marked and after the clusters'; every voxel keeps its cluster. The nested spheres (nothing runs
// through) keep the clusters' labels bit for bit; the thesis' options do not part holders.
TEST(Classification, HoldersApartPartTheContainersHolderAndLeaveTheRestAlone) {
  auto both = [](PhantomKind kind) {
    PhantomOptions po;
    po.kind = kind;
    po.dims = {64, 64, 64};
    const Volume v = makePhantom(po);
    const AnalysisResult r = analyzeVolume(v, AnalysisOptions{}, nullptr);
    ClassificationOptions apart, together;
    together.holdersApart = false;
    return std::pair{classify(r.lh, r.histogram, v.dims(), v.range().width(), apart),
                     classify(r.lh, r.histogram, v.dims(), v.range().width(), together)};
  };
  const auto [a, b] = both(PhantomKind::Container);
  ASSERT_TRUE(a.holdersApart);
  EXPECT_FALSE(b.holdersApart);
  ASSERT_EQ(a.labelInfo.size(), b.labelInfo.size() + 1);
  const LabelInfo& h = a.labelInfo.back();
  ASSERT_GE(h.cluster, 0);
  EXPECT_TRUE(h.holder);
  EXPECT_TRUE(a.clusters[static_cast<std::size_t>(h.cluster)].boundary);
  EXPECT_EQ(h.name, a.clusters[static_cast<std::size_t>(h.cluster)].name + " holder");
  EXPECT_EQ(h.extent[4], 0);  // it runs through along z
  EXPECT_EQ(h.extent[5], 63);
  const LabelInfo& object = a.labelInfo[static_cast<std::size_t>(h.cluster)];
  EXPECT_FALSE(object.holder);
  EXPECT_GT(object.voxels, 1000);
  EXPECT_LT(object.voxels, h.voxels);
  EXPECT_EQ(object.voxels + h.voxels, b.labelInfo[static_cast<std::size_t>(h.cluster)].voxels);
  int64_t moved = 0, otherwise = 0;
  for (std::size_t i = 0; i < a.labels.size(); ++i) {
    if (a.labels[i] == h.label) moved += b.labels[i] != h.cluster + 1;
    else otherwise += a.labels[i] != b.labels[i];
  }
  EXPECT_EQ(moved, 0);
  EXPECT_EQ(otherwise, 0);
  const auto [n1, n2] = both(PhantomKind::NestedSpheres);
  EXPECT_FALSE(n1.holdersApart);
  EXPECT_EQ(n1.labels, n2.labels);
  EXPECT_EQ(n1.labelInfo.size(), n2.labelInfo.size());
  // The junction's three regions all run through the volume: nothing would be left to show.
  const auto [j1, j2] = both(PhantomKind::Junction);
  EXPECT_FALSE(j1.holdersApart);
  EXPECT_EQ(j1.labels, j2.labels);
  EXPECT_FALSE(thesisClassificationOptions().holdersApart);
}

// The largest object of a boundary cluster in c's labels (split on); null when there is none.
const LabelInfo* largestBoundaryObject(const Classified& c) {
  const LabelInfo* largest = nullptr;
  for (const LabelInfo& li : c.classes.labelInfo) {
    const ClusterInfo& ci = c.classes.clusters[static_cast<std::size_t>(li.cluster)];
    if (ci.boundary && (!largest || li.voxels > largest->voxels)) largest = &li;
  }
  return largest;
}

// Holders (ClassificationOptions::holderOpacity): an object that runs through the volume, a rod
// along z cut by both z faces with all of its cross-section, is one; a ball that grazes all six
// faces (cut by each in a disc much smaller than an average slice of its shell) is not, though it
// touches both faces on every axis, as a head filling the field of view does; nor is a body that
// runs through along z with an outline that changes along it (its radius 6 voxels at the faces, 14
// in the middle), as a chest does.
TEST(Classification, HoldersRunThroughTheVolumeGrazingObjectsDoNot) {
  auto blurred = [](double t) { return 0.5 * std::erfc(-t / std::sqrt(2.0)); };
  const Dims d{32, 32, 32};
  auto rod = [&] {
    return test::floatField(d, {1, 1, 1}, [&](double x, double y, double) {
      return 20 + 180 * blurred(4 - std::abs(x - 15.5)) * blurred(4 - std::abs(y - 15.5));
    });
  };
  auto ball = [&] {
    return test::floatField(d, {1, 1, 1}, [&](double x, double y, double z) {
      return 20 + 180 * blurred(14 - std::sqrt((x - 15.5) * (x - 15.5) + (y - 15.5) * (y - 15.5) + (z - 15.5) * (z - 15.5)));
    });
  };
  auto body = [&] {
    return test::floatField(d, {1, 1, 1}, [&](double x, double y, double z) {
      const double r = 6 + 8 * std::sin(std::numbers::pi * z / 31);
      return 20 + 180 * blurred(r - std::hypot(x - 15.5, y - 15.5));
    });
  };
  for (const int kind : {0, 1, 2}) {
    const bool holder = kind == 0;
    const Classified c = classifyVolume(kind == 0 ? rod() : kind == 1 ? ball() : body(), 0.2, true);
    const LabelInfo* largest = largestBoundaryObject(c);
    ASSERT_NE(largest, nullptr);
    EXPECT_EQ(largest->extent[4], 0);  // both touch the z faces
    EXPECT_EQ(largest->extent[5], d.z - 1);
    EXPECT_EQ(largest->holder, holder) << largest->name << (kind == 0 ? " (the rod)" : kind == 1 ? " (the ball)" : " (the body)");
  }
}

// A rod that runs through the volume askew (a tube tilted in the scanner, here by 45 degrees): its
// axis moves a voxel in x per slice, so between the holder test's five cuts (8 slices apart) its
// cut moves 8 voxels, about as far as its boundary label is wide, and the cuts in place barely
// overlap; moved onto each other by their centroids' offset they are the same, and the rod is a
// holder. (With the cuts compared in place alone, before 2026-12-25, this test fails.)
TEST(Classification, AnAskewRodIsAHolder) {
  auto blurred = [](double t) { return 0.5 * std::erfc(-t / std::sqrt(2.0)); };
  const Dims d{64, 32, 33};
  Volume rod = test::floatField(d, {1, 1, 1}, [&](double x, double y, double z) {
    const double cx = 31.5 + 1.0 * (z - 16);
    return 20 + 180 * blurred(3 - std::abs(x - cx)) * blurred(3 - std::abs(y - 15.5));
  });
  const Classified c = classifyVolume(std::move(rod), 0.2, true);
  const LabelInfo* largest = largestBoundaryObject(c);
  ASSERT_NE(largest, nullptr);
  EXPECT_EQ(largest->extent[4], 0);
  EXPECT_EQ(largest->extent[5], d.z - 1);
  EXPECT_GT(largest->extent[0], 0);  // it leaves through the z faces alone
  EXPECT_LT(largest->extent[1], d.x - 1);
  EXPECT_TRUE(largest->holder) << largest->name;
}

}  // namespace
}  // namespace lhvis

namespace lhvis {
namespace {

// A heavy material peak beside a light boundary blob stretched towards the diagonal (paths that
// stopped short of the upper material): the thesis' mean shift gives the blob's lower bins to
// the material's basin; the reclaimed bins (the default) go back to the boundary, whose mode is
// nearer, and nothing else changes: the modes, the bins near the diagonal, the total weight.
TEST(Classification, ReclaimedBinsGoBackToTheBoundaryBesideAHeavyMaterial) {
  LhHistogram h = histogramShape(128, {0, 127});
  h.counts.assign(128 * 128, 0);
  auto add = [&](double cl, double ch, double sl, double sh, double total) {
    for (int y = 0; y < 128; ++y)
      for (int x = 0; x < 128; ++x) {
        const double u = (x - cl) / sl, v = (y - ch) / sh;
        h.counts[static_cast<std::size_t>(y) * 128 + x] +=
            static_cast<uint32_t>(std::lround(total * std::exp(-0.5 * (u * u + v * v)) / (2 * M_PI * sl * sh)));
      }
  };
  add(30, 30, 2, 2, 4e5);    // material a, 40% of a scan
  add(100, 100, 2, 2, 4e5);  // material b
  add(31, 72, 1.5, 9, 1e4);  // the boundary a|b, its lower bins reaching towards (30, 30)
  ClassificationOptions thesis = thesisClassificationOptions();
  ClassificationOptions reclaimed = thesis;
  reclaimed.reclaimBoundaryBins = true;
  EXPECT_TRUE(ClassificationOptions{}.reclaimBoundaryBins);
  const Classification a = classifyHistogram(h, 127, thesis), b = classifyHistogram(h, 127, reclaimed);
  ASSERT_EQ(a.clusters.size(), b.clusters.size());
  int boundary = -1, material = -1;
  double weights[2] = {0, 0};
  for (std::size_t k = 0; k < a.clusters.size(); ++k) {
    EXPECT_EQ(a.clusters[k].modeBins, b.clusters[k].modeBins);
    weights[0] += a.clusters[k].histogramWeight, weights[1] += b.clusters[k].histogramWeight;
    if (a.clusters[k].boundary) boundary = a.clusters[k].id;
    if (!a.clusters[k].boundary && a.clusters[k].modeLow < 60) material = a.clusters[k].id;
  }
  EXPECT_EQ(weights[0], weights[1]);
  ASSERT_GE(boundary, 0);
  ASSERT_GE(material, 0);
  int taken = 0, returned = 0;
  for (int y = 0; y < 128; ++y)
    for (int x = 0; x < 128; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * 128 + x;
      const int before = a.result.binCluster[i], after = b.result.binCluster[i];
      if (!isBoundaryMode(h.intensityAt(x + 0.5), h.intensityAt(y + 0.5), 127, thesis.diagonalFraction)) {
        EXPECT_EQ(before, after) << x << "," << y;  // the diagonal band is left alone
        continue;
      }
      if (before == material && h.at(x, y) > 0) ++taken;
      if (before == material && after == boundary) ++returned;
      if (after != before) {
        EXPECT_EQ(before, material);
        EXPECT_EQ(after, boundary);
      }
    }
  EXPECT_GT(taken, 10);  // the thesis' basin took some of the blob
  EXPECT_GT(returned, 10);
  const ClusterInfo& grown = b.clusters[static_cast<std::size_t>(boundary)];
  EXPECT_GT(grown.histogramWeight, a.clusters[static_cast<std::size_t>(boundary)].histogramWeight);
  EXPECT_LT(grown.box.minY, a.clusters[static_cast<std::size_t>(boundary)].box.minY);
}

}  // namespace
}  // namespace lhvis

namespace lhvis {
namespace {

// misplacedModeTargets on a hand-made clustering of a 40 x 40 grid: cluster 2's voxels lie at
// cluster 1's mode (its own mode 20 bins off), so it merges there; cluster 3's lie at cluster 2's
// mode and follow the chain to 1; clusters 4 and 5 lie at their own modes, and then at each
// other's (a cycle), and stay; cluster 6's voxels lie nearer material 0's mode than its own, and
// materials take nothing; cluster 1's lie at its own mode.
TEST(Classification, MisplacedModeTargetsFollowChainsLeaveCyclesAndMaterials) {
  WeightedGrid2D g;
  g.width = g.height = 40;
  g.weights.assign(1600, 0.0);
  MeanShiftResult r;
  r.width = r.height = 40;
  r.binCluster.assign(1600, -1);
  const BinPoint modes[7] = {{5.5, 5.5}, {5.5, 30.5}, {5.5, 10.5}, {20.5, 30.5}, {30.5, 20.5}, {30.5, 35.5}, {8.5, 8.5}};
  for (int k = 0; k < 7; ++k) r.clusters.push_back({k, modes[k], 0, 0, {}, {}});
  auto put = [&](int x, int y, int cluster, double w) {
    g.weights[static_cast<std::size_t>(y) * 40 + x] = w;
    r.binCluster[static_cast<std::size_t>(y) * 40 + x] = cluster;
  };
  put(5, 5, 0, 100);
  put(5, 30, 1, 50);
  put(5, 29, 2, 10), put(5, 31, 2, 10);  // centre (5.5, 30.5): cluster 1's mode
  put(5, 11, 3, 5);                       // (5.5, 11.5): 1 bin from cluster 2's mode, 19 from its own
  put(30, 20, 4, 5);                      // at its own mode
  put(31, 35, 5, 5);                      // 1 bin from its own mode
  put(6, 6, 6, 5);                        // (6.5, 6.5): 1.4 bins from material 0's mode, 2.8 from its own
  const std::vector<bool> boundary = {false, true, true, true, true, true, true};
  std::vector<int> t = misplacedModeTargets(r, g, boundary);
  EXPECT_EQ(t, (std::vector<int>{0, 1, 1, 1, 4, 5, 6}));
  // A cycle: 4's voxels at 5's mode and 5's at 4's.
  r.binCluster[static_cast<std::size_t>(20) * 40 + 30] = -1, g.weights[static_cast<std::size_t>(20) * 40 + 30] = 0;
  r.binCluster[static_cast<std::size_t>(35) * 40 + 31] = -1, g.weights[static_cast<std::size_t>(35) * 40 + 31] = 0;
  put(30, 35, 4, 5);
  put(30, 20, 5, 5);
  t = misplacedModeTargets(r, g, boundary);
  EXPECT_EQ(t[4], 4);
  EXPECT_EQ(t[5], 5);
  EXPECT_EQ(t[2], 1);
}

// The five materials phantom at side^3, analysed with the defaults, classified with `off` (an option
// turned off) and with the defaults.
struct FiveMaterialsTwoWays {
  Classification off, on;
};
FiveMaterialsTwoWays classifyFiveMaterials(int side, const ClassificationOptions& off) {
  PhantomOptions po;
  po.kind = PhantomKind::FiveMaterials;
  po.dims = {side, side, side};
  const Volume v = makePhantom(po);
  const AnalysisResult r = analyzeVolume(v, AnalysisOptions{}, nullptr);
  return {classify(r.lh, r.histogram, v.dims(), v.range().width(), off),
          classify(r.lh, r.histogram, v.dims(), v.range().width(), ClassificationOptions{})};
}

// Every voxel of cluster `from` of a carries cluster `into` of b, and every other labelled voxel a
// cluster of the same name as in a; returns how many voxels `from` held.
int64_t expectMovedInto(const Classification& a, const Classification& b, int from, int into) {
  int64_t moved = 0;
  for (std::size_t i = 0; i < a.labels.size(); ++i) {
    const int ca = a.labels[i] ? a.labelInfo[a.labels[i] - 1].cluster : -1;
    const int cb = b.labels[i] ? b.labelInfo[b.labels[i] - 1].cluster : -1;
    if (ca == from) {
      ++moved;
      EXPECT_EQ(cb, into);
    } else if (ca >= 0) {
      EXPECT_EQ(b.clusters[static_cast<std::size_t>(cb)].name, a.clusters[static_cast<std::size_t>(ca)].name);
    }
    if (::testing::Test::HasFailure()) break;
  }
  return moved;
}

// The five materials (the quality suite's case): the thesis' mean shift leaves a boundary mode
// at about 19|31, between air's heavy peak and air|a's mode at 18|70, whose voxels lie at L 18,
// H 66-69; merged by default into air|a, whose label then holds them. The other clusters keep
// their modes, and the thesis (mergeMisplacedModes off) keeps the stray cluster.
TEST(Classification, MisplacedModeOfTheFiveMaterialsMergesIntoAirA) {
  ClassificationOptions off;
  off.mergeMisplacedModes = false;
  EXPECT_TRUE(ClassificationOptions{}.mergeMisplacedModes);
  EXPECT_FALSE(thesisClassificationOptions().mergeMisplacedModes);
  const auto [a, b] = classifyFiveMaterials(64, off);
  const auto [stray, strayDistance] = nearestCluster(a, 19, 31);
  const auto [airA, airADistance] = nearestCluster(a, 18, 70);
  ASSERT_LT(strayDistance, 4);
  ASSERT_LT(airADistance, 4);
  ASSERT_TRUE(a.clusters[static_cast<std::size_t>(stray)].boundary);
  ASSERT_EQ(b.clusters.size() + 1, a.clusters.size());
  EXPECT_GT(nearestCluster(b, 19, 31).second, 10);  // no such mode left
  // Every other cluster is still there with the same mode.
  for (const ClusterInfo& ci : a.clusters) {
    if (ci.id == stray) continue;
    const auto [k, d] = nearestCluster(b, ci.modeLow, ci.modeHigh);
    EXPECT_EQ(d, 0) << ci.name;
  }
  // The stray's voxels now carry air|a's label, and no other voxel changed its cluster's name.
  const int mergedAirA = nearestCluster(b, 18, 70).first;
  EXPECT_GT(expectMovedInto(a, b, stray, mergedAirA), 3000);
  EXPECT_GT(b.clusters[static_cast<std::size_t>(mergedAirA)].histogramWeight,
            a.clusters[static_cast<std::size_t>(airA)].histogramWeight);
}

// materialHaloTargets on a hand-made clustering of a 40 x 40 grid, one bin per value (the diagonal
// bins: |H - L| of one bin at most; bandwidth 8 bins): cluster 1, 0.8 of its voxels on the
// diagonal and its voxels' centre 2.7 bins from material 0's mode, folds into it; cluster 2, 0.7 on
// the diagonal beside material 4, stays; cluster 3, 0.9 on the diagonal but 30 bins from any
// material (an MRI's tissue), stays; cluster 5, all on the diagonal, folds into the nearer of the
// two materials within the bandwidth; materials stay.
TEST(Classification, MaterialHaloTargetsFoldDiagonalClustersIntoANearMaterial) {
  LhHistogram h;
  h.bins = 40, h.min = 0, h.max = 39;
  h.counts.assign(1600, 0);
  WeightedGrid2D g;
  g.width = g.height = 40;
  g.weights.assign(1600, 0.0);
  MeanShiftResult r;
  r.width = r.height = 40;
  r.bandwidthBins = 8;
  r.binCluster.assign(1600, -1);
  const BinPoint modes[6] = {{10.5, 10.5}, {6.5, 12.5}, {20.5, 26.5}, {30.5, 36.5}, {19.5, 19.5}, {14.5, 19.5}};
  for (int k = 0; k < 6; ++k) r.clusters.push_back({k, modes[k], 0, 0, {}, {}});
  auto put = [&](int x, int y, int cluster, double w) {
    g.weights[static_cast<std::size_t>(y) * 40 + x] = w;
    r.binCluster[static_cast<std::size_t>(y) * 40 + x] = cluster;
  };
  put(10, 10, 0, 100);
  put(8, 8, 1, 40), put(9, 9, 1, 40), put(6, 12, 1, 20);
  put(20, 20, 2, 70), put(20, 26, 2, 30);
  put(32, 32, 3, 90), put(30, 36, 3, 10);
  put(19, 19, 4, 100);
  put(16, 16, 5, 50);
  EXPECT_EQ(materialHaloTargets(r, g, h, 40, 0.04), (std::vector<int>{0, 0, 2, 3, 4, 4}));
  // Just under three quarters on the diagonal: cluster 1 stays.
  put(6, 12, 1, 27);
  EXPECT_EQ(materialHaloTargets(r, g, h, 40, 0.04)[1], 1);
}

// The five materials at 96 a side (the quality suite's case): mean shift gives the lower side of
// a's peak, a's own voxels on the diagonal, to a cluster whose mode lies off the diagonal at about
// 54|70, among a's noise halo: a "boundary" drawn as speckle through a. By default it folds into
// material a, whose label then holds its voxels; the other clusters and labels stay, and the
// thesis (foldMaterialHalos off) keeps it.
TEST(Classification, MaterialHaloOfTheFiveMaterialsAt96FoldsIntoMaterialA) {
  ClassificationOptions off;
  off.foldMaterialHalos = false;
  EXPECT_TRUE(ClassificationOptions{}.foldMaterialHalos);
  EXPECT_FALSE(thesisClassificationOptions().foldMaterialHalos);
  const auto [a, b] = classifyFiveMaterials(96, off);
  const auto [halo, haloDistance] = nearestCluster(a, 54, 70);
  const int materialA = nearestCluster(a, 69, 69).first;
  ASSERT_LT(haloDistance, 4);
  ASSERT_TRUE(a.clusters[static_cast<std::size_t>(halo)].boundary);
  ASSERT_FALSE(a.clusters[static_cast<std::size_t>(materialA)].boundary);
  EXPECT_EQ(materialHaloTargets(a.result, a.grid, a.histogram, a.valueRange, a.options.diagonalFraction)[halo], materialA);
  ASSERT_EQ(b.clusters.size() + 1, a.clusters.size());
  EXPECT_GT(nearestCluster(b, 54, 70).second, 10);
  EXPECT_GT(expectMovedInto(a, b, halo, nearestCluster(b, 69, 69).first), 5000);
}

// The recovered boundaries (the default) on the five materials at 96 a side: a's and b's heavy
// peaks absorb air|a, a|b and b|c on the whole histogram at bandwidth 0.2; mean shift on the
// boundary bins alone finds them, each between two materials, and they become clusters of their
// own. The one click follows them as the labels do; off, the classification is the whole
// histogram's alone.
TEST(Classification, RecoveredBoundariesOfFiveMaterialsAt96) {
  PhantomOptions po;
  po.kind = PhantomKind::FiveMaterials;
  po.dims = {96, 96, 96};
  const Volume v = makePhantom(po);
  AnalysisOptions ao;
  ao.tailFromNoise = false;
  ao.despike = 0;
  ao.histogramPercentile = 0;
  const AnalysisResult r = analyzeVolume(v, ao, nullptr);
  ClassificationOptions off;
  off.recoverBoundaries = false;
  const Classification plain = classify(r.lh, r.histogram, v.dims(), v.range().width(), off);
  const Classification c = classify(r.lh, r.histogram, v.dims(), v.range().width(), ClassificationOptions{});
  EXPECT_TRUE(ClassificationOptions{}.recoverBoundaries);
  EXPECT_FALSE(thesisClassificationOptions().recoverBoundaries);
  EXPECT_TRUE(plain.recovered.empty());
  EXPECT_TRUE(recoveredBoundariesNote(plain).empty());
  const std::vector<int> ids = recoveredClusters(c);
  ASSERT_EQ(ids.size(), 3u);
  EXPECT_EQ(c.clusters.size(), plain.clusters.size() + 3);
  // Each recovered cluster is a boundary between two of the five materials' values (20, 70, 120,
  // 170, 230): air|a, a|b and b|c.
  const auto material = [](double value) {
    for (int m = 0; m < 5; ++m)
      if (std::abs(value - std::array{20.0, 70.0, 120.0, 170.0, 230.0}[static_cast<std::size_t>(m)]) < 5) return m;
    return -1;
  };
  std::vector<std::pair<int, int>> pairs;
  for (int id : ids) {
    const ClusterInfo& ci = c.clusters[static_cast<std::size_t>(id)];
    EXPECT_TRUE(ci.boundary) << ci.name;
    EXPECT_GT(ci.histogramWeight, 1000) << ci.name;
    pairs.push_back({material(ci.modeLow), material(ci.modeHigh)});
  }
  std::sort(pairs.begin(), pairs.end());
  EXPECT_EQ(pairs, (std::vector<std::pair<int, int>>{{0, 1}, {1, 2}, {2, 3}}));
  EXPECT_NE(recoveredBoundariesNote(c).find("3 boundaries"), std::string::npos) << recoveredBoundariesNote(c);
  // The recovered clusters' voxels came from materials: the boundaries' counts of the whole
  // histogram's clusters stay, the materials' fall.
  double plainMaterials = 0, nowMaterials = 0;
  for (const ClusterInfo& ci : plain.clusters) plainMaterials += ci.boundary ? 0 : ci.histogramWeight;
  for (const ClusterInfo& ci : c.clusters) nowMaterials += ci.boundary ? 0 : ci.histogramWeight;
  EXPECT_LT(nowMaterials, plainMaterials);
  // The one click agrees with the labels on the recovered clusters' voxels (every 7th of them).
  const LhTracer tracer(v, r.gradient, lhOptionsFor(v, ao));
  int checked = 0;
  for (std::size_t i = 0; i < c.labels.size(); i += 7) {
    const int label = c.labels[i] - 1;
    if (std::find(ids.begin(), ids.end(), label) == ids.end()) continue;
    const int64_t x = static_cast<int64_t>(i) % 96, y = static_cast<int64_t>(i) / 96 % 96, z = static_cast<int64_t>(i) / (96 * 96);
    EXPECT_EQ(clusterOfVoxel(c, r.histogram, tracer, r.lh.secondDerivative, x, y, z), label) << x << " " << y << " " << z;
    if (++checked == 400) break;
  }
  EXPECT_EQ(checked, 400);
}

}  // namespace
}  // namespace lhvis

namespace lhvis {
namespace {

// partitionAgreement on hand-made clusterings of six bins: a renumbering agrees fully; one bin
// moved to another cluster loses its weight; a cluster split in two keeps its larger part; bins
// without a cluster agree with nothing; weightless bins do not count.
TEST(Classification, PartitionAgreementPairsClustersOneToOneByTheirSharedWeight) {
  const std::vector<double> w = {1, 2, 3, 4, 5, 5};  // total 20
  const std::vector<int32_t> a = {0, 0, 1, 1, 2, 2};
  EXPECT_DOUBLE_EQ(partitionAgreement(a, a, w), 1.0);
  EXPECT_DOUBLE_EQ(partitionAgreement(a, {2, 2, 0, 0, 1, 1}, w), 1.0);
  // Bin 2 (weight 3) moved from cluster 1 to cluster 0.
  EXPECT_DOUBLE_EQ(partitionAgreement(a, {0, 0, 0, 1, 2, 2}, w), 17.0 / 20);
  // Cluster 2 split into 2 and 3: one of its halves (weight 5) pairs, the other is left.
  EXPECT_DOUBLE_EQ(partitionAgreement(a, {0, 0, 1, 1, 2, 3}, w), 15.0 / 20);
  // Two clusters merged: the pair with the larger shared weight (cluster 1's 7 against cluster 0's 3).
  EXPECT_DOUBLE_EQ(partitionAgreement(a, {1, 1, 1, 1, 2, 2}, w), 17.0 / 20);
  EXPECT_DOUBLE_EQ(partitionAgreement(a, {0, 0, 1, 1, 2, 2}, w), partitionAgreement({0, 0, 1, 1, 2, 2}, a, w));
  // Bin 5 without a cluster in b.
  EXPECT_DOUBLE_EQ(partitionAgreement(a, {0, 0, 1, 1, 2, -1}, w), 15.0 / 20);
  // Weightless bins: bin 0 differs but weighs nothing.
  EXPECT_DOUBLE_EQ(partitionAgreement(a, {1, 0, 1, 1, 2, 2}, {0, 2, 3, 4, 5, 5}), 1.0);
  EXPECT_DOUBLE_EQ(partitionAgreement(a, {1, 1, 1, 1, 1, 1}, std::vector<double>(6, 0.0)), 1.0);
  EXPECT_THROW(partitionAgreement(a, {0, 0}, w), std::invalid_argument);
}

// The stable bandwidth on headsq (thesis' other settings as the defaults give them), with modes
// merged within 1 bin as before 2026-12-25: the counts alone hold 7 clusters (5 boundaries) from
// 0.175 to 0.2, where the partition of the boundary bins changes (agreement 0.889), and 5 (3
// boundaries) from 0.125 to 0.15 (0.970); by the partition the run from 0.125 is the stable one,
// and its three boundaries are air|tissue, tissue|bone and air|bone. (With the default 2 bins the
// skin's two modes at 0.2 are one and the counts part the run already: the same choice.)
TEST(CliClassification, StableBandwidthOnHeadsqComparesPartitionsBinByBin) {
  LHVIS_REQUIRE_DATA();
  test::TempDir tmp;
  const auto out = tmp / "out";
  auto r = test::runLhvis({"analyze", test::dataPath("headsq/headsq_64x64x93_int16.nhdr").string(), "-o", out.string(),
                           "--no-cache", "-q", "--stable-bandwidth", "--mode-merge-distance", "1", "--no-thin-layer-hints", "--outputs",
                           "classification"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  std::ifstream in(out / "clusters.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_NEAR(j["parameters"]["bandwidth"].get<double>(), 0.125, 1e-9);
  std::vector<std::pair<double, double>> boundaries;
  for (const auto& c : j["clusters"])
    if (c["kind"] == "boundary") boundaries.emplace_back(c["mode"]["low"].get<double>(), c["mode"]["high"].get<double>());
  ASSERT_EQ(boundaries.size(), 3u);
  // Air about 100, tissue about 1060, bone about 2100-2200 (int16 CT).
  std::sort(boundaries.begin(), boundaries.end(), [](auto x, auto y) { return x.second - x.first < y.second - y.first; });
  EXPECT_LT(boundaries[0].first, 300);  // air|tissue
  EXPECT_NEAR(boundaries[0].second, 1060, 100);
  EXPECT_NEAR(boundaries[1].first, 1060, 100);  // tissue|bone
  EXPECT_GT(boundaries[1].second, 1900);
  EXPECT_LT(boundaries[2].first, 300);  // air|bone
  EXPECT_GT(boundaries[2].second, 1900);
}

}  // namespace
}  // namespace lhvis

namespace lhvis {
namespace {

// The chest CT's scanner table (LIDC2): two fragments of its top's boundary with air (cluster
// 4|106, which is also the body's) run the length of the scan with their cut moving across the
// slices; with the cuts compared moved onto each other they are holders, drawn faint, and nothing
// else of the scan is. Their place: the curved band behind the patient (y 27 to 37 of 256), all
// 133 slices.
TEST(CliClassification, ChestCtScannerTableFragmentsAreHolders) {
  LHVIS_REQUIRE_DATA();
  test::TempDir tmp;
  const auto out = tmp / "out";
  auto r = test::runLhvis({"analyze", test::dataPath("lidc2_chest_ct/LIDC2.mha").string(), "-o", out.string(), "-q",
                           "--outputs", "labels,clusters"});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  std::ifstream in(out / "clusters.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  std::vector<std::string> holders;
  for (const auto& l : j["labels"]) {
    const std::string name = l["name"];
    if (name.find("holder") != std::string::npos) holders.push_back(name);
  }
  EXPECT_EQ(holders, (std::vector<std::string>{"boundary 4|106 holder #1", "boundary 4|106 holder #2"}));
  for (const auto& l : j["labels"]) {
    const std::string name = l["name"];
    if (name.find("holder") == std::string::npos) continue;
    const auto& e = l["extent"];
    EXPECT_EQ(e[4].get<int>(), 0) << name;     // all slices
    EXPECT_EQ(e[5].get<int>(), 132) << name;
    EXPECT_GE(e[2].get<int>(), 20) << name;    // the band behind the patient
    EXPECT_LE(e[3].get<int>(), 40) << name;
  }
}


// headsq's skin (its boundary with air, 146|1099) had two modes 1.48 bins apart, 146|1099 and
// 188|1088 (5,897 voxels), the flat window's neighbouring fixed points on one maximum: modes are one
// within 2 bins by default (ClassificationOptions::kModeMergeDistance), so the skin is one cluster
// of 35,962 voxels; `--mode-merge-distance 1` (the thesis' and mean shift's own) gives the two back,
// and `--method thesis` merges within 1 bin. clusters.json reports the distance.
TEST(CliClassification, HeadsqSkinIsOneClusterWithModesMergedWithinTwoBins) {
  LHVIS_REQUIRE_DATA();
  test::TempDir tmp;
  const std::string in = test::dataPath("headsq/headsq_64x64x93_int16.nhdr").string();
  int runs = 0;
  const auto boundaries = [&](const std::vector<std::string>& extra) {
    const auto out = tmp / ("o" + std::to_string(runs++));
    // The skin's clusters before its thin-layer hint parts them (ThinLayerHints.*).
    std::vector<std::string> args = {"analyze", in, "-o", out.string(), "-q", "--outputs", "classification", "--no-thin-layer-hints"};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = test::runLhvis(args);
    EXPECT_EQ(r.exitCode, 0) << r.err;
    std::ifstream f(out / "clusters.json");
    const nlohmann::json j = nlohmann::json::parse(f);
    std::map<std::string, int64_t> names;
    for (const auto& c : j["clusters"])
      if (c["kind"] == "boundary") names[c["name"].get<std::string>()] = c["voxels"].get<int64_t>();
    return std::make_pair(names, j["parameters"]["mode_merge_distance"].get<double>());
  };
  const auto [merged, two] = boundaries({});
  const auto [apart, one] = boundaries({"--mode-merge-distance", "1"});
  EXPECT_EQ(two, 2.0);
  EXPECT_EQ(one, 1.0);
  EXPECT_EQ(merged.count("boundary 188|1088"), 0u);
  ASSERT_EQ(apart.count("boundary 188|1088"), 1u);
  ASSERT_EQ(merged.count("boundary 146|1099"), 1u);
  EXPECT_EQ(merged.size() + 1, apart.size());
  // The skin's voxels: the two clusters' together.
  EXPECT_EQ(merged.at("boundary 146|1099"), apart.at("boundary 146|1099") + apart.at("boundary 188|1088"));
  const auto [thesis, thesisDistance] = boundaries({"--method", "thesis"});
  EXPECT_EQ(thesisDistance, 1.0);
}

}  // namespace
}  // namespace lhvis
