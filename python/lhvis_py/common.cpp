#include "common.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <thread>

#include <unistd.h>

#include "io/disk_cache.hpp"

namespace lhvis::python {

PyObject* cancelledError = nullptr;

void raise(PyObject* type, const std::string& message) {
  PyErr_SetString(type, message.c_str());
  throw py::error_already_set();
}

std::string oneLine(std::string s) {
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

void rethrowReadError(const InputError& e, const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) raise(PyExc_FileNotFoundError, oneLine(e.what()));
  if (::access(path.c_str(), R_OK) != 0) raise(PyExc_PermissionError, oneLine(e.what()));
  throw e;
}

void rethrowWriteError(const InputError& e, const std::string& path) {
  std::error_code ec;
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  if (!parent.empty() && !std::filesystem::is_directory(parent, ec)) raise(PyExc_FileNotFoundError, oneLine(e.what()));
  if (::access(parent.empty() ? "." : parent.c_str(), W_OK) != 0) raise(PyExc_PermissionError, oneLine(e.what()));
  throw e;
}

std::string KeywordNames::keywordFor(const std::string& field) const {
  const auto it = byField_.find(field);
  return it == byField_.end() ? field : it->second;
}

void KeywordNames::run(const std::function<void()>& fn) const {
  std::string message;
  try {
    fn();
    return;
  } catch (const OptionError& e) {
    message = keywordFor(e.field()) + ": " + e.problem();
  }
  raise(PyExc_ValueError, oneLine(message));
}

py::object Keywords::pop(const char* name) {
  if (!kwargs_.contains(name)) return py::none();
  py::object o = kwargs_[name];
  PyDict_DelItemString(kwargs_.ptr(), name);
  return o;
}

void Keywords::finish() const {
  for (const auto& item : kwargs_)
    raise(PyExc_TypeError,
          function_ + "() got an unexpected keyword argument '" + std::string(py::str(item.first)) + "'");
}

AnalysisKeywords takeAnalysisKeywords(Keywords& kw, KeywordNames& names, const std::string& stepKeyword) {
  AnalysisKeywords a;
  LhOptions& lh = a.options.lh;
  std::string derivative(toString(lh.derivatives.kernel)), integrator(toString(lh.integrator)),
      secondDerivative(toString(lh.secondDerivative));
  bool noRiseCriterion = !lh.gradientRiseCriterion;
  kw.take("derivative", derivative);
  kw.take("sigma", lh.derivatives.sigma);
  kw.take("radius", lh.derivatives.radius);
  kw.take("integrator", integrator);
  kw.take(stepKeyword.c_str(), lh.step);
  kw.take("max_length", lh.maxLength);
  kw.take("gradient_threshold", lh.gradientThreshold);
  kw.take("relative_threshold", lh.relativeGradientThreshold);
  kw.take("tail_threshold", lh.tailGradientThreshold);
  kw.take("tail_relative", lh.tailRelativeThreshold);
  std::string kernelUnits(toString(lh.derivatives.units));
  kw.take("kernel_units", kernelUnits);
  const auto units = parseKernelUnits(kernelUnits);
  if (!units) raise(PyExc_ValueError, "kernel_units " + kernelUnits + ": unknown kernel units (auto, mm, voxels)");
  lh.derivatives.units = *units;
  kw.take("monotonic_threshold", lh.monotonicThreshold);
  kw.take("rise_threshold", lh.gradientRiseThreshold);
  kw.take("no_rise_criterion", noRiseCriterion);
  kw.take("second_derivative", secondDerivative);
  kw.take("lh_bins", a.options.lhBins);
  kw.take("histogram_percentile", a.options.histogramPercentile);
  kw.take("tail_from_noise", a.options.tailFromNoise);
  kw.take("despike", a.options.despike);
  kw.take("kernel_from_spread", a.options.kernelFromSpread);
  kw.take("thin_layer_hints", a.options.thinLayerHints);
  // thin_layers: a list of values, (value, low, high) triples or --thin-layer's text.
  if (const py::object layers = kw.pop("thin_layers"); !layers.is_none()) {
    if (!py::isinstance<py::sequence>(layers) || py::isinstance<py::str>(layers))
      raise(PyExc_TypeError, "thin_layers: a list of values, (value, low, high) triples or 'value:low:high' texts");
    for (const py::handle item : layers) {
      ThinLayer layer;
      if (py::isinstance<py::str>(item)) {
        const std::string text = py::str(item);
        const std::optional<ThinLayer> parsed = parseThinLayer(text);
        if (!parsed) raise(PyExc_ValueError, "thin_layers: '" + text + "' is not 'value' or 'value:low:high'");
        layer = *parsed;
      } else if (py::isinstance<py::sequence>(item)) {
        const py::sequence t = py::reinterpret_borrow<py::sequence>(item);
        if (t.size() != 3) raise(PyExc_ValueError, "thin_layers: a triple is (value, low, high)");
        layer.value = t[0].cast<double>();
        layer.low = t[1].cast<double>();
        layer.high = t[2].cast<double>();
      } else {
        layer.value = item.cast<double>();
      }
      lh.thinLayers.push_back(layer);
    }
  }
  std::string method = "default";
  kw.take("method", method);
  const py::object cacheDir = kw.pop("cache_dir");
  names.add("DerivativeOptions.sigma", "sigma");
  names.add("DerivativeOptions.radius", "radius");
  names.add("LhOptions.step", stepKeyword);
  names.add("LhOptions.maxLength", "max_length");
  names.add("LhOptions.gradientThreshold", "gradient_threshold");
  names.add("LhOptions.relativeGradientThreshold", "relative_threshold");
  names.add("LhOptions.tailGradientThreshold", "tail_threshold");
  names.add("LhOptions.tailRelativeThreshold", "tail_relative");
  names.add("LhOptions.monotonicThreshold", "monotonic_threshold");
  names.add("LhOptions.gradientRiseThreshold", "rise_threshold");
  names.add("AnalysisOptions.lhBins", "lh_bins");
  names.add("AnalysisOptions.histogramPercentile", "histogram_percentile");
  names.add("AnalysisOptions.despike", "despike");
  names.add("LhOptions.thinLayers", "thin_layers");
  a.method = method;
  if (method == "thesis")
    a.options.kernelFromSpread = false, a.options.histogramPercentile = 0, a.options.lh.tailGradientThreshold = 0, a.options.tailFromNoise = false, a.options.despike = 0, lh.derivatives.units = KernelUnits::Voxels, a.options.thinLayerHints = false;
  else if (method != "default") raise(PyExc_ValueError, "method " + method + ": unknown method (default, thesis)");
  // The enumerations as the command line names them (its messages, under the keyword).
  const auto k = parseDerivativeKernel(derivative);
  if (!k)
    raise(PyExc_ValueError, "derivative " + derivative + ": unknown derivative kernel (central, sobel, gaussian)");
  lh.derivatives.kernel = *k;
  const auto integ = parseIntegrator(integrator);
  if (!integ) raise(PyExc_ValueError, "integrator " + integrator + ": unknown integrator (euler, rk2, heun)");
  lh.integrator = *integ;
  lh.gradientRiseCriterion = !noRiseCriterion;
  const auto d2 = parseSecondDerivativeMethod(secondDerivative);
  if (!d2) raise(PyExc_ValueError, "second_derivative " + secondDerivative + ": unknown method (gradmag, hessian)");
  lh.secondDerivative = *d2;
  names.run([&] { validate(a.options); });
  if (!cacheDir.is_none()) {
    const std::string dir = py::str(cacheDir);
    a.store = std::make_shared<DiskCache>(dir.empty() ? DiskCache::defaultDirectory() : std::filesystem::path(dir));
  }
  return a;
}

ClassificationOptions takeClassificationKeywords(Keywords& kw, KeywordNames& names, const std::string& method) {
  ClassificationOptions c = method == "thesis" ? thesisClassificationOptions() : ClassificationOptions{};
  std::string kernel(toString(c.meanShift.kernel));
  bool bandwidthInBins = false;
  kw.take("bandwidth", c.meanShift.bandwidth);
  kw.take("bandwidth_in_bins", bandwidthInBins);
  kw.take("kernel", kernel);
  kw.take("min_cluster_size", c.meanShift.minClusterSide);
  kw.take("min_cluster_voxels", c.meanShift.minClusterFraction);
  kw.take("mode_merge_distance", c.meanShift.modeMergeDistance);
  kw.take("stable_bandwidth", c.stableBandwidth);
  kw.take("split_connected", c.splitConnected);
  kw.take("holder_opacity", c.holderOpacity);
  kw.take("holders_apart", c.holdersApart);
  kw.take("reclaim_boundary_bins", c.reclaimBoundaryBins);
  kw.take("merge_misplaced_modes", c.mergeMisplacedModes);
  kw.take("fold_material_halos", c.foldMaterialHalos);
  kw.take("recover_boundaries", c.recoverBoundaries);
  kw.take("split_holder_necks", c.splitHolderNecks);
  kw.take("fade_occluders", c.fadeOccluders);
  kw.take("room_for_capped", c.roomForCapped);
  kw.take("opacity_by_size", c.opacitySizeExponent);
  kw.take("balance_visibility", c.visibilityExponent);
  kw.take("min_component_size", c.minComponentVoxels);
  kw.take("histogram_size", c.histogramSize);
  kw.take("mirrored", c.mirrored);
  names.add("MeanShiftOptions.bandwidth", "bandwidth");
  names.add("MeanShiftOptions.minClusterSide", "min_cluster_size");
  names.add("MeanShiftOptions.minClusterFraction", "min_cluster_voxels");
  names.add("MeanShiftOptions.modeMergeDistance", "mode_merge_distance");
  names.add("ClassificationOptions.minComponentVoxels", "min_component_size");
  names.add("ClassificationOptions.holderOpacity", "holder_opacity");
  names.add("ClassificationOptions.stableBandwidth", "stable_bandwidth");
  names.add("ClassificationOptions.opacitySizeExponent", "opacity_by_size");
  names.add("ClassificationOptions.visibilityExponent", "balance_visibility");
  names.add("ClassificationOptions.histogramSize", "histogram_size");
  names.add("ClassificationOptions.mirrored", "mirrored");
  const auto k = parseMeanShiftKernel(kernel);
  if (!k) raise(PyExc_ValueError, "kernel " + kernel + ": unknown mean shift kernel (epanechnikov, normal)");
  c.meanShift.kernel = *k;
  c.meanShift.lengthUnit = bandwidthInBins ? LengthUnit::Bins : LengthUnit::FractionOfSide;
  names.run([&] { validate(c); });
  return c;
}

Volume aliasOf(const std::shared_ptr<const Volume>& v) {
  // The library never writes a session's voxels; the pointer is mutable only because Volume's
  // storage is.
  return Volume(v->geometry(), v->type(), const_cast<std::byte*>(v->bytes()), v);
}

void checkFinite(const Volume& v, const std::string& subject) {
  if (v.type() != VoxelType::Float32) return;
  const float* d = v.data<float>();
  const int64_t n = v.voxelCount();
  int64_t bad = 0, first = -1;
  for (int64_t i = 0; i < n; ++i)
    if (!std::isfinite(d[i])) {
      if (bad++ == 0) first = i;
    }
  if (bad == 0) return;
  const Dims& dm = v.dims();
  throw InputError(subject,
                   fmt::format("{} float voxel{} NaN or infinite (the first at x={} y={} z={})", bad,
                               bad == 1 ? " is" : "s are", first % dm.x, (first / dm.x) % dm.y, first / (dm.x * dm.y)));
}

namespace {
py::dtype dtypeOf(VoxelType t) {
  return dispatchVoxelType(t, [](auto x) { return py::dtype::of<decltype(x)>(); });
}
}  // namespace

py::array volumeArray(const std::shared_ptr<const Volume>& v) {
  const Dims& d = v->dims();
  const auto s = static_cast<py::ssize_t>(voxelSize(v->type()));
  return viewOf(dtypeOf(v->type()), {d.z, d.y, d.x}, {s * d.x * d.y, s * d.x, s}, v->bytes(), v);
}

py::array viewOf(py::dtype dtype, std::vector<py::ssize_t> shape, std::vector<py::ssize_t> strides, const void* data,
                 std::shared_ptr<const void> keep, bool writeable) {
  // The capsule owns a copy of the shared_ptr: the memory lives as long as any array over it.
  auto* owner = new std::shared_ptr<const void>(std::move(keep));
  py::capsule base(owner, [](void* p) { delete static_cast<std::shared_ptr<const void>*>(p); });
  py::array a(std::move(dtype), std::move(shape), std::move(strides), data, base);
  if (!writeable) py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}

namespace {
template <class J>
py::object jsonToPython(const J& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::null:
      return py::none();
    case nlohmann::json::value_t::boolean:
      return py::bool_(j.template get<bool>());
    case nlohmann::json::value_t::number_integer:
      return py::int_(j.template get<int64_t>());
    case nlohmann::json::value_t::number_unsigned:
      return py::int_(j.template get<uint64_t>());
    case nlohmann::json::value_t::number_float:
      return py::float_(j.template get<double>());
    case nlohmann::json::value_t::string:
      return py::str(j.template get<std::string>());
    case nlohmann::json::value_t::array: {
      py::list l;
      for (const auto& e : j) l.append(jsonToPython(e));
      return l;
    }
    case nlohmann::json::value_t::object: {
      py::dict d;
      for (const auto& [k, e] : j.items()) d[py::str(k)] = jsonToPython(e);
      return d;
    }
    default:
      return py::none();
  }
}
}  // namespace

