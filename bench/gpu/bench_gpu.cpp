// The OpenGL ray caster's frame rate on one volume, with the check that its picture is the CPU's:
//
//   bench_gpu VOLUME [--name NAME] [--size 1920x1080] [--check-size 480x270] [--views 8]
//             [--frames 20] [--step 0.5] [--cache DIR] [--no-shading] [--allow-software]
//
// Without --allow-software it refuses a software rasterizer (llvmpipe): exit status 2. --probe
// (no VOLUME needed) only makes the context and prints the GL lines.
// The scene is what `lhvis render VOLUME --tf auto` draws: the automatic LH transfer function of
// the volume's clustering (the analysis from the cache when DIR has it), gradient-weighted,
// Blinn-Phong shading, front-to-back with early termination and empty-space skipping. First one
// view at the check size on both renderers (PSNR over all channels; the tests require >= 40 dB);
// then, at the benchmark size, `views` views 360/views degrees apart around the volume, each
// rendered once (uploads, warm-up) and then `frames` times, timed from dispatch to glFinish
// without read-back (what an interactive viewer waits for). Prints the GL renderer and one line of
// figures: the median over all timed frames, its frames per second, the slowest view's median,
// and one CPU frame of the first view at the same size for scale.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "io/disk_cache.hpp"
#include "render/gl/gl_context.hpp"
#include "render/gl/gl_ray_caster.hpp"
#include "session/session.hpp"

namespace {

using namespace lhvis;

double psnr(const Image8& a, const Image8& b) {
  if (a.width != b.width || a.height != b.height || a.channels != b.channels) return -INFINITY;
  double sum = 0;
  for (std::size_t i = 0; i < a.pixels.size(); ++i) {
    const double d = double(a.pixels[i]) - double(b.pixels[i]);
    sum += d * d;
  }
  const double mse = sum / static_cast<double>(a.pixels.size());
  return mse == 0 ? INFINITY : 10 * std::log10(255.0 * 255.0 / mse);
}

void parseSize(const std::string& s, int& w, int& h) {
  if (std::sscanf(s.c_str(), "%dx%d", &w, &h) != 2 || w < 1 || h < 1) {
    std::fprintf(stderr, "bench_gpu: --size %s: expected WIDTHxHEIGHT\n", s.c_str());
    std::exit(2);
  }
}

double seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  std::string volume, name, cacheDir;
  int width = 1920, height = 1080, checkW = 480, checkH = 270, views = 8, frames = 20;
  double step = 0.5;
  bool shading = true, allowSoftware = false, probe = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bench_gpu: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--name")
      name = next();
    else if (a == "--size")
      parseSize(next(), width, height);
    else if (a == "--check-size")
      parseSize(next(), checkW, checkH);
    else if (a == "--views")
      views = std::max(1, std::atoi(next().c_str()));
    else if (a == "--frames")
      frames = std::max(1, std::atoi(next().c_str()));
    else if (a == "--step")
      step = std::atof(next().c_str());
    else if (a == "--cache")
      cacheDir = next();
    else if (a == "--no-shading")
      shading = false;
    else if (a == "--allow-software")
      allowSoftware = true;
    else if (a == "--probe")
      probe = true;
    else if (!a.empty() && a[0] != '-' && volume.empty())
      volume = a;
    else {
      std::fprintf(stderr, "bench_gpu: unknown argument %s (see the comment at the top of bench/gpu/bench_gpu.cpp)\n",
                   a.c_str());
      return 2;
    }
  }
  if (volume.empty() && !probe) {
    std::fprintf(stderr,
                 "usage: bench_gpu VOLUME [--name NAME] [--size WxH] [--check-size WxH] [--views N] [--frames N] "
                 "[--step S] [--cache DIR]\n");
    return 2;
  }
  if (name.empty()) name = std::filesystem::path(volume).stem().string();
  try {
    // A hardware GPU only, unless asked: llvmpipe at 1920x1080 takes seconds per frame.
    std::unique_ptr<GlContext> context =
        GlContext::createHeadless(allowSoftware ? GlContext::Prefer::Any : GlContext::Prefer::Hardware);
    const GlInfo& info = context->info();
    std::printf(
        "GL_RENDERER: %s | GL_VENDOR: %s | GL_VERSION: %s | %s | max 3D texture %d | available memory %s\n",
        info.renderer.c_str(), info.vendor.c_str(), info.version.c_str(), info.platform.c_str(), info.max3DTextureSize,
        info.availableMemoryKiB >= 0 ? fmt::format("{} MiB", info.availableMemoryKiB / 1024).c_str() : "unknown");
    if (probe) return 0;
    std::shared_ptr<ArtifactStore> cache;
    if (!cacheDir.empty()) cache = std::make_shared<DiskCache>(cacheDir);
    auto t0 = std::chrono::steady_clock::now();
    Session session = Session::open(volume, {}, cache);
    const Dims n = session.volumeShared()->dims();
    RenderOptions ro;
    ro.step = step;
    ro.shading = shading;
    session.transferFunction();  // the automatic LH function: analysis (or the cache) and clustering
    const FrameInputs in = session.frameInputs(ro);
    const double prepSeconds = seconds(t0);
    OrbitCamera cam;
    cam.elevationDeg = 20;

    GlFrameRenderer gpu(info);
    RenderOptions check = ro;
    check.width = checkW, check.height = checkH;
    const RenderResult cpuCheck = session.render(cam, check);
    const RenderResult gpuCheck = gpu.render(in, cam, check);
    const double db = psnr(cpuCheck.image, gpuCheck.image);
    if (!gpu.note().empty()) std::printf("%s: %s\n", name.c_str(), gpu.note().c_str());

    RenderOptions big = ro;
    big.width = width, big.height = height;
    std::vector<double> all, viewMedians;
    t0 = std::chrono::steady_clock::now();
    for (int v = 0; v < views; ++v) {
      OrbitCamera c = cam;
      c.azimuthDeg = 360.0 * v / views;
      gpu.render(in, c, big);  // warm-up (the first one uploads)
      std::vector<double> ms;
      for (int f = 0; f < frames; ++f) ms.push_back(gpu.timeFrame(in, c, big));
      std::sort(ms.begin(), ms.end());
      viewMedians.push_back(ms[ms.size() / 2]);
      all.insert(all.end(), ms.begin(), ms.end());
    }
    const double gpuSeconds = seconds(t0);
    std::sort(all.begin(), all.end());
    const double median = all[all.size() / 2];
    const double worst = *std::max_element(viewMedians.begin(), viewMedians.end());
    t0 = std::chrono::steady_clock::now();
    session.render(cam, big);
    const double cpuMs = 1000 * seconds(t0);
    std::printf(
        "%s: %lldx%lldx%lld | preparation %.1f s | check %dx%d: PSNR %.1f dB %s | GPU %dx%d, step %.2g%s: median %.2f "
        "ms "
        "(%.1f frames per second), slowest view %.2f ms (%.1f fps), %d views x %d frames in %.1f s | CPU one frame "
        "%.0f ms\n",
        name.c_str(), static_cast<long long>(n.x), static_cast<long long>(n.y), static_cast<long long>(n.z),
        prepSeconds, checkW, checkH, db, db >= 40 ? "(ok)" : "(BELOW 40 dB)", width, height, step,
        shading ? ", shaded" : "", median, 1000 / median, worst, 1000 / worst, views, frames, gpuSeconds, cpuMs);
    return db >= 40 ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_gpu: %s\n", e.what());
    return 2;
  }
}
