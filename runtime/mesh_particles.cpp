#include "runtime/mesh_particles.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include "base/check.h"
#include "base/random.h"
#include "base/timing.h"
#include "runtime/particle_slots.h"
#include "base/target_clones.h"
#include "runtime/mesh_curvature.h"
#include "runtime/neighbor_sums.h"

namespace kinvis {
namespace {


// Random streams, so that placement, rebirth candidates and headings never share draws.
enum Stream : std::uint64_t { kWander = 1, kPlacement = 2, kRebirth = 16 };


// normalize() for each vector: the same results, in a loop that vectorises.
KINVIS_CLONE_FOR_AVX512 void normalizeEach(std::span<Vec3f> vectors) {
  for (Vec3f& v : vectors) storeComponents(v, normalize(loadComponents(v)));
}

// Each particle's move for the walk, v·dt plus the repulsion displacement c·F·h·dt with |F|
// clamped to maxForce (§3.4; repulsionScale = c·h·dt, 0 when the rule is off), and the
// velocity the walk carries along. A loop that vectorises.
KINVIS_CLONE_FOR_AVX512 void computeDisplacements(std::span<const Vec3f> velocity,
                                                  std::span<const Vec3f> repulsion, float dt,
                                                  float repulsionScale, float maxForce,
                                                  std::span<Vec3f> displacement,
                                                  std::span<Vec3f> carried) {
  const Vec3f* __restrict velocities = velocity.data();
  const Vec3f* __restrict forces = repulsion.data();
  Vec3f* __restrict moves = displacement.data();
  Vec3f* __restrict carries = carried.data();
  for (std::size_t j = 0; j < velocity.size(); ++j) {
    const Vec3f v = loadComponents(velocities[j]);
    const Vec3f force = loadComponents(forces[j]);
    const float magnitude = length(force);
    const float scale =
        magnitude > maxForce ? repulsionScale * (maxForce / magnitude) : repulsionScale;
    storeComponents(moves[j], repulsionScale > 0 ? v * dt + force * scale : v * dt);
    storeComponents(carries[j], v);
  }
}

// After the walk: each carried velocity projected into the plane of the face the particle
// ended on and set to the speed (the velocity before the move is kept when nothing is left
// in the plane), and the particle one step older. A loop that vectorises.
KINVIS_CLONE_FOR_AVX512 void settleVelocities(std::span<Vec3f> velocity,
                                              std::span<const Vec3f> carried,
                                              std::span<const Vec3f> faceNormal, float speed,
                                              std::span<float> age, float dt) {
  Vec3f* __restrict velocities = velocity.data();
  const Vec3f* __restrict carries = carried.data();
  const Vec3f* __restrict normals = faceNormal.data();
  float* __restrict ages = age.data();
  for (std::size_t j = 0; j < velocity.size(); ++j) {
    const Vec3f n0 = loadComponents(normals[j]);
    const Vec3f c = loadComponents(carries[j]);
    const Vec3f v = c - n0 * dot(n0, c);
    const float len = length(v);
    const Vec3f before = loadComponents(velocities[j]);
    storeComponents(velocities[j], len > 0 ? v * (speed / len) : before);
    ages[j] += dt;
  }
}

}  // namespace

struct MeshParticleSystem::ChunkScratch {
  struct Buffers {
    std::vector<Vec3f> previousVelocity, faceNormal, displacement, carried;
    SurfaceWalker::BatchScratch walk;
    std::vector<float> curvature;  // FaceCurvatureTable::sampleEach's scratch
  };
  tbb::enumerable_thread_specific<Buffers> perThread;
};

MeshParticleSystem::~MeshParticleSystem() = default;

void MeshParticles::resize(std::size_t n) {
  face.resize(n);
  barycentric.resize(n);
  position.resize(n);
  velocity.resize(n);
  normal.resize(n);
  age.resize(n);
  deathAge.resize(n);
  density.resize(n);
  curvature.resize(n);
  id.resize(n);
  generation.resize(n);
}

MeshParticleSystem::MeshParticleSystem(const SurfaceMesh& mesh, const VertexCurvature* curvature,
                                       const RuleSet& rules, std::size_t count,
                                       std::uint64_t seed)
    : mesh_(&mesh),
      curvature_(curvature),
      walker_(mesh),
      rules_(rules),
      seed_(seed),
      chunkScratch_(std::make_unique<ChunkScratch>()) {
  KINVIS_CHECK(count > 0);
  KINVIS_CHECK(count < (std::size_t{1} << 32));
  faceAreaPrefix_.resize(mesh.faceCount());
  double sum = 0;
  for (std::size_t f = 0; f < mesh.faceCount(); ++f) {
    sum += mesh.faceAreas()[f];
    faceAreaPrefix_[f] = sum;
  }
  cornerNormals_.resize(3 * mesh.faceCount());
  for (std::size_t f = 0; f < mesh.faceCount(); ++f)
    for (int c = 0; c < 3; ++c) cornerNormals_[3 * f + c] = mesh.vertexNormals()[mesh.triangles()[f][c]];
  spacing_ = std::sqrt(mesh.totalArea() / static_cast<float>(count));
  if (curvature_) {
    curvatureTable_ = FaceCurvatureTable(mesh, *curvature_);
    std::vector<float> magnitudes(curvature_->k1.size());
    for (std::size_t v = 0; v < magnitudes.size(); ++v) magnitudes[v] = std::abs(curvature_->k1[v]);
    if (!magnitudes.empty()) {
      auto middle = magnitudes.begin() + static_cast<std::ptrdiff_t>(magnitudes.size() / 2);
      std::nth_element(magnitudes.begin(), middle, magnitudes.end());
      medianCurvature_ = std::max(*middle, 1e-12f);
    }
  }
  updateScales();
  particles_.resize(count);
  direction_.resize(count);
  flockVelocity_.resize(count);
  repulsion_.resize(count);
  confidence_.resize(count);
  reportedDensity_.resize(count);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count, kParticleGrain), [&](const auto& range) {
    for (std::size_t i = range.begin(); i < range.end(); ++i) {
      particles_.id[i] = static_cast<std::uint32_t>(i);
      particles_.generation[i] = 0;
      placeRandomly(i, kPlacement);
    }
    sampleFields(range.begin(), range.end());
  });
}

