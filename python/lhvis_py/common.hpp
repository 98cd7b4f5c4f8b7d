#pragma once
// What the files of the Python module share: the volume and session handles, numpy views of the
// library's arrays, keyword options bound to the library's option structs, errors, and running
// work with the GIL released (progress, cancel tokens and Ctrl-C).
//
// The module is a thin layer over the session (docs/architecture.md): conversions, lifetimes and
// errors, no algorithm. Every array it returns views the library's memory, kept alive by a capsule
// that owns a shared_ptr to it, so an array outlives the Python object it came from.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "core/progress.hpp"
#include "core/volume.hpp"
#include "session/session.hpp"

namespace lhvis::python {

namespace py = pybind11;

// --- errors

// Python's ValueError, OSError or TypeError with a message (one line, as the command line prints).
[[noreturn]] void raise(PyObject* type, const std::string& message);

// Three numbers (a sequence) as a Vec3d: TypeError when o is not a sequence of numbers, ValueError
// when it has another length; both name the keyword.
Vec3d vec3(const py::handle& o, const char* keyword);
std::string oneLine(std::string s);
// Rethrows a library InputError about reading path: FileNotFoundError or PermissionError (OSError)
// when the file is missing or unreadable, else the ValueError it translates to; the message is the
// library's either way (the command line's line).
[[noreturn]] void rethrowReadError(const InputError& e, const std::string& path);
// The same for writing path: FileNotFoundError when its folder is missing.
[[noreturn]] void rethrowWriteError(const InputError& e, const std::string& path);

// Option struct fields to the keyword arguments that set them, so that an OptionError from the
// library's validate() ("MeanShiftOptions.bandwidth: 0 must be > 0") reaches the user under the
// keyword they typed ("bandwidth: 0 must be > 0"), as the command line maps them to its flags.
class KeywordNames {
 public:
  void add(const std::string& field, const std::string& keyword) { byField_[field] = keyword; }
  std::string keywordFor(const std::string& field) const;
  // Runs fn; an OptionError becomes a ValueError naming the keyword.
  void run(const std::function<void()>& fn) const;

 private:
  std::map<std::string, std::string> byField_;
};

// Keyword arguments taken one by one; what is left is a TypeError naming it (as Python reports an
// unexpected keyword argument).
class Keywords {
 public:
  Keywords(py::kwargs kwargs, std::string function) : kwargs_(std::move(kwargs)), function_(std::move(function)) {}
  // Sets value from the keyword when given; a TypeError names it when it has the wrong type.
  template <class T>
  void take(const char* name, T& value) {
    if (!kwargs_.contains(name)) return;
    py::object o = kwargs_[name];
    PyDict_DelItemString(kwargs_.ptr(), name);
    try {
      value = o.cast<T>();
    } catch (const py::cast_error&) {
      raise(PyExc_TypeError, std::string(name) + ": " + std::string(py::str(py::type::of(o).attr("__name__"))) +
                                 " is not " + typeName<T>());
    }
  }
  bool has(const char* name) const { return kwargs_.contains(name); }
  py::object pop(const char* name);
  // TypeError for a keyword nobody took.
  void finish() const;

