// Particles inside a volume (issue 4): on the ball store (a sphere's distance field), they are
// seeded on its opaque boundary, keep to the isosurface each was born on while every rule
// runs, move tangent to it, run the same way twice under Io::kSync, and under a cache budget
// too small for the fine level they fall back to coarser levels without the resident bytes
// ever exceeding it.
#include "runtime/particles/volume_particles.h"

#include <gtest/gtest.h>

#include <array>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <numeric>
#include <thread>
#include <vector>

#include "base/error.h"
#include "base/interrupt.h"
#include "formats/store.h"
#include "formats/transfer_function.h"
#include "runtime/bricks/brick_cache.h"
#include "runtime/bricks/volume_sampler.h"
#include "tests/support/ball_store.h"

namespace kinvis {
namespace {

using VolumeParticlesTest = testing::BallStoreSuite;

RuleSet allRules() {
  RuleSet rules;
  rules.curvature.enabled = true;
  rules.flock.enabled = true;
  rules.repulsion.enabled = true;
  rules.density.enabled = true;
  rules.volume.level = 0;
  return rules;
}

// The ball's centre: the middle of the 64³ domain (origin 0, spacing 1).
const Vec3f kCentre{31.5f, 31.5f, 31.5f};

TEST_F(VolumeParticlesTest, ParticlesKeepToTheirIsosurfaceAndMoveAlongIt) {
  const auto reader = store::StoreReader::open(storePath());
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
  VolumeParticleSystem system(cache, allRules(), 3000, 7, VolumeParticleSystem::Io::kSync);
  const VolumeParticles& p = system.particles();
  ASSERT_EQ(system.level(), 0);
  for (std::size_t i = 0; i < p.size(); ++i) {
    ASSERT_EQ(p.level[i], 0) << i;
    ASSERT_GT(p.opacity[i], 0.0f) << "seeded in a transparent place: " << i;
  }
  // The radius each particle was born at, by id (slots are reordered now and then), per
  // generation.
  auto radius = [&](std::size_t i) { return length(p.position[i] - kCentre); };
  std::vector<float> bornAt(p.size());
  std::vector<std::uint32_t> generation(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) {
    bornAt[p.id[i]] = radius(i);
    generation[p.id[i]] = p.generation[i];
  }
  std::size_t survivors = 0;
  double drift = 0, along = 0, speedError = 0;
  for (int s = 0; s < 120; ++s) {
    const VolumeStepStatistics stats = system.step(1.0f / 60);
    EXPECT_EQ(stats.coarserSamples, 0u);
    for (std::size_t i = 0; i < p.size(); ++i) {
      if (p.generation[i] != generation[p.id[i]]) {  // reborn: a new isosurface
        generation[p.id[i]] = p.generation[i];
        bornAt[p.id[i]] = radius(i);
      }
    }
  }
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.deathAge[i] >= 0 || p.age[i] < 1.5f) continue;  // lived through most of the run
    ++survivors;
    drift += std::abs(radius(i) - bornAt[p.id[i]]);
    const Vec3f radial = normalize(p.position[i] - kCentre);
    along += std::abs(dot(normalize(p.velocity[i]), radial));
    speedError += std::abs(length(p.velocity[i]) / system.speed() - 1);
  }
  ASSERT_GT(survivors, p.size() / 4);
  const auto n = static_cast<double>(survivors);
  // Two seconds at 0.06 diagonals a second is 12 voxels of travel; the distance from the
  // centre changes by a small part of one voxel.
  EXPECT_LT(drift / n, 0.25) << "mean drift off the birth isosurface, voxels";
  EXPECT_LT(along / n, 0.05) << "mean |cos| between velocity and the sphere's normal";
  EXPECT_LT(speedError / n, 1e-4);
  // A sphere has no preferred principal direction, and the density rule keeps them spread:
  // every octant holds particles.
  int octants[8] = {};
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3f d = p.position[i] - kCentre;
    ++octants[(d.x > 0 ? 1 : 0) + (d.y > 0 ? 2 : 0) + (d.z > 0 ? 4 : 0)];
  }
  for (int count : octants) EXPECT_GT(count, static_cast<int>(p.size() / 16));
}

TEST_F(VolumeParticlesTest, TheSameSeedRunsTheSameWayWhenStepsWaitForTheirBricks) {
  const auto reader = store::StoreReader::open(storePath());
  auto run = [&](std::uint64_t seed) {
    BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
    VolumeParticleSystem system(cache, allRules(), 1500, seed, VolumeParticleSystem::Io::kSync);
    for (int s = 0; s < 40; ++s) system.step(1.0f / 60);
    return system.particles().position;
  };
  const auto a = run(3), b = run(3), c = run(4);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a[i], b[i]) << i;
  EXPECT_NE(a[0], c[0]);
}

