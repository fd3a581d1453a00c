// Golden images of small scenes (160x120 on llvmpipe), compared with a tolerance so driver
// rounding does not fail them while a changed shader, offset or blend does: every channel
// within 8 on 99.5 % of pixels and a mean |difference| of at most 1 (gl_test_support.h).
// Accept intended changes with scripts/accept-goldens.sh.
#include <gtest/gtest.h>

#include <functional>

#include "runtime/render/gl/renderer.h"
#include "tests/runtime/render/gl/gl_test_support.h"

namespace kinvis {
namespace {

using testing::ParticleArrays;

struct GoldenCase {
  const char* name;
  std::function<ParticleArrays()> particles;
  std::function<void(FrameScene&)> adjust;
};

void PrintTo(const GoldenCase& c, std::ostream* out) {
  *out << c.name;
}

class RendererGolden : public testing::GlTest, public ::testing::WithParamInterface<GoldenCase> {};

TEST_P(RendererGolden, MatchesTheCheckedInImage) {
  const GoldenCase& c = GetParam();
  Renderer renderer(testing::kWidth, testing::kHeight);
  renderer.setSurface(testing::unitSphere());
  FrameScene scene = testing::sceneFor(testing::frontCamera());
  const ParticleArrays particles = c.particles ? c.particles() : ParticleArrays{};
  scene.particles = particles.frame(ParticleStyle{});
  if (c.adjust) c.adjust(scene);
  const Image image = renderer.render(scene);
  EXPECT_TRUE(testing::matchesGolden(image, c.name));
}

const GoldenCase kCases[] = {
    {"sphere_phong", nullptr, nullptr},
    {"sphere_points", [] { return testing::ring(36, 0.35f); },
     [](FrameScene& s) { s.particles.style.pixelDiameter = 6; }},
    {"sphere_comets", [] { return testing::ring(18, 0.1f, 8, 0.06f, testing::Heading::kNorth); },
     [](FrameScene& s) {
       s.particles.style.shape = ParticleShape::kComets;
       s.particles.style.pixelDiameter = 7;
     }},
    {"sphere_trails", [] { return testing::ring(18, 0.1f, 12, 0.05f, testing::Heading::kNorth); },
     [](FrameScene& s) {
       s.particles.style.shape = ParticleShape::kTrails;
       s.particles.style.lineWidthPixels = 1.5f;
     }},
    {"surface_off_points", [] { return testing::ring(36, 0.35f); },
     [](FrameScene& s) {
       s.surface.visible = false;
       s.particles.style.pixelDiameter = 6;
     }},
    {"sphere_perspective_points", [] { return testing::ring(36, -0.2f); },
     [](FrameScene& s) {
       s.particles.style.sizeMode = ParticleSizeMode::kPerspective;
       s.particles.style.worldRadius = 0.05f;
     }},
};

INSTANTIATE_TEST_SUITE_P(Scenes, RendererGolden, ::testing::ValuesIn(kCases),
                         testing::NameOfCase());

}  // namespace
}  // namespace kinvis
