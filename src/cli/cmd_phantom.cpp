// `lhvis phantom --kind nested -o phantom.nrrd`: synthetic CT-like volumes with known materials.
#include <algorithm>
#include <cctype>
#include <cstdio>
#include <filesystem>

#include "cli/cli_common.hpp"
#include "cli/commands.hpp"
#include "core/phantom.hpp"
#include "io/stream_writers.hpp"
#include "io/writers.hpp"

namespace lhvis::cli {
namespace {

struct PhantomCliOptions {
  std::string kind = "nested";
  std::vector<int64_t> dims{64, 64, 64};
  std::vector<double> spacing{1, 1, 1};
  double blur = 1.0;
  double noise = 0.015;
  double tilt = 0;
  double layer = PhantomOptions{}.layerVoxels;
  int64_t seed = 1;  // signed, so that -4 is refused instead of wrapped to 2^64 - 4
  std::string type = "uint8";
  std::string output;
  bool quiet = false;
};

void runPhantom(const PhantomCliOptions& o) {
  PhantomOptions p;
  const auto kind = parsePhantomKind(o.kind);
  if (!kind) throw InputError("--kind " + o.kind, "unknown phantom (nested, balls, junction, container, thinlayer, five, head)");
  p.kind = *kind;
  if (o.dims.size() == 1) p.dims = {o.dims[0], o.dims[0], o.dims[0]};
  else if (o.dims.size() == 3) p.dims = {o.dims[0], o.dims[1], o.dims[2]};
  else throw InputError("--size", "give one size N or three sizes X,Y,Z");
  p.spacing = {o.spacing[0], o.spacing[1], o.spacing[2]};
  p.blurSigma = o.blur;
  p.noiseFraction = o.noise;
  p.tiltDegrees = o.tilt;
  p.layerVoxels = o.layer;
  if (o.seed < 0) throw InputError("--seed", fmt::format("{} must not be negative", o.seed));
  p.seed = static_cast<uint64_t>(o.seed);
  const auto t = parseVoxelType(o.type);
  if (!t) throw InputError("--type " + o.type, "unsupported voxel type (uint8 int8 uint16 int16 uint32 int32 float32)");
  p.type = *t;
  std::string ext = std::filesystem::path(o.output).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".nhdr") {
    // Slab by slab: a phantom larger than memory (issue 15's test volumes).
    TerminalProgress progress(!o.quiet);
    writePhantomStreamed(p, o.output, TaskContext{&progress, nullptr});
  } else {
    const Volume v = makePhantom(p);
    writeVolume(o.output, v);
  }
  if (!o.quiet) {
    std::string mats;
    for (const auto& m : phantomMaterials(p)) mats += fmt::format(" {}={}", m.name, m.value);
    std::fprintf(stderr, "wrote %s: %s phantom %lldx%lldx%lld %s, materials%s\n", o.output.c_str(), o.kind.c_str(),
                 static_cast<long long>(p.dims.x), static_cast<long long>(p.dims.y), static_cast<long long>(p.dims.z),
                 o.type.c_str(), mats.c_str());
  }
}

}  // namespace

void addPhantomCommand(CLI::App& app) {
  auto o = std::make_shared<PhantomCliOptions>();
  CLI::App* cmd = app.add_subcommand("phantom", "Write a synthetic CT-like volume with known materials");
  cmd->add_option("--kind", o->kind, "nested (air, tissue, bone spheres), balls (two bone balls), junction (three materials), container (an object of two materials in a thin, denser holder), thinlayer (bone under a 1.5-voxel skin), five (five materials, boundaries of very different sizes), head (a skull round a brain under a scalp 1.5 voxels thick on top, thicker below)")
      ->capture_default_str();
  cmd->add_option("--size", o->dims, "N or X,Y,Z voxels")->delimiter(',')->capture_default_str();
  cmd->add_option("--spacing", o->spacing, "SX,SY,SZ in mm")->expected(3)->delimiter(',')->capture_default_str();
  cmd->add_option("--blur", o->blur, "Point spread sigma in voxels")->capture_default_str();
  cmd->add_option("--noise", o->noise, "Noise sigma as a fraction of the air-bone contrast")->capture_default_str();
  cmd->add_option("--tilt", o->tilt,
                  "container only: the holder turned by this many degrees about y (0 to 12), running through the volume askew")
      ->capture_default_str();
  cmd->add_option("--layer", o->layer, "thinlayer and head only: the skin's thickness (the head's on top) in voxels of the smallest spacing (1 to 16)")
      ->capture_default_str();
  cmd->add_option("--seed", o->seed, "Noise seed")->capture_default_str();
  cmd->add_option("--type", o->type, "Voxel type (uint8: air 20, tissue 100, bone 200; int16: Hounsfield units)")
      ->capture_default_str();
  cmd->add_option("-o,--output", o->output,
                  "Output file (.nrrd, .mha, .mhd; .nhdr: a detached header and its .raw, written slab by slab)")
      ->required();
  cmd->add_flag("-q,--quiet", o->quiet, "No summary on stderr");
  auto names = std::make_shared<FlagNames>();
  names->add("PhantomOptions.dims", "--size");
  names->add("PhantomOptions.spacing", "--spacing");
  names->add("PhantomOptions.blurSigma", "--blur");
  names->add("PhantomOptions.tiltDegrees", "--tilt");
  names->add("PhantomOptions.layerVoxels", "--layer");
  names->add("PhantomOptions.noiseFraction", "--noise");
  cmd->callback([o, names] { runWithFlagNames(*names, [&] { runPhantom(*o); }); });
}

}  // namespace lhvis::cli
