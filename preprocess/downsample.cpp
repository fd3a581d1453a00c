#include "preprocess/downsample.h"

#include <algorithm>
#include <vector>

#include "base/check.h"
#include "base/target_clones.h"

namespace kinvis {

// The filter runs in two passes: every fine row the box reads is first filtered along x (at the
// coarse x positions), then each coarse voxel sums its sixteen filtered rows. Each filtered row
// serves four coarse rows, so this does a quarter of the multiplications of the direct 64-tap
// sum, and the second pass runs along contiguous x, so it vectorises. It performs exactly the
// direct sum's arithmetic, in its order:
//   coarse = sum over c, then b, of (w[b] w[c]) * (sum over a of w[a] * fine(a, b, c)),
// each sum starting from 0, so the result is the same to the bit (the spec fixes the filter,
// and stores must not change with the implementation). Cloned for AVX2 like the field loops
// (preprocess/fields.cpp); without FMA both clones give the same floats.
KINVIS_CLONE_FOR_AVX2 void downsampleBox(const ScalarRegion& fine, Index3 fineDims, Index3 begin,
                                         Index3 count, std::span<float> out) {
  KINVIS_CHECK_EQ(static_cast<std::int64_t>(out.size()), count.volume());
  if (count.volume() == 0) return;
  constexpr float kWeights[4] = {1.0f / 8, 3.0f / 8, 3.0f / 8, 1.0f / 8};
  auto clampTo = [](std::int64_t v, std::int64_t n) {
    return std::clamp<std::int64_t>(v, 0, n - 1);
  };

  // Fine rows [first, last] along y and z that the box reads.
  const std::int64_t firstY = clampTo(2 * begin.y - 1, fineDims.y);
  const std::int64_t lastY = clampTo(2 * (begin.y + count.y - 1) + 2, fineDims.y);
  const std::int64_t firstZ = clampTo(2 * begin.z - 1, fineDims.z);
  const std::int64_t lastZ = clampTo(2 * (begin.z + count.z - 1) + 2, fineDims.z);
  const std::int64_t rowsY = lastY - firstY + 1;

  // Fine x of tap a of coarse x, as an offset into a row of `fine`.
  thread_local std::vector<std::int64_t> tapX;
  tapX.resize(static_cast<std::size_t>(count.x * 4));
  for (std::int64_t x = 0; x < count.x; ++x)
    for (int a = 0; a < 4; ++a)
      tapX[static_cast<std::size_t>(x * 4 + a)] =
          clampTo(2 * (begin.x + x) - 1 + a, fineDims.x) - fine.begin.x;

  // The coarse x whose taps 2X - 1 .. 2X + 2 (X = begin.x + x) all lie inside the level,
  // 1 <= X <= (fineDims.x - 3) / 2: [interiorBegin, interiorEnd), possibly empty.
  const std::int64_t interiorBegin = std::clamp<std::int64_t>(1 - begin.x, 0, count.x);
  const std::int64_t interiorEnd =
      fineDims.x < 3
          ? interiorBegin
          : std::clamp<std::int64_t>((fineDims.x - 3) / 2 - begin.x + 1, interiorBegin, count.x);

  // alongX[(z - firstZ) * rowsY + (y - firstY)][x] = sum over a of w[a] * fine(tap a of x, y, z).
  thread_local std::vector<float> alongX;
  alongX.resize(static_cast<std::size_t>((lastZ - firstZ + 1) * rowsY * count.x));
  for (std::int64_t z = firstZ; z <= lastZ; ++z)
    for (std::int64_t y = firstY; y <= lastY; ++y) {
      const float* source = &fine.values[static_cast<std::size_t>(
          ((z - fine.begin.z) * fine.dims.y + (y - fine.begin.y)) * fine.dims.x)];
      float* target =
          &alongX[static_cast<std::size_t>(((z - firstZ) * rowsY + (y - firstY)) * count.x)];
      // Where no tap is clamped they are fine x 2X - 1 .. 2X + 2, and the loop vectorises.
      const float* unclamped = source + 2 * begin.x - 1 - fine.begin.x;
      for (std::int64_t x = 0; x < count.x; ++x) {
        if (x >= interiorBegin && x < interiorEnd) {
          for (std::int64_t i = x; i < interiorEnd; ++i) {
            float row = 0;
            row += kWeights[0] * unclamped[2 * i];
            row += kWeights[1] * unclamped[2 * i + 1];
            row += kWeights[2] * unclamped[2 * i + 2];
            row += kWeights[3] * unclamped[2 * i + 3];
            target[i] = row;
          }
          x = interiorEnd - 1;
          continue;
        }
        const std::int64_t* taps = &tapX[static_cast<std::size_t>(x * 4)];
        float row = 0;
        for (int a = 0; a < 4; ++a) row += kWeights[a] * source[taps[a]];
        target[x] = row;
      }
    }

  for (std::int64_t z = 0; z < count.z; ++z) {
    std::int64_t fz[4];
    for (int t = 0; t < 4; ++t) fz[t] = clampTo(2 * (begin.z + z) - 1 + t, fineDims.z) - firstZ;
    for (std::int64_t y = 0; y < count.y; ++y) {
      std::int64_t fy[4];
      for (int t = 0; t < 4; ++t) fy[t] = clampTo(2 * (begin.y + y) - 1 + t, fineDims.y) - firstY;
      float* sum = &out[static_cast<std::size_t>((z * count.y + y) * count.x)];
      std::fill(sum, sum + count.x, 0.0f);
      for (int c = 0; c < 4; ++c)
        for (int b = 0; b < 4; ++b) {
          const float weight = kWeights[b] * kWeights[c];
          const float* row = &alongX[static_cast<std::size_t>((fz[c] * rowsY + fy[b]) * count.x)];
          for (std::int64_t x = 0; x < count.x; ++x) sum[x] += weight * row[x];
        }
    }
  }
}

}  // namespace kinvis
