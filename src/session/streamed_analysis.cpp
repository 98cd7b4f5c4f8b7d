#include "session/streamed_analysis.hpp"
#include "core/stopwatch.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <mutex>

#include <fmt/format.h>

#include "analysis/edge_width.hpp"
#include "analysis/noise.hpp"
#include "analysis/thin_layer_hints.hpp"
#include "analysis/intensity_histogram.hpp"
#include "analysis/lh_histogram.hpp"
#include "core/error.hpp"
#include "core/memory.hpp"
#include "core/parallel.hpp"
#include "io/atomic_file.hpp"
#include "io/slab_source.hpp"
#include "io/stream_writers.hpp"
#include "io/writers.hpp"
#include "session/session.hpp"
#include "session/visibility_probe.hpp"

namespace lhvis {
namespace fs = std::filesystem;

namespace {

// A scratch file in the output folder (the bins between pass 2 and pass 3), named as AtomicFile
// names its temporaries so that a killed run's one is cleaned up by the next run; removed when
// destroyed.
class ScratchFile {
 public:
  ScratchFile(const fs::path& dir, const std::string& name) {
    static std::atomic<int> counter{0};
    path_ = dir / fmt::format(".{}.tmp-{}-{}", name, static_cast<long>(::getpid()), counter++);
    const int fd = ::open(path_.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    if (fd < 0) throw InputError(path_, std::string("cannot create a scratch file: ") + std::strerror(errno));
    ::close(fd);
    file_ = openLocalFile(path_);
  }
  ~ScratchFile() {
    file_.reset();
    std::error_code ec;
    fs::remove(path_, ec);
  }
  ScratchFile(const ScratchFile&) = delete;
  ScratchFile& operator=(const ScratchFile&) = delete;

  const fs::path& path() const { return path_; }
  void resize(uint64_t bytes) {
    std::error_code ec;
    fs::resize_file(path_, bytes, ec);
    if (ec) throw InputError(path_, "cannot size a scratch file: " + ec.message());
  }
  void readAt(uint64_t offset, void* data, std::size_t bytes) { file_->readAt(offset, data, bytes); }

 private:
  fs::path path_;
  std::unique_ptr<SharedFile> file_;
};

// A volume over memory it does not own (a slab's buffer).
Volume wrap(const Geometry& whole, VoxelType type, int64_t ny, int64_t nz, std::byte* data) {
  Geometry g = whole;
  g.dims = Dims{whole.dims.x, ny, nz};
  return Volume(g, type, data, std::shared_ptr<const void>(data, [](const void*) {}));
}

}  // namespace

namespace {

// What one process of the analysis does with the slabs [slab0, slab1) of the plan.
struct Streamer {
  SlabSource& src;
  const Geometry& g;
  VoxelType type;
  const SlabPlan& plan;
  const TaskContext& ctx;
  TaskContext inner;  // the stages inside a slab: cancellation, no progress bars of their own

  Streamer(SlabSource& s, const Geometry& geometry, VoxelType t, const SlabPlan& p, const TaskContext& c)
      : src(s), g(geometry), type(t), plan(p), ctx(c), inner{nullptr, c.cancel} {}

  std::size_t sliceBytes() const { return static_cast<std::size_t>(g.dims.x * g.dims.y) * voxelSize(type); }

  // Calls f(z0, z1, volume of slices [z0, z1)) for chunks of at most `slices` slices of
  // [zBegin, zEnd), in order.
  template <class F>
  void forEachChunk(int64_t zBegin, int64_t zEnd, int64_t slices, ProgressStage& progress, F&& f) {
    UninitVector<std::byte> buffer;
    for (int64_t z0 = zBegin; z0 < zEnd; z0 += slices) {
      const int64_t z1 = std::min(zEnd, z0 + slices);
      resizeLarge(buffer, static_cast<std::size_t>(z1 - z0) * sliceBytes());
      src.read(z0, z1, buffer.data(), inner);
      const Volume v = wrap(g, type, g.dims.y, z1 - z0, buffer.data());
      f(z0, z1, v);
      progress.advance(static_cast<uint64_t>(z1 - z0));
    }
  }
};

}  // namespace

namespace {

// Level K of the pyramid, made from the slices as they pass: each output slice sums 2^K input
// slices (blocks at the far faces hold fewer), in a fixed order, so any split into slabs or ranks
// gives the same voxels. Written raw at its offsets (every rank its own slices).
class PyramidLevel {
 public:
  PyramidLevel(const Geometry& g, VoxelType type, int level) : g_(g), type_(type), f_(int64_t{1} << level) {
    dims_ = pyramidLevels(g.dims).at(static_cast<std::size_t>(level - 1));
    sum_.assign(static_cast<std::size_t>(dims_.x * dims_.y), 0.0);
  }
  const Dims& dims() const { return dims_; }
  // Adds slices [z0, z1) of the volume (v holds them); writes each completed output slice.
  void add(int64_t z0, const Volume& v, SharedFile& file, uint64_t headerBytes) {
    const Dims& d = g_.dims;
    dispatchVoxelType(type_, [&](auto t) {
      using T = decltype(t);
      const T* p = v.data<T>();
      for (int64_t z = z0; z < z0 + v.dims().z; ++z) {
        const T* slice = p + (z - z0) * d.x * d.y;
        parallelFor(0, dims_.y, 1, [&](int64_t yb, int64_t ye) {
          for (int64_t oy = yb; oy < ye; ++oy)
            for (int64_t y = oy * f_; y < std::min(d.y, (oy + 1) * f_); ++y)
              for (int64_t x = 0; x < d.x; ++x) sum_[static_cast<std::size_t>(oy * dims_.x + x / f_)] += static_cast<double>(slice[y * d.x + x]);
        });
        const int64_t oz = z / f_;
        if (z == std::min(d.z, (oz + 1) * f_) - 1) flush<T>(oz, file, headerBytes);
      }
    });
  }

