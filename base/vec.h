// Small value types shared by every layer: 3-vectors and 3-D integer indices.
#pragma once

#include <cmath>
#include <cstdint>
#include <ostream>

namespace kinvis {

template <typename T>
struct Vec3 {
  T x = 0, y = 0, z = 0;
  constexpr T& operator[](int axis) { return axis == 0 ? x : (axis == 1 ? y : z); }
  constexpr const T& operator[](int axis) const { return axis == 0 ? x : (axis == 1 ? y : z); }
  friend constexpr Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
  friend constexpr Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
  friend constexpr Vec3 operator-(Vec3 a) { return {-a.x, -a.y, -a.z}; }
  friend constexpr Vec3 operator*(Vec3 a, T s) { return {a.x * s, a.y * s, a.z * s}; }
  friend constexpr Vec3 operator*(T s, Vec3 a) { return {a.x * s, a.y * s, a.z * s}; }
  friend constexpr Vec3 operator/(Vec3 a, T s) { return {a.x / s, a.y / s, a.z / s}; }
  friend constexpr bool operator==(Vec3 a, Vec3 b) {
    return a.x == b.x && a.y == b.y && a.z == b.z;
  }
  friend std::ostream& operator<<(std::ostream& out, Vec3 v) {
    return out << '(' << v.x << ", " << v.y << ", " << v.z << ')';
  }
};
using Vec3f = Vec3<float>;
using Vec3d = Vec3<double>;

template <typename T>
constexpr T dot(Vec3<T> a, Vec3<T> b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
template <typename T>
constexpr Vec3<T> cross(Vec3<T> a, Vec3<T> b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <typename T>
T length(Vec3<T> a) {
  return std::sqrt(dot(a, a));
}
template <typename T>
Vec3<T> normalize(Vec3<T> a) {
  const T len = length(a);
  return len > T(0) ? a / len : Vec3<T>{};
}

// Reads and writes a Vec3 through its components. GCC vectorises a loop over arrays of Vec3
// only when no statement in it copies a whole Vec3; hot loops use these instead.
template <typename T>
constexpr Vec3<T> loadComponents(const Vec3<T>& v) {
  return {v.x, v.y, v.z};
}
template <typename T>
constexpr void storeComponents(Vec3<T>& to, Vec3<T> v) {
  to.x = v.x;
  to.y = v.y;
  to.z = v.z;
}

// A voxel or brick coordinate, or a count along each axis. x varies fastest in memory.
struct Index3 {
  std::int64_t x = 0, y = 0, z = 0;
  constexpr std::int64_t& operator[](int axis) { return axis == 0 ? x : (axis == 1 ? y : z); }
  constexpr const std::int64_t& operator[](int axis) const {
    return axis == 0 ? x : (axis == 1 ? y : z);
  }
  constexpr std::int64_t volume() const { return x * y * z; }
  friend constexpr bool operator==(Index3 a, Index3 b) {
    return a.x == b.x && a.y == b.y && a.z == b.z;
  }
  friend std::ostream& operator<<(std::ostream& out, Index3 v) {
    return out << v.x << 'x' << v.y << 'x' << v.z;
  }
};

}  // namespace kinvis
