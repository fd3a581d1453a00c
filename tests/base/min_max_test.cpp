// minMaxOf and maxMagnitudeOf against the element-by-element loops they replace, compared bit
// for bit: the lanes must agree on every value and on which of +0 and -0 an extreme of zero is.
#include "base/min_max.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

namespace kinvis {
namespace {

std::uint32_t bitsOf(float value) {
  return std::bit_cast<std::uint32_t>(value);
}

// Values drawn from a few small integers and both zeros, so that ties are common.
std::vector<float> tiedValues(std::size_t count, std::uint32_t seed, bool allowPositive,
                              bool allowNegative) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> pick(0, 5);
  std::vector<float> values(count);
  for (float& v : values) {
    switch (pick(rng)) {
      case 0:
        v = 0.0f;
        break;
      case 1:
        v = -0.0f;
        break;
      case 2:
        v = allowPositive ? 1.0f : 0.0f;
        break;
      case 3:
        v = allowPositive ? 2.5f : -0.0f;
        break;
      case 4:
        v = allowNegative ? -1.0f : 0.0f;
        break;
      default:
        v = allowNegative ? -7.0f : -0.0f;
        break;
    }
  }
  return values;
}

struct SignCase {
  const char* name;
  bool positive, negative;
};
const SignCase kSignCases[] = {{"mixed", true, true},
                               {"zero and above", true, false},
                               {"zero and below", false, true},
                               {"zeros only", false, false}};

TEST(MinMaxOf, MatchesTheSequentialSearchesBitForBit) {
  for (const SignCase& signs : kSignCases)
    for (std::size_t count = 1; count <= 70; ++count)
      for (std::uint32_t seed = 0; seed < 8; ++seed) {
        SCOPED_TRACE(::testing::Message()
                     << signs.name << ", " << count << " values, seed " << seed);
        const auto values = tiedValues(count, seed, signs.positive, signs.negative);
        const auto [minIt, maxIt] = std::minmax_element(values.begin(), values.end());
        const FloatRange last = minMaxOf(values, Ties::kLast);
        EXPECT_EQ(bitsOf(last.min), bitsOf(*minIt));
        EXPECT_EQ(bitsOf(last.max), bitsOf(*maxIt));
        float low = values[0], high = values[0];
        for (const float v : values) {
          low = v < low ? v : low;
          high = v > high ? v : high;
        }
        const FloatRange first = minMaxOf(values, Ties::kFirst);
        EXPECT_EQ(bitsOf(first.min), bitsOf(low));
        EXPECT_EQ(bitsOf(first.max), bitsOf(high));
      }
}

TEST(MinMaxOf, RowsOfABoxAreSearchedInOrder) {
  // A 13 x 5 x 3 box inside a 20 x 9 x 4 array: row lengths that leave a tail, strides that skip.
  for (const SignCase& signs : kSignCases)
    for (std::uint32_t seed = 0; seed < 16; ++seed) {
      SCOPED_TRACE(::testing::Message() << signs.name << ", seed " << seed);
      const auto volume = tiedValues(20 * 9 * 4, seed, signs.positive, signs.negative);
      FloatRows box;
      box.first = &volume[(1 * 9 + 2) * 20 + 3];
      box.rowLength = 13, box.rows = 5, box.planes = 3;
      box.rowStride = 20, box.planeStride = 20 * 9;
      std::vector<float> inOrder;
      for (std::size_t z = 0; z < box.planes; ++z)
        for (std::size_t y = 0; y < box.rows; ++y)
          for (std::size_t x = 0; x < box.rowLength; ++x)
            inOrder.push_back(box.first[z * 180 + y * 20 + x]);
      for (const Ties ties : {Ties::kFirst, Ties::kLast}) {
        const FloatRange expected = minMaxOf(inOrder, ties);
        const FloatRange got = minMaxOf(box, ties);
        EXPECT_EQ(bitsOf(got.min), bitsOf(expected.min));
        EXPECT_EQ(bitsOf(got.max), bitsOf(expected.max));
      }
    }
}

TEST(MaxMagnitudeOf, MatchesTheSequentialMaximumBitForBit) {
  EXPECT_EQ(bitsOf(maxMagnitudeOf({})), bitsOf(0.0f));
  for (const SignCase& signs : kSignCases)
    for (std::size_t count = 1; count <= 70; ++count) {
      SCOPED_TRACE(::testing::Message() << signs.name << ", " << count << " values");
      const auto values =
          tiedValues(count, static_cast<std::uint32_t>(count), signs.positive, signs.negative);
      float expected = 0;
      for (const float v : values) expected = std::max(expected, std::abs(v));
      EXPECT_EQ(bitsOf(maxMagnitudeOf(values)), bitsOf(expected));
    }
}

}  // namespace
}  // namespace kinvis