 private:
  template <class T>
  void flush(int64_t oz, SharedFile& file, uint64_t headerBytes) {
    const Dims& d = g_.dims;
    const int64_t nz = std::min(d.z, (oz + 1) * f_) - oz * f_;
    std::vector<T> out(sum_.size());
    for (int64_t oy = 0; oy < dims_.y; ++oy) {
      const int64_t ny = std::min(d.y, (oy + 1) * f_) - oy * f_;
      for (int64_t ox = 0; ox < dims_.x; ++ox) {
        const int64_t nx = std::min(d.x, (ox + 1) * f_) - ox * f_;
        const double mean = sum_[static_cast<std::size_t>(oy * dims_.x + ox)] / static_cast<double>(nx * ny * nz);
        if constexpr (std::is_floating_point_v<T>) out[static_cast<std::size_t>(oy * dims_.x + ox)] = static_cast<T>(mean);
        else out[static_cast<std::size_t>(oy * dims_.x + ox)] = static_cast<T>(std::round(mean));
      }
    }
    file.writeAt(headerBytes + static_cast<uint64_t>(oz) * out.size() * sizeof(T), out.data(), out.size() * sizeof(T));
    std::fill(sum_.begin(), sum_.end(), 0.0);
  }

  Geometry g_;
  VoxelType type_;
  int64_t f_;
  Dims dims_;
  std::vector<double> sum_;
};

}  // namespace

namespace {

// One analysis in slabs. With the thin-layer hints on (and no thin layer given) it stops after
// mean shift where the clusters point at a layer, with the layers and their notes in the summary
// (hintLayers, hintNotes) and no classification files or report written: analyzeStreamed runs
// it again with them. hintNotes: the notes of such a first run, for the report.
StreamedAnalysisSummary analyzeOnce(SlabSource& src, const std::string& inputPath, const std::string& format,
                                    const AnalysisOptions& options, const ClassificationOptions& co,
                                    const AnalysisOutputs& outputs, const fs::path& dir, const StreamingOptions& so,
                                    const TaskContext& ctx, Ranks& ranks, const std::vector<std::string>& hintNotes) {
  validate(options);
  validate(co);
  if (auto problem = streamingProblem(co)) throw OptionError("ClassificationOptions.splitConnected", *problem);
  const bool many = ranks.size() > 1, root = ranks.rank() == 0;
  if (many && outputs.fieldEncoding == NrrdEncoding::Gzip &&
      (outputs.has(AnalysisOutput::Lh) || outputs.has(AnalysisOutput::GradientMagnitude)))
    throw OptionError("AnalysisOutputs.fieldEncoding", "gzip fields are one stream in file order: with several ranks write them raw");
  const Geometry& g = src.geometry();
  const VoxelType type = src.type();
  const Dims& d = g.dims;
  StreamedAnalysisSummary sum;
  sum.plan = planSlabs(g, type, options, outputs, so);
  const SlabPlan& plan = sum.plan;
  Streamer st(src, g, type, plan, ctx);
  const std::string name = fs::path(inputPath).filename().string();
  // This rank's slabs: a contiguous run, so that each reads its part of the file in order.
  auto firstSlabOf = [&](int rank) { return plan.slabs * rank / ranks.size(); };
  const int64_t slab0 = firstSlabOf(ranks.rank()), slab1 = firstSlabOf(ranks.rank() + 1);
  const int64_t zBegin = std::min(d.z, slab0 * plan.slabSlices), zEnd = std::min(d.z, slab1 * plan.slabSlices);
  // Runs step on every rank and agrees on the outcome: with one process the step's own exception
  // passes; with several, every rank throws the first failed rank's error (no rank waits forever
  // in a collective another rank never reaches).
  auto together = [&](const auto& step) {
    if (!many) {
      step();
      return;
    }
    std::string error;
    try {
      step();
    } catch (const std::exception& e) {
      error = e.what();
    }
    if (auto failed = ranks.agree(error)) throw InputError(fmt::format("rank {}", failed->first), failed->second);
  };

  // ---- the pyramid's files (rank 0 creates them; every rank writes its slices) ----
  Stopwatch total;
  int pyramidTop = 0;  // levels 1..pyramidTop
  if (so.pyramid) {
    pyramidTop = static_cast<int>(pyramidLevels(d).size());
    // Blocks of 2^K slices must not straddle two ranks.
    for (int r = 0; r < ranks.size(); ++r) {
      const int64_t start = std::min(d.z, firstSlabOf(r) * plan.slabSlices);
      while (pyramidTop > 0 && start % (int64_t{1} << pyramidTop) != 0 && start != d.z) --pyramidTop;
    }
    if (pyramidTop == 0)
      sum.notes.push_back("no pyramid: the ranks' slabs do not start at multiples of 2 slices");
  }
  std::vector<std::unique_ptr<StreamedNrrdWriter>> pyramidFiles;
  std::vector<std::unique_ptr<SharedFile>> pyramidShared;
  std::vector<PyramidLevel> pyramid;
  std::vector<uint64_t> pyramidHeader;
  auto pyramidArray = [&](int k) {
    NrrdArray a = nrrdArrayOf(pyramidGeometry(g, k), type, nullptr);
    a.content = fmt::format("level {} (1/{}) of the pyramid of {}", k, 1 << k, name);
    return a;
  };
  {
    std::string paths;
    together([&] {
      if (!root || pyramidTop == 0) return;
      removeAnalysisReport(dir);
      std::error_code ec;
      fs::remove_all(dir / "pyramid", ec);
      fs::create_directories(dir / "pyramid", ec);
      if (ec) throw InputError(dir / "pyramid", "cannot be created: " + ec.message());
      for (int k = 1; k <= pyramidTop; ++k) {
        pyramidFiles.push_back(std::make_unique<StreamedNrrdWriter>(pyramidFile(dir, k), pyramidArray(k), NrrdEncoding::Raw));
        paths += pyramidFiles.back()->temporaryPath().string() + "\n";
      }
    });
    ranks.broadcast(paths);
    together([&] {
      int k = 1;
      for (std::size_t a = 0, b; (b = paths.find('\n', a)) != std::string::npos; a = b + 1, ++k) {
        pyramidShared.push_back(ranks.open(paths.substr(a, b - a)));
        pyramid.emplace_back(g, type, k);
        pyramidHeader.push_back(nrrdHeaderText(pyramidArray(k), NrrdEncoding::Raw).size());
      }
    });
  }

  // ---- pass 1: the value range (and the pyramid), then the robust range's intensity histogram ----
  {
    Stopwatch sw;
    const bool robust = options.histogramPercentile > 0;
    ProgressStage progress(ctx, "range", static_cast<uint64_t>(zEnd - zBegin) * (robust ? 2 : 1));
    std::vector<double> lo{std::numeric_limits<double>::infinity()}, hi{-std::numeric_limits<double>::infinity()};
    together([&] {
      st.forEachChunk(zBegin, zEnd, plan.slabSlices, progress, [&](int64_t z0, int64_t, const Volume& v) {
        const ValueRange r = v.range();
        lo[0] = std::min(lo[0], r.min), hi[0] = std::max(hi[0], r.max);
        for (std::size_t k = 0; k < pyramid.size(); ++k) pyramid[k].add(z0, v, *pyramidShared[k], pyramidHeader[k]);
      });
    });
    pyramidShared.clear();  // collective close; committed with the other outputs at the end
    ranks.minimum(lo);
    ranks.maximum(hi);
    const ValueRange r{lo[0], hi[0]};
    sum.range = r;
    if (auto problem = valueScaleProblem(r, g)) throw InputError(inputPath, *problem);
    sum.histogramRange = r;
    if (robust && r.max > r.min) {
      std::vector<uint64_t> counts(kRobustRangeBins, 0);
      together([&] {
        st.forEachChunk(zBegin, zEnd, plan.slabSlices, progress, [&](int64_t, int64_t, const Volume& v) {
          addIntensityCounts(v, r, counts);
        });
      });
      ranks.sum(counts, true);
      sum.histogramRange = robustHistogramRange(r, counts, options.histogramPercentile);
    }
    progress.finish();
    sum.timings["range"] = sw.seconds();
    sum.peakResidentMiB["range"] = peakResidentMiB();
  }
  const ValueRange& range = sum.histogramRange;
  LhOptions lhTrace = options.lh;
  // Every slab's tracer takes its thresholds from the whole volume's range (lhOptionsFor's rule:
  // the robust width where it narrowed the range), never from its own voxels.
  if (lhTrace.thresholdRange <= 0)
    lhTrace.thresholdRange = range.width() < sum.range.width() ? range.width() : sum.range.width();
  // A thin layer's missing sides (lhOptionsFor's rule): from the whole volume's histogram range.
  lhTrace.thinLayers = resolveThinLayers(std::move(lhTrace.thinLayers), range.width());
  // The matched kernel (lhOptionsFor's matchedKernel): every rank measures the same central block
  // of slices, read apart from the slabs, so that the kernel is the in-core analysis' one.
  // The noise for the tails' threshold (lhOptionsFor's noiseTailThreshold) on the same block.
  // The kernel from the point spread (lhOptionsFor's applyKernelFromSpread) on the same block too.
  const bool wantNoise = options.tailFromNoise && lhTrace.tails();
  const bool wantSpread = wantsKernelFromSpread(options, lhTrace, g.spacing);
  NoiseEstimate noise;
  std::optional<PointSpread> pointSpread;
  if (needsEdgeWidths(lhTrace.derivatives, g.spacing) || wantNoise || wantSpread) {
    // Slice by slice, keeping the central columns the measurement looks at (a few MiB, whatever
    // the slices' size), so that the block never takes more than one slice of the memory limit.
    const auto [b0, b1] = edgeWidthBlock(d);
    const EdgeColumns cols = edgeWidthColumns(d);
    const std::size_t tb = voxelSize(type);
    UninitVector<std::byte> slice, block;
    resizeLarge(slice, st.sliceBytes());
    resizeLarge(block, static_cast<std::size_t>((b1 - b0) * cols.ny * cols.nx) * tb);
    for (int64_t z = b0; z < b1; ++z) {
      src.read(z, z + 1, slice.data(), st.inner);
      for (int64_t y = 0; y < cols.ny; ++y)
        std::memcpy(block.data() + static_cast<std::size_t>(((z - b0) * cols.ny + y) * cols.nx) * tb,
                    slice.data() + static_cast<std::size_t>((cols.y0 + y) * d.x + cols.x0) * tb,
                    static_cast<std::size_t>(cols.nx) * tb);
    }
    Geometry bg = g;
    bg.dims = Dims{cols.nx, cols.ny, b1 - b0};
    const Volume v(bg, type, block.data(), std::shared_ptr<const void>(block.data(), [](const void*) {}));
    if (needsEdgeWidths(lhTrace.derivatives, g.spacing)) {
      const double requested = lhTrace.tailRelativeThreshold;
      applyMatchedKernel(options, measureEdgeWidths(v, 0, b1 - b0), g.spacing, lhTrace);
      if (std::string note = matchedKernelNote(lhTrace.derivatives, g.spacing); !note.empty()) sum.notes.push_back(note);
      if (std::string note = matchedTailNote(lhTrace, requested); !note.empty()) sum.notes.push_back(note);
    }
    if (wantSpread) {
      const PointSpread spread = analysisPointSpread(v, options, lhTrace);
      const LhOptions requested = lhTrace;
      applyKernelFromSpread(spread, lhTrace);
      if (std::string note = kernelFromSpreadNote(spread, requested, lhTrace); !note.empty()) sum.notes.push_back(note);
      pointSpread = spread;
    }
    if (wantNoise) {
      noise = estimateNoise(v, 0, b1 - b0);
      const double requested = lhTrace.tailGradientThreshold;
      lhTrace.tailGradientThreshold = noiseTailThreshold(lhTrace, noise, lhTrace.thresholdRange, g.spacing);
      if (std::string note = noiseTailNote(lhTrace.tailGradientThreshold, requested, noise); !note.empty())
        sum.notes.push_back(note);
    }
  }
  const int bins = options.lhBins > 0 ? options.lhBins : defaultLhBins(type, sum.range);
  const LhHistogram shape = histogramShape(bins, range);  // the labels' bins
  const int side = std::min(co.histogramSize, bins);  // classifyHistogram's clustered size
  // The thin-layer hints' edge widths, counted per clustered cell (edgeWidthsFromCellCounts), as
  // the in-core analysis counts them per cluster: the same medians.
  const bool hinting = options.thinLayerHints && options.lh.thinLayers.empty();
  const double widthUnit = edgeWidthUnit(g.spacing);
  std::vector<uint64_t> widthCounts(hinting ? static_cast<std::size_t>(side) * side * kWidthRow : 0, 0);
  const LhBinner binOf(shape);
  const bool writeLh = outputs.has(AnalysisOutput::Lh), writeGm = outputs.has(AnalysisOutput::GradientMagnitude);
  const bool gzipFields = outputs.fieldEncoding == NrrdEncoding::Gzip;
  const uint64_t voxels = static_cast<uint64_t>(d.count());

  // ---- the output files: created by rank 0, written by every rank at its offsets ----
  FileTimings files;
  std::unique_ptr<StreamedNrrdWriter> lhFile, gmFile;
  std::unique_ptr<ScratchFile> binScratch, labelScratch;
  std::string paths;  // the temporaries, for the other ranks
  together([&] {
    if (!root) return;
    removeAnalysisReport(dir);
    removeUnselectedOutputs(dir, outputs);
    if (writeLh) lhFile = std::make_unique<StreamedNrrdWriter>(dir / "lh.nrrd", lhNrrdArray(g, nullptr, name), outputs.fieldEncoding);
    if (writeGm)
      gmFile = std::make_unique<StreamedNrrdWriter>(dir / "gradient_magnitude.nrrd", gradientMagnitudeNrrdArray(g, nullptr, 0, name),
                                                    outputs.fieldEncoding);
    binScratch = std::make_unique<ScratchFile>(dir, "lhvis-bins");
    binScratch->resize(voxels * sizeof(uint16_t));
    // The holders apart (ClassificationOptions::holdersApart) need the whole label map at the end:
    // the labels go through a scratch file then, as with several ranks.
    if ((many && outputs.has(AnalysisOutput::Labels)) || (co.holdersApart && !co.splitConnected && outputs.needsLabels())) {
      labelScratch = std::make_unique<ScratchFile>(dir, "lhvis-labels");
      labelScratch->resize(voxels * sizeof(uint16_t));
    }
    paths = binScratch->path().string() + "\n" + (labelScratch ? labelScratch->path().string() : "") + "\n" +
            (lhFile && !gzipFields ? lhFile->temporaryPath().string() : "") + "\n" +
            (gmFile && !gzipFields ? gmFile->temporaryPath().string() : "") + "\n";
  });
  ranks.broadcast(paths);
  std::vector<std::string> path;
  for (std::size_t a = 0, b; (b = paths.find('\n', a)) != std::string::npos; a = b + 1) path.push_back(paths.substr(a, b - a));
  const uint64_t lhHeader = nrrdHeaderText(lhNrrdArray(g, nullptr, name), NrrdEncoding::Raw).size();
  const uint64_t gmHeader = nrrdHeaderText(gradientMagnitudeNrrdArray(g, nullptr, 0, name), NrrdEncoding::Raw).size();
  std::unique_ptr<SharedFile> binShared, labelShared, lhShared, gmShared;
  together([&] {
    binShared = ranks.open(path.at(0));
    if (!path.at(1).empty()) labelShared = ranks.open(path.at(1));
    if (!path.at(2).empty()) lhShared = ranks.open(path.at(2));
    if (!path.at(3).empty()) gmShared = ranks.open(path.at(3));
  });

  // ---- pass 2: derivatives, LH values, histograms, bins ----
  const double despikeAt = despikeThreshold(options, lhTrace);
  std::vector<uint64_t> spikes{0};
  const std::size_t cells = static_cast<std::size_t>(bins) * bins;
  std::vector<uint64_t> standard(cells, 0), mirrored(cells, 0);
  ProbeSamples probe = emptyProbeSamples(d);
  {
    Stopwatch sw;
    const int64_t nx = d.x, ny = d.y;
    const std::size_t tb = voxelSize(type);
    ProgressStage progress(ctx, "lh", static_cast<uint64_t>((slab1 - slab0) * plan.bands));
    together([&] {
    UninitVector<std::byte> window, band, clean;
    int64_t bufZ0 = 0, bufZ1 = 0;  // the slices window holds
    // Every band's arrays reuse the last band's memory (fresh pages cost more than the copies).
    GradientField grad;
    FloatField d2w;
    LhField core;
    UninitVector<float> gm;
    UninitVector<uint16_t> clustered;
    UninitVector<LhSample> slabLh;
    UninitVector<float> slabGm;
    for (int64_t s = slab0; s < slab1; ++s) {
      const int64_t z0 = s * plan.slabSlices, z1 = std::min(d.z, z0 + plan.slabSlices);
      const int64_t wz0 = std::max<int64_t>(0, z0 - plan.haloSlices), wz1 = std::min(d.z, z1 + plan.haloSlices);
      // Slide the window: keep the slices both slabs need, read the new ones (each slice once).
      {
        const std::size_t slice = static_cast<std::size_t>(nx * ny) * tb;
        if (window.empty()) resizeLarge(window, static_cast<std::size_t>(std::min(d.z, plan.slabSlices + 2 * plan.haloSlices)) * slice);
        const int64_t keep0 = std::max(wz0, bufZ0), keep1 = std::min(wz1, bufZ1);
        if (keep1 > keep0 && keep0 > bufZ0)
          std::memmove(window.data(), window.data() + static_cast<std::size_t>(keep0 - bufZ0) * slice,
                       static_cast<std::size_t>(keep1 - keep0) * slice);
        const int64_t have = keep1 > keep0 ? keep1 - wz0 : 0;
        if (wz0 + have < wz1)
          src.read(wz0 + have, wz1, window.data() + static_cast<std::size_t>(have) * slice, st.inner);
        bufZ0 = wz0, bufZ1 = wz1;
      }
      const int64_t slabVoxels = nx * ny * (z1 - z0);
      if (writeLh && gzipFields) resizeLarge(slabLh, static_cast<std::size_t>(slabVoxels));
      if (writeGm && gzipFields) resizeLarge(slabGm, static_cast<std::size_t>(slabVoxels));
      for (int64_t b = 0; b < plan.bands; ++b) {
        const int64_t y0 = b * plan.bandRows, y1 = std::min(ny, y0 + plan.bandRows);
        const int64_t wy0 = plan.bands == 1 ? 0 : std::max<int64_t>(0, y0 - plan.haloRows);
        const int64_t wy1 = plan.bands == 1 ? ny : std::min(ny, y1 + plan.haloRows);
        const int64_t wny = wy1 - wy0, wnz = wz1 - wz0;
        std::byte* voxelsOf = window.data();
        std::byte* asRead = voxelsOf;  // the band's voxels before the despike (the hints' values)
        if (plan.bands > 1) {
          // The band's rows of every window slice, packed.
          resizeLarge(band, static_cast<std::size_t>(nx * wny * wnz) * tb);
          const std::size_t rowBytes = static_cast<std::size_t>(nx * wny) * tb;
          parallelFor(0, wnz, 1, [&](int64_t zb, int64_t ze) {
            for (int64_t z = zb; z < ze; ++z)
              std::memcpy(band.data() + static_cast<std::size_t>(z) * rowBytes,
                          window.data() + (static_cast<std::size_t>(z * ny + wy0) * static_cast<std::size_t>(nx)) * tb, rowBytes);
          });
          voxelsOf = band.data();
          asRead = voxelsOf;
        }
        if (despikeAt > 0) {
          // The window's voxels whose neighbourhood it holds, despiked as the in-core analysis
          // despikes them; the outermost halo layer (not known here) is needed by no core voxel.
          resizeLarge(clean, static_cast<std::size_t>(nx * wny * wnz) * tb);
          spikes[0] += static_cast<uint64_t>(
              despikeWindow(wrap(g, type, wny, wnz, voxelsOf), despikeAt, clean.data(), d, wy0, wz0, y0, y1, z0, z1));
          voxelsOf = clean.data();
        }
        const Volume v = wrap(g, type, wny, wnz, voxelsOf);
        computeGradient(v, lhTrace.derivatives, grad, st.inner);
        secondDirectionalDerivative(v, grad, lhTrace.secondDerivative, lhTrace.derivatives, d2w, st.inner);
        const LhTracer tracer(v, grad, lhTrace, LhWindow{d, wy0, wz0}, st.inner);
        const int64_t cy = y1 - y0, cz = z1 - z0, coreVoxels = nx * cy * cz;
        core.dims = Dims{nx, cy, cz};
        resizeLarge(core.values, static_cast<std::size_t>(coreVoxels));
        resizeLarge(core.secondDerivative, static_cast<std::size_t>(coreVoxels));
        tracer.traceBox(y0, y1, z0, z1, core.values.data(), st.inner);
        if (writeGm) resizeLarge(gm, static_cast<std::size_t>(coreVoxels));
        // Window index of core voxel (0, y, z) (whole-grid y, z).
        auto windowIndex = [&](int64_t y, int64_t z) { return ((z - wz0) * wny + (y - wy0)) * nx; };
        parallelFor(0, cz * cy, 1, [&](int64_t rb, int64_t re) {
          for (int64_t r = rb; r < re; ++r) {
            const int64_t y = y0 + r % cy, z = z0 + r / cy;
            const int64_t from = windowIndex(y, z), to = r * nx;
            std::memcpy(core.secondDerivative.data() + to, d2w.data() + from, static_cast<std::size_t>(nx) * sizeof(float));
            if (writeGm)
              for (int64_t x = 0; x < nx; ++x) gm[static_cast<std::size_t>(to + x)] = grad.samples[static_cast<std::size_t>(from + x)].magnitude;
          }
        });
        // The balanced visibility's samples (session/visibility_probe.hpp) among the core voxels.
        addProbeSamples(probe, y0, y1, z0, z1, [&](int64_t x, int64_t y, int64_t z, LhSample& lv, bool& positive, float& m) {
          const auto ci = static_cast<std::size_t>(((z - z0) * cy + (y - y0)) * nx + x);
          lv = core.values[ci];
          positive = core.secondDerivative[ci] > 0.0f;
          m = grad.samples[static_cast<std::size_t>(windowIndex(y, z) + x)].magnitude;
        });
        // Histograms of the core voxels, summed into the whole volume's; the faint tails counted as
        // homogeneous (tailValue), as in core.
        const TailValue windowTail = tailValue(v, grad, lhTrace);
        TailValue coreTail;
        if (windowTail)
          coreTail = [&](int64_t i) {
            const int64_t x = i % nx, r = i / nx;
            return windowTail(windowIndex(y0 + r % cy, z0 + r / cy) + x);
          };
        const LhHistogramPair pair = buildLhHistograms(core, bins, range, st.inner, coreTail);
        for (std::size_t c = 0; c < cells; ++c) {
          standard[c] += pair.standard.counts[c];
          mirrored[c] += pair.mirrored.counts[c];
        }
        // Each voxel's clustered bin (labelVoxels' rule), for the labels of pass 3.
        resizeLarge(clustered, static_cast<std::size_t>(coreVoxels));
        parallelFor(0, coreVoxels, 1 << 16, [&](int64_t i0, int64_t i1) {
          for (int64_t i = i0; i < i1; ++i) {
            const LhSample sm = core.values[static_cast<std::size_t>(i)];
            int l = binOf(sm.low), h = binOf(sm.high);
            if (co.mirrored && core.secondDerivative[static_cast<std::size_t>(i)] > 0.0f) std::swap(l, h);
            clustered[static_cast<std::size_t>(i)] =
                static_cast<uint16_t>(downsampledBin(h, bins, side) * side + downsampledBin(l, bins, side));
          }
        });
        if (hinting)
          dispatchVoxelType(type, [&](auto tag) {
            using T = decltype(tag);
            const T* read = reinterpret_cast<const T*>(asRead);
            // Each block's samples are counted once it is done, under one lock (no contended
            // atomics: most samples fall in a few cells).
            std::mutex counting;
            parallelFor(0, cz * cy, 16, [&](int64_t rb, int64_t re) {
              std::vector<uint32_t> at;
              for (int64_t r = rb; r < re; ++r) {
                const int64_t row = windowIndex(y0 + r % cy, z0 + r / cy);
                for (int64_t x = 0, i = r * nx; x < nx; ++x, ++i) {
                  const LhSample sm = core.values[static_cast<std::size_t>(i)];
                  if (!(sm.high > sm.low)) continue;  // a material's voxel: no sample
                  const int level = edgeWidthLevel(static_cast<double>(read[row + x]), sm,
                                                   grad.samples[static_cast<std::size_t>(row + x)].magnitude, widthUnit);
                  if (level > 0) at.push_back(static_cast<uint32_t>(clustered[static_cast<std::size_t>(i)] * kWidthRow + static_cast<std::size_t>(level)));
                }
              }
              std::lock_guard lock(counting);
              for (uint32_t k : at) ++widthCounts[k];
            });
          });
        // Rows of the band go to their places: whole-volume voxel (0, y, z) is at (z ny + y) nx.
        for (int64_t z = z0; z < z1; ++z) {
          const int64_t from = (z - z0) * cy * nx, n = cy * nx;
          const auto at = static_cast<uint64_t>((z * ny + y0) * nx);
          binShared->writeAt(at * sizeof(uint16_t), clustered.data() + from, static_cast<std::size_t>(n) * sizeof(uint16_t));
          if (writeLh) {
            if (gzipFields)
              std::memcpy(slabLh.data() + ((z - z0) * ny + y0) * nx, core.values.data() + from, static_cast<std::size_t>(n) * sizeof(LhSample));
            else
              lhShared->writeAt(lhHeader + at * sizeof(LhSample), core.values.data() + from, static_cast<std::size_t>(n) * sizeof(LhSample));
          }
          if (writeGm) {
            if (gzipFields)
              std::memcpy(slabGm.data() + ((z - z0) * ny + y0) * nx, gm.data() + from, static_cast<std::size_t>(n) * sizeof(float));
            else
              gmShared->writeAt(gmHeader + at * sizeof(float), gm.data() + from, static_cast<std::size_t>(n) * sizeof(float));
          }
        }
        progress.advance(1);
      }
      if (writeLh && gzipFields) lhFile->append(slabLh.data(), static_cast<std::size_t>(slabVoxels) * sizeof(LhSample));
      if (writeGm && gzipFields) gmFile->append(slabGm.data(), static_cast<std::size_t>(slabVoxels) * sizeof(float));
    }
    progress.finish();
    });
    lhShared.reset();  // collective close
    gmShared.reset();
    together([&] {
      if (!root) return;
      Stopwatch w;
      if (lhFile) {
        if (!gzipFields) lhFile->markWrittenElsewhere(0, lhFile->payloadBytes());
        lhFile->commit();
        files["lh.nrrd"] = w.seconds();
      }
      Stopwatch w2;
      if (gmFile) {
        if (!gzipFields) gmFile->markWrittenElsewhere(0, gmFile->payloadBytes());
        gmFile->commit();
        files["gradient_magnitude.nrrd"] = w2.seconds();
      }
    });
    sum.timings["lh"] = sw.seconds();
    sum.peakResidentMiB["lh"] = peakResidentMiB();
  }

  // ---- the histograms on rank 0, mean shift once there, its clusters to every rank ----
  ranks.sum(standard, false);
  ranks.sum(mirrored, false);
  ranks.sum(spikes, true);
  if (co.visibilityExponent > 0) gatherProbeSamples(probe, ranks);
  AnalysisResult r;
  r.derivatives = lhTrace.derivatives;
  r.tailThreshold = lhTrace.tails() ? lhTrace.tailGradientThreshold : 0;
  r.noise = noise;
  r.pointSpread = pointSpread;
  r.tailRelativeApplied = lhTrace.tailRelativeThreshold;
  r.spikes = static_cast<int64_t>(spikes[0]);
  if (r.spikes > 0) sum.notes.push_back(despikeNote(r.spikes, options.despike));
  Classification c;
  std::vector<int32_t> binCluster;
  together([&] {
    if (!root) return;
    for (auto [h, counts] : {std::pair{&r.histogram, &standard}, std::pair{&r.mirroredHistogram, &mirrored}}) {
      *h = shape;
      h->counts.resize(cells);
      for (std::size_t k = 0; k < cells; ++k) {
        const uint64_t n = (*counts)[k];
        if (n > UINT32_MAX) ++sum.saturatedBins;
        h->counts[k] = static_cast<uint32_t>(std::min<uint64_t>(n, UINT32_MAX));
      }
    }
    if (sum.saturatedBins > 0)
      sum.notes.push_back(fmt::format("{} histogram bins hold more than 2^32 - 1 voxels and were clamped to that count",
                                      sum.saturatedBins));
    Stopwatch msw;
    c = classifyHistogram(fullHistogram(r, co.mirrored), range.width(), co);
    sum.timings["mean_shift"] = msw.seconds();
    if (std::string note = recoveredBoundariesNote(c); !note.empty()) sum.notes.push_back(note);
    LHVIS_ASSERT(c.histogram.bins == side, "clustered side {} vs {}", c.histogram.bins, side);
    binCluster = c.voxelCluster;
    binCluster.push_back(static_cast<int32_t>(c.clusters.size()));  // the number of clusters, last
  });
  ranks.broadcast(binCluster);
  const auto clusterCount = static_cast<std::size_t>(binCluster.back());
  binCluster.pop_back();
  if (hinting) {
    // The thin-layer hints (Session::applyThinLayerHints' rule), where a boundary could give one:
    // the width counts summed on rank 0, the hints' layers and notes sent to every rank.
    std::vector<int32_t> candidates{root ? static_cast<int32_t>(thinLayerCandidates(c).size()) : 0};
    ranks.broadcast(candidates);
    if (candidates[0] > 0) {
      ranks.sum(widthCounts, false);
      std::string found;
      together([&] {
        if (!root) return;
        nlohmann::json j = nlohmann::json::array();
        for (const ThinLayerHint& h : thinLayerHints(c, edgeWidthsFromCellCounts(c, widthCounts, widthUnit)))
          j.push_back({{"layer", toString(h.layer)}, {"note", appliedThinLayerNote(c, h)}});
        found = j.dump();
      });
      ranks.broadcast(found);
      for (const auto& h : nlohmann::json::parse(found)) {
        sum.hintLayers.push_back(*parseThinLayer(h.at("layer").get<std::string>()));
        sum.hintNotes.push_back(h.at("note").get<std::string>());
      }
      if (!sum.hintLayers.empty()) {
        sum.timings["total"] = total.seconds();
        return sum;
      }
    }
  }

  // ---- pass 3: labels where the slabs are, their counts and extents combined ----
  std::optional<StreamedNrrdWriter> labelsFile;  // its header, with the labels' segments, at commit
  std::vector<LabelInfo> stats(clusterCount);
  for (std::size_t k = 0; k < clusterCount; ++k) stats[k].label = static_cast<uint16_t>(k + 1);
  if (outputs.needsLabels()) {
    Stopwatch sw;
    together([&] {
      if (root && outputs.has(AnalysisOutput::Labels))
        labelsFile.emplace(dir / "labels.nrrd", labelsNrrdArray(g, {}, nullptr, name), NrrdEncoding::Gzip);
      const int64_t slices = std::max<int64_t>(1, std::min<int64_t>(d.z, (int64_t{64} << 20) / std::max<int64_t>(1, d.x * d.y)));
      ProgressStage progress(ctx, "labels", static_cast<uint64_t>(zEnd - zBegin));
      UninitVector<uint16_t> chunk;
      for (int64_t z0 = zBegin; z0 < zEnd; z0 += slices) {
        const int64_t z1 = std::min(zEnd, z0 + slices), n = d.x * d.y * (z1 - z0);
        const uint64_t at = static_cast<uint64_t>(d.x * d.y * z0) * sizeof(uint16_t);
        resizeLarge(chunk, static_cast<std::size_t>(n));
        binShared->readAt(at, chunk.data(), static_cast<std::size_t>(n) * sizeof(uint16_t));
        parallelFor(0, n, 1 << 16, [&](int64_t i0, int64_t i1) {
          for (int64_t i = i0; i < i1; ++i)
            chunk[static_cast<std::size_t>(i)] = static_cast<uint16_t>(binCluster[chunk[static_cast<std::size_t>(i)]] + 1);
        });
        addLabelStats(chunk.data(), d, z0, z1, stats);
        if (labelShared) labelShared->writeAt(at, chunk.data(), static_cast<std::size_t>(n) * sizeof(uint16_t));
        else if (labelsFile) labelsFile->append(chunk.data(), static_cast<std::size_t>(n) * sizeof(uint16_t));
        progress.advance(static_cast<uint64_t>(z1 - z0));
      }
      progress.finish();
    });
    labelShared.reset();
    binShared.reset();
    // Counts add up; an extent is the smallest and largest of the ranks' (a rank without voxels of
    // a label has none to give).
    std::vector<uint64_t> counts(clusterCount);
    std::vector<double> lows(3 * clusterCount, std::numeric_limits<double>::infinity()),
        highs(3 * clusterCount, -std::numeric_limits<double>::infinity());
    for (std::size_t k = 0; k < clusterCount; ++k) {
      counts[k] = static_cast<uint64_t>(stats[k].voxels);
      if (stats[k].voxels == 0) continue;
      for (int a = 0; a < 3; ++a) {
        lows[3 * k + a] = static_cast<double>(stats[k].extent[2 * a]);
        highs[3 * k + a] = static_cast<double>(stats[k].extent[2 * a + 1]);
      }
    }
    ranks.sum(counts, false);
    ranks.minimum(lows);
    ranks.maximum(highs);
    together([&] {
      if (!root) return;
      c.labelInfo = clusterLabelInfo(c);
      for (std::size_t k = 0; k < clusterCount; ++k) {
        LabelInfo& li = c.labelInfo[k];
        li.voxels = static_cast<int64_t>(counts[k]);
        if (li.voxels == 0) continue;
        for (int a = 0; a < 3; ++a) {
          li.extent[2 * a] = static_cast<int64_t>(lows[3 * k + a]);
          li.extent[2 * a + 1] = static_cast<int64_t>(highs[3 * k + a]);
        }
      }
      c.labelled = true;
      bool labelsWritten = false;
      if (labelScratch && co.holdersApart && !co.splitConnected && mayHaveHolders(c, d, c.labelInfo)) {
        // The holders apart, on the whole label map (labelVoxels' rule, so the in-core labels): it
        // and the objects' labels take about 4 bytes a voxel.
        const uint64_t need = 4 * voxels;
        if (so.memoryLimit > 0 && need > so.memoryLimit) {
          sum.notes.push_back(fmt::format("holders apart skipped: the whole label map needs {} MiB, more than the memory "
                                          "limit (labels are one per cluster)",
                                          need >> 20));
        } else {
          UninitVector<uint16_t> all;
          resizeLarge(all, static_cast<std::size_t>(voxels));
          labelScratch->readAt(0, all.data(), static_cast<std::size_t>(voxels) * sizeof(uint16_t));
          c.holdersApart = separateHolders(c, d, std::span<uint16_t>(all.data(), all.size()), c.labelInfo, ctx);
          if (labelsFile) {
            constexpr std::size_t kChunk = std::size_t{4} << 20;
            for (std::size_t at = 0; at < all.size(); at += kChunk)
              labelsFile->append(all.data() + at, std::min(kChunk, all.size() - at) * sizeof(uint16_t));
            labelsWritten = true;
          }
        }
      }
      if (labelScratch && labelsFile && !labelsWritten) {
        // Every rank's labels are in the scratch file: one gzip stream in file order.
        UninitVector<uint16_t> chunk(static_cast<std::size_t>(4) << 20);
        for (uint64_t at = 0; at < voxels; at += chunk.size()) {
          const std::size_t n = static_cast<std::size_t>(std::min<uint64_t>(chunk.size(), voxels - at));
          labelScratch->readAt(at * sizeof(uint16_t), chunk.data(), n * sizeof(uint16_t));
          labelsFile->append(chunk.data(), n * sizeof(uint16_t));
        }
      }
    });
    sum.timings["labels"] = sw.seconds();
    sum.peakResidentMiB["labels"] = peakResidentMiB();
  }

  // ---- the small files, the labels' header, the report: rank 0 ----
  together([&] {
    if (!root) return;
    Stopwatch sw;
    std::optional<VisibilityProbe> visibility;
    if (co.visibilityExponent > 0)
      visibility = visibilityProbe(c, fullHistogram(r, co.mirrored), probe,
                                   probeGradientReference(probe, GradientWeighting{}.percentile));
    const LhTransferFunction tf = automaticTransferFunction(c, visibility ? &*visibility : nullptr);
    AnalysisOutputs small = outputs;
    small.selected.erase(AnalysisOutput::Lh);
    small.selected.erase(AnalysisOutput::GradientMagnitude);
    writeAnalysisOutputs(dir, g, r, inputPath, small, nullptr, &files);
    for (std::size_t k = 0; k < pyramidFiles.size(); ++k) {
      Stopwatch w;
      pyramidFiles[k]->markWrittenElsewhere(0, pyramidFiles[k]->payloadBytes());
      pyramidFiles[k]->commit();
      files[fmt::format("pyramid/level_{}.nrrd", k + 1)] = w.seconds();
    }
    const LabelsFileWriter writeLabels = [&](const NrrdArray& header) { labelsFile->commit(&header); };
    writeClassificationOutputs(dir, g, fullHistogram(r, co.mirrored), c, tf, inputPath, outputs, nullptr, &files,
                               labelsFile ? &writeLabels : nullptr);
    sum.timings["write"] = sw.seconds();
    sum.peakResidentMiB["write"] = peakResidentMiB();
    sum.timings["total"] = total.seconds();
    nlohmann::ordered_json streaming;
    streaming["memory_limit_bytes"] = so.memoryLimit;
    streaming["ranks"] = ranks.size();
    streaming["slab_slices"] = plan.slabSlices;
    streaming["band_rows"] = plan.bandRows;
    streaming["halo_slices"] = plan.haloSlices;
    streaming["halo_rows"] = plan.haloRows;
    streaming["slabs"] = plan.slabs;
    streaming["pyramid_levels"] = pyramidTop;
    streaming["bands"] = plan.bands;
    streaming["planned_working_set_mib"] = static_cast<double>(plan.workingSetBytes) / (1 << 20);
    streaming["window_overhead"] = plan.windowOverhead;
    streaming["source"] = src.describe();
    streaming["saturated_bins"] = sum.saturatedBins;
    streaming["notes"] = sum.notes;
    nlohmann::ordered_json extra;
    extra["streaming"] = streaming;
    if (!hintNotes.empty()) extra["thin_layer_hints_applied"] = hintNotes;
    const VolumeSummary vs{g, type, sum.range, range};
    writeReport(dir / "report.json", inputPath, format, vs, options, r, co, c.histogram.bins, sum.timings, files, outputs,
                sum.peakResidentMiB, &extra);
  });
  if (!root) sum.timings["total"] = total.seconds();
  return sum;
}

}  // namespace

StreamedAnalysisSummary analyzeStreamed(SlabSource& src, const std::string& inputPath, const std::string& format,
                                        const AnalysisOptions& options, const ClassificationOptions& co,
                                        const AnalysisOutputs& outputs, const fs::path& dir, const StreamingOptions& so,
                                        const TaskContext& ctx, Ranks& ranks) {
  StreamedAnalysisSummary first = analyzeOnce(src, inputPath, format, options, co, outputs, dir, so, ctx, ranks, {});
  if (first.hintLayers.empty()) return first;
  // A thin layer the clusters point at: the analysis again with it, as in core.
  AnalysisOptions again = options;
  again.lh.thinLayers = first.hintLayers;
  StreamedAnalysisSummary second = analyzeOnce(src, inputPath, format, again, co, outputs, dir, so, ctx, ranks, first.hintNotes);
  second.notes.insert(second.notes.end(), first.hintNotes.begin(), first.hintNotes.end());
  second.timings["thin_layer_hint_check"] = first.timings["total"];
  second.hintLayers = first.hintLayers, second.hintNotes = first.hintNotes;
  return second;
}

}  // namespace lhvis
