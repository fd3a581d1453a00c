#include "base/min_max.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstring>

#include "base/check.h"

namespace kinvis {

namespace {

// Running extremes four lanes wide in GCC vectors (SSE registers), two of each so that
// consecutive comparisons do not wait for each other. A scalar loop keeps one running extreme
// as a chain of dependent comparisons, since the compiler cannot prove that regrouping them
// keeps the result.
using Floats4 = float __attribute__((vector_size(16)));

FloatRange lanewiseMinMax(const float* values, std::size_t count) {
  Floats4 low[2], high[2];
  for (int lane = 0; lane < 4; ++lane)
    low[0][lane] = low[1][lane] = high[0][lane] = high[1][lane] = values[0];
  std::size_t i = 0;
  for (; i + 8 <= count; i += 8)
    for (int half = 0; half < 2; ++half) {
      Floats4 v;
      std::memcpy(&v, values + i + 4 * half, sizeof v);
      low[half] = v < low[half] ? v : low[half];
      high[half] = v > high[half] ? v : high[half];
    }
  FloatRange range{values[0], values[0]};
  for (int half = 0; half < 2; ++half)
    for (int lane = 0; lane < 4; ++lane) {
      range.min = low[half][lane] < range.min ? low[half][lane] : range.min;
      range.max = high[half][lane] > range.max ? high[half][lane] : range.max;
    }
  for (; i < count; ++i) {
    range.min = values[i] < range.min ? values[i] : range.min;
    range.max = values[i] > range.max ? values[i] : range.max;
  }
  return range;
}

}  // namespace

float maxMagnitudeOf(std::span<const float> values) {
  // As in lanewiseMinMax. The running maxima start at +0, which a -0 never replaces, so the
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

FloatRange minMaxOf(std::span<const float> values, Ties maxTies) {
  KINVIS_CHECK(!values.empty());
  FloatRange range = lanewiseMinMax(values.data(), values.size());
  // The lanes find the same values as a sequential search, but not which of +0 and -0 comes
  // first; when an extreme is zero every zero is an extreme, so the first (or last) zero is it.
  if (range.min == 0.0f) range.min = *std::find(values.begin(), values.end(), 0.0f);
  if (range.max == 0.0f)
    range.max = maxTies == Ties::kFirst ? *std::find(values.begin(), values.end(), 0.0f)
                                        : *std::find(values.rbegin(), values.rend(), 0.0f);
  return range;
}

}  // namespace kinvis
