#include "runtime/particles/particle_rules.h"

#include <algorithm>
#include <cmath>

#include "base/check.h"
#include "base/random.h"
#include "base/target_clones.h"

namespace kinvis {

float stepWeight(float weightPerReferenceStep, float dt) {
  const float w = std::clamp(weightPerReferenceStep, 0.0f, 1.0f);
  if (w >= 1) return 1;
  return 1 - std::pow(1 - w, dt / kReferenceStep);
}

// The rule loops read and write through loadComponents and storeComponents and are branch-free,
// so that they vectorise; each is cloned for AVX-512 and AVX2, with results identical to the
// baseline (element-wise arithmetic, no contraction).

KINVIS_CLONE_FOR_AVX512 void applyRandomMotion(std::span<Vec3f> velocity,
                                               std::span<const Vec3f> normal,
                                               std::span<const std::uint32_t> ids, float angle,
                                               std::uint64_t seed, std::uint64_t step) {
  KINVIS_DCHECK(velocity.size() == normal.size() && velocity.size() == ids.size());
  // One 64-bit draw per particle, keyed by (seed, step, id), split into three 21-bit
  // uniforms: this runs for every particle every step.
  const std::uint64_t stepKey = mix64(seed ^ mix64(step));
  for (std::size_t i = 0; i < velocity.size(); ++i) {
    const std::uint64_t bits = mix64(stepKey ^ (ids[i] * 0x9E3779B97F4A7C15ull));
    constexpr float kUnit = 0x1.0p-20f;  // 2^21 values over [-1, 1)
    const auto part = [&](int shift) {
      return static_cast<float>(static_cast<std::int32_t>((bits >> shift) & 0x1FFFFF)) * kUnit -
             1.0f;
    };
    // The sum of three uniforms on [-1, 1]: cheap, bell-shaped, unit variance.
    const float u = part(0) + part(21) + part(42);
    // A rotation by 2·atan(t), t = angle·u/2, from the half-angle tangent (the Cayley form):
    // exactly unit length without sin or cos, the angle ≈ angle·u while it is small.
    const float t = 0.5f * angle * u;
    const float scale = 1 / (1 + t * t);
    const float c = (1 - t * t) * scale, sn = 2 * t * scale;
    const Vec3f v = loadComponents(velocity[i]);
    const Vec3f side = cross(loadComponents(normal[i]), v);
    storeComponents(velocity[i], v * c + side * sn);
  }
}

KINVIS_CLONE_FOR_AVX512 void applyCurvatureFollowing(std::span<Vec3f> velocity,
                                                     std::span<const Vec3f> direction,
                                                     std::span<const float> confidence,
                                                     float weight, float speed) {
  KINVIS_DCHECK(velocity.size() == direction.size() && velocity.size() == confidence.size());
  for (std::size_t i = 0; i < velocity.size(); ++i) {
    const Vec3f v = loadComponents(velocity[i]), d = loadComponents(direction[i]);
    // A principal direction is a line, not an arrow: take the orientation closest to v.
    const float sign = dot(d, v) < 0 ? -1.0f : 1.0f;
    const float a = weight * std::clamp(confidence[i], 0.0f, 1.0f);
    // Lum et al. 2002, §3.2: v' = v(1 - s·cm) + vc·s·cm, vc = ±d (negating is exact).
    storeComponents(velocity[i], v * (1 - a) + d * (sign * (speed * a)));
  }
}

KINVIS_CLONE_FOR_AVX512 void applyFlocking(std::span<Vec3f> velocity,
                                           std::span<const Vec3f> flockVelocity, float weight) {
  KINVIS_DCHECK(velocity.size() == flockVelocity.size());
  for (std::size_t i = 0; i < velocity.size(); ++i) {
    const Vec3f v = loadComponents(velocity[i]), vf = loadComponents(flockVelocity[i]);
    // Lum et al. 2002, §3.3: v' = (1 - k)v + k·vf; alone (vf = 0) there is nothing to match.
    const Vec3f blended = v * (1 - weight) + vf * weight;
    storeComponents(velocity[i], dot(vf, vf) == 0 ? v : blended);
  }
}

KINVIS_CLONE_FOR_AVX512 void applyPreferredDirection(std::span<Vec3f> velocity,
                                                     std::span<const Vec3f> normal, Vec3f direction,
                                                     float weight, float speed) {
  KINVIS_DCHECK(velocity.size() == normal.size());
  const Vec3f d = normalize(direction);
  for (std::size_t i = 0; i < velocity.size(); ++i) {
    const Vec3f n = loadComponents(normal[i]);
    const Vec3f tangent = d - n * dot(n, d);
    const Vec3f v = loadComponents(velocity[i]);
    // Lum et al. 2002, §3.3: v' = (1 - k)v + k·d, with d on the surface and at the same speed.
    storeComponents(velocity[i], v * (1 - weight) + tangent * (speed * weight));
  }
}

KINVIS_CLONE_FOR_AVX512 void renormalizeSpeed(std::span<Vec3f> velocity,
                                              std::span<const Vec3f> previous,
                                              std::span<const Vec3f> normal, float speed) {
  KINVIS_DCHECK(velocity.size() == previous.size() && velocity.size() == normal.size());
  // The common case in a loop that vectorises; a velocity with (almost) nothing left in the
  // plane is marked with a zero and redone below.
  const std::size_t count = velocity.size();
  Vec3f* __restrict out = velocity.data();
  const Vec3f* __restrict normals = normal.data();
  int degenerate = 0;
  for (std::size_t i = 0; i < count; ++i) {
    const Vec3f nrm = loadComponents(normals[i]), v = loadComponents(out[i]);
    const Vec3f tangent = v - nrm * dot(nrm, v);
    const float len = std::sqrt(dot(tangent, tangent));
    const bool usable = len > 1e-12f * speed;
    degenerate += usable ? 0 : 1;
    const float scale = usable ? speed / len : 0.0f;
    storeComponents(out[i], tangent * scale);
  }
  if (degenerate == 0) return;
  for (std::size_t i = 0; i < velocity.size(); ++i) {
    if (!(velocity[i].x == 0 && velocity[i].y == 0 && velocity[i].z == 0)) continue;
    const Vec3f n = normal[i];
    Vec3f v = previous[i] - n * dot(n, previous[i]);
    float len = length(v);
    if (!(len > 0)) {
      // No heading at all (a fresh particle on a degenerate frame): any tangent will do.
      const Vec3f axis = std::abs(n.x) < 0.9f ? Vec3f{1, 0, 0} : Vec3f{0, 1, 0};
      v = cross(n, axis);
      len = length(v);
    }
    velocity[i] = v * (speed / len);
  }
}

KINVIS_CLONE_FOR_AVX512 void applyGradientConstraint(std::span<Vec3f> velocity,
                                                     std::span<const Vec3f> gradient,
                                                     float strongGradient) {
  KINVIS_DCHECK(velocity.size() == gradient.size());
  KINVIS_CHECK(strongGradient > 0);
  const float inverseStrong = 1.0f / strongGradient;
  for (std::size_t i = 0; i < velocity.size(); ++i) {
    const Vec3f v = loadComponents(velocity[i]), g = loadComponents(gradient[i]);
    const float magnitude = length(g);
    const bool defined = magnitude > 0;
    // w (ĝ·v) ĝ = (w / |g|²) (g·v) g, with w = min(|g| / strong, 1).
    const float w = std::min(magnitude * inverseStrong, 1.0f);
    const float scale = defined ? w / (magnitude * magnitude) : 0.0f;
    storeComponents(velocity[i], v - g * (scale * dot(g, v)));
  }
}

Vec3f surfacePull(float scalar, Vec3f gradient, float target, float strength, float minGradient) {
  const float g2 = dot(gradient, gradient);
  if (!(g2 >= minGradient * minGradient) || !(g2 > 0)) return {};
  return gradient * (-strength * (scalar - target) / g2);
}

}  // namespace kinvis
