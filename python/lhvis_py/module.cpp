// The module `lhvis`: errors, volumes (read, write, from numpy arrays, phantoms), threads.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <new>

#include "common.hpp"
#include "core/parallel.hpp"
#include "core/phantom.hpp"
#include "io/volume_io.hpp"
#include "io/writers.hpp"

namespace lhvis::python {
namespace {

namespace fs = std::filesystem;

// "PATH: PROBLEM" for a filesystem_error, as the command line prints it.
std::string filesystemProblem(const fs::filesystem_error& e) {
  std::string subject = e.path1().string();
  if (!e.path2().empty()) subject += " -> " + e.path2().string();
  const std::string problem = e.code() ? e.code().message() : std::string(e.what());
  return subject.empty() ? problem : subject + ": " + problem;
}

// The library's errors as Python's: bad input ValueError (OSError where a file cannot be found or
// written, see read and write), cancellation lhvis.CancelledError, out of memory MemoryError.
void translateErrors(std::exception_ptr p) {
  try {
    if (p) std::rethrow_exception(p);
  } catch (const InputError& e) {
    PyErr_SetString(PyExc_ValueError, oneLine(e.what()).c_str());
  } catch (const CancelledError& e) {
    PyErr_SetString(cancelledError, e.what());
  } catch (const fs::filesystem_error& e) {
    PyErr_SetString(PyExc_OSError, oneLine(filesystemProblem(e)).c_str());
  } catch (const Error& e) {
    PyErr_SetString(PyExc_RuntimeError, oneLine(e.what()).c_str());
  }
}

Mat3d mat3(const py::handle& o) {
  py::array_t<double, py::array::c_style | py::array::forcecast> a;
  try {
    a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(o);
  } catch (const py::error_already_set&) {
  }
  if (!a || a.ndim() != 2 || a.shape(0) != 3 || a.shape(1) != 3)
    raise(PyExc_ValueError, "direction: expected a 3x3 matrix whose columns are the world directions of x, y, z");
  Mat3d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.m[r][c] = a.at(r, c);
  return m;
}

py::array directionArray(const Mat3d& m) {
  py::array_t<double> a({3, 3});
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a.mutable_at(r, c) = m.m[r][c];
  return a;
}

std::optional<VoxelType> voxelTypeOfDtype(const py::dtype& d) {
  if (d.kind() == 'f' && d.itemsize() == 4) return VoxelType::Float32;
  if (d.kind() == 'u') {
    if (d.itemsize() == 1) return VoxelType::UInt8;
    if (d.itemsize() == 2) return VoxelType::UInt16;
    if (d.itemsize() == 4) return VoxelType::UInt32;
  }
  if (d.kind() == 'i') {
    if (d.itemsize() == 1) return VoxelType::Int8;
    if (d.itemsize() == 2) return VoxelType::Int16;
    if (d.itemsize() == 4) return VoxelType::Int32;
  }
  return std::nullopt;
}

// The numpy array as a volume. A C-contiguous, aligned, native-order array of a voxel type is
// wrapped without a copy, the array kept alive by the volume; float64 is converted to float32 (a
// copy, as the readers convert float64 files). Anything else is a ValueError.
VolumeHandle volumeFromArray(const py::handle& object, const std::optional<Vec3d>& spacing,
                             const std::optional<Vec3d>& origin, const std::optional<Mat3d>& direction) {
  if (!py::isinstance<py::array>(object)) raise(PyExc_TypeError, "array: expected a numpy array (z, y, x)");
  py::array a = py::reinterpret_borrow<py::array>(object);
  if (a.ndim() != 3) raise(PyExc_ValueError, fmt::format("array: expected 3 dimensions (z, y, x), got {}", a.ndim()));
  if (a.shape(0) < 1 || a.shape(1) < 1 || a.shape(2) < 1)
    raise(PyExc_ValueError, fmt::format("array: every side must be at least 1, got shape ({}, {}, {})", a.shape(0),
                                        a.shape(1), a.shape(2)));
  const py::dtype dt = a.dtype();
  const bool isFloat64 = dt.kind() == 'f' && dt.itemsize() == 8;
  std::optional<VoxelType> type = isFloat64 ? VoxelType::Float32 : voxelTypeOfDtype(dt);
  if (!type)
    raise(PyExc_ValueError,
          fmt::format("array: unsupported dtype {} (uint8, int8, uint16, int16, uint32, int32, float32; "
                      "float64 is converted to float32)",
                      std::string(py::str(dt.attr("name")))));
  if (std::string(py::str(dt.attr("byteorder"))) == ">")
    raise(PyExc_ValueError, "array: big-endian dtype (convert with a.astype(a.dtype.newbyteorder('=')))");
  if (!(a.flags() & py::array::c_style))
    raise(PyExc_ValueError, "array: not C-contiguous (np.ascontiguousarray(a) makes a copy that is)");
  Geometry g;
  g.dims = {a.shape(2), a.shape(1), a.shape(0)};
  if (spacing) g.spacing = *spacing;
  if (origin) g.origin = *origin;
  if (direction) g.direction = *direction;
  for (int i = 0; i < 3; ++i)
    if (!(g.spacing[i] > 0) || !std::isfinite(g.spacing[i]))
      raise(PyExc_ValueError,
            fmt::format("spacing: {} {} {}: must be positive and finite", g.spacing.x, g.spacing.y, g.spacing.z));
  VolumeHandle h;
  h.input.format = "memory";
  const bool aligned = (reinterpret_cast<uintptr_t>(a.data()) % static_cast<uintptr_t>(dt.itemsize())) == 0;
  if (isFloat64 || !aligned) {
    Volume v(g, *type);
    if (isFloat64) {
      const double* src = static_cast<const double*>(a.data());
      float* dst = v.data<float>();
      for (int64_t i = 0; i < v.voxelCount(); ++i) dst[i] = static_cast<float>(src[i]);
      h.notes.push_back("float64 voxels converted to float32");
    } else {
      std::memcpy(v.mutableBytes(), a.data(), v.byteSize());
      h.notes.push_back("unaligned array copied");
    }
    h.volume = std::make_shared<const Volume>(std::move(v));
  } else {
    // The array stays alive as long as the volume; releasing it takes the GIL, since the last
    // reference may go on another thread.
    std::shared_ptr<const void> owner(new py::object(a), [](const void* p) {
      py::gil_scoped_acquire gil;
      delete static_cast<const py::object*>(p);
    });
    h.volume = std::make_shared<const Volume>(
        Volume(g, *type, static_cast<std::byte*>(const_cast<void*>(a.data())), std::move(owner)));
  }
  checkFinite(*h.volume, "array");
  return h;
}

// A path argument: str or os.PathLike.
std::string pathOf(const py::handle& o, const char* keyword) {
  try {
    return py::str(py::module_::import("os").attr("fspath")(o));
  } catch (const py::error_already_set&) {
    raise(PyExc_TypeError, std::string(keyword) + ": expected a path (str or os.PathLike)");
  }
}

VolumeHandle readPath(const std::string& path, const std::optional<std::string>& raw,
                      const std::optional<std::string>& series, const std::optional<Vec3d>& spacing,
                      const WorkKeywords& work) {
  ReadOptions ro;
  if (raw) {
    try {
      ro.raw = parseRawSpec(*raw);
    } catch (const InputError& e) {
      throw InputError(path, e.what());
    }
  }
  ro.spacing = spacing;
  if (series) ro.dicomSeries = *series;
  VolumeHandle h;
  ReadReport report;
  std::optional<Volume> v;
  try {
    runInterruptible([&](const TaskContext& ctx) { v.emplace(readVolume(path, ro, &report, ctx)); }, work.progress,
                     work.cancel);
  } catch (const InputError& e) {
    rethrowReadError(e, path);
  }
  h.volume = std::make_shared<const Volume>(std::move(*v));
  h.input = {path, report.format, ro};
  h.notes = report.notes;
  return h;
}

}  // namespace

void bindVolumes(py::module_& m) {
  static py::exception<CancelledError> cancelled(m, "CancelledError", PyExc_Exception);
  cancelledError = cancelled.ptr();
  py::register_exception_translator(&translateErrors);
  m.attr("CancelledError").attr("__doc__") =
      "Raised when a CancelToken passed as cancel= was set while the work ran (nothing half-done is kept).";

  py::class_<PyCancelToken>(m, "CancelToken", R"(A token that cancels long work (analyze, cluster, trace, render,
read) from any thread: pass it as cancel=token and call token.cancel(); the work stops at its next
progress step and raises lhvis.CancelledError.)")
      .def(py::init<>())
      .def(
          "cancel", [](PyCancelToken& t) { t.token->cancel(); }, "Ask the work that holds this token to stop.")
      .def_property_readonly("cancelled", [](const PyCancelToken& t) { return t.token->isCancelled(); });

