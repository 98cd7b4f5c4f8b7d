// The OpenGL ray caster's compute shader: render/ray_kernel.hpp's ray march, function for
// function, in GLSL 4.50. The C++ side prepends `#version 450 core` and render/ray_constants.h,
// so the LHVIS_* constants are the very ones the CPU reads. Each function below names its C++
// twin; the arithmetic is the same, step by step (lattice, leaps, opacity correction,
// classification, compositing, early termination), and the data access is the sampler of
// cpu_sampler.hpp written over textures and storage buffers:
// - values, gradients and LH pairs: hardware trilinear filtering of 3D textures at texture
//   coordinate (x + 0.5) / n, x the position clamped into the volume box as locateCell clamps it
//   (the GPU's filter weights are the only place where the two pictures may differ);
// - tables, label styles and cell masks: storage buffers read texel by texel, with the lookups of
//   tf/tf_lookup.hpp (so the filtering of the tables is exactly the CPU's);
// - brick distances and brick maxima: texelFetch from integer / float 3D textures;
// - labels: texelFetch at the nearest voxel by ray_kernel.hpp's rule.
// One invocation per pixel; the pixel is written as 8-bit RGBA packed into one uint, rounded as
// the CPU's storePixel rounds.

layout(local_size_x = 8, local_size_y = 8) in;

// --- FrameParams (render/frame.hpp), std140, member for member ---------------------------------
struct CameraFrame {
  vec3 eye;
  float tanHalfX;
  vec3 forward;
  float tanHalfY;
  vec3 right;
  float halfWidth;
  vec3 up;
  float halfHeight;
  int width, height;
  int orthographic;
  int pad0;
};
struct Color4 {
  float r, g, b, a;
};
struct Material {
  float ambient, diffuse, specular, shininess;
};
struct LutParams1D {
  float lo, hi, scale;
  int size;
};
struct LutParams2D {
  float xLo, xHi, yLo, yHi;
  float xScale, yScale;
  int width, height;
};

layout(std140, binding = 0) uniform FrameParamsBlock {
  CameraFrame camera;
  layout(row_major) mat3 worldToIndex;  // Mat3f: three rows padded to vec4
  layout(row_major) mat3 worldToGrid;
  vec3 worldOrigin;
  float step;
  vec3 toLight;
  float invStep;
  vec3 boxHi;
  float stepRatio;
  vec3 halfInvSpacing;
  float terminationOpacity;
  vec3 occupiedLo;
  float minGradient2;
  vec3 occupiedHi;
  float gradientWeightInv;
  Color4 background;
  Material material;
  LutParams1D lut1D;
  LutParams2D lut2D;
  int volumeX, volumeY, volumeZ;
  int mode;
  int tfKind;
  int shading;
  int earlyTermination;
  int emptySpaceSkipping;
  int precomputedGradient;
  int bricksX, bricksY, bricksZ;
  int brickShift;
  int cellMasks;
  int cellWords;
  int fpad0;
  int rectX0, rectY0, rectX1, rectY1;
  int labels;
  int labelCount;
  int fpad1, fpad2;
} f;

// --- the data (GlRayCaster's uploads) -----------------------------------------------------------
layout(binding = 0) uniform sampler3D uVolume;    // linear, clamp to edge
layout(binding = 1) uniform sampler3D uGradient;  // gx, gy, gz, |g| (precomputedGradient)
layout(binding = 2) uniform sampler3D uLh;        // F_L, F_H
layout(binding = 3) uniform usampler3D uBrickDistance;
layout(binding = 4) uniform sampler3D uBrickValueMax;
layout(binding = 5) uniform usampler3D uLabels;
layout(std430, binding = 1) readonly buffer LutTexels { vec4 lutTexels[]; };
layout(std430, binding = 2) readonly buffer CellMaskWords { uint cellMaskWords[]; };
layout(std430, binding = 3) readonly buffer LabelStyleTexels { vec4 labelStyleTexels[]; };
layout(r32ui, binding = 0) writeonly uniform uimage2D uOut;
// The texel value v maps to the voxel's value v * uValueScale + uValueOffset (the native units
// the CPU reads: 255 for an R8 texture of uint8 voxels, 65535 for R16, 1 for R32F, with an offset
// for signed types stored unsigned).
uniform float uValueScale;
uniform float uValueOffset;

const float kInfinity = 1.0 / 0.0;

