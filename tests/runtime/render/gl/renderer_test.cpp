// The renderer's contract, asserted pixel by pixel on small scenes: particles in front of the
// surface show their colour where the camera projects them, particles behind it are hidden,
// particles keep their own lighting (Lum et al. 2002, §3.5), lie on the surface without
// z-fighting, size as their mode says (§3.6), fade with alpha, and trail comets and lines.
#include "runtime/render/gl/renderer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <numbers>

#include "runtime/render/gl/graphics_error.h"
#include "tests/runtime/render/gl/gl_test_support.h"

namespace kinvis {
namespace {

using testing::frontCamera;
using testing::kHeight;
using testing::kOrange;
using testing::kWidth;
using testing::ParticleArrays;
using testing::sceneFor;
using testing::unitSphere;

using Pixel = std::array<std::uint8_t, 4>;

class RendererTest : public testing::GlTest {
 protected:
  void SetUp() override {
    testing::GlTest::SetUp();
    renderer_ = std::make_unique<Renderer>(kWidth, kHeight);
    renderer_->setSurface(unitSphere());
  }
  void TearDown() override { renderer_.reset(); }

  Renderer& renderer() { return *renderer_; }
  const Camera& camera() const { return camera_; }
  FrameScene scene() const { return sceneFor(camera_); }

  PixelPoint project(Vec3f world) const {
    const auto pixel = camera_.projectToPixel(world, kWidth, kHeight);
    EXPECT_TRUE(pixel) << world;
    return pixel.value_or(PixelPoint{});
  }
  static Pixel at(const Image& image, PixelPoint point) {
    return image.pixel(static_cast<int>(point.x), static_cast<int>(point.y));
  }
  // Renders `particles` with `style` over the scene that `adjust` changes.
  Image render(const ParticleArrays& particles, const ParticleStyle& style,
               const std::function<void(FrameScene&)>& adjust = {}) {
    FrameScene frame = scene();
    frame.particles = particles.frame(style);
    if (adjust) adjust(frame);
    return renderer().render(frame);
  }
  Image renderSurfaceOnly(const std::function<void(FrameScene&)>& adjust = {}) {
    return render(ParticleArrays{}, ParticleStyle{}, adjust);
  }

