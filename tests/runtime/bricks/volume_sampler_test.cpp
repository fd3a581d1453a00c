// Sampling a store through the brick cache equals sampling the same bricks held in memory
// (within float rounding: the sampler weights the stored values), even when the budget evicts
// bricks constantly; a sampler that may not wait falls back to a coarser level and switches to the
// fine one once its brick has arrived.
#include "runtime/bricks/volume_sampler.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <tuple>
#include <type_traits>
#include <vector>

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
bool same(const VolumeSample& a, const VolumeSample& b) {
  return same(a.scalar, b.scalar) && same(a.gradient, b.gradient) && same(a.k1, b.k1) &&
         same(a.k2, b.k2) && same(a.direction, b.direction) && same(a.opacity, b.opacity) &&
         a.level == b.level && a.empty == b.empty;
}

// Equal within float rounding: the sampler sums the eight corners' stored values with their
// trilinear weights, the reference interpolates the decoded floats along x, y, then z; both
// round a few times at the corners' magnitude (`scale`), never more.
constexpr float kRounding = 4e-6f;
bool near(float got, float expected, float scale) {
  return std::abs(got - expected) <= kRounding * scale;
}
bool near(Vec3f got, Vec3f expected, Vec3f scale) {
  return near(got.x, expected.x, scale.x) && near(got.y, expected.y, scale.y) &&
         near(got.z, expected.z, scale.z);
}
bool near(const VolumeSample& got, const VolumeSample& expected, const VolumeSample& scale) {
  return near(got.scalar, expected.scalar, scale.scalar) &&
         near(got.gradient, expected.gradient, scale.gradient) &&
         near(got.k1, expected.k1, scale.k1) && near(got.k2, expected.k2, scale.k2) &&
         near(got.direction, expected.direction, scale.direction) &&
         near(got.opacity, expected.opacity, scale.opacity);
}

// The reference: level 0's bricks decoded into memory, sampled with STORE.md's recipe written
// out here on its own (voxel coordinate, brick, cell, trilinear along x, then y, then z).
struct InMemoryLevel {
  const store::StoreMetadata* meta;
  std::map<std::uint64_t, BrickFields> bricks;
  int index = 0;

  // Null when the position's brick is empty; fills `out` otherwise, and `scale` with the same
  // blend of the corners' magnitudes.
  bool sample(Vec3d world, VolumeSample& out, VolumeSample& scale) const {
    const store::LevelGeometry& level = meta->levels[static_cast<std::size_t>(index)];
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
    // The same of the corners' magnitudes: what float rounding is relative to.
    auto magnitudes = [](const auto& values) {
      using T = std::decay_t<decltype(values[0])>;
      std::vector<T> result(values.size());
      for (std::size_t k = 0; k < values.size(); ++k) {
        if constexpr (std::is_same_v<T, float>)
          result[k] = std::abs(values[k]);
        else
          result[k] = T{std::abs(values[k].x), std::abs(values[k].y), std::abs(values[k].z)};
      }
      return result;
    };
    scale.scalar = blend(magnitudes(f.scalar));
    scale.gradient = blend(magnitudes(f.gradient));
    scale.k1 = blend(magnitudes(f.k1));
    scale.k2 = blend(magnitudes(f.k2));
    scale.direction = blend(magnitudes(f.direction));
    scale.opacity = blend(magnitudes(f.opacity));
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
    VolumeSample expected, scale;
    const bool stored = memory.sample(p, expected, scale);
    const VolumeSample got = sampler.sampleLoaded(p, 0);
    ASSERT_EQ(got.level, 0);
    ASSERT_EQ(got.empty, !stored) << "sample " << i;
    if (!stored) {
      ++empties;
      continue;
    }
    ASSERT_TRUE(near(got, expected, scale)) << "sample " << i;
    ++compared;
  }
  EXPECT_GT(compared, 1000);
  EXPECT_GT(empties, 100);
  EXPECT_GT(cache.statistics().evictions, 500u);  // the budget really evicts
  EXPECT_LE(cache.statistics().peakResidentBytes, 3 * probe.brickBytes());
}