TEST_F(VolumeParticlesTest, UnderASmallBudgetParticlesFallBackAndTheBudgetHolds) {
  const auto reader = store::StoreReader::open(storePath());
  // The coarsest level (one brick) and room for eight more: the ball's fine surface touches
  // far more, so bricks come and go all the time.
  BrickCache probe(*reader, std::uint64_t{1} << 30, "ball.kvs");
  const std::uint64_t budget = 9 * probe.brickBytes();
  BrickCache cache(*reader, budget, "ball.kvs");
  VolumeParticleSystem system(cache, allRules(), 2000, 5);
  const VolumeParticles& p = system.particles();
  std::size_t coarser = 0, fine = 0;
  for (int s = 0; s < 150; ++s) {
    const VolumeStepStatistics stats = system.step(1.0f / 60);
    coarser += stats.coarserSamples;
    fine += stats.fineSamples;
    ASSERT_LE(cache.statistics().residentBytes, budget);
    for (std::size_t i = 0; i < p.size(); ++i) ASSERT_TRUE(std::isfinite(p.position[i].x)) << i;
  }
  EXPECT_GT(coarser, 0u);
  EXPECT_GT(fine, 0u);
  EXPECT_GT(cache.statistics().evictions, 0u);
  EXPECT_LE(cache.statistics().peakResidentBytes, budget);
}

// Issue 15: a working set ten times the budget is seeded without thrashing the cache. Loading
// on every rejected try evicted the brick loaded a moment before, particle after particle (16
// minutes without finishing on a 512³ store under 64 MiB); seeding now reads at most what two
// rounds of requests bring in, and every particle has a place to sample.
TEST_F(VolumeParticlesTest, SeedingAWorkingSetTenTimesTheBudgetReadsAtMostTwoBudgets) {
  const auto reader = store::StoreReader::open(storePath());
  BrickCache probe(*reader, std::uint64_t{1} << 30, "ball.kvs");
  std::size_t opaque = 0;
  for (const store::BrickRecord& record : probe.storedBricks(0))
    if (record.opacityMax > 0) ++opaque;
  // The pinned coarsest brick and a tenth of the fine opaque ones.
  const std::uint64_t slots = std::max<std::size_t>(opaque / 10, 2);
  ASSERT_GE(opaque, 10 * slots - 10);
  BrickCache cache(*reader, (1 + slots) * probe.brickBytes(), "ball.kvs");
  for (VolumeParticleSystem::Io io :
       {VolumeParticleSystem::Io::kAsync, VolumeParticleSystem::Io::kSync}) {
    const std::uint64_t loads = cache.statistics().loads;
    VolumeParticleSystem system(cache, allRules(), 20000, 3, io);
    EXPECT_LE(cache.statistics().loads - loads, 2 * slots + 2);
    const VolumeParticles& p = system.particles();
    std::size_t placed = 0;
    for (std::size_t i = 0; i < p.size(); ++i)
      if (p.level[i] >= 0 && p.opacity[i] > 0) ++placed;
    EXPECT_GT(placed, p.size() * 9 / 10);
    system.step(1.0f / 60);
  }
}

// And it can be cancelled while it waits for bricks: with every read taking 100 ms, the first
// round of loads alone would take seconds; a cancel 150 ms in ends it at once.
TEST_F(VolumeParticlesTest, SeedingThatWaitsForSlowReadsIsCancelledPromptly) {
  const auto reader = store::StoreReader::open(storePath());
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
  cache.setReadLatencyForTests(std::chrono::milliseconds(100));
  CancelFlag cancel;
  std::thread canceller([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(150));
    cancel.cancel();
  });
  const auto start = std::chrono::steady_clock::now();
  EXPECT_THROW(
      VolumeParticleSystem(cache, allRules(), 5000, 3, VolumeParticleSystem::Io::kSync, &cancel),
      CancelledError);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  canceller.join();
  EXPECT_LT(seconds, 1.0);
  // What it had not waited for was dropped: the cache is idle after the loads in flight.
  cache.setReadLatencyForTests({});
  cache.waitForLoads();
  EXPECT_LT(cache.statistics().loads, cache.storedBricks(0).size());
}

