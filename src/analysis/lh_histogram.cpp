#include "analysis/lh_histogram.hpp"

#include <algorithm>
#include <cmath>

#include "core/colormap.hpp"
#include "core/parallel.hpp"

namespace lhvis {

uint64_t LhHistogram::total() const {
  uint64_t t = 0;
  for (uint32_t c : counts) t += c;
  return t;
}

int defaultLhBins(const Volume& v) { return defaultLhBins(v.type(), v.range()); }

int defaultLhBins(VoxelType type, const ValueRange& r) {
  if (isIntegerType(type)) {
    const double levels = r.max - r.min + 1;
    if (levels <= 1024) return std::max(2, static_cast<int>(levels));
  }
  return 1024;
}

LhHistogram histogramShape(int bins, ValueRange range) {
  LhHistogram h;
  h.bins = bins;
  h.min = range.min;
  h.max = range.max > range.min ? range.max : range.min + 1;
  return h;
}

LhHistogram buildLhHistogram(const LhField& lh, bool mirrored, int bins, ValueRange range, const TaskContext& ctx,
                             const TailValue& tail) {
  LHVIS_ASSERT(bins >= 2, "bins {}", bins);
  LhHistogram h = histogramShape(bins, range);
  const auto cells = static_cast<std::size_t>(bins) * bins;
  h.counts.assign(cells, 0);
  const auto n = static_cast<int64_t>(lh.values.size());
  // A fixed number of partial histograms (not one per thread) keeps memory bounded and the result
  // independent of the thread count; integer sums are exact in any order anyway.
  constexpr int64_t kParts = 8;
  const int64_t grain = std::max<int64_t>(1, (n + kParts - 1) / kParts);
  std::vector<std::vector<uint32_t>> partial(static_cast<std::size_t>(chunkCount(0, n, grain)));
  ProgressStage progress(ctx, "histogram", static_cast<uint64_t>(n));
  const double inv = 1.0 / h.binWidth();
  parallelForChunks(0, n, grain, [&](int64_t c, int64_t b, int64_t e) {
    auto& local = partial[static_cast<std::size_t>(c)];
    local.assign(cells, 0);
    auto binOf = [&](float v) { return static_cast<std::size_t>(nearestBinClamped((v - h.min) * inv, bins)); };
    for (int64_t i = b; i < e; ++i) {
      LhSample s = mirrored ? lh.mirrored(i) : lh.values[static_cast<std::size_t>(i)];
      if (tail && s.low != s.high)
        if (const float f = tail(i); f == f) s = {f, f};
      ++local[binOf(s.high) * static_cast<std::size_t>(bins) + binOf(s.low)];
    }
    progress.advance(static_cast<uint64_t>(e - b));
  });
  for (const auto& p : partial)
    for (std::size_t i = 0; i < cells; ++i) h.counts[i] += p[i];
  progress.finish();
  return h;
}

LhHistogramPair buildLhHistograms(const LhField& lh, int bins, ValueRange range, const TaskContext& ctx,
                                  const TailValue& tail) {
  LHVIS_ASSERT(bins >= 2, "bins {}", bins);
  LhHistogramPair out{histogramShape(bins, range), histogramShape(bins, range)};
  const auto cells = static_cast<std::size_t>(bins) * bins;
  const auto n = static_cast<int64_t>(lh.values.size());
  const bool hasD2 = lh.secondDerivative.size() == lh.values.size();
  // As buildLhHistogram: a fixed number of partial histograms, integer sums.
  constexpr int64_t kParts = 8;
  const int64_t grain = std::max<int64_t>(1, (n + kParts - 1) / kParts);
  const int64_t chunks = chunkCount(0, n, grain);
  std::vector<std::vector<uint32_t>> partS(static_cast<std::size_t>(chunks)), partM(static_cast<std::size_t>(chunks));
  ProgressStage progress(ctx, "histogram", static_cast<uint64_t>(n));
  const LhBinner binOf(out.standard);
  parallelForChunks(0, n, grain, [&](int64_t c, int64_t b, int64_t e) {
    auto& ls = partS[static_cast<std::size_t>(c)];
    auto& lm = partM[static_cast<std::size_t>(c)];
    ls.assign(cells, 0);
    lm.assign(cells, 0);
    const std::size_t stride = static_cast<std::size_t>(bins);
    constexpr int64_t kStep = 1 << 16;  // progress and cancellation every 64 k voxels
    for (int64_t i0 = b; i0 < e; i0 += kStep) {
      const int64_t i1 = std::min(e, i0 + kStep);
      for (int64_t i = i0; i < i1; ++i) {
        LhSample s = lh.values[static_cast<std::size_t>(i)];
        if (tail && s.low != s.high)
          if (const float f = tail(i); f == f) s = {f, f};
        const std::size_t l = static_cast<std::size_t>(binOf(s.low)), h = static_cast<std::size_t>(binOf(s.high));
        ++ls[h * stride + l];
        // Mirrored LH (thesis 4.4.2): L and H swapped where f'' > 0.
        const bool swap = hasD2 && lh.secondDerivative[static_cast<std::size_t>(i)] > 0.0f;
        ++lm[swap ? l * stride + h : h * stride + l];
      }
      progress.advance(static_cast<uint64_t>(i1 - i0));
    }
  });
  out.standard.counts.assign(cells, 0);
  out.mirrored.counts.assign(cells, 0);
  for (int64_t c = 0; c < chunks; ++c)
    for (std::size_t i = 0; i < cells; ++i) {
      out.standard.counts[i] += partS[static_cast<std::size_t>(c)][i];
      out.mirrored.counts[i] += partM[static_cast<std::size_t>(c)][i];
    }
  progress.finish();
  return out;
}

LhHistogram downsampleHistogram(const LhHistogram& full, int size) {
  LHVIS_ASSERT(size >= 2 && size <= full.bins, "size {} for {} bins", size, full.bins);
  LhHistogram d;
  d.bins = size;
  // Centre of a downsampled bin: the mean centre of the full bins it merges (exact when size divides bins).
  const double group = static_cast<double>(full.bins) / size;
  d.min = full.center(0.5 * group - 0.5);
  d.max = full.center((size - 0.5) * group - 0.5);
  d.counts.assign(static_cast<std::size_t>(size) * size, 0);
  for (int h = 0; h < full.bins; ++h) {
    const int dh = downsampledBin(h, full.bins, size);
    for (int l = 0; l < full.bins; ++l) {
      const uint32_t c = full.at(l, h);
      if (c) d.counts[static_cast<std::size_t>(dh) * size + downsampledBin(l, full.bins, size)] += c;
    }
  }
  return d;
}

Image8 renderHistogramImage(const LhHistogram& h, const HistogramImageOptions& o) {
  // Pixels per bin: repeat small histograms, merge large ones (max of the merged counts keeps
  // sparse boundary bins visible).
  const int scale = std::max(1, o.maxPixels / h.bins);
  const int merge = std::max(1, (h.bins + o.maxPixels - 1) / o.maxPixels);
  const int cellsPerSide = (h.bins + merge - 1) / merge;
  const int side = cellsPerSide * scale;
  constexpr int kLeft = 70, kTop = 28, kRight = 16, kBottom = 44;
  const Rgb8 fg{230, 230, 230}, bg{24, 24, 28};
  Canvas c(kLeft + side + kRight, kTop + side + kBottom, bg);
  uint32_t maxCount = 1;
  for (uint32_t v : h.counts) maxCount = std::max(maxCount, v);
  const double logMax = std::log1p(static_cast<double>(maxCount));
  for (int ch = 0; ch < cellsPerSide; ++ch)
    for (int cl = 0; cl < cellsPerSide; ++cl) {
      uint32_t v = 0;
      int repL = cl * merge, repH = ch * merge;
      for (int hh = ch * merge; hh < std::min(h.bins, (ch + 1) * merge); ++hh)
        for (int ll = cl * merge; ll < std::min(h.bins, (cl + 1) * merge); ++ll)
          if (h.at(ll, hh) > v) {
            v = h.at(ll, hh);
            repL = ll;
            repH = hh;
          }
      Rgb8 col{0, 0, 0};
      if (v > 0) {
        const double t = std::log1p(static_cast<double>(v)) / logMax;
        const auto over = o.overlay ? o.overlay(repL, repH) : std::nullopt;
        if (over) {
          const double b = 0.45 + 0.55 * t;
          col = {static_cast<uint8_t>(over->r * b), static_cast<uint8_t>(over->g * b), static_cast<uint8_t>(over->b * b)};
        } else {
          col = o.colors == HistogramColors::Gray ? grayLevel(t) : viridis(t);
        }
      }
      const int x0 = kLeft + cl * scale, y0 = kTop + side - (ch + 1) * scale;
      c.fillRect(x0, y0, x0 + scale - 1, y0 + scale - 1, col);
    }
  PlotArea a;
  a.left = kLeft - 1;
  a.right = kLeft + side;
  a.top = kTop - 1;
  a.bottom = kTop + side;
  a.xmin = a.ymin = h.extent().min;
  a.xmax = a.ymax = h.extent().max;
  drawAxes(c, a, "F_L", "F_H", fg);
  if (!o.title.empty()) c.text(kLeft, 9, o.title, fg);
  return std::move(c.image());
}

}  // namespace lhvis
