// The particle core both systems share (runtime/README.md, "A step"): the field list of a
// struct of arrays, from which resizing and permuting follow; the random streams; the scales
// that the rules' relative units give; the grid phase with its reordering of the slots; the
// velocity rules in the paper's order; the density lifetimes and the rebirth at the sparsest
// candidate; a heading in a tangent plane and the fades. Each system keeps only what differs:
// what the particles flow over.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include "base/check.h"
#include "base/vec.h"
#include "runtime/particles/neighbor_grid.h"
#include "runtime/particles/particle_rules.h"

namespace kinvis {

// Particles per TBB task: enough to amortise scheduling, small enough to balance two cores
// and keep a chunk's arrays in cache.
inline constexpr std::size_t kParticleGrain = 2048;
// Steps between two reorderings of the particle slots into grid order.
inline constexpr std::uint64_t kReorderInterval = 16;

// Random streams, so that placement, rebirth candidates and headings never share draws; a
// rebirth's candidate c draws from kRebirthStream + c, and a volume particle's a-th draw
// towards one isosurface (VolumeParticleSystem::keepToIsosurface) from kIsosurfaceStream + a.
enum ParticleStream : std::uint64_t {
  kWanderStream = 1,
  kPlacementStream = 2,
  // How much past its minimum age a volume particle off screen waits to retire, per life.
  kRetireStream = 3,
  kRebirthStream = 16,
  kIsosurfaceStream = 64,
  // A volume rebirth's t-th try at a place in view for candidate c: kInViewStream + 256 t + c.
  kInViewStream = 128
};

// A struct of arrays lists its fields once, as an X-macro of (type, name), and declares its
// members with KINVIS_PARTICLE_FIELD_MEMBERS(LIST); (STYLE.md, "one field list per struct of
// arrays"): the fields, forEachField (which resizeFields and SlotOrder's permutation use),
// resize and kFieldCount all follow from the list, so no field can be left out of a
// permutation, which would silently swap particles' data.
#define KINVIS_PARTICLE_FIELD_DECLARE(type, name) std::vector<type> name;
#define KINVIS_PARTICLE_FIELD_VISIT(type, name) visit(name);
#define KINVIS_PARTICLE_FIELD_COUNT(type, name) +1
#define KINVIS_PARTICLE_FIELD_MEMBERS(LIST) \
  LIST(KINVIS_PARTICLE_FIELD_DECLARE)       \
  template <typename Visit>                 \
  void forEachField(Visit&& visit) {        \
    LIST(KINVIS_PARTICLE_FIELD_VISIT)       \
  }                                         \
  void resize(std::size_t n) {              \
    resizeFields(*this, n);                 \
  }                                         \
  static constexpr std::size_t kFieldCount = 0 LIST(KINVIS_PARTICLE_FIELD_COUNT)

// Every field of a particle struct of arrays resized to n slots.
template <typename Particles>
void resizeFields(Particles& particles, std::size_t n) {
  particles.forEachField([n](auto& field) { field.resize(n); });
}

// A particle budget changed: `count` slots. Shrinking keeps the slots whose id is below
// `count`, in their order (ids are 0..n-1, each particle's random key, and were drawn
// uniformly over the surface, so the survivors are spread as evenly); growing appends slots
// with ids n..count-1 and generation 0, for the system to place. Returns, for each new slot,
// the slot it was (-1 for a new one): what callers keeping per-slot data (colours, trails)
// follow.
template <typename Particles>
std::vector<std::int64_t> resizeSlots(Particles& particles, std::size_t count) {
  const std::size_t n = particles.size();
  std::vector<std::int64_t> from;
  if (count < n) {
    std::vector<std::uint32_t> kept;
    kept.reserve(count);
    for (std::size_t i = 0; i < n; ++i)
      if (particles.id[i] < count) kept.push_back(static_cast<std::uint32_t>(i));
    particles.forEachField([&](auto& field) {
      std::remove_reference_t<decltype(field)> next(kept.size());
      for (std::size_t k = 0; k < kept.size(); ++k) next[k] = field[kept[k]];
      field.swap(next);
    });
    from.assign(kept.begin(), kept.end());
    return from;
  }
  resizeFields(particles, count);
  from.resize(count);
  for (std::size_t k = 0; k < count; ++k) {
    from[k] = k < n ? static_cast<std::int64_t>(k) : -1;
    if (k >= n) {
      particles.id[k] = static_cast<std::uint32_t>(k);
      particles.generation[k] = 0;
    }
  }
  return from;
}

template <typename T>
std::span<T> slice(std::vector<T>& v, std::size_t begin, std::size_t end) {
  return std::span<T>(v).subspan(begin, end - begin);
}
template <typename T>
std::span<const T> slice(const std::vector<T>& v, std::size_t begin, std::size_t end) {
  return std::span<const T>(v).subspan(begin, end - begin);
}

// values[k] becomes what values[order[k]] was; `scratch` is kept between calls (allocating it
// anew would page-fault tens of megabytes in at a million particles).
template <typename T>
void permuteSlots(std::vector<T>& values, std::span<const std::uint32_t> order,
                  std::vector<T>& scratch) {
  scratch.resize(values.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, order.size(), kParticleGrain),
                    [&](const auto& r) {
                      for (std::size_t k = r.begin(); k < r.end(); ++k)
                        scratch[k] = values[order[k]];
                    });
  values.swap(scratch);
}