// Issue 15, detail from the view: a camera just in front of the ball (z = -5) with a focal
// length of 20 pixels (a voxel of level L, about 2^L wide, spans 2^L / d * 20 pixels at
// distance d): the near side (z < 18, d < 23, inside the limb the eye sees at z = 21.4) wants
// level 0, the far side (z > 44, d > 49) level 1 or coarser (it lies behind the near side, so the
// view takes it as four times as far), and each samples it.
TEST_F(VolumeParticlesTest, TheLevelFollowsTheViewNearFineFarCoarse) {
  const auto reader = store::StoreReader::open(storePath());
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
  RuleSet rules = allRules();
  rules.volume.level = -1;
  // Particles wherever they were seeded, the far side's kept (the view's weight would place
  // the hidden ones again in front at the first step).
  rules.volume.viewWeight = 0;
  VolumeParticleSystem system(cache, rules, 4000, 9, VolumeParticleSystem::Io::kSync);
  EXPECT_EQ(system.level(), 0);  // everything fits: seeding is at level 0
  // 200 pixels of focal length at an error of 10 pixels want what 20 pixels at 1 want, with
  // the screen's tiles (for what is in front) small enough to tell the near side from the far.
  rules.volume.lodPixelError = 10;
  system.setRules(rules);
  StepView view{{31.5f, 31.5f, -5}, 200};
  view.forward = {0, 0, 1};  // looking at the ball, which fills the wide frustum
  view.tanHalfFov = 2;
  VolumeStepStatistics stats;
  for (int s = 0; s < 5; ++s) stats = system.step(1.0f / 60, view);
  const VolumeParticles& p = system.particles();
  std::size_t nearFine = 0, nearCount = 0, farCoarse = 0, farCount = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.level[i] < 0) continue;
    if (p.position[i].z < 18) {
      ++nearCount;
      if (p.level[i] == 0) ++nearFine;
    } else if (p.position[i].z > 44) {
      ++farCount;
      if (p.level[i] >= 1) ++farCoarse;
    }
  }
  ASSERT_GT(nearCount, 100u);
  ASSERT_GT(farCount, 100u);
  EXPECT_GT(nearFine, nearCount * 95 / 100);
  EXPECT_GT(farCoarse, farCount * 95 / 100);
  ASSERT_EQ(stats.levelSamples.size(), 3u);
  EXPECT_GT(stats.levelSamples[0], 0u);
  EXPECT_GT(stats.levelSamples[1] + stats.levelSamples[2], 0u);
  EXPECT_GT(stats.wantedSamples, p.size() * 95 / 100);
  // With the level of detail off, one level everywhere.
  rules.volume.lodPixelError = 0;
  system.setRules(rules);
  stats = system.step(1.0f / 60, view);
  EXPECT_EQ(stats.levelSamples[1], 0u);
  EXPECT_EQ(stats.levelSamples[2], 0u);
}

// The budget goes where the view shows most detail: under a budget of a few bricks, it refines
// from the coarsest level down, nearest first, so the particles sampling finer levels are the
// nearer ones (level 1 before the coarsest; level 0, where a brick of it fits, nearest), the
// budget holds every step,
// and once the camera stays the bricks stop changing.
TEST_F(VolumeParticlesTest, UnderTheBudgetTheNearestBricksKeepTheirLevel) {
  const auto reader = store::StoreReader::open(storePath());
  BrickCache probe(*reader, std::uint64_t{1} << 30, "ball.kvs");
  const std::uint64_t budget = 7 * probe.brickBytes();  // the pinned brick and six more
  BrickCache cache(*reader, budget, "ball.kvs");
  RuleSet rules = allRules();
  rules.volume.level = -1;
  VolumeParticleSystem system(cache, rules, 4000, 9, VolumeParticleSystem::Io::kSync);
  const StepView view{{31.5f, 31.5f, -5}, 1000};  // wants level 0 everywhere
  for (int s = 0; s < 10; ++s) {
    system.step(1.0f / 60, view);
    ASSERT_LE(cache.statistics().residentBytes, budget);
  }
  const std::uint64_t loads = cache.statistics().loads;
  VolumeStepStatistics stats;
  for (int s = 0; s < 20; ++s) stats = system.step(1.0f / 60, view);
  const VolumeParticles& p = system.particles();
  std::array<double, 3> depth{};
  std::array<std::size_t, 3> count{};
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.level[i] < 0 || p.level[i] > 2) continue;
    depth[static_cast<std::size_t>(p.level[i])] += p.position[i].z;
    ++count[static_cast<std::size_t>(p.level[i])];
  }
  ASSERT_GT(count[1], 100u);
  ASSERT_GT(count[2], 100u);
  if (count[0] > 20) {
    EXPECT_LT(depth[0] / count[0], depth[1] / count[1]);
  }
  EXPECT_LT(depth[1] / count[1] + 5, depth[2] / count[2]);
  EXPECT_LT(stats.wantedSamples, p.size());  // the budget could not give everyone level 0
  // The assignment fits the budget: little is read once the camera stays (particles still
  // move between bricks at the edges of what is kept).
  EXPECT_LT(cache.statistics().loads - loads, 20u);
}