// Issue 16: the step's batch sampler against the reference at every level, on positions
// anywhere and on positions within half a voxel of a brick's border (where a cell's corners
// are a brick's last samples), equal to the reference within rounding and to the sampler's
// single samples bit for bit, with F16C and without.
TEST_F(VolumeSamplerTest, TheBatchSamplerEqualsTheReferenceAcrossBrickBordersAtEveryLevel) {
  const auto reader = StoreReader::open(storePath());
  const store::StoreMetadata& meta = reader->metadata();
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs", 1);
  VolumeSampler sampler(cache);
  CounterRandom random(23, 0, 0);
  const int b = meta.brickSize;
  for (int level = 0; level < static_cast<int>(meta.levels.size()); ++level) {
    const store::LevelGeometry& geometry = meta.levels[static_cast<std::size_t>(level)];
    InMemoryLevel memory{&meta, {}, level};
    for (const store::BrickRecord& r : reader->readIndex(level, 0, reader->indexRows(level)))
      ASSERT_EQ(reader->readBrick(level, r, memory.bricks[r.key]), store::ChunkStatus::kOk);
    std::vector<std::shared_ptr<const store::PackedBrick>> held;
    std::vector<const store::PackedBrick*> fields;
    std::vector<BrickCell> cells;
    std::vector<VolumeSample> expected, scales;
    int nearBorders = 0;
    for (int i = 0; i < 3000; ++i) {
      Vec3d p = randomInside(geometry, random);
      const int axis = static_cast<int>(random.uniform() * 3) % 3;
      if (i % 2 == 1) {
        // Within half a voxel of a border between bricks along a random axis.
        const std::int64_t borders = geometry.bricks[axis] - 1;
        if (borders > 0) {
          const auto k =
              1 +
              static_cast<std::int64_t>(random.uniform() * static_cast<float>(borders)) % borders;
          const double v = static_cast<double>(k * (b - 1)) + (random.uniform() - 0.5);
          p[axis] = geometry.origin[axis] + geometry.spacing[axis] * v;
          ++nearBorders;
        }
      }
      VolumeSample reference, scale;
      if (!memory.sample(p, reference, scale)) continue;
      const auto cell = locateInLevel(geometry, b, p, false);
      ASSERT_TRUE(cell.has_value());
      auto brick = cache.get(level, cell->brick);
      ASSERT_NE(brick, nullptr);
      fields.push_back(brick.get());
      held.push_back(std::move(brick));
      cells.push_back(*cell);
      expected.push_back(reference);
      scales.push_back(scale);
    }
    ASSERT_GT(fields.size(), 100u) << "level " << level;
    if (geometry.bricks.x * geometry.bricks.y * geometry.bricks.z > 1) {
      EXPECT_GT(nearBorders, 300) << "level " << level;
    }
    std::vector<VolumeSample> batch(fields.size()), portable(fields.size());
    sampleBricks(fields, cells, b, nullptr, batch);
    sampleBricksWithoutF16c(fields, cells, b, nullptr, portable);
    for (std::size_t k = 0; k < fields.size(); ++k) {
      ASSERT_TRUE(near(batch[k], expected[k], scales[k])) << "level " << level << " sample " << k;
      ASSERT_TRUE(same(batch[k], portable[k])) << "level " << level << " sample " << k;
      ASSERT_TRUE(same(batch[k], sampleBrick(*fields[k], b, cells[k])))
          << "level " << level << " sample " << k;
    }
  }
}