  py::class_<VolumeHandle>(m, "Volume", R"(A 3D scalar volume: voxels in their native type and the geometry that
maps indices to world (LPS) millimetres, world = origin + direction @ (spacing * (x, y, z)).

Volume(array, spacing=(1, 1, 1), origin=(0, 0, 0), direction=identity) wraps a numpy array of shape
(z, y, x) (x fastest, the order of the files) without a copy when it is C-contiguous, aligned, in
native byte order and of a voxel type (uint8, int8, uint16, int16, uint32, int32, float32); the
volume keeps the array alive. float64 is converted to float32 (a copy; see notes). Other arrays
raise ValueError, as do NaN or infinite float voxels. spacing and origin are given in (x, y, z)
order, as on the command line; direction's columns are the world directions of x, y and z.

The volume does not copy the array: change its voxels only while no analysis runs on it (each
analyze, trace or render looks at the voxels as they are when it starts).)")
      .def(py::init([](const py::handle& array, const std::optional<py::object>& spacing,
                       const std::optional<py::object>& origin, const std::optional<py::object>& direction) {
             return volumeFromArray(array, spacing ? std::optional(vec3(*spacing, "spacing")) : std::nullopt,
                                    origin ? std::optional(vec3(*origin, "origin")) : std::nullopt,
                                    direction ? std::optional(mat3(*direction)) : std::nullopt);
           }),
           py::arg("array"), py::kw_only(), py::arg("spacing") = py::none(), py::arg("origin") = py::none(),
           py::arg("direction") = py::none())
      .def_property_readonly(
          "array", [](const VolumeHandle& h) { return volumeArray(h.volume); },
          "The voxels as a read-only numpy array (z, y, x) over the volume's memory (no copy).")
      .def_property_readonly(
          "shape",
          [](const VolumeHandle& h) {
            const Dims& d = h.volume->dims();
            return py::make_tuple(d.z, d.y, d.x);
          },
          "(z, y, x), the array's shape.")
      .def_property_readonly(
          "dims",
          [](const VolumeHandle& h) {
            const Dims& d = h.volume->dims();
            return py::make_tuple(d.x, d.y, d.z);
          },
          "(x, y, z) voxels, the command line's order.")
      .def_property_readonly(
          "dtype", [](const VolumeHandle& h) { return std::string(toString(h.volume->type())); },
          "The voxel type's name (uint8, int16, float32, ...).")
      .def_property_readonly(
          "spacing",
          [](const VolumeHandle& h) {
            const Vec3d& s = h.volume->geometry().spacing;
            return py::make_tuple(s.x, s.y, s.z);
          },
          "Voxel spacing in mm, (x, y, z).")
      .def_property_readonly(
          "origin",
          [](const VolumeHandle& h) {
            const Vec3d& o = h.volume->geometry().origin;
            return py::make_tuple(o.x, o.y, o.z);
          },
          "World position of voxel (0, 0, 0) in mm (LPS).")
      .def_property_readonly(
          "direction", [](const VolumeHandle& h) { return directionArray(h.volume->geometry().direction); },
          "3x3 direction cosines (a copy); column i is the world direction of axis i (x, y, z).")
      .def_property_readonly(
          "range",
          [](const VolumeHandle& h) {
            const ValueRange r = h.volume->range();
            return py::make_tuple(r.min, r.max);
          },
          "(min, max) voxel value.")
      .def_property_readonly(
          "path", [](const VolumeHandle& h) { return h.input.path; }, "The file it was read from ('' for an array).")
      .def_property_readonly(
          "format", [](const VolumeHandle& h) { return h.input.format; },
          "The reader's name for the format (NRRD, MetaImage, NIfTI, DICOM series, raw; memory).")
      .def_property_readonly(
          "notes", [](const VolumeHandle& h) { return h.notes; }, "What the reader converted.")
      .def("__repr__", [](const VolumeHandle& h) {
        const Geometry& g = h.volume->geometry();
        return fmt::format("lhvis.Volume({}x{}x{} {}, spacing {:g} {:g} {:g}, {})", g.dims.x, g.dims.y, g.dims.z,
                           toString(h.volume->type()), g.spacing.x, g.spacing.y, g.spacing.z,
                           h.input.path.empty() ? h.input.format : h.input.path);
      });

