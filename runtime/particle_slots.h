// What the mesh and the volume particle systems share about their particle slots: moving the
// slots into grid order, the density at a point from the neighbour grid (the kernel of §3.4),
// and the opacity of the birth and death fades.
#pragma once

#include <algorithm>
#include <cstdint>
#include <span>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "base/check.h"
#include "base/vec.h"
#include "runtime/neighbor_grid.h"

namespace kinvis {

// values[k] becomes what values[order[k]] was; `scratch` is kept between calls (allocating it
// anew would page-fault tens of megabytes in at a million particles).
template <typename T>
void permuteSlots(std::vector<T>& values, std::span<const std::uint32_t> order, std::vector<T>& scratch) {
  scratch.resize(values.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, order.size(), 2048), [&](const auto& r) {
    for (std::size_t k = r.begin(); k < r.end(); ++k) scratch[k] = values[order[k]];
  });
  values.swap(scratch);
}

// normalizer × Σ (1 - d²/R²)² over the grid's particles within R = `radius` of `point`.
inline float kernelDensityAt(const NeighborGrid& grid, Vec3f point, float radius, float normalizer) {
  const float inverseR2 = 1.0f / (radius * radius);
  float sum = 0;
  grid.forEachNeighbor(point, [&](std::uint32_t, Vec3f, float d2) {
    const float w = 1 - d2 * inverseR2;
    sum += w * w;
  });
  return sum * normalizer;
}

// Each particle's opacity in [0, 1]: fading in over fadeTime after birth and out over fadeTime
// after deathAge (negative while alive).
inline void fadeAlphas(std::span<const float> age, std::span<const float> deathAge, float fadeTime,
                       std::span<float> alpha) {
  KINVIS_CHECK_EQ(alpha.size(), age.size());
  const float fade = std::max(fadeTime, 1e-6f);
  for (std::size_t i = 0; i < age.size(); ++i) {
    float a = std::min(age[i] / fade, 1.0f);
    if (deathAge[i] >= 0) a *= std::max(0.0f, 1 - (age[i] - deathAge[i]) / fade);
    alpha[i] = a;
  }
}

}  // namespace kinvis
