// The neighbour grid returns exactly the particles a brute-force search finds.
#include "runtime/particles/neighbor_grid.h"

#include <algorithm>
#include <vector>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include "base/random.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

struct GridCase {
  const char* name;
  std::size_t count;
  float extent;
  float radius;
  bool collisionFree;  // the numbering the case is meant to exercise
};

class NeighborGridTest : public ::testing::TestWithParam<GridCase> {};

// Queries at the first `queries` points (and at points just outside the box) find exactly
// the points a brute-force search finds.
void expectMatchesBruteForce(const NeighborGrid& grid, const std::vector<Vec3f>& points,
                             float radius, std::size_t queries) {
  std::vector<Vec3f> at(points.begin(), points.begin() + static_cast<std::ptrdiff_t>(
                                                             std::min(queries, points.size())));
  for (std::size_t q = 0; q < std::min<std::size_t>(at.size(), 20); ++q)
    at.push_back(points[q] * 1.02f + Vec3f{radius, -radius, 0.5f * radius});
  for (std::size_t q = 0; q < at.size(); ++q) {
    std::vector<std::uint32_t> found, expected;
    grid.forEachNeighbor(at[q], [&](std::uint32_t j, Vec3f offset, float d2) {
      found.push_back(j);
      EXPECT_FLOAT_EQ(d2, dot(offset, offset));
    });
    for (std::uint32_t j = 0; j < points.size(); ++j) {
      const Vec3f d = at[q] - points[j];
      if (dot(d, d) <= radius * radius) expected.push_back(j);
    }
    std::sort(found.begin(), found.end());
    ASSERT_EQ(found, expected) << "query " << q;
  }
}

TEST_P(NeighborGridTest, MatchesBruteForce) {
  const GridCase c = GetParam();
  CounterRandom random(11, c.count, 0);
  std::vector<Vec3f> points(c.count);
  for (Vec3f& p : points)
    p = {random.uniform(-c.extent, c.extent), random.uniform(-c.extent, c.extent),
         random.uniform(-c.extent, c.extent)};
  NeighborGrid grid;
  grid.build(points, c.radius);
  EXPECT_EQ(grid.collisionFree(), c.collisionFree);
  expectMatchesBruteForce(grid, points, c.radius, 300);
}

// Points on a sphere, as particles on a surface, with neighbourhoods that cross the grid's
// 16³-cell bricks on every axis. At a radius of one spacing the occupied bricks hold too many
// cells per point for the dense numbering: the bucket table (two buckets per point) wraps
// several times, putting far-away cells into shared buckets. At 2.5 spacings (the particle
// system's default) every cell has a bucket of its own.
TEST(NeighborGrid, MatchesBruteForceOnASurfaceAcrossBricksInBothNumberings) {
  const std::vector<Vec3f> points = testing::pointsOnUnitSphere(60000, 3);
  for (const auto& [radius, collisionFree] : {std::pair{0.0135f, false}, std::pair{0.036f, true}}) {
    SCOPED_TRACE(radius);
    NeighborGrid grid;
    grid.build(points, radius);
    EXPECT_EQ(grid.collisionFree(), collisionFree);
    EXPECT_GT(grid.occupiedBricks(), 20u);
    expectMatchesBruteForce(grid, points, radius, 400);
  }
}

TEST(NeighborGrid, OrderIsTheSameOnAnyThreadCountAndCellsHoldAscendingSlots) {
  // Enough points for the parallel counting sort to split into as many parts as threads.
  const std::vector<Vec3f> points = testing::pointsOnUnitSphere(330000, 5);
  const float radius = 0.008f;
  auto orderOn = [&](int threads) {
    NeighborGrid grid;
    tbb::task_arena(threads).execute([&] { grid.build(points, radius); });
    std::vector<std::uint32_t> order(grid.size());
    for (std::uint32_t k = 0; k < order.size(); ++k) order[k] = grid.particleAt(k);
    for (std::uint32_t k = 1; k < order.size(); ++k) {
      if (grid.sortedCell(k) == grid.sortedCell(k - 1)) {
        EXPECT_LT(order[k - 1], order[k]) << "entry " << k;
      }
    }
    return order;
  };
  const std::vector<std::uint32_t> one = orderOn(1);
  EXPECT_EQ(orderOn(2), one);
  EXPECT_EQ(orderOn(5), one);
  std::vector<std::uint32_t> sorted = one;
  std::sort(sorted.begin(), sorted.end());
  for (std::uint32_t i = 0; i < sorted.size(); ++i) ASSERT_EQ(sorted[i], i);  // a permutation
}

TEST(NeighborGrid, RenumberingAfterMovingPointsIntoGridOrderKeepsQueriesExact) {
  const std::vector<Vec3f> points = testing::pointsOnUnitSphere(30000, 7);
  const float radius = 0.025f;
  NeighborGrid grid;
  grid.build(points, radius);
  std::vector<Vec3f> moved(points.size());
  for (std::uint32_t k = 0; k < moved.size(); ++k) moved[k] = points[grid.particleAt(k)];
  grid.renumberInGridOrder();
  // The same grid a rebuild from the moved points gives.
  NeighborGrid rebuilt;
  rebuilt.build(moved, radius);
  for (std::uint32_t k = 0; k < moved.size(); ++k) {
    ASSERT_EQ(grid.particleAt(k), rebuilt.particleAt(k)) << "entry " << k;
    ASSERT_EQ(grid.sortedCell(k), rebuilt.sortedCell(k)) << "entry " << k;
  }
  for (std::uint32_t k = 0; k < moved.size(); ++k) ASSERT_EQ(grid.particleAt(k), k);
  expectMatchesBruteForce(grid, moved, radius, 300);
}

const GridCase kGridCases[] = {
    {"Sparse", 500, 10, 0.7f, false},
    {"Dense", 4000, 1, 0.15f, true},
    {"NegativeAndTinyRadius", 3000, 0.01f, 0.0004f, false},
    {"RadiusLargerThanData", 200, 1, 5, false},
    // About 12³ cells in a table of 256 buckets: cells one apart in z share buckets, so a row's
    // buckets also hold entries of the rows above and below it, which must not be counted
    // twice.
    {"NeighbourCellsShareBuckets", 100, 1, 0.18f, false},
};
INSTANTIATE_TEST_SUITE_P(Cases, NeighborGridTest, ::testing::ValuesIn(kGridCases),
                         testing::NameOfCase());

}  // namespace
}  // namespace kinvis