  m.def(
      "read",
      [](const py::object& path, const std::optional<std::string>& raw, const std::optional<std::string>& series,
         const std::optional<py::object>& spacing, py::kwargs kwargs) {
        Keywords kw(std::move(kwargs), "read");
        const WorkKeywords work = takeWorkKeywords(kw);
        kw.finish();
        return readPath(pathOf(path, "path"), raw, series,
                        spacing ? std::optional(vec3(*spacing, "spacing")) : std::nullopt, work);
      },
      py::arg("path"), py::kw_only(), py::arg("raw") = py::none(), py::arg("series") = py::none(),
      py::arg("spacing") = py::none(),
      R"(Read a volume: .nrrd/.nhdr, .mha/.mhd, .nii/.nii.gz, a DICOM folder, or a headerless raw file with
raw="DIMS:TYPE[:little|big][:skip=BYTES]" (e.g. "256x256x113:uint16:big") and spacing=(x, y, z).
series= picks the SeriesInstanceUID of a DICOM folder with several. The readers and their checks
are the command line's; a bad file raises ValueError with its message, a missing one
FileNotFoundError. Volume.array views the voxels read, without a copy. progress= and cancel= as
for analyze.)");

  m.def(
      "write",
      [](const py::object& path, const py::object& data, const std::optional<py::object>& spacing,
         const std::optional<py::object>& origin, const std::optional<py::object>& direction) {
        const std::string p = pathOf(path, "path");
        VolumeHandle h;
        if (py::isinstance<VolumeHandle>(data)) {
          if (spacing || origin || direction)
            raise(PyExc_TypeError, "write: spacing, origin and direction are for arrays (a Volume has its own)");
          h = data.cast<VolumeHandle>();
        } else {
          h = volumeFromArray(data, spacing ? std::optional(vec3(*spacing, "spacing")) : std::nullopt,
                              origin ? std::optional(vec3(*origin, "origin")) : std::nullopt,
                              direction ? std::optional(mat3(*direction)) : std::nullopt);
        }
        try {
          py::gil_scoped_release release;
          writeVolume(p, *h.volume);
        } catch (const InputError& e) {
          rethrowWriteError(e, p);
        }
      },
      py::arg("path"), py::arg("data"), py::kw_only(), py::arg("spacing") = py::none(), py::arg("origin") = py::none(),
      py::arg("direction") = py::none(),
      R"(Write a Volume or a numpy array (z, y, x; as for Volume(array, ...)) by extension: .nrrd (gzip) or
.mha/.mhd (MetaImage, compressed), atomically (a temporary name, renamed).)");

