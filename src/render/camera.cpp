#include "render/camera.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/option_check.hpp"

namespace lhvis {
namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
Vec3f toF(const Vec3d& v) { return {static_cast<float>(v.x), static_cast<float>(v.y), static_cast<float>(v.z)}; }
// v rotated by angle a about the unit axis k (Rodrigues).
Vec3d rotate(const Vec3d& v, const Vec3d& k, double a) {
  return v * std::cos(a) + cross(k, v) * std::sin(a) + k * (dot(k, v) * (1 - std::cos(a)));
}
}  // namespace

BoundingSphere boundingSphere(const Geometry& g) {
  const Vec3d hi{static_cast<double>(g.dims.x - 1), static_cast<double>(g.dims.y - 1),
                 static_cast<double>(g.dims.z - 1)};
  BoundingSphere s;
  s.centre = g.indexToWorld(hi * 0.5);
  for (int c = 0; c < 8; ++c) {
    const Vec3d corner{(c & 1) ? hi.x : 0.0, (c & 2) ? hi.y : 0.0, (c & 4) ? hi.z : 0.0};
    s.radius = std::max(s.radius, length(g.indexToWorld(corner) - s.centre));
  }
  // A single voxel still needs a visible extent.
  if (s.radius <= 0) s.radius = 0.5 * std::max({g.spacing.x, g.spacing.y, g.spacing.z});
  return s;
}

void validate(const OrbitCamera& cam) {
  optcheck::real("OrbitCamera.zoom", cam.zoom, kMinZoom, kMaxZoom, "(magnification)");
  optcheck::real("OrbitCamera.fovDeg", cam.fovDeg, kMinFovDeg, kMaxFovDeg, "degrees");
  // Angles beyond a million degrees lose their fraction of a degree (and are never meant).
  optcheck::real("OrbitCamera.azimuthDeg", cam.azimuthDeg, -kMaxAngleDeg, kMaxAngleDeg, "degrees");
  optcheck::real("OrbitCamera.elevationDeg", cam.elevationDeg, -kMaxAngleDeg, kMaxAngleDeg, "degrees");
  optcheck::real("OrbitCamera.rollDeg", cam.rollDeg, -kMaxAngleDeg, kMaxAngleDeg, "degrees");
  if (cam.distance && !(*cam.distance > 0 && std::isfinite(*cam.distance)))
    throw OptionError("OrbitCamera.distance", fmt::format("distance must be positive, got {}", *cam.distance));
  if (cam.orthoHeight && !(*cam.orthoHeight > 0 && std::isfinite(*cam.orthoHeight)))
    throw OptionError("OrbitCamera.orthoHeight",
                      fmt::format("orthographic view height must be positive, got {}", *cam.orthoHeight));
  if (cam.lookAt && !(std::isfinite(cam.lookAt->x) && std::isfinite(cam.lookAt->y) && std::isfinite(cam.lookAt->z)))
    throw OptionError("OrbitCamera.lookAt", "must be a finite point");
  const Vec3d f0 = normalize(cam.front);
  Vec3d u0 = cam.up - f0 * dot(cam.up, f0);
  if (!std::isfinite(length(cam.front)) || !std::isfinite(length(cam.up)) || !(length(f0) > 0) ||
      !(length(u0) >= 1e-9 * std::max(1.0, length(cam.up))))
    throw OptionError("OrbitCamera.front", "front and up directions must be non-zero, finite and not parallel");
}

CameraFrame resolveCamera(const OrbitCamera& cam, const Geometry& geometry, int width, int height) {
  if (width < 1 || height < 1)
    throw OptionError("RenderOptions.size", fmt::format("image size {}x{} must be positive", width, height));
  validate(cam);
  const Vec3d f0 = normalize(cam.front);
  Vec3d u0 = cam.up - f0 * dot(cam.up, f0);
  u0 = normalize(u0);
  const Vec3d s0 = cross(u0, f0);  // the side the eye turns to with positive azimuth

  const double az = cam.azimuthDeg * kDeg, el = cam.elevationDeg * kDeg, roll = cam.rollDeg * kDeg;
  const Vec3d horizontal = f0 * std::cos(az) + s0 * std::sin(az);
  const Vec3d toEye = horizontal * std::cos(el) + u0 * std::sin(el);
  Vec3d up = u0 * std::cos(el) - horizontal * std::sin(el);
  const Vec3d forward = -toEye;
  up = rotate(up, forward, roll);  // the camera turns clockwise, so the picture turns counter-clockwise
  const Vec3d right = cross(forward, up);

  const BoundingSphere sphere = boundingSphere(geometry);
  const Vec3d lookAt = cam.lookAt.value_or(sphere.centre);
  const double aspect = static_cast<double>(width) / height;
  const double tanY = std::tan(0.5 * cam.fovDeg * kDeg), tanX = tanY * aspect;
  // The sphere fits when its tangent cone fits the narrower half angle.
  const double halfAngle = std::atan(std::min(tanX, tanY));
  const double distance = cam.distance.value_or(sphere.radius / std::sin(halfAngle));

  CameraFrame c;
  c.eye = toF(lookAt + toEye * distance);
  c.forward = toF(forward);
  c.right = toF(right);
  c.up = toF(up);
  c.width = width;
  c.height = height;
  c.orthographic = cam.projection == Projection::Orthographic ? 1 : 0;
  c.tanHalfY = static_cast<float>(tanY / cam.zoom);
  c.tanHalfX = static_cast<float>(tanX / cam.zoom);
  const double fitHeight = aspect >= 1 ? 2 * sphere.radius : 2 * sphere.radius / aspect;
  const double viewHeight = cam.orthoHeight.value_or(fitHeight) / cam.zoom;
  c.halfHeight = static_cast<float>(0.5 * viewHeight);
  c.halfWidth = static_cast<float>(0.5 * viewHeight * aspect);
  return c;
}

}  // namespace lhvis
