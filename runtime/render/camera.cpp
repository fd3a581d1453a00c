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
