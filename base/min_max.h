// Minimum and maximum of a float array, vectorised, with exactly the result of an
// element-by-element search.
#pragma once

#include <cstddef>
#include <span>

namespace kinvis {

struct FloatRange {
  float min = 0, max = 0;
};

// Which of several equal extremes a search returns. Equal floats differ only in the sign of
// zero, so this decides only whether an extreme of zero is +0 or -0; it is kept exact so that
// a loop that compared one element at a time can call minMaxOf without changing its output.
enum class Ties { kFirst, kLast };

// Rows of floats in memory, read in order: `rows` rows of `rowLength` values whose starts are
// `rowStride` values apart, in each of `planes` planes `planeStride` values apart (a box of a
// volume stored x fastest, say).
struct FloatRows {
  const float* first = nullptr;
  std::size_t rowLength = 0, rows = 1, planes = 1;
  std::ptrdiff_t rowStride = 0, planeStride = 0;
};

// The smallest value (the first of equal minima) and the largest (the first or the last of
// equal maxima, as `maxTies` says): std::minmax_element is Ties::kLast. The values must be
// non-empty and free of NaN, as every volume kinvis reads is.
FloatRange minMaxOf(const FloatRows& values, Ties maxTies);
FloatRange minMaxOf(std::span<const float> values, Ties maxTies);

// The largest |v| of `values` (free of NaN), or +0 when it is empty or all zeros: what
// max(0, |v0|, |v1|, ...) gives when evaluated one element at a time.
float maxMagnitudeOf(std::span<const float> values);

}  // namespace kinvis
