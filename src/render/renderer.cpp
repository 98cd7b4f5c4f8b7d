#include "render/renderer.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/interrupt.hpp"
#include "core/option_check.hpp"
#include "core/parallel.hpp"
#include "render/cpu_sampler.hpp"
#include "render/ray_kernel.hpp"

namespace lhvis {
namespace {

constexpr const char* kTfSubject = "transfer function";
static_assert(kMaxLabelStyles == LHVIS_LABEL_STYLES_MAX);

Vec3f toF(const Vec3d& v) { return {static_cast<float>(v.x), static_cast<float>(v.y), static_cast<float>(v.z)}; }

// General 3x3 inverse (direction matrices are orthonormal in practice, but nothing relies on it here).
Mat3d inverse(const Mat3d& a) {
  const auto& m = a.m;
  const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                     m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                     m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  if (std::abs(det) < 1e-12) throw InputError("volume", "the direction matrix is singular");
  Mat3d r;
  r.m[0][0] = (m[1][1] * m[2][2] - m[1][2] * m[2][1]) / det;
  r.m[0][1] = (m[0][2] * m[2][1] - m[0][1] * m[2][2]) / det;
  r.m[0][2] = (m[0][1] * m[1][2] - m[0][2] * m[1][1]) / det;
  r.m[1][0] = (m[1][2] * m[2][0] - m[1][0] * m[2][2]) / det;
  r.m[1][1] = (m[0][0] * m[2][2] - m[0][2] * m[2][0]) / det;
  r.m[1][2] = (m[0][2] * m[1][0] - m[0][0] * m[1][2]) / det;
  r.m[2][0] = (m[1][0] * m[2][1] - m[1][1] * m[2][0]) / det;
  r.m[2][1] = (m[0][1] * m[2][0] - m[0][0] * m[2][1]) / det;
  r.m[2][2] = (m[0][0] * m[1][1] - m[0][1] * m[1][0]) / det;
  return r;
}

double minSpacing(const Geometry& g) { return std::min({g.spacing.x, g.spacing.y, g.spacing.z}); }

// Summed-area table of "opacity > 0" over a table's texels, for the empty-brick test.
class OpacitySat {
 public:
  explicit OpacitySat(const LookupTable& t)
      : w_(t.width), h_(t.height), s_(static_cast<std::size_t>(w_ + 1) * (h_ + 1), 0) {
    for (int j = 0; j < h_; ++j)
      for (int i = 0; i < w_; ++i)
        s_[idx(i + 1, j + 1)] = (t.at(i, j).a > 0 ? 1 : 0) + s_[idx(i, j + 1)] + s_[idx(i + 1, j)] - s_[idx(i, j)];
  }
  // True when a texel in [i0, i1] x [j0, j1] (inclusive) has opacity > 0.
  bool any(int i0, int i1, int j0, int j1) const {
    return s_[idx(i1 + 1, j1 + 1)] - s_[idx(i0, j1 + 1)] - s_[idx(i1 + 1, j0)] + s_[idx(i0, j0)] > 0;
  }