// --- tf/tf_lookup.hpp ----------------------------------------------------------------------------
vec4 lerp4(vec4 p, vec4 q, float t) { return p + t * (q - p); }
float lutCoordinate(float v, float lo, float scale) { return (v - lo) * scale - 0.5; }
int lutNearestIndex(float c, int n) { return clamp(int(floor(c + 0.5)), 0, n - 1); }
// lutLinearTap: returns (i0, i1) in xy and t in z (as floats: exact for table indices).
vec3 lutLinearTap(float c, int n) {
  if (!(c > 0.0)) return vec3(0.0, 0.0, 0.0);  // also NaN
  if (c >= float(n - 1)) return vec3(float(n - 1), float(n - 1), 0.0);
  const int i0 = int(c);
  return vec3(float(i0), float(i0 + 1), c - float(i0));
}
vec4 lookup1DLinear(float v) {
  const vec3 t = lutLinearTap(lutCoordinate(v, f.lut1D.lo, f.lut1D.scale), f.lut1D.size);
  return lerp4(lutTexels[int(t.x)], lutTexels[int(t.y)], t.z);
}
vec4 lookup2DLinear(float x, float y) {
  const vec3 tx = lutLinearTap(lutCoordinate(x, f.lut2D.xLo, f.lut2D.xScale), f.lut2D.width);
  const vec3 ty = lutLinearTap(lutCoordinate(y, f.lut2D.yLo, f.lut2D.yScale), f.lut2D.height);
  const int row0 = f.lut2D.width * int(ty.x), row1 = f.lut2D.width * int(ty.y);
  return lerp4(lerp4(lutTexels[row0 + int(tx.x)], lutTexels[row0 + int(tx.y)], tx.z),
               lerp4(lutTexels[row1 + int(tx.x)], lutTexels[row1 + int(tx.y)], tx.z), ty.z);
}
vec4 lookup2DNearest(float x, float y) {
  const int i = lutNearestIndex(lutCoordinate(x, f.lut2D.xLo, f.lut2D.xScale), f.lut2D.width);
  const int j = lutNearestIndex(lutCoordinate(y, f.lut2D.yLo, f.lut2D.yScale), f.lut2D.height);
  return lutTexels[i + f.lut2D.width * j];
}
// lookupLabelStyle: the neutral texel beyond the table.
vec4 lookupLabelStyle(uint label) {
  return label < uint(f.labelCount) ? labelStyleTexels[label]
                                    : vec4(LHVIS_LABEL_KEEP_COLOR, LHVIS_LABEL_KEEP_COLOR, LHVIS_LABEL_KEEP_COLOR, 1.0);
}

// --- the sampler (cpu_sampler.hpp) ----------------------------------------------------------------
struct Cell {
  ivec3 c;  // the lower corner (CpuCell i, j, k)
  vec3 x;   // the position clamped into the volume box
};
ivec3 volumeDims() { return ivec3(f.volumeX, f.volumeY, f.volumeZ); }
// locateCell
Cell locate(vec3 p) {
  const ivec3 n = volumeDims();
  Cell cell;
  cell.x = clamp(p, vec3(0.0), vec3(n - 1));
  cell.c = min(ivec3(cell.x), n - 2);
  return cell;
}
vec3 texCoord(vec3 x) { return (x + 0.5) / vec3(volumeDims()); }
// fetchScalar
float sampleValue(Cell cell) { return texture(uVolume, texCoord(cell.x)).r * uValueScale + uValueOffset; }
// CpuSampler::gradientOnTheFly
vec3 gradientOnTheFly(vec3 p) {
  const float dx = sampleValue(locate(p + vec3(1, 0, 0))) - sampleValue(locate(p - vec3(1, 0, 0)));
  const float dy = sampleValue(locate(p + vec3(0, 1, 0))) - sampleValue(locate(p - vec3(0, 1, 0)));
  const float dz = sampleValue(locate(p + vec3(0, 0, 1))) - sampleValue(locate(p - vec3(0, 0, 1)));
  return vec3(dx, dy, dz) * f.halfInvSpacing;
}
// CpuSampler::gradient: xyz the gradient, w its magnitude.
vec4 sampleGradient(Cell cell, vec3 p) {
  if (f.precomputedGradient != 0) return texture(uGradient, texCoord(cell.x));
  const vec3 g = gradientOnTheFly(p);
  return vec4(g, length(g));
}
vec2 sampleLh(Cell cell) { return texture(uLh, texCoord(cell.x)).rg; }
// CpuSampler::label: the nearest-voxel rule of ray_kernel.hpp.
uint sampleLabel(Cell cell) {
  const ivec3 v = cell.c + ivec3(greaterThanEqual(cell.x - vec3(cell.c), vec3(0.5)));
  return texelFetch(uLabels, v, 0).r;
}

