// The camera's matrices against known answers: the eye maps to the origin, the target onto -z,
// near and far to NDC depth -1 and +1, the target to the image centre; framing keeps a box in
// view with the documented distance; a turntable orbit is a rotation about up.
#include "runtime/render/camera.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

namespace kinvis {
namespace {

constexpr float kPi = std::numbers::pi_v<float>;

void expectNear(Vec3f actual, Vec3f expected, float tolerance = 1e-5f) {
  EXPECT_NEAR(actual.x, expected.x, tolerance) << actual << " vs " << expected;
  EXPECT_NEAR(actual.y, expected.y, tolerance) << actual << " vs " << expected;
  EXPECT_NEAR(actual.z, expected.z, tolerance) << actual << " vs " << expected;
}

Camera obliqueCamera() {
  Camera camera;
  camera.position = {2, 3, 4};
  camera.target = {-1, 0.5f, 0};
  camera.up = {0, 1, 0};
  return camera;
}

TEST(Mat4, MultipliesRowsByColumns) {
  Mat4 a = Mat4::identity(), b = Mat4::identity();
  a(0, 3) = 5;  // translate x by 5
  b(0, 0) = 2;  // scale x by 2
  expectNear((a * b).transformPoint({1, 1, 1}), {7, 1, 1});
  expectNear((b * a).transformPoint({1, 1, 1}), {12, 1, 1});
  // Column-major storage: the translation sits in the last column.
  EXPECT_EQ(a.m[12], 5.0f);
}

TEST(Camera, ViewMatrixPutsTheEyeAtTheOriginLookingDownMinusZ) {
  const Camera camera = obliqueCamera();
  const Mat4 view = camera.viewMatrix();
  expectNear(view.transformPoint(camera.position), {0, 0, 0});
  const float distance = length(camera.target - camera.position);
  expectNear(view.transformPoint(camera.target), {0, 0, -distance}, 1e-4f);
  // Rigid: lengths survive.
  EXPECT_NEAR(length(view.transformDirection({1, 2, 3})), length(Vec3f{1, 2, 3}), 1e-5f);
  // World up stays up on screen: it maps to positive view y.
  EXPECT_GT(view.transformDirection({0, 1, 0}).y, 0.0f);
}

TEST(Camera, ViewDirectionIsUnitTowardsTheTarget) {
  const Camera camera = obliqueCamera();
  expectNear(camera.viewDirection(), normalize(camera.target - camera.position));
  EXPECT_NEAR(length(camera.viewDirection()), 1.0f, 1e-6f);
}

TEST(Camera, ProjectionMapsNearAndFarToMinusOneAndOne) {
  Camera camera;
  camera.nearPlane = 0.5f;
  camera.farPlane = 20.0f;
  const Mat4 projection = camera.projectionMatrix(1.5f);
  EXPECT_NEAR(projection.transformPoint({0, 0, -0.5f}).z, -1.0f, 1e-5f);
  EXPECT_NEAR(projection.transformPoint({0, 0, -20.0f}).z, 1.0f, 1e-4f);
  // The top edge of the vertical field of view lands on NDC y = 1.
  const float halfFov = camera.verticalFovRadians * 0.5f;
  EXPECT_NEAR(projection.transformPoint({0, std::tan(halfFov) * 3, -3}).y, 1.0f, 1e-5f);
  // ... and the right edge, aspect times wider, on x = 1.
  EXPECT_NEAR(projection.transformPoint({std::tan(halfFov) * 1.5f * 3, 0, -3}).x, 1.0f, 1e-5f);
}

TEST(Camera, ProjectToPixelPutsTheTargetAtTheCentreAndUpAtTheTop) {
  const Camera camera = obliqueCamera();
  const auto centre = camera.projectToPixel(camera.target, 160, 120);
  ASSERT_TRUE(centre);
  EXPECT_NEAR(centre->x, 80.0f, 1e-3f);
  EXPECT_NEAR(centre->y, 60.0f, 1e-3f);
  const auto above = camera.projectToPixel(camera.target + Vec3f{0, 0.5f, 0}, 160, 120);
  ASSERT_TRUE(above);
  EXPECT_LT(above->y, 60.0f);  // image rows run top down
  // Behind the camera there is no pixel.
  EXPECT_FALSE(camera.projectToPixel(camera.position * 2.0f - camera.target, 160, 120));
}

TEST(Camera, FitToBoundsFramesTheBoxAtTheDocumentedDistance) {
  Camera camera = obliqueCamera();
  const Vec3f direction = camera.viewDirection();
  const Vec3f boundsMin{-1, -2, 0}, boundsMax{3, 1, 0.5f};
  const float aspect = 16.0f / 9.0f, margin = 1.1f;
  camera.fitToBounds(boundsMin, boundsMax, aspect, margin);
  const Vec3f centre = (boundsMin + boundsMax) * 0.5f;
  const float radius = length(boundsMax - boundsMin) * 0.5f;
  expectNear(camera.target, centre);
  expectNear(camera.viewDirection(), direction);  // direction kept
  // The vertical field of view is the narrower one here.
  const float expected = margin * radius / std::sin(camera.verticalFovRadians * 0.5f);
  EXPECT_NEAR(length(camera.position - centre), expected, 1e-4f);
  EXPECT_LT(camera.nearPlane, expected - radius);
  EXPECT_GT(camera.farPlane, expected + radius);
  const int width = 320, height = 180;
  for (int corner = 0; corner < 8; ++corner) {
    const Vec3f p{corner & 1 ? boundsMax.x : boundsMin.x, corner & 2 ? boundsMax.y : boundsMin.y,
                  corner & 4 ? boundsMax.z : boundsMin.z};
    const auto pixel = camera.projectToPixel(p, width, height);
    ASSERT_TRUE(pixel) << "corner " << p;
    EXPECT_GE(pixel->x, 0.0f);
    EXPECT_LE(pixel->x, static_cast<float>(width));
    EXPECT_GE(pixel->y, 0.0f);
    EXPECT_LE(pixel->y, static_cast<float>(height));
  }
}

TEST(Camera, FitToBoundsOfAPointGivesAUsableCamera) {
  Camera camera;
  camera.fitToBounds({1, 1, 1}, {1, 1, 1});
  EXPECT_GT(camera.nearPlane, 0.0f);
  EXPECT_GT(camera.farPlane, camera.nearPlane);
  EXPECT_TRUE(camera.projectToPixel({1, 1, 1}, 10, 10));
}

TEST(Camera, OrbitTurnsCounterClockwiseSeenFromAbove) {
  Camera camera;
  camera.position = {0, 1, 3};
  camera.target = {0, 1, 0};
  camera.orbit(kPi / 2);
  expectNear(camera.position, {3, 1, 0});
  expectNear(camera.target, {0, 1, 0});
  camera.orbit(kPi / 2);
  expectNear(camera.position, {0, 1, -3}, 1e-5f);
}

TEST(Camera, OrbitKeepsDistanceAndHeightAndAFullTurnReturns) {
  Camera camera = obliqueCamera();
  const Vec3f start = camera.position;
  const float distance = length(camera.position - camera.target);
  for (int step = 0; step < 36; ++step) {
    camera.orbit(2 * kPi / 36);
    EXPECT_NEAR(length(camera.position - camera.target), distance, 1e-4f);
    EXPECT_NEAR(camera.position.y, start.y, 1e-4f);
  }
  expectNear(camera.position, start, 1e-4f);
}

// The corners of a box 10 long and 1 across, seen side on in a 16:9 frame: fitted to its
// points, its length spans the frame's width shrunk by the margin (the bounding sphere would
// leave it a third of that), and every corner is inside.
std::vector<Vec3f> longBox() {
  std::vector<Vec3f> corners;
  for (int c = 0; c < 8; ++c)
    corners.push_back({c & 1 ? 5.0f : -5.0f, c & 2 ? 0.5f : -0.5f, c & 4 ? 0.5f : -0.5f});
  return corners;
}

TEST(Camera, FitToPointsMakesALongObjectSpanTheFrameWidth) {
  Camera camera;
  camera.position = {0, 0, 10};
  camera.target = {0, 0, 0};
  const int width = 1600, height = 900;
  const float margin = 1.1f;
  camera.fitToPoints(longBox(), float(width) / float(height), margin);
  float left = 1e9f, right = -1e9f;
  for (const Vec3f& corner : longBox()) {
    const auto pixel = camera.projectToPixel(corner, width, height);
    ASSERT_TRUE(pixel) << corner;
    left = std::min(left, pixel->x);
    right = std::max(right, pixel->x);
    EXPECT_GE(pixel->y, 0.0f);
    EXPECT_LE(pixel->y, float(height));
  }
  EXPECT_NEAR(right - left, width / margin, 2.0f);
  EXPECT_NEAR(0.5f * (left + right), width / 2.0f, 1.0f);
}

TEST(Camera, FitToPointsOverAnOrbitKeepsThePointsInFromEveryAngle) {
  Camera camera;
  camera.position = {0, 0, 10};
  camera.target = {0, 0, 0};
  camera.fitToPoints(longBox(), 16.0f / 9.0f, 1.1f, 1.0f);
  for (int step = 0; step < 48; ++step) {
    camera.orbit(2 * kPi / 48);
    for (const Vec3f& corner : longBox()) {
      const auto pixel = camera.projectToPixel(corner, 1600, 900);
      ASSERT_TRUE(pixel);
      EXPECT_GE(pixel->x, -1.0f) << step;
      EXPECT_LE(pixel->x, 1601.0f) << step;
    }
  }
}

}  // namespace
}  // namespace kinvis
