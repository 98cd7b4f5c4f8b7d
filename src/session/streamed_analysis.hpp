#pragma once
// The analysis of a volume too large for memory (issue 15): `lhvis analyze --memory-limit 4G`.
//
// Every stage of the pipeline has a bounded reach: a derivative kernel reads `radius` voxels
// around each one, an LH path is at most LhOptions::maxLength long, the histogram is a sum and the
// labels are a lookup per voxel. So the volume is cut into z-slabs (and, where whole slices with
// their halos do not fit, each slab into y-bands), each processed with a halo wide enough for the
// kernels, the interpolation and the longest path. The tracer works in the whole grid's
// coordinates (LhWindow), so every output is bit-identical to the in-core analysis:
//
//   pass 1  the value range, then the 4096-bin intensity histogram of the robust range
//           (AnalysisOptions::histogramPercentile), slab by slab;
//   pass 2  per slab and band: gradient, f'', LH values of the core voxels; lh.nrrd and
//           gradient_magnitude.nrrd written at their offsets (raw) or in order (gzip); both LH
//           histograms summed; each voxel's clustered-histogram bin kept in a temporary file
//           (2 bytes per voxel) for pass 3;
//   then    mean shift on the summed histogram, once;
//   pass 3  labels from the bins, slab by slab, compressed into labels.nrrd, with their counts and
//           extents; the small files (histograms, pictures, clusters.json, tf.json, report.json).
//
// Not streamed: the 26-connected split (--split-connected needs the whole label map; refused
// with a message) and the artifact cache (skipped; the caller says so).
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "analysis/classification.hpp"
#include "analysis/pipeline.hpp"
#include "core/progress.hpp"
#include "core/volume.hpp"
#include "session/analysis_folder.hpp"
#include "session/pyramid.hpp"
#include "session/ranks.hpp"

namespace lhvis {

class SlabSource;

struct StreamingOptions {
  uint64_t memoryLimit = 0;  // bytes the analysis may use (the plan's working set); 0: no limit
  int64_t slabSlices = 0;    // core slices per slab; 0: the most that fit the limit
  int64_t bandRows = 0;      // core rows per band; 0: whole slices when they fit, else the best split
  // The multi-resolution pyramid for rendering what does not fit (pyramid/level_K.nrrd in the
  // output folder, made in the range pass): level K is the volume averaged over blocks of 2^K
  // voxels a side, levels down to at most kPyramidSmallestVoxels voxels. With several ranks only
  // the levels whose blocks never straddle two ranks' slices.
  bool pyramid = true;
};
// How the volume is cut.
struct SlabPlan {
  int64_t slabSlices = 0, bandRows = 0;  // core sizes
  int64_t haloSlices = 0, haloRows = 0;  // the volume window's halo on each side
  int64_t slabs = 0, bands = 0;
  uint64_t workingSetBytes = 0;          // the largest slab's buffers (what the limit bounds)
  // Window voxels computed (gradient, f'') per voxel traced: (slab + 2 halo)(band + 2 halo) /
  // (slab band), clipped at the volume's faces; 1 would be no overhead.
  double windowOverhead = 1;
};

// The plan for a volume; throws InputError("--memory-limit", ...) naming the least limit that
// works when nothing fits, OptionError for forced sizes out of range.
SlabPlan planSlabs(const Geometry& g, VoxelType type, const AnalysisOptions& ao, const AnalysisOutputs& outputs,
                   const StreamingOptions& so);

// What the in-core analysis of such a volume holds at its peak (bytes), to decide when streaming
// is needed: about 30 bytes per voxel with every output, and with AnalysisOptions::despike on a
// copy of the volume (made only where a voxel is replaced: counted as the worst case).
uint64_t inCoreWorkingSetBytes(const Geometry& g, VoxelType type, const AnalysisOutputs& outputs,
                               const AnalysisOptions& ao = {});

// What rendering it in core holds: the working set above, and where the kernel may be narrowed
// on an axis (unequal spacing, a Gaussian not in voxels) the frames' shading gradient
// (Session::frameInputs: 16 bytes a voxel).
uint64_t inCoreRenderBytes(const Geometry& g, VoxelType type, const AnalysisOutputs& outputs, const AnalysisOptions& ao = {});

// Whether the classification options can be streamed; the reason when not.
std::optional<std::string> streamingProblem(const ClassificationOptions& co);

// What analyzeStreamed did (also in report.json's "streaming").
struct StreamedAnalysisSummary {
  SlabPlan plan;
  ValueRange range, histogramRange;
  std::map<std::string, double> timings;          // seconds per pass
  std::map<std::string, double> peakResidentMiB;  // the process' peak at the end of each pass
  uint64_t saturatedBins = 0;                     // histogram bins above 2^32 - 1 voxels (clamped)
  std::vector<std::string> notes;
  // The thin layers the hints set (AnalysisOptions::thinLayerHints; the analysis ran twice, the
  // second time with them) and their notes (report.json's thin_layer_hints_applied).
  std::vector<ThinLayer> hintLayers;
  std::vector<std::string> hintNotes;
};

// The analysis folder of the volume src serves, as `lhvis analyze` writes it in core: the same
// files with the same bytes (report.json apart: it says how the volume was cut). inputPath and
// format name the input in the files and the report. Throws InputError (the input, a file that
// cannot be written, a limit too small), OptionError, CancelledError; an interrupted run leaves
// no report.json, and no partial output file under its final name.
// With several ranks (an MPI job) each reads and traces a contiguous run of slabs; the statistics
// and histograms are combined (the histograms reduced to rank 0), mean shift runs once on rank 0
// and its clusters go to every rank; the raw outputs and the labels are written by each rank at
// their offsets in the one final file (gzip fields are refused: one stream in file order); rank 0
// writes the small files and the report. A rank that fails makes every rank throw its error.
StreamedAnalysisSummary analyzeStreamed(SlabSource& src, const std::string& inputPath, const std::string& format,
                                        const AnalysisOptions& ao, const ClassificationOptions& co,
                                        const AnalysisOutputs& outputs, const std::filesystem::path& dir,
                                        const StreamingOptions& so, const TaskContext& ctx = {},
                                        Ranks& ranks = singleProcess());

}  // namespace lhvis
