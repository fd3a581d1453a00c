// Seeds land where the volume is opaque, with density proportional to opacity: per brick,
// the share of seeds matches the share of the opacity's exact integral, and no seed lands in
// an empty brick or at zero opacity.
#include "runtime/bricks/volume_seeder.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <memory>
#include <vector>

#include "base/random.h"
#include "formats/store.h"
#include "runtime/bricks/brick_cache.h"
#include "runtime/bricks/volume_sampler.h"
#include "tests/support/ball_store.h"

namespace kinvis {
namespace {

using VolumeSeederTest = testing::BallStoreSuite;

// The integral of the trilinear opacity over a brick's domain in voxel units: per cell of
// the domain, the mean of its eight corners (exact for a trilinear function).
double opacityIntegral(const store::PackedBrick& f, int b, const Index3& cells) {
  double sum = 0;
  for (std::int64_t z = 0; z < cells.z; ++z)
    for (std::int64_t y = 0; y < cells.y; ++y)
      for (std::int64_t x = 0; x < cells.x; ++x) {
        double corners = 0;
        for (int dz = 0; dz < 2; ++dz)
          for (int dy = 0; dy < 2; ++dy)
            for (int dx = 0; dx < 2; ++dx)
              corners +=
                  f.opacityAt(static_cast<std::size_t>((x + dx) + b * ((y + dy) + b * (z + dz))));
        sum += corners / 8;
      }
  return sum;
}

// The opacity's integral over level 0's brick `brick`, read from `cache`.
double brickOpacityIntegral(BrickCache& cache, const store::LevelGeometry& level, int b,
                            Index3 brick) {
  const int s = b - 1;
  Index3 cells;
  for (int a = 0; a < 3; ++a)
    cells[a] = std::max<std::int64_t>(
        std::min<std::int64_t>(s * brick[a] + s, level.dims[a] - 1) - s * brick[a], 0);
  const auto fields = cache.get(0, brick);
  return fields ? opacityIntegral(*fields, b, cells) : -1;
}

TEST_F(VolumeSeederTest, SeedsFollowTheOpacityAndNeverLandInEmptySpace) {
  const auto reader = store::StoreReader::open(storePath());
  const store::StoreMetadata& meta = reader->metadata();
  const store::LevelGeometry& level = meta.levels[0];
  const int b = meta.brickSize;
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs", 1);
  VolumeSampler sampler(cache);
  VolumeSeeder seeder(cache, 0);
  ASSERT_FALSE(seeder.empty());

  // Expected share of each brick: its opacity integral over the total.
  std::map<std::uint64_t, double> expected;
  double total = 0;
  for (const store::BrickRecord& r : cache.storedBricks(0)) {
    const double integral =
        brickOpacityIntegral(cache, level, b, store::brickFromKey(r.key, level.bricks));
    ASSERT_GE(integral, 0) << "brick " << r.key << " not read";
    expected[r.key] = integral;
    total += integral;
  }
  ASSERT_GT(total, 0);

  const int draws = 20000;
  // Issue 15: once the bricks are held resident, their envelopes exact to blocks of cells
  // take over (a second pass); the density must not change.
  for (const bool envelopes : {false, true}) {
    SCOPED_TRACE(envelopes ? "envelopes" : "bounds");
    if (envelopes) {
      seeder.holdResident();  // (two calls: at most kEnvelopesPerHold each)
      seeder.release();
      seeder.holdResident();
    }
    std::map<std::uint64_t, int> observed;
    for (int i = 0; i < draws; ++i) {
      CounterRandom random(3, 0, static_cast<std::uint64_t>(i));
      const auto p = seeder.draw(random, !envelopes);
      ASSERT_TRUE(p.has_value()) << "draw " << i;
      const VolumeSample at = sampler.sampleLoaded(*p, 0);
      ASSERT_EQ(at.level, 0) << "draw " << i << " outside the volume";
      ASSERT_FALSE(at.empty) << "draw " << i << " in an empty brick";
      ASSERT_GT(at.opacity, 0) << "draw " << i;
      const auto cell = locateInLevel(level, b, *p, false);
      ASSERT_TRUE(cell.has_value());
      ++observed[store::brickKey(cell->brick, level.bricks)];
      // The same counter gives the same position.
      CounterRandom again(3, 0, static_cast<std::uint64_t>(i));
      ASSERT_EQ(seeder.draw(again, !envelopes), p);
    }
    // Total variation distance between the seeds' and the opacity's distributions over bricks.
    // Sampling noise alone gives about 0.02 with this many draws and bricks.
    double distance = 0;
    for (const auto& [key, integral] : expected) {
      const auto it = observed.find(key);
      const double share = it == observed.end() ? 0.0 : it->second / static_cast<double>(draws);
      distance += std::abs(share - integral / total);
    }
    distance /= 2;
    std::printf("seeds vs opacity over %zu bricks: total variation %.4f\n", expected.size(),
                distance);
    EXPECT_LT(distance, 0.05);
  }
  seeder.release();
}

// Issue 16: while held, a candidate brick that is resident is read through the seeder without
// the cache's lock: the cache's own fields, for every resident candidate; nothing for a brick
// that is not resident, not a candidate (no opacity), or once released.
TEST_F(VolumeSeederTest, HeldBricksAreTheCachesResidentOnesWhileHeld) {
  const auto reader = store::StoreReader::open(storePath());
  const store::StoreMetadata& meta = reader->metadata();
  const store::LevelGeometry& level = meta.levels[0];
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs", 1);
  VolumeSeeder seeder(cache, 0);
  const std::vector<store::BrickRecord> stored = cache.storedBricks(0);
  ASSERT_GT(stored.size(), 2u);
  // Half the stored bricks resident.
  for (std::size_t k = 0; k < stored.size(); k += 2)
    ASSERT_NE(cache.get(0, store::brickFromKey(stored[k].key, level.bricks)), nullptr);
  EXPECT_EQ(seeder.held(store::brickFromKey(stored[0].key, level.bricks)), nullptr)
      << "nothing before holdResident";
  seeder.holdResident();
  int residentCandidates = 0;
  for (std::size_t k = 0; k < stored.size(); ++k) {
    const Index3 brick = store::brickFromKey(stored[k].key, level.bricks);
    const auto resident = cache.peek(0, brick);
    const bool candidate = stored[k].opacityMax > 0;
    EXPECT_EQ(seeder.held(brick), candidate && resident ? resident.get() : nullptr) << k;
    residentCandidates += candidate && resident;
  }
  EXPECT_GT(residentCandidates, 0);
  // A brick the index does not hold (empty space).
  int empty = 0;
  for (std::int64_t z = 0; z < level.bricks.z; ++z)
    for (std::int64_t y = 0; y < level.bricks.y; ++y)
      for (std::int64_t x = 0; x < level.bricks.x; ++x)
        if (!cache.stored(0, {x, y, z})) {
          EXPECT_EQ(seeder.held({x, y, z}), nullptr);
          ++empty;
        }
  EXPECT_GT(empty, 0) << "the ball store has empty bricks";
  seeder.release();
  EXPECT_EQ(seeder.held(store::brickFromKey(stored[0].key, level.bricks)), nullptr);
}

// Issue 16: with a third of the bricks resident, drawHeld lands only in those and follows the
// opacity over them, and heldShare() is their share of the opacity's integral; everything
// resident is a share of 1, released 0.
TEST_F(VolumeSeederTest, DrawsAmongTheHeldBricksFollowTheOpacityThereAndTheirShare) {
  const auto reader = store::StoreReader::open(storePath());
  const store::StoreMetadata& meta = reader->metadata();
  const store::LevelGeometry& level = meta.levels[0];
  const int b = meta.brickSize;
  ASSERT_GT(meta.levels.size(), 1u) << "level 0 must not be the pinned coarsest";
  // The opacity's integral per candidate brick, from a cache holding everything.
  std::map<std::uint64_t, double> integral;
  std::uint64_t pinnedBytes = 0, brickBytes = 0;
  {
    BrickCache all(*reader, std::uint64_t{1} << 30, "ball.kvs", 1);
    brickBytes = all.brickBytes();
    pinnedBytes = brickBytes * all.storedBricks(static_cast<int>(meta.levels.size()) - 1).size();
    for (const store::BrickRecord& r : all.storedBricks(0)) {
      if (!(r.opacityMax > 0)) continue;
      integral[r.key] =
          brickOpacityIntegral(all, level, b, store::brickFromKey(r.key, level.bricks));
      ASSERT_GE(integral[r.key], 0) << "brick " << r.key << " not read";
    }
  }
  ASSERT_GT(integral.size(), 6u);
  // A budget of a third of them beside the pinned level: each loaded in turn and held (its
  // envelope computed), so that the last third loaded stays resident.
  const std::size_t third = integral.size() / 3;
  BrickCache cache(*reader, pinnedBytes + brickBytes * third, "ball.kvs", 1);
  VolumeSeeder seeder(cache, 0);
  EXPECT_EQ(seeder.heldShare(), 0) << "nothing held yet";
  for (const auto& [key, ignored] : integral) {
    ASSERT_NE(cache.get(0, store::brickFromKey(key, level.bricks)), nullptr);
    seeder.holdResident();
    seeder.release();
  }
  std::map<std::uint64_t, bool> resident;
  double heldTotal = 0, total = 0;
  for (const auto& [key, value] : integral) {
    resident[key] = cache.peek(0, store::brickFromKey(key, level.bricks)) != nullptr;
    total += value;
    if (resident[key]) heldTotal += value;
  }
  ASSERT_GT(heldTotal, 0);
  ASSERT_LT(heldTotal, total);

  // The held share: their share of the opacity's integral (the envelopes' trapezoid rule is
  // exact for the stored, trilinear opacity).
  seeder.holdResident();
  std::printf("held share %.5f, of the opacity's integral %.5f\n", seeder.heldShare(),
              heldTotal / total);
  EXPECT_NEAR(seeder.heldShare(), heldTotal / total, 1e-4);

  const int draws = 20000;
  std::map<std::uint64_t, int> observed;
  for (int i = 0; i < draws; ++i) {
    CounterRandom random(7, 0, static_cast<std::uint64_t>(i));
    const auto p = seeder.drawHeld(random);
    ASSERT_TRUE(p.has_value()) << "draw " << i;
    const auto cell = locateInLevel(level, b, *p, false);
    ASSERT_TRUE(cell.has_value());
    const std::uint64_t key = store::brickKey(cell->brick, level.bricks);
    ASSERT_TRUE(resident.at(key)) << "draw " << i << " outside the held bricks";
    ++observed[key];
  }
  double distance = 0;
  for (const auto& [key, isResident] : resident) {
    if (!isResident) continue;
    const auto it = observed.find(key);
    const double drawn = it == observed.end() ? 0.0 : it->second / static_cast<double>(draws);
    distance += std::abs(drawn - integral.at(key) / heldTotal);
  }
  distance /= 2;
  std::printf("held draws vs opacity over the held bricks: total variation %.4f\n", distance);
  EXPECT_LT(distance, 0.05);
  seeder.release();
  EXPECT_EQ(seeder.heldShare(), 0);
  CounterRandom random(7, 0, 0);
  EXPECT_FALSE(seeder.drawHeld(random).has_value()) << "released";

  // Everything resident: a share of 1.
  BrickCache roomy(*reader, std::uint64_t{1} << 30, "ball.kvs", 1);
  VolumeSeeder everything(roomy, 0);
  for (const auto& [key, ignored] : integral)
    ASSERT_NE(roomy.get(0, store::brickFromKey(key, level.bricks)), nullptr);
  everything.holdResident();
  EXPECT_DOUBLE_EQ(everything.heldShare(), 1);
  everything.release();
}

}  // namespace
}  // namespace kinvis
