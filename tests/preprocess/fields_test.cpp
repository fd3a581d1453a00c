// Curvature from gradient and Hessian, smoothing and downsampling, on cases with known answers.
#include "preprocess/fields.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "preprocess/downsample.h"

namespace kinvis {
namespace {

// Gradient and Hessian of f(x) = phi(|x - c|) at x, for phi(r) = -r (a bright ball).
void ballDerivatives(Vec3f q, Vec3f& g, float h[6]) {
  const float r = length(q);
  const Vec3f n = q / r;
  g = -1.0f * n;
  // H = -(I - n n^T) / r
  h[0] = -(1 - n.x * n.x) / r;
  h[1] = -(1 - n.y * n.y) / r;
  h[2] = -(1 - n.z * n.z) / r;
  h[3] = n.x * n.y / r;
  h[4] = n.x * n.z / r;
  h[5] = n.y * n.z / r;
}

TEST(IsosurfaceCurvature, BallIsUmbilicWithCurvatureOneOverRadius) {
  const FieldParams params;
  for (const Vec3f q : {Vec3f{5, 0, 0}, Vec3f{0, -3, 4}, Vec3f{1, 2, 2}, Vec3f{-7, 1, 0.5}}) {
    Vec3f g;
    float h[6];
    ballDerivatives(q, g, h);
    const CurvatureSample sample = isosurfaceCurvature(g, h, 1.0, 1e-9, params);
    EXPECT_NEAR(sample.k1, 1.0 / length(q), 1e-6);
    EXPECT_NEAR(sample.k2, 1.0 / length(q), 1e-6);
    EXPECT_EQ(sample.direction1, (Vec3f{0, 0, 0})) << "umbilic: direction must be undefined";
  }
}

TEST(IsosurfaceCurvature, CylinderFirstDirectionIsCircumferential) {
  // f = -sqrt(x^2 + y^2): level sets are cylinders about z.
  const FieldParams params;
  for (const Vec3f q : {Vec3f{4, 0, 1}, Vec3f{3, 4, -2}, Vec3f{-1, 2, 0}}) {
    const float rho = std::hypot(q.x, q.y);
    const Vec3f n{q.x / rho, q.y / rho, 0};
    const Vec3f g = -1.0f * n;
    const float h[6] = {-(1 - n.x * n.x) / rho, -(1 - n.y * n.y) / rho, 0, n.x * n.y / rho, 0, 0};
    const CurvatureSample sample = isosurfaceCurvature(g, h, 1.0, 1e-9, params);
    EXPECT_NEAR(sample.k1, 1.0 / rho, 1e-6);
    EXPECT_NEAR(sample.k2, 0.0, 1e-6);
    const Vec3f around{-n.y, n.x, 0};
    EXPECT_NEAR(std::abs(dot(sample.direction1, around)), 1.0, 1e-5);
  }
}

TEST(IsosurfaceCurvature, SaddleHasOppositeCurvaturesAndLargerMagnitudeFirst) {
  // f = z - (a x^2 - b y^2)/2 at the origin: normal -z... g = (0,0,1), H = diag(-a, b, 0).
  const FieldParams params;
  const float a = 0.5f, b = 0.2f;
  const float h[6] = {-a, b, 0, 0, 0, 0};
  const CurvatureSample sample = isosurfaceCurvature(Vec3f{0, 0, 1}, h, 1.0, 1e-9, params);
  // n = -g = -z; G = -P H P / |g| = diag(a, -b): k1 = a (x direction), k2 = -b.
  EXPECT_NEAR(sample.k1, a, 1e-6);
  EXPECT_NEAR(sample.k2, -b, 1e-6);
  EXPECT_NEAR(std::abs(sample.direction1.x), 1.0, 1e-6);
  // Swap magnitudes: first direction follows the larger |k|.
  const float swapped[6] = {-b, a, 0, 0, 0, 0};
  const CurvatureSample other = isosurfaceCurvature(Vec3f{0, 0, 1}, swapped, 1.0, 1e-9, params);
  EXPECT_NEAR(other.k1, -a, 1e-6);
  EXPECT_NEAR(std::abs(other.direction1.y), 1.0, 1e-6);
}

TEST(IsosurfaceCurvature, VanishingGradientAndFlatSurfacesAreFlagged) {
  const FieldParams params;
  const float h[6] = {1, 2, 3, 0, 0, 0};
  const CurvatureSample tiny = isosurfaceCurvature(Vec3f{1e-12f, 0, 0}, h, 1.0, 1e-6, params);
  EXPECT_EQ(tiny.k1, 0.0f);
  EXPECT_EQ(tiny.direction1, (Vec3f{0, 0, 0}));
  const float flat[6] = {0, 0, 0, 0, 0, 0};
  const CurvatureSample plane = isosurfaceCurvature(Vec3f{0, 0, 1}, flat, 1.0, 1e-6, params);
  EXPECT_EQ(plane.direction1, (Vec3f{0, 0, 0}));
}

ScalarRegion regionOf(const std::vector<float>& values, Index3 dims) {
  return ScalarRegion{{0, 0, 0}, dims, values};
}

TEST(SmoothRegion, KeepsLinearFunctionsInsideAndConstantsEverywhere) {
  const Index3 dims{9, 7, 5};
  std::vector<float> linear, constant(static_cast<std::size_t>(dims.volume()), 3.5f);
  for (std::int64_t z = 0; z < dims.z; ++z)
    for (std::int64_t y = 0; y < dims.y; ++y)
      for (std::int64_t x = 0; x < dims.x; ++x) linear.push_back(float(2 * x - 3 * y + z));
  std::vector<float> smoothed(linear.size());
  smoothRegion(regionOf(linear, dims), smoothed);
  const ScalarRegion result = regionOf(smoothed, dims);
  for (std::int64_t z = 1; z < dims.z - 1; ++z)
    for (std::int64_t y = 1; y < dims.y - 1; ++y)
      for (std::int64_t x = 1; x < dims.x - 1; ++x)
        EXPECT_FLOAT_EQ(result.at(x, y, z), float(2 * x - 3 * y + z));
  smoothRegion(regionOf(constant, dims), smoothed);
  for (float value : smoothed) EXPECT_FLOAT_EQ(value, 3.5f);
}

TEST(SmoothRegion, AttenuatesTheNyquistFrequencyCompletely) {
  const Index3 dims{8, 3, 3};
  std::vector<float> checker;
  for (std::int64_t z = 0; z < dims.z; ++z)
    for (std::int64_t y = 0; y < dims.y; ++y)
      for (std::int64_t x = 0; x < dims.x; ++x) checker.push_back(x % 2 ? 1.0f : -1.0f);
  std::vector<float> smoothed(checker.size());
  smoothRegion(regionOf(checker, dims), smoothed);
  const ScalarRegion result = regionOf(smoothed, dims);
  for (std::int64_t x = 1; x < dims.x - 1; ++x) EXPECT_NEAR(result.at(x, 1, 1), 0.0f, 1e-6);
}

TEST(Downsample, ReproducesLinearRampsAtTheCoarseSampleCentres) {
  const Index3 fine{16, 12, 10};
  std::vector<float> ramp;
  for (std::int64_t z = 0; z < fine.z; ++z)
    for (std::int64_t y = 0; y < fine.y; ++y)
      for (std::int64_t x = 0; x < fine.x; ++x) ramp.push_back(float(x + 2 * y - z));
  const Index3 begin{1, 1, 1}, count{6, 4, 3};  // away from the clamped border
  std::vector<float> coarse(static_cast<std::size_t>(count.volume()));
  downsampleBox(regionOf(ramp, fine), fine, begin, count, coarse);
  std::size_t i = 0;
  for (std::int64_t z = 0; z < count.z; ++z)
    for (std::int64_t y = 0; y < count.y; ++y)
      for (std::int64_t x = 0; x < count.x; ++x, ++i) {
        // Coarse voxel J sits at fine coordinate 2J + 1/2.
        const double fx = 2.0 * (begin.x + x) + 0.5, fy = 2.0 * (begin.y + y) + 0.5,
                     fz = 2.0 * (begin.z + z) + 0.5;
        EXPECT_NEAR(coarse[i], fx + 2 * fy - fz, 1e-4);
      }
}

// Preprocessing smooths and differentiates each brick in a box cut from its tile, with a halo of
// kDerivativeHalo voxels, and only at the brick's voxels; that must give the whole region's
// values to the bit, or stores would depend on how the volume was cut up.
TEST(ComputeDerivatives, BoxesWithAHaloMatchTheWholeRegionBitForBit) {
  const Index3 dims{41, 14, 13};  // the level, and the whole region
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> value(0.0f, 100.0f);
  std::vector<float> raw(static_cast<std::size_t>(dims.volume()));
  for (float& v : raw) v = value(rng);
  const Vec3d spacing{1.0, 0.5, 2.0};
  std::vector<float> smoothed(raw.size());
  smoothRegion(regionOf(raw, dims), smoothed);
  DerivativeRegion whole;
  computeDerivatives(regionOf(smoothed, dims), dims, spacing, {{0, 0, 0}, dims}, whole);

  const VoxelBox boxes[] = {{{0, 0, 0}, {9, 14, 13}},    // at the level's start
                            {{15, 4, 3}, {23, 9, 10}},   // inside: halo on every side
                            {{35, 9, 0}, {41, 14, 6}}};  // at its end
  const int h = kDerivativeHalo;
  for (const VoxelBox& needed : boxes) {
    SCOPED_TRACE(::testing::Message() << needed.begin << " to " << needed.end);
    Index3 begin, count;
    for (int axis = 0; axis < 3; ++axis) {
      begin[axis] = std::max<std::int64_t>(0, needed.begin[axis] - h);
      count[axis] = std::min(dims[axis], needed.end[axis] + h) - begin[axis];
    }
    std::vector<float> boxRaw;
    for (std::int64_t z = begin.z; z < begin.z + count.z; ++z)
      for (std::int64_t y = begin.y; y < begin.y + count.y; ++y)
        for (std::int64_t x = begin.x; x < begin.x + count.x; ++x)
          boxRaw.push_back(raw[static_cast<std::size_t>((z * dims.y + y) * dims.x + x)]);
    std::vector<float> boxSmoothed(boxRaw.size());
    smoothRegion({begin, count, boxRaw}, boxSmoothed);
    DerivativeRegion box;
    computeDerivatives({begin, count, boxSmoothed}, dims, spacing, needed, box);
    for (std::size_t c = 0; c < 9; ++c)
      for (std::int64_t z = needed.begin.z; z < needed.end.z; ++z)
        for (std::int64_t y = needed.begin.y; y < needed.end.y; ++y)
          for (std::int64_t x = needed.begin.x; x < needed.end.x; ++x)
            ASSERT_EQ(std::bit_cast<std::uint32_t>(box.component[c][box.indexOf(x, y, z)]),
                      std::bit_cast<std::uint32_t>(whole.component[c][whole.indexOf(x, y, z)]))
                << "component " << c << " at " << Index3{x, y, z};
  }
}

// The spec's formula (formats/STORE.md, "Levels") summed directly, in its order: the two-pass
// downsampleBox must give these floats to the bit, or every coarse brick's checksum changes.
float directDownsample(const ScalarRegion& fine, Index3 fineDims, Index3 coarse) {
  constexpr float w[4] = {1.0f / 8, 3.0f / 8, 3.0f / 8, 1.0f / 8};
  auto clampTo = [](std::int64_t v, std::int64_t n) {
    return std::clamp<std::int64_t>(v, 0, n - 1);
  };
  float sum = 0;
  for (int c = 0; c < 4; ++c)
    for (int b = 0; b < 4; ++b) {
      float row = 0;
      for (int a = 0; a < 4; ++a)
        row += w[a] * fine.at(clampTo(2 * coarse.x - 1 + a, fineDims.x),
                              clampTo(2 * coarse.y - 1 + b, fineDims.y),
                              clampTo(2 * coarse.z - 1 + c, fineDims.z));
      sum += w[b] * w[c] * row;
    }
  return sum;
}

struct DownsampleCase {
  const char* name;
  Index3 fine, begin, count;
};
const DownsampleCase kDownsampleCases[] = {
    {"whole odd volume", {17, 11, 9}, {0, 0, 0}, {9, 6, 5}},
    {"whole even volume", {16, 12, 10}, {0, 0, 0}, {8, 6, 5}},
    {"inner box", {40, 13, 12}, {3, 2, 1}, {13, 3, 4}},
    {"far corner", {23, 9, 7}, {5, 2, 1}, {7, 3, 3}},
    {"thin volume", {2, 1, 3}, {0, 0, 0}, {1, 1, 2}},
};

TEST(Downsample, MatchesTheDirectSumBitForBit) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> value(-1000.0f, 1000.0f);
  for (const DownsampleCase& c : kDownsampleCases) {
    SCOPED_TRACE(c.name);
    std::vector<float> values(static_cast<std::size_t>(c.fine.volume()));
    for (float& v : values) v = value(rng);
    const ScalarRegion fine = regionOf(values, c.fine);
    std::vector<float> coarse(static_cast<std::size_t>(c.count.volume()));
    downsampleBox(fine, c.fine, c.begin, c.count, coarse);
    std::size_t i = 0;
    for (std::int64_t z = 0; z < c.count.z; ++z)
      for (std::int64_t y = 0; y < c.count.y; ++y)
        for (std::int64_t x = 0; x < c.count.x; ++x, ++i) {
          const Index3 at{c.begin.x + x, c.begin.y + y, c.begin.z + z};
          EXPECT_EQ(std::bit_cast<std::uint32_t>(coarse[i]),
                    std::bit_cast<std::uint32_t>(directDownsample(fine, c.fine, at)))
              << "coarse voxel " << at;
        }
  }
}

}  // namespace
}  // namespace kinvis
