// `lhvis render VOLUME --tf FILE -o out.png`: the CPU ray caster, or the OpenGL one
// (--renderer gpu|auto, headless through EGL), as a command.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "cli/analysis_options.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#include "io/png.hpp"
#include "core/memory.hpp"
#include "io/slab_source.hpp"
#include "session/session.hpp"
#include "session/streamed_analysis.hpp"
#include "tf/tf_json.hpp"
#if LHVIS_HAVE_GL
#include "render/gl/gl_context.hpp"
#include "render/gl/gl_ray_caster.hpp"
#endif

namespace lhvis::cli {
namespace {

struct RenderCliOptions {
  InputOptions input;
  RunOptions run;
  std::string tf;
  std::string preset;
  std::string output;
  std::string mode = "dvr";
  std::string size = "512x512";
  double azimuth = 0, elevation = 0, roll = 0, zoom = 1, fov = 30;
  bool ortho = false;
  double step = 0.5;
  bool noShading = false;
  std::string gradient = "precomputed";
  int turntable = 0;
  std::string background = "black";
  std::vector<double> light, front, up;
  bool noEarlyTermination = false, noSkipping = false;
  AnalysisCliOptions analysis;
  ClassifyCliOptions classify;
  FlagNames flags;
  std::string saveTf;
  std::string renderer = "cpu";
  int repeat = 0;
  int gpuMaxTexture = 0;  // GlLimits, for trying the large-volume path on any GPU
  int64_t gpuMemoryMiB = 0;
  std::string pyramid;      // an analysis folder with pyramid/level_K.nrrd
  std::string memoryLimit;  // the most the render may hold; empty: the memory available
};

// The input to render: the volume itself, or the finest level of --pyramid whose in-core
// analysis and frame fit when the volume's would not (issue 15); never a volume that cannot be
// allocated: then an error that says what to give.
std::string inputToRender(const RenderCliOptions& o) {
  // A DICOM folder is not scanned twice (its slab source parses every file); NIfTI: read as before
  // (their readers check memory).
  if (std::filesystem::is_directory(o.input.path)) return o.input.path;
  std::string why;
  std::unique_ptr<SlabSource> probe = openSlabSource(o.input.path, readOptions(o.input), &why);
  if (!probe) return o.input.path;
  const uint64_t limit = o.memoryLimit.empty() ? availableMemoryBytes() : parseByteSize("--memory-limit", o.memoryLimit);
  const AnalysisOutputs outputs = AnalysisOutputs::classification();
  const AnalysisOptions ao = toAnalysisOptions(o.analysis);
  const uint64_t need = inCoreRenderBytes(probe->geometry(), probe->type(), outputs, ao);
  if (limit == 0 || need <= limit) return o.input.path;
  if (o.pyramid.empty())
    throw InputError(o.input.path, fmt::format("rendering it needs about {:.2f} GiB in memory, {:.2f} GiB are available: give "
                                               "--pyramid DIR, the folder `lhvis analyze --memory-limit` wrote, to render a "
                                               "downsampled level",
                                               gib(need), gib(limit)));
  for (int k : pyramidLevelsIn(o.pyramid)) {
    const Geometry lg = pyramidGeometry(probe->geometry(), k);
    if (inCoreRenderBytes(lg, probe->type(), outputs, ao) > limit) continue;
    const std::string file = pyramidFile(o.pyramid, k).string();
    if (!o.run.quiet)
      std::fprintf(stderr, "%s needs about %.2f GiB to render, %.2f GiB are available: rendering level %d of its pyramid "
                           "(1/%d, %lldx%lldx%lld), %s\n",
                   o.input.path.c_str(), gib(need), gib(limit), k, 1 << k, static_cast<long long>(lg.dims.x),
                   static_cast<long long>(lg.dims.y), static_cast<long long>(lg.dims.z), file.c_str());
    return file;
  }
  throw InputError(o.pyramid, fmt::format("holds no pyramid level of {} that fits in {:.2f} GiB (levels: pyramid/level_K.nrrd)",
                                          o.input.path, gib(limit)));
}

// The frames' renderer: the CPU ray caster, or the OpenGL one on a headless context.
struct FrameRenderer {
  std::string description = "CPU";
#if LHVIS_HAVE_GL
  std::unique_ptr<GlContext> context;
  std::unique_ptr<GlFrameRenderer> gl;
#endif
  bool gpu() const {
#if LHVIS_HAVE_GL
    return gl != nullptr;
#else
    return false;
#endif
  }
};

// --renderer: cpu; gpu (a 4.5 context or exit 2); auto (a hardware GPU, else the CPU with a note).
FrameRenderer chooseRenderer(const std::string& name, bool quiet, int maxTexture, int64_t memoryMiB) {
  FrameRenderer r;
  if (name == "cpu") return r;
  if (name != "gpu" && name != "auto") throw InputError("--renderer " + name, "expected cpu, gpu or auto");
#if LHVIS_HAVE_GL
  try {
    r.context = GlContext::createHeadless(name == "auto" ? GlContext::Prefer::Hardware : GlContext::Prefer::Any);
  } catch (const GlUnavailableError& e) {
    if (name == "gpu") throw InputError("--renderer gpu", e.what());
    if (!quiet) std::fprintf(stderr, "lhvis: --renderer auto: %s; rendering on the CPU\n", e.what());
    return r;
  }
  const GlInfo& i = r.context->info();
  GlLimits limits;
  limits.max3DTextureSize = maxTexture;
  limits.maxTextureBytes = memoryMiB << 20;
  r.gl = std::make_unique<GlFrameRenderer>(i, limits);
  r.description = fmt::format("GPU: {} ({}, OpenGL {})", i.renderer, i.platform, i.version);
#else
  (void)maxTexture, (void)memoryMiB;
  if (name == "gpu") throw InputError("--renderer gpu", "this lhvis was built without the OpenGL ray caster (LHVIS_BUILD_GL=OFF)");
  if (!quiet) std::fprintf(stderr, "lhvis: --renderer auto: built without the OpenGL ray caster; rendering on the CPU\n");
#endif
  return r;
}

// A turntable of one frame per tenth of a degree is the most anyone watches.
constexpr int kMaxTurntableFrames = 3600;

CompositingMode parseMode(const std::string& m) {
  if (m == "dvr" || m == "ftb") return CompositingMode::FrontToBack;
  if (m == "btf") return CompositingMode::BackToFront;
  if (m == "mip") return CompositingMode::MaximumIntensity;
  throw InputError("--mode " + m, "unknown mode (dvr: front-to-back, btf: back-to-front, mip: maximum intensity)");
}

void parseSize(const std::string& s, int& w, int& h) {
  const auto x = s.find_first_of("xX");
  try {
    if (x == std::string::npos) throw std::invalid_argument("no x");
    std::size_t e1 = 0, e2 = 0;
    w = std::stoi(s.substr(0, x), &e1);
    h = std::stoi(s.substr(x + 1), &e2);
    if (e1 != x || e2 != s.size() - x - 1) throw std::invalid_argument("trailing");
  } catch (const std::exception&) {
    throw InputError("--size " + s, "expected WIDTHxHEIGHT, e.g. 512x512");
  }
}

// black, white, transparent, #rrggbb, #rrggbbaa, or r,g,b[,a] in [0, 1].
Color4 parseBackground(const std::string& s) {
  const std::string flag = "--background " + s;
  if (s == "black") return {0, 0, 0, 1};
  if (s == "white") return {1, 1, 1, 1};
  if (s == "transparent") return {0, 0, 0, 0};
  if (!s.empty() && s[0] == '#' && (s.size() == 7 || s.size() == 9)) {
    float c[4] = {0, 0, 0, 1};
    for (std::size_t i = 1, k = 0; i < s.size(); i += 2, ++k) {
      const std::string byte = s.substr(i, 2);
      if (byte.find_first_not_of("0123456789abcdefABCDEF") != std::string::npos)
        throw InputError(flag, "expected hexadecimal digits after #");
      c[k] = static_cast<float>(std::stoi(byte, nullptr, 16)) / 255.0f;
    }
    return {c[0], c[1], c[2], c[3]};
  }
  std::vector<float> v;
  std::size_t pos = 0;
  while (pos <= s.size()) {
    const std::size_t comma = std::min(s.find(',', pos), s.size());
    try {
      std::size_t used = 0;
      const std::string part = s.substr(pos, comma - pos);
      v.push_back(std::stof(part, &used));
      if (used != part.size()) throw std::invalid_argument("trailing");
    } catch (const std::exception&) {
      throw InputError(flag, "expected black, white, transparent, #rrggbb[aa] or r,g,b[,a] with values in [0, 1]");
    }
    pos = comma + 1;
  }
  if (v.size() != 3 && v.size() != 4) throw InputError(flag, "expected three or four numbers r,g,b[,a]");
  return {v[0], v[1], v[2], v.size() == 4 ? v[3] : 1.0f};
}

// out.png -> out_007.png
std::filesystem::path framePath(const std::filesystem::path& out, int frame) {
  std::filesystem::path p = out;
  p.replace_filename(fmt::format("{}_{:03d}{}", out.stem().string(), frame, out.extension().string()));
  return p;
}

void runRender(const RenderCliOptions& o) {
  applyRunOptions(o.run);
  std::string ext = std::filesystem::path(o.output).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext != ".png") throw InputError("-o " + o.output, "the output must be a .png file");
  if (o.turntable < 0 || o.turntable > kMaxTurntableFrames)
    throw InputError("--turntable", fmt::format("{} is outside 0..{} frames", o.turntable, kMaxTurntableFrames));

