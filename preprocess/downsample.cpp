#include "preprocess/downsample.h"

#include <algorithm>

#include "base/check.h"

namespace kinvis {

void downsampleBox(const ScalarRegion& fine, Index3 fineDims, Index3 begin, Index3 count,
                   std::span<float> out) {
  KINVIS_CHECK_EQ(static_cast<std::int64_t>(out.size()), count.volume());
  constexpr float kWeights[4] = {1.0f / 8, 3.0f / 8, 3.0f / 8, 1.0f / 8};
  auto clampTo = [](std::int64_t v, std::int64_t n) { return std::clamp<std::int64_t>(v, 0, n - 1); };
  std::size_t index = 0;
  for (std::int64_t z = 0; z < count.z; ++z) {
    std::int64_t fz[4];
    for (int t = 0; t < 4; ++t) fz[t] = clampTo(2 * (begin.z + z) - 1 + t, fineDims.z);
    for (std::int64_t y = 0; y < count.y; ++y) {
      std::int64_t fy[4];
      for (int t = 0; t < 4; ++t) fy[t] = clampTo(2 * (begin.y + y) - 1 + t, fineDims.y);
      for (std::int64_t x = 0; x < count.x; ++x) {
        std::int64_t fx[4];
        for (int t = 0; t < 4; ++t) fx[t] = clampTo(2 * (begin.x + x) - 1 + t, fineDims.x);
        float sum = 0;
        for (int c = 0; c < 4; ++c)
          for (int b = 0; b < 4; ++b) {
            float row = 0;
            for (int a = 0; a < 4; ++a) row += kWeights[a] * fine.at(fx[a], fy[b], fz[c]);
            sum += kWeights[b] * kWeights[c] * row;
          }
        out[index++] = sum;
      }
    }
  }
}

}  // namespace kinvis
