#pragma once
// How the slice views map voxels to pixels, shared by the slice images and the GUI's mouse: the
// axial view shows x to the right and y downward; the coronal view x to the right and z upward; the
// sagittal view y to the right and z upward (each slice at its own position along its axis).
#include <cstdint>

#include "app/commands.hpp"
#include "core/volume.hpp"

namespace lhvis::app {

struct SliceExtent {
  int64_t width = 0, height = 0;  // pixels (voxels)
  double widthMm = 0, heightMm = 0;
};

inline SliceExtent sliceExtent(const Geometry& g, SliceAxis axis) {
  const Dims d = g.dims;
  const Vec3d s = g.spacing;
  switch (axis) {
    case SliceAxis::Axial: return {d.x, d.y, d.x * s.x, d.y * s.y};
    case SliceAxis::Coronal: return {d.x, d.z, d.x * s.x, d.z * s.z};
    case SliceAxis::Sagittal: return {d.y, d.z, d.y * s.y, d.z * s.z};
  }
  return {};
}

// The voxel shown at pixel (u, v) (u right, v down, from 0) of the slice at position along the axis.
struct VoxelIndex {
  int64_t x = 0, y = 0, z = 0;
};
inline VoxelIndex sliceVoxel(const Geometry& g, SliceAxis axis, int64_t position, int64_t u, int64_t v) {
  const Dims d = g.dims;
  switch (axis) {
    case SliceAxis::Axial: return {u, v, position};
    case SliceAxis::Coronal: return {u, position, d.z - 1 - v};
    case SliceAxis::Sagittal: return {position, u, d.z - 1 - v};
  }
  return {};
}

// The pixel (u, v) of a voxel in the view of axis (the inverse of sliceVoxel, ignoring the position).
inline void slicePixel(const Geometry& g, SliceAxis axis, const VoxelIndex& p, int64_t& u, int64_t& v) {
  const Dims d = g.dims;
  switch (axis) {
    case SliceAxis::Axial: u = p.x, v = p.y; return;
    case SliceAxis::Coronal: u = p.x, v = d.z - 1 - p.z; return;
    case SliceAxis::Sagittal: u = p.y, v = d.z - 1 - p.z; return;
  }
}

}  // namespace lhvis::app