  RenderOptions ro;
  parseSize(o.size, ro.width, ro.height);
  ro.mode = parseMode(o.mode);
  ro.step = o.step;
  ro.shading = !o.noShading;
  ro.background = parseBackground(o.background);
  ro.earlyRayTermination = !o.noEarlyTermination;
  ro.emptySpaceSkipping = !o.noSkipping;
  if (o.gradient == "on-the-fly") ro.onTheFlyGradient = true;
  else if (o.gradient != "precomputed")
    throw InputError("--gradient " + o.gradient, "expected precomputed or on-the-fly");
  if (!o.light.empty()) {
    if (o.light.size() != 3) throw InputError("--light", "expected X,Y,Z");
    ro.lightDirection = {o.light[0], o.light[1], o.light[2]};
  }
  OrbitCamera cam;
  cam.projection = o.ortho ? Projection::Orthographic : Projection::Perspective;
  cam.azimuthDeg = o.azimuth;
  cam.elevationDeg = o.elevation;
  cam.rollDeg = o.roll;
  cam.zoom = o.zoom;
  cam.fovDeg = o.fov;
  auto vec = [](const std::vector<double>& v, const char* flag) {
    if (v.size() != 3) throw InputError(flag, "expected X,Y,Z");
    return Vec3d{v[0], v[1], v[2]};
  };
  if (!o.front.empty()) cam.front = vec(o.front, "--front");
  if (!o.up.empty()) cam.up = vec(o.up, "--up");