// --- shading.hpp -----------------------------------------------------------------------------------
float specularPower(float x, float n) {
  const int whole = int(n);
  if (float(whole) != n || whole < 0 || whole > 1024) return pow(x, n);
  float r = 1.0;
  for (int e = whole; e > 0; e >>= 1, x *= x)
    if ((e & 1) != 0) r *= x;
  return r;
}
struct ShadingFrame {
  vec3 toLight, toEye, halfway;
};
vec3 shadeBlinnPhong(vec3 c, vec3 gradient, ShadingFrame s, float minGradient2) {
  const float g2 = dot(gradient, gradient);
  if (!(g2 > minGradient2)) return c * min(1.0, f.material.ambient + f.material.diffuse);
  vec3 n = gradient * (-1.0 / sqrt(g2));
  if (dot(n, s.toEye) < 0.0) n = -n;
  const float diffuse = max(dot(n, s.toLight), 0.0);
  const float nh = max(dot(n, s.halfway), 0.0);
  const float specular = diffuse > 0.0 ? specularPower(nh, f.material.shininess) : 0.0;
  const float k = f.material.ambient + f.material.diffuse * diffuse;
  const float sp = f.material.specular * specular;
  return min(c * k + sp, vec3(1.0));
}

// --- geometry (ray_kernel.hpp) ----------------------------------------------------------------------
struct KernelRay {
  vec3 origin, dir, invDir;
  float tNear, tFar;
  ShadingFrame shade;
};

// intersectBox: t0t1 = (t0, t1); false when the ray misses.
bool intersectBox(vec3 o, vec3 d, vec3 invD, vec3 lo, vec3 hi, float tMin, out vec2 t01) {
  float t0 = tMin, t1 = kInfinity;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0) {
      if (o[a] < lo[a] || o[a] > hi[a]) {
        t01 = vec2(t0, t1);
        return false;
      }
      continue;
    }
    const float inv = invD[a];
    float ta = (lo[a] - o[a]) * inv, tb = (hi[a] - o[a]) * inv;
    if (ta > tb) {
      const float s = ta;
      ta = tb;
      tb = s;
    }
    t0 = max(t0, ta);
    t1 = min(t1, tb);
  }
  t01 = vec2(t0, t1);
  return t0 < t1;
}
int sampleCount(float len, float invStep) { return len > 0.0 ? max(1, int(ceil(len * invStep))) : 0; }
vec3 unitVector(vec3 v) { return v * (1.0 / sqrt(dot(v, v))); }
float correctOpacity(float alpha, float exponent) {
  alpha = clamp(alpha, 0.0, 1.0);
  return exponent == 1.0 ? alpha : 1.0 - pow(1.0 - alpha, exponent);
}
bool pixelMayContribute(int px, int py) { return px >= f.rectX0 && px < f.rectX1 && py >= f.rectY0 && py < f.rectY1; }
// camera.hpp primaryRay
void primaryRay(int px, int py, out vec3 origin, out vec3 direction) {
  const float sx = 2.0 * (float(px) + 0.5) / float(f.camera.width) - 1.0;
  const float sy = 1.0 - 2.0 * (float(py) + 0.5) / float(f.camera.height);
  if (f.camera.orthographic != 0) {
    origin = f.camera.eye + f.camera.right * (sx * f.camera.halfWidth) + f.camera.up * (sy * f.camera.halfHeight);
    direction = f.camera.forward;
  } else {
    origin = f.camera.eye;
    const vec3 d = f.camera.forward + f.camera.right * (sx * f.camera.tanHalfX) + f.camera.up * (sy * f.camera.tanHalfY);
    direction = d * (1.0 / sqrt(dot(d, d)));
  }
}
// setupRay
bool setupRay(int px, int py, out KernelRay ray) {
  ray.origin = vec3(0.0);
  ray.dir = vec3(0.0);
  ray.invDir = vec3(0.0);
  ray.tNear = 0.0;
  ray.tFar = 0.0;
  if (!pixelMayContribute(px, py)) return false;
  vec3 ow, dw;
  primaryRay(px, py, ow, dw);
  ray.origin = f.worldToIndex * (ow - f.worldOrigin);
  ray.dir = f.worldToIndex * dw;
  ray.invDir = vec3(1.0 / ray.dir.x, 1.0 / ray.dir.y, 1.0 / ray.dir.z);
  vec2 t;
  if (!intersectBox(ray.origin, ray.dir, ray.invDir, vec3(0.0), f.boxHi, 0.0, t)) return false;
  ray.tNear = t.x;
  ray.tFar = t.y;
  const vec3 toEye = unitVector(f.worldToGrid * (-dw));
  ray.shade = ShadingFrame(f.toLight, toEye, unitVector(f.toLight + toEye));
  return true;
}
// overBackground: straight alpha, clamped.
vec4 overBackground(vec4 c) {
  const vec4 bg = vec4(f.background.r, f.background.g, f.background.b, f.background.a);
  const float rem = 1.0 - c.a;
  const vec4 o = c + rem * bg;
  const float inv = o.a >= 1.0 ? 1.0 : (o.a > 0.0 ? 1.0 / o.a : 0.0);
  return clamp(vec4(o.rgb * inv, o.a), 0.0, 1.0);
}