 private:
  Camera camera_ = frontCamera();
  std::unique_ptr<Renderer> renderer_;
};

int luminance(Pixel p) {
  return (p[0] * 3 + p[1] * 6 + p[2]) / 10;
}
int maxChannelDifference(Pixel a, Pixel b) {
  int worst = 0;
  for (std::size_t c = 0; c < 3; ++c) worst = std::max(worst, std::abs(a[c] - b[c]));
  return worst;
}
bool isOrange(Pixel p) {
  return p[0] > 150 && p[0] - p[2] > 80;
}

// Pixels brighter than `threshold` in the red channel: a particle's footprint on black.
std::size_t redPixels(const Image& image, int threshold = 100) {
  std::size_t count = 0;
  for (std::size_t i = 0; i < image.rgba.size(); i += 4)
    if (image.rgba[i] > threshold) ++count;
  return count;
}

void blackAndEmpty(FrameScene& scene) {
  scene.surface.visible = false;
  scene.background = {0, 0, 0};
}

TEST_F(RendererTest, ImageHasTheRendererSizeAndOpaqueBackground) {
  const Image image = renderSurfaceOnly();
  ASSERT_EQ(image.width, kWidth);
  ASSERT_EQ(image.height, kHeight);
  // FrameScene's default background, 0.08, 0.09, 0.11.
  EXPECT_EQ(image.pixel(0, 0), (Pixel{20, 23, 28, 255}));
  for (std::size_t i = 3; i < image.rgba.size(); i += 4) ASSERT_EQ(image.rgba[i], 255);
}

TEST_F(RendererTest, SurfaceIsLitFromTheLightsSide) {
  const Image image = renderSurfaceOnly();
  // The default surface light comes from the upper right (view space +x, +y, +z).
  const Pixel upperRight = at(image, project(normalize(Vec3f{0.5f, 0.6f, 0.6f})));
  const Pixel lowerLeft = at(image, project(normalize(Vec3f{-0.6f, -0.3f, 0.7f})));
  EXPECT_GT(luminance(upperRight), luminance(lowerLeft) + 60);
}

TEST_F(RendererTest, ParticleInFrontShowsItsColourAtItsProjectedPixel) {
  const Vec3f front = normalize(camera().position);  // the point of the sphere nearest the eye
  ParticleArrays particles;
  particles.add(front, front, {0.1f, 0.9f, 0.2f, 1.0f});
  ParticleStyle style;
  style.pixelDiameter = 7;
  const Image withParticle = render(particles, style);
  const Image without = renderSurfaceOnly();
  const Pixel pixel = at(withParticle, project(front));
  EXPECT_GT(pixel[1], 200);
  EXPECT_GT(pixel[1] - pixel[0], 80);
  EXPECT_GT(pixel[1] - pixel[2], 60);
  EXPECT_GT(maxChannelDifference(pixel, at(without, project(front))), 80);
}

TEST_F(RendererTest, ParticleBehindTheSurfaceIsHiddenUntilTheSurfaceIsOff) {
  const Vec3f back = -normalize(camera().position);
  ParticleArrays particles;
  particles.add(back, back, {0.1f, 0.9f, 0.2f, 1.0f});
  ParticleStyle style;
  style.pixelDiameter = 7;
  const PixelPoint where = project(back);
  EXPECT_EQ(at(render(particles, style), where), at(renderSurfaceOnly(), where));
  const Pixel shown =
      at(render(particles, style, [](FrameScene& s) { s.surface.visible = false; }), where);
  EXPECT_GT(shown[1], 150);
}

TEST_F(RendererTest, SurfaceOffDrawsNothingOfIt) {
  const Image image = renderSurfaceOnly([](FrameScene& s) { s.surface.visible = false; });
  for (std::size_t i = 0; i < image.rgba.size(); i += 4)
    ASSERT_EQ((Pixel{image.rgba[i], image.rgba[i + 1], image.rgba[i + 2], image.rgba[i + 3]}),
              (Pixel{20, 23, 28, 255}));
}

TEST_F(RendererTest, ParticlesKeepTheirOwnLightingWhateverTheSurfaces) {
  const Vec3f front = normalize(camera().position);
  ParticleArrays particles;
  particles.add(front, front, kOrange);
  ParticleStyle style;
  style.pixelDiameter = 7;
  const PixelPoint where = project(front);
  const Pixel normal = at(render(particles, style), where);
  const Pixel darkSurface = at(render(particles, style,
                                      [](FrameScene& s) {
                                        s.surface.lighting = {0, 0, 0, 1};
                                        s.surface.light.color = {0, 0, 0};
                                      }),
                               where);
  EXPECT_EQ(normal, darkSurface);
  style.lighting = {0.1f, 0.2f, 0.0f, 1.0f};
  EXPECT_GT(luminance(normal), luminance(at(render(particles, style), where)) + 60);
}

TEST_F(RendererTest, ParticleOfTheSurfaceColourStandsOutInTheShade) {
  // §3.5: particles drawn in the surface's own colour and light would vanish in dark regions;
  // their own, brighter ambient term keeps them visible there.
  const Vec3f shaded = normalize(Vec3f{-0.6f, -0.3f, 0.7f});
  const SurfaceStyle surface;
  ParticleArrays particles;
  particles.add(shaded, shaded, {surface.color[0], surface.color[1], surface.color[2], 1.0f});
  ParticleStyle style;
  style.pixelDiameter = 7;
  const PixelPoint where = project(shaded);
  EXPECT_GT(luminance(at(render(particles, style), where)),
            luminance(at(renderSurfaceOnly(), where)) + 40);
}

TEST_F(RendererTest, ParticlesLyingOnTheSurfaceAreNotCutByIt) {
  // On the equator the sphere turns from facing the camera to grazing it. A disc lying on the
  // faces must look the same as with no surface at all, not half buried in them: every pixel
  // of its opaque interior (within 1.8 of its 3.5 pixel radius) keeps the particle's colour.
  const ParticleArrays particles = testing::ring(24, 0.0f);
  ParticleStyle style;
  style.pixelDiameter = 7;
  const Image onSurface = render(particles, style);
  const Image alone = render(particles, style, [](FrameScene& s) { s.surface.visible = false; });
  const Vec3f towardEye = normalize(camera().position);
  int checked = 0;
  for (std::size_t i = 0; i < particles.positions.size(); ++i) {
    // Facing the camera at up to 60 degrees.
    if (dot(particles.normals[i], towardEye) < 0.5f) continue;
    const PixelPoint centre = project(particles.positions[i]);
    for (int y = static_cast<int>(centre.y) - 2; y <= static_cast<int>(centre.y) + 2; ++y)
      for (int x = static_cast<int>(centre.x) - 2; x <= static_cast<int>(centre.x) + 2; ++x) {
        const float dx = static_cast<float>(x) + 0.5f - centre.x;
        const float dy = static_cast<float>(y) + 0.5f - centre.y;
        if (dx * dx + dy * dy > 1.8f * 1.8f) continue;
        EXPECT_EQ(onSurface.pixel(x, y), alone.pixel(x, y))
            << "particle " << i << " at pixel " << x << "," << y;
        EXPECT_TRUE(isOrange(onSurface.pixel(x, y)));
      }
    ++checked;
  }
  EXPECT_GE(checked, 5);
}

TEST_F(RendererTest, ImageRowsRunTopDown) {
  const Vec3f high = normalize(Vec3f{0.0f, 0.9f, 0.6f});
  ParticleArrays particles;
  particles.add(high, high, kOrange);
  ParticleStyle style;
  style.pixelDiameter = 7;
  const PixelPoint where = project(high);
  ASSERT_LT(where.y, kHeight / 2.0f);
  EXPECT_TRUE(isOrange(at(render(particles, style), where)));
}

// The pixels a disc of `radiusPixels` covers at half intensity or more: its edge fades over its
// outermost pixel (particle.frag.glsl), so half intensity falls half a pixel inside the rim.
double expectedDiscPixels(double radiusPixels) {
  return std::numbers::pi * (radiusPixels - 0.5) * (radiusPixels - 0.5);
}

TEST_F(RendererTest, ConstantPixelSizeSetsTheDiscDiameter) {
  ParticleArrays particles;
  particles.positions = {{0, 0, 0}};
  particles.colors = {{1, 0, 0, 1}};
  ParticleStyle style;
  for (const float diameter : {8.0f, 16.0f, 30.0f}) {
    style.pixelDiameter = diameter;
    const double expected = expectedDiscPixels(diameter / 2.0);
    EXPECT_NEAR(static_cast<double>(redPixels(render(particles, style, blackAndEmpty), 127)),
                expected, 0.12 * expected + 3.0)
        << "diameter " << diameter;
  }
}

// The on-screen radius of a world-space radius at `point`: projection scale times half the
// frame height over the distance along the view direction.
double pixelRadius(const Camera& camera, Vec3f point, float worldRadius) {
  const float depth = dot(point - camera.position, camera.viewDirection());
  return worldRadius * camera.projectionMatrix(4.0f / 3.0f)(1, 1) * kHeight * 0.5 / depth;
}

TEST_F(RendererTest, PerspectiveSizeMakesNearerParticlesLarger) {
  ParticleStyle style;
  style.sizeMode = ParticleSizeMode::kPerspective;
  style.worldRadius = 0.2f;
  const Vec3f towardEye = normalize(camera().position);
  // The sphere's nearest and farthest points: about twice as far apart as near.
  for (const Vec3f point : {towardEye, -towardEye}) {
    ParticleArrays particles;
    particles.positions = {point};
    particles.colors = {{1, 0, 0, 1}};
    const double expected = expectedDiscPixels(pixelRadius(camera(), point, style.worldRadius));
    EXPECT_NEAR(static_cast<double>(redPixels(render(particles, style, blackAndEmpty), 127)),
                expected, 0.12 * expected + 3.0)
        << "at " << point;
  }
}

TEST_F(RendererTest, PerParticleSizeUsesEachWorldRadius) {
  ParticleStyle style;
  style.sizeMode = ParticleSizeMode::kPerParticle;
  style.worldRadius = 1.0f;  // ignored in this mode
  for (const float radius : {0.12f, 0.25f}) {
    ParticleArrays particles;
    particles.positions = {{0, 0, 0}};
    particles.colors = {{1, 0, 0, 1}};
    particles.sizes = {radius};
    const double expected = expectedDiscPixels(pixelRadius(camera(), {0, 0, 0}, radius));
    EXPECT_NEAR(static_cast<double>(redPixels(render(particles, style, blackAndEmpty), 127)),
                expected, 0.12 * expected + 3.0)
        << "radius " << radius;
  }
}

TEST_F(RendererTest, AlphaFadesTheParticle) {
  ParticleArrays particles;
  particles.positions = {{0, 0, 0}};
  particles.colors = {{1, 1, 1, 0}};
  ParticleStyle style;
  style.pixelDiameter = 12;
  const PixelPoint centre = project({0, 0, 0});
  EXPECT_EQ(at(render(particles, style, blackAndEmpty), centre), (Pixel{0, 0, 0, 255}));
  particles.colors = {{1, 1, 1, 0.5f}};
  const Pixel half = at(render(particles, style, blackAndEmpty), centre);
  EXPECT_NEAR(half[0], 128, 6);
}

// A particle on the front of the sphere moving right, with `tailLength` history positions.
ParticleArrays movingParticle(std::size_t tailLength, float step) {
  ParticleArrays particles = testing::ring(1, 0.3f, tailLength, step);
  return particles;
}

TEST_F(RendererTest, CometTailFadesBehindTheHead) {
  const ParticleArrays particles = movingParticle(8, 0.1f);
  ParticleStyle style;
  style.shape = ParticleShape::kComets;
  style.pixelDiameter = 8;
  const Image comet = render(particles, style);
  style.shape = ParticleShape::kPoints;
  const Image point = render(particles, style);
  const Image surface = renderSurfaceOnly();
  const PixelPoint nearHead = project(particles.tail[2]);
  const PixelPoint tailEnd = project(particles.tail[7]);
  ASSERT_GT(std::abs(nearHead.x - project(particles.tail[0]).x), 6.0f) << "tail too short";
  EXPECT_GT(maxChannelDifference(at(comet, nearHead), at(surface, nearHead)), 40);
  // A point has no tail there, and the comet's tail has faded out at its oldest position.
  EXPECT_EQ(at(point, nearHead), at(surface, nearHead));
  EXPECT_LT(maxChannelDifference(at(comet, tailEnd), at(surface, tailEnd)), 12);
}

TEST_F(RendererTest, TrailIsALineThroughTheHistoryWithoutAHead) {
  const ParticleArrays particles = movingParticle(10, 0.06f);
  ParticleStyle style;
  style.shape = ParticleShape::kTrails;
  style.lineWidthPixels = 2.0f;
  const Image trail = render(particles, style);
  const Image surface = renderSurfaceOnly();
  const PixelPoint middle = project(particles.tail[5]);
  EXPECT_GT(maxChannelDifference(at(trail, middle), at(surface, middle)), 40);
  // Six pixels off the line the surface is untouched.
  const PixelPoint beside{middle.x, middle.y + 6.0f, middle.depth};
  EXPECT_EQ(at(trail, beside), at(surface, beside));
}

TEST_F(RendererTest, SampleCountIsClampedToTheDriver) {
  const Renderer many(32, 32, 1024);
  EXPECT_GT(many.samples(), 1);
  EXPECT_LT(many.samples(), 1024);
  Renderer none(32, 32, 0);
  EXPECT_EQ(none.samples(), 0);
  none.setSurface(unitSphere());
  const Image image = none.render(sceneFor(frontCamera(32, 32), 32, 32));
  EXPECT_NE(image.pixel(16, 16), image.pixel(0, 0));
}

// A uniformly white sphere on black: what anti-aliasing leaves between the two is its work.
std::function<void(FrameScene&)> flatWhite(Antialiasing antialiasing) {
  return [antialiasing](FrameScene& scene) {
    scene.background = {0, 0, 0};
    scene.surface.color = {1, 1, 1};
    scene.surface.lighting = {1, 0, 0, 1};
    scene.surface.antialiasing = antialiasing;
  };
}
std::size_t greyPixels(const Image& image) {
  std::size_t count = 0;
  for (std::size_t i = 0; i < image.rgba.size(); i += 4)
    if (image.rgba[i] > 24 && image.rgba[i] < 232) ++count;
  return count;
}

TEST_F(RendererTest, MultisamplingAndFxaaSmoothTheSilhouetteThatOffLeavesHard) {
  const Image off = renderSurfaceOnly(flatWhite(Antialiasing::kOff));
  const Image msaa = renderSurfaceOnly(flatWhite(Antialiasing::kMultisample));
  const Image fxaa = renderSurfaceOnly(flatWhite(Antialiasing::kFxaa));
  ASSERT_EQ(at(off, project({0, 0, 1})), (Pixel{255, 255, 255, 255}));
  EXPECT_EQ(greyPixels(off), 0u);
  // The silhouette is about 250 pixels around.
  EXPECT_GT(greyPixels(msaa), 100u);
  EXPECT_GT(greyPixels(fxaa), 100u);
  // Inside and outside it every pixel is left as it was: FXAA changes only pixels that have
  // both the surface and the background within two of them.
  std::size_t changed = 0, changedFarFromTheEdge = 0;
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) {
      if (fxaa.pixel(x, y) == off.pixel(x, y)) continue;
      ++changed;
      bool surface = false, background = false;
      for (int dy = -2; dy <= 2; ++dy)
        for (int dx = -2; dx <= 2; ++dx) {
          const int u = std::clamp(x + dx, 0, kWidth - 1), v = std::clamp(y + dy, 0, kHeight - 1);
          (off.pixel(u, v)[0] == 0 ? background : surface) = true;
        }
      if (!(surface && background)) ++changedFarFromTheEdge;
    }
  EXPECT_GT(changed, 100u);
  EXPECT_EQ(changedFarFromTheEdge, 0u);
}

// The discs are drawn after FXAA: their own soft edge is not filtered again.
TEST_F(RendererTest, FxaaLeavesTheDiscsAsTheyAre) {
  ParticleArrays particles;
  particles.positions = {{0, 0, 1}};
  particles.normals = {{0, 0, 1}};
  particles.colors = {kOrange};
  ParticleStyle style;
  style.pixelDiameter = 9;
  const Image off = render(particles, style, flatWhite(Antialiasing::kOff));
  const Image fxaa = render(particles, style, flatWhite(Antialiasing::kFxaa));
  const PixelPoint head = project({0, 0, 1});
  ASSERT_TRUE(isOrange(at(fxaa, head)));
  for (int dy = -8; dy <= 8; ++dy)
    for (int dx = -8; dx <= 8; ++dx) {
      const PixelPoint p{head.x + static_cast<float>(dx), head.y + static_cast<float>(dy), 0};
      EXPECT_EQ(at(fxaa, p), at(off, p)) << dx << ", " << dy;
    }
}

// A still view draws the surface once and copies it afterwards (issue 16): the frames are the
// ones a renderer drawing everything afresh makes, byte for byte, in every anti-aliasing mode;
// anything the surface's pixels depend on changing draws it again.
TEST_F(RendererTest, AStillViewReusesTheSurfaceAndChangesNoPixel) {
  ParticleArrays first, second;
  first.add({0, 0, 1}, {0, 0, 1}, kOrange);
  first.add({0.3f, 0.2f, 0.93f}, {0.3f, 0.2f, 0.93f}, {0.2f, 0.4f, 1, 1});
  second.add({-0.2f, 0.1f, 0.97f}, {-0.2f, 0.1f, 0.97f}, kOrange);
  ParticleStyle style;
  style.pixelDiameter = 7;
  auto fresh = [&](const FrameScene& scene) {
    Renderer other(kWidth, kHeight);
    other.setSurface(unitSphere());
    const Image image = other.render(scene);
    EXPECT_FALSE(other.reusedSurface());
    return image;
  };
  for (Antialiasing antialiasing :
       {Antialiasing::kMultisample, Antialiasing::kFxaa, Antialiasing::kOff}) {
    SCOPED_TRACE(static_cast<int>(antialiasing));
    Renderer renderer(kWidth, kHeight);
    renderer.setSurface(unitSphere());
    FrameScene scene = this->scene();
    scene.surface.antialiasing = antialiasing;
    scene.particles = first.frame(style);
    renderer.render(scene);
    EXPECT_FALSE(renderer.reusedSurface());
    renderer.render(scene);  // the same pass twice: kept now
    EXPECT_FALSE(renderer.reusedSurface());
    scene.particles = second.frame(style);
    const Image reused = renderer.render(scene);
    EXPECT_TRUE(renderer.reusedSurface());
    EXPECT_EQ(reused.rgba, fresh(scene).rgba);
    EXPECT_GT(redPixels(reused), 10u);  // the particle is there

    // The camera moves: drawn again, and as a fresh renderer draws it.
    Camera moved = camera();
    moved.position = {0.4f, 0.8f, 2.9f};
    FrameScene turned = scene;
    turned.view = moved.viewMatrix();
    const Image afterTurn = renderer.render(turned);
    EXPECT_FALSE(renderer.reusedSurface());
    EXPECT_EQ(afterTurn.rgba, fresh(turned).rgba);
    EXPECT_NE(afterTurn.rgba, reused.rgba);

    // Back to the kept view: its pixels are still the ones kept.
    renderer.render(scene);
    EXPECT_TRUE(renderer.reusedSurface());

    // The surface's colour, the background, a new mesh or size: drawn again.
    FrameScene recoloured = scene;
    recoloured.surface.color = {0.9f, 0.3f, 0.3f};
    EXPECT_EQ(renderer.render(recoloured).rgba, fresh(recoloured).rgba);
    EXPECT_FALSE(renderer.reusedSurface());
    FrameScene background = scene;
    background.background = {0.5f, 0.5f, 0.5f};
    renderer.render(background);
    EXPECT_FALSE(renderer.reusedSurface());
    renderer.render(scene);
    renderer.setSurface(SurfaceMesh::build(geodesicSphere(0.8f, 6)));
    renderer.render(scene);
    EXPECT_FALSE(renderer.reusedSurface());
    renderer.resize(kWidth + 2, kHeight);
    renderer.render(scene);
    EXPECT_FALSE(renderer.reusedSurface());
  }
}

// Tails are drawn with the surface, so a frame with tails draws the surface every time.
TEST_F(RendererTest, FramesWithTailsDrawTheSurfaceEachTime) {
  ParticleArrays comet = movingParticle(6, 0.02f);
  ParticleStyle style;
  style.shape = ParticleShape::kComets;
  for (int frame = 0; frame < 3; ++frame) {
    render(comet, style);
    EXPECT_FALSE(renderer().reusedSurface());
  }
}

TEST_F(RendererTest, MultisamplingWithoutSamplesIsNoAntialiasing) {
  EXPECT_EQ(renderer().antialiasing(Antialiasing::kMultisample), Antialiasing::kMultisample);
  EXPECT_EQ(renderer().antialiasing(Antialiasing::kFxaa), Antialiasing::kFxaa);
  EXPECT_EQ(renderer().antialiasing(Antialiasing::kOff), Antialiasing::kOff);
  const Renderer single(32, 32, 0);
  EXPECT_EQ(single.antialiasing(Antialiasing::kMultisample), Antialiasing::kOff);
  EXPECT_EQ(single.antialiasing(Antialiasing::kFxaa), Antialiasing::kFxaa);
}

TEST_F(RendererTest, OversizedFrameIsAGraphicsError) {
  try {
    Renderer huge(1 << 20, 16);
    FAIL() << "made a 1M-pixel-wide framebuffer";
  } catch (const GraphicsError& error) {
    EXPECT_NE(std::string(error.what()).find("exceeds"), std::string::npos) << error.what();
  }
}

TEST_F(RendererTest, AMillionParticlesRender) {
  // The throughput the issue asks for, at a small frame so the test stays quick on llvmpipe.
  constexpr std::size_t count = 1'000'000;
  ParticleArrays particles;
  particles.positions.reserve(count);
  // Points spread over the sphere on a Fibonacci lattice.
  for (std::size_t i = 0; i < count; ++i) {
    const float z = 1.0f - 2.0f * (static_cast<float>(i) + 0.5f) / static_cast<float>(count);
    const float r = std::sqrt(1.0f - z * z);
    const float angle = 2.39996323f * static_cast<float>(i);
    const Vec3f p{r * std::cos(angle), z, r * std::sin(angle)};
    particles.positions.push_back(p);
    particles.normals.push_back(p);
    particles.colors.push_back({1.0f, 0.2f, 0.1f, 1.0f});
  }
  ParticleStyle style;
  style.pixelDiameter = 2;
  const auto start = std::chrono::steady_clock::now();
  const Image image = render(particles, style);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  RecordProperty("seconds", std::to_string(seconds));
  // The sphere's middle is covered in particles, which are redder than the grey surface.
  const Pixel centre = image.pixel(kWidth / 2, kHeight / 2);
  EXPECT_GT(centre[0] - centre[2], 60);
}

}  // namespace
}  // namespace kinvis