void MeshParticleSystem::reorderSlots() {
  MeshParticles& p = particles_;
  reordered_.resize(p.size());
  for (std::uint32_t k = 0; k < p.size(); ++k) reordered_[k] = grid_.particleAt(k);
  const std::span<const std::uint32_t> order(reordered_);
  // The scratch arrays are kept: allocating them anew would page-fault tens of megabytes in at
  // a million particles.
  for (auto* v : {&p.barycentric, &p.position, &p.velocity, &p.normal, &direction_})
    permuteSlots(*v, order, permuteVectors_);
  for (auto* v : {&p.age, &p.deathAge, &p.density, &p.curvature, &confidence_})
    permuteSlots(*v, order, permuteFloats_);
  for (auto* v : {&p.face, &p.id, &p.generation}) permuteSlots(*v, order, permuteIntegers_);
}

void MeshParticleSystem::updateScales() {
  const MotionParams& motion = rules_.motion;
  speed_ = motion.speed * length(mesh_->boundsMax() - mesh_->boundsMin());
  const float radiusInSpacings = std::max(motion.neighborRadius, 0.1f);
  radius_ = radiusInSpacings * spacing_;
  // A uniform distribution of N particles over area A has N/A per unit area; the kernel
  // (1 - d²/R²)² integrates to πR²/3, so this normaliser makes uniform density read 1.
  densityNormalizer_ = 3.0f / (std::numbers::pi_v<float> * radiusInSpacings * radiusInSpacings);
}

