// The vectorised neighbour sums equal the formulas of runtime/neighbor_sums.h evaluated by
// brute force over every pair, in double.
#include "runtime/particles/neighbor_sums.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include "base/random.h"
#include "runtime/particles/neighbor_grid.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

struct Cloud {
  std::vector<Vec3f> position, velocity;
};

// Points on a unit sphere (as particles on a surface) with a cluster of near-duplicates, so
// that some pairs fall under the repulsion's minimum distance.
Cloud cloudOnSphere(std::size_t count) {
  Cloud c;
  c.position = testing::pointsOnUnitSphere(count, 21);
  CounterRandom random(22, count, 0);
  for (std::size_t i = 0; i < count; ++i)
    c.velocity.push_back({random.uniform(-1, 1), random.uniform(-1, 1), random.uniform(-1, 1)});
  for (std::size_t i = 0; i < 20 && i + 20 < count; ++i)
    c.position[i + 20] = c.position[i] + Vec3f{1e-7f, 0, 0};
  return c;
}

struct Expected {
  double flock[3] = {}, flockWeight = 0, repulsion[3] = {}, density = 0;
};

Expected bruteForce(const Cloud& c, std::size_t i, const NeighborSumParams& params) {
  Expected e;
  const double radius = params.radius, h = params.spacing;
  for (std::size_t j = 0; j < c.position.size(); ++j) {
    if (j == i) continue;
    double offset[3], d2 = 0;
    for (int a = 0; a < 3; ++a) {
      offset[a] = static_cast<double>(c.position[i][a]) - c.position[j][a];
      d2 += offset[a] * offset[a];
    }
    if (d2 > radius * radius) continue;
    const double d = std::sqrt(d2);
    const double w = (1 - d / radius) * (1 - d / radius);
    e.flockWeight += w;
    for (int a = 0; a < 3; ++a) e.flock[a] += w * c.velocity[j][a];
    if (d > 1e-3 * h)
      for (int a = 0; a < 3; ++a) e.repulsion[a] += offset[a] / d * (h / d) * (h / d);
    const double kernel = 1 - d2 / (radius * radius);
    e.density += kernel * kernel;
  }
  e.density *= params.densityScale;
  return e;
}

// Checks every `stride`-th particle of `c` against bruteForce; returns how many it checked.
int expectBruteForceSums(const Cloud& c, const NeighborSumParams& params, std::size_t stride) {
  NeighborGrid grid;
  grid.build(c.position, params.radius);
  const std::size_t n = c.position.size();
  std::vector<Vec3f> flock(n), repulsion(n);
  std::vector<float> density(n);
  NeighborSums sums;
  sums.compute(grid, c.velocity, params, {flock, repulsion, density});
  int checked = 0;
  for (std::size_t i = 0; i < n; i += stride) {
    const Expected e = bruteForce(c, i, params);
    EXPECT_NEAR(density[i], e.density, 1e-4 * (1 + e.density)) << "particle " << i;
    double repulsionScale = 1e-4;
    for (int a = 0; a < 3; ++a) repulsionScale += std::abs(e.repulsion[a]);
    for (int a = 0; a < 3; ++a)
      EXPECT_NEAR(repulsion[i][a], e.repulsion[a], 1e-4 * repulsionScale) << "particle " << i;
    if (e.flockWeight > 2e-3) {
      for (int a = 0; a < 3; ++a)
        EXPECT_NEAR(flock[i][a], e.flock[a] / e.flockWeight, 2e-3) << "particle " << i;
    } else if (e.flockWeight < 5e-4) {
      EXPECT_EQ(flock[i], Vec3f{}) << "particle " << i;
    }
    ++checked;
  }
  return checked;
}

TEST(NeighborSums, EqualTheBruteForceSumsInSlotOrder) {
  EXPECT_GT(expectBruteForceSums(cloudOnSphere(20000), {0.04f, 0.0125f, 0.75f}, 37), 500);
}

// Fewer particles than one block of lanes, and counts around it: the candidate copies must
// neither read past the arrays nor count padding.
TEST(NeighborSums, EqualTheBruteForceSumsForTinyCounts) {
  for (std::size_t count : {1, 2, 5, 15, 16, 17, 40}) {
    SCOPED_TRACE(count);
    Cloud c;
    CounterRandom random(8, count, 0);
    for (std::size_t i = 0; i < count; ++i) {
      c.position.push_back({random.uniform(0, 1), random.uniform(0, 1), random.uniform(0, 0.1f)});
      c.velocity.push_back({random.uniform(-1, 1), random.uniform(-1, 1), 0});
    }
    EXPECT_EQ(expectBruteForceSums(c, {0.6f, 0.2f, 1}, 1), static_cast<int>(count));
  }
}

TEST(NeighborSums, AreTheSameToTheBitOnAnyThreadCount) {
  const Cloud c = cloudOnSphere(30000);
  const NeighborSumParams params{0.035f, 0.012f, 1};
  NeighborGrid grid;
  grid.build(c.position, params.radius);
  const std::size_t n = c.position.size();
  auto run = [&](int threads, std::vector<Vec3f>& flock, std::vector<Vec3f>& repulsion,
                 std::vector<float>& density) {
    flock.assign(n, {});
    repulsion.assign(n, {});
    density.assign(n, 0);
    NeighborSums sums;
    tbb::task_arena(threads).execute([&] {
      sums.compute(grid, c.velocity, params, {flock, repulsion, density});
    });
  };
  std::vector<Vec3f> flock1, repulsion1, flock2, repulsion2;
  std::vector<float> density1, density2;
  run(1, flock1, repulsion1, density1);
  run(3, flock2, repulsion2, density2);
  EXPECT_EQ(flock1, flock2);
  EXPECT_EQ(repulsion1, repulsion2);
  EXPECT_EQ(density1, density2);
}

}  // namespace
}  // namespace kinvis
