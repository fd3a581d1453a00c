#include "runtime/render/store_scene.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <utility>

#include "base/error.h"
#include "formats/store_transfer.h"
#include "runtime/bricks/volume_sampler.h"
#include "runtime/surface/procedural_mesh.h"
#include "tests/support/ball_store.h"

namespace kinvis {
namespace {

class StoreSceneTest : public testing::BallStoreSuite {
 protected:
  static RenderSettings settings(VolumeContext::Mode mode) {
    RenderSettings s;
    s.output.particles = 2000;
    s.context.mode = mode;
    return s;
  }
};

TEST_F(StoreSceneTest, TheIsosurfaceContextIsTheBallAtTheParticlesMedianScalar) {
  StoreScene scene(storePath(), settings(VolumeContext::kIsosurface),
                   VolumeParticleSystem::Io::kSync);
  ASSERT_TRUE(scene.isosurface().has_value());
  EXPECT_FALSE(scene.volume().has_value());
  EXPECT_GT(scene.isosurface()->mesh.triangles.size(), 1000u);
  EXPECT_EQ(scene.isosurface()->normals.size(), scene.isosurface()->mesh.positions.size());
  EXPECT_EQ(scene.contextDescription().rfind("isosurface ", 0), 0u) << scene.contextDescription();
  EXPECT_TRUE(scene.contextFailures().empty());
  EXPECT_EQ(scene.system().particles().size(), 2000u);
  // The animation runs over the scene's own system.
  scene.animation().advanceFrame();
  EXPECT_EQ(scene.animation().scene().particles.positions.size(), 2000u);
}

TEST_F(StoreSceneTest, TheVolumeContextIsTheFinestLevelThatFitsItsBudget) {
  StoreScene scene(storePath(), settings(VolumeContext::kVolumeRendering),
                   VolumeParticleSystem::Io::kSync);
  ASSERT_TRUE(scene.volume().has_value());
  EXPECT_FALSE(scene.isosurface().has_value());
  const store::LevelGeometry& fine = scene.metadata().levels[0];
  EXPECT_EQ(scene.volume()->dims.x, fine.dims.x);
  EXPECT_EQ(scene.volume()->voxels.size(),
            static_cast<std::size_t>(fine.dims.x * fine.dims.y * fine.dims.z));
  EXPECT_EQ(scene.contextDescription(), "volume rendering of level 0");
  // Shaded with the store's gradient: on the ball's boundary the normal points outwards (the
  // scalar is higher inside) and the strength is high; empty voxels carry no normal.
  const VolumeTexture& volume = *scene.volume();
  ASSERT_EQ(volume.normals.size(), volume.voxels.size());
  std::size_t outward = 0, strong = 0, lit = 0;
  auto world = [&](float x, float y, float z) {
    return Vec3f{volume.origin.x + volume.spacing.x * x, volume.origin.y + volume.spacing.y * y,
                 volume.origin.z + volume.spacing.z * z};
  };
  const Vec3f centre =
      world(float(fine.dims.x - 1) / 2, float(fine.dims.y - 1) / 2, float(fine.dims.z - 1) / 2);
  for (std::int64_t z = 0; z < fine.dims.z; ++z)
    for (std::int64_t y = 0; y < fine.dims.y; ++y)
      for (std::int64_t x = 0; x < fine.dims.x; ++x) {
        const auto v = static_cast<std::size_t>(x + fine.dims.x * (y + fine.dims.y * z));
        if (volume.voxels[v][3] < 128) continue;  // the opaque shell only
        const auto& n = volume.normals[v];
        const Vec3f normal{n[0] / 127.5f - 1, n[1] / 127.5f - 1, n[2] / 127.5f - 1};
        const Vec3f radial = world(float(x), float(y), float(z)) - centre;
        ++lit;
        if (dot(normal, radial) > 0.8f * length(normal) * length(radial)) ++outward;
        if (n[3] > 64) ++strong;
      }
  ASSERT_GT(lit, 100u);
  EXPECT_GT(outward, lit * 9 / 10);
  EXPECT_GT(strong, lit / 2);
  // context.shading off: no normals are read, and the march is unlit.
  RenderSettings unlit = settings(VolumeContext::kVolumeRendering);
  unlit.context.shaded = false;
  StoreScene flat(storePath(), unlit, VolumeParticleSystem::Io::kSync);
  ASSERT_TRUE(flat.volume().has_value());
  EXPECT_TRUE(flat.volume()->normals.empty());
  EXPECT_EQ(flat.volume()->voxels, volume.voxels);
}

// Issue 15, the budget holds all the context holds: under a context budget level 0 does not fit
// (4 MiB: level 0 of the 64³ ball takes 6.5 MiB shaded with its texels), the context is a
// coarser whole and a window of level 0 where the view looks. As the camera visits six sides
// of the ball, the window is read and made again each time (the old one shown meanwhile, the
// renderer's copy counted once uploaded), and what the context holds never exceeds the budget
// in either mode, though it uses most of it. Once uploaded, the host copies go; they come back
// for another renderer.
TEST_F(StoreSceneTest, TheContextHoldsAtMostItsBudgetWhileItsWindowsFollowTheView) {
  for (const VolumeContext::Mode mode :
       {VolumeContext::kVolumeRendering, VolumeContext::kIsosurface}) {
    SCOPED_TRACE(mode == VolumeContext::kIsosurface ? "isosurface" : "volume rendering");
    RenderSettings s = settings(mode);
    s.context.budgetMiB = mode == VolumeContext::kIsosurface ? 2 : 4;
    const std::uint64_t budget = std::uint64_t(s.context.budgetMiB) << 20;
    StoreScene scene(storePath(), s, VolumeParticleSystem::Io::kSync);
    scene.contextUploaded();
    EXPECT_LE(scene.contextBytes(), budget);
    const Vec3f centre{31.5f, 31.5f, 31.5f};
    std::vector<ContextPlan> plans;
    for (int side = 0; side < 6; ++side) {
      // The camera 10 voxels off the ball's surface (radius 19), looking at its centre.
      CameraSettings view;
      view.azimuthDegrees = 90.0f * float(side % 4);
      view.elevationDegrees = side < 4 ? 0.0f : side == 4 ? 80.0f : -80.0f;
      view.target = centre;
      view.distance = 29;
      scene.animation().setView(view, 960, 720);
      view.target = centre - scene.animation().camera().viewDirection() * 19;
      view.distance = 10;
      scene.animation().setView(view, 960, 720);
      // A frame's steps, so the particles see where the view looks.
      scene.animation().advanceFrame();
      scene.animation().advanceFrame();
      const ContextChange change =
          scene.updateContext(scene.animation().camera(), 720, /*wait=*/true);
      if (change) scene.contextUploaded();
      plans.push_back(scene.contextPlan());
      ASSERT_FALSE(scene.contextPlan().windows.empty()) << "side " << side;
      EXPECT_EQ(scene.contextPlan().windows[0].level, 0);
      EXPECT_LE(scene.contextBytes(), budget) << "side " << side;
    }
    std::size_t changes = 0;
    for (std::size_t k = 1; k < plans.size(); ++k) changes += plans[k] != plans[k - 1];
    EXPECT_GE(changes, 4u) << "the window follows the view";
    RecordProperty(mode == VolumeContext::kIsosurface ? "isosurface_peak" : "volume_peak",
                   std::to_string(scene.peakContextBytes()));
    EXPECT_LE(scene.peakContextBytes(), budget);
    EXPECT_GT(scene.peakContextBytes(), budget / 2) << "the budget is used";
    if (mode == VolumeContext::kVolumeRendering) {
      EXPECT_TRUE(scene.volume()->voxels.empty());
      EXPECT_TRUE(scene.volume()->windowVoxels.empty());
      scene.restoreContext();
      const VolumeTexture& texture = *scene.volume();
      EXPECT_EQ(texture.voxels.size(), static_cast<std::size_t>(texture.dims.volume()));
      EXPECT_EQ(texture.windowVoxels.size(), static_cast<std::size_t>(texture.windowDims.volume()));
      EXPECT_EQ(texture.normals.size(), texture.voxels.size());
    } else {
      EXPECT_TRUE(scene.isosurface()->mesh.triangles.empty());
      scene.restoreContext();
      EXPECT_GT(scene.isosurface()->mesh.triangles.size(), 1000u);
    }
    EXPECT_LE(scene.peakContextBytes(), budget);
  }
}

// Issue 15: a window of a level holds the level's own voxels, wherever it lies against the
// bricks (edges inside bricks and on their shared planes).
TEST_F(StoreSceneTest, ADenseBoxHoldsTheLevelsOwnVoxels) {
  const auto reader = store::StoreReader::open(storePath());
  for (int level : {0, 1}) {
    const DenseLevel whole = readDenseLevel(*reader, level, "ball.kvs", true);
    const Index3 d = whole.dims;
    for (const LevelBox& box : {LevelBox{level, {5, 7, 9}, {d.x - 3, d.y / 2 + 1, d.z}},
                                LevelBox{level, {0, 0, 0}, {2, 3, 4}},
                                LevelBox{level, {d.x / 3, 0, d.z / 2}, {d.x, d.y, d.z / 2 + 2}}}) {
      SCOPED_TRACE(::testing::Message()
                   << "level " << level << " from " << box.lo << " to " << box.hi);
      const DenseLevel part = readDenseBox(*reader, box, "ball.kvs", true);
      ASSERT_EQ(part.dims, box.dims());
      EXPECT_EQ(part.gradientReference, whole.gradientReference);
      for (int a = 0; a < 3; ++a)
        EXPECT_DOUBLE_EQ(part.origin[a], whole.origin[a] + whole.spacing[a] * double(box.lo[a]));
      std::size_t differing = 0;
      for (std::int64_t z = 0; z < part.dims.z; ++z)
        for (std::int64_t y = 0; y < part.dims.y; ++y)
          for (std::int64_t x = 0; x < part.dims.x; ++x) {
            const auto from = static_cast<std::size_t>(
                (x + box.lo.x) + d.x * ((y + box.lo.y) + d.y * (z + box.lo.z)));
            const auto to = static_cast<std::size_t>(x + part.dims.x * (y + part.dims.y * z));
            if (part.scalar[to] != whole.scalar[from] || part.opacity[to] != whole.opacity[from] ||
                part.normals[to] != whole.normals[from])
              ++differing;
          }
      EXPECT_EQ(differing, 0u);
    }
  }
}

// The plan for a view: nothing but the finest level that fits without a focus or where that is
// fine enough; otherwise a clipmap from the wanted level, nested, within the budget.
TEST(ContextPlan, WindowsFromTheWantedLevelNestedAroundTheFocusWithinTheBudget) {
  store::StoreMetadata meta;
  meta.brickSize = 32;
  Index3 dims{1024, 1024, 800};
  for (int level = 0; level < 6; ++level) {
    store::LevelGeometry geometry;
    geometry.dims = dims;
    geometry.spacing = {double(1 << level), double(1 << level), double(1 << level)};
    meta.levels.push_back(geometry);
    dims = {(dims.x + 1) / 2, (dims.y + 1) / 2, (dims.z + 1) / 2};
  }
  const std::uint64_t budget = std::uint64_t{256} << 20;
  const int full = contextLevel(meta, budget);
  EXPECT_EQ(full, 2);  // 256x256x200 voxels of 5 bytes
  EXPECT_EQ(planContext(meta, budget, false, nullptr), (ContextPlan{full, {}}));
  // Far off: a level-2 voxel (4 units) spans under a pixel, so level 2 whole is enough.
  ContextFocus focus{{300, 400, 500}, 0.2, 1};
  EXPECT_EQ(planContext(meta, budget, false, &focus), (ContextPlan{full, {}}));
  // Near: a level-0 voxel spans 2 pixels, level 1's 4: windows of levels 0 to whole - 1.
  focus.pixelsPerUnit = 2;
  const ContextPlan plan = planContext(meta, budget, false, &focus);
  EXPECT_EQ(plan.wholeLevel, contextLevel(meta, budget / 2));
  ASSERT_EQ(plan.windows.size(), static_cast<std::size_t>(plan.wholeLevel));
  std::uint64_t bytes = denseLevelBytes(meta.levels[std::size_t(plan.wholeLevel)].dims);
  for (std::size_t w = 0; w < plan.windows.size(); ++w) {
    const LevelBox& box = plan.windows[w];
    EXPECT_EQ(box.level, int(w));
    // A window's dense level twice: a build reads the new beside the old.
    bytes += 2 * denseLevelBytes(box.dims());
    const double spacing = meta.levels[std::size_t(box.level)].spacing.x;
    for (int a = 0; a < 3; ++a) {
      EXPECT_GE(box.dims()[a], kMinWindowSide);
      EXPECT_GE(box.lo[a], 0);
      EXPECT_LE(box.hi[a], meta.levels[std::size_t(box.level)].dims[a]);
      // Around the focus, within a quarter of the side (the snapping grid).
      const double centre = 0.5 * double(box.lo[a] + box.hi[a]) * spacing;
      EXPECT_LE(std::abs(centre - focus.point[a]), 0.25 * double(box.dims()[a]) * spacing);
    }
    // Each window inside the next coarser one.
    if (w + 1 < plan.windows.size()) {
      const LevelBox& outer = plan.windows[w + 1];
      for (int a = 0; a < 3; ++a) {
        EXPECT_GE(double(box.lo[a]), 2.0 * double(outer.lo[a]));
        EXPECT_LE(double(box.hi[a]), 2.0 * double(outer.hi[a]));
      }
    }
  }
  EXPECT_EQ(bytes, contextPlanBytes(meta, plan, false, {}));
  EXPECT_LE(bytes, budget);
  EXPECT_GT(bytes, budget * 3 / 4) << "the budget is used";
  // Where showing and making a level take bytes of their own (a volume's texels, in the driver
  // and on the host until uploaded), its voxels count them, the whole's too.
  const ContextCosts texels{4, 4};
  const ContextPlan shown = planContext(meta, budget, false, &focus, texels);
  EXPECT_GT(shown.wholeLevel, plan.wholeLevel);  // its texels make the whole coarser
  ASSERT_FALSE(shown.windows.empty());
  EXPECT_EQ(shown.windows[0].level, 0);
  std::uint64_t shownBytes =
      denseLevelBytes(meta.levels[std::size_t(shown.wholeLevel)].dims) +
      8 * std::uint64_t(meta.levels[std::size_t(shown.wholeLevel)].dims.volume());
  for (const LevelBox& box : shown.windows)
    shownBytes += 2 * denseLevelBytes(box.dims()) + 8 * std::uint64_t(box.dims().volume());
  EXPECT_EQ(shownBytes, contextPlanBytes(meta, shown, false, texels));
  EXPECT_LE(shownBytes, budget);
  EXPECT_GT(shownBytes, budget * 3 / 4) << "the budget is used";
  EXPECT_LT(shown.windows[0].dims().x, plan.windows[0].dims().x);
  // A small move keeps the plan; a move by a window's width changes the finest window.
  ContextFocus moved = focus;
  moved.point.x += 3;
  EXPECT_EQ(planContext(meta, budget, false, &moved), plan);
  moved.point.x += double(plan.windows[0].dims().x);
  EXPECT_NE(planContext(meta, budget, false, &moved).windows[0], plan.windows[0]);
  // Level 0 fits whole: it alone.
  EXPECT_EQ(planContext(meta, std::uint64_t{8} << 30, false, &focus), (ContextPlan{0, {}}));
}

// Clipping keeps each part of a surface once: the part inside a box and the part outside it
// make up the whole area, every new vertex on one of the box's planes, and a box holding the
// whole surface keeps all of it.
TEST(ContextPlan, ClippingASurfaceByABoxSplitsItWithoutLoss) {
  Isosurface sphere;
  sphere.mesh = geodesicSphere(1.0f, 12);
  for (const Vec3f& p : sphere.mesh.positions) sphere.normals.push_back(normalize(p));
  auto area = [](const Isosurface& s) {
    double sum = 0;
    for (const auto& t : s.mesh.triangles) {
      const auto& p = s.mesh.positions;
      sum += 0.5 * double(length(cross(p[t[1]] - p[t[0]], p[t[2]] - p[t[0]])));
    }
    return sum;
  };
  const WorldBox box{{-0.3f, -2, 0.2f}, {0.5f, 0.4f, 2}};
  const Isosurface inside = clipIsosurface(sphere, &box, {});
  const Isosurface outside = clipIsosurface(sphere, nullptr, std::span(&box, 1));
  const double whole = area(sphere);
  EXPECT_GT(area(inside), 0.05 * whole);
  EXPECT_GT(area(outside), 0.5 * whole);
  EXPECT_NEAR(area(inside) + area(outside), whole, 1e-4 * whole);
  // Inside holds no point outside the box (bar rounding), outside none strictly within it.
  const WorldBox grown{box.min - Vec3f{1e-5f, 1e-5f, 1e-5f}, box.max + Vec3f{1e-5f, 1e-5f, 1e-5f}};
  for (const Vec3f& p : inside.mesh.positions) EXPECT_TRUE(grown.contains(p)) << p;
  const WorldBox shrunk{box.min + Vec3f{1e-5f, 1e-5f, 1e-5f}, box.max - Vec3f{1e-5f, 1e-5f, 1e-5f}};
  for (const auto& t : outside.mesh.triangles) {
    const auto& p = outside.mesh.positions;
    EXPECT_FALSE(shrunk.contains((p[t[0]] + p[t[1]] + p[t[2]]) * (1.0f / 3))) << p[t[0]];
  }
  EXPECT_EQ(inside.normals.size(), inside.mesh.positions.size());
  const WorldBox all{{-2, -2, -2}, {2, 2, 2}};
  const Isosurface kept = clipIsosurface(sphere, &all, {});
  EXPECT_EQ(kept.mesh.triangles.size(), sphere.mesh.triangles.size());
  EXPECT_EQ(kept.mesh.positions.size(), sphere.mesh.positions.size());
  EXPECT_NEAR(area(kept), whole, 1e-6 * whole);
  const Isosurface pieces[] = {inside, outside};
  EXPECT_NEAR(area(joinIsosurfaces(pieces)), whole, 1e-4 * whole);
}

// The camera's up is the data's (+z for a volume) unless camera.up says otherwise; azimuth and
// elevation 0 look at the front, along +y for z up and down -z for y up.
TEST_F(StoreSceneTest, TheCameraStandsVolumesOnTheirSliceAxisUnlessToldOtherwise) {
  RenderSettings s = settings(VolumeContext::kNone);
  s.camera.azimuthDegrees = 0;
  s.camera.elevationDegrees = 0;
  StoreScene zUp(storePath(), s, VolumeParticleSystem::Io::kSync);
  const Camera& a = zUp.animation().camera();
  EXPECT_NEAR(a.viewDirection().y, 1.0f, 1e-5f) << a.viewDirection();
  EXPECT_EQ(a.up, (Vec3f{0, 0, 1}));
  s.camera.up = CameraSettings::kPlusY;
  StoreScene yUp(storePath(), s, VolumeParticleSystem::Io::kSync);
  const Camera& b = yUp.animation().camera();
  EXPECT_NEAR(b.viewDirection().z, -1.0f, 1e-5f) << b.viewDirection();
  EXPECT_EQ(b.up, (Vec3f{0, 1, 0}));
}

// Issue 12: an automatic count comes from the surfaces' area as seeding estimates it, and the
// particles are seeded again at that count; it follows the frame (four times the pixels at the
// same disc size: about four times the particles).
TEST_F(StoreSceneTest, AnAutomaticParticleCountIsResolvedAndSeeded) {
  RenderSettings s = settings(VolumeContext::kNone);
  s.output.particles = 0;
  s.particles.pixelDiameter = 4;
  s.output.width = 320;
  s.output.height = 180;
  StoreScene small(storePath(), s, VolumeParticleSystem::Io::kSync);
  const int count = small.settings().output.particles;
  EXPECT_GE(count, AutoParticles::kFewest);
  EXPECT_EQ(small.system().particles().size(), static_cast<std::size_t>(count));
  s.output.width = 640;
  s.output.height = 360;
  StoreScene large(storePath(), s, VolumeParticleSystem::Io::kSync);
  EXPECT_NEAR(large.settings().output.particles, 4.0 * count, 0.15 * 4 * count);
}

TEST_F(StoreSceneTest, WithoutAContextThereIsNeitherAndTheCacheKeepsItsBudget) {
  RenderSettings s = settings(VolumeContext::kNone);
  s.cache.budget.bytes = std::uint64_t{64} << 20;
  StoreScene scene(storePath(), s, VolumeParticleSystem::Io::kSync);
  EXPECT_FALSE(scene.volume().has_value());
  EXPECT_FALSE(scene.isosurface().has_value());
  EXPECT_EQ(scene.contextDescription(), "no context");
  EXPECT_EQ(scene.cache().budgetBytes(), std::uint64_t{64} << 20);
}

TEST_F(StoreSceneTest, ACancelledJobStopsBeforeTheContext) {
  CancelFlag cancel;
  cancel.cancel();
  EXPECT_THROW(StoreScene(storePath(), settings(VolumeContext::kIsosurface),
                          VolumeParticleSystem::Io::kSync, &cancel),
               CancelledError);
}

// Issue 12: a file's own orientation, recorded in the store, wins over +z.
TEST(StoreScene, TheStoresOwnUpAxisStandsTheCamera) {
  testing::ScratchDir dir("up-axis");
  ProceduralParams params;
  params.dims = {32, 32, 32};
  ProceduralVolume volume(params);
  struct Upside final : VolumeSource {
    ProceduralVolume& inner;
    VolumeInfo described;
    explicit Upside(ProceduralVolume& v) : inner(v), described(v.info()) {
      described.upAxis = "-x";
    }
    const VolumeInfo& info() const override { return described; }
    void read(Index3 begin, Index3 count, float* out) override { inner.read(begin, count, out); }
    bool threadSafe() const override { return true; }
  } upside(volume);
  PreprocessOptions options;
  options.outputPath = dir.file("upside.kvs");
  options.brickSize = 16;
  Progress quiet(ProgressStyle::kQuiet);
  preprocessVolume(upside, options, quiet);
  RenderSettings s;
  s.output.particles = 500;
  s.context.mode = VolumeContext::kNone;
  StoreScene scene(options.outputPath, s, VolumeParticleSystem::Io::kSync);
  EXPECT_EQ(scene.metadata().source.upAxis, "-x");
  EXPECT_EQ(scene.animation().camera().up, (Vec3f{-1, 0, 0}));
  s.camera.up = CameraSettings::kPlusZ;  // and an explicit axis wins over the file's
  StoreScene told(options.outputPath, s, VolumeParticleSystem::Io::kSync);
  EXPECT_EQ(told.animation().camera().up, (Vec3f{0, 0, 1}));
}

// The CT-like head phantom (preprocess/procedural.h) at dims³ as i16 HU, in 16³ bricks, with
// `transfer` (the default from its histogram when none).
std::string writeHeadStore(const testing::ScratchDir& dir, std::int64_t dims,
                           std::optional<TransferFunction> transfer = std::nullopt) {
  ProceduralParams params;
  params.shape = ProceduralShape::kHead;
  params.type = ScalarType::kI16;
  params.dims = {dims, dims, dims};
  ProceduralVolume volume(params);
  PreprocessOptions options;
  options.outputPath = dir.file("head.kvs");
  options.brickSize = 16;
  options.transfer = std::move(transfer);
  Progress quiet(ProgressStyle::kQuiet);
  preprocessVolume(volume, options, quiet);
  return options.outputPath;
}

// Issue 12: with an isosurface context no particle floats where the surface shown does not
// reach. The head phantom with a transfer function opaque on both the table (150 HU) and the
// bone (above 600 HU) seeds particles on both; the context shows one isosurface, and every
// particle keeps to it.
TEST(StoreScene, WithAnIsosurfaceContextEveryParticleIsOnTheSurfaceShown) {
  testing::ScratchDir dir("two-surfaces");
  TransferFunction twoMaterials;
  twoMaterials.opacity = {{100, 0}, {130, 1}, {170, 1}, {200, 0}, {400, 0}, {600, 1}};
  const std::string store = writeHeadStore(dir, 64, twoMaterials);

  RenderSettings s;
  s.output.particles = 2000;
  auto offShare = [&](const StoreScene& scene, float iso) {
    const VolumeParticleSystem& system = scene.system();
    const store::LevelGeometry& level =
        scene.metadata().levels[static_cast<std::size_t>(system.level())];
    const float h =
        static_cast<float>(std::min({level.spacing.x, level.spacing.y, level.spacing.z}));
    const VolumeParticles& p = system.particles();
    std::size_t off = 0;
    for (std::size_t i = 0; i < p.size(); ++i)
      if (!(std::abs(p.scalar[i] - iso) <=
            VolumeParticleSystem::kIsosurfaceBand * h * p.gradientMagnitude[i]))
        ++off;
    return double(off) / double(p.size());
  };
  s.context.mode = VolumeContext::kIsosurface;
  StoreScene shown(store, s, VolumeParticleSystem::Io::kSync);
  const float iso = shown.system().isosurfaceKept();
  ASSERT_FALSE(std::isnan(iso));
  EXPECT_LT(offShare(shown, iso), 0.01);
  for (float target : shown.system().particles().target) ASSERT_EQ(target, iso);
  // And they stay there as they move, die and are reborn.
  for (int frame = 0; frame < 30; ++frame) shown.animation().advanceFrame();
  EXPECT_LT(offShare(shown, iso), 0.05);
  for (float target : shown.system().particles().target) ASSERT_EQ(target, iso);
  // Without an isosurface to keep to, the same seeding puts many on the other surface.
  s.context.mode = VolumeContext::kNone;
  StoreScene unkept(store, s, VolumeParticleSystem::Io::kSync);
  EXPECT_TRUE(std::isnan(unkept.system().isosurfaceKept()));
  EXPECT_GT(offShare(unkept, iso), 0.1);
}

// Issue 12: render --tf sees a store through another transfer function. The head phantom
// preprocessed with its default (the bone opaque) and seen through one opaque on soft tissue:
// the cache's index bounds follow the new function, every sample's opacity is the function of
// its scalar (issue 14: derived as it samples), and the bricks the store did not keep (air and
// table only) are counted as unshown.
TEST(StoreScene, AnotherTransferFunctionRemapsEveryBrickAndCountsWhatWasNotKept) {
  testing::ScratchDir dir("override");
  const std::string store = writeHeadStore(dir, 96);

  TransferFunction tissue;
  tissue.opacity = {{-300, 0}, {-200, 1}, {200, 1}, {300, 0}};
  const auto own = store::StoreReader::open(store);
  BrickCache cache(*own, 256 << 20, store);
  const std::vector<store::BrickRecord> stored = cache.storedBricks(0);
  cache.setTransferFunction(std::make_shared<const TransferFunction>(tissue));
  ASSERT_NE(cache.transferFunction(), nullptr);
  const std::vector<store::BrickRecord> records = cache.storedBricks(0);
  ASSERT_FALSE(records.empty());
  ASSERT_EQ(records.size(), stored.size());
  for (const store::BrickRecord& record : records)
    EXPECT_EQ(record.opacityMax, float(tissue.maxOpacityOver(record.scalarMin, record.scalarMax)));
  VolumeSampler sampler(cache);
  const store::LevelGeometry& level0 = own->metadata().levels[0];
  std::size_t sampled = 0;
  for (int i = 0; i < 400; ++i) {
    Vec3d world;
    for (int a = 0; a < 3; ++a)
      world[a] = level0.origin[a] + level0.spacing[a] * double(level0.dims[a] - 1) *
                                        ((i * (a + 3) * 37 % 101) / 100.0);
    const VolumeSample s = sampler.sampleLoaded(world, 0);
    if (s.level != 0 || s.empty) continue;
    ++sampled;
    ASSERT_EQ(s.opacity, float(tissue.opacityAt(s.scalar)));
  }
  EXPECT_GT(sampled, 100u);
  // Null goes back to the store's own bounds.
  cache.setTransferFunction(nullptr);
  const std::vector<store::BrickRecord> back = cache.storedBricks(0);
  for (std::size_t r = 0; r < back.size(); ++r) ASSERT_EQ(back[r].opacityMax, stored[r].opacityMax);
  EXPECT_GT(store::unshownOpaqueBricks(*own, 0, tissue), 0u);
  // The scene through it seeds on the tissue: particles where the store's own function is
  // transparent.
  RenderSettings s;
  s.output.particles = 1000;
  s.context.mode = VolumeContext::kNone;
  StoreScene scene(store, s, VolumeParticleSystem::Io::kSync, nullptr, &tissue);
  EXPECT_GT(scene.unshownOpaqueBricks(), 0u);
  const TransferFunction ownFunction =
      TransferFunction::fromJson(own->metadata().transferFunction, "own");
  EXPECT_EQ(scene.transferFunction().opacity.size(), 4u);
  std::size_t hiddenByOwn = 0;
  for (float value : scene.system().particles().scalar)
    if (ownFunction.opacityAt(value) == 0 && tissue.opacityAt(value) > 0) ++hiddenByOwn;
  EXPECT_GT(hiddenByOwn, 700u);
  // Without it, none is there.
  StoreScene plain(store, s, VolumeParticleSystem::Io::kSync);
  std::size_t plainHidden = 0;
  for (float value : plain.system().particles().scalar)
    if (ownFunction.opacityAt(value) == 0 && tissue.opacityAt(value) > 0) ++plainHidden;
  EXPECT_LT(plainHidden, 100u);
  // The store keeps its derived fields only near the bone (format version 2's default): the
  // tissue has none, which render warns about; the store's own function, and one opaque on
  // less of the bone, show only where they are kept.
  EXPECT_TRUE(scene.showsWithoutDerivedFields());
  EXPECT_FALSE(plain.showsWithoutDerivedFields());
  EXPECT_FALSE(store::showsWithoutDerivedFields(own->metadata(), ownFunction));
  TransferFunction denseBone = ownFunction;
  for (auto& point : denseBone.opacity) point.value += 200;
  EXPECT_FALSE(store::showsWithoutDerivedFields(own->metadata(), denseBone));
  // A version-1 store keeps them everywhere.
  const auto version1 =
      store::StoreReader::open(std::string(KINVIS_SOURCE_DIR) + "/tests/data/store-v1-torus.kvs");
  EXPECT_FALSE(store::showsWithoutDerivedFields(version1->metadata(), tissue));
}

// Issue 14: the viewer's editor changes the function of a scene already running: nothing is
// read again, the particles where it is transparent are reborn where it is opaque within a
// second's frames, and volume rendering's voxels follow. A function opaque nowhere is refused
// and changes nothing.
TEST(StoreScene, ATransferFunctionSetWhileRunningMovesTheParticlesToWhatItMakesOpaque) {
  testing::ScratchDir dir("live");
  const std::string store = writeHeadStore(dir, 96);
  RenderSettings s;
  s.output.particles = 1000;
  s.context.mode = VolumeContext::kVolumeRendering;
  StoreScene scene(store, s, VolumeParticleSystem::Io::kSync);
  const TransferFunction own = scene.transferFunction();
  TransferFunction tissue;
  tissue.opacity = {{-300, 0}, {-200, 1}, {200, 1}, {300, 0}};
  auto share = [&](const TransferFunction& f) {
    std::size_t in = 0;
    for (float value : scene.system().particles().scalar)
      if (f.opacityAt(value) > 0) ++in;
    return double(in) / double(scene.system().particles().size());
  };
  EXPECT_LT(share(tissue), 0.2);
  ASSERT_TRUE(scene.volume());
  const std::vector<std::array<std::uint8_t, 4>> before = scene.volume()->voxels;
  const std::uint64_t loads = scene.cache().statistics().loads;

  TransferFunction nowhere;
  nowhere.opacity = {{1e9, 0}, {2e9, 1}};
  EXPECT_THROW(scene.setTransferFunction(nowhere), UsageError);
  EXPECT_EQ(scene.transferFunction().opacity.size(), own.opacity.size());
  EXPECT_EQ(scene.volume()->voxels, before);

  scene.setTransferFunction(tissue);
  EXPECT_EQ(scene.transferFunction().opacity.size(), 4u);
  EXPECT_NE(scene.volume()->voxels, before);
  // Frames of 1/30 s: a second's worth.
  ParticleAnimation animation(scene.system(), scene.settings(), scene.animation().framing(),
                              std::nullopt);
  for (int frame = 0; frame < 30; ++frame) animation.advanceFrame();
  EXPECT_GT(share(tissue), 0.9);
  // Only bricks of the new surfaces the cache did not hold were read.
  EXPECT_LE(scene.cache().statistics().loads - loads,
            scene.cache().storedBricks(scene.system().level()).size());
}

TEST(StoreScene, AFileThatIsNoStoreIsAnInputError) {
  EXPECT_THROW(StoreScene("/etc/hostname", RenderSettings{}, VolumeParticleSystem::Io::kSync),
               InputError);
}

}  // namespace
}  // namespace kinvis
