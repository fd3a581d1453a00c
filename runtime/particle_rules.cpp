#include "runtime/particle_rules.h"

#include <algorithm>
#include <cmath>

#include "base/check.h"
#include "base/random.h"

namespace kinvis {

float stepWeight(float weightPerReferenceStep, float dt) {
  const float w = std::clamp(weightPerReferenceStep, 0.0f, 1.0f);
  if (w >= 1) return 1;
  return 1 - std::pow(1 - w, dt / kReferenceStep);
}

void applyRandomMotion(std::span<Vec3f> velocity, std::span<const Vec3f> normal,
                       std::span<const std::uint32_t> ids, float angle, std::uint64_t seed,
                       std::uint64_t step) {
  KINVIS_DCHECK(velocity.size() == normal.size() && velocity.size() == ids.size());
  for (std::size_t i = 0; i < velocity.size(); ++i) {
    CounterRandom random(seed, ids[i], step);
    // The sum of three uniforms on [-1, 1]: cheap, bell-shaped, unit variance.
    const float u = (random.uniform(-1, 1) + random.uniform(-1, 1) + random.uniform(-1, 1));
    const float theta = angle * u;
    const Vec3f v = velocity[i];
    const Vec3f side = cross(normal[i], v);
    velocity[i] = v * std::cos(theta) + side * std::sin(theta);
  }
}

void applyCurvatureFollowing(std::span<Vec3f> velocity, std::span<const Vec3f> direction,
                             std::span<const float> confidence, float weight) {
  KINVIS_DCHECK(velocity.size() == direction.size() && velocity.size() == confidence.size());
  for (std::size_t i = 0; i < velocity.size(); ++i) {
    const Vec3f v = velocity[i];
    const float speed = length(v);
    // A principal direction is a line, not an arrow: take the orientation closest to v.
    const Vec3f vc = dot(direction[i], v) < 0 ? -direction[i] : direction[i];
    const float a = weight * std::clamp(confidence[i], 0.0f, 1.0f);
    // Lum et al. 2002, §3.2: v' = v(1 - s·cm) + vc·s·cm.
    velocity[i] = v * (1 - a) + vc * (speed * a);
  }
}

void applyFlocking(std::span<Vec3f> velocity, std::span<const Vec3f> flockVelocity,
                   float weight) {
  KINVIS_DCHECK(velocity.size() == flockVelocity.size());
  for (std::size_t i = 0; i < velocity.size(); ++i) {
    const Vec3f vf = flockVelocity[i];
    if (dot(vf, vf) == 0) continue;  // alone: nothing to match
    // Lum et al. 2002, §3.3: v' = (1 - k)v + k·vf.
    velocity[i] = velocity[i] * (1 - weight) + vf * weight;
  }
}

void applyPreferredDirection(std::span<Vec3f> velocity, std::span<const Vec3f> normal,
                             Vec3f direction, float weight) {
  KINVIS_DCHECK(velocity.size() == normal.size());
  const Vec3f d = normalize(direction);
  for (std::size_t i = 0; i < velocity.size(); ++i) {
    const Vec3f n = normal[i];
    const Vec3f tangent = d - n * dot(n, d);
    const Vec3f v = velocity[i];
    // Lum et al. 2002, §3.3: v' = (1 - k)v + k·d, with d on the surface and at the same speed.
    velocity[i] = v * (1 - weight) + tangent * (length(v) * weight);
  }
}

void renormalizeSpeed(std::span<Vec3f> velocity, std::span<const Vec3f> previous,
                      std::span<const Vec3f> normal, float speed) {
  KINVIS_DCHECK(velocity.size() == previous.size() && velocity.size() == normal.size());
  for (std::size_t i = 0; i < velocity.size(); ++i) {
    const Vec3f n = normal[i];
    Vec3f v = velocity[i] - n * dot(n, velocity[i]);
    float len = length(v);
    if (!(len > 1e-12f * speed)) {
      v = previous[i] - n * dot(n, previous[i]);
      len = length(v);
    }
    if (!(len > 0)) {
      // No heading at all (a fresh particle on a degenerate frame): any tangent will do.
      const Vec3f axis = std::abs(n.x) < 0.9f ? Vec3f{1, 0, 0} : Vec3f{0, 1, 0};
      v = cross(n, axis);
      len = length(v);
    }
    velocity[i] = v * (speed / len);
  }
}

}  // namespace kinvis
