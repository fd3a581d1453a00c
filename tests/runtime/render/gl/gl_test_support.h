// Shared by the GL tests: a headless context per test suite, the small scenes the tests draw
// (a unit sphere seen from the front, rings of particles on it) and golden-image comparison.
//
// Golden images live in tests/data/golden/<name>.png. A mismatch writes
// <build>/golden-failures/<name>.actual.png and <name>.diff.png (|difference| x 8). To accept
// new images after an intended change, run scripts/accept-goldens.sh (it runs the GL tests with
// KINVIS_UPDATE_GOLDENS=1, which makes each golden test write its image instead of comparing),
// look at them, and commit them.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "base/error.h"
#include "formats/png_image.h"
#include "runtime/render/camera.h"
#include "runtime/render/frame_scene.h"
#include "runtime/render/gl/headless_context.h"
#include "runtime/surface/procedural_mesh.h"
#include "runtime/surface/surface_mesh.h"
#include "tests/support/golden.h"
#include "tests/support/test_support.h"

namespace kinvis::testing {

// One context for a suite: creating one costs tens of milliseconds on llvmpipe.
class GlTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    try {
      context_ = std::make_unique<HeadlessContext>();
    } catch (const Error& error) {
      contextError_ = error.what();
    }
  }
  static void TearDownTestSuite() { context_.reset(); }
  void SetUp() override { ASSERT_TRUE(context_) << contextError_; }
  static HeadlessContext& context() { return *context_; }

 private:
  static inline std::unique_ptr<HeadlessContext> context_;
  static inline std::string contextError_;
};

inline constexpr int kWidth = 160, kHeight = 120;

inline const SurfaceMesh& unitSphere() {
  static const SurfaceMesh mesh = SurfaceMesh::build(geodesicSphere(1.0f, 8));
  return mesh;
}

// Looking at the unit sphere from the front and a little above, the sphere filling 93 % of the
// frame's height (a box of half-size 0.62 has a bounding sphere of radius 1.074).
inline Camera frontCamera(int width = kWidth, int height = kHeight) {
  Camera camera;
  camera.position = {0.0f, 0.8f, 3.0f};
  camera.target = {0, 0, 0};
  camera.fitToBounds({-0.62f, -0.62f, -0.62f}, {0.62f, 0.62f, 0.62f},
                     static_cast<float>(width) / static_cast<float>(height), 1.0f);
  return camera;
}

inline FrameScene sceneFor(const Camera& camera, int width = kWidth, int height = kHeight) {
  FrameScene scene;
  scene.view = camera.viewMatrix();
  scene.projection =
      camera.projectionMatrix(static_cast<float>(width) / static_cast<float>(height));
  return scene;
}

// Owns the arrays a ParticleFrame views.
struct ParticleArrays {
  std::vector<Vec3f> positions, normals;
  std::vector<Rgba> colors;
  std::vector<float> sizes;
  std::vector<Vec3f> tail;
  std::size_t tailLength = 0;

  void add(Vec3f position, Vec3f normal, Rgba color, float size = 0.02f) {
    positions.push_back(position);
    normals.push_back(normal);
    colors.push_back(color);
    sizes.push_back(size);
  }
  ParticleFrame frame(const ParticleStyle& style) const {
    ParticleFrame particles;
    particles.positions = positions;
    particles.normals = normals;
    particles.colors = colors;
    particles.sizes = sizes;
    particles.tail = tail;
    particles.tailLength = tailLength;
    particles.style = style;
    return particles;
  }
};

inline constexpr Rgba kOrange{1.0f, 0.55f, 0.1f, 1.0f};

enum class Heading { kEast, kNorth };

// `count` particles round the unit sphere at latitude `latitude` (radians; longitude 0 faces
// +z), each with a history of `tailLength` positions trailing `step` radians apiece behind it
// as it moves towards `heading`.
inline ParticleArrays ring(int count, float latitude, std::size_t tailLength = 0,
                           float step = 0.06f, Heading heading = Heading::kEast,
                           Rgba color = kOrange) {
  ParticleArrays arrays;
  const auto onSphere = [](float longitude, float atLatitude) {
    return Vec3f{std::cos(atLatitude) * std::sin(longitude), std::sin(atLatitude),
                 std::cos(atLatitude) * std::cos(longitude)};
  };
  const float east = heading == Heading::kEast ? step : 0.0f;
  const float north = heading == Heading::kNorth ? step : 0.0f;
  for (int i = 0; i < count; ++i) {
    const float longitude =
        2.0f * std::numbers::pi_v<float> * static_cast<float>(i) / static_cast<float>(count);
    const Vec3f p = onSphere(longitude, latitude);
    arrays.add(p, p, color);
    for (std::size_t j = 0; j < tailLength; ++j) {
      const float back = static_cast<float>(j);
      arrays.tail.push_back(onSphere(longitude - east * back, latitude - north * back));
    }
  }
  arrays.tailLength = tailLength;
  return arrays;
}

}  // namespace kinvis::testing
