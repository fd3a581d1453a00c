#include "runtime/view/viewer_scene.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>
#include <utility>
#include <vector>

#include "base/error.h"
#include "formats/store.h"
#include "runtime/bricks/brick_cache.h"
#include "runtime/particles/volume_particles.h"
#include "runtime/surface/mesh_curvature.h"
#include "runtime/surface/procedural_mesh.h"
#include "tests/support/ball_store.h"

namespace kinvis {
namespace {

RenderSettings smallFrame() {
  RenderSettings settings;
  settings.output.width = 320;
  settings.output.height = 180;
  settings.output.warmupSeconds = 0.1f;
  return settings;
}

std::vector<Vec3f> positions(const ViewerScene& scene) {
  const auto p = scene.animation().system().state().position;
  return {p.begin(), p.end()};
}

TEST(LocalVelocityCoherence, OneForAFlockAndZeroForOpposites) {
  std::vector<Vec3f> where, same, opposite;
  for (int i = 0; i < 64; ++i) {
    where.push_back({0.01f * static_cast<float>(i % 8), 0.01f * static_cast<float>(i / 8), 0});
    same.push_back({0.5f, 0.5f, 0});
    opposite.push_back(i % 2 ? Vec3f{1, 0, 0} : Vec3f{-1, 0, 0});
  }
  EXPECT_NEAR(localVelocityCoherence(where, same, 1.0f), 1.0, 1e-6);
  EXPECT_NEAR(localVelocityCoherence(where, opposite, 1.0f), 0.0, 1e-6);
  // Cubes of fewer than four particles are left out.
  EXPECT_EQ(localVelocityCoherence(where, same, 0.001f), 0.0);
}

TEST(ViewerScene, WhichSettingsSeedAgain) {
  EXPECT_TRUE(settingNeedsReseed("output.particles"));
  EXPECT_TRUE(settingNeedsReseed("output.seed"));
  EXPECT_TRUE(settingNeedsReseed("cache.budget"));
  EXPECT_TRUE(settingNeedsReseed("context.mode"));
  EXPECT_FALSE(settingNeedsReseed("flock.enabled"));
  EXPECT_FALSE(settingNeedsReseed("color.source"));
  EXPECT_FALSE(settingNeedsReseed("camera.azimuth"));
}

TEST(ViewerScene, ARuleChangesInPlaceAndTheSeedStartsAgain) {
  ViewerScene scene("", smallFrame(), std::nullopt, false);
  EXPECT_GT(scene.settings().output.particles, 0);  // automatic budget resolved
  EXPECT_GT(scene.settings().output.tailFrames, 0);
  for (int i = 0; i < 3; ++i) scene.animation().advanceFrame();
  const std::vector<Vec3f> before = positions(scene);

  RenderSettings flocking = scene.settings();
  applySettingText(flocking, "flock.enabled", "on");
  EXPECT_FALSE(scene.apply(flocking));
  EXPECT_EQ(positions(scene), before);  // the particles stay where they were
  EXPECT_TRUE(scene.settings().rules.flock.enabled);

  RenderSettings reseeded = scene.settings();
  applySettingText(reseeded, "output.seed", "7");
  EXPECT_TRUE(scene.apply(reseeded));
  EXPECT_NE(positions(scene), before);
  EXPECT_EQ(scene.animation().frameIndex(), 0);
}

// A slider dragged over the panel changes a setting every frame: the animation goes on (its
// frame count, colours and trails), it is not made again; a new tail length starts the
// trails again.
TEST(ViewerScene, AnInPlaceChangeKeepsTheTrailsAndTheFrameCount) {
  RenderSettings settings = smallFrame();
  applySettingText(settings, "particles.shape", "trails");
  ViewerScene scene("", settings, std::nullopt, false);
  for (int i = 0; i < 8; ++i) scene.advanceFrame();
  auto trailLength = [&] {
    const ParticleFrame& frame = scene.animation().scene().particles;
    double sum = 0;
    for (std::size_t i = 0; i < frame.positions.size(); ++i)
      sum += length(frame.tail[i * frame.tailLength + frame.tailLength - 1] - frame.positions[i]);
    return sum / static_cast<double>(frame.positions.size());
  };
  const double trails = trailLength();
  EXPECT_GT(trails, 0);
  RenderSettings brighter = scene.settings();
  applySettingText(brighter, "flock.enabled", "on");
  applySettingText(brighter, "background", "0.2,0.2,0.2");
  EXPECT_FALSE(scene.apply(brighter));
  EXPECT_EQ(scene.animation().frameIndex(), 8);
  EXPECT_EQ(trailLength(), trails);
  EXPECT_FLOAT_EQ(scene.animation().scene().background[0], 0.2f);
  scene.advanceFrame();
  EXPECT_EQ(scene.animation().frameIndex(), 9);

  RenderSettings longer = scene.settings();
  longer.output.tailFrames = scene.settings().output.tailFrames + 5;
  EXPECT_FALSE(scene.apply(longer));
  EXPECT_EQ(scene.animation().settings().output.tailFrames, longer.output.tailFrames);
  EXPECT_EQ(trailLength(), 0);  // started again where each particle is
  scene.advanceFrame();
  EXPECT_GT(trailLength(), 0);
}

TEST(ViewerScene, TheBudgetIsReachedGraduallyWithoutSeedingAgain) {
  RenderSettings settings = smallFrame();
  applySettingText(settings, "output.particles", "2000");
  ViewerScene scene("", settings, std::nullopt, false);
  const auto count = [&] { return scene.animation().system().state().position.size(); };
  for (int i = 0; i < 3; ++i) scene.advanceFrame();
  const std::vector<Vec3f> before = positions(scene);

  RenderSettings more = scene.settings();
  applySettingText(more, "output.particles", "3200");
  EXPECT_FALSE(scene.apply(more));  // not seeded again: every particle is where it was
  EXPECT_EQ(positions(scene), before);
  scene.advanceFrame();
  EXPECT_GT(count(), 2000u);
  EXPECT_LT(count(), 3200u);  // one step of about kBudgetFrames
  for (int i = 0; i < kBudgetFrames; ++i) scene.advanceFrame();
  EXPECT_EQ(count(), 3200u);

  RenderSettings fewer = scene.settings();
  applySettingText(fewer, "output.particles", "500");
  EXPECT_FALSE(scene.apply(fewer));
  for (int i = 0; i < kBudgetFrames / 2; ++i) scene.advanceFrame();
  EXPECT_GT(count(), 500u);
  EXPECT_LT(count(), 3200u);
  for (int i = 0; i < kBudgetFrames; ++i) scene.advanceFrame();
  EXPECT_EQ(count(), 500u);
  // The spacing follows the count: fewer particles, farther apart.
  EXPECT_NEAR(scene.animation().system().spacing() / std::sqrt(2000.0f / 500.0f),
              ViewerScene("", settings, std::nullopt, false).animation().system().spacing(), 1e-4f);
}

TEST(ViewerScene, FlockingMakesNeighboursMoveAlike) {
  // The motion a viewer's switch changes, measured: flocking (§3.3) aligns neighbours.
  auto coherenceWith = [](const char* flock) {
    RenderSettings settings = smallFrame();
    applySettingText(settings, "output.particles", "3000");
    applySettingText(settings, "flock.enabled", flock);
    ViewerScene scene("", settings, std::nullopt, false);
    for (int i = 0; i < 60; ++i) scene.animation().advanceFrame();
    const KineticSystem& system = scene.animation().system();
    const ParticleState state = system.state();
    return localVelocityCoherence(state.position, state.velocity, 3 * system.spacing());
  };
  const double off = coherenceWith("off"), on = coherenceWith("on");
  EXPECT_GT(on, off + 0.1) << "flocking off " << off << ", on " << on;
}

TEST(ViewerScene, APickOnAVertexGivesItsCurvature) {
  ViewerScene scene("", smallFrame(), std::nullopt, false);
  const SurfaceMesh& mesh = *scene.mesh();
  const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
  const std::size_t vertex = mesh.positions().size() / 3;
  const PickResult picked = scene.pick(mesh.positions()[vertex]);
  EXPECT_FALSE(picked.store);
  EXPECT_FLOAT_EQ(picked.k1, curvature.k1[vertex]);
  EXPECT_FLOAT_EQ(picked.k2, curvature.k2[vertex]);
  EXPECT_NE(picked.text().find("k1"), std::string::npos);
}

TEST(ViewerScene, AMeshRefusesATransferFunction) {
  TransferFunction transfer;
  EXPECT_THROW(ViewerScene("", smallFrame(), transfer, false), UsageError);  // NOLINT
}

}  // namespace
}  // namespace kinvis

