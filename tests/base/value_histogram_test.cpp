// ValueHistogram's bins keep the order of the floats and cover every value; quantiles of known
// data; Otsu's thresholds of mixtures whose best split is known.
#include "base/value_histogram.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <span>
#include <utility>
#include <vector>

namespace kinvis {
namespace {

TEST(ValueHistogram, BinsFollowTheOrderOfTheValuesAndHoldThem) {
  const std::vector<float> values = {-1e30f, -3071.5f, -1024, -1,  -1e-20f, 0.0f, 1e-20f,
                                     1,      2,        255,   256, 257,     3071, 1e30f};
  for (std::size_t i = 0; i < values.size(); ++i) {
    const int bin = ValueHistogram::binOf(values[i]);
    EXPECT_LE(ValueHistogram::binLow(bin), values[i]) << values[i];
    EXPECT_GE(ValueHistogram::binHigh(bin), values[i]) << values[i];
    if (i > 0) {
      EXPECT_LE(ValueHistogram::binOf(values[i - 1]), bin) << values[i];
    }
  }
  // Integers below 256 in magnitude each have a bin of their own.
  for (int v = -255; v < 255; ++v)
    EXPECT_LT(ValueHistogram::binOf(float(v)), ValueHistogram::binOf(float(v + 1))) << v;
}

TEST(ValueHistogram, QuantilesOfAUniformRampAndMergedHalves) {
  std::vector<float> low, high;
  for (int i = 0; i < 1000; ++i) (i < 500 ? low : high).push_back(float(i));
  ValueHistogram a, b;
  a.add(low);
  b.add(high);
  a.merge(b);
  EXPECT_EQ(a.count(), 1000u);
  EXPECT_EQ(a.min(), 0.0f);
  EXPECT_EQ(a.max(), 999.0f);
  // Bins are under 1 % wide, so the quantiles of 0..999 are within 1 % of the ramp's.
  for (double q : {0.05, 0.25, 0.5, 0.75, 0.95})
    EXPECT_NEAR(a.quantile(q), 999 * q, 0.01 * 999 * q + 1) << q;
  const std::vector<std::uint64_t> tenths = a.resampled(0, 1000, 10);
  for (std::uint64_t n : tenths) EXPECT_NEAR(double(n), 100, 10);
}

TEST(ValueHistogram, NaNsAreCountedApart) {
  ValueHistogram h;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  h.add(std::vector<float>{1, nan, 2, nan});
  EXPECT_EQ(h.count(), 2u);
  EXPECT_EQ(h.nanCount(), 2u);
}

// What a partitioned run's ranks send each other: the words give back the same histogram, and
// merging the ranks' shares gives the whole's (an empty share included).
TEST(ValueHistogram, WordsRoundTripAndSharesMergeToTheWhole) {
  std::mt19937 random(7);
  std::normal_distribution<float> values(-40, 300);
  std::vector<float> all(5000);
  for (float& v : all) v = values(random);
  all[17] = std::numeric_limits<float>::quiet_NaN();
  ValueHistogram whole;
  whole.add(all);
  ValueHistogram merged;
  const std::pair<std::size_t, std::size_t> shares[] = {{0, 1234}, {1234, 1234}, {1234, 5000}};
  for (const auto& [begin, end] : shares) {
    ValueHistogram share;
    share.add(std::span(all).subspan(begin, end - begin));
    const std::vector<std::uint64_t> words = share.words();
    ASSERT_EQ(words.size(), static_cast<std::size_t>(ValueHistogram::kWords));
    const ValueHistogram back = ValueHistogram::fromWords(words);
    EXPECT_EQ(back.words(), words);
    EXPECT_EQ(back.min(), share.min());
    EXPECT_EQ(back.max(), share.max());
    merged.merge(back);
  }
  EXPECT_EQ(merged.words(), whole.words());
  EXPECT_EQ(merged.nanCount(), 1u);
  EXPECT_EQ(merged.min(), whole.min());
}

// Two well-separated Gaussians of equal spread and weight: Otsu splits in the gap between them,
// each class one Gaussian whole.
TEST(Otsu, TwoEqualGaussiansSplitInTheGap) {
  std::mt19937 random(3);
  std::normal_distribution<double> a(60, 8), b(180, 8);
  std::vector<std::uint64_t> bins(256, 0);
  for (int i = 0; i < 200000; ++i) {
    ++bins[static_cast<std::size_t>(std::clamp(a(random), 0.0, 255.0))];
    ++bins[static_cast<std::size_t>(std::clamp(b(random), 0.0, 255.0))];
  }
  const OtsuSplit split = otsuTwoClasses(bins);
  std::uint64_t below = 0;
  for (int bin = 0; bin < split.threshold; ++bin) below += bins[static_cast<std::size_t>(bin)];
  EXPECT_EQ(below, 200000u);
  EXPECT_GT(split.threshold, 60 + 3 * 8);
  EXPECT_LT(split.threshold, 180 - 3 * 8);
  // Between-class variance 60² over a total of 60² + 8²: η ≈ 0.98.
  EXPECT_NEAR(split.separability, 3600.0 / 3664.0, 0.01);
}

// Three materials: Otsu splits background from the rest, and again over the rest tissue from
// bone, each time in the gap.
TEST(Otsu, SplittingTheUpperClassAgainFindsTheSecondValley) {
  std::vector<std::uint64_t> bins(256, 0);
  for (int b = 20; b < 40; ++b) bins[static_cast<std::size_t>(b)] = 1000;   // background
  for (int b = 110; b < 130; ++b) bins[static_cast<std::size_t>(b)] = 500;  // tissue
  for (int b = 200; b < 240; ++b) bins[static_cast<std::size_t>(b)] = 100;  // bone
  const OtsuSplit first = otsuTwoClasses(bins);
  EXPECT_GE(first.threshold, 40);
  EXPECT_LE(first.threshold, 110);
  const OtsuSplit second =
      otsuTwoClasses(std::span(bins).subspan(static_cast<std::size_t>(first.threshold)));
  EXPECT_GE(first.threshold + second.threshold, 130);
  EXPECT_LE(first.threshold + second.threshold, 200);
  EXPECT_GT(second.separability, 0.9);
}

}  // namespace
}  // namespace kinvis