  m.def(
      "phantom",
      [](const std::string& kind, const py::object& size, const std::optional<py::object>& spacing, double blur,
         double noise, int64_t seed, const std::string& type, double tilt, double layer) {
        PhantomOptions p;
        const auto k = parsePhantomKind(kind);
        if (!k) raise(PyExc_ValueError, "kind " + kind + ": unknown phantom (nested, balls, junction, container, thinlayer, five, head)");
        p.kind = *k;
        std::vector<int64_t> dims;
        if (py::isinstance<py::int_>(size))
          dims = {size.cast<int64_t>()};
        else {
          try {
            dims = size.cast<std::vector<int64_t>>();
          } catch (const py::cast_error&) {
            raise(PyExc_TypeError, "size: expected N or (x, y, z)");
          }
        }
        if (dims.size() == 1)
          p.dims = {dims[0], dims[0], dims[0]};
        else if (dims.size() == 3)
          p.dims = {dims[0], dims[1], dims[2]};
        else
          raise(PyExc_ValueError, "size: give one size N or three sizes (x, y, z)");
        if (spacing) p.spacing = vec3(*spacing, "spacing");
        p.blurSigma = blur;
        p.noiseFraction = noise;
        p.tiltDegrees = tilt;
        p.layerVoxels = layer;
        if (seed < 0) raise(PyExc_ValueError, fmt::format("seed: {} must not be negative", seed));
        p.seed = static_cast<uint64_t>(seed);
        const auto t = parseVoxelType(type);
        if (!t)
          raise(PyExc_ValueError,
                "type " + type + ": unsupported voxel type (uint8 int8 uint16 int16 uint32 int32 float32)");
        p.type = *t;
        KeywordNames names;
        names.add("PhantomOptions.dims", "size");
        names.add("PhantomOptions.spacing", "spacing");
        names.add("PhantomOptions.blurSigma", "blur");
        names.add("PhantomOptions.noiseFraction", "noise");
        names.add("PhantomOptions.tiltDegrees", "tilt");
        names.add("PhantomOptions.layerVoxels", "layer");
        std::optional<Volume> v;
        names.run([&] {
          py::gil_scoped_release release;
          v.emplace(makePhantom(p));
        });
        VolumeHandle h;
        h.volume = std::make_shared<const Volume>(std::move(*v));
        h.input.format = "memory";
        return h;
      },
      py::arg("kind") = "nested", py::kw_only(), py::arg("size") = 64, py::arg("spacing") = py::none(),
      py::arg("blur") = 1.0, py::arg("noise") = 0.015, py::arg("seed") = 1, py::arg("type") = "uint8",
      py::arg("tilt") = 0.0, py::arg("layer") = PhantomOptions{}.layerVoxels,
      R"(A synthetic CT-like volume with known materials, as `lhvis phantom` writes it: kind nested (air,
tissue, bone spheres), balls, junction, container, thinlayer (bone under a 1.5-voxel skin), five (five materials) or head (a skull round a brain under a scalp 1.5 voxels thick on top); size N or (x, y, z); spacing (x, y, z) mm;
blur (point spread sigma, voxels); noise (fraction of the air-bone contrast); seed; type; tilt (the
container only: its holder turned by this many degrees about y, 0 to 12); layer (the thinlayer and the head only:
its skin's thickness in voxels of the smallest spacing, 1 to 16).)");

  m.def(
      "set_threads",
      [](int n) {
        if (n < 0 || n > 1024)
          raise(PyExc_ValueError, fmt::format("threads: {} is outside 0..1024 threads (0: all cores)", n));
        setThreadCount(n);
      },
      py::arg("threads"),
      "Worker threads for all later work (0: all cores), as --threads; results are identical for any count.");
  m.def("threads", &threadCount, "The worker thread count in use.");
}

}  // namespace lhvis::python

PYBIND11_MODULE(lhvis, m) {
  m.doc() = R"(lhvis: classify and render CT/MRI volumes by LH histograms and mean shift.

    vol = lhvis.read("scan.nrrd")             # or lhvis.Volume(numpy_array, spacing=(x, y, z))
    a = lhvis.analyze(vol)                    # derivatives, LH values, histograms
    c = a.cluster(bandwidth=0.2)              # mean shift clusters, a label per voxel
    img = lhvis.render(a, "auto", width=512)  # (h, w, 4) uint8

Keyword options are the command line's flags in snake_case with the library's defaults; bad values
raise ValueError with the command line's message under the keyword's name. Arrays view the
library's memory without copying and stay valid after the object they came from is gone.)";
  m.attr("__version__") = LHVIS_VERSION;
  lhvis::python::bindVolumes(m);
  lhvis::python::bindAnalysis(m);
  lhvis::python::bindRender(m);
}
