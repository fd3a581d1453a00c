// Sampling a store through the brick cache equals sampling the same bricks held in memory,
// exactly, even when the budget evicts bricks constantly; a sampler that may not wait falls
// back to a coarser level and switches to the fine one once its brick has arrived.
#include "runtime/bricks/volume_sampler.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>
#include <memory>
#include <string>

#include "base/random.h"
#include "formats/store.h"
#include "runtime/bricks/brick_cache.h"
#include "tests/support/ball_store.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

using store::BrickFields;
using store::StoreReader;

using VolumeSamplerTest = testing::BallStoreSuite;

bool same(float a, float b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}
bool same(Vec3f a, Vec3f b) {
  return same(a.x, b.x) && same(a.y, b.y) && same(a.z, b.z);
}

// The reference: level 0's bricks decoded into memory, sampled with STORE.md's recipe written
// out here on its own (voxel coordinate, brick, cell, trilinear along x, then y, then z).
struct InMemoryLevel {
  const store::StoreMetadata* meta;
  std::map<std::uint64_t, BrickFields> bricks;

  // Null when the position's brick is empty; fills `out` otherwise.
  bool sample(Vec3d world, VolumeSample& out) const {
    const store::LevelGeometry& level = meta->levels[0];
    const int b = meta->brickSize, s = b - 1;
    Index3 brick;
    int i0[3];
    float t[3];
    for (int a = 0; a < 3; ++a) {
      const double v = (world[a] - level.origin[a]) / level.spacing[a];
      brick[a] =
          std::min<std::int64_t>(static_cast<std::int64_t>(std::floor(v / s)), level.bricks[a] - 1);
      const double local = v - s * static_cast<double>(brick[a]);
      i0[a] = std::min(static_cast<int>(std::floor(local)), b - 2);
      t[a] = static_cast<float>(local - i0[a]);
    }
    const auto it = bricks.find(store::brickKey(brick, level.bricks));
    if (it == bricks.end()) return false;
    const BrickFields& f = it->second;
    auto blend = [&](const auto& values) {
      auto at = [&](int x, int y, int z) {
        return values[static_cast<std::size_t>(i0[0] + x + b * (i0[1] + y + b * (i0[2] + z)))];
      };
      auto mix = [](auto p, auto q, float w) { return p * (1 - w) + q * w; };
      return mix(
          mix(mix(at(0, 0, 0), at(1, 0, 0), t[0]), mix(at(0, 1, 0), at(1, 1, 0), t[0]), t[1]),
          mix(mix(at(0, 0, 1), at(1, 0, 1), t[0]), mix(at(0, 1, 1), at(1, 1, 1), t[0]), t[1]),
          t[2]);
    };
    out.scalar = blend(f.scalar);
    out.gradient = blend(f.gradient);
    out.k1 = blend(f.k1);
    out.k2 = blend(f.k2);
    out.direction = blend(f.direction);
    out.opacity = blend(f.opacity);
    return true;
  }
};

// Random positions inside level 0's domain.
Vec3d randomInside(const store::LevelGeometry& level, CounterRandom& random) {
  Vec3d p;
  for (int a = 0; a < 3; ++a)
    p[a] = level.origin[a] + level.spacing[a] * static_cast<double>(random.uniform()) *
                                 static_cast<double>(level.dims[a] - 1);
  return p;
}

TEST_F(VolumeSamplerTest, LevelZeroThroughAnEvictingCacheEqualsTheBricksInMemory) {
  const auto reader = StoreReader::open(storePath());
  const store::StoreMetadata& meta = reader->metadata();
  InMemoryLevel memory{&meta, {}};
  for (const store::BrickRecord& r : reader->readIndex(0, 0, reader->indexRows(0)))
    ASSERT_EQ(reader->readBrick(0, r, memory.bricks[r.key]), store::ChunkStatus::kOk);
  BrickCache probe(*reader, std::uint64_t{1} << 30, "ball.kvs", 1);
  BrickCache cache(*reader, 3 * probe.brickBytes(), "ball.kvs", 1);  // pinned + 2 bricks
  VolumeSampler sampler(cache);
  CounterRandom random(17, 0, 0);
  int compared = 0, empties = 0;
  for (int i = 0; i < 4000; ++i) {
    const Vec3d p = randomInside(meta.levels[0], random);
    VolumeSample expected;
    const bool stored = memory.sample(p, expected);
    const VolumeSample got = sampler.sampleLoaded(p, 0);
    ASSERT_EQ(got.level, 0);
    ASSERT_EQ(got.empty, !stored) << "sample " << i;
    if (!stored) {
      ++empties;
      continue;
    }
    ASSERT_TRUE(same(got.scalar, expected.scalar) && same(got.gradient, expected.gradient) &&
                same(got.k1, expected.k1) && same(got.k2, expected.k2) &&
                same(got.direction, expected.direction) && same(got.opacity, expected.opacity))
        << "sample " << i;
    ++compared;
  }
  EXPECT_GT(compared, 1000);
  EXPECT_GT(empties, 100);
  EXPECT_GT(cache.statistics().evictions, 500u);  // the budget really evicts
  EXPECT_LE(cache.statistics().peakResidentBytes, 3 * probe.brickBytes());
}

TEST_F(VolumeSamplerTest, FallsBackToACoarserLevelUntilTheFineBrickArrives) {
  const auto reader = StoreReader::open(storePath());
  const store::StoreMetadata& meta = reader->metadata();
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs", 2);
  VolumeSampler sampler(cache);
  // The ball's surface at the centre's height: a stored brick at every level.
  const store::LevelGeometry& level0 = meta.levels[0];
  Vec3d centre;
  for (int a = 0; a < 3; ++a)
    centre[a] =
        level0.origin[a] + level0.spacing[a] * 0.5 * static_cast<double>(level0.dims[a] - 1);
  const Vec3d p =
      centre + Vec3d{0.3 * level0.spacing.x * static_cast<double>(level0.dims.x - 1), 0.5, 0.25};
  const VolumeSample first = sampler.sample(p, 0);
  ASSERT_FALSE(first.empty);
  EXPECT_EQ(first.level, static_cast<int>(meta.levels.size()) - 1);  // only the pinned level
  cache.waitForLoads();  // the level-0 brick was requested
  const VolumeSample second = sampler.sample(p, 0);
  EXPECT_EQ(second.level, 0);
  const VolumeSample loaded = sampler.sampleLoaded(p, 0);
  EXPECT_TRUE(same(second.scalar, loaded.scalar) && same(second.gradient, loaded.gradient));
  // Outside the volume there is nothing to sample.
  EXPECT_EQ(sampler.sample(centre + Vec3d{1e6, 0, 0}, 0).level, -1);
  EXPECT_EQ(sampler.sampleLoaded(centre + Vec3d{0, -1e6, 0}, 0).level, -1);
}

}  // namespace
}  // namespace kinvis
