// Isolated voxels replaced before the derivatives (analysis/despike.hpp): which voxels are spikes,
// what replaces them, the windowed form against the whole volume, and what the analysis does.
#include <cstdint>
#include <cmath>
#include <cstring>
#include <algorithm>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "analysis/despike.hpp"
#include "analysis/pipeline.hpp"
#include "core/error.hpp"
#include "core/phantom.hpp"

namespace lhvis {
namespace {

Volume filled(Dims d, VoxelType type, double value) {
  Geometry g;
  g.dims = d;
  Volume v(g, type);
  dispatchVoxelType(type, [&](auto tag) {
    using T = decltype(tag);
    std::fill_n(v.template data<T>(), v.voxelCount(), static_cast<T>(value));
  });
  return v;
}

template <class T>
T at(const Volume& v, int64_t x, int64_t y, int64_t z) {
  return v.data<T>()[v.dims().index(x, y, z)];
}

template <class T>
void put(Volume& v, int64_t x, int64_t y, int64_t z, double value) {
  v.template data<T>()[v.dims().index(x, y, z)] = static_cast<T>(value);
}

// A bright and a dark spike take their neighbours' median; a voxel within the threshold of one
// neighbour, and two bright voxels side by side (neither beyond the other), stay.
TEST(Despike, ReplacesIsolatedVoxelsByTheirNeighboursMedian) {
  Volume v = filled({12, 10, 9}, VoxelType::Int16, 100);
  put<int16_t>(v, 4, 4, 4, 900);   // bright spike
  put<int16_t>(v, 5, 4, 4, 130);   // one of its neighbours, a little brighter: the median stays 100
  put<int16_t>(v, 8, 6, 5, -700);  // dark spike
  put<int16_t>(v, 2, 7, 2, 900);   // a pair: no spike
  put<int16_t>(v, 3, 7, 2, 900);
  put<int16_t>(v, 8, 2, 6, 140);   // beyond its neighbours by 40: below the threshold
  int64_t n = 0;
  const std::optional<Volume> d = despiked(v, 50, &n);
  ASSERT_TRUE(d);
  EXPECT_EQ(n, 2);
  EXPECT_EQ(at<int16_t>(*d, 4, 4, 4), 100);
  EXPECT_EQ(at<int16_t>(*d, 8, 6, 5), 100);
  EXPECT_EQ(at<int16_t>(*d, 5, 4, 4), 130);
  EXPECT_EQ(at<int16_t>(*d, 2, 7, 2), 900);
  EXPECT_EQ(at<int16_t>(*d, 3, 7, 2), 900);
  EXPECT_EQ(at<int16_t>(*d, 8, 2, 6), 140);
  // Everything else is the original, byte for byte.
  int64_t differ = 0;
  for (int64_t i = 0; i < v.voxelCount(); ++i) differ += v.data<int16_t>()[i] != d->data<int16_t>()[i];
  EXPECT_EQ(differ, 2);
  // Off, or nothing to replace: no copy.
  EXPECT_FALSE(despiked(v, 0));
  EXPECT_FALSE(despiked(v, 1000, &n));
  EXPECT_EQ(n, 0);
}

// At a corner only the 7 neighbours inside count; the median of the multiset is one of them (the
// lower one of an even count).
TEST(Despike, CornersCountTheirNeighboursInside) {
  Volume v = filled({6, 6, 6}, VoxelType::UInt8, 10);
  put<uint8_t>(v, 0, 0, 0, 250);
  put<uint8_t>(v, 1, 0, 0, 20);
  put<uint8_t>(v, 0, 1, 0, 30);
  put<uint8_t>(v, 0, 0, 1, 40);
  const std::optional<Volume> d = despiked(v, 100);
  ASSERT_TRUE(d);
  EXPECT_EQ(at<uint8_t>(*d, 0, 0, 0), 10);  // 10 10 10 10 20 30 40: the fourth
  // Float volumes: a NaN is no spike, and its neighbours are none either (no comparison holds).
  Volume f = filled({5, 5, 5}, VoxelType::Float32, 1);
  put<float>(f, 2, 2, 2, std::numeric_limits<float>::quiet_NaN());
  put<float>(f, 0, 4, 4, 50.5f);
  int64_t n = 0;
  const std::optional<Volume> g = despiked(f, 10, &n);
  ASSERT_TRUE(g);
  EXPECT_EQ(n, 1);
  EXPECT_EQ(at<float>(*g, 0, 4, 4), 1.0f);
  EXPECT_TRUE(std::isnan(at<float>(*g, 2, 2, 2)));
}

// The streamed form: a window of rows and slices gives the whole volume's values wherever it holds
// a voxel's neighbourhood (its outermost layer, where it does not, is copied), and counts the
// spikes of its core alone.
TEST(Despike, WindowsGiveTheWholeVolumesVoxels) {
  PhantomOptions p;
  p.dims = {20, 24, 26};
  Volume v = makePhantom(p);
  uint8_t* data = v.data<uint8_t>();
  for (int64_t i = 0; i < v.voxelCount(); i += 97) data[i] = 255;  // no two are neighbours (97 k is no neighbour offset)
  int64_t all = 0;
  const std::optional<Volume> whole = despiked(v, 60, &all);
  ASSERT_TRUE(whole);
  EXPECT_GT(all, 100);
  const Dims& d = v.dims();
  const int64_t slice = d.x * d.y;
  int64_t counted = 0;
  for (int64_t z0 = 0; z0 < d.z; z0 += 7)
    for (int64_t y0 = 0; y0 < d.y; y0 += 9) {
      const int64_t z1 = std::min(d.z, z0 + 7), y1 = std::min(d.y, y0 + 9);
      const int64_t wz0 = std::max<int64_t>(0, z0 - 1), wz1 = std::min(d.z, z1 + 1);
      const int64_t wy0 = std::max<int64_t>(0, y0 - 1), wy1 = std::min(d.y, y1 + 1);
      const int64_t wny = wy1 - wy0, wnz = wz1 - wz0;
      std::vector<std::byte> in(static_cast<std::size_t>(d.x * wny * wnz)), out(in.size());
      for (int64_t z = wz0; z < wz1; ++z)
        std::memcpy(in.data() + (z - wz0) * d.x * wny, v.bytes() + z * slice + wy0 * d.x, static_cast<std::size_t>(d.x * wny));
      Geometry g = v.geometry();
      g.dims = Dims{d.x, wny, wnz};
      const Volume window(g, VoxelType::UInt8, in.data(), std::shared_ptr<const void>(in.data(), [](const void*) {}));
      counted += despikeWindow(window, 60, out.data(), d, wy0, wz0, y0, y1, z0, z1);
      for (int64_t z = z0; z < z1; ++z)
        for (int64_t y = y0; y < y1; ++y)
          for (int64_t x = 0; x < d.x; ++x)
            ASSERT_EQ(static_cast<uint8_t>(out[static_cast<std::size_t>(((z - wz0) * wny + (y - wy0)) * d.x + x)]),
                      at<uint8_t>(*whole, x, y, z))
                << x << " " << y << " " << z;
    }
  EXPECT_EQ(counted, all);
}

// The analysis: the spikes' halos are gone from the LH values (their neighbours homogeneous again),
// the histograms' range and the thresholds are the original's, and with despike 0 the result is
// the one without spikes replaced; on a volume without spikes every output is that of despike 0.
TEST(Despike, TheAnalysisTracesTheDespikedValues) {
  PhantomOptions p;
  p.dims = {40, 40, 40};
  const Volume clean = makePhantom(p);
  AnalysisOptions on, off;
  off.despike = 0;
  const AnalysisResult a = analyzeVolume(clean, on, nullptr, {});
  const AnalysisResult b = analyzeVolume(clean, off, nullptr, {});
  EXPECT_EQ(a.spikes, 0);
  EXPECT_EQ(a.histogram.counts, b.histogram.counts);
  EXPECT_EQ(std::memcmp(a.lh.values.data(), b.lh.values.data(), a.lh.values.size() * sizeof(LhSample)), 0);

  Volume spiky = makePhantom(p);
  const int64_t corner = spiky.dims().index(3, 3, 3);  // in air, far from the spheres
  spiky.data<uint8_t>()[corner] = 250;
  const AnalysisResult c = analyzeVolume(spiky, on, nullptr, {});
  const AnalysisResult e = analyzeVolume(spiky, off, nullptr, {});
  EXPECT_EQ(c.spikes, 1);
  EXPECT_EQ(e.spikes, 0);
  const int64_t beside = spiky.dims().index(4, 3, 3);
  const LhSample withHalo = e.lh.values[static_cast<std::size_t>(beside)];
  const LhSample despikedHere = c.lh.values[static_cast<std::size_t>(beside)];
  EXPECT_GT(withHalo.high - withHalo.low, 30.0f);  // traced up the spike's halo
  EXPECT_LT(despikedHere.high - despikedHere.low, 1.0f);
  // The histograms span the original range (the spike's 250), as the thresholds do.
  EXPECT_EQ(c.histogram.extent().max, e.histogram.extent().max);
  EXPECT_EQ(lhOptionsFor(spiky, on).thresholdRange, spiky.range().width());
  AnalysisOptions bad;
  bad.despike = 1.5;
  EXPECT_THROW(validate(bad), OptionError);
}

}  // namespace
}  // namespace lhvis