  validate(ro);
  validate(cam);
  const bool automatic = o.tf == "auto";
  const AnalysisOptions ao = toAnalysisOptions(o.analysis);
  const ClassificationOptions co = toClassificationOptions(o.classify, o.analysis.method);
  validate(ao);
  validate(co);
  const auto t0 = std::chrono::steady_clock::now();
  TerminalProgress progress(!o.run.quiet);
  const std::string input = inputToRender(o);
  Session session = Session::open(input, input == o.input.path ? readOptions(o.input) : ReadOptions{}, openCache(o.analysis),
                                  TaskContext{&progress, nullptr});
  session.setAnalysisOptions(ao);
  session.setClassificationOptions(co);
  const TaskContext ctx{&progress, nullptr};
  // auto: the automatic LH function of the volume's clustering (thesis 4.4.5), analysed from the
  // cache when it was seen before; a file: an lhvis-tf document or a ParaView preset.
  if (automatic) {
    // A thin layer the classification points at, parted as `lhvis analyze` parts it.
    for (const std::string& note : session.applyThinLayerHints(ctx))
      if (!o.run.quiet) std::fprintf(stderr, "note: %s\n", note.c_str());
    if (!o.saveTf.empty()) saveTransferFunction(o.saveTf, session.transferFunction(ctx));
  } else {
    session.setTransferFunction(loadTransferFunction(o.tf, o.preset));
  }
  if (o.repeat < 0 || o.repeat > 100000) throw InputError("--repeat", fmt::format("{} is outside 0..100000", o.repeat));
  if (o.gpuMaxTexture < 0 || o.gpuMaxTexture == 1 || o.gpuMaxTexture > 1 << 20)
    throw InputError("--gpu-max-texture", fmt::format("{} is outside 2..{} texels (0: the driver's)", o.gpuMaxTexture, 1 << 20));
  if (o.gpuMemoryMiB < 0 || o.gpuMemoryMiB > (int64_t{1} << 30))
    throw InputError("--gpu-memory", fmt::format("{} MiB is outside 0..{} (0: the driver's)", o.gpuMemoryMiB, int64_t{1} << 30));
  FrameRenderer renderer = chooseRenderer(o.renderer, o.run.quiet, o.gpuMaxTexture, o.gpuMemoryMiB);
  const int frames = std::max(1, o.turntable);
  RenderStats total;
  double renderSeconds = 0;
  // What the frames render, prepared before the frames' clock starts (the analysis, the automatic
  // function, the shading gradient where the kernel was narrowed): the GPU renders these inputs,
  // the CPU's session.render() finds them prepared (the same scene and tables).
  [[maybe_unused]] const FrameInputs inputs = session.frameInputs(ro, ctx);
  auto renderFrame = [&](const OrbitCamera& c) {
#if LHVIS_HAVE_GL
    if (renderer.gpu()) return renderer.gl->render(inputs, c, ro);
#endif
    return session.render(c, ro, ctx);
  };
  for (int f = 0; f < frames; ++f) {
    OrbitCamera c = cam;
    c.azimuthDeg = cam.azimuthDeg + 360.0 * f / frames;
    const auto r0 = std::chrono::steady_clock::now();
    const RenderResult r = renderFrame(c);
    renderSeconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - r0).count();
    writePng(o.turntable > 0 ? framePath(o.output, f) : std::filesystem::path(o.output), r.image);
    total.samples += r.stats.samples;
    total.raysHit += r.stats.raysHit;
  }
#if LHVIS_HAVE_GL
  if (renderer.gpu() && !renderer.gl->note().empty()) std::fprintf(stderr, "lhvis: %s\n", renderer.gl->note().c_str());
#endif
  // --repeat N: N more frames of the first view, timed one by one by the wall clock (the GPU's
  // from dispatch to glFinish, without read-back), for benchmarks.
  std::vector<double> ms;
  for (int i = 0; i < o.repeat; ++i) {
#if LHVIS_HAVE_GL
    if (renderer.gpu()) {
      ms.push_back(renderer.gl->timeFrame(inputs, cam, ro));
      continue;
    }
#endif
    const auto r0 = std::chrono::steady_clock::now();
    session.render(cam, ro, ctx);
    ms.push_back(1000.0 * std::chrono::duration<double>(std::chrono::steady_clock::now() - r0).count());
  }
  if (!o.run.quiet) {
    const double all = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::string samples =
        renderer.gpu() ? std::string() : fmt::format(", {:.3g} samples per frame", static_cast<double>(total.samples) / frames);
    std::fprintf(stderr, "wrote %s%s: %dx%d, %s, %s, %d frame%s, %.1f ms per frame (%.2f s in all)%s\n",
                 o.turntable > 0 ? framePath(o.output, 0).string().c_str() : o.output.c_str(), o.turntable > 1 ? " ..." : "",
                 ro.width, ro.height, o.mode.c_str(), renderer.description.c_str(), frames, frames > 1 ? "s" : "",
                 1000.0 * renderSeconds / frames, all, samples.c_str());
  }
  if (!ms.empty()) {
    std::vector<double> sorted = ms;
    std::sort(sorted.begin(), sorted.end());
    const double median = sorted[sorted.size() / 2];
    // Printed with --quiet too: it is what --repeat asks for.
    std::printf("repeat: %d frames %dx%d on %s: median %.2f ms (%.1f frames per second), min %.2f, max %.2f%s\n",
                o.repeat, ro.width, ro.height, renderer.description.c_str(), median, 1000.0 / median, sorted.front(),
                sorted.back(), renderer.gpu() ? " (per frame: dispatch to glFinish, no read-back)" : " (wall time per frame)");
  }
}

}  // namespace