// The slots' order: now and then the slots are put back in the neighbour grid's order, since
// particles drift apart in memory as they move and every pass over them (neighbours, faces,
// bricks, fields) is faster in grid order.
class SlotOrder {
 public:
  // Call once a step, after `grid` is built from particles.position (null on a step without a
  // grid). On steps 1, 1 + kReorderInterval, ... every field of `particles` is permuted into
  // the grid's order and the grid renumbered to match (slot k holds grid entry k, so the grid
  // stays valid); reordered() is then the permutation, and empty on other steps.
  template <typename Particles>
  void update(Particles& particles, NeighborGrid* grid, std::uint64_t stepCount) {
    reordered_.clear();
    if (!grid || stepCount % kReorderInterval != 1) return;
    reordered_.resize(particles.size());
    for (std::uint32_t k = 0; k < reordered_.size(); ++k) reordered_[k] = grid->particleAt(k);
    const std::span<const std::uint32_t> order(reordered_);
    particles.forEachField([&](auto& field) { permuteSlots(field, order, scratchFor(field)); });
    grid->renumberInGridOrder();
  }

  // Slot k now holds what slot reordered()[k] held; empty when the last update moved nothing.
  std::span<const std::uint32_t> reordered() const { return reordered_; }

 private:
  template <typename T>
  std::vector<T>& scratchFor(const std::vector<T>&) {
    return std::get<std::vector<T>>(scratch_);
  }
  std::vector<std::uint32_t> reordered_;
  // One scratch array per element type: the permutation of one field swaps it in.
  std::tuple<std::vector<Vec3f>, std::vector<float>, std::vector<std::uint32_t>,
             std::vector<std::int8_t>>
      scratch_;
};

// What a rule set's relative units come to for particles with mean spacing h over data whose
// bounding box has diagonal `diagonal` (world units).
struct ParticleScales {
  float speed = 0;   // world units per second
  float radius = 1;  // the neighbourhood, world units
  // A uniform distribution of N particles over area A has N/A per unit area; the kernel
  // (1 - d²/R²)² integrates to πR²/3, so this normaliser makes uniform density read 1.
  float densityNormalizer = 1;
};
ParticleScales particleScales(const MotionParams& motion, float diagonal, float spacing);

// Whether a step needs the neighbour grid: flocking, repulsion or density lifetimes.
bool needsNeighbors(const RuleSet& rules);

// The velocity rules' weights for a step of dt seconds (stepWeight).
struct SteeringWeights {
  float wanderAngle = 0, curvature = 0, flock = 0, preferred = 0;
};
SteeringWeights steeringWeights(const RuleSet& rules, float dt);

// One chunk's inputs to the velocity rules, each span as long as the chunk.
struct SteeringInputs {
  std::span<const Vec3f> randomPlane;  // the normal a random heading turns about
  std::span<const std::uint32_t> id;   // the key of each random draw
  std::span<const Vec3f> direction;    // first principal direction; empty: none known
  std::span<const float> confidence;
  std::span<const Vec3f> flockVelocity;
  std::span<const Vec3f> preferredPlane;  // the normal d is projected off
};

// The velocity rules that steer, in the paper's order: random (§4), curvature (§3.2), flock
// and preferred direction (§3.3), each where its rule is on. The caller then keeps the
// velocity on its surface at the set speed (§3.1). `step` keys the random draws.
void applySteering(std::span<Vec3f> velocity, const SteeringInputs& inputs, const RuleSet& rules,
                   const SteeringWeights& weights, std::uint64_t seed, std::uint64_t step,
                   float speed);

// The same sum, to the bit, on any thread count.
double deterministicSum(std::span<const float> values);