// --- classification (ray_kernel.hpp classify) ------------------------------------------------------
void applyLabelStyle(vec4 style, inout vec4 c) {
  c.a *= style.a;
  if (style.r >= 0.0) c.rgb = style.rgb;
}
// c: straight colour and opacity; g: the gradient (when shading needs it). False for a fully
// transparent sample. The tf kind and the label switch are uniform across the frame.
bool classify(vec3 p, Cell cell, bool needGradient, out vec4 c, out vec3 g) {
  g = vec3(0.0);
  vec4 style = vec4(0.0);
  const bool labelsOn = f.labels != 0;
  if (f.tfKind == LHVIS_TF_INTENSITY_1D) {
    c = lookup1DLinear(sampleValue(cell));
    if (!(c.a > 0.0)) return false;
    if (labelsOn) {
      style = lookupLabelStyle(sampleLabel(cell));
      if (!(style.a > 0.0)) return false;
    }
    if (needGradient) g = sampleGradient(cell, p).xyz;
  } else if (f.tfKind == LHVIS_TF_INTENSITY_GRADIENT_2D) {
    const vec4 gm = sampleGradient(cell, p);
    g = gm.xyz;
    c = lookup2DLinear(sampleValue(cell), gm.w);
    if (!(c.a > 0.0)) return false;
    if (labelsOn) {
      style = lookupLabelStyle(sampleLabel(cell));
      if (!(style.a > 0.0)) return false;
    }
  } else {
    const vec2 lh = sampleLh(cell);
    c = lookup2DNearest(lh.x, lh.y);
    if (!(c.a > 0.0)) return false;
    if (labelsOn) {
      style = lookupLabelStyle(sampleLabel(cell));
      if (!(style.a > 0.0)) return false;
    }
    float magnitude = 0.0;
    if (needGradient || f.gradientWeightInv > 0.0) {
      const vec4 gm = sampleGradient(cell, p);
      g = gm.xyz;
      magnitude = gm.w;
    }
    // Thesis 4.5.3, figure 4.10: boundaries (high |g|) keep their opacity, interiors fade.
    if (f.gradientWeightInv > 0.0) c.a *= min(1.0, magnitude * f.gradientWeightInv);
    if (!(c.a > 0.0)) return false;
  }
  if (labelsOn) {
    applyLabelStyle(style, c);
    if (!(c.a > 0.0)) return false;
  }
  return true;
}