// Issue 15, rebirth that always finds a place: seen through a transfer function opaque only in
// a band of values one level-0 voxel thick, sampled at level 1 (where the band is half a voxel
// thick), the births that find no opaque place stay below 0.05 % of the particles a step.
TEST_F(VolumeParticlesTest, RebirthFindsAPlaceOnAThinBand) {
  const auto reader = store::StoreReader::open(storePath());
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
  RuleSet rules = allRules();
  rules.volume.level = 1;
  constexpr std::size_t kCount = 4000;
  float value = 0, gradient = 0;
  {
    const VolumeParticleSystem probe(cache, rules, kCount, 5, VolumeParticleSystem::Io::kSync);
    std::vector<float> targets(probe.particles().target.begin(), probe.particles().target.end());
    std::nth_element(targets.begin(), targets.begin() + static_cast<std::ptrdiff_t>(kCount / 2),
                     targets.end());
    value = targets[kCount / 2];
    gradient = probe.medianGradient();
  }
  auto band = std::make_shared<TransferFunction>();
  const double half = 0.5 * gradient;  // half a voxel of level 0 either side (spacing 1)
  band->opacity = {{0, 0}, {value - half, 0}, {value, 1}, {value + half, 0}, {70000, 0}};
  cache.setTransferFunction(band);
  VolumeParticleSystem system(cache, rules, kCount, 5, VolumeParticleSystem::Io::kAsync);
  std::size_t births = 0, lost = 0;
  constexpr int kSteps = 120;
  for (int s = 0; s < kSteps; ++s) {
    const VolumeStepStatistics stats = system.step(1.0f / 60);
    births += stats.births;
    lost += stats.lostBirths;
  }
  EXPECT_GT(births, kCount / 10) << "hardly any rebirth: the test measured nothing";
  EXPECT_LT(static_cast<double>(lost) / kSteps, 0.0005 * kCount)
      << lost << " of " << births << " births lost over " << kSteps << " steps";
}

// §3.4, "reborn where sparse": each birth takes the first of its candidates whose grid cell is
// sparser than the mean (VolumeParticleSystem::cellDensity), so born particles' densities (the
// kernel sum where they are placed) are lower against the step's mean than those of births
// placed by the seeder alone (one candidate), which lands them where the opacity draws
// particles anyway. Measured on the ball, short lives: 1.03 against 1.16 times the mean, the
// same 1.03 as with each candidate's kernel sum (which made the births' phase 1.5 times as long
// on the 512³ torus: benchmarks/README.md).
TEST_F(VolumeParticlesTest, BirthsLandWhereTheSurfaceIsSparse) {
  const auto reader = store::StoreReader::open(storePath());
  double ratio[2] = {0, 0};
  for (int candidates : {1, 8}) {
    BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
    RuleSet rules = allRules();
    rules.density.candidates = candidates;
    rules.density.minAge = 0.25f;  // short lives: many births to measure
    rules.density.fadeTime = 0.05f;
    rules.density.deathFactor = 1.25f;
    VolumeParticleSystem system(cache, rules, 3000, 7, VolumeParticleSystem::Io::kSync);
    const VolumeParticles& p = system.particles();
    double born = 0, everyone = 0;
    std::size_t births = 0;
    for (int s = 0; s < 240; ++s) {
      system.step(1.0f / 60);
      if (s < 60) continue;  // the first lives' densities settle
      double all = 0, newborn = 0;
      std::size_t count = 0;
      for (std::size_t i = 0; i < p.size(); ++i) {
        all += p.density[i];
        if (p.age[i] == 0 && p.level[i] >= 0) {
          newborn += p.density[i];
          ++count;
        }
      }
      if (count == 0) continue;
      born += newborn / static_cast<double>(count);
      everyone += all / static_cast<double>(p.size());
      births += count;
    }
    ASSERT_GT(births, 500u) << "hardly any rebirth: the test measured nothing";
    ratio[candidates == 8] = born / everyone;
  }
  EXPECT_GT(ratio[0], 1.0) << "one candidate: births where the particles gather";
  EXPECT_LT(ratio[1], 0.95 * ratio[0]) << "sparsest of 8: " << ratio[1] << ", one: " << ratio[0];
}