py::object toPython(const nlohmann::ordered_json& j) { return jsonToPython(j); }
py::object toPython(const nlohmann::json& j) { return jsonToPython(j); }

SessionLock::SessionLock(SessionBox& box) : box_(box) {
  if (box.holder.load() == std::this_thread::get_id())
    raise(PyExc_RuntimeError, "this analysis is busy on this thread (called from its own progress callback?)");
  // Waiting with the GIL held would deadlock against a thread that holds the session and takes the
  // GIL back to report progress.
  py::gil_scoped_release release;
  box.mutex.lock();
  box.holder.store(std::this_thread::get_id());
}

SessionLock::~SessionLock() {
  box_.holder.store(std::thread::id{});
  box_.mutex.unlock();
}

SessionLock lockSession(SessionBox& box) { return SessionLock(box); }

std::shared_ptr<SessionBox> makeSession(const VolumeHandle& v, std::shared_ptr<ArtifactStore> store) {
  checkFinite(*v.volume, v.input.path.empty() ? "volume" : v.input.path);
  return std::make_shared<SessionBox>(Session(aliasOf(v.volume), v.input, std::move(store)));
}

namespace {

// Progress from the work's threads, for the waiting thread to hand to Python.
class ProgressRelay final : public ProgressSink {
 public:
  struct Event {
    std::string stage;
    uint64_t done = 0, total = 0;
  };
  void beginStage(const std::string& name, uint64_t total) override {
    std::lock_guard lock(mutex_);
    events_.push_back({name, 0, total});
    stage_ = name;
    total_ = total;
  }
  void update(uint64_t done, uint64_t total) override {
    if (total > 0 && done >= total) return;  // the end comes once, from endStage
    std::lock_guard lock(mutex_);
    if (!events_.empty() && events_.back().stage == stage_)
      events_.back() = {stage_, done, total};
    else
      events_.push_back({stage_, done, total});
  }
  void endStage(bool completed) override {
    if (!completed) return;
    std::lock_guard lock(mutex_);
    events_.push_back({stage_, total_, total_});
  }
  std::vector<Event> take() {
    std::lock_guard lock(mutex_);
    return std::exchange(events_, {});
  }

