#include "base/value_histogram.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

#include "base/check.h"

namespace kinvis {
namespace {

// The float's bits made to sort as the floats do: negative values flipped whole, positive
// ones with the sign bit set.
std::uint32_t orderedKey(float value) {
  const auto bits = std::bit_cast<std::uint32_t>(value);
  return bits & 0x80000000u ? ~bits : bits | 0x80000000u;
}

float fromOrderedKey(std::uint32_t key) {
  const std::uint32_t bits = key & 0x80000000u ? key & 0x7fffffffu : ~key;
  return std::bit_cast<float>(bits);
}

}  // namespace

ValueHistogram::ValueHistogram() : bins_(kBins, 0) {}

int ValueHistogram::binOf(float value) {
  return static_cast<int>(orderedKey(value) >> 16);
}

float ValueHistogram::binLow(int bin) {
  const auto key = static_cast<std::uint32_t>(bin) << 16;
  // The lowest key of a negative bin is its most negative value; -0 and +0 share no bin.
  return fromOrderedKey(key);
}

float ValueHistogram::binHigh(int bin) {
  return fromOrderedKey((static_cast<std::uint32_t>(bin) << 16) | 0xffffu);
}

void ValueHistogram::add(std::span<const float> values) {
  for (float value : values) {
    if (std::isnan(value)) {
      ++nans_;
      continue;
    }
    if (count_ == 0) min_ = max_ = value;
    min_ = std::min(min_, value);
    max_ = std::max(max_, value);
    ++count_;
    ++bins_[static_cast<std::size_t>(binOf(value))];
  }
}

void ValueHistogram::merge(const ValueHistogram& other) {
  if (other.count_ > 0) {
    min_ = count_ > 0 ? std::min(min_, other.min_) : other.min_;
    max_ = count_ > 0 ? std::max(max_, other.max_) : other.max_;
  }
  for (int b = 0; b < kBins; ++b)
    bins_[static_cast<std::size_t>(b)] += other.bins_[static_cast<std::size_t>(b)];
  count_ += other.count_;
  nans_ += other.nans_;
}

std::vector<std::uint64_t> ValueHistogram::words() const {
  std::vector<std::uint64_t> words(bins_);
  std::uint32_t low, high;
  std::memcpy(&low, &min_, sizeof low);
  std::memcpy(&high, &max_, sizeof high);
  words.insert(words.end(), {count_, nans_, low, high});
  return words;
}

ValueHistogram ValueHistogram::fromWords(std::span<const std::uint64_t> words) {
  KINVIS_CHECK(words.size() == static_cast<std::size_t>(kWords));
  ValueHistogram histogram;
  std::copy_n(words.begin(), kBins, histogram.bins_.begin());
  histogram.count_ = words[kBins];
  histogram.nans_ = words[kBins + 1];
  const auto low = static_cast<std::uint32_t>(words[kBins + 2]);
  const auto high = static_cast<std::uint32_t>(words[kBins + 3]);
  std::memcpy(&histogram.min_, &low, sizeof low);
  std::memcpy(&histogram.max_, &high, sizeof high);
  return histogram;
}

double ValueHistogram::quantile(double q) const {
  if (count_ == 0) return 0;
  const double wanted = std::clamp(q, 0.0, 1.0) * static_cast<double>(count_);
  std::uint64_t below = 0;
  for (int b = 0; b < kBins; ++b) {
    const std::uint64_t n = bins_[static_cast<std::size_t>(b)];
    if (n == 0) continue;
    if (static_cast<double>(below + n) >= wanted) {
      // Within the bin, as if its values were spread evenly over the part of it that the
      // data reach.
      const double low = std::max<double>(binLow(b), min_),
                   high = std::min<double>(binHigh(b), max_);
      const double t =
          std::clamp((wanted - static_cast<double>(below)) / static_cast<double>(n), 0.0, 1.0);
      return low + t * (high - low);
    }
    below += n;
  }
  return max_;
}

std::vector<std::uint64_t> ValueHistogram::resampled(double low, double high, int bins) const {
  KINVIS_CHECK(bins > 0 && high >= low);
  std::vector<std::uint64_t> result(static_cast<std::size_t>(bins), 0);
  const double width = high > low ? (high - low) / bins : 1.0;
  for (int b = 0; b < kBins; ++b) {
    const std::uint64_t n = bins_[static_cast<std::size_t>(b)];
    if (n == 0) continue;
    const double centre =
        0.5 * (std::max<double>(binLow(b), min_) + std::min<double>(binHigh(b), max_));
    const auto target = static_cast<std::ptrdiff_t>(std::floor((centre - low) / width));
    result[static_cast<std::size_t>(std::clamp<std::ptrdiff_t>(target, 0, bins - 1))] += n;
  }
  return result;
}

namespace {

// Prefix sums of counts and of bin index times count, so each class's weight and mean is O(1).
struct Moments {
  std::vector<double> count, first;
  explicit Moments(std::span<const std::uint64_t> bins)
      : count(bins.size() + 1, 0), first(bins.size() + 1, 0) {
    for (std::size_t b = 0; b < bins.size(); ++b) {
      count[b + 1] = count[b] + static_cast<double>(bins[b]);
      first[b + 1] = first[b] + static_cast<double>(bins[b]) * (static_cast<double>(b) + 0.5);
    }
  }
  // Σ n μ² of the class [a, b): its share of Σ n μ_class², whose maximum is Otsu's.
  double term(std::size_t a, std::size_t b) const {
    const double n = count[b] - count[a];
    if (n <= 0) return 0;
    const double s = first[b] - first[a];
    return s * s / n;
  }
};

double totalVariance(std::span<const std::uint64_t> bins, const Moments& m, double& mean) {
  const double n = m.count.back();
  mean = n > 0 ? m.first.back() / n : 0;
  double variance = 0;
  for (std::size_t b = 0; b < bins.size(); ++b) {
    const double d = static_cast<double>(b) + 0.5 - mean;
    variance += static_cast<double>(bins[b]) * d * d;
  }
  return n > 0 ? variance / n : 0;
}

}  // namespace

OtsuSplit otsuTwoClasses(std::span<const std::uint64_t> bins) {
  const Moments m(bins);
  OtsuSplit best;
  double bestTerm = -1;
  for (std::size_t t = 1; t < bins.size(); ++t) {
    const double term = m.term(0, t) + m.term(t, bins.size());
    if (term > bestTerm) {
      bestTerm = term;
      best.threshold = static_cast<int>(t);
    }
  }
  double mean = 0;
  const double variance = totalVariance(bins, m, mean);
  const double n = m.count.back();
  if (variance > 0 && n > 0) best.separability = (bestTerm / n - mean * mean) / variance;
  return best;
}

}  // namespace kinvis
