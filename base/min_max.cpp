#include "base/min_max.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "base/check.h"

namespace kinvis {

namespace {

// Running extremes four lanes wide in GCC vectors (SSE registers), two of each so that
// consecutive comparisons do not wait for each other. A scalar loop keeps one running extreme
// as a chain of dependent comparisons, since the compiler cannot prove that regrouping them
// keeps the result.
using Floats4 = float __attribute__((vector_size(16)));

struct LaneExtremes {
  Floats4 low[2], high[2];
  FloatRange tail;  // of the elements that do not fill a vector

  explicit LaneExtremes(float first) : tail{first, first} {
    for (int half = 0; half < 2; ++half)
      for (int lane = 0; lane < 4; ++lane) low[half][lane] = high[half][lane] = first;
  }
  void add(const float* values, std::size_t count) {
    std::size_t i = 0;
    for (; i + 8 <= count; i += 8)
      for (int half = 0; half < 2; ++half) {
        Floats4 v;
        std::memcpy(&v, values + i + 4 * half, sizeof v);
        low[half] = v < low[half] ? v : low[half];
        high[half] = v > high[half] ? v : high[half];
      }
    for (; i < count; ++i) {
      tail.min = values[i] < tail.min ? values[i] : tail.min;
      tail.max = values[i] > tail.max ? values[i] : tail.max;
    }
  }
  FloatRange result() const {
    FloatRange range = tail;
    for (int half = 0; half < 2; ++half)
      for (int lane = 0; lane < 4; ++lane) {
        range.min = low[half][lane] < range.min ? low[half][lane] : range.min;
        range.max = high[half][lane] > range.max ? high[half][lane] : range.max;
      }
    return range;
  }
};

const float* rowAt(const FloatRows& values, std::size_t plane, std::size_t row) {
  return values.first + static_cast<std::ptrdiff_t>(plane) * values.planeStride +
         static_cast<std::ptrdiff_t>(row) * values.rowStride;
}

// The first (or last) zero of `values` in their order; there must be one.
float zeroAtEnd(const FloatRows& values, Ties which) {
  for (std::size_t n = 0; n < values.planes * values.rows; ++n) {
    const std::size_t at = which == Ties::kFirst ? n : values.planes * values.rows - 1 - n;
    const float* row = rowAt(values, at / values.rows, at % values.rows);
    const float* end = row + values.rowLength;
    if (which == Ties::kFirst) {
      const float* zero = std::find(row, end, 0.0f);
      if (zero != end) return *zero;
    } else {
      const auto zero = std::find(std::reverse_iterator(end), std::reverse_iterator(row), 0.0f);
      if (zero != std::reverse_iterator(row)) return *zero;
    }
  }
  KINVIS_CHECK(false && "zeroAtEnd needs a zero");
  return 0.0f;
}

}  // namespace

FloatRange minMaxOf(const FloatRows& values, Ties maxTies) {
  KINVIS_CHECK(values.rowLength > 0 && values.rows > 0 && values.planes > 0);
  LaneExtremes extremes(*values.first);
  for (std::size_t plane = 0; plane < values.planes; ++plane)
    for (std::size_t row = 0; row < values.rows; ++row)
      extremes.add(rowAt(values, plane, row), values.rowLength);
  FloatRange range = extremes.result();
  // The lanes find the same values as a sequential search, but not which of +0 and -0 comes
  // first; when an extreme is zero every zero is an extreme, so the first (or last) zero is it.
  if (range.min == 0.0f) range.min = zeroAtEnd(values, Ties::kFirst);
  if (range.max == 0.0f) range.max = zeroAtEnd(values, maxTies);
  return range;
}

FloatRange minMaxOf(std::span<const float> values, Ties maxTies) {
  KINVIS_CHECK(!values.empty());
  return minMaxOf(FloatRows{values.data(), values.size()}, maxTies);
}

float maxMagnitudeOf(std::span<const float> values) {
  // As in LaneExtremes. The running maxima start at +0, which a -0 never replaces, so the
  // result is the scalar loop's to the bit.
  Floats4 high[2] = {};
  const float* data = values.data();
  const std::size_t count = values.size();
  std::size_t i = 0;
  for (; i + 8 <= count; i += 8)
    for (int half = 0; half < 2; ++half) {
      Floats4 v;
      std::memcpy(&v, data + i + 4 * half, sizeof v);
      v = v < 0.0f ? -v : v;
      high[half] = v > high[half] ? v : high[half];
    }
  float result = 0.0f;
  for (int half = 0; half < 2; ++half)
    for (int lane = 0; lane < 4; ++lane)
      result = high[half][lane] > result ? high[half][lane] : result;
  for (; i < count; ++i) {
    const float magnitude = std::abs(data[i]);
    result = magnitude > result ? magnitude : result;
  }
  return result;
}

}  // namespace kinvis
