// What the viewer's 2D panels show, made from the session between frames: the slice views with
// the cluster overlay, the LH histogram picture, and the intensity x |grad f| histogram behind the
// 2D editor (docs/viewer.md).
#include <algorithm>
#include <cmath>
#include <future>

#include "analysis/lh_histogram.hpp"
#include "app/slice_geometry.hpp"
#include "app/viewer.hpp"
#include "core/colormap.hpp"
#include "core/parallel.hpp"

namespace lhvis::app {
namespace {

// One slice view's pixels: the grey value through the window, blended with the overlay colour of
// the voxel's cluster (0 alpha: none). cluster(i) gives the voxel's cluster index into colour.
template <class T, class ClusterOf>
void composeSlice(const Volume& v, SliceAxis axis, int64_t position, double lo, double scale, const std::vector<Color4>& colour,
                  const ClusterOf& clusterOf, Image8& out) {
  const Geometry& g = v.geometry();
  const T* data = v.data<T>();
  const SliceExtent e = sliceExtent(g, axis);
  out = Image8(static_cast<int>(e.width), static_cast<int>(e.height), 4);
  parallelFor(0, e.height, 16, [&](int64_t v0, int64_t v1) {
    for (int64_t vv = v0; vv < v1; ++vv)
      for (int64_t u = 0; u < e.width; ++u) {
        const VoxelIndex p = sliceVoxel(g, axis, position, u, vv);
        const int64_t idx = g.dims.index(p.x, p.y, p.z);
        const float f = static_cast<float>(std::clamp((static_cast<double>(data[idx]) - lo) * scale, 0.0, 255.0));
        float r = f, gg = f, b = f;
        if (!colour.empty()) {
          const int cl = clusterOf(idx);
          if (cl >= 0) {
            const Color4& k = colour[static_cast<std::size_t>(cl)];
            if (k.a > 0) {
              r = r * (1 - k.a) + 255.0f * k.r * k.a;
              gg = gg * (1 - k.a) + 255.0f * k.g * k.a;
              b = b * (1 - k.a) + 255.0f * k.b * k.a;
            }
          }
        }
        uint8_t* px = out.at(static_cast<int>(u), static_cast<int>(vv));
        px[0] = static_cast<uint8_t>(r + 0.5f), px[1] = static_cast<uint8_t>(gg + 0.5f), px[2] = static_cast<uint8_t>(b + 0.5f);
        px[3] = 255;
      }
  });
}

}  // namespace

void Viewer::refreshSlices() {
  const unsigned dirty = sliceDirty_;
  sliceDirty_ = 0;
  Session& s = *session_;
  const Volume& v = s.volume();
  const double lo = state_.windowLevel - 0.5 * state_.windowWidth, scale = 255.0 / state_.windowWidth;
  // The overlay: each voxel's cluster (or object) in the colour the LH function gives it, where
  // the function shows it; selected clusters at the full overlay opacity, the others fainter.
  const AnalysisResult* a = analysisDone() ? &s.analyze() : nullptr;
  std::shared_ptr<const Classification> c = a ? s.classificationShared() : nullptr;
  const LhHistogram* full = c ? &s.fullHistogram(c->options.mirrored) : nullptr;
  std::vector<int32_t> remap;  // cluster id after merges
  std::vector<Color4> colour;  // per cluster id: colour and overlay alpha (0: not shown)
  if (c && lhTf_ && state_.overlayOpacity > 0) {
    const std::size_t n = c->clusters.size();
    remap.resize(n);
    for (std::size_t i = 0; i < n; ++i) remap[i] = static_cast<int32_t>(i);
    for (const auto& [from, into] : state_.merges)
      for (int32_t& r : remap)
        if (r == from) r = into;
    colour.assign(n, Color4{});
    const std::set<int> selected = selectedClusters();
    for (const ClusterStyle& st : lhTf_->clusters) {
      if (st.id < 0 || st.id >= static_cast<int>(n) || !st.visible) continue;
      const float alpha = state_.overlayOpacity * (selected.empty() || selected.count(st.id) ? 1.0f : 0.35f);
      colour[static_cast<std::size_t>(st.id)] = {st.color.r, st.color.g, st.color.b, alpha};
    }
  }
  auto clusterOf = [&](int64_t idx) -> int {
    int cl;
    if (c->labelled) {
      const uint16_t l = c->labels[static_cast<std::size_t>(idx)];
      if (l == 0 || (!labelVisible_.empty() && !labelVisible_[l])) return -1;
      cl = c->labelInfo[l - 1].cluster;
    } else {
      const LhSample smp = c->options.mirrored ? a->lh.mirrored(idx) : a->lh.values[static_cast<std::size_t>(idx)];
      cl = c->voxelCluster[static_cast<std::size_t>(classifiedBin(*c, *full, smp))];
    }
    return cl >= 0 ? remap[static_cast<std::size_t>(cl)] : -1;
  };
  for (SliceAxis axis : {SliceAxis::Axial, SliceAxis::Coronal, SliceAxis::Sagittal}) {
    const int ai = static_cast<int>(axis);
    if (!(dirty & (1u << ai))) continue;
    PanelImage& out = slices_[ai];
    dispatchVoxelType(v.type(), [&](auto t) {
      composeSlice<decltype(t)>(v, axis, state_.slice[ai], lo, scale, colour, clusterOf, out.image);
    });
    ++out.version;
  }
}

void Viewer::refreshLhImage() {
  lhDirty_ = false;
  const LhHistogram* h = shownHistogram();
  if (!h) {
    lhImage_ = {Image8(), lhImage_.version + 1};
    return;
  }
  const int n = h->bins;
  Image8 img(n, n, 4);
  uint32_t maxCount = 0;
  for (uint32_t v : h->counts) maxCount = std::max(maxCount, v);
  const double logMax = std::log1p(static_cast<double>(maxCount));
  const std::set<int> selected = selectedClusters();
  std::vector<Color4> styleOf;
  if (lhTf_) {
    for (const ClusterStyle& s : lhTf_->clusters) {
      if (s.id < 0) continue;
      if (static_cast<std::size_t>(s.id) >= styleOf.size()) styleOf.resize(static_cast<std::size_t>(s.id) + 1);
      styleOf[static_cast<std::size_t>(s.id)] = {s.color.r, s.color.g, s.color.b, s.visible ? 1.0f : 0.6f};
    }
  }
  for (int hb = 0; hb < n; ++hb)
    for (int lb = 0; lb < n; ++lb) {
      const uint32_t count = h->at(lb, hb);
      uint8_t* px = img.at(lb, n - 1 - hb);  // F_H upward
      if (count == 0) {
        px[0] = px[1] = px[2] = 0, px[3] = 255;
        continue;
      }
      const double t = logMax > 0 ? std::log1p(static_cast<double>(count)) / logMax : 0;
      const int cl = clusterOfHistogramBin(lb, hb);
      if (cl >= 0 && static_cast<std::size_t>(cl) < styleOf.size()) {
        const Color4& k = styleOf[static_cast<std::size_t>(cl)];
        // As lh_clusters.png: the cluster's colour, brighter for more voxels (log scale); hidden
        // clusters and, with a selection, the unselected ones dimmer.
        const float bright = static_cast<float>(0.45 + 0.55 * t) * (selected.empty() || selected.count(cl) ? 1.0f : 0.7f) * k.a;
        px[0] = static_cast<uint8_t>(255 * std::min(1.0f, k.r * bright));
        px[1] = static_cast<uint8_t>(255 * std::min(1.0f, k.g * bright));
        px[2] = static_cast<uint8_t>(255 * std::min(1.0f, k.b * bright));
      } else {
        const Rgb8 c = viridis(t);
        px[0] = c.r, px[1] = c.g, px[2] = c.b;
      }
      px[3] = 255;
    }
  lhImage_.image = std::move(img);
  ++lhImage_.version;
}

namespace {

struct AnalysisImages {
  Image8 histogram2D;
  double gradientMax = 1;
};

// The intensity x |grad f| histogram (log counts, |grad f| upward) over [range] x [0, max |g|],
// the 2D editor's background: per-chunk counts summed in chunk order (the same for any thread count).
AnalysisImages analysisImages(const Volume& v, const GradientField& g) {
  AnalysisImages out;
  const int64_t n = v.voxelCount();
  constexpr int64_t kGrain = 1 << 20;
  const int64_t chunks = chunkCount(0, n, kGrain);
  std::vector<float> maxima(static_cast<std::size_t>(chunks), 0.0f);
  parallelForChunks(0, n, kGrain, [&](int64_t c, int64_t b, int64_t e) {
    float m = 0;
    for (int64_t i = b; i < e; ++i) m = std::max(m, g.samples[static_cast<std::size_t>(i)].magnitude);
    maxima[static_cast<std::size_t>(c)] = m;
  });
  float gmax = 0;
  for (float m : maxima) gmax = std::max(gmax, m);
  out.gradientMax = gmax > 0 ? gmax : 1;
  constexpr int kBins = 256;
  const ValueRange r = v.range();
  const double sx = r.width() > 0 ? kBins / r.width() : 0, sy = kBins / out.gradientMax;
  std::vector<std::vector<uint32_t>> partial(static_cast<std::size_t>(chunks));
  dispatchVoxelType(v.type(), [&](auto t) {
    using T = decltype(t);
    const T* d = v.data<T>();
    parallelForChunks(0, n, kGrain, [&](int64_t c, int64_t b, int64_t e) {
      std::vector<uint32_t> h(kBins * kBins, 0);
      for (int64_t i = b; i < e; ++i) {
        const int x = std::clamp(static_cast<int>((static_cast<double>(d[i]) - r.min) * sx), 0, kBins - 1);
        const int y = std::clamp(static_cast<int>(g.samples[static_cast<std::size_t>(i)].magnitude * sy), 0, kBins - 1);
        ++h[static_cast<std::size_t>(y * kBins + x)];
      }
      partial[static_cast<std::size_t>(c)] = std::move(h);
    });
  });
  std::vector<uint64_t> counts(kBins * kBins, 0);
  for (const auto& h : partial)
    for (std::size_t i = 0; i < counts.size(); ++i) counts[i] += h[i];
  uint64_t maxCount = 0;
  for (uint64_t c : counts) maxCount = std::max(maxCount, c);
  const double logMax = std::log1p(static_cast<double>(maxCount));
  out.histogram2D = Image8(kBins, kBins, 4);
  for (int y = 0; y < kBins; ++y)
    for (int x = 0; x < kBins; ++x) {
      const uint64_t c = counts[static_cast<std::size_t>(y * kBins + x)];
      const uint8_t level = c ? static_cast<uint8_t>(40 + 215 * std::log1p(double(c)) / logMax) : 0;
      uint8_t* px = out.histogram2D.at(x, kBins - 1 - y);
      px[0] = px[1] = px[2] = level, px[3] = 255;
    }
  return out;
}

}  // namespace

void Viewer::refreshAnalysisImages() {
  // Off the frame loop: a pass over every voxel (tens of milliseconds for 256^3).
  std::shared_ptr<const AnalysisResult> a = session_->analysisShared();
  std::shared_ptr<const Volume> v = session_->volumeShared();
  analysisImages_ = std::async(std::launch::async, [a, v] {
    AnalysisImages out = analysisImages(*v, a->gradient);
    return std::make_pair(std::move(out.histogram2D), out.gradientMax);
  });
}

}  // namespace lhvis::app
