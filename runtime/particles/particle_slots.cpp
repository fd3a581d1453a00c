#include "runtime/particles/particle_slots.h"

#include <numbers>

#include "base/random.h"

namespace kinvis {

ParticleScales particleScales(const MotionParams& motion, float diagonal, float spacing) {
  ParticleScales scales;
  scales.speed = motion.speed * diagonal;
  const float radiusInSpacings = std::max(motion.neighborRadius, 0.1f);
  scales.radius = radiusInSpacings * spacing;
  scales.densityNormalizer =
      3.0f / (std::numbers::pi_v<float> * radiusInSpacings * radiusInSpacings);
  return scales;
}

bool needsNeighbors(const RuleSet& rules) {
  return rules.flock.enabled || rules.repulsion.enabled || rules.density.enabled;
}

SteeringWeights steeringWeights(const RuleSet& rules, float dt) {
  return {.wanderAngle = rules.random.wander * std::sqrt(dt),
          .curvature = stepWeight(rules.curvature.s, dt),
          .flock = stepWeight(rules.flock.k, dt),
          .preferred = stepWeight(rules.preferred.k, dt)};
}

void applySteering(std::span<Vec3f> velocity, const SteeringInputs& inputs, const RuleSet& rules,
                   const SteeringWeights& weights, std::uint64_t seed, std::uint64_t step,
                   float speed) {
  if (rules.random.enabled)
    applyRandomMotion(velocity, inputs.randomPlane, inputs.id, weights.wanderAngle,
                      mix64(seed ^ kWanderStream), step);
  if (rules.curvature.enabled && !inputs.direction.empty())
    applyCurvatureFollowing(velocity, inputs.direction, inputs.confidence, weights.curvature,
                            speed);
  if (rules.flock.enabled) applyFlocking(velocity, inputs.flockVelocity, weights.flock);
  if (rules.preferred.enabled)
    applyPreferredDirection(velocity, inputs.preferredPlane, rules.preferred.direction,
                            weights.preferred, speed);
}

double deterministicSum(std::span<const float> values) {
  return tbb::parallel_deterministic_reduce(
      tbb::blocked_range<std::size_t>(0, values.size(), kParticleGrain), 0.0,
      [&](const auto& range, double sum) {
        for (std::size_t i = range.begin(); i < range.end(); ++i) sum += values[i];
        return sum;
      },
      [](double a, double b) { return a + b; });
}

}  // namespace kinvis
