// lhvis.render, lhvis.TransferFunction and lhvis.write_png: frames of the CPU ray caster through
// the session, as `lhvis render` makes them.
#include <array>
#include <cstring>
#include <filesystem>

#include "common.hpp"
#include "io/png.hpp"
#include "tf/tf_json.hpp"

namespace lhvis::python {
namespace {

namespace fs = std::filesystem;

std::string pathText(const py::handle& o, const char* keyword) {
  try {
    return py::str(py::module_::import("os").attr("fspath")(o));
  } catch (const py::error_already_set&) {
    raise(PyExc_TypeError, std::string(keyword) + ": expected a path (str or os.PathLike)");
  }
}

TransferFunction loadTf(const std::string& path, const std::string& preset) {
  try {
    return loadTransferFunction(path, preset);
  } catch (const InputError& e) {
    rethrowReadError(e, path);
  }
}

CompositingMode parseMode(const std::string& m) {
  if (m == "dvr" || m == "ftb") return CompositingMode::FrontToBack;
  if (m == "btf") return CompositingMode::BackToFront;
  if (m == "mip") return CompositingMode::MaximumIntensity;
  raise(PyExc_ValueError,
        "mode " + m + ": unknown mode (dvr: front-to-back, btf: back-to-front, mip: maximum intensity)");
}

// black, white, transparent, #rrggbb[aa], or (r, g, b[, a]) in [0, 1] (the range checked by
// validate(RenderOptions)).
Color4 parseBackground(const py::handle& o) {
  if (py::isinstance<py::str>(o)) {
    const std::string s = py::str(o);
    if (s == "black") return {0, 0, 0, 1};
    if (s == "white") return {1, 1, 1, 1};
    if (s == "transparent") return {0, 0, 0, 0};
    if (!s.empty() && s[0] == '#' && (s.size() == 7 || s.size() == 9) &&
        s.find_first_not_of("0123456789abcdefABCDEF", 1) == std::string::npos) {
      float c[4] = {0, 0, 0, 1};
      for (std::size_t i = 1, k = 0; i < s.size(); i += 2, ++k)
        c[k] = static_cast<float>(std::stoi(s.substr(i, 2), nullptr, 16)) / 255.0f;
      return {c[0], c[1], c[2], c[3]};
    }
    raise(PyExc_ValueError, "background " + s + ": expected black, white, transparent, #rrggbb[aa] or (r, g, b[, a])");
  }
  std::vector<float> v;
  try {
    v = o.cast<std::vector<float>>();
  } catch (const py::cast_error&) {
    raise(PyExc_TypeError, "background: expected a name, #rrggbb[aa] or (r, g, b[, a])");
  }
  if (v.size() != 3 && v.size() != 4)
    raise(PyExc_ValueError, "background: expected three or four numbers (r, g, b[, a])");
  return {v[0], v[1], v[2], v.size() == 4 ? v[3] : 1.0f};
}

py::array imageArray(Image8 image, bool writeable) {
  auto owned = std::make_shared<Image8>(std::move(image));
  const auto w = static_cast<py::ssize_t>(owned->width), c = static_cast<py::ssize_t>(owned->channels);
  return viewOf<uint8_t>({owned->height, w, c}, {w * c, c, 1}, owned->pixels.data(), owned, writeable);
}

struct RenderArgs {
  RenderOptions options;
  OrbitCamera camera;
};

}  // namespace

void bindRender(py::module_& m) {
  py::class_<TfHandle>(m, "TransferFunction", R"(A transfer function: 1D (intensity), 2D (intensity x |grad f|) or
LH (the clusters' regions of the LH histogram). Load one (lhvis-tf JSON or a ParaView preset), make
a 1D one from points, or take a classification's automatic one.)")
      .def_static(
          "load",
          [](const py::object& path, const std::string& preset) {
            return TfHandle{loadTf(pathText(path, "path"), preset)};
          },
          py::arg("path"), py::arg("preset") = "",
          "An lhvis-tf JSON file (1d, 2d, lh) or a ParaView preset (preset: its Name).")
      .def_static(
          "from_json",
          [](const std::string& text) { return TfHandle{transferFunctionFromString(text, "transfer function")}; },
          py::arg("text"), "From lhvis-tf JSON text.")
      .def_static(
          "intensity",
          [](const std::vector<std::array<double, 5>>& points, const std::string& name) {
            TransferFunction1D tf;
            tf.name = name;
            for (const auto& p : points)
              tf.points.push_back({p[0],
                                   {static_cast<float>(p[1]), static_cast<float>(p[2]), static_cast<float>(p[3]),
                                    static_cast<float>(p[4])}});
            validateTf1D(tf, "points");
            return TfHandle{std::move(tf)};
          },
          py::arg("points"), py::arg("name") = "",
          "A 1D function from (value, r, g, b, opacity) points sorted by value (colours and opacity in [0, 1]).")
      .def(
          "to_json", [](const TfHandle& t) { return transferFunctionToString(t.tf); }, "lhvis-tf JSON text.")
      .def(
          "save",
          [](const TfHandle& t, const py::object& path) {
            const std::string p = pathText(path, "path");
            try {
              saveTransferFunction(p, t.tf);
            } catch (const InputError& e) {
              rethrowWriteError(e, p);
            }
          },
          py::arg("path"), "Write lhvis-tf JSON (atomically).")
      .def_property_readonly(
          "kind", [](const TfHandle& t) { return std::string(toString(kindOf(t.tf))); }, "'1d', '2d' or 'lh'.")
      .def("__repr__",
           [](const TfHandle& t) { return fmt::format("lhvis.TransferFunction({})", toString(kindOf(t.tf))); });

  const RenderOptions ro;
  const OrbitCamera cam;
  m.def(
      "render",
      [](const py::object& source, const py::object& tf, int width, int height, const std::string& mode, double azimuth,
         double elevation, double roll, double zoom, double fov, bool ortho, const std::optional<py::object>& front,
         const std::optional<py::object>& up, double step, bool noShading, const std::string& gradient,
         const py::object& background, const std::optional<py::object>& light, bool noEarlyTermination, bool noSkipping,
         const std::string& preset, py::kwargs kwargs) {
        KeywordNames names;
        for (const auto& [field, keyword] : {std::pair{"RenderOptions.size", "width/height"},
                                             {"RenderOptions.step", "step"},
                                             {"RenderOptions.background", "background"},
                                             {"RenderOptions.lightDirection", "light"},
                                             {"OrbitCamera.zoom", "zoom"},
                                             {"OrbitCamera.fovDeg", "fov"},
                                             {"OrbitCamera.azimuthDeg", "azimuth"},
                                             {"OrbitCamera.elevationDeg", "elevation"},
                                             {"OrbitCamera.rollDeg", "roll"},
                                             {"OrbitCamera.front", "front/up"}})
          names.add(field, keyword);
        RenderArgs r;
        r.options.width = width;
        r.options.height = height;
        r.options.mode = parseMode(mode);
        r.options.step = step;
        r.options.shading = !noShading;
        r.options.background = parseBackground(background);
        r.options.earlyRayTermination = !noEarlyTermination;
        r.options.emptySpaceSkipping = !noSkipping;
        if (gradient == "on-the-fly")
          r.options.onTheFlyGradient = true;
        else if (gradient != "precomputed")
          raise(PyExc_ValueError, "gradient " + gradient + ": expected precomputed or on-the-fly");
        if (light) r.options.lightDirection = vec3(*light, "light");
        r.camera.projection = ortho ? Projection::Orthographic : Projection::Perspective;
        r.camera.azimuthDeg = azimuth;
        r.camera.elevationDeg = elevation;
        r.camera.rollDeg = roll;
        r.camera.zoom = zoom;
        r.camera.fovDeg = fov;
        if (front) r.camera.front = vec3(*front, "front");
        if (up) r.camera.up = vec3(*up, "up");
        names.run([&] {
          validate(r.options);
          validate(r.camera);
        });

        Keywords kw(std::move(kwargs), "render");
        std::shared_ptr<SessionBox> box;
        std::optional<ClassificationOptions> co;
        if (py::isinstance<VolumeHandle>(source)) {
          AnalysisKeywords ak = takeAnalysisKeywords(kw, names, "lh_step");
          co = takeClassificationKeywords(kw, names, ak.method);
          box = makeSession(source.cast<const VolumeHandle&>(), ak.store);
          names.run([&] { box->session.setAnalysisOptions(ak.options); });
        } else if (py::isinstance<AnalysisHandle>(source)) {
          co = takeClassificationKeywords(kw, names, source.cast<const AnalysisHandle&>().method);
          box = source.cast<const AnalysisHandle&>().box;
        } else if (py::isinstance<ClassificationHandle>(source)) {
          const auto& c = source.cast<const ClassificationHandle&>();
          co = c.classification->options;
          box = c.box;
        } else {
          raise(PyExc_TypeError, "render: expected a Volume, an Analysis or a Classification");
        }
        const WorkKeywords work = takeWorkKeywords(kw);
        kw.finish();
        // auto: the automatic LH function of the clustering, as --tf auto; a path: lhvis-tf JSON
        // or a ParaView preset; or a TransferFunction.
        std::optional<TransferFunction> function;
        if (py::isinstance<TfHandle>(tf))
          function = tf.cast<const TfHandle&>().tf;
        else {
          const std::string t = pathText(tf, "tf");
          if (t != "auto") function = loadTf(t, preset);
        }
        auto lock = lockSession(*box);
        box->session.setClassificationOptions(*co);
        if (function)
          box->session.setTransferFunction(*function);
        else
          box->session.useAutomaticTransferFunction();
        std::optional<RenderResult> result;
        names.run([&] {
          runInterruptible([&](const TaskContext& ctx) { result = box->session.render(r.camera, r.options, ctx); },
                           work.progress, work.cancel);
        });
        return imageArray(std::move(result->image), true);
      },
      py::arg("source"), py::arg("tf") = "auto", py::kw_only(), py::arg("width") = ro.width,
      py::arg("height") = ro.height, py::arg("mode") = "dvr", py::arg("azimuth") = cam.azimuthDeg,
      py::arg("elevation") = cam.elevationDeg, py::arg("roll") = cam.rollDeg, py::arg("zoom") = cam.zoom,
      py::arg("fov") = cam.fovDeg, py::arg("ortho") = false, py::arg("front") = py::none(), py::arg("up") = py::none(),
      py::arg("step") = ro.step, py::arg("no_shading") = !ro.shading, py::arg("gradient") = "precomputed",
      py::arg("background") = "black", py::arg("light") = py::none(),
      py::arg("no_early_termination") = !ro.earlyRayTermination, py::arg("no_skipping") = !ro.emptySpaceSkipping,
      py::arg("preset") = "",
      R"(Render one frame with the CPU ray caster, as `lhvis render`; returns (height, width, 4) uint8 RGBA
(straight alpha, rows top to bottom; the array owns the frame).

source: a Volume (analysed as needed, with the keywords of analyze, lh_step for its step, and of
cluster()), an Analysis (the classification keywords of cluster()) or a Classification. tf: "auto"
(the automatic LH function of the clustering, as --tf auto), a path to lhvis-tf JSON or a ParaView
preset (preset= names one in a list), or a TransferFunction. The rest are render's flags: width,
height, mode (dvr, btf, mip), azimuth, elevation, roll, zoom, fov, ortho, front and up (world
directions), step (sample distance in voxels), no_shading, gradient (precomputed, on-the-fly),
background (black, white, transparent, #rrggbb[aa] or (r, g, b[, a])), light, no_early_termination,
no_skipping; progress= and cancel= as for analyze.)");

  m.def(
      "write_png",
      [](const py::object& path, const py::array& image) {
        if (!py::isinstance<py::array_t<uint8_t>>(image) || image.dtype().kind() != 'u' ||
            image.dtype().itemsize() != 1)
          raise(PyExc_ValueError, "image: expected a uint8 array");
        if (image.ndim() != 2 && image.ndim() != 3)
          raise(PyExc_ValueError, "image: expected (height, width) or (height, width, channels)");
        const int channels = image.ndim() == 2 ? 1 : static_cast<int>(image.shape(2));
        if (channels != 1 && channels != 3 && channels != 4)
          raise(PyExc_ValueError, "image: expected 1, 3 or 4 channels");
        if (image.shape(0) < 1 || image.shape(1) < 1 || image.shape(0) > kMaxImageSide ||
            image.shape(1) > kMaxImageSide)
          raise(PyExc_ValueError, fmt::format("image: sides must be in [1, {}]", kMaxImageSide));
        const auto a = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>::ensure(image);
        Image8 img(static_cast<int>(image.shape(1)), static_cast<int>(image.shape(0)), channels);
        std::memcpy(img.pixels.data(), a.data(), img.pixels.size());
        const std::string p = pathText(path, "path");
        try {
          py::gil_scoped_release release;
          writePng(p, img);
        } catch (const InputError& e) {
          rethrowWriteError(e, p);
        }
      },
      py::arg("path"), py::arg("image"),
      "Write a uint8 (h, w), (h, w, 3) or (h, w, 4) array as a PNG (lhvis' own writer).");
}

}  // namespace lhvis::python