 private:
  template <class T>
  static std::string typeName() {
    if constexpr (std::is_same_v<T, bool>)
      return "a bool";
    else if constexpr (std::is_integral_v<T>)
      return "an int";
    else if constexpr (std::is_floating_point_v<T>)
      return "a number";
    else if constexpr (std::is_same_v<T, std::string>)
      return "a str";
    else
      return "of the expected type";
  }
  py::kwargs kwargs_;
  std::string function_;
};

// --- options (the keyword arguments of analyze, trace, cluster and render, named after the
// command line's flags in snake_case, defaults from the library's structs)

struct AnalysisKeywords {
  AnalysisOptions options;
  std::string method = "default";  // method=: "thesis" also turns the clustering's additions off
  std::shared_ptr<ArtifactStore> store;  // cache_dir: a DiskCache there; none by default
};
// stepKeyword: "step" (analyze, trace) or "lh_step" (render, where step is the sample distance).
AnalysisKeywords takeAnalysisKeywords(Keywords& kw, KeywordNames& names, const std::string& stepKeyword = "step");
// method: the analysis' (AnalysisKeywords::method): "thesis" makes balance_visibility 0 unless given.
ClassificationOptions takeClassificationKeywords(Keywords& kw, KeywordNames& names, const std::string& method = "default");

// --- volumes

// A volume and where it came from; the voxels are shared with every session made from it.
struct VolumeHandle {
  std::shared_ptr<const Volume> volume;
  SessionInput input;
  std::vector<std::string> notes;  // what the reader converted
};
// A volume over the same voxels (no copy), owning a reference to them: what a session is given.
Volume aliasOf(const std::shared_ptr<const Volume>& v);
// InputError when a float32 volume holds NaN or infinite voxels (the readers' check and message;
// a numpy array may change after it became a volume).
void checkFinite(const Volume& v, const std::string& subject);
// A numpy view of the volume's voxels, (z, y, x), read-only.
py::array volumeArray(const std::shared_ptr<const Volume>& v);

// --- numpy views

// An array over data (strides in bytes) that keeps keep alive; read-only.
py::array viewOf(py::dtype dtype, std::vector<py::ssize_t> shape, std::vector<py::ssize_t> strides, const void* data,
                 std::shared_ptr<const void> keep, bool writeable = false);
template <class T>
py::array viewOf(std::vector<py::ssize_t> shape, std::vector<py::ssize_t> strides, const T* data,
                 std::shared_ptr<const void> keep, bool writeable = false) {
  return viewOf(py::dtype::of<T>(), std::move(shape), std::move(strides), data, std::move(keep), writeable);
}
// JSON (nlohmann) as Python dicts, lists, str, int, float, bool and None.
py::object toPython(const nlohmann::ordered_json& j);
py::object toPython(const nlohmann::json& j);

// --- sessions

// A session and the mutex that makes Python threads take turns with it (a Session is used from one
// thread at a time). Lock it with lockSession, which waits with the GIL released.
struct SessionBox {
  explicit SessionBox(Session s) : session(std::move(s)) {}
  std::mutex mutex;
  std::atomic<std::thread::id> holder{};  // the thread that holds mutex
  Session session;
};
// Holds a SessionBox's mutex (and says which thread does).
class SessionLock {
 public:
  explicit SessionLock(SessionBox& box);
  ~SessionLock();
  SessionLock(const SessionLock&) = delete;
  SessionLock& operator=(const SessionLock&) = delete;

 private:
  SessionBox& box_;
};
// RuntimeError when this thread holds it already (a progress callback that calls back into the
// analysis it reports on would otherwise wait for itself).
SessionLock lockSession(SessionBox& box);
std::shared_ptr<SessionBox> makeSession(const VolumeHandle& v, std::shared_ptr<ArtifactStore> store);

// --- long work

// A cancel token a Python caller can set from any thread (lhvis.CancelToken).
struct PyCancelToken {
  std::shared_ptr<CancelToken> token = std::make_shared<CancelToken>();
};

// Runs work(ctx) on a thread of its own while this thread, with the GIL released, waits for it;
// every 50 ms it takes the GIL again to call progress(stage, done, total) (when not None), to look
// at the caller's cancel token and to run Python's signal handlers (Ctrl-C). A set token, an
// exception from the callback or a KeyboardInterrupt cancels the work through ctx's token; the
// work unwinds as a CancelledError and this raises lhvis.CancelledError, the callback's
// exception or KeyboardInterrupt. Other exceptions of the work are rethrown as they are.
void runInterruptible(const std::function<void(const TaskContext&)>& work, const py::object& progress,
                      const PyCancelToken* cancel);
// progress and cancel from the keyword arguments (progress=, cancel=).
struct WorkKeywords {
  py::object progress = py::none();
  py::object cancelObject = py::none();  // keeps the token alive
  const PyCancelToken* cancel = nullptr;
};
WorkKeywords takeWorkKeywords(Keywords& kw);

// A transfer function (lhvis.TransferFunction): 1D, 2D or LH.
struct TfHandle {
  TransferFunction tf;
};

// An analysis: its session (shared with the classifications made from it) and its result.
struct AnalysisHandle {
  std::shared_ptr<SessionBox> box;
  std::shared_ptr<const AnalysisResult> result;
  VolumeHandle volume;
  std::string method = "default";  // analyze's method=
};
struct ClassificationHandle {
  std::shared_ptr<SessionBox> box;
  std::shared_ptr<const Classification> classification;
  std::shared_ptr<const AnalysisResult> analysis;
};

// The module's parts.
void bindVolumes(py::module_& m);
void bindAnalysis(py::module_& m);
void bindRender(py::module_& m);

// lhvis.CancelledError (set by bindVolumes).
extern PyObject* cancelledError;

}  // namespace lhvis::python
