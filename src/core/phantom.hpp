#pragma once
// Synthetic CT-like volumes with known materials: the one generator that tests, benchmarks and the
// demo use. Each phantom is an analytic sharp geometry convolved exactly with an isotropic Gaussian
// point spread function (closed forms, no numerical blur), sampled at voxel centres, plus Gaussian
// noise from a counter-based generator (the same voxels for any thread count), then rounded.
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/volume.hpp"

namespace lhvis {

enum class PhantomKind {
  NestedSpheres,  // air background, a tissue sphere, a bone sphere inside it: air|tissue, tissue|bone
  TwoBalls,       // air background and two separate bone balls: one material, two objects
  Junction,       // air (x < centre), tissue (x > centre, y < centre), bone (x > centre, y > centre)
  // A specimen in a holder: an object of two materials (a core inside a denser shell) sitting on
  // the floor of a thin, still denser square tube that runs through the whole volume along z (so
  // it touches the volume's border). The object's boundary with air and the holder's lie close
  // in LH space: only their connectivity tells them apart.
  Container,
  // A bone ball under a skin only PhantomOptions::layerVoxels (1.5) voxels of the smallest spacing
  // thick, in air: the skin's intensity never reaches its plateau, so LH paths run from air nearly
  // to bone.
  ThinLayer,
  // Five materials whose boundaries differ in size by two orders of magnitude: air around a large
  // ball of a, holding a ball of b (with a small ball of c inside it) and a tiny ball of d. The
  // boundary voxels of air|a are about 40% of all boundary voxels, those of a|d about 1%.
  FiveMaterials,
  // A head: a skull (a bone ball) around a brain of tissue, under a scalp of the same tissue that
  // is PhantomOptions::layerVoxels (1.5) voxels thick on top and thickens downwards (its ball is
  // lower than the skull's, to 1.5 + 0.1 of the side at the bottom): where it is thinner than the
  // blur the paths run from air to bone (headsq's skin, issue 13), elsewhere air|tissue and
  // tissue|bone are resolved, and the tissue lies in bulk inside.
  Head,
};

std::string_view toString(PhantomKind k);
std::optional<PhantomKind> parsePhantomKind(std::string_view name);  // "nested", "balls", "junction", "container", "thinlayer", "five", "head"

struct PhantomOptions {
  PhantomKind kind = PhantomKind::NestedSpheres;
  Dims dims{64, 64, 64};
  Vec3d spacing{1, 1, 1};      // mm; the shapes are round in millimetres, not in voxels
  double blurSigma = 1.0;      // PSF standard deviation in units of the smallest spacing
  double noiseFraction = 0.015;  // noise standard deviation as a fraction of the bone - air contrast
  // The container only: its holder (and the object in it) turned by this many degrees about the y
  // axis, so that the tube runs through the volume askew, from one z face to the other; the tube is
  // narrowed by half the side times tan(tilt) so that it still leaves through the z faces alone.
  // 0 to 12 (0: the upright holder, bit for bit).
  double tiltDegrees = 0;
  // The thin layer and the head only: the skin's thickness (the head's on top) in voxels of the
  // smallest spacing, 1 to 16 (1.5 by default: below the resolution under the default PSF;
  // docs/quality.md, "Thin layers of other thicknesses").
  double layerVoxels = 1.5;
  uint64_t seed = 1;
  VoxelType type = VoxelType::UInt8;
};

struct PhantomMaterial {
  std::string name;
  double value = 0;  // intensity of the homogeneous material in the output's units
};

// The materials of a phantom, indexed by material id (0 = background air).
// uint8: air 20, tissue 100, bone 200; int8: -100, 0, 100; signed 16/32-bit and float32: Hounsfield
// units -1000, 40, 1000; unsigned 16/32-bit: those plus 1024 (the usual CT storage offset).
// The container: air, core, shell, holder: uint8 20, 100, 180, 220; int8 -100, 0, 60, 100;
// Hounsfield units -1000, 40, 700, 1000 (+1024 unsigned).
// The thin layer: air, skin, bone, valued as air, tissue, bone.
// Five materials: air, a, b, c, d: uint8 20, 70, 120, 170, 230; int8 -100, -50, 0, 50, 100;
// Hounsfield units -1000, -500, 0, 500, 1000 (+1024 unsigned).
std::vector<PhantomMaterial> phantomMaterials(const PhantomOptions& o);

// The material id of the sharp (unblurred) geometry at a position given in voxel coordinates.
int phantomMaterialAt(const PhantomOptions& o, const Vec3d& voxel);

// The noise-free blurred intensity at a position in voxel coordinates (the exact expected value).
double phantomIntensityAt(const PhantomOptions& o, const Vec3d& voxel);

// A standard normal deviate that depends only on (seed, index), the same on every platform (Box and
// Muller on splitmix64): the phantoms' noise.
double gaussianNoise(uint64_t seed, uint64_t index);

// The volume. Throws InputError for non-positive dims, spacing or blur, or a negative noise level.
Volume makePhantom(const PhantomOptions& o);
// The voxels of slices [z0, z1) of makePhantom(o), bit for bit (makePhantom is this over all
// slices), into out: dims.x * dims.y * (z1 - z0) voxels of o.type, x fastest, native byte order.
// Throws as makePhantom does, std::out_of_range unless 0 <= z0 <= z1 <= dims.z.
void makePhantomSlices(const PhantomOptions& o, int64_t z0, int64_t z1, void* out);

}  // namespace lhvis