// --- empty-space skipping ----------------------------------------------------------------------------
// brickOf: the brick's coordinates and its linear index.
ivec3 brickOf(Cell cell) { return cell.c >> f.brickShift; }
int brickIndex(ivec3 b) { return b.x + f.bricksX * (b.y + f.bricksY * b.z); }
int brickDistance(ivec3 b) { return int(texelFetch(uBrickDistance, b, 0).r); }
float brickValueMax(ivec3 b) { return texelFetch(uBrickValueMax, b, 0).r; }
bool cellMayContribute(ivec3 b, Cell cell) {
  if (f.cellMasks == 0) return true;
  const int m = (1 << f.brickShift) - 1;
  const int bit = (cell.c.x & m) | ((cell.c.y & m) << f.brickShift) | ((cell.c.z & m) << (2 * f.brickShift));
  const uint word = cellMaskWords[brickIndex(b) * f.cellWords + (bit >> LHVIS_CELL_WORD_SHIFT)];
  return ((word >> uint(bit & (LHVIS_CELL_WORD_BITS - 1))) & 1u) != 0u;
}
void brickBox(ivec3 b, int dist, out vec3 lo, out vec3 hi) {
  const float size = float(1 << f.brickShift);
  lo = vec3(b - dist + 1) * size;
  hi = vec3(b + dist) * size;
}
float boxExit(KernelRay ray, vec3 lo, vec3 hi) {
  float t = kInfinity;
  for (int a = 0; a < 3; ++a) {
    if (ray.dir[a] > 0.0)
      t = min(t, (hi[a] - ray.origin[a]) * ray.invDir[a]);
    else if (ray.dir[a] < 0.0)
      t = min(t, (lo[a] - ray.origin[a]) * ray.invDir[a]);
  }
  return t;
}
float boxEntry(KernelRay ray, vec3 lo, vec3 hi) {
  float t = -kInfinity;
  for (int a = 0; a < 3; ++a) {
    if (ray.dir[a] > 0.0)
      t = max(t, (lo[a] - ray.origin[a]) * ray.invDir[a]);
    else if (ray.dir[a] < 0.0)
      t = max(t, (hi[a] - ray.origin[a]) * ray.invDir[a]);
  }
  return t;
}
int latticeAfter(float t, float tNear, float invStep) {
  const float k = ceil((t - tNear) * invStep - LHVIS_LATTICE_MARGIN);
  return k > float(LHVIS_LATTICE_INDEX_MAX) ? LHVIS_LATTICE_INDEX_MAX : int(max(k, -1.0));
}
int latticeBefore(float t, float tNear, float invStep) {
  const float k = floor((t - tNear) * invStep + LHVIS_LATTICE_MARGIN);
  return k < -1.0 ? -1 : int(min(k, float(LHVIS_LATTICE_INDEX_MAX)));
}
// clipToOccupied: the lattice range [k0, k1).
ivec2 clipToOccupied(KernelRay ray, int count) {
  vec2 t;
  if (f.occupiedLo.x > f.occupiedHi.x ||
      !intersectBox(ray.origin, ray.dir, ray.invDir, f.occupiedLo, f.occupiedHi, ray.tNear, t))
    return ivec2(0, 0);
  const int k0 = clamp(latticeAfter(t.x, ray.tNear, f.invStep), 0, count);
  const int k1 = clamp(latticeBefore(t.y, ray.tNear, f.invStep) + 1, k0, count);
  return ivec2(k0, k1);
}

// --- compositing -------------------------------------------------------------------------------------
// finishSample
void finishSample(KernelRay ray, float exponent, inout vec4 c, vec3 g) {
  c.a = correctOpacity(c.a, exponent);
  if (f.shading != 0) c.rgb = shadeBlinnPhong(c.rgb, g, ray.shade, f.minGradient2);
}

// marchFrontToBack (beginFrontToBack + stepFrontToBack as one loop); premultiplied result.
vec4 marchFrontToBack(KernelRay ray) {
  const float len = ray.tFar - ray.tNear;
  const int count = sampleCount(len, f.invStep);
  const float lastExponent = f.stepRatio * (len * f.invStep - float(count - 1));
  int k = 0, kEnd = count;
  if (f.emptySpaceSkipping != 0) {
    const ivec2 r = clipToOccupied(ray, count);
    k = r.x;
    kEnd = r.y;
  }
  vec4 acc = vec4(0.0);
  while (k < kEnd) {
    const vec3 p = ray.origin + ray.dir * (ray.tNear + float(k) * f.step);
    const Cell cell = locate(p);
    if (f.emptySpaceSkipping != 0) {
      const ivec3 b = brickOf(cell);
      const int dist = brickDistance(b);
      if (dist > 0) {
        vec3 lo, hi;
        brickBox(b, dist, lo, hi);
        k = clamp(latticeAfter(boxExit(ray, lo, hi), ray.tNear, f.invStep), k + 1, kEnd);
        continue;
      }
      if (!cellMayContribute(b, cell)) {
        ++k;
        continue;
      }
    }
    vec4 c;
    vec3 g;
    if (classify(p, cell, f.shading != 0, c, g)) {
      finishSample(ray, k == count - 1 ? lastExponent : f.stepRatio, c, g);
      const float w = (1.0 - acc.a) * c.a;
      acc += vec4(w * c.rgb, w);
      if (f.earlyTermination != 0 && acc.a >= f.terminationOpacity) break;
    }
    ++k;
  }
  return acc;
}

