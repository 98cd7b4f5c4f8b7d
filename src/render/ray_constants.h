// Constants of the ray march that the CPU ray caster (C++) and the OpenGL one (GLSL) share. Both
// languages include this file, so it holds nothing but comments, an include guard and
// `#define NAME value` lines with plain literals: integers without suffixes, floats like 0.01
// (a float in GLSL, a double in C++, where frame.hpp and ray_kernel.hpp wrap them in typed
// constexpr constants and check that the conversion is exact).
#ifndef LHVIS_RAY_CONSTANTS_H
#define LHVIS_RAY_CONSTANTS_H

// FrameParams::mode: how samples are composited (CompositingMode; thesis Eq. 1.2, 1.3, 1.4).
#define LHVIS_MODE_FRONT_TO_BACK 0
#define LHVIS_MODE_BACK_TO_FRONT 1
#define LHVIS_MODE_MAXIMUM_INTENSITY 2

// FrameParams::tfKind: what a sample is classified by (TfKind in tf/tf_lookup.hpp).
#define LHVIS_TF_INTENSITY_1D 0
#define LHVIS_TF_INTENSITY_GRADIENT_2D 1
#define LHVIS_TF_LH 2

// The filter of each kind's table (LutFilter): linear for 1D and 2D, nearest for LH.
#define LHVIS_FILTER_LINEAR 0
#define LHVIS_FILTER_NEAREST 1

// Samples within this fraction of a step of an empty box's face are classified rather than
// skipped, so that rounding in p = origin + t dir never skips a sample just outside the box.
#define LHVIS_LATTICE_MARGIN 0.01
// Lattice indices are clamped to this (well inside a 32-bit int) before conversion from float.
#define LHVIS_LATTICE_INDEX_MAX 2000000000

// Bricks: a power of two of cells per side, 2^LHVIS_BRICK_SHIFT_MIN .. 2^LHVIS_BRICK_SHIFT_MAX.
#define LHVIS_BRICK_SHIFT_MIN 1
#define LHVIS_BRICK_SHIFT_MAX 6
// The brick distance map stores Chebyshev distances in bricks in 8 bits, capped here.
#define LHVIS_BRICK_DISTANCE_MAX 255
// Cell masks come in 32-bit words (GLSL 4.5 has no 64-bit integers): bit b of a brick's mask is
// bit (b & 31) of its word (b >> 5).
#define LHVIS_CELL_WORD_SHIFT 5
#define LHVIS_CELL_WORD_BITS 32

// Labels (FrameParams::labels): a label's style texel holds this in r when the label keeps the
// transfer function's colour (any r < 0 keeps it); a style table has at most this many texels,
// one per 16-bit label value.
#define LHVIS_LABEL_KEEP_COLOR -1.0
#define LHVIS_LABEL_STYLES_MAX 65536

#endif  // LHVIS_RAY_CONSTANTS_H
