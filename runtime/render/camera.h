// A perspective camera for rendering meshes and volumes: where it stands, what it looks at and
// how wide it sees, with the matrices OpenGL wants and the framing and turntable moves a batch
// render needs. CPU only; the renderer takes the matrices, not the camera.
#pragma once

#include <array>
#include <optional>
#include <span>

#include "base/vec.h"

namespace kinvis {

// A 4x4 float matrix stored column-major (element (row, column) at m[column * 4 + row]), the
// layout glUniformMatrix4fv takes without transposing.
struct Mat4 {
  std::array<float, 16> m{};

  static Mat4 identity();
  float& operator()(int row, int column) { return m[static_cast<std::size_t>(column * 4 + row)]; }
  float operator()(int row, int column) const {
    return m[static_cast<std::size_t>(column * 4 + row)];
  }
  friend Mat4 operator*(const Mat4& a, const Mat4& b);
  // a * (p, 1) with the result divided by w; w itself is returned through `w` when asked.
  Vec3f transformPoint(Vec3f point, float* w = nullptr) const;
  // The upper-left 3x3 applied to a direction (no translation).
  Vec3f transformDirection(Vec3f direction) const;
};

// Where a world point lands on the image: pixel coordinates with (0, 0) the top-left corner of
// the top-left pixel (its centre is (0.5, 0.5)), and the window depth in [0, 1] as the default
// glDepthRange writes it.
struct PixelPoint {
  float x = 0, y = 0, depth = 0;
};

struct Camera {
  Vec3f position{0, 0, 3};
  Vec3f target{0, 0, 0};
  Vec3f up{0, 1, 0};                      // need not be unit or orthogonal to the view direction
  float verticalFovRadians = 0.6981317f;  // 40 degrees
  float nearPlane = 0.01f;                // distances along the view direction, world units
  float farPlane = 100.0f;

  // World -> view: right-handed, the camera at the origin looking down -z with +y up.
  Mat4 viewMatrix() const;
  // View -> clip for `aspect` = width / height, OpenGL conventions (depth -1 at near, +1 at far).
  Mat4 projectionMatrix(float aspect) const;
  // Unit vector from position towards target.
  Vec3f viewDirection() const;
  // How many pixels of an image `height` pixels tall one world unit spans at the target's
  // distance (perpendicular to the view).
  double pixelsPerUnitAtTarget(int height) const;

  // Keeps the view direction and field of view and moves the camera so the box's bounding
  // sphere fills the narrower of the two fields of view times `margin` (> 1 leaves a border),
  // with near and far planes hugging the sphere for depth precision.
  void fitToBounds(Vec3f boundsMin, Vec3f boundsMax, float aspect = 1.0f, float margin = 1.1f);
  // Keeps the view direction and field of view and moves the camera along it, aimed at the
  // centre of the points' bounding box, so that every point projects inside the frame shrunk
  // by `margin` (> 1 leaves a border): the data's projected extent fills the frame, so a long
  // object fills its width rather than the third a bounding sphere leaves. With `orbitTurns`
  // the points stay inside from every position of that orbit about up (a turntable). Near and
  // far planes hug the points' bounding sphere. No points: the unit cube's.
  void fitToPoints(std::span<const Vec3f> points, float aspect = 1.0f, float margin = 1.1f,
                   float orbitTurns = 0);
  // Turns the position about the axis through target along up (a turntable step); positive
  // angles are counter-clockwise seen from above (looking down -up).
  void orbit(float angleRadians);

  // The pixel a world point projects to on a width x height image; nullopt when it lies behind
  // the camera or outside the near/far range.
  std::optional<PixelPoint> projectToPixel(Vec3f world, int width, int height) const;
};

}  // namespace kinvis
