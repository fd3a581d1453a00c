#include "runtime/view/view_camera.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace kinvis {
namespace {

constexpr float kDegrees = std::numbers::pi_v<float> / 180.0f;

Vec3f unit(Vec3f v) {
  const float n = length(v);
  return n > 0 ? v * (1.0f / n) : v;
}

// v turned by `angle` radians about the unit `axis` (Rodrigues).
Vec3f rotated(Vec3f v, Vec3f axis, float angle) {
  return v * std::cos(angle) + cross(axis, v) * std::sin(angle) +
         axis * (dot(axis, v) * (1 - std::cos(angle)));
}

float wrapDegrees(float degrees) {
  degrees = std::fmod(degrees + 180.0f, 360.0f);
  if (degrees < 0) degrees += 360.0f;
  return degrees - 180.0f;
}

// The azimuth, elevation and roll of a view given as the direction towards the eye and the
// screen's up, about `up`.
void setFromBasis(CameraSettings& camera, Vec3f up, Vec3f towardEye, Vec3f screenUp) {
  const Vec3f right = std::abs(up.x) > 0.5f ? Vec3f{0, 1, 0} : Vec3f{1, 0, 0};
  const Vec3f front = cross(right, up);
  towardEye = unit(towardEye);
  const float sine = std::clamp(dot(towardEye, up), -1.0f, 1.0f);
  const float elevation = std::asin(sine);
  if (std::cos(elevation) < 1e-4f) {
    // Straight along the up axis: the azimuth is what makes the screen's up, the roll 0.
    const float sign = sine > 0 ? -1.0f : 1.0f;
    camera.azimuthDegrees =
        std::atan2(sign * dot(screenUp, right), sign * dot(screenUp, front)) / kDegrees;
    camera.elevationDegrees = sine > 0 ? 90.0f : -90.0f;
    camera.rollDegrees = 0;
    return;
  }
  camera.azimuthDegrees = std::atan2(dot(towardEye, right), dot(towardEye, front)) / kDegrees;
  camera.elevationDegrees = elevation / kDegrees;
  CameraSettings unrolled = camera;
  unrolled.rollDegrees = 0;
  const ViewBasis basis = viewBasis(unrolled, up);
  camera.rollDegrees =
      std::atan2(dot(screenUp, basis.screenRight), dot(screenUp, basis.screenUp)) / kDegrees;
  if (std::abs(camera.rollDegrees) < 1e-3f) camera.rollDegrees = 0;
}

float tanHalfFov(const CameraSettings& camera) {
  return std::tan(0.5f * camera.fovDegrees * kDegrees);
}

}  // namespace

CameraSettings explicitCamera(const RenderSettings& settings, const Framing& framing) {
  CameraSettings camera = settings.camera;
  if (camera.distance > 0) return camera;
  const Camera fitted = framingCamera(settings, framing);
  camera.target = fitted.target;
  camera.distance = std::max(length(fitted.position - fitted.target), 1e-6f);
  return camera;
}

void orbitCamera(CameraSettings& camera, const ViewFrame& frame, float right, float down) {
  const Vec3f up = upAxis(camera.up, frame.dataUp);
  const ViewBasis basis = viewBasis(camera, up);
  // The data turns with the drag, so the camera turns the other way.
  Vec3f eye = rotated(basis.towardEye, basis.screenUp, -right);
  Vec3f screenUp = basis.screenUp;
  const Vec3f screenRight = unit(cross(screenUp, eye));
  eye = rotated(eye, screenRight, -down);
  screenUp = rotated(screenUp, screenRight, -down);
  setFromBasis(camera, up, eye, screenUp);
}

void turnCamera(CameraSettings& camera, float degrees, float upDegrees) {
  camera.azimuthDegrees = wrapDegrees(camera.azimuthDegrees + degrees);
  camera.elevationDegrees = std::clamp(camera.elevationDegrees + upDegrees, -90.0f, 90.0f);
}

void panCamera(CameraSettings& camera, const ViewFrame& frame, float dx, float dy) {
  const ViewBasis basis = viewBasis(camera, upAxis(camera.up, frame.dataUp));
  const float perPixel =
      2 * camera.distance * tanHalfFov(camera) / static_cast<float>(std::max(frame.height, 1));
  camera.target = camera.target + (basis.screenRight * -dx + basis.screenUp * dy) * perPixel;
}

void zoomCamera(CameraSettings& camera, const ViewFrame& frame, float factor, float x, float y) {
  if (!(factor > 0)) return;
  const ViewBasis basis = viewBasis(camera, upAxis(camera.up, frame.dataUp));
  const float aspect =
      static_cast<float>(std::max(frame.width, 1)) / static_cast<float>(std::max(frame.height, 1));
  const float ndcX = 2 * x / static_cast<float>(std::max(frame.width, 1)) - 1;
  const float ndcY = 1 - 2 * y / static_cast<float>(std::max(frame.height, 1));
  const float half = tanHalfFov(camera) * camera.distance;
  const Vec3f under =
      camera.target + basis.screenRight * (ndcX * half * aspect) + basis.screenUp * (ndcY * half);
  camera.distance /= factor;
  camera.target = under + (camera.target - under) * (1 / factor);
}

void axisView(CameraSettings& camera, int view) {
  static constexpr float kViews[6][2] = {{0, 0}, {180, 0}, {90, 0}, {-90, 0}, {0, 90}, {0, -90}};
  if (view < 1 || view > 6) return;
  camera.azimuthDegrees = kViews[view - 1][0];
  camera.elevationDegrees = kViews[view - 1][1];
  camera.rollDegrees = 0;
}

Vec3f unprojectPixel(const Camera& camera, const ViewFrame& frame, float x, float y, float depth) {
  const Vec3f forward = unit(camera.target - camera.position);
  const Vec3f right = unit(cross(forward, camera.up));
  const Vec3f up = cross(right, forward);
  const float aspect =
      static_cast<float>(std::max(frame.width, 1)) / static_cast<float>(std::max(frame.height, 1));
  const float ndcX = 2 * x / static_cast<float>(std::max(frame.width, 1)) - 1;
  const float ndcY = 1 - 2 * y / static_cast<float>(std::max(frame.height, 1));
  const float n = camera.nearPlane, f = camera.farPlane;
  const float ndcZ = 2 * depth - 1;
  const float along = 2 * n * f / ((f + n) - ndcZ * (f - n));
  const float half = std::tan(0.5f * camera.verticalFovRadians);
  return camera.position + (forward + right * (ndcX * half * aspect) + up * (ndcY * half)) * along;
}

}  // namespace kinvis
