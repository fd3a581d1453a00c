// A histogram of float values that needs no range in advance: one bin per step of 2^-7 in
// relative size (the top 16 bits of the value's order-preserving bit pattern), so integers up to
// 256 in magnitude each have a bin of their own and wider values share bins of under 1 % of
// their size. Threads fill one each and merge them; a volume's default transfer function is
// chosen from it (formats/transfer_function.h).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

namespace kinvis {

class ValueHistogram {
 public:
  static constexpr int kBins = 1 << 16;

  ValueHistogram();
  // NaNs are not counted (nanCount() says how many there were).
  void add(std::span<const float> values);
  void merge(const ValueHistogram& other);
  // The histogram as kWords 64-bit words and back, to send it between processes.
  static constexpr int kWords = kBins + 4;
  std::vector<std::uint64_t> words() const;
  static ValueHistogram fromWords(std::span<const std::uint64_t> words);

  std::uint64_t count() const { return count_; }
  std::uint64_t nanCount() const { return nans_; }
  // The smallest and largest value counted (0 when none was).
  float min() const { return min_; }
  float max() const { return max_; }
  // The value below which a share q in [0, 1] of the values lie, to the bin's width.
  double quantile(double q) const;
  // Counts in `bins` equal bins over [low, high] (values outside are clamped into the end
  // bins), each bin's values placed at their bin's centre.
  std::vector<std::uint64_t> resampled(double low, double high, int bins) const;

  // The bin of a value, and the values of a bin: every value in bin b lies in
  // [binLow(b), binHigh(b)].
  static int binOf(float value);
  static float binLow(int bin);
  static float binHigh(int bin);

 private:
  std::vector<std::uint64_t> bins_;
  std::uint64_t count_ = 0, nans_ = 0;
  float min_ = 0, max_ = 0;
};

// Otsu's threshold (Otsu 1979) over equal bins: the split of the bins into two classes that
// maximises the between-class variance. A threshold t means classes [0, t) and [t, bins); of
// equal maxima (a gap of empty bins) the lowest is taken.
struct OtsuSplit {
  int threshold = 0;  // a bin index
  // Between-class over total variance, η in [0, 1]: how well the classes separate the values.
  double separability = 0;
};
OtsuSplit otsuTwoClasses(std::span<const std::uint64_t> bins);

}  // namespace kinvis