// Issue 15, no seam between levels: where a particle crosses from a region sampled at level 0
// into one at level 1 (or back), the isosurface its pull keeps it to moves by at most one voxel
// of the finer level. For particles seeded on the ball's surfaces, the point the pull converges
// to (surfacePull at full strength, repeated) on each level, from the same start.
TEST_F(VolumeParticlesTest, TheIsosurfaceKeptMovesLessThanAFineVoxelBetweenLevels) {
  const auto reader = store::StoreReader::open(storePath());
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
  RuleSet rules = allRules();
  rules.volume.level = 0;
  VolumeParticleSystem system(cache, rules, 1000, 4, VolumeParticleSystem::Io::kSync);
  const VolumeParticles& p = system.particles();
  VolumeSampler sampler(cache);
  auto converged = [&](Vec3f start, float target, int level) {
    Vec3f x = start;
    for (int k = 0; k < 12; ++k) {
      const VolumeSample s = sampler.sampleLoaded({x.x, x.y, x.z}, level);
      x = x + surfacePull(s.scalar, s.gradient, target, 1, 1e-6f);
    }
    return x;
  };
  std::vector<float> jumps;
  for (std::size_t i = 0; i < p.size(); i += 3) {
    if (p.level[i] != 0 || !(p.opacity[i] > 0)) continue;
    const Vec3f fine = converged(p.position[i], p.target[i], 0);
    const Vec3f coarse = converged(p.position[i], p.target[i], 1);
    jumps.push_back(length(fine - coarse));
  }
  ASSERT_GT(jumps.size(), 200u);
  std::sort(jumps.begin(), jumps.end());
  EXPECT_LE(jumps.back(), 1.0f) << "level 0's voxel is 1 wide; measured 0.63 at most, 0.31 median";
  EXPECT_LT(jumps[jumps.size() / 2], 0.5f);
}

// A 360-pixel square view along +z through the ball's centre, from `eyeZ`.
StepView viewOfTheBallAlongZ(float eyeZ, float tanHalfFov) {
  StepView view;
  view.eye = {31.5f, 31.5f, eyeZ};
  view.forward = {0, 0, 1};
  view.up = {0, 1, 0};
  view.tanHalfFov = tanHalfFov;
  view.aspect = 1;
  view.focalPixels = 360 / (2 * view.tanHalfFov);
  return view;
}

// A camera close to the ball's front, whose frustum holds a few per cent of its surface.
StepView closeUpOfTheBallsFront() {
  return viewOfTheBallAlongZ(-5, 0.15f);
}

// Issue 15, particles where they are seen: a camera close to the ball's front, whose frustum
// holds a few per cent of its surface. With the view's weight, particles off screen die and are
// reborn in view, so the count in view grows several times over what world-area density
// leaves there, and the rebirths land in view.
TEST_F(VolumeParticlesTest, ParticlesGatherWhereTheCameraLooks) {
  const auto reader = store::StoreReader::open(storePath());
  const StepView view = closeUpOfTheBallsFront();
  auto inView = [&](const VolumeParticles& p, float margin) {
    std::size_t count = 0;
    for (std::size_t i = 0; i < p.size(); ++i)
      if (p.level[i] >= 0 && view.sees(p.position[i], margin)) ++count;
    return count;
  };
  std::size_t seen[2] = {0, 0};
  for (int weighted = 0; weighted < 2; ++weighted) {
    BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
    RuleSet rules = allRules();
    rules.volume.viewWeight = weighted ? 1.0f : 0.0f;
    VolumeParticleSystem system(cache, rules, 3000, 11, VolumeParticleSystem::Io::kSync);
    const std::size_t before = inView(system.particles(), 0);
    std::size_t births = 0, birthsInView = 0;
    for (int s = 0; s < 180; ++s) {
      const VolumeStepStatistics stats = system.step(1.0f / 60, view);
      births += stats.births;
      birthsInView += stats.birthsInView;
    }
    seen[weighted] = inView(system.particles(), 0);
    if (!weighted) {
      EXPECT_LT(seen[0], 2 * before + 50);  // world-area density: about as many as at the start
      EXPECT_EQ(birthsInView, 0u);          // (not counted without the view's weight)
      continue;
    }
    // Born in view (the frustum widened by a tenth); they move out of it again as they flow.
    ASSERT_GT(births, 300u);
    EXPECT_GT(birthsInView, births * 9 / 10);
  }
  EXPECT_GT(seen[1], 3 * seen[0]) << seen[0] << " in view unweighted, " << seen[1] << " weighted";
}

