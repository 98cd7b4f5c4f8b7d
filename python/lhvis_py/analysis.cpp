// lhvis.analyze, Analysis, Classification and lhvis.trace: the session's analysis, clustering, the
// one click and the trace of one voxel.
#include <filesystem>

#include "common.hpp"
#include "session/analysis_folder.hpp"

namespace lhvis::python {
namespace {

namespace fs = std::filesystem;

// What `lhvis trace --json` prints (without the plot's file name).
py::object traceDict(const LhTrace& t, int64_t i, int64_t j, int64_t k) { return toPython(traceJson(t, i, j, k)); }

py::object voxelClassDict(const VoxelClass& vc, const Classification& c, int64_t i, int64_t j, int64_t k) {
  py::dict d;
  d["voxel"] = py::make_tuple(i, j, k);
  d["cluster"] = vc.cluster;
  const ClusterInfo* info = nullptr;
  for (const ClusterInfo& ci : c.clusters)
    if (ci.id == vc.cluster) info = &ci;
  d["name"] = info ? py::object(py::str(info->name)) : py::none();
  d["kind"] = info ? py::object(py::str(info->boundary ? "boundary" : "material")) : py::none();
  d["value"] = vc.trace.value;
  d["low"] = vc.trace.low;
  d["high"] = vc.trace.high;
  d["second_derivative"] = vc.trace.secondDerivative;
  d["low_stop"] = std::string(toString(vc.trace.lowReason));
  d["high_stop"] = std::string(toString(vc.trace.highReason));
  return d;
}

// The analysis' arrays are complete after analyze(); a view of a missing one would read nothing.
void expectSize(std::size_t size, const Dims& dims, const char* what) {
  if (size != static_cast<std::size_t>(dims.count()))
    raise(PyExc_RuntimeError, std::string(what) + " is not available");
}

py::array histogramArray(const LhHistogram& h, std::shared_ptr<const void> keep) {
  const auto n = static_cast<py::ssize_t>(h.bins);
  const auto s = static_cast<py::ssize_t>(sizeof(uint32_t));
  return viewOf<uint32_t>({n, n}, {s * n, s}, h.counts.data(), std::move(keep));
}

ClassificationHandle clusterAnalysis(const AnalysisHandle& a, py::kwargs kwargs) {
  Keywords kw(std::move(kwargs), "cluster");
  KeywordNames names;
  const ClassificationOptions co = takeClassificationKeywords(kw, names, a.method);
  const WorkKeywords work = takeWorkKeywords(kw);
  kw.finish();
  auto lock = lockSession(*a.box);
  a.box->session.setClassificationOptions(co);
  runInterruptible([&](const TaskContext& ctx) { a.box->session.labelVoxels(ctx); }, work.progress, work.cancel);
  return {a.box, a.box->session.classificationShared(), a.result};
}

py::object classifyWith(SessionBox& box, const ClassificationOptions& co, int64_t i, int64_t j, int64_t k) {
  auto lock = lockSession(box);
  box.session.setClassificationOptions(co);
  std::optional<VoxelClass> vc;
  {
    py::gil_scoped_release release;
    vc = box.session.classifyVoxel(i, j, k);
  }
  return voxelClassDict(*vc, *box.session.classificationShared(), i, j, k);
}

py::dict mapOf(const std::map<std::string, double>& m) {
  py::dict d;
  for (const auto& [k, v] : m) d[py::str(k)] = v;
  return d;
}

}  // namespace

void bindAnalysis(py::module_& m) {
  py::class_<ClassificationHandle>(m, "Classification", R"(Mean shift clusters of an analysis' LH histogram and a
label per voxel (Analysis.cluster). Its arrays view the classification's memory (no copy) and stay
valid on their own.)")
      .def_property_readonly(
          "clusters",
          [](const ClassificationHandle& c) {
            return toPython(clustersJson(*c.classification,
                                         fullHistogram(*c.analysis, c.classification->options.mirrored))["clusters"]);
          },
          "The clusters as clusters.json lists them: id, label, name, kind, mode, mode_bins, voxels, bins, box_bins, "
          "box, color.")
      .def_property_readonly(
          "label_info",
          [](const ClassificationHandle& c) {
            return toPython(clustersJson(*c.classification,
                                         fullHistogram(*c.analysis, c.classification->options.mirrored))["labels"]);
          },
          "The labelled objects as clusters.json's labels: label, cluster, name, voxels, extent (x0 x1 y0 y1 z0 z1), "
          "color.")
      .def(
          "to_dict",
          [](const ClassificationHandle& c) {
            return toPython(
                clustersJson(*c.classification, fullHistogram(*c.analysis, c.classification->options.mirrored)));
          },
          "The whole of clusters.json (format, version, parameters, histogram, clusters, labels) as a dict.")
      .def_property_readonly(
          "labels",
          [](const ClassificationHandle& c) {
            const Dims& d = c.analysis->lh.dims;
            expectSize(c.classification->labels.size(), d, "the labels");
            const auto s = static_cast<py::ssize_t>(sizeof(uint16_t));
            return viewOf<uint16_t>({d.z, d.y, d.x}, {s * d.x * d.y, s * d.x, s}, c.classification->labels.data(),
                                    c.classification);
          },
          "uint16 label per voxel (z, y, x), 0: no cluster; read-only, no copy (labels.nrrd's voxels).")
      .def_property_readonly(
          "bin_cluster",
          [](const ClassificationHandle& c) {
            const MeanShiftResult& r = c.classification->result;
            const auto s = static_cast<py::ssize_t>(sizeof(int32_t));
            return viewOf<int32_t>({r.height, r.width}, {s * r.width, s}, r.binCluster.data(), c.classification);
          },
          "int32 cluster id per bin of the clustered histogram, indexed [H bin, L bin]; -1 for empty bins.")
      .def_property_readonly(
          "histogram",
          [](const ClassificationHandle& c) { return histogramArray(c.classification->histogram, c.classification); },
          "The downsampled histogram that was clustered, uint32 [H bin, L bin].")
      .def_property_readonly(
          "histogram_range",
          [](const ClassificationHandle& c) {
            return py::make_tuple(c.classification->histogram.min, c.classification->histogram.max);
          },
          "The intensities of the first and last bin centres of the clustered histogram.")
      .def_property_readonly("mirrored",
                             [](const ClassificationHandle& c) { return c.classification->options.mirrored; })
      .def(
          "classify_voxel",
          [](const ClassificationHandle& c, int64_t x, int64_t y, int64_t z) {
            return classifyWith(*c.box, c.classification->options, x, y, z);
          },
          py::arg("x"), py::arg("y"), py::arg("z"),
          "The one click: trace voxel (x, y, z), find its bin, follow mean shift to its cluster (dict; cluster -1: "
          "none).")
      .def(
          "thin_layer_hints",
          [](const ClassificationHandle& c) {
            auto lock = lockSession(*c.box);
            c.box->session.setClassificationOptions(c.classification->options);
            std::vector<ThinLayerHint> hints;
            {
              py::gil_scoped_release release;
              hints = c.box->session.thinLayerHints();
            }
            const Classification& cl = *c.box->session.classificationShared();
            py::list out;
            for (const ThinLayerHint& h : hints) {
              py::dict d;
              d["cluster"] = h.cluster;
              d["name"] = cl.clusters[static_cast<std::size_t>(h.cluster)].name;
              d["value"] = h.value, d["low"] = h.low, d["high"] = h.high;
              d["width_mm"] = h.width, d["sides_width_mm"] = h.sidesWidth;
              d["note"] = thinLayerHintNote(cl, h);
              out.append(d);
            }
            return out;
          },
          "Thin layers these clusters point at (a boundary that runs past a material's value, wider than that "
          "material's own boundaries; headsq's skin): a list of dicts (cluster, name, value, low, high, width_mm, "
          "sides_width_mm, note), each what thin_layers=[(value, low, high)] would part. analyze() applies them "
          "already (thin_layer_hints=True, the default): then this is empty; with thin_layer_hints=False it is "
          "what `lhvis analyze --no-thin-layer-hints` notes.")
      .def(
          "transfer_function",
          [](const ClassificationHandle& c) { return TfHandle{automaticTransferFunction(*c.classification)}; },
          "The automatic LH transfer function of these clusters (tf.json of `lhvis analyze`).")
      .def("__repr__", [](const ClassificationHandle& c) {
        int boundaries = 0;
        for (const auto& ci : c.classification->clusters) boundaries += ci.boundary;
        return fmt::format("lhvis.Classification({} clusters, {} boundaries, {} labels)",
                           c.classification->clusters.size(), boundaries, c.classification->labelInfo.size());
      });

  py::class_<AnalysisHandle>(m, "Analysis", R"(The analysis of a volume (lhvis.analyze): derivatives, LH values and
LH histograms. Its arrays view the analysis' memory without copying, read-only, and stay valid after
the Analysis is gone.)")
      .def_property_readonly("volume", [](const AnalysisHandle& a) { return a.volume; })
      .def_property_readonly(
          "gradient_magnitude",
          [](const AnalysisHandle& a) {
            const Dims& d = a.result->gradient.dims;
            expectSize(a.result->gradient.samples.size(), d, "the gradient");
            const auto s = static_cast<py::ssize_t>(sizeof(GradientSample));
            return viewOf<float>({d.z, d.y, d.x}, {s * d.x * d.y, s * d.x, s},
                                 &a.result->gradient.samples.data()->magnitude, a.result);
          },
          "|grad f| per mm, float32 (z, y, x): a strided view of the gradient field (gradient_magnitude.nrrd's "
          "voxels).")
      .def_property_readonly(
          "gradient",
          [](const AnalysisHandle& a) {
            const Dims& d = a.result->gradient.dims;
            expectSize(a.result->gradient.samples.size(), d, "the gradient");
            const auto s = static_cast<py::ssize_t>(sizeof(GradientSample));
            return viewOf<float>({d.z, d.y, d.x, 3},
                                 {s * d.x * d.y, s * d.x, s, static_cast<py::ssize_t>(sizeof(float))},
                                 &a.result->gradient.samples.data()->gx, a.result);
          },
          "grad f per mm, float32 (z, y, x, 3) with (gx, gy, gz) last: a view of the gradient field.")
      .def_property_readonly(
          "lh",
          [](const AnalysisHandle& a) {
            const Dims& d = a.result->lh.dims;
            expectSize(a.result->lh.values.size(), d, "the LH values");
            const auto s = static_cast<py::ssize_t>(sizeof(LhSample));
            return viewOf<float>({2, d.z, d.y, d.x},
                                 {static_cast<py::ssize_t>(sizeof(float)), s * d.x * d.y, s * d.x, s},
                                 &a.result->lh.values.data()->low, a.result);
          },
          "LH values, float32 (2, z, y, x): lh[0] is F_L, lh[1] F_H (lh.nrrd's components), a view.")
      .def_property_readonly(
          "second_derivative",
          [](const AnalysisHandle& a) -> py::array {
            const Dims& d = a.result->lh.dims;
            const auto s = static_cast<py::ssize_t>(sizeof(float));
            if (!a.result->lh.secondDerivative.empty())
              return viewOf<float>({d.z, d.y, d.x}, {s * d.x * d.y, s * d.x, s}, a.result->lh.secondDerivative.data(),
                                   a.result);
            // Not loaded with LH values from the cache: the session's (a copy, since the session owns it alone).
            auto lock = lockSession(*a.box);
            const FloatField& f = a.box->session.secondDerivative();
            expectSize(f.size(), d, "f''");
            auto copy = std::make_shared<std::vector<float>>(f.begin(), f.end());
            return viewOf<float>({d.z, d.y, d.x}, {s * d.x * d.y, s * d.x, s}, copy->data(), copy);
          },
          "f'' along the gradient per mm^2, float32 (z, y, x) (a copy only when the LH values came from the cache).")
      .def_property_readonly(
          "histogram", [](const AnalysisHandle& a) { return histogramArray(a.result->histogram, a.result); },
          "The full-resolution LH histogram, uint32 [H bin, L bin] (lh_histogram.nrrd), a view.")
      .def_property_readonly(
          "mirrored_histogram",
          [](const AnalysisHandle& a) { return histogramArray(a.result->mirroredHistogram, a.result); },
          "The mirrored LH histogram (thesis 4.4.2), uint32 [H bin, L bin], a view.")
      .def_property_readonly(
          "histogram_range",
          [](const AnalysisHandle& a) { return py::make_tuple(a.result->histogram.min, a.result->histogram.max); },
          "The intensities of the first and last bin centres (bin b is centred at min + b (max - min) / (bins - 1)).")
      .def_property_readonly(
          "timings",
          [](const AnalysisHandle& a) {
            auto lock = lockSession(*a.box);
            return mapOf(a.box->session.timings());
          },
          "Seconds per stage so far (derivatives, second_derivative, lh, histogram, mean_shift, labels, ...).")
      .def_property_readonly("cache_hits",
                             [](const AnalysisHandle& a) {
                               auto lock = lockSession(*a.box);
                               py::dict d;
                               for (const auto& [k, v] : a.box->session.cacheHits()) d[py::str(k)] = v;
                               return d;
                             })
      .def_property_readonly(
          "lh_source",
          [](const AnalysisHandle& a) {
            auto lock = lockSession(*a.box);
            return a.box->session.lhSource();
          },
          "Where the LH values came from: computed or the cache.")
      .def_property_readonly(
          "parameters",
          [](const AnalysisHandle& a) {
            auto lock = lockSession(*a.box);
            return describeParameters(a.box->session.analysisOptions());
          },
          "Every analysis parameter as report.json records it.")
      .def_property_readonly(
          "thin_layer_hints_applied",
          [](const AnalysisHandle& a) {
            auto lock = lockSession(*a.box);
            return a.box->session.appliedThinLayerNotes();
          },
          "The notes of the thin layers analyze() applied (thin_layer_hints=True; report.json's "
          "thin_layer_hints_applied), each one line; empty: none.")
      .def("cluster", &clusterAnalysis, R"(Mean shift on the downsampled LH histogram and a label per voxel; never
traces again. Keywords (the flags of `lhvis analyze`): bandwidth=0.2 (fraction of the histogram
side, or bins with bandwidth_in_bins=True), kernel='epanechnikov'|'normal', min_cluster_size (bins),
min_cluster_voxels (fraction), mode_merge_distance=2 (bins; 1 after analyze(method='thesis')), stable_bandwidth,
split_connected, min_component_size,
holders_apart=True (False after analyze(method='thesis')), reclaim_boundary_bins=True, merge_misplaced_modes=True, fold_material_halos=True, recover_boundaries=True, split_holder_necks=True (all five False after analyze(method='thesis')), fade_occluders=True, room_for_capped=True (with the balance), holder_opacity=0.15, opacity_by_size, balance_visibility=0.25 (0: the thesis' automatic opacities, the
default after analyze(method='thesis')), histogram_size=128, mirrored;
progress=, cancel= as for analyze. Returns a Classification.)")
      .def(
          "classify_voxel",
          [](const AnalysisHandle& a, int64_t x, int64_t y, int64_t z, py::kwargs kwargs) {
            Keywords kw(std::move(kwargs), "classify_voxel");
            KeywordNames names;
            const ClassificationOptions co = takeClassificationKeywords(kw, names, a.method);
            kw.finish();
            return classifyWith(*a.box, co, x, y, z);
          },
          py::arg("x"), py::arg("y"), py::arg("z"),
          R"(The one click (thesis 4.4.5): trace voxel (x, y, z), find its bin, follow mean shift to its cluster,
with the classification keywords of cluster(). A dict: voxel, cluster (-1: none), name, kind, value,
low, high, second_derivative, low_stop, high_stop.)")
      .def(
          "trace",
          [](const AnalysisHandle& a, int64_t x, int64_t y, int64_t z) {
            auto lock = lockSession(*a.box);
            std::optional<LhTrace> t;
            {
              py::gil_scoped_release release;
              t = a.box->session.traceVoxel(x, y, z, true);
            }
            return traceDict(*t, x, y, z);
          },
          py::arg("x"), py::arg("y"), py::arg("z"), "Both LH integration paths of voxel (x, y, z), as lhvis.trace.")
      .def(
          "write_folder",
          [](const AnalysisHandle& a, const py::object& dir, py::kwargs kwargs) {
            Keywords kw(std::move(kwargs), "write_folder");
            KeywordNames names;
            const ClassificationOptions co = takeClassificationKeywords(kw, names, a.method);
            const WorkKeywords work = takeWorkKeywords(kw);
            kw.finish();
            const fs::path d = std::string(py::str(py::module_::import("os").attr("fspath")(dir)));
            std::error_code ec;
            fs::create_directories(d, ec);
            if (ec || !fs::is_directory(d))
              raise(PyExc_OSError, d.string() + ": cannot create output folder: " + ec.message());
            auto lock = lockSession(*a.box);
            a.box->session.setClassificationOptions(co);
            runInterruptible([&](const TaskContext& ctx) { a.box->session.writeAnalysisFolder(d, ctx); }, work.progress,
                             work.cancel);
          },
          py::arg("dir"), "Write what `lhvis analyze -o DIR` writes (the classification keywords of cluster()).")
      .def("__repr__", [](const AnalysisHandle& a) {
        const Dims& d = a.result->lh.dims;
        return fmt::format("lhvis.Analysis({}x{}x{}, {} LH bins)", d.x, d.y, d.z, a.result->histogram.bins);
      });

  m.def(
      "analyze",
      [](const VolumeHandle& v, py::kwargs kwargs) {
        Keywords kw(std::move(kwargs), "analyze");
        KeywordNames names;
        AnalysisKeywords ak = takeAnalysisKeywords(kw, names);
        const WorkKeywords work = takeWorkKeywords(kw);
        kw.finish();
        AnalysisHandle a{makeSession(v, ak.store), nullptr, v, ak.method};
        auto lock = lockSession(*a.box);
        names.run([&] { a.box->session.setAnalysisOptions(ak.options); });
        runInterruptible(
            [&](const TaskContext& ctx) {
              a.box->session.analyze(ctx);
              // A thin layer the default clustering points at, parted as `lhvis analyze` parts it.
              if (!a.box->session.applyThinLayerHints(ctx).empty()) a.box->session.analyze(ctx);
            },
            work.progress, work.cancel);
        a.result = a.box->session.analysisShared();
        return a;
      },
      py::arg("volume"), R"(Analyse a volume: derivatives, second derivatives, LH values and the LH histograms (what
`lhvis analyze` computes before clustering). Keywords, the flags of `lhvis analyze` in snake_case
with the library's defaults: derivative='gaussian'|'central'|'sobel', sigma, radius, integrator=
'heun'|'rk2'|'euler', step, max_length, gradient_threshold, relative_threshold, tail_threshold=0.01, tail_relative=0.1, tail_from_noise=True, despike=0.25, kernel_from_spread=True, kernel_units=
'auto'|'voxels'|'mm', monotonic_threshold, rise_threshold, no_rise_criterion, second_derivative='gradmag'|'hessian', lh_bins, histogram_percentile,
thin_layers (layers thinner than the blur, by their value: a list of values, (value, low, high)
triples or 'value:low:high' texts, as --thin-layer), thin_layer_hints=True (where no thin_layers are
given and the default clustering points at a thin layer, the analysis runs again with it, as
`lhvis analyze` does: Analysis.thin_layer_hints_applied; False after method='thesis'), method='default'|'thesis'; cache_dir (a folder for the cache
of derived arrays, '' for the command line's default folder; no cache when not given, unlike the
command line). Bad values raise ValueError with the
command line's message under the keyword's name.

progress=callable(stage, done, total) is called on the calling thread about 20 times a second and
at the end of each stage; cancel=lhvis.CancelToken() stops it from any thread (CancelledError).
The GIL is released while it runs, and Ctrl-C (KeyboardInterrupt) cancels it.)");

  m.def(
      "trace",
      [](const VolumeHandle& v, int64_t x, int64_t y, int64_t z, py::kwargs kwargs) {
        Keywords kw(std::move(kwargs), "trace");
        KeywordNames names;
        AnalysisKeywords ak = takeAnalysisKeywords(kw, names);
        const WorkKeywords work = takeWorkKeywords(kw);
        kw.finish();
        auto box = makeSession(v, ak.store);
        names.run([&] { box->session.setAnalysisOptions(ak.options); });
        std::optional<LhTrace> t;
        runInterruptible([&](const TaskContext& ctx) { t = box->session.traceVoxel(x, y, z, true, ctx); },
                         work.progress, work.cancel);
        return traceDict(*t, x, y, z);
      },
      py::arg("volume"), py::arg("x"), py::arg("y"), py::arg("z"), R"(Both LH integration paths of voxel (x, y, z)
(thesis figure 4.4), as `lhvis trace --json` prints them: voxel, value, low, high,
second_derivative, mirrored, low_stop, high_stop, low_path and high_path (lists of {position, f,
gm}, the seed first). The analysis keywords of analyze; only the derivatives are computed.)");
}

}  // namespace lhvis::python