// marchBackToFront (thesis Eq. 1.3)
vec4 marchBackToFront(KernelRay ray) {
  const float len = ray.tFar - ray.tNear;
  const int count = sampleCount(len, f.invStep);
  const float lastExponent = f.stepRatio * (len * f.invStep - float(count - 1));
  int kBegin = 0, kEnd = count;
  if (f.emptySpaceSkipping != 0) {
    const ivec2 r = clipToOccupied(ray, count);
    kBegin = r.x;
    kEnd = r.y;
  }
  vec4 acc = vec4(0.0);
  int k = kEnd - 1;
  while (k >= kBegin) {
    const vec3 p = ray.origin + ray.dir * (ray.tNear + float(k) * f.step);
    const Cell cell = locate(p);
    if (f.emptySpaceSkipping != 0) {
      const ivec3 b = brickOf(cell);
      const int dist = brickDistance(b);
      if (dist > 0) {
        vec3 lo, hi;
        brickBox(b, dist, lo, hi);
        k = clamp(latticeBefore(boxEntry(ray, lo, hi), ray.tNear, f.invStep), kBegin - 1, k - 1);
        continue;
      }
      if (!cellMayContribute(b, cell)) {
        --k;
        continue;
      }
    }
    vec4 c;
    vec3 g;
    if (classify(p, cell, f.shading != 0, c, g)) {
      finishSample(ray, k == count - 1 ? lastExponent : f.stepRatio, c, g);
      acc = vec4((1.0 - c.a) * acc.rgb + c.a * c.rgb, (1.0 - c.a) * acc.a + c.a);
    }
    --k;
  }
  return acc;
}

// marchMaximum (thesis Eq. 1.4)
vec4 marchMaximum(KernelRay ray) {
  const float len = ray.tFar - ray.tNear;
  const int count = sampleCount(len, f.invStep);
  if (count == 0) return vec4(0.0);
  float best = -kInfinity, bestT = ray.tNear;
  int k = 0;
  while (k <= count) {  // k == count stands for the exit point
    const float t = k < count ? ray.tNear + float(k) * f.step : ray.tFar;
    const vec3 p = ray.origin + ray.dir * t;
    const Cell cell = locate(p);
    if (f.emptySpaceSkipping != 0 && k < count) {
      const ivec3 b = brickOf(cell);
      if (brickValueMax(b) <= best) {
        vec3 lo, hi;
        brickBox(b, 1, lo, hi);
        k = clamp(latticeAfter(boxExit(ray, lo, hi), ray.tNear, f.invStep), k + 1, count);
        continue;
      }
    }
    const float value = sampleValue(cell);
    if (value > best) {
      best = value;
      bestT = t;
    }
    ++k;
  }
  vec4 c;
  vec3 g;
  const vec3 pBest = ray.origin + ray.dir * bestT;
  if (!classify(pBest, locate(pBest), false, c, g)) return vec4(0.0);
  return vec4(c.a * c.rgb, c.a);
}

// storePixel's rounding: v * 255 + 0.5, truncated.
uint toByte(float v) { return uint(v * 255.0 + 0.5); }

void main() {
  const ivec2 px = ivec2(gl_GlobalInvocationID.xy);
  if (px.x >= f.camera.width || px.y >= f.camera.height) return;
  KernelRay ray;
  vec4 acc = vec4(0.0);
  if (setupRay(px.x, px.y, ray)) {
    if (f.mode == LHVIS_MODE_BACK_TO_FRONT)
      acc = marchBackToFront(ray);
    else if (f.mode == LHVIS_MODE_MAXIMUM_INTENSITY)
      acc = marchMaximum(ray);
    else
      acc = marchFrontToBack(ray);
  }
  const vec4 o = overBackground(acc);
  imageStore(uOut, px, uvec4(toByte(o.r) | (toByte(o.g) << 8) | (toByte(o.b) << 16) | (toByte(o.a) << 24)));
}