namespace kinvis {
namespace {

// Issue 15: a volume's windows of finer levels. `n` voxels a side over [lo, hi]³, of colour
// `rgb` and opacity 0.8 in a slab |z| < 0.15 of the ball of radius 0.9, clear elsewhere, so a
// ray from the front meets it at z = 0.
struct VoxelCube {
  Index3 dims;
  Vec3f origin, spacing;
  std::vector<std::array<std::uint8_t, 4>> voxels;
};
VoxelCube ballOf(int n, float lo, float hi, std::array<std::uint8_t, 3> rgb) {
  VoxelCube cube;
  cube.dims = {n, n, n};
  const float step = (hi - lo) / static_cast<float>(n - 1);
  cube.origin = {lo, lo, lo};
  cube.spacing = {step, step, step};
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const Vec3f p = cube.origin + Vec3f{float(x), float(y), float(z)} * step;
        const bool in = length(p) < 0.9f && std::abs(p.z) < 0.15f;
        cube.voxels.push_back({rgb[0], rgb[1], rgb[2], std::uint8_t(in ? 204 : 0)});
      }
  return cube;
}
VolumeTexture wholeOf(const VoxelCube& cube) {
  VolumeTexture volume;
  volume.dims = cube.dims;
  volume.origin = cube.origin;
  volume.spacing = cube.spacing;
  volume.voxels = cube.voxels;
  volume.opacityScale = 1;
  return volume;
}
// The cubes as windows (finest first), stacked along z.
void addWindows(VolumeTexture& volume, const std::vector<VoxelCube>& cubes) {
  for (const VoxelCube& cube : cubes) {
    volume.windows.push_back({cube.dims, volume.windowDims.z, cube.origin, cube.spacing});
    volume.windowDims.x = std::max(volume.windowDims.x, cube.dims.x);
    volume.windowDims.y = std::max(volume.windowDims.y, cube.dims.y);
    volume.windowDims.z += cube.dims.z;
  }
  const Index3 d = volume.windowDims;
  volume.windowVoxels.assign(static_cast<std::size_t>(d.volume()), {0, 0, 0, 0});
  for (std::size_t w = 0; w < cubes.size(); ++w)
    for (std::int64_t z = 0; z < cubes[w].dims.z; ++z)
      for (std::int64_t y = 0; y < cubes[w].dims.y; ++y)
        for (std::int64_t x = 0; x < cubes[w].dims.x; ++x)
          volume.windowVoxels[static_cast<std::size_t>(
              x + d.x * (y + d.y * (volume.windows[w].zOffset + z)))] =
              cubes[w].voxels[static_cast<std::size_t>(x + cubes[w].dims.x *
                                                               (y + cubes[w].dims.y * z))];
}

class VolumeWindowsTest : public testing::GlTest {
 protected:
  Image render(const VolumeTexture& volume) {
    Renderer renderer(kWidth, kHeight);
    renderer.setVolume(volume);
    Camera camera;
    camera.position = {0, 0, 4};
    camera.target = {0, 0, 0};
    camera.fitToBounds({-1, -1, -1}, {1, 1, 1}, float(kWidth) / float(kHeight), 1.0f);
    camera_ = camera;
    FrameScene scene = testing::sceneFor(camera);
    scene.surface.visible = false;
    scene.background = {0, 0, 0};
    return renderer.render(scene);
  }
  // The pixel the ray through the world point (x, y, 0) meets.
  Pixel at(const Image& image, float x, float y) const {
    const auto pixel = camera_.projectToPixel({x, y, 0}, kWidth, kHeight);
    EXPECT_TRUE(pixel);
    return image.pixel(static_cast<int>(pixel->x), static_cast<int>(pixel->y));
  }
  Camera camera_;
};

// Each ray takes its samples from the finest window that holds them: the middle from the
// finest window (green), a ring about it from the next (blue), the rest from the whole (red),
// windows of different sizes stacked in one texture.
TEST_F(VolumeWindowsTest, EachSampleComesFromTheFinestWindowHoldingIt) {
  VolumeTexture volume = wholeOf(ballOf(17, -1, 1, {255, 0, 0}));
  // Windows of 33 and 17 voxels a side: their faces fade into what is coarser over 4 voxels
  // (1/16 and 1/4 of the world unit), so the points looked at lie clear of that.
  addWindows(volume,
             {ballOf(33, -0.25f, 0.25f, {0, 255, 0}), ballOf(17, -0.6f, 0.6f, {0, 0, 255})});
  const Image image = render(volume);
  const Pixel middle = at(image, 0, 0), ring = at(image, 0.3f, 0), outside = at(image, 0.75f, 0);
  EXPECT_GT(middle[1], 2 * std::max(middle[0], middle[2]))
      << int(middle[0]) << " " << int(middle[1]) << " " << int(middle[2]);
  EXPECT_GT(ring[2], 2 * std::max(ring[0], ring[1]))
      << int(ring[0]) << " " << int(ring[1]) << " " << int(ring[2]);
  EXPECT_GT(outside[0], 2 * std::max(outside[1], outside[2]))
      << int(outside[0]) << " " << int(outside[1]) << " " << int(outside[2]);
  // Without the windows the whole is red throughout.
  const Image plain = render(wholeOf(ballOf(17, -1, 1, {255, 0, 0})));
  const Pixel before = at(plain, 0, 0);
  EXPECT_GT(before[0], 2 * std::max(before[1], before[2]));
}

// A window holding the whole's own voxels draws the same picture: the windows' march (by
// segments, skipping empty blocks) composites as the whole's does.
TEST_F(VolumeWindowsTest, AWindowOfTheWholesOwnVoxelsChangesNothingVisible) {
  const VoxelCube cube = ballOf(33, -1, 1, {230, 120, 40});
  const Image plain = render(wholeOf(cube));
  VolumeTexture volume = wholeOf(cube);
  addWindows(volume, {cube});
  const Image windowed = render(volume);
  int worst = 0;
  double sum = 0;
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) {
      const int difference = maxChannelDifference(plain.pixel(x, y), windowed.pixel(x, y));
      worst = std::max(worst, difference);
      sum += difference;
    }
  EXPECT_LE(worst, 6);
  EXPECT_LE(sum / (kWidth * kHeight), 0.5);
  EXPECT_GT(luminance(plain.pixel(kWidth / 2, kHeight / 2)), 60);  // something was drawn
}

