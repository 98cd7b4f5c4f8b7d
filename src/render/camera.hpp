#pragma once
// The orbit camera: what a user sets (OrbitCamera), and the resolved frame the ray kernels read
// (CameraFrame, plain floats, mirrored by the GLSL ray caster). Everything is in world
// coordinates (LPS, millimetres), where the volume's Geometry places the grid.
#include <cmath>
#include <cstdint>
#include <optional>

#include "core/vec.hpp"
#include "core/volume.hpp"

namespace lhvis {

enum class Projection : uint8_t { Perspective, Orthographic };

// A camera on a sphere around a look-at point. At azimuth = elevation = 0 the eye lies in the
// direction `front` from the look-at point and `up` points up on screen. Azimuth turns the eye
// around `up` (positive: toward the viewer's right hand side, i.e. the scene turns left), elevation
// lifts it toward `up`, positive roll turns the picture counter-clockwise.
// The defaults suit medical volumes in LPS: the eye anterior (-y), head up (+z), so the patient's
// left (+x) appears on the right of the picture, as when facing the patient.
struct OrbitCamera {
  Projection projection = Projection::Perspective;
  double azimuthDeg = 0, elevationDeg = 0, rollDeg = 0;
  double zoom = 1;                    // > 0; 2 shows the scene twice as large (narrower field of view / smaller view)
  double fovDeg = 30;                 // vertical field of view of the perspective camera, in (0, 180)
  std::optional<Vec3d> lookAt;        // default: the centre of the volume's bounding box
  std::optional<double> distance;     // eye to look-at, mm; default: the bounding sphere just fits the view
  std::optional<double> orthoHeight;  // orthographic view height in mm; default: fits the bounding sphere
  Vec3d front{0, -1, 0};
  Vec3d up{0, 0, 1};
};

// The resolved camera: an orthonormal right-handed frame (right, up, back = -forward). Part of
// FrameParams (render/frame.hpp), so laid out as a GLSL std140 block can mirror it: each vec3 at a
// multiple of 16 bytes with a float in its fourth slot, 32-bit ints and no bool; 80 bytes.
struct CameraFrame {
  Vec3f eye;
  float tanHalfX = 0;  // perspective: half extents of the image plane at distance 1
  Vec3f forward;
  float tanHalfY = 0;
  Vec3f right;
  float halfWidth = 0;  // orthographic: half extents of the view in mm
  Vec3f up;
  float halfHeight = 0;
  int32_t width = 0, height = 0;
  int32_t orthographic = 0;  // 1: orthographic, 0: perspective
  int32_t pad0 = 0;
};

// The smallest sphere around the volume's world bounding box (the corners of voxel centres).
struct BoundingSphere {
  Vec3d centre;
  double radius = 0;
};
BoundingSphere boundingSphere(const Geometry& g);

// Resolves the camera for an image of width x height pixels. Throws OptionError naming the field
// ("OrbitCamera.zoom", ...) for a non-positive zoom, distance or view height, a field of view
// outside (0, 180), an angle or point that is not finite, or front and up that are zero or
// parallel.
CameraFrame resolveCamera(const OrbitCamera& camera, const Geometry& geometry, int width, int height);
// The checks of resolveCamera that need no image or volume.
// The ranges: zoom in [0.001, 1000], field of view in [0.1, 179] degrees, angles within a million
// degrees, front and up finite, not zero and not parallel; OptionError otherwise.
inline constexpr double kMinZoom = 1e-3, kMaxZoom = 1e3, kMinFovDeg = 0.1, kMaxFovDeg = 179, kMaxAngleDeg = 1e6;
void validate(const OrbitCamera& camera);

// The world ray through the centre of pixel (px, py) (px to the right, py down, from 0): origin
// and unit direction. Thesis 4.5.2 finds the same rays from rasterized box faces.
inline void primaryRay(const CameraFrame& c, int px, int py, Vec3f& origin, Vec3f& direction) {
  const float sx = 2.0f * (static_cast<float>(px) + 0.5f) / static_cast<float>(c.width) - 1.0f;
  const float sy = 1.0f - 2.0f * (static_cast<float>(py) + 0.5f) / static_cast<float>(c.height);
  if (c.orthographic) {
    origin = c.eye + c.right * (sx * c.halfWidth) + c.up * (sy * c.halfHeight);
    direction = c.forward;
  } else {
    origin = c.eye;
    const Vec3f d = c.forward + c.right * (sx * c.tanHalfX) + c.up * (sy * c.tanHalfY);
    direction = d * (1.0f / std::sqrt(dot(d, d)));
  }
}

}  // namespace lhvis
