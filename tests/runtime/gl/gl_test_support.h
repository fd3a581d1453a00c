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
#include "runtime/camera.h"
#include "runtime/frame_scene.h"
#include "runtime/gl/headless_context.h"
#include "runtime/procedural_mesh.h"
#include "runtime/surface_mesh.h"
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

struct GoldenTolerance {
  int channel = 8;                  // a pixel matches when every channel is within this ...
  double fractionMatching = 0.995;  // ... and at least this share of pixels match
  double meanAbsolute = 1.0;        // mean |difference| over all channels, in 0..255 units
};

inline ::testing::AssertionResult matchesGolden(const Image& actual, const std::string& name,
                                                const GoldenTolerance& tolerance = {}) {
  namespace fs = std::filesystem;
  const fs::path golden = fs::path(KINVIS_SOURCE_DIR) / "tests/data/golden" / (name + ".png");
  const char* update = std::getenv("KINVIS_UPDATE_GOLDENS");
  if (update && std::string(update) == "1") {
    writePng(golden, actual);
    std::printf("updated %s\n", golden.string().c_str());
    return ::testing::AssertionSuccess();
  }
  const fs::path failures = fs::path(KINVIS_BINARY_DIR) / "golden-failures";
  fs::create_directories(failures);
  const fs::path actualPath = failures / (name + ".actual.png");
  if (!fs::exists(golden)) {
    writePng(actualPath, actual);
    return ::testing::AssertionFailure() << "no golden image " << golden << "; this render is "
                                         << actualPath << " (scripts/accept-goldens.sh)";
  }
  const Image expected = readPng(golden);
  if (expected.width != actual.width || expected.height != actual.height) {
    writePng(actualPath, actual);
    return ::testing::AssertionFailure()
           << "size " << actual.width << "x" << actual.height << " vs golden " << expected.width
           << "x" << expected.height;
  }
  Image diff(actual.width, actual.height);
  std::size_t matching = 0;
  double sumAbsolute = 0;
  int worst = 0;
  const std::size_t pixels =
      static_cast<std::size_t>(actual.width) * static_cast<std::size_t>(actual.height);
  for (std::size_t p = 0; p < pixels; ++p) {
    int pixelWorst = 0;
    for (std::size_t c = 0; c < 4; ++c) {
      const int d = std::abs(static_cast<int>(actual.rgba[p * 4 + c]) -
                             static_cast<int>(expected.rgba[p * 4 + c]));
      pixelWorst = std::max(pixelWorst, d);
      sumAbsolute += d;
      diff.rgba[p * 4 + c] = c == 3 ? 255 : static_cast<std::uint8_t>(std::min(255, d * 8));
    }
    worst = std::max(worst, pixelWorst);
    if (pixelWorst <= tolerance.channel) ++matching;
  }
  const double fraction = static_cast<double>(matching) / static_cast<double>(pixels);
  const double mean = sumAbsolute / static_cast<double>(pixels * 4);
  if (fraction >= tolerance.fractionMatching && mean <= tolerance.meanAbsolute) {
    std::error_code ignored;  // drop what an earlier failing run left
    fs::remove(actualPath, ignored);
    fs::remove(failures / (name + ".diff.png"), ignored);
    return ::testing::AssertionSuccess();
  }
  writePng(actualPath, actual);
  writePng(failures / (name + ".diff.png"), diff);
  return ::testing::AssertionFailure()
         << name << ": " << fraction * 100 << "% of pixels within " << tolerance.channel
         << " (need " << tolerance.fractionMatching * 100 << "%), mean |diff| " << mean
         << " (limit " << tolerance.meanAbsolute << "), worst " << worst << "; see " << actualPath
         << " and the .diff.png beside it";
}

}  // namespace kinvis::testing
