// `lhvis analyze VOLUME -o DIR`: derivatives, LH values, LH histograms (and their pictures), the
// clusters, labels and automatic transfer function, and the report (or the part --outputs
// chooses); everything a later `cluster` or `render --tf auto` reuses.
#include <cstdio>

#include "analysis/edge_width.hpp"
#include "cli/analysis_options.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#include <cmath>

#include <fmt/format.h>

#include "core/memory.hpp"
#include "io/slab_source.hpp"
#include "io/volume_io.hpp"
#include "session/analysis_folder.hpp"
#include "session/session.hpp"
#include "session/streamed_analysis.hpp"
#if defined(LHVIS_HAVE_MPI)
#include "mpi/mpi_ranks.hpp"
#endif

namespace lhvis::cli {
namespace {

struct AnalyzeOptions {
  InputOptions input;
  RunOptions run;
  AnalysisCliOptions analysis;
  ClassifyCliOptions classify;
  FlagNames flags;
  std::string outDir;
  std::string outputs = "all";
  std::string fieldEncoding{toString(AnalysisOutputs{}.fieldEncoding)};
  std::string memoryLimit;  // "4G", "512M", bytes; empty: in core unless it would not fit
  int64_t slabSlices = 0, bandRows = 0;
};


// The streamed analysis (--memory-limit, or a volume whose in-core analysis would not fit).
// Returns false when the in-core analysis should run instead.
bool runStreamed(const AnalyzeOptions& o, const AnalysisOptions& ao, const ClassificationOptions& co,
                 const AnalysisOutputs& outputs, TerminalProgress& progress, Ranks& ranks) {
  const bool forced = !o.memoryLimit.empty() || o.slabSlices > 0 || o.bandRows > 0 || ranks.size() > 1;
  StreamingOptions so;
  so.memoryLimit = o.memoryLimit.empty() ? 0 : parseByteSize("--memory-limit", o.memoryLimit);
  so.slabSlices = o.slabSlices;
  so.bandRows = o.bandRows;
  // The automatic switch does not scan a DICOM folder twice (its slab source parses every file's
  // header): a series streams when asked to (--memory-limit); read in core, its reader checks memory.
  if (!forced && std::filesystem::is_directory(o.input.path)) return false;
  std::string whyNot;
  ReadReport report;
  std::unique_ptr<SlabSource> source = openSlabSource(o.input.path, readOptions(o.input), &whyNot, &report);
  if (!forced) {
    // Automatic: only when the in-core analysis would not fit in the memory available now.
    if (!source) return false;
    const uint64_t need = inCoreWorkingSetBytes(source->geometry(), source->type(), outputs, ao);
    const uint64_t available = availableMemoryBytes();
    if (available == 0 || need <= available) return false;
    if (streamingProblem(co)) return false;  // the in-core run then says what does not fit
    so.memoryLimit = available / 10 * 8;
    if (!o.run.quiet)
      std::fprintf(stderr, "the in-core analysis of %s would need %.1f GiB, %.1f GiB are available: analysing it in slabs "
                           "within %.1f GiB (--memory-limit sets the limit)\n",
                   o.input.path.c_str(), gib(need), gib(available), gib(so.memoryLimit));
  }
  if (auto problem = streamingProblem(co)) throw InputError("--split-connected", *problem);
  std::string format = report.format;
  if (!source) {
    // A file that cannot be read slab by slab (NIfTI, a single DICOM file, ...): read whole, then
    // analysed in slabs.
    Volume v = readVolume(o.input.path, readOptions(o.input), &report, TaskContext{&progress, nullptr});
    format = report.format;
    if (so.memoryLimit > 0 && v.byteSize() > so.memoryLimit)
      throw InputError(o.input.path, fmt::format("cannot be read slab by slab ({}), and its voxels alone ({:.2f} GiB) exceed "
                                                 "--memory-limit",
                                                 whyNot, gib(v.byteSize())));
    if (!o.run.quiet) std::fprintf(stderr, "%s cannot be read slab by slab (%s): read whole, analysed in slabs\n", o.input.path.c_str(), whyNot.c_str());
    source = volumeSlabSource(std::make_shared<const Volume>(std::move(v)));
  }
  if (!o.analysis.noCache && !o.run.quiet) std::fprintf(stderr, "note: a streamed analysis does not use the cache\n");
  const std::filesystem::path dir = o.outDir;
  if (ranks.rank() == 0) ensureDirectory(dir);
  if (auto failed = ranks.agree("")) throw InputError(fmt::format("rank {}", failed->first), failed->second);
  // Without a limit or a slab size, as many slabs as ranks.
  if (ranks.size() > 1 && so.memoryLimit == 0 && so.slabSlices == 0)
    so.slabSlices = (source->geometry().dims.z + ranks.size() - 1) / ranks.size();
  const StreamedAnalysisSummary s =
      analyzeStreamed(*source, o.input.path, format, ao, co, outputs, dir, so, TaskContext{&progress, nullptr}, ranks);
  if (!o.run.quiet && ranks.rank() == 0) {
    const Dims d = source->geometry().dims;
    std::fprintf(stderr,
                 "analyzed %s in slabs: %lldx%lldx%lld, %lld slabs of %lld slices x %lld bands of %lld rows (halo %lld), "
                 "LH %.2f s, total %.2f s, peak %.0f MiB (planned %.0f MiB)%s, wrote %s\n",
                 o.input.path.c_str(), static_cast<long long>(d.x), static_cast<long long>(d.y), static_cast<long long>(d.z),
                 static_cast<long long>(s.plan.slabs), static_cast<long long>(s.plan.slabSlices),
                 static_cast<long long>(s.plan.bands), static_cast<long long>(s.plan.bandRows),
                 static_cast<long long>(s.plan.haloSlices), s.timings.at("lh"), s.timings.at("total"), peakResidentMiB(),
                 static_cast<double>(s.plan.workingSetBytes) / (1 << 20),
                 ranks.size() > 1 ? fmt::format(" on rank 0 of {}", ranks.size()).c_str() : "", dir.c_str());
    for (const std::string& n : s.notes) std::fprintf(stderr, "note: %s\n", n.c_str());
  }
  return true;
}

AnalysisOutputs toAnalysisOutputs(const AnalyzeOptions& o) {
  AnalysisOutputs out;
  out.selected = parseAnalysisOutputs(o.outputs);
  const auto e = parseNrrdEncoding(o.fieldEncoding);
  if (!e) throw InputError("--field-encoding " + o.fieldEncoding, "unknown encoding (raw, gzip)");
  out.fieldEncoding = *e;
  return out;
}

void runAnalyze(const AnalyzeOptions& o) {
  applyRunOptions(o.run);
  const AnalysisOptions ao = toAnalysisOptions(o.analysis);
  const ClassificationOptions co = toClassificationOptions(o.classify, o.analysis.method);
  validate(ao);
  validate(co);
  const AnalysisOutputs outputs = toAnalysisOutputs(o);
  const std::filesystem::path dir = o.outDir;
#if defined(LHVIS_HAVE_MPI)
  if (launchedByMpi()) {
    // `mpirun -np N lhvis analyze ...`: the ranks share the slabs. Only rank 0 speaks (progress,
    // the summary, the agreed error); the others' stderr goes nowhere.
    MpiSession mpi;
    if (mpi.ranks().rank() != 0) {
      if (!std::freopen("/dev/null", "w", stderr)) {}
    }
    TerminalProgress progress(!o.run.quiet && mpi.ranks().rank() == 0);
    runStreamed(o, ao, co, outputs, progress, mpi.ranks());
    return;
  }
#endif
  TerminalProgress progress(!o.run.quiet);
  if (runStreamed(o, ao, co, outputs, progress, singleProcess())) return;
  Session session = Session::open(o.input.path, readOptions(o.input), openCache(o.analysis),
                                  TaskContext{&progress, nullptr});
  session.setAnalysisOptions(ao);
  session.setClassificationOptions(co);
  ensureDirectory(dir);
  // A thin layer the classification points at, parted (AnalysisOptions::thinLayerHints): said at
  // once, since the analysis runs again (its progress shows twice).
  for (const std::string& note : session.applyThinLayerHints(TaskContext{&progress, nullptr}))
    if (!o.run.quiet) std::fprintf(stderr, "note: %s\n", note.c_str());
  session.writeAnalysisFolder(dir, outputs, TaskContext{&progress, nullptr});
  if (!o.run.quiet) {
    const Classification& c = session.cluster();
    int boundaries = 0;
    for (const auto& ci : c.clusters) boundaries += ci.boundary;
    const Dims d = session.geometry().dims;
    std::fprintf(stderr, "analyzed %s: %lldx%lldx%lld, LH %.2f s (%s), %zu clusters (%d boundaries), wrote %s\n",
                 o.input.path.c_str(), static_cast<long long>(d.x), static_cast<long long>(d.y), static_cast<long long>(d.z),
                 session.timings().at("lh"), session.cacheHits().at("lh") ? "from cache" : "computed", c.clusters.size(),
                 boundaries, dir.c_str());
    if (std::string note = recoveredBoundariesNote(c); !note.empty()) std::fprintf(stderr, "note: %s\n", note.c_str());
    const AnalysisResult& applied = session.analyze();
    if (std::string note = matchedKernelNote(applied.derivatives, session.geometry().spacing); !note.empty())
      std::fprintf(stderr, "note: %s\n", note.c_str());
    // The kernel and the tails' cut from the point spread on equal spacing; on thick slices the
    // cut the matched kernel's narrowed axes give.
    const LhOptions& requested = session.analysisOptions().lh;
    LhOptions appliedLh = requested;
    appliedLh.derivatives.sigma = applied.derivatives.sigma, appliedLh.tailRelativeThreshold = applied.tailRelativeApplied;
    if (std::string note = applied.pointSpread ? kernelFromSpreadNote(*applied.pointSpread, requested, appliedLh)
                                               : matchedTailNote(appliedLh, requested.tailRelativeThreshold);
        !note.empty())
      std::fprintf(stderr, "note: %s\n", note.c_str());
    if (applied.spikes > 0) std::fprintf(stderr, "note: %s\n", despikeNote(applied.spikes, session.analysisOptions().despike).c_str());
    if (std::string note = noiseTailNote(applied.tailThreshold, session.analysisOptions().lh.tailGradientThreshold, applied.noise);
        !note.empty())
      std::fprintf(stderr, "note: %s\n", note.c_str());
    // Hints left as notes (--no-thin-layer-hints, --method thesis) where the folder has the labels
    // (no labelling just for a note); with the hints on, applyThinLayerHints found none.
    if (!ao.thinLayerHints && outputs.needsLabels() && session.analysisOptions().lh.thinLayers.empty())
      for (const ThinLayerHint& h : session.thinLayerHints())
        std::fprintf(stderr, "note: %s\n", thinLayerHintNote(session.cluster(), h).c_str());
  }
}

}  // namespace

void addAnalyzeCommand(CLI::App& app) {
  auto o = std::make_shared<AnalyzeOptions>();
  CLI::App* cmd = app.add_subcommand("analyze", "Derivatives, LH values, LH histograms, mean shift clusters, labels and the automatic TF, written to DIR");
  addInputOptions(cmd, o->input);
  cmd->add_option("-o,--output", o->outDir, "Output folder")->required();
  cmd->add_option("--outputs", o->outputs,
                  "What to write: all, classification (labels, clusters, tf: no large fields), or a comma-separated "
                  "list of lh, gradient_magnitude, histograms, histogram_images, labels, clusters, tf, report; "
                  "report.json is always written, and files of outputs not chosen that an earlier run left in the "
                  "folder are removed")
      ->capture_default_str();
  o->flags.add("AnalysisOutputs.selected", "--outputs");
  cmd->add_option("--field-encoding", o->fieldEncoding,
                  "NRRD encoding of lh.nrrd and gradient_magnitude.nrrd: raw (fast to write and read) or gzip "
                  "(47% and 88% of the size on a CT, seconds longer to write)")
      ->capture_default_str();
  cmd->add_option("--memory-limit", o->memoryLimit,
                  "Analyse in z-slabs (and y-bands) with halos within this much memory (4G, 512M, bytes): every "
                  "output is the in-core one, bit for bit (where a thin-layer hint applies, both analyse twice). "
                  "Without it, slabs are used only when the in-core analysis would not fit in the memory available");
  cmd->add_option("--slab-slices", o->slabSlices, "Streamed: core slices per slab (0: the most that fit; for tests)");
  cmd->add_option("--band-rows", o->bandRows, "Streamed: core rows per band (0: whole slices when they fit; for tests)");
  o->flags.add("StreamingOptions.slabSlices", "--slab-slices");
  o->flags.add("StreamingOptions.bandRows", "--band-rows");
  o->flags.add("AnalysisOutputs.fieldEncoding", "--field-encoding");
  addAnalysisOptions(cmd, o->analysis, o->flags);
  addClassifyOptions(cmd, o->classify, o->flags);
  addRunOptions(cmd, o->run);
  cmd->callback([o] { runWithFlagNames(o->flags, [&] { runAnalyze(*o); }); });
}

}  // namespace lhvis::cli