void addRenderCommand(CLI::App& app) {
  auto o = std::make_shared<RenderCliOptions>();
  CLI::App* cmd = app.add_subcommand("render", "Render a volume with a transfer function into a PNG (CPU or OpenGL ray caster)");
  addInputOptions(cmd, o->input);
  cmd->add_option("--pyramid", o->pyramid,
                  "An analysis folder of `lhvis analyze --memory-limit` (its pyramid/): when the volume does not fit in "
                  "memory, render the finest level of its pyramid that does, saying which");
  cmd->add_option("--memory-limit", o->memoryLimit, "The memory the render may use (4G, 512M; default: what is available)");
  cmd->add_option("--tf", o->tf,
                  "Transfer function: auto (the automatic LH function of the volume's clustering), an lhvis-tf JSON file "
                  "(1d, 2d, lh) or a ParaView colour-map preset")
      ->required();
  cmd->add_option("--save-tf", o->saveTf, "With --tf auto: also write the automatic transfer function to this file");
  cmd->add_option("--preset", o->preset, "With a ParaView preset list: the preset's Name (default: the first)");
  cmd->add_option("-o,--output", o->output, "Output PNG (with --turntable: NAME_000.png, NAME_001.png, ...)")->required();
  cmd->add_option("--mode", o->mode, "dvr (front-to-back), btf (back-to-front) or mip (maximum intensity)")->capture_default_str();
  cmd->add_option("--size", o->size, "Image size WIDTHxHEIGHT")->capture_default_str();
  cmd->add_option("--azimuth", o->azimuth, "Degrees around the up axis (0: the eye anterior, -y)")->capture_default_str();
  cmd->add_option("--elevation", o->elevation, "Degrees above the horizon")->capture_default_str();
  cmd->add_option("--roll", o->roll, "Degrees, counter-clockwise on screen")->capture_default_str();
  cmd->add_option("--zoom", o->zoom, "Magnification (1: the bounding sphere fills the view)")->capture_default_str();
  cmd->add_option("--fov", o->fov, "Vertical field of view in degrees (perspective)")->capture_default_str();
  cmd->add_flag("--ortho", o->ortho, "Orthographic instead of perspective projection");
  cmd->add_option("--front", o->front, "World direction from the volume to the eye at azimuth 0, elevation 0 (default 0,-1,0: anterior)")
      ->expected(3)
      ->delimiter(',');
  cmd->add_option("--up", o->up, "World direction that is up on screen at elevation 0 (default 0,0,1: superior)")
      ->expected(3)
      ->delimiter(',');
  cmd->add_option("--step", o->step, "Sample distance in voxels of the smallest spacing")->capture_default_str();
  cmd->add_flag("--no-shading", o->noShading, "No Blinn-Phong shading (emission and absorption only)");
  cmd->add_option("--gradient", o->gradient,
                  "precomputed (the analysis' derivative kernel, once) or on-the-fly (central differences per sample)")
      ->capture_default_str();
  cmd->add_option("--turntable", o->turntable, "Render N frames around the volume (azimuth steps of 360/N)");
  cmd->add_option("--background", o->background, "black, white, transparent, #rrggbb[aa] or r,g,b[,a]")->capture_default_str();
  cmd->add_option("--light", o->light, "Direction toward the light in the camera frame X,Y,Z (x right, y up, z to the viewer)")
      ->expected(3)
      ->delimiter(',');
  cmd->add_flag("--no-early-termination", o->noEarlyTermination, "March every ray to its end (for comparisons)");
  cmd->add_flag("--no-skipping", o->noSkipping, "No empty-space skipping (for comparisons)");
  cmd->add_option("--renderer", o->renderer,
                  "cpu (the CPU ray caster), gpu (OpenGL 4.5 through EGL, headless; exit 2 without a context) or auto "
                  "(a hardware GPU when there is one, else the CPU; llvmpipe is not one)")
      ->capture_default_str();
  cmd->add_option("--gpu-max-texture", o->gpuMaxTexture,
                  "With the GPU: treat 3D textures above N texels per side as too large (0: the driver's limit); "
                  "larger volumes are downsampled, with a note");
  cmd->add_option("--gpu-memory", o->gpuMemoryMiB,
                  "With the GPU: at most this many MiB of textures (0: 80% of what the driver reports, if it does)");
  cmd->add_option("--repeat", o->repeat,
                  "Render the first view N more times and print the median time and frames per second (benchmarks)");
  addAnalysisOptions(cmd, o->analysis, o->flags, "--lh-step");
  addClassifyOptions(cmd, o->classify, o->flags);
  addRunOptions(cmd, o->run);
  for (const auto& [field, flag] : {std::pair{"RenderOptions.size", "--size"}, {"RenderOptions.step", "--step"},
                                    {"RenderOptions.background", "--background"}, {"RenderOptions.lightDirection", "--light"},
                                    {"OrbitCamera.zoom", "--zoom"}, {"OrbitCamera.fovDeg", "--fov"},
                                    {"OrbitCamera.azimuthDeg", "--azimuth"}, {"OrbitCamera.elevationDeg", "--elevation"},
                                    {"OrbitCamera.rollDeg", "--roll"}, {"OrbitCamera.front", "--front/--up"}})
    o->flags.add(field, flag);
  cmd->callback([o] { runWithFlagNames(o->flags, [&] { runRender(*o); }); });
}

}  // namespace lhvis::cli
