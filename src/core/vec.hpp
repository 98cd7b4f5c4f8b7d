#pragma once
// Small fixed-size vector and matrix types used throughout lhvis. Plain structs, so that the same
// code can later run in a GPU shader translation or be copied to device memory unchanged.
#include <array>
#include <cmath>
#include <cstdint>

namespace lhvis {

template <class T>
struct Vec3 {
  T x{}, y{}, z{};

  constexpr T& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
  constexpr const T& operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  constexpr Vec3 operator+(const Vec3& o) const { return {x + o.x, y + o.y, z + o.z}; }
  constexpr Vec3 operator-(const Vec3& o) const { return {x - o.x, y - o.y, z - o.z}; }
  constexpr Vec3 operator-() const { return {-x, -y, -z}; }
  constexpr Vec3 operator*(T s) const { return {x * s, y * s, z * s}; }
  constexpr Vec3 operator/(T s) const { return {x / s, y / s, z / s}; }
  constexpr Vec3& operator+=(const Vec3& o) { x += o.x; y += o.y; z += o.z; return *this; }
  constexpr Vec3& operator-=(const Vec3& o) { x -= o.x; y -= o.y; z -= o.z; return *this; }
  constexpr Vec3& operator*=(T s) { x *= s; y *= s; z *= s; return *this; }
  constexpr bool operator==(const Vec3&) const = default;
};

template <class T>
constexpr Vec3<T> operator*(T s, const Vec3<T>& v) { return v * s; }
template <class T>
constexpr Vec3<T> mul(const Vec3<T>& a, const Vec3<T>& b) { return {a.x * b.x, a.y * b.y, a.z * b.z}; }
template <class T>
constexpr T dot(const Vec3<T>& a, const Vec3<T>& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
template <class T>
constexpr Vec3<T> cross(const Vec3<T>& a, const Vec3<T>& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <class T>
inline T length(const Vec3<T>& v) { return std::sqrt(dot(v, v)); }
template <class T>
inline Vec3<T> normalize(const Vec3<T>& v) {
  const T l = length(v);
  return l > T(0) ? v / l : Vec3<T>{};
}

using Vec3d = Vec3<double>;
using Vec3f = Vec3<float>;

// 3x3 matrix, row-major: m[row][col].
struct Mat3d {
  std::array<std::array<double, 3>, 3> m{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};

  static constexpr Mat3d identity() { return {}; }
  // Column c as a vector (for a direction matrix: the world direction of grid axis c).
  constexpr Vec3d column(int c) const { return {m[0][c], m[1][c], m[2][c]}; }
  constexpr void setColumn(int c, const Vec3d& v) { m[0][c] = v.x; m[1][c] = v.y; m[2][c] = v.z; }
  constexpr Vec3d operator*(const Vec3d& v) const {
    return {m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z, m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
            m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z};
  }
  constexpr Mat3d operator*(const Mat3d& o) const {
    Mat3d r;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) r.m[i][j] = m[i][0] * o.m[0][j] + m[i][1] * o.m[1][j] + m[i][2] * o.m[2][j];
    return r;
  }
  constexpr Mat3d transposed() const {
    Mat3d r;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) r.m[i][j] = m[j][i];
    return r;
  }
  constexpr bool operator==(const Mat3d&) const = default;
};

// Grid dimensions, x fastest.
struct Dims {
  int64_t x = 0, y = 0, z = 0;
  constexpr int64_t count() const { return x * y * z; }
  constexpr int64_t operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  constexpr int64_t index(int64_t i, int64_t j, int64_t k) const { return i + x * (j + y * k); }
  constexpr bool contains(int64_t i, int64_t j, int64_t k) const {
    return i >= 0 && j >= 0 && k >= 0 && i < x && j < y && k < z;
  }
  constexpr bool operator==(const Dims&) const = default;
};

}  // namespace lhvis
