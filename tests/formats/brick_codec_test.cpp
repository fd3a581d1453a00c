// Brick encoding (formats/STORE.md, "Encodings"): every field round-trips within exactly the
// error bound the specification states, the index record describes the chunks, and damaged
// chunks are reported instead of decoded.
#include "formats/brick_codec.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "formats/store.h"

namespace kinvis::store {
namespace {

// A store with one level that is exactly one brick, so the codec sees the same metadata it
// sees in a real store.
StoreMetadata oneBrickStore(int brickSize, ScalarType scalarType, double curvatureLength = 1.0,
                            int version = kFormatVersion) {
  StoreMetadata meta;
  meta.formatVersion = version;
  meta.source.dims = {brickSize, brickSize, brickSize};
  meta.source.type = scalarType;
  meta.scalarType = scalarType;
  meta.brickSize = brickSize;
  LevelGeometry level;
  level.dims = meta.source.dims;
  level.spacing = {curvatureLength, curvatureLength * 2, curvatureLength * 3};
  level.bricks = {1, 1, 1};
  level.curvatureLength = curvatureLength;
  meta.levels = {level};
  return meta;
}

std::size_t samplesOf(const StoreMetadata& meta) {
  return static_cast<std::size_t>(meta.brickSize) * meta.brickSize * meta.brickSize;
}

// Fields with every component drawn at random; the ranges are chosen per test.
BrickFields zeroFields(std::size_t count) {
  BrickFields fields;
  fields.scalar.assign(count, 0.0f);
  fields.gradient.assign(count, Vec3f{0, 0, 0});
  fields.k1.assign(count, 0.0f);
  fields.k2.assign(count, 0.0f);
  fields.direction.assign(count, Vec3f{0, 0, 0});
  fields.opacity.assign(count, 0.0f);
  return fields;
}

Vec3f randomUnit(std::mt19937& rng) {
  std::normal_distribution<float> normal;
  for (;;) {
    const Vec3f v{normal(rng), normal(rng), normal(rng)};
    if (length(v) > 1e-3f) return normalize(v);
  }
}

// Encodes and decodes every field; fails the test if any field does not decode.
BrickFields roundTrip(const BrickFields& fields, const StoreMetadata& meta,
                      EncodedBrick* out = nullptr) {
  const EncodedBrick encoded = encodeBrick(fields, {0, 0, 0}, meta, 0);
  BrickFields decoded;
  for (Field field : kAllFields)
    EXPECT_EQ(decodeField(field, encoded.chunks[static_cast<int>(field)], encoded.record, meta, 0,
                          decoded),
              ChunkStatus::kOk)
        << fieldName(field);
  if (out) *out = encoded;
  return decoded;
}

// --- scalar -------------------------------------------------------------------------------

struct ScalarCase {
  const char* name;
  ScalarType type;
  double lowest, highest;  // the stored type's range
};
// Readable names in ctest and failure messages.
void PrintTo(const ScalarCase& c, std::ostream* out) {
  *out << c.name;
}
const ScalarCase kScalarCases[] = {
    {"u8", ScalarType::kU8, 0, 255},        {"i8", ScalarType::kI8, -128, 127},
    {"u16", ScalarType::kU16, 0, 65535},    {"i16", ScalarType::kI16, -32768, 32767},
    {"f32", ScalarType::kF32, -1e30, 1e30},
};

class BrickCodecScalar : public ::testing::TestWithParam<ScalarCase> {};

// STORE.md, float scalars from version 2: uint16 over the brick's range [low, high], within
// (high - low) (1/131070 + 2^-20) + 2^-22 max(|low|, |high|) (float32 arithmetic).
double floatScalarBound(double low, double high) {
  return (high - low) * (1.0 / 131070 + std::ldexp(1.0, -20)) +
         std::ldexp(1.0, -22) * std::max(std::abs(low), std::abs(high));
}

// STORE.md: integer types keep integer values exactly and round others to nearest, clamped to
// the type's range; f32 keeps every float in version 1, and comes within floatScalarBound from
// version 2.
TEST_P(BrickCodecScalar, RoundTripsWithinTheStatedBound) {
  for (int version : {1, 2}) {
    SCOPED_TRACE(version);
    const ScalarCase& c = GetParam();
    const StoreMetadata meta = oneBrickStore(8, c.type, 1.0, version);
    const std::size_t count = samplesOf(meta);
    BrickFields fields = zeroFields(count);
    std::mt19937 rng(7);
    const bool integral = c.type != ScalarType::kF32;
    std::uniform_real_distribution<double> anywhere(integral ? c.lowest : -1e6,
                                                    integral ? c.highest : 1e6);
    for (std::size_t i = 0; i < count; ++i) {
      double value = anywhere(rng);
      if (integral && i % 2 == 0) value = std::round(value);  // half exact integers
      fields.scalar[i] = static_cast<float>(value);
    }
    // The type's end points themselves, and the values next to a tie.
    fields.scalar[1] = static_cast<float>(c.lowest);
    fields.scalar[3] = static_cast<float>(c.highest);
    const BrickFields decoded = roundTrip(fields, meta);
    ASSERT_EQ(decoded.scalar.size(), count);
    const auto [low, high] = std::minmax_element(fields.scalar.begin(), fields.scalar.end());
    const double bound = floatScalarBound(*low, *high);
    double worst = 0;
    for (std::size_t i = 0; i < count; ++i) {
      const float original = fields.scalar[i];
      if (!integral && version == 1) {
        ASSERT_EQ(decoded.scalar[i], original) << i;
      } else if (!integral) {
        worst = std::max(worst, std::abs(double(decoded.scalar[i]) - original));
        ASSERT_LE(std::abs(double(decoded.scalar[i]) - original), bound) << i << ": " << original;
        ASSERT_GE(decoded.scalar[i], *low);
        ASSERT_LE(decoded.scalar[i], *high + (*high - *low) * 0x1p-20 + 0x1p-22 * std::abs(*high));
      } else if (original == std::round(original)) {
        ASSERT_EQ(decoded.scalar[i], original) << i;
      } else {
        ASSERT_LE(std::abs(decoded.scalar[i] - original), 0.5f) << i << ": " << original;
        ASSERT_EQ(decoded.scalar[i], std::round(decoded.scalar[i]));
      }
    }
    // Random values come close to half a step: the bound is not loose.
    if (!integral && version >= 2) {
      EXPECT_GT(worst, 0.9 * (*high - *low) / 131070);
    }
  }
}

TEST(BrickCodecScalar, FloatBricksOfOneValueAndNarrowRangesFarFromZero) {
  const StoreMetadata meta = oneBrickStore(8, ScalarType::kF32);
  BrickFields fields = zeroFields(samplesOf(meta));
  std::fill(fields.scalar.begin(), fields.scalar.end(), -3.25f);
  BrickFields decoded = roundTrip(fields, meta);
  for (float v : decoded.scalar) ASSERT_EQ(v, -3.25f);
  // A range of 1 at 1000: the float32 arithmetic, not the step, bounds the error.
  for (std::size_t i = 0; i < fields.scalar.size(); ++i)
    fields.scalar[i] = 1000.0f + static_cast<float>(i % 97) / 96;
  decoded = roundTrip(fields, meta);
  for (std::size_t i = 0; i < fields.scalar.size(); ++i)
    ASSERT_LE(std::abs(double(decoded.scalar[i]) - fields.scalar[i]), floatScalarBound(1000, 1001))
        << i;
  // Ranges wider than the largest float and narrower than its smallest normal step: no
  // infinity or NaN on the way (the arithmetic is float64).
  const float huge = std::numeric_limits<float>::max();
  const float tiny = std::numeric_limits<float>::denorm_min();
  for (const auto& [low, high] :
       {std::pair{-huge, huge}, std::pair{1e-38f, 1e-38f + 64 * tiny}, std::pair{-tiny, tiny}}) {
    SCOPED_TRACE(::testing::Message() << low << " .. " << high);
    for (std::size_t i = 0; i < fields.scalar.size(); ++i)
      fields.scalar[i] = i % 3 == 0 ? low : i % 3 == 1 ? high : low / 2 + high / 2;
    decoded = roundTrip(fields, meta);
    for (std::size_t i = 0; i < fields.scalar.size(); ++i) {
      ASSERT_TRUE(std::isfinite(decoded.scalar[i])) << i;
      ASSERT_LE(std::abs(double(decoded.scalar[i]) - fields.scalar[i]), floatScalarBound(low, high))
          << i;
    }
  }
}

// STORE.md: writers round half away from zero (kinvis 0.1.0 since the faster codec; readers
// do not depend on it).
TEST_P(BrickCodecScalar, ClampsToTheTypeAndRoundsHalfAwayFromZero) {
  const ScalarCase& c = GetParam();
  if (c.type == ScalarType::kF32) GTEST_SKIP() << "f32 stores every float as it is";
  const StoreMetadata meta = oneBrickStore(8, c.type);
  BrickFields fields = zeroFields(samplesOf(meta));
  fields.scalar[0] = static_cast<float>(c.lowest - 1000);
  fields.scalar[1] = static_cast<float>(c.highest + 1000);
  fields.scalar[2] = 2.5f;
  fields.scalar[3] = 3.5f;
  fields.scalar[4] = -2.5f;
  fields.scalar[5] = 2.4999998f;
  fields.scalar[6] = 100.50001f;
  const BrickFields decoded = roundTrip(fields, meta);
  EXPECT_EQ(decoded.scalar[0], static_cast<float>(c.lowest));
  EXPECT_EQ(decoded.scalar[1], static_cast<float>(c.highest));
  EXPECT_EQ(decoded.scalar[2], 3.0f);
  EXPECT_EQ(decoded.scalar[3], 4.0f);
  EXPECT_EQ(decoded.scalar[4], c.lowest < 0 ? -3.0f : 0.0f);
  EXPECT_EQ(decoded.scalar[5], 2.0f);
  EXPECT_EQ(decoded.scalar[6], c.highest >= 101 ? 101.0f : static_cast<float>(c.highest));
}

// The documented bound |stored - value| <= 0.5 also holds next to one half, where rounding by
// value + 0.5f would not (0.49999997f + 0.5f is 1 in float arithmetic); the same rounding
// serves gradient, direction and opacity.
TEST_P(BrickCodecScalar, RoundsTheFloatsNextToOneHalfCorrectly) {
  const ScalarCase& c = GetParam();
  if (c.type == ScalarType::kF32) GTEST_SKIP() << "f32 stores every float as it is";
  const StoreMetadata meta = oneBrickStore(8, c.type);
  BrickFields fields = zeroFields(samplesOf(meta));
  fields.scalar[0] = std::nextafter(0.5f, 0.0f);
  fields.scalar[1] = std::nextafter(0.5f, 1.0f);
  fields.scalar[2] = std::nextafter(1.5f, 0.0f);
  fields.scalar[3] = -std::nextafter(0.5f, 0.0f);
  const BrickFields decoded = roundTrip(fields, meta);
  EXPECT_EQ(decoded.scalar[0], 0.0f);
  EXPECT_EQ(decoded.scalar[1], 1.0f);
  EXPECT_EQ(decoded.scalar[2], 1.0f);
  EXPECT_EQ(decoded.scalar[3], 0.0f);
}

TEST(BrickCodecOpacity, RoundsTheFloatJustBelowOneHalfStepDown) {
  // An opacity whose float product with 255 is the float just below 1/2 must store 0.
  const float belowHalf = std::nextafter(0.5f, 0.0f);
  float opacity = 0.5f / 255.0f;
  for (int step = 0; step < 64 && opacity * 255.0f != belowHalf; ++step)
    opacity = std::nextafter(opacity, opacity * 255.0f > belowHalf ? 0.0f : 1.0f);
  ASSERT_EQ(opacity * 255.0f, belowHalf);
  EXPECT_EQ(quantizeOpacity(opacity), 0);
  EXPECT_EQ(quantizeOpacity(std::nextafter(opacity, 1.0f) + 1e-9f), 1);
}

INSTANTIATE_TEST_SUITE_P(Types, BrickCodecScalar, ::testing::ValuesIn(kScalarCases),
                         [](const ::testing::TestParamInfo<ScalarCase>& test) {
                           return std::string(test.param.name);
                         });

// --- gradient -----------------------------------------------------------------------------

// STORE.md: |g' - g| <= gradient_scale * (1/(2 levels) + 2^-22) per component, levels 2047
// (32767 in version 1); the 2^-22 is float32 arithmetic in the quantiser and the decoder.
double gradientBound(float gradientScale, int version = kFormatVersion) {
  return gradientScale * (0.5 / gradientLevels(version) + std::ldexp(1.0, -22));
}

class BrickCodecGradient : public ::testing::TestWithParam<float> {};

TEST_P(BrickCodecGradient, RandomRoundTripsWithinTheStatedBound) {
  for (int version : {1, 2}) {
    SCOPED_TRACE(version);
    const float magnitude = GetParam();
    const StoreMetadata meta = oneBrickStore(16, ScalarType::kU16, 1.0, version);
    const std::size_t count = samplesOf(meta);
    BrickFields fields = zeroFields(count);
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> component(-magnitude, magnitude);
    for (auto& g : fields.gradient) g = {component(rng), component(rng), component(rng)};
    float expectedScale = 0;
    for (const Vec3f& g : fields.gradient)
      expectedScale = std::max({expectedScale, std::abs(g.x), std::abs(g.y), std::abs(g.z)});
    EncodedBrick encoded;
    const BrickFields decoded = roundTrip(fields, meta, &encoded);
    EXPECT_EQ(encoded.record.gradientScale, expectedScale);
    const double bound = gradientBound(expectedScale, version);
    double worst = 0;
    for (std::size_t i = 0; i < count; ++i)
      for (int axis = 0; axis < 3; ++axis)
        worst =
            std::max(worst, std::abs(double(decoded.gradient[i][axis]) - fields.gradient[i][axis]));
    EXPECT_LE(worst, bound);
    // The bound is tight: random data comes within 1 % of the quantisation step's half.
    EXPECT_GT(worst, 0.99 * expectedScale * 0.5 / gradientLevels(version));
  }
}

INSTANTIATE_TEST_SUITE_P(Magnitudes, BrickCodecGradient, ::testing::Values(1e-6f, 1.0f, 3.7e4f));

TEST(BrickCodecGradient, AnalyticFieldAndZeroGradient) {
  const StoreMetadata meta = oneBrickStore(8, ScalarType::kF32);
  const std::size_t count = samplesOf(meta);
  BrickFields fields = zeroFields(count);
  // The gradient of f = x^2 + 2y - z^3 / 100 on the brick's voxel grid.
  for (std::size_t i = 0; i < count; ++i) {
    const float x = float(i % 8), z = float(i / 64);
    fields.gradient[i] = {2 * x, 2.0f, -3 * z * z / 100};
  }
  EncodedBrick encoded;
  BrickFields decoded = roundTrip(fields, meta, &encoded);
  EXPECT_EQ(encoded.record.gradientScale, 14.0f);
  for (std::size_t i = 0; i < count; ++i)
    for (int axis = 0; axis < 3; ++axis)
      ASSERT_LE(std::abs(decoded.gradient[i][axis] - fields.gradient[i][axis]),
                gradientBound(14.0f));
  // The largest component is stored as +-2047 and so comes back (almost) exactly.
  EXPECT_NEAR(decoded.gradient[7].x, 14.0f, 14.0f * std::ldexp(1.0f, -23));

  // An all-zero gradient has scale 0 and decodes to zero, not NaN.
  fields = zeroFields(count);
  decoded = roundTrip(fields, meta, &encoded);
  EXPECT_EQ(encoded.record.gradientScale, 0.0f);
  for (const Vec3f& g : decoded.gradient) ASSERT_EQ(g, (Vec3f{0, 0, 0}));
}

// --- curvature ----------------------------------------------------------------------------

// STORE.md: k is stored as float16(k * L) and decoded as half * (1/L): relative error
// <= 2^-11 (+ 2^-22 float32 arithmetic) where |k L| >= 2^-14, absolute error <= 2^-25 / L
// below that (float16's subnormals), and |k L| is clamped to 1000.
double curvatureBound(double k, double length) {
  return (std::ldexp(1.0, -11) + std::ldexp(1.0, -22)) * std::abs(k) +
         std::ldexp(1.0, -25) / length;
}

class BrickCodecCurvature : public ::testing::TestWithParam<double> {};

TEST_P(BrickCodecCurvature, RandomRoundTripsWithinTheStatedBound) {
  const double length = GetParam();
  const StoreMetadata meta = oneBrickStore(16, ScalarType::kU8, length);
  const std::size_t count = samplesOf(meta);
  BrickFields fields = zeroFields(count);
  std::mt19937 rng(13);
  // |k L| log-uniform over 2^-30 .. 2^12, so subnormals, normals and clamped values all occur.
  std::uniform_real_distribution<double> exponent(-30, 12);
  std::bernoulli_distribution negative;
  for (std::size_t i = 0; i < count; ++i) {
    double a = std::exp2(exponent(rng)) / length, b = std::exp2(exponent(rng)) / length;
    if (std::abs(b) > std::abs(a)) std::swap(a, b);
    fields.k1[i] = static_cast<float>(negative(rng) ? -a : a);
    fields.k2[i] = static_cast<float>(negative(rng) ? -b : b);
  }
  const BrickFields decoded = roundTrip(fields, meta);
  const double limit = 1000.0 / length;
  std::int64_t clamped = 0, subnormal = 0;
  for (std::size_t i = 0; i < count; ++i) {
    for (auto k : {&BrickFields::k1, &BrickFields::k2}) {
      const double original = (fields.*k)[i], got = (decoded.*k)[i];
      const double expected = std::clamp(original, -limit, limit);
      if (expected != original) ++clamped;
      if (std::abs(original) * length < std::ldexp(1.0, -14)) ++subnormal;
      ASSERT_LE(std::abs(got - expected), curvatureBound(expected, length))
          << i << ": " << original << " -> " << got;
    }
    // Rounding is monotonic, so the order by magnitude survives.
    ASSERT_GE(std::abs(decoded.k1[i]), std::abs(decoded.k2[i])) << i;
  }
  EXPECT_GT(clamped, 0);
  EXPECT_GT(subnormal, 0);
}

INSTANTIATE_TEST_SUITE_P(Lengths, BrickCodecCurvature, ::testing::Values(1.0, 0.003, 250.0));

TEST(BrickCodecCurvature, SphereCurvatureIsKeptToFloat16Precision) {
  // A sphere of radius r has k1 = k2 = 1/r; spacing 0.01 mm, r from 0.02 to 5 mm.
  const double length = 0.01;
  const StoreMetadata meta = oneBrickStore(8, ScalarType::kU8, length);
  BrickFields fields = zeroFields(samplesOf(meta));
  for (std::size_t i = 0; i < fields.k1.size(); ++i) {
    const double radius = 0.02 + 5.0 * double(i) / double(fields.k1.size());
    fields.k1[i] = fields.k2[i] = static_cast<float>(1 / radius);
  }
  const BrickFields decoded = roundTrip(fields, meta);
  for (std::size_t i = 0; i < fields.k1.size(); ++i) {
    ASSERT_LE(std::abs(decoded.k1[i] - fields.k1[i]) / fields.k1[i], std::ldexp(1.0, -11) + 1e-7);
    ASSERT_EQ(decoded.k1[i], decoded.k2[i]);
  }
  // Beyond 1000 per curvature length (a radius under 1/1000 voxel): clamped.
  fields.k1[0] = 1e7f;
  fields.k2[0] = -1e6f;
  const BrickFields clamped = roundTrip(fields, meta);
  EXPECT_FLOAT_EQ(clamped.k1[0], 1000.0f / 0.01f);
  EXPECT_FLOAT_EQ(clamped.k2[0], -1000.0f / 0.01f);
}

// --- direction ----------------------------------------------------------------------------

// STORE.md, version 1: |d'_i - d_i| <= 1/254 (+ 2^-23) per component, so the angle between d
// and d' is at most asin(sqrt(3) * (1/254 + 2^-23)) = 0.00682 rad (0.391 degrees). From
// version 2 (octahedral, then kept in memory as 3 x int8): the line's angle at most 0.0150 rad
// (0.86 degrees; 0.01485 measured over 4 M random directions). Zero stays zero.
constexpr double kDirectionComponentBound = 1.0 / 254 + 1.0 / (1 << 23);
const double kDirectionAngleBound = std::asin(std::sqrt(3.0) * kDirectionComponentBound);
constexpr double kOctahedralAngleBound = 0.0150;

TEST(BrickCodecDirection, UnitVectorsRoundTripWithinTheAngleBound) {
  for (int version : {1, 2}) {
    SCOPED_TRACE(version);
    const StoreMetadata meta = oneBrickStore(64, ScalarType::kI16, 1.0, version);
    const std::size_t count = samplesOf(meta);
    BrickFields fields = zeroFields(count);
    std::mt19937 rng(17);
    for (std::size_t i = 0; i < count; ++i)
      fields.direction[i] = i % 5 == 0 ? Vec3f{0, 0, 0} : randomUnit(rng);
    const BrickFields decoded = roundTrip(fields, meta);
    double worstAngle = 0;
    for (std::size_t i = 0; i < count; ++i) {
      const Vec3f d = fields.direction[i], got = decoded.direction[i];
      if (i % 5 == 0) {
        ASSERT_EQ(got, (Vec3f{0, 0, 0})) << "undefined must stay zero";
        continue;
      }
      ASSERT_FALSE(got == (Vec3f{0, 0, 0})) << "a defined direction must never decode to zero";
      if (version == 1) {
        for (int axis = 0; axis < 3; ++axis)
          ASSERT_LE(std::abs(double(got[axis]) - d[axis]), kDirectionComponentBound) << i;
      }
      // A line: d and -d are the same direction (version 2 keeps the one with z >= 0).
      const Vec3d a{d.x, d.y, d.z}, b{got.x, got.y, got.z};
      const double angle = std::atan2(length(cross(a, b)), std::abs(dot(a, b)));
      worstAngle = std::max(worstAngle, angle);
      if (version >= 2) {
        ASSERT_GE(got.z, 0.0f);
      }
    }
    const double bound = version == 1 ? kDirectionAngleBound : kOctahedralAngleBound;
    EXPECT_LE(worstAngle, bound);
    EXPECT_GT(worstAngle, 0.5 * bound);
  }
}

TEST(BrickCodecDirection, AxisDirectionsAreExact) {
  const StoreMetadata meta = oneBrickStore(8, ScalarType::kU8);
  BrickFields fields = zeroFields(samplesOf(meta));
  fields.direction[0] = {1, 0, 0};
  fields.direction[1] = {0, -1, 0};
  fields.direction[2] = {0, 0, 1.5f};  // out of range: clamped to 1
  fields.direction[3] = {0, 0, -1};    // a line: version 2 keeps the orientation with z >= 0
  fields.direction[4] = {0.6f, -0.8f, 0};
  const BrickFields decoded = roundTrip(fields, meta);
  EXPECT_EQ(decoded.direction[0], (Vec3f{1, 0, 0}));
  EXPECT_EQ(decoded.direction[1], (Vec3f{0, -1, 0}));
  EXPECT_EQ(decoded.direction[2], (Vec3f{0, 0, 1}));
  EXPECT_EQ(decoded.direction[3], (Vec3f{0, 0, 1}));
  const Vec3f d = decoded.direction[4];
  EXPECT_EQ(d.z, 0.0f);
  EXPECT_LE(std::acos(std::min(1.0f, std::abs(dot(normalize(d), Vec3f{0.6f, -0.8f, 0})))),
            kOctahedralAngleBound);
}

// --- opacity ------------------------------------------------------------------------------

TEST(BrickCodecOpacity, RoundTripsWithinTheStatedBoundAndRecordsTheMaximum) {
  const StoreMetadata meta = oneBrickStore(16, ScalarType::kF32);
  const std::size_t count = samplesOf(meta);
  BrickFields fields = zeroFields(count);
  std::mt19937 rng(19);
  std::uniform_real_distribution<float> unit(0.0f, 0.9f);
  for (float& a : fields.opacity) a = unit(rng);
  fields.opacity[5] = -0.25f;  // clamped to 0
  fields.opacity[6] = 1.25f;   // clamped to 1
  EncodedBrick encoded;
  const BrickFields decoded = roundTrip(fields, meta, &encoded);
  // STORE.md: |a' - a| <= 1/510 (+ 2^-23 float32 arithmetic).
  const double bound = 1.0 / 510 + std::ldexp(1.0, -23);
  for (std::size_t i = 0; i < count; ++i)
    ASSERT_LE(std::abs(decoded.opacity[i] - std::clamp(fields.opacity[i], 0.0f, 1.0f)), bound) << i;
  EXPECT_EQ(decoded.opacity[5], 0.0f);
  EXPECT_EQ(decoded.opacity[6], 1.0f);
  EXPECT_EQ(encoded.record.opacityMax, 1.0f);
  // Without the clamped 1.25, the maximum is that of the quantised random values.
  fields.opacity[6] = 0.5f;
  std::uint8_t highest = 0;
  for (float a : fields.opacity) highest = std::max(highest, quantizeOpacity(a));
  roundTrip(fields, meta, &encoded);
  EXPECT_EQ(encoded.record.opacityMax, highest / 255.0f);
  EXPECT_LT(encoded.record.opacityMax, 0.91f);
}

TEST(BrickCodecOpacity, BrickIsEmptyWhenEveryQuantisedOpacityIsZero) {
  std::vector<float> opacity(512, 0.0f);
  EXPECT_TRUE(brickIsEmpty(opacity));
  opacity[100] = 0.49f / 255;  // rounds to 0
  opacity[200] = -3.0f;        // clamps to 0
  EXPECT_TRUE(brickIsEmpty(opacity));
  opacity[511] = 0.51f / 255;  // rounds to 1
  EXPECT_FALSE(brickIsEmpty(opacity));
  EXPECT_EQ(quantizeOpacity(0.51f / 255), 1);
  EXPECT_EQ(quantizeOpacity(1.0f), 255);
  EXPECT_EQ(quantizeOpacity(0.5f), 128);  // 127.5 rounds away from zero
}

// --- the record and the chunks --------------------------------------------------------------

// The reflected CRC-32 of zlib (polynomial 0xEDB88320), bit by bit: an independent reference.
std::uint32_t referenceCrc32(const std::vector<unsigned char>& bytes) {
  std::uint32_t crc = 0xFFFFFFFFu;
  for (unsigned char byte : bytes) {
    crc ^= byte;
    for (int bit = 0; bit < 8; ++bit) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  return ~crc;
}

std::uint32_t littleEndian32(const std::vector<unsigned char>& bytes, std::size_t at) {
  return std::uint32_t(bytes[at]) | std::uint32_t(bytes[at + 1]) << 8 |
         std::uint32_t(bytes[at + 2]) << 16 | std::uint32_t(bytes[at + 3]) << 24;
}

TEST(BrickCodecRecord, CrcIsZlibCrc32) {
  const std::string check = "123456789";
  const std::vector<unsigned char> bytes(check.begin(), check.end());
  EXPECT_EQ(crc32Of(bytes), 0xCBF43926u);  // the CRC-32 check value
  EXPECT_EQ(crc32Of({}), 0u);
}

TEST(BrickCodecRecord, DescribesEveryChunk) {
  StoreMetadata meta = oneBrickStore(16, ScalarType::kI16);
  // Put the brick in a larger grid so the key is not trivially zero.
  meta.levels[0].bricks = {5, 4, 3};
  const std::size_t count = samplesOf(meta);
  BrickFields fields = zeroFields(count);
  std::mt19937 rng(23);
  std::uniform_real_distribution<float> value(-1000, 1000);
  for (std::size_t i = 0; i < count; ++i) {
    fields.scalar[i] = std::round(value(rng));
    fields.gradient[i] = {value(rng), value(rng), value(rng)};
    fields.k1[i] = value(rng) / 1000;
    fields.k2[i] = fields.k1[i] / 2;
    fields.direction[i] = randomUnit(rng);
    fields.opacity[i] = std::abs(value(rng)) / 1000;
  }
  const Index3 brick{3, 2, 1};
  const EncodedBrick encoded = encodeBrick(fields, brick, meta, 0);
  EXPECT_EQ(encoded.brick, brick);
  EXPECT_EQ(encoded.record.key, (1u * 4 + 2) * 5 + 3);
  EXPECT_EQ(brickFromKey(encoded.record.key, meta.levels[0].bricks), brick);
  const auto [low, high] = std::minmax_element(fields.scalar.begin(), fields.scalar.end());
  EXPECT_EQ(encoded.record.scalarMin, *low);
  EXPECT_EQ(encoded.record.scalarMax, *high);
  for (Field field : kAllFields) {
    SCOPED_TRACE(fieldName(field));
    const auto& chunk = encoded.chunks[static_cast<int>(field)];
    ASSERT_GE(chunk.size(), 16u);
    EXPECT_EQ(encoded.record.bytes[static_cast<int>(field)], chunk.size());
    EXPECT_EQ(encoded.record.crc32[static_cast<int>(field)], referenceCrc32(chunk));
    // STORE.md: each chunk is one Blosc buffer: header byte 3 is the type size, bytes 4..7 the
    // uncompressed size and bytes 12..15 the compressed size, little-endian.
    const std::size_t componentBytes = fieldComponentBytes(field, meta);
    EXPECT_EQ(chunk[3], componentBytes);
    EXPECT_EQ(littleEndian32(chunk, 4),
              count * fieldComponents(field, meta.formatVersion) * componentBytes);
    EXPECT_EQ(littleEndian32(chunk, 12), chunk.size());
  }
}

TEST(BrickCodecRecord, EveryCompressorDecodes) {
  for (int compressor : {0, 1, 2, 4, 5}) {
    SCOPED_TRACE(compressor);
    StoreMetadata meta = oneBrickStore(8, ScalarType::kU8);
    meta.compression = {9, compressor, compressor % 2 == 0};
    BrickFields fields = zeroFields(samplesOf(meta));
    for (std::size_t i = 0; i < fields.scalar.size(); ++i) fields.scalar[i] = float(i % 7);
    const BrickFields decoded = roundTrip(fields, meta);
    EXPECT_EQ(decoded.scalar, fields.scalar);
  }
}

// --- damaged chunks -----------------------------------------------------------------------

class BrickCodecDamage : public ::testing::Test {
 protected:
  void SetUp() override {
    BrickFields fields = zeroFields(samplesOf(meta_));
    std::mt19937 rng(29);
    std::uniform_real_distribution<float> value(0, 200);
    for (float& s : fields.scalar) s = std::round(value(rng));
    for (auto& g : fields.gradient) g = {value(rng), value(rng), value(rng)};
    encoded_ = encodeBrick(fields, {0, 0, 0}, meta_, 0);
  }
  ChunkStatus decode(Field field, const std::vector<unsigned char>& chunk) {
    BrickFields out;
    return decodeField(field, chunk, encoded_.record, meta_, 0, out);
  }
  const std::vector<unsigned char>& chunk(Field field) {
    return encoded_.chunks[static_cast<int>(field)];
  }

  StoreMetadata meta_ = oneBrickStore(8, ScalarType::kU8);
  EncodedBrick encoded_;
};

TEST_F(BrickCodecDamage, TruncatedChunkIsCorrupt) {
  for (Field field : kAllFields) {
    SCOPED_TRACE(fieldName(field));
    ASSERT_EQ(decode(field, chunk(field)), ChunkStatus::kOk);
    auto truncated = chunk(field);
    truncated.pop_back();
    EXPECT_EQ(decode(field, truncated), ChunkStatus::kCorrupt);
    truncated.resize(10);  // shorter than a Blosc header
    EXPECT_EQ(decode(field, truncated), ChunkStatus::kCorrupt);
    EXPECT_EQ(decode(field, {}), ChunkStatus::kCorrupt);
  }
}

TEST_F(BrickCodecDamage, GarbageIsCorrupt) {
  std::mt19937 rng(31);
  std::uniform_int_distribution<int> byte(0, 255);
  std::vector<unsigned char> garbage(chunk(Field::kScalar).size());
  for (auto& b : garbage) b = static_cast<unsigned char>(byte(rng));
  for (Field field : kAllFields)
    EXPECT_EQ(decode(field, garbage), ChunkStatus::kCorrupt) << fieldName(field);
  // A valid header with a body of zeros that is too short for the sizes it claims.
  auto hollow = chunk(Field::kGradient);
  hollow.resize(hollow.size() + 7, 0);
  EXPECT_EQ(decode(Field::kGradient, hollow), ChunkStatus::kCorrupt);
}

TEST_F(BrickCodecDamage, ChunkOfTheWrongSizeIsCorrupt) {
  // Opacity (1 byte a sample) where gradient (6 bytes) is expected, and vice versa.
  EXPECT_EQ(decode(Field::kGradient, chunk(Field::kOpacity)), ChunkStatus::kCorrupt);
  EXPECT_EQ(decode(Field::kOpacity, chunk(Field::kGradient)), ChunkStatus::kCorrupt);
  EXPECT_EQ(decode(Field::kDirection, chunk(Field::kCurvature)), ChunkStatus::kCorrupt);
  // A chunk from a store with another brick size.
  const StoreMetadata other = oneBrickStore(9, ScalarType::kU8);
  const EncodedBrick larger = encodeBrick(zeroFields(samplesOf(other)), {0, 0, 0}, other, 0);
  EXPECT_EQ(decode(Field::kScalar, larger.chunks[0]), ChunkStatus::kCorrupt);
  // The scalar chunk of a u16 store read as a u8 store.
  const StoreMetadata wide = oneBrickStore(8, ScalarType::kU16);
  const EncodedBrick wideBrick = encodeBrick(zeroFields(samplesOf(wide)), {0, 0, 0}, wide, 0);
  EXPECT_EQ(decode(Field::kScalar, wideBrick.chunks[0]), ChunkStatus::kCorrupt);
}

// --- float16 ------------------------------------------------------------------------------

struct HalfCase {
  float value;
  std::uint16_t bits;
};
const HalfCase kHalfCases[] = {
    {0.0f, 0x0000},
    {-0.0f, 0x8000},
    {1.0f, 0x3C00},
    {-2.0f, 0xC000},
    {0.5f, 0x3800},
    {65504.0f, 0x7BFF},  // largest finite
    {65519.0f, 0x7BFF},  // below the tie: rounds down
    {65520.0f, 0x7C00},  // the tie rounds to even: infinity
    {std::numeric_limits<float>::infinity(), 0x7C00},
    {-std::numeric_limits<float>::infinity(), 0xFC00},
    {0x1p-14f, 0x0400},    // smallest normal
    {0x1p-24f, 0x0001},    // smallest subnormal
    {0x3FFp-24f, 0x03FF},  // largest subnormal
    {-0x1p-24f, 0x8001},
    {0x1p-25f, 0x0000},                    // tie between 0 and 2^-24: even
    {0x1.8p-24f, 0x0002},                  // tie between 1 and 2 ulps: even
    {0x1.000002p-25f, 0x0001},             // just above the tie
    {1.0f + 0x1p-11f, 0x3C00},             // tie between 0x3C00 and 0x3C01
    {1.0f + 0x3p-11f, 0x3C02},             // tie between 0x3C01 and 0x3C02
    {1.0f + 0x1p-11f + 0x1p-20f, 0x3C01},  // just above a tie
    {1000.0f, 0x63D0},
};

TEST(HalfFloat, KnownValues) {
  for (const HalfCase& c : kHalfCases) {
    SCOPED_TRACE(c.value);
    EXPECT_EQ(floatToHalf(c.value), c.bits);
  }
  EXPECT_EQ(halfToFloat(0x3C00), 1.0f);
  EXPECT_EQ(halfToFloat(0xC000), -2.0f);
  EXPECT_EQ(halfToFloat(0x7BFF), 65504.0f);
  EXPECT_EQ(halfToFloat(0x0001), 0x1p-24f);
  EXPECT_EQ(halfToFloat(0x03FF), 0x3FFp-24f);
  EXPECT_EQ(halfToFloat(0x8000), 0.0f);
  EXPECT_TRUE(std::signbit(halfToFloat(0x8000)));
  EXPECT_TRUE(std::isnan(halfToFloat(0x7E00)));
  EXPECT_TRUE(std::isnan(halfToFloat(floatToHalf(std::numeric_limits<float>::quiet_NaN()))));
}

TEST(HalfFloat, EveryHalfRoundTripsExactly) {
  for (std::uint32_t bits = 0; bits <= 0xFFFF; ++bits) {
    const auto half = static_cast<std::uint16_t>(bits);
    const float value = halfToFloat(half);
    if (std::isnan(value)) {
      ASSERT_EQ(half & 0x7C00, 0x7C00) << bits;
      continue;
    }
    ASSERT_EQ(floatToHalf(value), half) << bits;
  }
}

// Issue 16: the batch conversion (F16C on this machine) gives halfToFloat's floats for every
// half, in runs of every length modulo the eight-wide loop, NaNs staying NaNs of the same sign.
TEST(HalfFloat, TheBatchConversionEqualsOneByOneForEveryHalf) {
  std::vector<std::uint16_t> halves(0x10000 + 7);
  for (std::size_t i = 0; i < halves.size(); ++i) halves[i] = static_cast<std::uint16_t>(i * 40503);
  for (const std::size_t count : {halves.size(), std::size_t{7}, std::size_t{9}, std::size_t{0}}) {
    std::vector<float> batch(count);
    halvesToFloats(std::span(halves).first(count), batch);
    for (std::size_t i = 0; i < count; ++i) {
      const float one = halfToFloat(halves[i]);
      if (std::isnan(one)) {
        ASSERT_TRUE(std::isnan(batch[i]) && std::signbit(batch[i]) == std::signbit(one)) << i;
        continue;
      }
      ASSERT_EQ(std::bit_cast<std::uint32_t>(batch[i]), std::bit_cast<std::uint32_t>(one)) << i;
    }
  }
}

// The header's inline conversion (what a packed brick's samples use) against the library's,
// on every one of the 65536 halves: the same bits, NaNs staying NaNs of the same sign.
TEST(HalfFloat, TheInlineConversionEqualsTheLibrarysForEveryHalf) {
  for (std::uint32_t bits = 0; bits <= 0xFFFF; ++bits) {
    const auto half = static_cast<std::uint16_t>(bits);
    const float expected = halfToFloat(half), got = halfToFloatInline(half);
    if (std::isnan(expected)) {
      ASSERT_TRUE(std::isnan(got)) << bits;
      ASSERT_EQ(std::signbit(got), std::signbit(expected)) << bits;
      continue;
    }
    ASSERT_EQ(std::bit_cast<std::uint32_t>(got), std::bit_cast<std::uint32_t>(expected)) << bits;
  }
}

TEST(HalfFloat, RelativeErrorIsAtMostHalfAnUlp) {
  std::mt19937 rng(37);
  std::uniform_real_distribution<double> exponent(-14, 15.99);
  for (int i = 0; i < 100000; ++i) {
    const auto value = static_cast<float>(std::exp2(exponent(rng)));
    const float back = halfToFloat(floatToHalf(value));
    ASSERT_LE(std::abs(back - value), std::ldexp(value, -11)) << value;
  }
}

}  // namespace
}  // namespace kinvis::store
