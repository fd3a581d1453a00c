#include "runtime/render/camera.h"

#include <algorithm>
#include <cmath>

#include "base/check.h"

namespace kinvis {

Mat4 Mat4::identity() {
  Mat4 result;
  for (int i = 0; i < 4; ++i) result(i, i) = 1.0f;
  return result;
}

Mat4 operator*(const Mat4& a, const Mat4& b) {
  Mat4 result;
  for (int row = 0; row < 4; ++row)
    for (int column = 0; column < 4; ++column) {
      float sum = 0.0f;
      for (int k = 0; k < 4; ++k) sum += a(row, k) * b(k, column);
      result(row, column) = sum;
    }
  return result;
}

Vec3f Mat4::transformPoint(Vec3f point, float* w) const {
  const Mat4& a = *this;
  float out[4];
  for (int row = 0; row < 4; ++row)
    out[row] = a(row, 0) * point.x + a(row, 1) * point.y + a(row, 2) * point.z + a(row, 3);
  if (w) *w = out[3];
  const float inverseW = out[3] != 0.0f ? 1.0f / out[3] : 1.0f;
  return {out[0] * inverseW, out[1] * inverseW, out[2] * inverseW};
}

Vec3f Mat4::transformDirection(Vec3f direction) const {
  const Mat4& a = *this;
  Vec3f out;
  for (int row = 0; row < 3; ++row)
    out[row] = a(row, 0) * direction.x + a(row, 1) * direction.y + a(row, 2) * direction.z;
  return out;
}

Vec3f Camera::viewDirection() const {
  const Vec3f direction = normalize(target - position);
  // A camera standing on its target still needs a direction; -z is the OpenGL default.
  return direction == Vec3f{} ? Vec3f{0, 0, -1} : direction;
}

double Camera::pixelsPerUnitAtTarget(int height) const {
  const double distance = length(target - position);
  return static_cast<double>(height) /
         (2 * distance * std::tan(0.5 * static_cast<double>(verticalFovRadians)));
}

Mat4 Camera::viewMatrix() const {
  const Vec3f forward = viewDirection();
  Vec3f right = normalize(cross(forward, up));
  // Looking straight along up leaves no plane to define "right"; any perpendicular will do.
  if (right == Vec3f{})
    right = normalize(cross(forward, std::abs(forward.x) < 0.9f ? Vec3f{1, 0, 0} : Vec3f{0, 1, 0}));
  const Vec3f trueUp = cross(right, forward);
  Mat4 view = Mat4::identity();
  for (int column = 0; column < 3; ++column) {
    view(0, column) = right[column];
    view(1, column) = trueUp[column];
    view(2, column) = -forward[column];
  }
  view(0, 3) = -dot(right, position);
  view(1, 3) = -dot(trueUp, position);
  view(2, 3) = dot(forward, position);
  return view;
}

Mat4 Camera::projectionMatrix(float aspect) const {
  KINVIS_CHECK(aspect > 0.0f);
  KINVIS_CHECK(nearPlane > 0.0f && farPlane > nearPlane);
  KINVIS_CHECK(verticalFovRadians > 0.0f && verticalFovRadians < 3.14159f);
  const float focal = 1.0f / std::tan(verticalFovRadians * 0.5f);
  Mat4 projection;
  projection(0, 0) = focal / aspect;
  projection(1, 1) = focal;
  projection(2, 2) = (farPlane + nearPlane) / (nearPlane - farPlane);
  projection(2, 3) = 2.0f * farPlane * nearPlane / (nearPlane - farPlane);
  projection(3, 2) = -1.0f;
  return projection;
}

void Camera::fitToBounds(Vec3f boundsMin, Vec3f boundsMax, float aspect, float margin) {
  KINVIS_CHECK(boundsMin.x <= boundsMax.x && boundsMin.y <= boundsMax.y &&
               boundsMin.z <= boundsMax.z);
  KINVIS_CHECK(aspect > 0.0f && margin > 0.0f);
  const Vec3f direction = viewDirection();
  const Vec3f center = (boundsMin + boundsMax) * 0.5f;
  // A single point still gets a finite view: a radius relative to where it is.
  const float radius =
      std::max(length(boundsMax - boundsMin) * 0.5f, 1e-3f * (1.0f + length(center)));
  const float halfVertical = verticalFovRadians * 0.5f;
  const float halfHorizontal = std::atan(std::tan(halfVertical) * aspect);
  const float distance = margin * radius / std::sin(std::min(halfVertical, halfHorizontal));
  target = center;
  position = center - direction * distance;
  nearPlane = std::max(distance - radius * 1.5f, distance * 1e-3f);
  farPlane = distance + radius * 1.5f;
}

namespace {

// The distance from `centre`, along -direction, at which every point lies inside the frustum
// of half-angle tangents tanX, tanY.
float fittingDistance(const Camera& camera, std::span<const Vec3f> points, Vec3f centre, float tanX,
                      float tanY) {
  const Vec3f forward = camera.viewDirection();
  const Mat4 view = camera.viewMatrix();
  const Vec3f right{view(0, 0), view(0, 1), view(0, 2)}, up{view(1, 0), view(1, 1), view(1, 2)};
  float distance = 0;
  for (const Vec3f& point : points) {
    const Vec3f offset = point - centre;
    // At distance d a point is depth d + z in front of the eye and must have |x| <= depth
    // tanX, |y| <= depth tanY.
    const float z = dot(offset, forward);
    distance = std::max(
        {distance, std::abs(dot(offset, right)) / tanX - z, std::abs(dot(offset, up)) / tanY - z});
  }
  return distance;
}

}  // namespace

void Camera::fitToPoints(std::span<const Vec3f> points, float aspect, float margin,
                         float orbitTurns) {
  KINVIS_CHECK(aspect > 0.0f && margin > 0.0f);
  static constexpr Vec3f kUnitCube[] = {{-1, -1, -1}, {1, 1, 1}};
  if (points.empty()) points = kUnitCube;
  Vec3f lo = points[0], hi = points[0];
  for (const Vec3f& point : points)
    for (int axis = 0; axis < 3; ++axis) {
      lo[axis] = std::min(lo[axis], point[axis]);
      hi[axis] = std::max(hi[axis], point[axis]);
    }
  const Vec3f centre = (lo + hi) * 0.5f;
  float radius = 0;
  for (const Vec3f& point : points) radius = std::max(radius, length(point - centre));
  // A single point still gets a finite view: a radius relative to where it is.
  radius = std::max(radius, 1e-3f * (1.0f + length(centre)));
  const float tanY = std::tan(verticalFovRadians * 0.5f) / margin;
  const float tanX = tanY * aspect;
  const Vec3f direction = viewDirection();
  target = centre;
  position = centre - direction;
  float distance = fittingDistance(*this, points, centre, tanX, tanY);
  if (orbitTurns != 0) {
    // Every 1/64 turn of the orbit (of one turn at most: the rest repeats it).
    const int samples = 64;
    const float span = std::min(std::abs(orbitTurns), 1.0f) * 6.2831853f;
    for (int k = 1; k <= samples; ++k) {
      Camera turned = *this;
      turned.orbit(span * static_cast<float>(k) / samples);
      distance = std::max(distance, fittingDistance(turned, points, centre, tanX, tanY));
    }
  }
  // A flat set seen edge on still needs the eye outside its bounding sphere.
  distance = std::max(distance, radius * 1.01f);
  position = centre - direction * distance;
  nearPlane = std::max(distance - radius * 1.5f, distance * 1e-3f);
  farPlane = distance + radius * 1.5f;
}

void Camera::orbit(float angleRadians) {
  Vec3f axis = normalize(up);
  KINVIS_CHECK(axis != Vec3f{});
  // Rodrigues' rotation of the offset from the target about the up axis.
  const Vec3f offset = position - target;
  const float c = std::cos(angleRadians), s = std::sin(angleRadians);
  const Vec3f rotated =
      offset * c + cross(axis, offset) * s + axis * (dot(axis, offset) * (1.0f - c));
  position = target + rotated;
}

std::optional<PixelPoint> Camera::projectToPixel(Vec3f world, int width, int height) const {
  KINVIS_CHECK(width > 0 && height > 0);
  const Mat4 clipFromWorld =
      projectionMatrix(static_cast<float>(width) / static_cast<float>(height)) * viewMatrix();
  float w = 0.0f;
  const Vec3f ndc = clipFromWorld.transformPoint(world, &w);
  if (w <= 0.0f || ndc.z < -1.0f || ndc.z > 1.0f) return std::nullopt;
  PixelPoint pixel;
  pixel.x = (ndc.x + 1.0f) * 0.5f * static_cast<float>(width);
  pixel.y = (1.0f - ndc.y) * 0.5f * static_cast<float>(height);  // image rows run top down
  pixel.depth = (ndc.z + 1.0f) * 0.5f;
  return pixel;
}

}  // namespace kinvis