// The neighbourhood keeps the size its radius means (neighborRadius mean spacings, where a
// uniform density reads 1) after the first view crowds the particles on screen: the seeding
// puts up to four times as many there (measured: a mean of 5.8), and the next three steps set
// the spacing h from the density they measure (0.71, then 0.98). Moving h halfway every 64 steps
// took seconds, with several times the neighbours to sum meanwhile.
TEST_F(VolumeParticlesTest, TheSpacingFollowsTheFirstViewsCrowd) {
  const auto reader = store::StoreReader::open(storePath());
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
  VolumeParticleSystem system(cache, allRules(), 3000, 11, VolumeParticleSystem::Io::kSync);
  const StepView view = closeUpOfTheBallsFront();
  const VolumeParticles& p = system.particles();
  auto meanDensity = [&] {
    double sum = 0;
    for (float d : p.density) sum += d;
    return sum / static_cast<double>(p.size());
  };
  const float before = system.spacing();
  std::vector<double> means;
  for (int s = 0; s < 6; ++s) {
    system.step(1.0f / 60, view);
    means.push_back(meanDensity());
  }
  // Step 0 seeds (its densities measured before); step 1 measures the crowd; then the new h.
  EXPECT_GT(means[1], 1.8) << "the view crowded nothing: the test measured nothing";
  EXPECT_LT(system.spacing(), 0.8f * before);
  for (int s = 3; s < 6; ++s) {
    EXPECT_GT(means[static_cast<std::size_t>(s)], 0.6) << "step " << s;
    EXPECT_LT(means[static_cast<std::size_t>(s)], 1.4) << "step " << s;
  }
}

// Issue 15, zooming in: from a view of the whole ball (its disc about an eighth of the 360-pixel
// square screen) to one whose screen its surface fills, in the same run. Per world area the
// close view keeps the few particles its part of the surface holds (measured: 451 of 3000 on
// the near side in its frustum); with the view's weight zooming in concentrates the budget on
// what fills the screen (1526, half the budget), so the particles per screen pixel fall by
// half as much (the budget caps them: the far view's density over the whole close screen
// would take eight times the particles).
TEST_F(VolumeParticlesTest, ZoomingInConcentratesTheBudgetOnWhatFillsTheScreen) {
  const auto reader = store::StoreReader::open(storePath());
  const StepView far = viewOfTheBallAlongZ(-150, 0.3f), near = viewOfTheBallAlongZ(-5, 0.3f);
  // Pixels the ball covers: its disc where it is smaller than the screen, else the screen.
  const float radius = 0.3f * 64, centreDepth = 31.5f;
  auto covered = [&](const StepView& view) {
    const float depth = centreDepth - view.eye.z;
    const float disc = radius / depth * view.focalPixels;
    return std::min(3.14159265f * disc * disc, 360.0f * 360.0f);
  };
  double perPixel[2][2] = {}, inView[2][2] = {};  // [weighted][near]
  for (int weighted = 0; weighted < 2; ++weighted) {
    BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
    RuleSet rules = allRules();
    rules.volume.viewWeight = weighted ? 1.0f : 0.0f;
    VolumeParticleSystem system(cache, rules, 3000, 5, VolumeParticleSystem::Io::kSync);
    for (int close = 0; close < 2; ++close) {
      const StepView& view = close ? near : far;
      std::size_t sum = 0;
      for (int s = 0; s < 240; ++s) {
        system.step(1.0f / 60, view);
        if (s < 180) continue;
        // On the near side (the far side shows through where no near particle is in front).
        const VolumeParticles& p = system.particles();
        for (std::size_t i = 0; i < p.size(); ++i)
          sum += p.level[i] >= 0 && p.position[i].z < centreDepth && view.sees(p.position[i]);
      }
      inView[weighted][close] = static_cast<double>(sum) / 60;
      perPixel[weighted][close] = inView[weighted][close] / covered(view);
    }
  }
  RecordProperty("in_view", "per world area " + std::to_string(inView[0][0]) + " far, " +
                                std::to_string(inView[0][1]) + " near; per screen area " +
                                std::to_string(inView[1][0]) + " far, " +
                                std::to_string(inView[1][1]) + " near");
  const double zoomedWorld = perPixel[0][1] / perPixel[0][0];
  const double zoomedScreen = perPixel[1][1] / perPixel[1][0];
  EXPECT_LT(zoomedWorld, 0.1) << "per world area the density on screen falls";
  EXPECT_GT(zoomedScreen, 1.5 * zoomedWorld);
  EXPECT_GT(inView[1][1], 0.4 * 3000) << "the close view holds a large share of the budget";
  EXPECT_GT(inView[1][1], 2.5 * inView[0][1])
      << inView[0][1] << " in the close view per world area";
}