 private:
  std::mutex mutex_;
  std::vector<Event> events_;
  std::string stage_;
  uint64_t total_ = 0;
};

}  // namespace

void runInterruptible(const std::function<void(const TaskContext&)>& work, const py::object& progress,
                      const PyCancelToken* cancel) {
  CancelToken token;
  ProgressRelay relay;
  const TaskContext ctx{&relay, &token};
  std::mutex mutex;
  std::condition_variable finished;
  bool done = false;
  std::exception_ptr failure;
  std::thread worker([&] {
    try {
      work(ctx);
    } catch (...) {
      failure = std::current_exception();
    }
    std::lock_guard lock(mutex);
    done = true;
    finished.notify_all();
  });
  std::optional<py::error_already_set> pythonError;  // from the callback or a signal handler
  for (bool end = false; !end;) {
    {
      py::gil_scoped_release release;
      std::unique_lock lock(mutex);
      end = finished.wait_for(lock, std::chrono::milliseconds(50), [&] { return done; });
    }
    if (!progress.is_none() && !pythonError) {
      for (const auto& e : relay.take()) {
        try {
          progress(e.stage, e.done, e.total);
        } catch (py::error_already_set& err) {
          pythonError.emplace(std::move(err));
          token.cancel();
          break;
        }
      }
    }
    if (cancel && cancel->token->isCancelled()) token.cancel();
    if (!pythonError && PyErr_CheckSignals() != 0) {
      // A signal handler raised (KeyboardInterrupt for Ctrl-C): stop the work, raise it after.
      pythonError.emplace();
      token.cancel();
    }
  }
  worker.join();
  // The work may have finished before it saw the token; the caller's exception wins anyway.
  if (pythonError) throw std::move(*pythonError);
  if (failure) std::rethrow_exception(failure);
}

WorkKeywords takeWorkKeywords(Keywords& kw) {
  WorkKeywords w;
  w.progress = kw.pop("progress");
  if (!w.progress.is_none() && !PyCallable_Check(w.progress.ptr()))
    raise(PyExc_TypeError, "progress: expected a callable progress(stage, done, total)");
  w.cancelObject = kw.pop("cancel");
  if (!w.cancelObject.is_none()) {
    try {
      w.cancel = w.cancelObject.cast<const PyCancelToken*>();
    } catch (const py::cast_error&) {
      raise(PyExc_TypeError, "cancel: expected an lhvis.CancelToken");
    }
  }
  return w;
}

Vec3d vec3(const py::handle& o, const char* keyword) {
  std::vector<double> v;
  try {
    v = o.cast<std::vector<double>>();
  } catch (const py::cast_error&) {
    raise(PyExc_TypeError, std::string(keyword) + ": expected three numbers (x, y, z)");
  }
  if (v.size() != 3) raise(PyExc_ValueError, std::string(keyword) + ": expected three numbers (x, y, z)");
  return {v[0], v[1], v[2]};
}

}  // namespace lhvis::python