 private:
  std::size_t idx(int i, int j) const { return static_cast<std::size_t>(i + (w_ + 1) * j); }
  int w_, h_;
  std::vector<int64_t> s_;
};

// Chebyshev (chessboard) distance in bricks to the nearest occupied brick, capped at
// LHVIS_BRICK_DISTANCE_MAX (8 bits): two raster passes with the 26-neighbourhood at unit cost,
// which is exact for this metric.
void chessboardDistance(std::vector<uint8_t>& d, int nx, int ny, int nz) {
  auto at = [&](int x, int y, int z) -> uint8_t& {
    return d[static_cast<std::size_t>(x + nx * (y + static_cast<int64_t>(ny) * z))];
  };
  auto pass = [&](int sign) {
    const int x0 = sign > 0 ? 0 : nx - 1, y0 = sign > 0 ? 0 : ny - 1, z0 = sign > 0 ? 0 : nz - 1;
    for (int z = z0; z >= 0 && z < nz; z += sign)
      for (int y = y0; y >= 0 && y < ny; y += sign)
        for (int x = x0; x >= 0 && x < nx; x += sign) {
          int best = at(x, y, z);
          if (best == 0) continue;
          // The 13 neighbours already visited in this raster order.
          for (int dz = -1; dz <= 0; ++dz)
            for (int dy = -1; dy <= 1; ++dy)
              for (int dx = -1; dx <= 1; ++dx) {
                if (dz == 0 && (dy > 0 || (dy == 0 && dx >= 0))) continue;
                const int qx = x + sign * dx, qy = y + sign * dy, qz = z + sign * dz;
                if (qx < 0 || qy < 0 || qz < 0 || qx >= nx || qy >= ny || qz >= nz) continue;
                best = std::min(best, at(qx, qy, qz) + 1);
              }
          at(x, y, z) = static_cast<uint8_t>(std::min(best, LHVIS_BRICK_DISTANCE_MAX));
        }
  };
  pass(+1);
  pass(-1);
}

// The cell bits of every brick that may contribute: a cell (the eight voxels around its lower
// corner) may contribute when a table texel its value ranges can reach has opacity > 0. Exact, as
// the brick test: trilinear interpolation inside a cell stays within its corners' range.
template <class T>
void computeCellMasks(const RenderScene& scene, PreparedTf& p, const OpacitySat& sat, bool fieldGradient) {
  const BrickGrid& b = scene.bricks();
  const int bs = b.size;
  p.cellWords = (bs * bs * bs + LHVIS_CELL_WORD_BITS - 1) / LHVIS_CELL_WORD_BITS;
  p.cellMasks.assign(static_cast<std::size_t>(b.count() * p.cellWords), 0);
  const Dims n = scene.volume().dims();
  const T* values = scene.volume().template data<T>();
  const float* gradient = scene.gradientTexels();
  const float* lh = scene.lhTexels();
  const LookupTable& t = p.table;
  parallelFor(0, b.nz, 1, [&](int64_t z0, int64_t z1) {
    for (int64_t bz = z0; bz < z1; ++bz)
      for (int64_t by = 0; by < b.ny; ++by)
        for (int64_t bx = 0; bx < b.nx; ++bx) {
          const int64_t brick = bx + b.nx * (by + b.ny * bz);
          if (p.brickDistance[static_cast<std::size_t>(brick)] != 0) continue;
          uint32_t* mask = p.cellMasks.data() + brick * p.cellWords;
          for (int64_t ck = bz * bs; ck < std::min<int64_t>((bz + 1) * bs, n.z - 1); ++ck)
            for (int64_t cj = by * bs; cj < std::min<int64_t>((by + 1) * bs, n.y - 1); ++cj)
              for (int64_t ci = bx * bs; ci < std::min<int64_t>((bx + 1) * bs, n.x - 1); ++ci) {
                float x0 = std::numeric_limits<float>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
                for (int c = 0; c < 8; ++c) {
                  const int64_t v = n.index(ci + (c & 1), cj + ((c >> 1) & 1), ck + (c >> 2));
                  float x = 0, y = 0;
                  switch (p.kind) {
                    case TfKind::Intensity1D:
                      x = static_cast<float>(values[v]);
                      break;
                    case TfKind::IntensityGradient2D:
                      x = static_cast<float>(values[v]);
                      y = fieldGradient ? gradient[v * 4 + 3] : 0.0f;
                      break;
                    case TfKind::Lh:
                      x = lh[v * 2];
                      y = lh[v * 2 + 1];
                      break;
                  }
                  x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
                }
                const LutIndexRange rx = lutIndexRange(x0, x1, t.xLo, t.xHi, t.width);
                LutIndexRange ry{0, t.height - 1};
                if (p.kind == TfKind::Lh || (p.kind == TfKind::IntensityGradient2D && fieldGradient))
                  ry = lutIndexRange(y0, y1, t.yLo, t.yHi, t.height);
                if (!sat.any(rx.first, rx.last, ry.first, ry.last)) continue;
                const int bit = static_cast<int>((ci - bx * bs) + bs * ((cj - by * bs) + bs * (ck - bz * bs)));
                mask[bit >> LHVIS_CELL_WORD_SHIFT] |= uint32_t{1} << (bit & (LHVIS_CELL_WORD_BITS - 1));
              }
        }
  });
}

}  // namespace

namespace {

// Both tables have the same texels and domain, and opacity > 0 at the same texels.
bool sameOccupancy(const LookupTable& a, const LookupTable& b) {
  if (a.width != b.width || a.height != b.height || a.xLo != b.xLo || a.xHi != b.xHi || a.yLo != b.yLo || a.yHi != b.yHi ||
      a.filter != b.filter || a.texels.size() != b.texels.size())
    return false;
  for (std::size_t i = 0; i < a.texels.size(); ++i)
    if ((a.texels[i].a > 0) != (b.texels[i].a > 0)) return false;
  return true;
}

}  // namespace

void validate(const RenderOptions& o) {
  auto bad = [](const char* field, const std::string& what) { throw OptionError(field, what); };
  if (o.width < 1 || o.height < 1 || o.width > kMaxImageSide || o.height > kMaxImageSide)
    bad("RenderOptions.size", fmt::format("image size {}x{} must lie in [1, {}] pixels per side", o.width, o.height, kMaxImageSide));
  if (int64_t{o.width} * o.height > kMaxImagePixels)
    bad("RenderOptions.size", fmt::format("image size {}x{} has {} pixels; at most {} ({}x{})", o.width, o.height,
                                          int64_t{o.width} * o.height, kMaxImagePixels, 8192, 8192));
  optcheck::real("RenderOptions.step", o.step, kMinRenderStep, kMaxRenderStep, "voxels");
  if (!(o.referenceStep > 0) || !std::isfinite(o.referenceStep))
    bad("RenderOptions.referenceStep", fmt::format("reference step must be positive, got {}", o.referenceStep));
  if (!(o.terminationOpacity > 0 && o.terminationOpacity <= 1))
    bad("RenderOptions.terminationOpacity", fmt::format("termination opacity must lie in (0, 1], got {}", o.terminationOpacity));
  if (o.tileSize < 1 || o.tileSize > 1024)
    bad("RenderOptions.tileSize", fmt::format("tile size must lie in [1, 1024], got {}", o.tileSize));
  if (o.lutSize1D < 1 || o.lutSize1D > 65536 || o.lutSize2D < 1 || o.lutSize2D > 4096)
    bad("RenderOptions.lutSize", "table sizes must lie in [1, 65536] (1D) and [1, 4096] (2D)");
  for (float v : {o.background.r, o.background.g, o.background.b, o.background.a})
    if (!(v >= 0 && v <= 1)) bad("RenderOptions.background", "background colour and opacity must lie in [0, 1]");
  const Material& m = o.material;
  if (!(m.ambient >= 0 && m.diffuse >= 0 && m.specular >= 0 && m.shininess >= 0))
    bad("RenderOptions.material", "material coefficients must not be negative");
  const Vec3d& l = o.lightDirection;
  if (!(length(l) > 0) || !std::isfinite(length(l)))
    bad("RenderOptions.lightDirection", fmt::format("the light direction ({}, {}, {}) must be finite and not zero", l.x, l.y, l.z));
}

namespace {

Mat3f toMat3f(const Mat3d& m) {
  Mat3f r;
  for (int i = 0; i < 3; ++i)
    r.row[i].v = {static_cast<float>(m.m[i][0]), static_cast<float>(m.m[i][1]), static_cast<float>(m.m[i][2])};
  return r;
}

// What render and makeFrameParams require of their inputs besides a resolvable camera.
void checkFrameInputs(const RenderScene& scene, const PreparedTf& tf, const RenderOptions& o) {
  validate(o);
  LHVIS_ASSERT(static_cast<int64_t>(tf.brickDistance.size()) == scene.bricks().count(),
               "prepared for {} bricks, scene has {}", tf.brickDistance.size(), scene.bricks().count());
  if (tf.kind == TfKind::IntensityGradient2D && tf.usesFieldGradient && (o.onTheFlyGradient || !scene.gradient()))
    throw InputError(kTfSubject,
                     "prepared for the precomputed gradient field, but this frame differentiates on the fly");
  if (tf.kind == TfKind::Lh && !scene.lh())
    throw InputError(kTfSubject, "an LH transfer function needs the volume's LH values");
}

// A CPU frame: the shared parameters, the sampler over the scene's arrays, and how the image is
// cut into tiles.
template <class T>
struct Frame {
  FrameParams params;
  CpuSampler<T> sampler;
  int width, height, tile, tilesX;
  bool keepFloat;
};

// The pixel rectangle [x0, x1) x [y0, y1) that covers the projection of the index-space box
// [lo, hi] (two pixels of margin); the whole image when the eye is near or inside the box.
void projectedRect(const CameraFrame& cam, const Geometry& geo, const Vec3d& lo, const Vec3d& hi, int& x0, int& y0,
                   int& x1, int& y1) {
  x0 = 0, y0 = 0, x1 = cam.width, y1 = cam.height;
  const Vec3d eye{cam.eye.x, cam.eye.y, cam.eye.z}, fw{cam.forward.x, cam.forward.y, cam.forward.z},
      rt{cam.right.x, cam.right.y, cam.right.z}, up{cam.up.x, cam.up.y, cam.up.z};
  double sx0 = 1e30, sx1 = -1e30, sy0 = 1e30, sy1 = -1e30;
  for (int c = 0; c < 8; ++c) {
    const Vec3d ijk{(c & 1) ? hi.x : lo.x, (c & 2) ? hi.y : lo.y, (c & 4) ? hi.z : lo.z};
    const Vec3d v = geo.indexToWorld(ijk) - eye;
    double sx, sy;
    if (cam.orthographic) {
      sx = dot(v, rt) / cam.halfWidth;
      sy = dot(v, up) / cam.halfHeight;
    } else {
      const double z = dot(v, fw);
      if (z < 1e-3) return;  // a corner at or behind the eye: no simple bound
      sx = dot(v, rt) / (z * cam.tanHalfX);
      sy = dot(v, up) / (z * cam.tanHalfY);
    }
    sx0 = std::min(sx0, sx), sx1 = std::max(sx1, sx), sy0 = std::min(sy0, sy), sy1 = std::max(sy1, sy);
  }
  // Pixel px's centre is at sx = 2 (px + 0.5) / width - 1; rows run downward from sy = 1.
  auto col = [&](double sx) { return (sx + 1) * 0.5 * cam.width - 0.5; };
  auto row = [&](double sy) { return (1 - sy) * 0.5 * cam.height - 0.5; };
  x0 = static_cast<int>(std::clamp(std::floor(col(sx0)) - 2, 0.0, double(cam.width)));
  x1 = static_cast<int>(std::clamp(std::ceil(col(sx1)) + 3, 0.0, double(cam.width)));
  y0 = static_cast<int>(std::clamp(std::floor(row(sy1)) - 2, 0.0, double(cam.height)));
  y1 = static_cast<int>(std::clamp(std::ceil(row(sy0)) + 3, 0.0, double(cam.height)));
}

inline uint8_t toByte(float v) { return static_cast<uint8_t>(v * 255.0f + 0.5f); }  // v in [0, 1]

template <class T>
inline void storePixel(const Frame<T>& f, int px, int py, const RayColor& c, RenderResult& out) {
  const Color4 px4 = overBackground(f.params, c);
  if (f.keepFloat) out.pixels[static_cast<std::size_t>(py) * f.width + px] = px4;
  uint8_t* p8 = out.image.at(px, py);
  p8[0] = toByte(px4.r), p8[1] = toByte(px4.g), p8[2] = toByte(px4.b), p8[3] = toByte(px4.a);
}

void addStats(RenderStats& ts, const RayStats& rs) {
  ts.samples += rs.samples;
  ts.samplesSkipped += rs.skipped;
  ts.leaps += rs.leaps;
  ts.raysTerminated += rs.terminated;
}

// Rays marched together, step by step, in front-to-back mode: their dependency chains (a leap
// waits for a brick lookup, a sample for its trilinear fetch and table lookup) are independent,
// so the core overlaps them. 4 was the fastest of 1, 4, 8 and 16 on engine and bonsai (10-20%).
constexpr int kInterleavedRays = 4;

// One tile of pixels. flatten: everything the kernel calls is inlined into this loop, so that the
// small helpers shared with the GLSL version and the sampler's fetches cost nothing.
template <TfKind Kind, bool Labels, class T>
[[gnu::flatten]] void renderTile(const Frame<T>& f, int64_t tileIndex, RenderStats& ts, RenderResult& out) {
  const int x0 = static_cast<int>(tileIndex % f.tilesX) * f.tile, y0 = static_cast<int>(tileIndex / f.tilesX) * f.tile;
  const int x1 = std::min(f.width, x0 + f.tile), y1 = std::min(f.height, y0 + f.tile);
  if (f.params.mode != LHVIS_MODE_FRONT_TO_BACK) {
    for (int py = y0; py < y1; ++py)
      for (int px = x0; px < x1; ++px) {
        ++ts.rays;
        KernelRay ray;
        RayColor c;
        if (setupRay(f.params, px, py, ray)) {
          ++ts.raysHit;
          RayStats rs;
          c = marchRay<Kind, Labels>(f.params, f.sampler, ray, rs);
          addStats(ts, rs);
        }
        storePixel(f, px, py, c, out);
      }
    return;
  }
  // A local copy of the parameters: the ray states written in the loop cannot alias it, so its
  // fields stay in registers instead of being reloaded after every store. The sampler is read in
  // place: a local copy of it was 2-10% slower on engine and bonsai (measured; copies of
  // both cost 2-8%).
  const FrameParams params = f.params;
  const CpuSampler<T>& sampler = f.sampler;
  for (int py = y0; py < y1; ++py)
    for (int px0 = x0; px0 < x1; px0 += kInterleavedRays) {
      FrontToBackRay rays[kInterleavedRays];
      bool active[kInterleavedRays] = {};
      bool hit[kInterleavedRays] = {};
      const int n = std::min(kInterleavedRays, x1 - px0);
      bool any = false;
      for (int i = 0; i < n; ++i) {
        ++ts.rays;
        KernelRay ray;
        if (setupRay(f.params, px0 + i, py, ray)) {
          ++ts.raysHit;
          hit[i] = true;
          beginFrontToBack(f.params, ray, rays[i]);
          active[i] = rays[i].k < rays[i].kEnd;
          any = any || active[i];
        }
      }
      while (any) {
        any = false;
        for (int i = 0; i < n; ++i)
          if (active[i]) {
            active[i] = stepFrontToBack<Kind, Labels>(params, sampler, rays[i]);
            any = any || active[i];
          }
      }
      for (int i = 0; i < n; ++i) {
        if (hit[i]) {
          endFrontToBack(rays[i]);
          addStats(ts, rays[i].stats);
        }
        storePixel(f, px0 + i, py, hit[i] ? rays[i].acc : RayColor{}, out);
      }
    }
}

template <TfKind Kind, class T>
void renderTiles(const RenderScene& scene, const FrameParams& params, const PreparedTf& tf, const RenderOptions& o,
                 RenderResult& out) {
  Frame<T> f;
  f.params = params;
  CpuFrameData<T> d;
  d.values = scene.volume().template data<T>();
  d.gradient = scene.gradientTexels();
  d.lh = Kind == TfKind::Lh ? scene.lhTexels() : nullptr;
  d.lutTexels = tf.table.texels.data();
  d.brickDistance = tf.brickDistance.data();
  d.brickValueMax = scene.bricks().valueMax.data();
  d.cellMasks = tf.cellMasks.empty() ? nullptr : tf.cellMasks.data();
  d.labels = scene.labels();
  d.labelStyles = tf.labelStyles.data();
  f.sampler = makeCpuSampler(params, d);
  f.width = o.width;
  f.height = o.height;
  f.keepFloat = o.keepFloatPixels;
  f.tile = o.tileSize;
  f.tilesX = (o.width + f.tile - 1) / f.tile;
  const int tilesY = (o.height + f.tile - 1) / f.tile;
  std::vector<RenderStats> perTile(static_cast<std::size_t>(f.tilesX) * tilesY);
  const CancelToken* cancel = o.cancel;
  parallelFor(0, static_cast<int64_t>(f.tilesX) * tilesY, 1, [&](int64_t t0, int64_t t1) {
    // The label step is compiled into the loop only for frames that have labels.
    for (int64_t t = t0; t < t1; ++t)
      if ((cancel && cancel->isCancelled()) || processInterrupted()) throw CancelledError();
      else if (f.params.labels)
        renderTile<Kind, true, T>(f, t, perTile[static_cast<std::size_t>(t)], out);
      else
        renderTile<Kind, false, T>(f, t, perTile[static_cast<std::size_t>(t)], out);
  });
  for (const RenderStats& ts : perTile) {
    out.stats.rays += ts.rays;
    out.stats.raysHit += ts.raysHit;
    out.stats.samples += ts.samples;
    out.stats.samplesSkipped += ts.samplesSkipped;
    out.stats.leaps += ts.leaps;
    out.stats.raysTerminated += ts.raysTerminated;
  }
}

}  // namespace

PreparedTf prepareTransferFunction(const RenderScene& scene, const TransferFunction& tf, const RenderOptions& options,
                                   const PreparedTf* previous) {
  validate(options);
  PreparedTf p;
  p.kind = kindOf(tf);
  const BrickGrid& b = scene.bricks();
  // The gradient's brick ranges, only where the 2D function's test reads them.
  const BrickGrid* gb = p.kind == TfKind::IntensityGradient2D && scene.gradient() && !options.onTheFlyGradient
                            ? &scene.gradientRanges()
                            : &b;
  const bool fieldGradient = scene.gradient() && !options.onTheFlyGradient;
  switch (p.kind) {
    case TfKind::Intensity1D: {
      const auto& t = std::get<TransferFunction1D>(tf);
      validateTf1D(t, kTfSubject);
      p.table = rasterize1D(t, scene.range(), options.lutSize1D);
      break;
    }
    case TfKind::IntensityGradient2D: {
      const auto& t = std::get<TransferFunction2D>(tf);
      validateTf2D(t, kTfSubject);
      double gmax = scene.gradientMagnitudeMax();
      if (!(gmax > 0)) gmax = 1;  // a constant volume: any positive axis will do
      p.table = rasterize2D(t, scene.range(), gmax, options.lutSize2D, options.lutSize2D);
      p.usesFieldGradient = fieldGradient;
      break;
    }
    case TfKind::Lh: {
      const auto& t = std::get<LhTransferFunction>(tf);
      validateTfLh(t, kTfSubject);
      if (!scene.lh())
        throw InputError(kTfSubject,
                         "an LH transfer function needs the volume's LH values (lhvis analyze computes them)");
      if (t.histogram != scene.lhHistogram())
        throw InputError(kTfSubject,
                         fmt::format("the function is for {} LH values, the scene holds {} ones",
                                     t.histogram == LhHistogramKind::Mirrored ? "mirrored" : "standard",
                                     scene.lhHistogram() == LhHistogramKind::Mirrored ? "mirrored" : "standard"));
      p.table = rasterizeLh(t);
      if (t.gradientWeighting.enabled) {
        p.gradientReference = t.gradientWeighting.reference > 0
                                  ? t.gradientWeighting.reference
                                  : scene.gradientMagnitudePercentile(t.gradientWeighting.percentile);
        p.gradientWeightInv = p.gradientReference > 0 ? static_cast<float>(1.0 / p.gradientReference) : 0.0f;
      }
      break;
    }
  }

  // The kernels read each kind's table with that kind's filter (ray_kernel.hpp, classify).
  LHVIS_ASSERT((p.table.filter == LutFilter::Nearest) == (p.kind == TfKind::Lh), "table filter of a {} function",
               toString(p.kind));

  // The empty-space maps depend on the table only through which texels have opacity > 0.
  if (previous && previous->kind == p.kind && previous->usesFieldGradient == p.usesFieldGradient &&
      previous->brickDistance.size() == static_cast<std::size_t>(b.count()) && sameOccupancy(previous->table, p.table)) {
    p.brickDistance = previous->brickDistance;
    p.cellMasks = previous->cellMasks;
    p.cellWords = previous->cellWords;
    p.occupiedLo = previous->occupiedLo;
    p.occupiedHi = previous->occupiedHi;
    p.bricksEmpty = previous->bricksEmpty;
    return p;
  }

  // Which bricks may contribute: any texel their value ranges can reach has opacity > 0.
  const OpacitySat sat(p.table);
  const LookupTable& t = p.table;
  const int64_t count = b.count();
  p.brickDistance.assign(static_cast<std::size_t>(count), 0);
  int lo[3] = {b.nx, b.ny, b.nz}, hi[3] = {-1, -1, -1};
  for (int bz = 0; bz < b.nz; ++bz)
    for (int by = 0; by < b.ny; ++by)
      for (int bx = 0; bx < b.nx; ++bx) {
        const std::size_t i = static_cast<std::size_t>(bx + int64_t{b.nx} * (by + int64_t{b.ny} * bz));
        LutIndexRange rx{0, t.width - 1}, ry{0, t.height - 1};
        switch (p.kind) {
          case TfKind::Intensity1D:
            rx = lutIndexRange(b.valueMin[i], b.valueMax[i], t.xLo, t.xHi, t.width);
            break;
          case TfKind::IntensityGradient2D:
            rx = lutIndexRange(b.valueMin[i], b.valueMax[i], t.xLo, t.xHi, t.width);
            if (fieldGradient) ry = lutIndexRange(gb->gradientMin[i], gb->gradientMax[i], t.yLo, t.yHi, t.height);
            break;
          case TfKind::Lh:
            rx = lutIndexRange(b.lowMin[i], b.lowMax[i], t.xLo, t.xHi, t.width);
            ry = lutIndexRange(b.highMin[i], b.highMax[i], t.yLo, t.yHi, t.height);
            break;
        }
        const bool occupied = sat.any(rx.first, rx.last, ry.first, ry.last);
        p.brickDistance[i] = occupied ? 0 : LHVIS_BRICK_DISTANCE_MAX;
        if (occupied) {
          lo[0] = std::min(lo[0], bx), lo[1] = std::min(lo[1], by), lo[2] = std::min(lo[2], bz);
          hi[0] = std::max(hi[0], bx), hi[1] = std::max(hi[1], by), hi[2] = std::max(hi[2], bz);
        } else {
          ++p.bricksEmpty;
        }
      }
  if (p.bricksEmpty < count) chessboardDistance(p.brickDistance, b.nx, b.ny, b.nz);
  dispatchVoxelType(scene.volume().type(),
                    [&](auto tag) { computeCellMasks<decltype(tag)>(scene, p, sat, fieldGradient); });
  const Dims n = scene.volume().dims();
  if (hi[0] < 0) {
    p.occupiedLo = {1, 1, 1};
    p.occupiedHi = {0, 0, 0};  // lo > hi: nothing may contribute
  } else {
    const float bs = static_cast<float>(b.size);
    p.occupiedLo = {lo[0] * bs, lo[1] * bs, lo[2] * bs};
    p.occupiedHi = {std::min((hi[0] + 1) * bs, static_cast<float>(n.x - 1)),
                    std::min((hi[1] + 1) * bs, static_cast<float>(n.y - 1)),
                    std::min((hi[2] + 1) * bs, static_cast<float>(n.z - 1))};
  }
  return p;
}

void setLabelStyles(PreparedTf& tf, const LabelStyleTable& styles) {
  validateLabelStyles(styles, "label styles");
  tf.labelStyles = labelStyleTexels(styles);
}

FrameParams makeFrameParams(const RenderScene& scene, const CameraFrame& cam, const PreparedTf& tf,
                            const RenderOptions& o) {
  checkFrameInputs(scene, tf, o);
  LHVIS_ASSERT(cam.width == o.width && cam.height == o.height, "camera resolved for {}x{}, options ask for {}x{}",
               cam.width, cam.height, o.width, o.height);
  const Geometry& geo = scene.geometry();
  const Dims n = geo.dims;
  FrameParams f;
  f.camera = cam;
  f.volumeX = static_cast<int32_t>(n.x), f.volumeY = static_cast<int32_t>(n.y), f.volumeZ = static_cast<int32_t>(n.z);
  f.halfInvSpacing = toF(Vec3d{0.5 / geo.spacing.x, 0.5 / geo.spacing.y, 0.5 / geo.spacing.z});
  f.precomputedGradient = !o.onTheFlyGradient && scene.gradientTexels() ? 1 : 0;

  const BrickGrid& bg = scene.bricks();
  f.bricksX = bg.nx, f.bricksY = bg.ny, f.bricksZ = bg.nz, f.brickShift = bg.shift;
  f.occupiedLo = tf.occupiedLo;
  f.occupiedHi = tf.occupiedHi;
  f.cellMasks = tf.cellMasks.empty() ? 0 : 1;
  f.cellWords = tf.cellWords;
  // Labels only remove opacity or change colours, so the maps above, made from the TF alone, stay
  // exact with them (hidden objects are classified, not skipped).
  LHVIS_ASSERT(tf.labelStyles.size() <= static_cast<std::size_t>(LHVIS_LABEL_STYLES_MAX), "{} label styles",
               tf.labelStyles.size());
  f.labels = scene.labels() && !tf.labelStyles.empty() ? 1 : 0;
  f.labelCount = f.labels ? static_cast<int32_t>(tf.labelStyles.size()) : 0;

  // The step in mm and the opacity correction exponent, computed in double and rounded once.
  const double spacing = minSpacing(geo);
  f.mode = static_cast<int32_t>(o.mode);
  f.tfKind = static_cast<int32_t>(tf.kind);
  f.step = static_cast<float>(o.step * spacing);
  f.invStep = 1.0f / f.step;
  f.stepRatio = static_cast<float>(o.step / o.referenceStep);
  f.shading = o.shading ? 1 : 0;
  f.earlyTermination = o.earlyRayTermination ? 1 : 0;
  f.emptySpaceSkipping = o.emptySpaceSkipping ? 1 : 0;
  f.terminationOpacity = static_cast<float>(o.terminationOpacity);
  // Gradients below 0.1% of the value range per voxel are noise, not a surface orientation.
  const double minG = 1e-3 * scene.range().width() / spacing;
  f.minGradient2 = static_cast<float>(minG * minG);
  f.gradientWeightInv = tf.gradientWeightInv;
  f.material = o.material;
  if (tf.kind == TfKind::Intensity1D) {
    const LutView1D v = tf.table.view1D();
    f.lut1D = {v.lo, v.hi, v.scale, v.size};
  } else {
    const LutView2D v = tf.table.view2D();
    f.lut2D = {v.xLo, v.xHi, v.yLo, v.yHi, v.xScale, v.yScale, v.width, v.height};
  }

  // World -> index space: ijk = S^-1 D^-1 (x - origin). The shading frame is the grid's (the
  // gradient's), reached by D^-1 (= D^T for the orthonormal direction matrices of real data).
  const Mat3d dInv = inverse(geo.direction);
  Mat3d a = dInv;
  for (int c = 0; c < 3; ++c) {
    a.m[0][c] /= geo.spacing.x;
    a.m[1][c] /= geo.spacing.y;
    a.m[2][c] /= geo.spacing.z;
  }
  f.worldToIndex = toMat3f(a);
  f.worldOrigin = toF(geo.origin);
  f.worldToGrid = toMat3f(dInv);
  const Vec3d camRight{cam.right.x, cam.right.y, cam.right.z}, camUp{cam.up.x, cam.up.y, cam.up.z},
      camBack{-cam.forward.x, -cam.forward.y, -cam.forward.z};
  const Vec3d lv = normalize(o.lightDirection);
  f.toLight = toF(normalize(dInv * normalize(camRight * lv.x + camUp * lv.y + camBack * lv.z)));
  f.boxHi = {static_cast<float>(n.x - 1), static_cast<float>(n.y - 1), static_cast<float>(n.z - 1)};

  const float bgA = o.background.a;
  f.background = {o.background.r * bgA, o.background.g * bgA, o.background.b * bgA, bgA};
  // Rays whose pixels lie outside the projection of the box that may contribute (the occupied box
  // for compositing with skipping, the whole volume otherwise) meet nothing: they get the
  // background without being traced. Exact up to the margin of two pixels.
  const bool useOccupied = o.emptySpaceSkipping && o.mode != CompositingMode::MaximumIntensity;
  if (useOccupied && tf.occupiedLo.x > tf.occupiedHi.x) {
    f.rectX0 = f.rectY0 = f.rectX1 = f.rectY1 = 0;
  } else {
    const Vec3d lo = useOccupied ? Vec3d{tf.occupiedLo.x, tf.occupiedLo.y, tf.occupiedLo.z} : Vec3d{0, 0, 0};
    const Vec3d hi = useOccupied ? Vec3d{tf.occupiedHi.x, tf.occupiedHi.y, tf.occupiedHi.z}
                                 : Vec3d{double(n.x - 1), double(n.y - 1), double(n.z - 1)};
    projectedRect(cam, geo, lo, hi, f.rectX0, f.rectY0, f.rectX1, f.rectY1);
  }
  return f;
}

RenderResult render(const RenderScene& scene, const OrbitCamera& camera, const PreparedTf& tf, const RenderOptions& o) {
  checkFrameInputs(scene, tf, o);
  const CameraFrame cam = resolveCamera(camera, scene.geometry(), o.width, o.height);
  const FrameParams params = makeFrameParams(scene, cam, tf, o);
  RenderResult out;
  out.image = Image8(o.width, o.height, 4);
  if (o.keepFloatPixels) out.pixels.assign(static_cast<std::size_t>(o.width) * o.height, Color4{});
  dispatchVoxelType(scene.volume().type(), [&](auto t) {
    using T = decltype(t);
    switch (tf.kind) {
      case TfKind::Intensity1D:
        renderTiles<TfKind::Intensity1D, T>(scene, params, tf, o, out);
        break;
      case TfKind::IntensityGradient2D:
        renderTiles<TfKind::IntensityGradient2D, T>(scene, params, tf, o, out);
        break;
      case TfKind::Lh:
        renderTiles<TfKind::Lh, T>(scene, params, tf, o, out);
        break;
    }
  });
  out.stats.bricks = scene.bricks().count();
  out.stats.bricksEmpty = tf.bricksEmpty;
  return out;
}

RenderResult render(const RenderScene& scene, const OrbitCamera& camera, const TransferFunction& tf,
                    const RenderOptions& o) {
  return render(scene, camera, prepareTransferFunction(scene, tf, o), o);
}

}  // namespace lhvis