// reported[i] = density[i] / divisor(i) for every slot, in parallel: §3.4's density
// "reported" lower where particles should gather (each system's divisor says where). Returns
// the mean reported density, the same to the bit on any thread count.
template <typename Divisor>
float reportDensities(std::span<const float> density, Divisor&& divisor,
                      std::span<float> reported) {
  KINVIS_CHECK_EQ(reported.size(), density.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, density.size(), kParticleGrain),
                    [&](const auto& range) {
                      for (std::size_t i = range.begin(); i < range.end(); ++i)
                        reported[i] = density[i] / divisor(i);
                    });
  return static_cast<float>(deterministicSum(reported) / static_cast<double>(density.size()));
}

// §3.4: the divisor by which density is "reported" lower at high curvature (|k1| against its
// median) and on surface facing the viewer (facing() in [0, 1], called only when the bias is
// on), so that fewer particles die there and more are reborn there.
template <typename Facing>
float densityBiasDivisor(const DensityRule& rule, float curvature, float medianCurvature,
                         Facing&& facing) {
  float divisor = 1;
  if (rule.curvatureBias > 0) divisor += rule.curvatureBias * curvature / medianCurvature;
  if (rule.frontBias > 0) divisor += rule.frontBias * facing();
  return divisor;
}

// Lum et al. 2002, §3.4, a slot at a time: a live particle at least minAge old whose reported
// density is above `deathThreshold` starts fading out (when `deaths` is on); one that has
// faded for fadeTime is reborn by rebirth(slot). Each slot's fate depends on its own state
// alone and rebirths draw from per-slot counters, so the result does not depend on the order
// or the thread count.
struct LifetimeRule {
  bool deaths = true;
  float minAge = 0, deathThreshold = 0, fadeTime = 0;
};
struct LifetimeCounts {
  std::size_t deathsStarted = 0, births = 0;
};
template <typename Rebirth>
LifetimeCounts applyLifetimes(std::span<const float> age, std::span<float> deathAge,
                              std::span<const float> reported, const LifetimeRule& rule,
                              Rebirth&& rebirth) {
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, age.size(), kParticleGrain), LifetimeCounts{},
      [&](const auto& range, LifetimeCounts total) {
        for (std::size_t i = range.begin(); i < range.end(); ++i) {
          if (deathAge[i] < 0) {
            if (rule.deaths && age[i] >= rule.minAge && reported[i] > rule.deathThreshold) {
              deathAge[i] = age[i];
              ++total.deathsStarted;
            }
            continue;
          }
          if (age[i] - deathAge[i] < rule.fadeTime) continue;
          rebirth(i);
          ++total.births;
        }
        return total;
      },
      [](LifetimeCounts a, LifetimeCounts b) {
        return LifetimeCounts{a.deathsStarted + b.deathsStarted, a.births + b.births};
      });
}

// §3.4: a particle is reborn where density is below the mean: the first of `candidates`
// random places that is, or else the sparsest of them. tryCandidate(c) puts the slot at
// candidate c (its fields sampled) and returns the density reported there; keepBest() is
// called while the slot holds the sparsest candidate so far. Returns whether the slot holds
// the sparsest candidate at the end; when not, the caller puts it back where keepBest saw it.
template <typename Try, typename Keep>
bool rebirthAtSparsest(int candidates, float meanDensity, Try&& tryCandidate, Keep&& keepBest) {
  float bestDensity = 0;
  bool lastIsBest = false;
  for (int c = 0; c < candidates; ++c) {
    const float d = tryCandidate(c);
    lastIsBest = c == 0 || d < bestDensity;
    if (lastIsBest) {
      keepBest();
      bestDensity = d;
    }
    if (d < meanDensity) break;
  }
  return lastIsBest;
}

// The unit heading at `angle` (radians) in the plane perpendicular to the unit `normal`, from
// a basis of the plane fixed by the normal alone.
inline Vec3f headingInPlane(Vec3f normal, float angle) {
  const Vec3f axis = std::abs(normal.x) < 0.9f ? Vec3f{1, 0, 0} : Vec3f{0, 1, 0};
  const Vec3f t1 = normalize(cross(normal, axis));
  const Vec3f t2 = cross(normal, t1);
  return t1 * std::cos(angle) + t2 * std::sin(angle);
}

// normalizer × Σ (1 - d²/R²)² over the grid's particles within R = `radius` of `point`.
inline float kernelDensityAt(const NeighborGrid& grid, Vec3f point, float radius,
                             float normalizer) {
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
