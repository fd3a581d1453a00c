// What the mesh and the volume particle systems share about their particle slots: how they
// split them into tasks and how often they put them back in grid order, moving the slots into
// grid order, spans over a chunk of them, a heading in a tangent plane, the density at a point
// from the neighbour grid (the kernel of §3.4), and the opacity of the birth and death fades.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "base/check.h"
#include "base/vec.h"
#include "runtime/neighbor_grid.h"

namespace kinvis {

// Particles per TBB task: enough to amortise scheduling, small enough to balance two cores
// and keep a chunk's arrays in cache.
inline constexpr std::size_t kParticleGrain = 2048;
// Steps between two reorderings of the particle slots into grid order.
inline constexpr std::uint64_t kReorderInterval = 16;

template <typename T>
std::span<T> slice(std::vector<T>& v, std::size_t begin, std::size_t end) {
  return std::span<T>(v).subspan(begin, end - begin);
}
template <typename T>
std::span<const T> slice(const std::vector<T>& v, std::size_t begin, std::size_t end) {
  return std::span<const T>(v).subspan(begin, end - begin);
}

// The unit heading at `angle` (radians) in the plane perpendicular to the unit `normal`, from
// a basis of the plane fixed by the normal alone.
inline Vec3f headingInPlane(Vec3f normal, float angle) {
  const Vec3f axis = std::abs(normal.x) < 0.9f ? Vec3f{1, 0, 0} : Vec3f{0, 1, 0};
  const Vec3f t1 = normalize(cross(normal, axis));
  const Vec3f t2 = cross(normal, t1);
  return t1 * std::cos(angle) + t2 * std::sin(angle);
}

// values[k] becomes what values[order[k]] was; `scratch` is kept between calls (allocating it
// anew would page-fault tens of megabytes in at a million particles).
template <typename T>
void permuteSlots(std::vector<T>& values, std::span<const std::uint32_t> order, std::vector<T>& scratch) {
  scratch.resize(values.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, order.size(), kParticleGrain), [&](const auto& r) {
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
