// `lhvis analyze VOLUME -o DIR`: derivatives, LH values, LH histograms (and their pictures), the
// clusters, labels and automatic transfer function, and the report (or the part --outputs
// chooses); everything a later `cluster` or `render --tf auto` reuses.
#include <cstdio>

#include "cli/analysis_options.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#include "session/analysis_folder.hpp"
#include "session/session.hpp"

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
};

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
  const ClassificationOptions co = toClassificationOptions(o.classify);
  validate(ao);
  validate(co);
  const AnalysisOutputs outputs = toAnalysisOutputs(o);
  const std::filesystem::path dir = o.outDir;
  TerminalProgress progress(!o.run.quiet);
  Session session = Session::open(o.input.path, readOptions(o.input), openCache(o.analysis),
                                  TaskContext{&progress, nullptr});
  session.setAnalysisOptions(ao);
  session.setClassificationOptions(co);
  ensureDirectory(dir);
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
  addAnalysisOptions(cmd, o->analysis, o->flags);
  addClassifyOptions(cmd, o->classify, o->flags);
  addRunOptions(cmd, o->run);
  cmd->callback([o] { runWithFlagNames(o->flags, [&] { runAnalyze(*o); }); });
}

}  // namespace lhvis::cli