// Issue 15, seeding weighted by the view: the first step a view sees places particles it does
// not show again on screen, before any frame shows them. In the close-up a few per cent of the
// ball's surface is in view, and per world area as few of the particles are (about 270 of 3000
// in view, 390 in the frustum widened by its margin of a tenth). With the view's weight the
// first step moves up to four times the latter onto the screen, every one of them inside the
// widened frustum, and in the first frames the count in view is already near what the
// lifetimes keep there later (measured: at least 593 in the first 10 steps and 467 in the first
// second, against a later mean of 748; without the seeding it started at the 270 and took a
// second to rise; with every particle moved on screen the crowd spread off it and fell to 221).
TEST_F(VolumeParticlesTest, TheFirstViewSeedsWhereItLooks) {
  const auto reader = store::StoreReader::open(storePath());
  const StepView view = closeUpOfTheBallsFront();
  constexpr std::size_t kParticles = 3000;
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
  RuleSet rules = allRules();
  rules.volume.viewWeight = 1;
  VolumeParticleSystem system(cache, rules, kParticles, 11, VolumeParticleSystem::Io::kSync);
  const VolumeParticles& p = system.particles();
  std::size_t framed = 0;
  for (const Vec3f& position : p.position) framed += view.sees(position, 0.1f);
  std::vector<std::uint32_t> generations(kParticles);  // by id
  for (std::size_t i = 0; i < p.size(); ++i) generations[p.id[i]] = p.generation[i];
  const VolumeStepStatistics first = system.step(1.0f / 60, view);
  EXPECT_LT(framed, kParticles / 5);
  EXPECT_GT(first.seededForView, 2 * framed);
  EXPECT_LT(first.seededForView, kParticles * 9 / 10) << "the view holds fewer than all";
  std::size_t moved = 0, movedOutside = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.generation[i] == generations[p.id[i]]) continue;
    ++moved;
    movedOutside += !view.sees(p.position[i], 0.1f);
  }
  EXPECT_EQ(moved, first.seededForView);
  EXPECT_EQ(movedOutside, 0u) << "of " << moved << " placed for the view";
  std::size_t firstFrames = kParticles, firstSecond = kParticles, later = 0, seededLater = 0;
  for (int s = 1; s < 180; ++s) {
    const VolumeStepStatistics stats = system.step(1.0f / 60, view);
    seededLater += stats.seededForView;
    if (s < 10) firstFrames = std::min(firstFrames, stats.visibleParticles);
    if (s < 60) firstSecond = std::min(firstSecond, stats.visibleParticles);
    if (s >= 120) later += stats.visibleParticles;
  }
  const double steady = static_cast<double>(later) / 60;
  RecordProperty("in_view", "first frames at least " + std::to_string(firstFrames) +
                                ", first second at least " + std::to_string(firstSecond) +
                                ", later mean " + std::to_string(steady));
  EXPECT_EQ(seededLater, 0u) << "placed once: later the lifetimes place them";
  EXPECT_GT(static_cast<double>(firstFrames), 0.7 * steady)
      << firstFrames << " in view in the first frames, " << steady << " later";
  EXPECT_GT(static_cast<double>(firstSecond), 0.5 * steady)
      << firstSecond << " in view in the first second, " << steady << " later";
}

// The close-up after a view of the ball's back: most particles, off screen now, retire within
// the first second, and then the particles born in their place, together, must not retire
// together again. With one age for every life the waves came back every minimum age and fade
// (measured without the view's seeding, which a first view of the front now does: 2015 of the
// 3000 at once, the count in view swinging from 418 to 1339, mean 715); with an age of its own
// per life, 108 at most and 647 to 787, mean 723.
TEST_F(VolumeParticlesTest, RetirementsOffScreenDoNotComeInWaves) {
  const auto reader = store::StoreReader::open(storePath());
  const StepView view = closeUpOfTheBallsFront();
  StepView back = view;
  back.eye.z = 68;
  back.forward = {0, 0, -1};
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
  RuleSet rules = allRules();
  rules.volume.viewWeight = 1;
  constexpr std::size_t kParticles = 3000;
  VolumeParticleSystem system(cache, rules, kParticles, 11, VolumeParticleSystem::Io::kSync);
  for (int s = 0; s < 30; ++s) system.step(1.0f / 60, back);
  std::size_t firstRetired = 0, laterWave = 0;
  std::vector<std::size_t> inView;
  for (int s = 0; s < 240; ++s) {
    const VolumeStepStatistics stats = system.step(1.0f / 60, view);
    if (s < 60)
      firstRetired += stats.offViewDeaths;
    else
      laterWave = std::max(laterWave, stats.offViewDeaths);
    if (s >= 90) inView.push_back(stats.visibleParticles);
  }
  EXPECT_GT(firstRetired, kParticles / 2) << "the first second retires most of what is unseen";
  EXPECT_LT(laterWave, kParticles / 20);
  const auto [low, high] = std::minmax_element(inView.begin(), inView.end());
  RecordProperty("later_wave", std::to_string(laterWave));
  RecordProperty("in_view", std::to_string(*low) + " to " + std::to_string(*high) + ", mean " +
                                std::to_string(std::accumulate(inView.begin(), inView.end(), 0.0) /
                                               static_cast<double>(inView.size())));
  EXPECT_GT(*low, 0u);
  EXPECT_LT(static_cast<double>(*high - *low), 0.25 * static_cast<double>(*high))
      << *low << " to " << *high << " in view";
}

