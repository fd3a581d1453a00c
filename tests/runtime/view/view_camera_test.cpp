#include "runtime/view/view_camera.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "runtime/render/particle_animation.h"

namespace kinvis {
namespace {

constexpr float kPi = std::numbers::pi_v<float>;

// A framing of the unit cube's corners, +z up (a volume's).
Framing cubeFraming() {
  Framing framing;
  for (int i = 0; i < 8; ++i)
    framing.points.push_back({i & 1 ? 1.0f : -1.0f, i & 2 ? 1.0f : -1.0f, i & 4 ? 1.0f : -1.0f});
  framing.up = {0, 0, 1};
  return framing;
}

RenderSettings settingsAt(float azimuth, float elevation) {
  RenderSettings settings;
  settings.output.width = 640;
  settings.output.height = 360;
  settings.camera.azimuthDegrees = azimuth;
  settings.camera.elevationDegrees = elevation;
  return settings;
}

void expectNear(Vec3f a, Vec3f b, float tolerance) {
  EXPECT_NEAR(a.x, b.x, tolerance);
  EXPECT_NEAR(a.y, b.y, tolerance);
  EXPECT_NEAR(a.z, b.z, tolerance);
}

TEST(ViewCamera, ExplicitCameraIsTheFittedOne) {
  const RenderSettings settings = settingsAt(25, 20);
  const Framing framing = cubeFraming();
  const Camera fitted = framingCamera(settings, framing);
  RenderSettings explicitSettings = settings;
  explicitSettings.camera = explicitCamera(settings, framing);
  EXPECT_GT(explicitSettings.camera.distance, 0);
  const Camera same = framingCamera(explicitSettings, framing);
  expectNear(same.position, fitted.position, 1e-4f);
  expectNear(same.target, fitted.target, 1e-5f);
}

TEST(ViewCamera, ADragAlongTheHorizonTurnsTheAzimuthBack) {
  RenderSettings settings = settingsAt(30, 0);
  const ViewFrame frame{{0, 0, 1}, 640, 360};
  // The data turns with a drag to the right, so the camera goes the other way.
  orbitCamera(settings.camera, frame, 10 * kPi / 180, 0);
  EXPECT_NEAR(settings.camera.azimuthDegrees, 20, 1e-3);
  EXPECT_NEAR(settings.camera.elevationDegrees, 0, 1e-3);
  EXPECT_NEAR(settings.camera.rollDegrees, 0, 1e-3);
  orbitCamera(settings.camera, frame, 0, 15 * kPi / 180);  // a drag down looks from above
  EXPECT_NEAR(settings.camera.elevationDegrees, 15, 1e-3);
  EXPECT_NEAR(settings.camera.azimuthDegrees, 20, 1e-3);
}

TEST(ViewCamera, TheTrackballGoesOverThePoleWithoutLosingTheView) {
  // 120 degrees down from 20 degrees of elevation passes over the top: the view the rotation
  // describes must be what the settings give back, whatever azimuth and roll express it.
  RenderSettings settings = settingsAt(10, 20);
  const ViewFrame frame{{0, 0, 1}, 640, 360};
  const Vec3f up{0, 0, 1};
  const ViewBasis before = viewBasis(settings.camera, up);
  orbitCamera(settings.camera, frame, 0, 120 * kPi / 180);
  const ViewBasis after = viewBasis(settings.camera, up);
  // Rotating about the screen's right axis by -120 degrees, as the drag asks.
  const float a = -120 * kPi / 180;
  const Vec3f r = before.screenRight;
  auto rotate = [&](Vec3f v) {
    return v * std::cos(a) + cross(r, v) * std::sin(a) + r * (dot(r, v) * (1 - std::cos(a)));
  };
  expectNear(after.towardEye, rotate(before.towardEye), 1e-4f);
  expectNear(after.screenUp, rotate(before.screenUp), 1e-4f);
  EXPECT_LE(std::abs(settings.camera.elevationDegrees), 90.0f);
  // Upside down now: the roll carries it.
  EXPECT_NEAR(std::abs(settings.camera.rollDegrees), 180, 1e-2);
}

TEST(ViewCamera, ZoomKeepsThePointUnderTheCursor) {
  RenderSettings settings = settingsAt(25, 20);
  const Framing framing = cubeFraming();
  settings.camera = explicitCamera(settings, framing);
  const ViewFrame frame{{0, 0, 1}, 640, 360};
  // A point of the data under pixel (500, 100): on the line through that pixel.
  const Camera camera = framingCamera(settings, framing);
  const Vec3f world = unprojectPixel(camera, frame, 500, 100, 0.5f);
  const auto before = camera.projectToPixel(world, 640, 360);
  ASSERT_TRUE(before);
  EXPECT_NEAR(before->x, 500, 0.05);
  EXPECT_NEAR(before->y, 100, 0.05);
  const float distance = settings.camera.distance;
  zoomCamera(settings.camera, frame, 2, 500, 100);
  EXPECT_NEAR(settings.camera.distance, distance / 2, 1e-5);
  // The point on the target's plane under the cursor stays there.
  const Camera zoomed = framingCamera(settings, framing);
  const Vec3f onPlane = unprojectPixel(camera, frame, 500, 100, 0);  // the near plane's point
  const Vec3f towardEye = normalize(camera.position - camera.target);
  const Vec3f ray = normalize(onPlane - camera.position);
  const float t = dot(camera.target - camera.position, -towardEye) / dot(ray, -towardEye);
  const Vec3f focal = camera.position + ray * t;
  const auto after = zoomed.projectToPixel(focal, 640, 360);
  ASSERT_TRUE(after);
  EXPECT_NEAR(after->x, 500, 0.05);
  EXPECT_NEAR(after->y, 100, 0.05);
}

TEST(ViewCamera, PanMovesTheDataWithTheCursor) {
  RenderSettings settings = settingsAt(-40, 35);
  const Framing framing = cubeFraming();
  settings.camera = explicitCamera(settings, framing);
  const ViewFrame frame{{0, 0, 1}, 640, 360};
  const Vec3f target = settings.camera.target;
  const auto before = framingCamera(settings, framing).projectToPixel(target, 640, 360);
  panCamera(settings.camera, frame, 30, -12);
  const auto after = framingCamera(settings, framing).projectToPixel(target, 640, 360);
  ASSERT_TRUE(before && after);
  EXPECT_NEAR(after->x - before->x, 30, 0.05);
  EXPECT_NEAR(after->y - before->y, -12, 0.05);
}

TEST(ViewCamera, AxisViewsMatchRenderCameraNames) {
  CameraSettings camera;
  camera.rollDegrees = 30;
  axisView(camera, 5);  // top
  EXPECT_EQ(camera.elevationDegrees, 90);
  EXPECT_EQ(camera.rollDegrees, 0);
  axisView(camera, 3);  // right
  EXPECT_EQ(camera.azimuthDegrees, 90);
  EXPECT_EQ(camera.elevationDegrees, 0);
  // Looking straight down still has a well-defined screen up (no degenerate look-at).
  RenderSettings settings = settingsAt(0, 90);
  const Camera top = framingCamera(settings, cubeFraming());
  const Vec3f forward = normalize(top.target - top.position);
  EXPECT_LT(std::abs(dot(forward, normalize(top.up))), 1e-4f);
}

TEST(ViewCamera, RollTurnsThePictureOnScreen) {
  RenderSettings settings = settingsAt(0, 0);
  const Framing framing = cubeFraming();
  settings.camera = explicitCamera(settings, framing);
  const Vec3f top{0, 0, 1};  // above the target, on screen straight up
  const auto upright = framingCamera(settings, framing).projectToPixel(top, 640, 360);
  settings.camera.rollDegrees = 90;
  const auto rolled = framingCamera(settings, framing).projectToPixel(top, 640, 360);
  ASSERT_TRUE(upright && rolled);
  EXPECT_NEAR(upright->x, 320, 0.05);
  EXPECT_LT(upright->y, 180);
  // Counter-clockwise on screen: what was up is now on the left.
  EXPECT_NEAR(rolled->y, 180, 0.05);
  EXPECT_LT(rolled->x, 320);
}

TEST(ViewCamera, UnprojectInvertsProjection) {
  const RenderSettings settings = settingsAt(70, -25);
  const Camera camera = framingCamera(settings, cubeFraming());
  const ViewFrame frame{{0, 0, 1}, 640, 360};
  const Vec3f world{0.3f, -0.6f, 0.2f};
  const auto pixel = camera.projectToPixel(world, 640, 360);
  ASSERT_TRUE(pixel);
  expectNear(unprojectPixel(camera, frame, pixel->x, pixel->y, pixel->depth), world, 1e-3f);
}

}  // namespace
}  // namespace kinvis
