// The automatic particle count and disc size (issue 12): analytic on a sphere, the same at any
// frame size, and explicit settings win.
#include "runtime/render/particle_animation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "runtime/particles/mesh_particles.h"
#include "runtime/surface/mesh_curvature.h"
#include "runtime/surface/procedural_mesh.h"
#include "runtime/surface/surface_mesh.h"

namespace kinvis {
namespace {

// Points on a sphere of radius r about the origin, enough to frame it.
Framing sphereFraming(float r) {
  Framing framing;
  for (int i = 0; i < 2000; ++i) {
    // A Fibonacci sphere.
    const float z = 1 - 2 * (float(i) + 0.5f) / 2000;
    const float ring = std::sqrt(1 - z * z), angle = float(i) * 2.39996323f;
    framing.points.push_back(Vec3f{ring * std::cos(angle), ring * std::sin(angle), z} * r);
  }
  return framing;
}

RenderSettings atSize(int width, int height) {
  RenderSettings settings;
  settings.output.width = width;
  settings.output.height = height;
  return settings;
}

// A sphere of radius r seen at pixel scale s: 2 × 15 % × (4πr²/4) s² / (π d²/4) = 1.2 (rs/d)².
TEST(AutoParticles, ASphereGetsTheCountThatCoversItsShareOfTheScreen) {
  const float r = 2;
  const RenderSettings settings = atSize(1280, 720);
  const Framing framing = sphereFraming(r);
  const Camera camera = framingCamera(settings, framing);
  const double distance = length(camera.position - camera.target);
  const double scale = 720 / (2 * distance * std::tan(0.5 * camera.verticalFovRadians));
  const double area = 4 * std::numbers::pi * r * r;
  const AutoParticles chosen = autoParticleDefaults(settings, camera, area);
  EXPECT_FLOAT_EQ(chosen.pixelDiameter, 720 / 150.0f);
  const double expected = 1.2 * std::pow(r * scale / chosen.pixelDiameter, 2);
  EXPECT_NEAR(chosen.count, expected, 1.0);
  // The sphere fills the frame's height less the margin: its radius is about 360/1.15 px.
  EXPECT_NEAR(r * scale, 360 / 1.15, 360 * 0.05);
}

// Where the density is per screen area, a surface filling the frame and more gets the count
// that covers the frame's share, not what its whole area would take at that scale; framed
// whole, the two agree.
TEST(AutoParticles, PerScreenAreaOnlyTheFrameCounts) {
  const float r = 2;
  const RenderSettings settings = atSize(1280, 720);
  const Framing framing = sphereFraming(r);
  const Camera framed = framingCamera(settings, framing);
  const double area = 4 * std::numbers::pi * r * r;
  EXPECT_EQ(autoParticleDefaults(settings, framed, area, DensityPer::kScreenArea).count,
            autoParticleDefaults(settings, framed, area, DensityPer::kWorldArea).count);
  // Ten times closer: a hundred times the pixels per unit.
  Camera close = framed;
  close.position = framed.target + (framed.position - framed.target) * 0.1f;
  const AutoParticles world = autoParticleDefaults(settings, close, area, DensityPer::kWorldArea);
  const AutoParticles screen = autoParticleDefaults(settings, close, area, DensityPer::kScreenArea);
  EXPECT_EQ(world.count, AutoParticles::kMost);
  const double disc = std::numbers::pi * 0.25 * std::pow(screen.pixelDiameter, 2);
  EXPECT_NEAR(screen.count, 2 * AutoParticles::kCoveredShare * 1280 * 720 / disc, 1.0);
}

TEST(AutoParticles, TheCountIsTheSameAtAnyFrameSizeAndTheDiscFollowsTheHeight) {
  const Framing framing = sphereFraming(1);
  const double area = 4 * std::numbers::pi;
  const RenderSettings small = withAutoParticles(atSize(640, 360), framing, area);
  const RenderSettings large = withAutoParticles(atSize(1920, 1080), framing, area);
  EXPECT_FLOAT_EQ(small.particles.pixelDiameter, 3.0f);  // 360 / 150 is below the least
  EXPECT_FLOAT_EQ(large.particles.pixelDiameter, 7.2f);
  // The small frame's disc is clamped up, so it gets fewer particles; above the clamp the
  // count depends only on the framing.
  const RenderSettings larger = withAutoParticles(atSize(3840, 2160), framing, area);
  EXPECT_NEAR(larger.output.particles, large.output.particles, large.output.particles * 0.01);
  EXPECT_LT(small.output.particles, large.output.particles);
}

TEST(AutoParticles, ExplicitSettingsWin) {
  RenderSettings given = atSize(1280, 720);
  given.output.particles = 1234;
  given.particles.pixelDiameter = 7;
  const RenderSettings resolved = withAutoParticles(given, sphereFraming(1), 4 * std::numbers::pi);
  EXPECT_EQ(resolved.output.particles, 1234);
  EXPECT_EQ(resolved.particles.pixelDiameter, 7.0f);
  // A given disc size sets the automatic count: a disc twice as wide, a quarter as many.
  RenderSettings wide = atSize(1280, 720);
  wide.particles.pixelDiameter = 2 * 720 / 150.0f;
  const int quarter =
      withAutoParticles(wide, sphereFraming(1), 4 * std::numbers::pi).output.particles;
  const int full =
      withAutoParticles(atSize(1280, 720), sphereFraming(1), 4 * std::numbers::pi).output.particles;
  EXPECT_NEAR(quarter * 4, full, 4);
}

// An automatic tail is the fewest frames whose history spans kAutoTailDiscs discs at the
// particles' speed across the screen; a given one is kept.
TEST(AutoTail, IsTheFramesThatMakeItEightDiscsLongOnScreen) {
  const SurfaceMesh mesh = SurfaceMesh::build(geodesicSphere(1, 12));
  const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
  RenderSettings settings = atSize(800, 450);
  settings.particles.shape = ParticleShape::kComets;
  settings.particles.pixelDiameter = 4;
  MeshParticleSystem system(mesh, &curvature, settings.rules, 500, 1);
  const ParticleAnimation animation(system, settings, framingOf(mesh), std::nullopt);
  const int frames = animation.settings().output.tailFrames;
  const Camera& camera = animation.camera();
  const float pixelsPerUnit = 450 / (2 * length(camera.target - camera.position) *
                                     std::tan(0.5f * camera.verticalFovRadians));
  const float perFrame = system.speed() * pixelsPerUnit / settings.output.fps;
  EXPECT_GE((frames - 1) * perFrame, 8 * 4.0f) << frames;
  EXPECT_LT((frames - 2) * perFrame, 8 * 4.0f) << frames;

  settings.output.tailFrames = 5;
  const ParticleAnimation given(system, settings, framingOf(mesh), std::nullopt);
  EXPECT_EQ(given.settings().output.tailFrames, 5);
}

// An animation built straight from settings with an automatic disc (as a benchmark or a viewer
// does, without withAutoParticles) draws discs of the automatic size, never of 0 px.
TEST(AutoParticles, TheAnimationResolvesAnAutomaticDiscItself) {
  const SurfaceMesh mesh = SurfaceMesh::build(geodesicSphere(1, 8));
  const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
  RenderSettings settings = atSize(1280, 720);
  ASSERT_EQ(settings.particles.pixelDiameter, 0.0f);
  MeshParticleSystem system(mesh, &curvature, settings.rules, 200, 1);
  ParticleAnimation animation(system, settings, framingOf(mesh), std::nullopt);
  animation.advanceFrame();
  EXPECT_FLOAT_EQ(animation.scene().particles.style.pixelDiameter, 720 / 150.0f);
}

// Comets' tails cover part of the screen too, so they get fewer particles than points.
TEST(AutoParticles, CometsGetFewerParticlesThanPoints) {
  RenderSettings points = atSize(1280, 720), comets = points;
  comets.particles.shape = ParticleShape::kComets;
  const Framing framing = sphereFraming(1);
  EXPECT_LT(withAutoParticles(comets, framing, 4 * std::numbers::pi).output.particles,
            withAutoParticles(points, framing, 4 * std::numbers::pi).output.particles / 2);
}

}  // namespace
}  // namespace kinvis
