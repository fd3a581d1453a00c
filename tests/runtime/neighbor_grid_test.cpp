// The neighbour grid returns exactly the particles a brute-force search finds.
#include "runtime/neighbor_grid.h"

#include <algorithm>
#include <vector>

#include <gtest/gtest.h>

#include "base/random.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

struct GridCase {
  const char* name;
  std::size_t count;
  float extent;
  float radius;
};

class NeighborGridTest : public ::testing::TestWithParam<GridCase> {};

TEST_P(NeighborGridTest, MatchesBruteForce) {
  const GridCase c = GetParam();
  CounterRandom random(11, c.count, 0);
  std::vector<Vec3f> points(c.count);
  for (Vec3f& p : points)
    p = {random.uniform(-c.extent, c.extent), random.uniform(-c.extent, c.extent),
         random.uniform(-c.extent, c.extent)};
  NeighborGrid grid;
  grid.build(points, c.radius);
  for (std::size_t q = 0; q < std::min<std::size_t>(c.count, 300); ++q) {
    std::vector<std::uint32_t> found, expected;
    grid.forEachNeighbor(points[q], [&](std::uint32_t j, Vec3f offset, float d2) {
      found.push_back(j);
      EXPECT_FLOAT_EQ(d2, dot(offset, offset));
    });
    for (std::uint32_t j = 0; j < c.count; ++j) {
      const Vec3f d = points[q] - points[j];
      if (dot(d, d) <= c.radius * c.radius) expected.push_back(j);
    }
    std::sort(found.begin(), found.end());
    ASSERT_EQ(found, expected) << "query " << q;
  }
}

const GridCase kGridCases[] = {
    {"Sparse", 500, 10, 0.7f},
    {"Dense", 4000, 1, 0.15f},
    {"NegativeAndTinyRadius", 3000, 0.01f, 0.0004f},
    {"RadiusLargerThanData", 200, 1, 5},
};
INSTANTIATE_TEST_SUITE_P(Cases, NeighborGridTest, ::testing::ValuesIn(kGridCases),
                         testing::NameOfCase());

}  // namespace
}  // namespace kinvis