namespace kinvis {
namespace {

class ViewerSceneStore : public testing::BallStoreSuite {};

// The longest advanceFrame of at least `frames` frames and three latencies' time, with every
// brick read taking `latency` from the first, and how many bricks were read meanwhile. With
// `orbit`, the camera turns that many degrees about the data a frame (a user dragging).
std::pair<double, std::uint64_t> slowestFrame(ViewerScene& scene, int frames,
                                              std::chrono::milliseconds latency, float orbit = 0) {
  using Clock = std::chrono::steady_clock;
  BrickCache& cache = *scene.cache();
  cache.setReadLatencyForTests(latency);
  const std::uint64_t loadsBefore = cache.statistics().loads;
  double slowest = 0;
  const auto begin = Clock::now();
  for (int i = 0; i < frames || Clock::now() - begin < 3 * latency; ++i) {
    if (orbit != 0) {
      CameraSettings camera = scene.settings().camera;
      camera.azimuthDegrees += orbit;
      scene.setView(camera, scene.settings().output.width, scene.settings().output.height);
    }
    const auto start = Clock::now();
    scene.animation().advanceFrame();
    slowest = std::max(slowest, std::chrono::duration<double>(Clock::now() - start).count());
  }
  cache.setReadLatencyForTests({});
  cache.waitForLoads();
  return {slowest, cache.statistics().loads - loadsBefore};
}

TEST_F(ViewerSceneStore, FramesNeverWaitForSlowBrickReads) {
  // A cache too small for the particles' bricks and a camera turning about the ball, so they
  // stream all the time, and reads that take 200 ms each: a frame that waited on one would
  // take that long.
  RenderSettings settings = smallFrame();
  applySettingText(settings, "output.particles", "3000");
  applySettingText(settings, "cache.budget", "3M");
  applySettingText(settings, "volume.level", "0");  // not the coarser level that would fit
  applySettingText(settings, "context.mode", "none");
  constexpr auto kLatency = std::chrono::milliseconds(200);
  ViewerScene streaming(storePath(), settings, std::nullopt, /*reproducible=*/false);
  const auto [slowest, loads] = slowestFrame(streaming, 40, kLatency, 9);
  EXPECT_GT(loads, 0u) << "no brick streamed: the test measured nothing";
  EXPECT_LT(slowest, 0.1) << "a frame waited " << slowest << " s for bricks";

  // The same with each step waiting for its bricks (--reproducible): the hook does delay.
  ViewerScene waiting(storePath(), settings, std::nullopt, /*reproducible=*/true);
  const auto [waited, waitedLoads] = slowestFrame(waiting, 1, kLatency);
  if (waitedLoads > 0) {
    EXPECT_GE(waited, 0.19);
  }
}

// Issue 15: with every brick read taking 20 ms, a camera that turns about the ball for 15
// frames and then stops: no frame waits, and once the camera is still the share of the
// particles in view that sample the level the view wants there comes back above 95 % within
// 30 frames (the bricks the view wants are read in turn while the frames go on; measured: 6 to
// 14 frames, 4 to 8 bricks read, the slowest frame 3 ms).
TEST_F(ViewerSceneStore, TheWantedLevelComesBackSoonAfterTheCameraStops) {
  RenderSettings settings = smallFrame();
  applySettingText(settings, "output.particles", "3000");
  // Room for forty bricks: the view's level 0 where it looks, coarser behind.
  {
    const auto reader = store::StoreReader::open(storePath());
    const BrickCache probe(*reader, std::uint64_t{1} << 30, "ball.kvs");
    applySettingText(settings, "cache.budget", std::to_string(40 * probe.brickBytes()));
  }
  applySettingText(settings, "context.mode", "none");
  ViewerScene scene(storePath(), settings, std::nullopt, /*reproducible=*/false);
  BrickCache& cache = *scene.cache();
  const std::uint64_t loadsBefore = cache.statistics().loads;
  cache.setReadLatencyForTests(std::chrono::milliseconds(20));
  auto wantedShare = [&] {
    const VolumeStepStatistics& step = scene.volumeSystem()->lastStep();
    return step.visibleParticles > 0 ? static_cast<double>(step.visibleWantedSamples) /
                                           static_cast<double>(step.visibleParticles)
                                     : 0.0;
  };
  double slowest = 0;
  auto frame = [&] {
    const auto start = std::chrono::steady_clock::now();
    scene.animation().advanceFrame();
    slowest = std::max(
        slowest, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  };
  // Nearer than the framing, so the view wants level 0 where it looks.
  CameraSettings camera = scene.settings().camera;
  camera.distance = 60;
  camera.target = {31.5f, 31.5f, 31.5f};
  for (int f = 0; f < 15; ++f) {
    camera.azimuthDegrees += 12;
    scene.setView(camera, settings.output.width, settings.output.height);
    frame();
  }
  const double whileTurning = wantedShare();
  int recovered = -1;
  for (int f = 0; f < 60 && recovered < 0; ++f) {
    frame();
    if (wantedShare() >= 0.95) recovered = f + 1;
  }
  cache.setReadLatencyForTests({});
  // Reads still under way count (a share back within a frame or two leaves some in flight).
  cache.waitForLoads();
  EXPECT_GT(cache.statistics().loads, loadsBefore) << "nothing was read: the test measured nothing";
  EXPECT_LT(slowest, 0.1) << "a frame waited " << slowest << " s for bricks";
  ASSERT_GT(recovered, 0) << "still " << wantedShare() << " after 60 frames (" << whileTurning
                          << " while turning)";
  EXPECT_LE(recovered, 30) << "while turning: " << whileTurning;
}

// Issue 15, the context follows the view: with a context budget (4 MiB) that holds level 1
// whole but not level 0, a camera brought close to the ball gets windows of level 0 around where it
// looks, built on a thread of their own while the frames go on and shown within 120 frames;
// a camera that moves on along the surface moves them.
TEST_F(ViewerSceneStore, TheContextWindowsFollowTheViewWithoutWaiting) {
  RenderSettings settings = smallFrame();
  applySettingText(settings, "output.particles", "3000");
  applySettingText(settings, "context.budget", "4");
  ViewerScene scene(storePath(), settings, std::nullopt, /*reproducible=*/false);
  EXPECT_EQ(scene.description().find("windows of"), std::string::npos);
  CameraSettings camera = scene.settings().camera;
  camera.distance = 40;
  camera.target = {31.5f, 31.5f, 31.5f};
  scene.setView(camera, settings.output.width, settings.output.height);
  const int windowsBefore = scene.windowsVersion();
  auto framesUntil = [&](auto&& done) {
    for (int f = 0; f < 120; ++f) {
      scene.advanceFrame();
      if (done()) return f + 1;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return -1;
  };
  const int shown = framesUntil([&] { return scene.windowsVersion() != windowsBefore; });
  ASSERT_GT(shown, 0) << "no windows after 120 frames";
  const VolumeTexture* volume = scene.volume();
  ASSERT_NE(volume, nullptr);
  ASSERT_FALSE(volume->windows.empty());
  EXPECT_EQ(volume->windows.front().spacing.x, 1.0f) << "level 0";
  const Vec3f first = volume->windows.front().origin;
  // Along the surface, a window's width on.
  camera.azimuthDegrees += 90;
  scene.setView(camera, settings.output.width, settings.output.height);
  const int moved = framesUntil([&] {
    const VolumeTexture* now = scene.volume();
    return now && !now->windows.empty() && !(now->windows.front().origin == first);
  });
  EXPECT_GT(moved, 0) << "the window stayed where it was";
}

// The default store keeps its derived fields only near what its own function shows: the viewer
// says so when a function shows more (the shell below the ball's edge), and not for its own.
TEST_F(ViewerSceneStore, SaysWhenAFunctionShowsWhatTheStoreKeptNoFieldsFor) {
  RenderSettings settings = smallFrame();
  applySettingText(settings, "output.particles", "500");
  ViewerScene scene(storePath(), settings, std::nullopt, /*reproducible=*/true);
  EXPECT_FALSE(scene.showsWithoutDerivedFields());
  TransferFunction shell = scene.shownTransfer();
  shell.opacity = {{3000, 0}, {6000, 1}, {15000, 1}, {18000, 0}};
  scene.setTransferFunction(shell);
  EXPECT_TRUE(scene.showsWithoutDerivedFields());
  scene.setTransferFunction(scene.ownTransfer());
  EXPECT_FALSE(scene.showsWithoutDerivedFields());
}

// The transfer-function editor's effect: the ball's own function (u16) is opaque from about
// 28000 up, so the particles sit where the ball's edge crosses that; one opaque only on the
// edge's lower values, 3000 to 18000 (a shell just outside), moves them there within a
// second of frames and changes what is drawn. The store keeps its derived fields everywhere
// (by default they are kept only near what its own function shows).
TEST_F(ViewerSceneStore, ATransferFunctionMovesTheParticlesToWhatItMakesOpaque) {
  testing::ScratchDir directory("viewer-transfer");
  const std::string path = directory.file("ball-everywhere.kvs");
  testing::writeBallStore(path, {64, 64, 64}, 16, 0.3, /*derivedEverywhere=*/true);
  for (const char* mode : {"volume", "isosurface"}) {
    SCOPED_TRACE(mode);
    RenderSettings settings = smallFrame();
    applySettingText(settings, "output.particles", "2000");
    applySettingText(settings, "context.mode", mode);
    ViewerScene scene(path, settings, std::nullopt, /*reproducible=*/true);
    EXPECT_FALSE(scene.transfer());
    const std::size_t ownPoints = scene.shownTransfer().opacity.size();
    TransferFunction inner = scene.shownTransfer();
    inner.opacity = {{3000, 0}, {6000, 1}, {15000, 1}, {18000, 0}};
    auto innerShare = [&] {
      const auto& scalar = scene.volumeSystem()->particles().scalar;
      std::size_t in = 0;
      for (float value : scalar)
        if (value > 2500 && value < 18500) ++in;
      return double(in) / double(scalar.size());
    };
    EXPECT_LT(innerShare(), 0.3);
    const int version = scene.surfaceVersion();
    const std::string description = scene.description();
    scene.setTransferFunction(inner);
    EXPECT_FALSE(scene.showsWithoutDerivedFields()) << "this store keeps them everywhere";
    EXPECT_GT(scene.surfaceVersion(), version);
    ASSERT_TRUE(scene.transfer());
    EXPECT_EQ(scene.shownTransfer().opacity.size(), 4u);
    EXPECT_EQ(scene.ownTransfer().opacity.size(), ownPoints);
    for (int frame = 0; frame < 30; ++frame) scene.advanceFrame();
    EXPECT_GT(innerShare(), 0.9);
    EXPECT_EQ(scene.volumeSystem()->particles().size(), 2000u);
    if (std::string(mode) == "isosurface") {
      EXPECT_NE(scene.description(), description);
    }
    // A function opaque nowhere changes nothing.
    TransferFunction nowhere;
    nowhere.opacity = {{1e6, 0}, {2e6, 1}};
    EXPECT_THROW(scene.setTransferFunction(nowhere), UsageError);
    EXPECT_EQ(scene.shownTransfer().opacity.front().value, 3000);
    scene.advanceFrame();
  }
}

TEST_F(ViewerSceneStore, TheHistogramIsOfACoarseLevelNeverOfLevelZero) {
  ViewerScene scene(storePath(), smallFrame(), std::nullopt, /*reproducible=*/true);
  const ViewerScene::Histogram& histogram = scene.histogram();
  EXPECT_GE(histogram.level, 1);
  EXPECT_EQ(histogram.counts.size(), 128u);
  std::uint64_t total = 0;
  for (std::uint64_t count : histogram.counts) total += count;
  // Level 1 of the 64³ ball is 32³: every voxel of its stored bricks, once.
  EXPECT_GT(total, 1000u);
  EXPECT_LE(total, 32u * 32u * 32u);
  EXPECT_EQ(&scene.histogram(), &histogram);  // read once
  const store::StoreMetadata& meta = scene.cache()->metadata();
  EXPECT_EQ(histogram.low, meta.valueMin);
  EXPECT_EQ(histogram.high, meta.valueMax);
  // The ball's inside (255) and outside (0) are the two largest bins.
  EXPECT_GT(histogram.counts.back(), histogram.counts[64]);

  ViewerScene mesh("", smallFrame(), std::nullopt, false);
  EXPECT_THROW(mesh.histogram(), UsageError);
  EXPECT_THROW(mesh.setTransferFunction(TransferFunction::defaultForRange(0, 1)), UsageError);
}

}  // namespace
}  // namespace kinvis