// Issue 15, particles where they are seen: the whole ball in view, from -z. Per world area the
// far hemisphere, hidden behind the near one, holds nearly half the particles; with the view's
// weight its particles are retired and reborn in front (measured: 8 % left, after 8 s), and
// the back face weight (a tenth, the default) takes most of the rest (0.6 %), while the
// silhouette keeps its share (11 % per world area, 15-16 % with the view). The facing is
// measured with the ball's own normal, whatever side the system learnt to be the front.
TEST_F(VolumeParticlesTest, BackFacesLoseTheirParticlesAndSilhouettesKeepTheirs) {
  const auto reader = store::StoreReader::open(storePath());
  const store::LevelGeometry& level = reader->metadata().levels[0];
  Vec3f centre;
  for (int a = 0; a < 3; ++a)
    centre[a] = static_cast<float>(level.origin[a] +
                                   0.5 * level.spacing[a] * static_cast<double>(level.dims[a] - 1));
  StepView view;
  view.eye = centre + Vec3f{0, 0, -150};
  view.forward = {0, 0, 1};
  view.up = {0, 1, 0};
  view.tanHalfFov = 0.3f;
  view.aspect = 1;
  view.focalPixels = 360 / (2 * view.tanHalfFov);
  struct Shares {
    double back = 0, silhouette = 0;
  };
  auto sharesOf = [&](const VolumeParticles& p) {
    std::size_t back = 0, silhouette = 0, counted = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {
      if (p.level[i] < 0 || p.deathAge[i] >= 0) continue;
      const Vec3f outward = normalize(p.position[i] - centre);
      const float facing = dot(outward, normalize(view.eye - p.position[i]));
      ++counted;
      back += facing < -0.2f;
      silhouette += std::abs(facing) < 0.1f;
    }
    return Shares{
        static_cast<double>(back) / static_cast<double>(std::max<std::size_t>(counted, 1)),
        static_cast<double>(silhouette) / static_cast<double>(std::max<std::size_t>(counted, 1))};
  };
  // Without the view's weight (density per world area); with it, hidden particles reborn in
  // front but no back face weight; with both (the defaults).
  Shares shares[3];
  for (int run = 0; run < 3; ++run) {
    BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs");
    RuleSet rules = allRules();
    rules.volume.viewWeight = run == 0 ? 0.0f : 1.0f;
    rules.volume.backFaceWeight = run == 2 ? 0.1f : 1.0f;
    VolumeParticleSystem system(cache, rules, 3000, 11, VolumeParticleSystem::Io::kSync);
    for (int s = 0; s < 480; ++s) system.step(1.0f / 60, view);
    shares[run] = sharesOf(system.particles());
  }
  EXPECT_GT(shares[0].back, 0.3) << "per world area the far hemisphere keeps its share";
  EXPECT_LT(shares[1].back, 0.25 * shares[0].back)
      << shares[0].back << " on the far hemisphere per world area, " << shares[1].back
      << " with the view's weight";
  EXPECT_LT(shares[2].back, 0.5 * shares[1].back)
      << shares[1].back << " without the back face weight, " << shares[2].back << " with";
  for (int run = 1; run < 3; ++run)
    EXPECT_GT(shares[run].silhouette, 0.8 * shares[0].silhouette)
        << shares[0].silhouette << " at the silhouette per world area, " << shares[run].silhouette
        << " in run " << run;
}

TEST_F(VolumeParticlesTest, TheAutomaticLevelIsTheFinestWhoseBricksFitHalfTheBudget) {
  const auto reader = store::StoreReader::open(storePath());
  BrickCache large(*reader, std::uint64_t{1} << 30, "ball.kvs");
  EXPECT_EQ(VolumeParticleSystem::autoLevel(large), 0);
  const std::uint64_t fine = large.storedBricks(0).size() * large.brickBytes();
  const std::uint64_t middle = large.storedBricks(1).size() * large.brickBytes();
  ASSERT_GT(fine, 2 * middle);
  BrickCache small(*reader, 2 * middle, "ball.kvs");
  EXPECT_EQ(VolumeParticleSystem::autoLevel(small), 1);
  BrickCache tiny(*reader, large.brickBytes(), "ball.kvs");
  EXPECT_EQ(VolumeParticleSystem::autoLevel(tiny), 2);
}

}  // namespace
}  // namespace kinvis