void MeshParticleSystem::placeRandomly(std::size_t i, std::uint64_t stream) {
  MeshParticles& p = particles_;
  CounterRandom random(seed_, (stream << 32) | p.id[i], p.generation[i]);
  // Area-uniform: a face by its area, then a uniform point of the triangle.
  // In double: with millions of faces a float running total cannot resolve one face's area.
  const double target =
      (static_cast<double>(random.next() >> 11) * 0x1.0p-53) * faceAreaPrefix_.back();
  const auto it = std::upper_bound(faceAreaPrefix_.begin(), faceAreaPrefix_.end(), target);
  const auto face = static_cast<std::uint32_t>(
      std::min<std::ptrdiff_t>(it - faceAreaPrefix_.begin(),
                               static_cast<std::ptrdiff_t>(faceAreaPrefix_.size()) - 1));
  float u = random.uniform(), v = random.uniform();
  if (u + v > 1) {
    u = 1 - u;
    v = 1 - v;
  }
  p.face[i] = face;
  p.barycentric[i] = {1 - u - v, u, v};
  p.position[i] = mesh_->pointAt(face, p.barycentric[i]);
  // A random heading in the face's plane.
  const float angle = random.uniform(0, 2 * std::numbers::pi_v<float>);
  const float speed = rules_.motion.speed * length(mesh_->boundsMax() - mesh_->boundsMin());
  p.velocity[i] = headingInPlane(mesh_->faceNormals()[face], angle) * speed;
  p.age[i] = 0;
  p.deathAge[i] = -1;
  p.density[i] = 1;
}

void MeshParticleSystem::sampleFields(std::size_t begin, std::size_t end) {
  MeshParticles& p = particles_;
  // The corner normals blended, then normalised in a loop that vectorises.
  for (std::size_t i = begin; i < end; ++i) {
    const Vec3f* n = &cornerNormals_[3 * std::size_t{p.face[i]}];
    const Vec3f b = loadComponents(p.barycentric[i]);
    storeComponents(p.normal[i], n[0] * b.x + n[1] * b.y + n[2] * b.z);
  }
  normalizeEach(slice(p.normal, begin, end));
  if (curvature_) {
    std::vector<float>& scratch = chunkScratch_->perThread.local().curvature;
    scratch.resize((end - begin) * FaceCurvatureTable::kScratchPerSample);
    curvatureTable_.sampleEach(slice(p.face, begin, end), slice(p.barycentric, begin, end),
                               slice(direction_, begin, end), slice(confidence_, begin, end),
                               slice(p.curvature, begin, end), scratch);
  } else {
    std::fill(direction_.begin() + static_cast<std::ptrdiff_t>(begin),
              direction_.begin() + static_cast<std::ptrdiff_t>(end), Vec3f{});
    std::fill(confidence_.begin() + static_cast<std::ptrdiff_t>(begin),
              confidence_.begin() + static_cast<std::ptrdiff_t>(end), 0.0f);
    std::fill(p.curvature.begin() + static_cast<std::ptrdiff_t>(begin),
              p.curvature.begin() + static_cast<std::ptrdiff_t>(end), 0.0f);
  }
}

float MeshParticleSystem::reportedDivisor(std::size_t i, Vec3f eye) const {
  // §3.4: density "reported" lower at high curvature or on front-facing surface, so that
  // fewer particles die there and more are reborn there.
  const MeshParticles& p = particles_;
  const DensityRule& rule = rules_.density;
  float divisor = 1;
  if (rule.curvatureBias > 0) divisor += rule.curvatureBias * p.curvature[i] / medianCurvature_;
  if (rule.frontBias > 0) {
    const float facing = dot(p.normal[i], normalize(eye - p.position[i]));
    divisor += rule.frontBias * std::max(facing, 0.0f);
  }
  return divisor;
}

void MeshParticleSystem::rebirth(std::size_t i, int candidates, float meanDensity, Vec3f eye) {
  MeshParticles& p = particles_;
  // Reborn where density is below the mean (§3.4): the first of `candidates` random points
  // that is, or the sparsest of them.
  ++p.generation[i];
  SurfacePoint best;
  Vec3f bestVelocity;
  float bestDensity = 0;
  for (int c = 0; c < candidates; ++c) {
    placeRandomly(i, kRebirth + static_cast<std::uint64_t>(c));
    sampleFields(i, i + 1);
    const float d = densityAt(p.position[i]) / reportedDivisor(i, eye);
    if (c == 0 || d < bestDensity) {
      best = {p.face[i], p.barycentric[i]};
      bestVelocity = p.velocity[i];  // a heading drawn in that candidate's face
      bestDensity = d;
    }
    if (d < meanDensity) break;
  }
  p.face[i] = best.face;
  p.barycentric[i] = best.barycentric;
  p.position[i] = mesh_->pointAt(best.face, best.barycentric);
  p.velocity[i] = bestVelocity;
  sampleFields(i, i + 1);
  p.density[i] = densityAt(p.position[i]);
}