// Issue 16: the float brick keys a step computes for every particle at every level are
// locateInLevel's, on positions anywhere, a hair from brick borders and the domain's edges, and
// outside (NaN too), clamped and not, on levels far from the origin where float rounding is
// coarse; one at a time (keyOf) and many at once (keysOf, in blocks that do not divide them).
TEST(BrickKeyLocator, GivesLocateInLevelsBrickEverywhere) {
  struct Case {
    store::LevelGeometry level;
    int brickSize;
  };
  std::vector<Case> cases;
  for (const auto& [dims, spacing, origin, b] :
       {std::tuple{Index3{64, 64, 64}, Vec3d{1, 1, 1}, Vec3d{0, 0, 0}, 16},
        std::tuple{Index3{2560, 2560, 2048}, Vec3d{0.37, 0.37, 0.5}, Vec3d{-311.3, 7.5, 12000}, 64},
        std::tuple{Index3{33, 1000, 5}, Vec3d{3, 0.01, 1e3}, Vec3d{1e4, -1e4, 0.25}, 8}}) {
    store::LevelGeometry level;
    level.dims = dims;
    level.spacing = spacing;
    level.origin = origin;
    level.bricks = store::bricksForDims(dims, b);
    cases.push_back({level, b});
  }
  CounterRandom random(5, 0, 0);
  std::vector<Vec3f> positions(1);
  for (const Case& c : cases) {
    const BrickKeyLocator locator(c.level, c.brickSize);
    const double stride = c.brickSize - 1;
    std::vector<Vec3f> all;
    std::vector<std::uint64_t> expectedKeys[2];
    for (int i = 0; i < 200000; ++i) {
      Vec3d v;  // voxel coordinates, then world
      for (int a = 0; a < 3; ++a) {
        const double last = static_cast<double>(c.level.dims[a] - 1);
        switch (i % 4) {
          case 0:  // anywhere, and a little outside
            v[a] = (random.uniform() * 1.2 - 0.1) * last;
            break;
          case 1: {  // within a few float ulps of a brick border
            const auto k = static_cast<double>(static_cast<std::int64_t>(
                random.uniform() * static_cast<float>(c.level.bricks[a])));
            v[a] = k * stride + (random.uniform() - 0.5) * 1e-3;
            break;
          }
          case 2:  // at the domain's edges
            v[a] = (random.uniform() < 0.5 ? 0.0 : last) + (random.uniform() - 0.5) * 1e-3;
            break;
          default:
            v[a] = random.uniform() * last;
        }
      }
      // Kept in an array, as particles' positions are (GCC 12 at -O2 otherwise passed a
      // coordinate's double to locateInLevel, unrounded, and the float to keyOf).
      positions[0] = {static_cast<float>(c.level.origin.x + c.level.spacing.x * v.x),
                      static_cast<float>(c.level.origin.y + c.level.spacing.y * v.y),
                      static_cast<float>(c.level.origin.z + c.level.spacing.z * v.z)};
      asm volatile("" : : "r"(positions.data()) : "memory");
      const Vec3f world = positions[0];
      for (const bool clamp : {false, true}) {
        const auto cell = locateInLevel(c.level, c.brickSize, {world.x, world.y, world.z}, clamp);
        const std::uint64_t expected =
            cell ? store::brickKey(cell->brick, c.level.bricks) : kNoBrickKey;
        ASSERT_EQ(locator.keyOf(world, clamp), expected)
            << "case dims " << c.level.dims.x << " sample " << i << " clamp " << clamp << " at "
            << world;
        expectedKeys[clamp].push_back(expected);
      }
      all.push_back(world);
    }
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (const Vec3f odd : {Vec3f{nan, 0, 0}, Vec3f{0, nan, 0}, Vec3f{1e30f, 1e30f, 1e30f},
                            Vec3f{-1e30f, 0, 0}, Vec3f{0, 0, -1e30f}}) {
      all.push_back(odd);
      for (const bool clamp : {false, true}) {
        const auto cell = locateInLevel(c.level, c.brickSize, {odd.x, odd.y, odd.z}, clamp);
        expectedKeys[clamp].push_back(cell ? store::brickKey(cell->brick, c.level.bricks)
                                           : kNoBrickKey);
      }
    }
    std::vector<std::uint64_t> keys(all.size());
    for (const bool clamp : {false, true}) {
      locator.keysOf(all, clamp, keys);
      for (std::size_t i = 0; i < all.size(); ++i)
        ASSERT_EQ(keys[i], expectedKeys[clamp][i]) << "case dims " << c.level.dims.x << " keysOf "
                                                   << i << " clamp " << clamp << " at " << all[i];
    }
  }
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