// The march skips blocks of the whole volume where every voxel is clear: the colour it draws
// is the one a march taking every sample gets (here on the CPU, trilinear, front to back).
// The feature is two faint slabs along the ray, many samples deep each, so where the samples
// fall matters little; the nearer begins a few voxels past an empty block, and the empty
// blocks between them are skipped too, so a skip that goes too far shows.
TEST_F(VolumeWindowsTest, SkippingTheWholesEmptyBlocksDrawsWhatEverySampleDraws) {
  VoxelCube cube;
  const int n = 65;
  cube.dims = {n, n, n};
  const float step = 2.0f / static_cast<float>(n - 1);
  cube.origin = {-1, -1, -1};
  cube.spacing = {step, step, step};
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const Vec3f p = cube.origin + Vec3f{float(x), float(y), float(z)} * step;
        const bool in =
            p.x * p.x + p.y * p.y < 0.25f && ((z >= 44 && z <= 52) || (z >= 16 && z <= 28));
        cube.voxels.push_back({200, 60, 30, std::uint8_t(in ? 13 : 0)});
      }
  const Image image = render(wholeOf(cube));
  // The CPU's march along the ray through the frame's centre pixel.
  const float px = kWidth / 2 + 0.5f, py = kHeight / 2 + 0.5f;
  const Vec3f eye = camera_.position;
  Vec3f direction;
  {
    // The pixel's ray, from two points it projects to: the target and a point behind it.
    const Vec3f forward = normalize(camera_.target - eye);
    direction = forward;
    const auto centre = camera_.projectToPixel(camera_.target, kWidth, kHeight);
    ASSERT_TRUE(centre);
    ASSERT_NEAR(centre->x, px, 0.6f);
    ASSERT_NEAR(centre->y, py, 0.6f);
  }
  auto voxel = [&](int x, int y, int z, int c) {
    x = std::clamp(x, 0, n - 1), y = std::clamp(y, 0, n - 1), z = std::clamp(z, 0, n - 1);
    return cube.voxels[static_cast<std::size_t>(x + n * (y + n * z))][c] / 255.0f;
  };
  auto sample = [&](Vec3f world, int c) {
    const Vec3f cell = (world - cube.origin) / step;
    const int x = static_cast<int>(std::floor(cell.x)), y = static_cast<int>(std::floor(cell.y)),
              z = static_cast<int>(std::floor(cell.z));
    const float fx = cell.x - x, fy = cell.y - y, fz = cell.z - z;
    float sum = 0;
    for (int k = 0; k < 8; ++k) {
      const int dx = k & 1, dy = (k >> 1) & 1, dz = k >> 2;
      sum += voxel(x + dx, y + dy, z + dz, c) * (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy) *
             (dz ? fz : 1 - fz);
    }
    return sum;
  };
  float colour[3] = {0, 0, 0}, alpha = 0;
  const float tEnter = (eye.z - 1) / -direction.z, tLeave = (eye.z + 1) / -direction.z;
  for (float t = tEnter + 0.5f * step; t < tLeave; t += step) {
    const Vec3f world = eye + direction * t;
    const float a = 1 - std::pow(1 - std::min(sample(world, 3), 0.9999f), 1.0f);
    for (int c = 0; c < 3; ++c) colour[c] += (1 - alpha) * a * sample(world, c);
    alpha += (1 - alpha) * a;
  }
  const Pixel drawn = image.pixel(kWidth / 2, kHeight / 2);
  ASSERT_GT(alpha, 0.3f);  // the feature is there, not faint
  for (int c = 0; c < 3; ++c)
    EXPECT_NEAR(drawn[static_cast<std::size_t>(c)], 255 * colour[c], 4) << "channel " << c;
  // Outside the feature every block along the ray is empty: nothing is drawn.
  EXPECT_EQ(at(image, 0.8f, 0.0f), (Pixel{0, 0, 0, 255}));
}

}  // namespace
}  // namespace kinvis