float MeshParticleSystem::densityAt(Vec3f point) const {
  return kernelDensityAt(grid_, point, radius_, densityNormalizer_);
}

StepStatistics MeshParticleSystem::step(float dt, const StepView& view) {
  KINVIS_CHECK(dt > 0);
  MeshParticles& p = particles_;
  const std::size_t n = p.size();
  const RuleSet& rules = rules_;
  ++stepCount_;
  updateScales();
  const bool needNeighbors = rules.flock.enabled || rules.repulsion.enabled || rules.density.enabled;
  const auto start = std::chrono::steady_clock::now();
  reordered_.clear();
  if (needNeighbors) {
    grid_.build(p.position, radius_);
    // Particles drift apart in memory as they move; putting the slots back in grid order now
    // and then keeps every pass over them cache-friendly (neighbours, faces, fields).
    if (stepCount_ % kReorderInterval == 1) {
      reorderSlots();
      // Slot k now holds grid entry k: the grid stays valid with itself as the order.
      grid_.renumberInGridOrder();
    }
  }

  const double gridDone = secondsSince(start);
  // Neighbour sums: flock velocity, repulsion force, density, in one pass over neighbours.
  if (needNeighbors)
    neighborSums_.compute(grid_, p.velocity, {radius_, spacing_, densityNormalizer_},
                          {flockVelocity_, repulsion_, p.density});

  const double neighborsDone = secondsSince(start);
  // Velocity rules, in the order: random, curvature (§3.2), flock and preferred direction
  // (§3.3), then the speed renormalisation of §3.1; then the move along the surface with the
  // repulsion displacement P += c·F·h·dt (§3.4). One pass, so that a chunk's particles come
  // from memory once, with the rules' scratch in a per-thread buffer that stays in cache.
  const float wanderAngle = rules.random.wander * std::sqrt(dt);
  const float curvatureWeight = stepWeight(rules.curvature.s, dt);
  const float flockWeight = stepWeight(rules.flock.k, dt);
  const float preferredWeight = stepWeight(rules.preferred.k, dt);
  const float repulsionScale = rules.repulsion.enabled ? rules.repulsion.c * spacing_ * dt : 0;
  const float maxForce = rules.repulsion.maxForce;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kParticleGrain), [&](const auto& range) {
    const std::size_t b = range.begin(), e = range.end();
    ChunkScratch::Buffers& scratch = chunkScratch_->perThread.local();
    scratch.previousVelocity.assign(p.velocity.begin() + static_cast<std::ptrdiff_t>(b),
                                    p.velocity.begin() + static_cast<std::ptrdiff_t>(e));
    // Rules project with the face normal, the plane the velocity lives in.
    scratch.faceNormal.resize(e - b);
    for (std::size_t i = b; i < e; ++i) scratch.faceNormal[i - b] = mesh_->faceNormals()[p.face[i]];
    const std::span<const Vec3f> faceNormal(scratch.faceNormal);
    auto velocity = slice(p.velocity, b, e);
    if (rules.random.enabled)
      applyRandomMotion(velocity, faceNormal, slice(p.id, b, e), wanderAngle,
                        mix64(seed_ ^ kWander), stepCount_);
    if (rules.curvature.enabled && curvature_)
      applyCurvatureFollowing(velocity, slice(direction_, b, e), slice(confidence_, b, e),
                              curvatureWeight, speed_);
    // Neighbours' velocities lie in their own tangent planes; renormalizeSpeed takes the
    // normal component of the blend off, which is the same as projecting vf first.
    if (rules.flock.enabled) applyFlocking(velocity, slice(flockVelocity_, b, e), flockWeight);
    if (rules.preferred.enabled)
      applyPreferredDirection(velocity, faceNormal, rules.preferred.direction, preferredWeight,
                              speed_);
    renormalizeSpeed(velocity, scratch.previousVelocity, faceNormal, speed_);

    // One walk for both displacements, v·dt and the repulsion's: they lie in the same tangent
    // plane.
    const std::size_t m = e - b;
    scratch.displacement.resize(m);
    scratch.carried.resize(m);
    computeDisplacements(velocity, slice(repulsion_, b, e), dt, repulsionScale, maxForce,
                         scratch.displacement, scratch.carried);
    walker_.walkEach(slice(p.face, b, e), slice(p.barycentric, b, e), scratch.displacement,
                     scratch.carried, scratch.walk);
    // Positions and the normals of the faces the walk ended on (loads by face index), then
    // the carried velocities settled in those faces' planes.
    const auto faceNormals = mesh_->faceNormals();
    for (std::size_t j = 0; j < m; ++j) {
      const std::size_t i = b + j;
      const std::uint32_t f = p.face[i];
      storeComponents(p.position[i], mesh_->pointAt(f, loadComponents(p.barycentric[i])));
      storeComponents(scratch.faceNormal[j], loadComponents(faceNormals[f]));
    }
    settleVelocities(velocity, scratch.carried, scratch.faceNormal, speed_, slice(p.age, b, e),
                     dt);
    sampleFields(b, e);
  });

  StepStatistics stats;
  const double moveDone = secondsSince(start);
  stats.gridSeconds = gridDone;
  stats.neighborSeconds = neighborsDone - gridDone;
  stats.moveSeconds = moveDone - neighborsDone;
  if (!rules.density.enabled) {
    // Particles already fading out finish dying and are reborn even after the rule is turned
    // off, so none is left invisible.
    for (std::size_t i = 0; i < n; ++i) {
      if (p.deathAge[i] >= 0 && p.age[i] - p.deathAge[i] >= rules.density.fadeTime) {
        ++p.generation[i];
        placeRandomly(i, kRebirth);
        sampleFields(i, i + 1);
        ++stats.births;
      }
    }
    return stats;
  }

  // Density lifetimes (§3.4), on the densities measured at the start of the step.
  const DensityRule& rule = rules.density;
  Vec3f eye = view.eye;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kParticleGrain), [&](const auto& range) {
    for (std::size_t i = range.begin(); i < range.end(); ++i)
      reportedDensity_[i] = p.density[i] / reportedDivisor(i, eye);
  });
  // A deterministic reduction: the same sum, to the bit, on any thread count.
  const double reportedSum = tbb::parallel_deterministic_reduce(
      tbb::blocked_range<std::size_t>(0, n, kParticleGrain), 0.0,
      [&](const auto& range, double sum) {
        for (std::size_t i = range.begin(); i < range.end(); ++i) sum += reportedDensity_[i];
        return sum;
      },
      [](double a, double b) { return a + b; });
  const auto meanReported = static_cast<float>(reportedSum / static_cast<double>(n));
  stats.meanDensity = meanReported;
  const float deathThreshold = rule.deathFactor * meanReported;
  const float fadeTime = std::max(rule.fadeTime, 0.0f);
  const int candidates = std::max(rule.candidates, 1);
  // Each slot's fate depends on its own state and the grid (built before the move, so
  // unchanged here), and rebirth positions come from per-slot counters: slots are independent,
  // and the result does not depend on the order or the thread count.
  using Counts = std::pair<std::size_t, std::size_t>;  // deaths started, births
  const Counts counts = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, n, kParticleGrain), Counts{0, 0},
      [&](const auto& range, Counts total) {
        for (std::size_t i = range.begin(); i < range.end(); ++i) {
          if (p.deathAge[i] < 0) {
            if (p.age[i] >= rule.minAge && reportedDensity_[i] > deathThreshold) {
              p.deathAge[i] = p.age[i];
              ++total.first;
            }
            continue;
          }
          if (p.age[i] - p.deathAge[i] < fadeTime) continue;
          rebirth(i, candidates, meanReported, eye);
          ++total.second;
        }
        return total;
      },
      [](Counts a, Counts b) { return Counts{a.first + b.first, a.second + b.second}; });
  const std::size_t deaths = counts.first, births = counts.second;
  stats.deathsStarted = deaths;
  stats.births = births;
  stats.lifetimeSeconds = secondsSince(start) - moveDone;
  return stats;
}

ParticleState MeshParticleSystem::state() const {
  const MeshParticles& p = particles_;
  return {p.position, p.normal, p.velocity, p.age, p.density, p.curvature, {}, p.generation};
}

void MeshParticleSystem::fadeAlpha(std::span<float> alpha) const {
  fadeAlphas(particles_.age, particles_.deathAge, rules_.density.fadeTime, alpha);
}

}  // namespace kinvis
