#include "runtime/particles/mesh_particles.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include "base/check.h"
#include "base/random.h"
#include "base/target_clones.h"
#include "base/timing.h"
#include "runtime/particles/neighbor_sums.h"
#include "runtime/particles/particle_slots.h"
#include "runtime/surface/mesh_curvature.h"

namespace kinvis {
namespace {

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

MeshParticleSystem::MeshParticleSystem(const SurfaceMesh& mesh, const VertexCurvature* curvature,
                                       const RuleSet& rules, std::size_t count, std::uint64_t seed)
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
    for (int c = 0; c < 3; ++c)
      cornerNormals_[3 * f + c] = mesh.vertexNormals()[mesh.triangles()[f][c]];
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
  flockVelocity_.resize(count);
  repulsion_.resize(count);
  reportedDensity_.resize(count);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count, kParticleGrain),
                    [&](const auto& range) {
                      for (std::size_t i = range.begin(); i < range.end(); ++i) {
                        particles_.id[i] = static_cast<std::uint32_t>(i);
                        particles_.generation[i] = 0;
                        placeRandomly(i, kPlacementStream);
                      }
                      sampleFields(range.begin(), range.end());
                    });
}

std::vector<std::int64_t> MeshParticleSystem::resize(std::size_t count) {
  KINVIS_CHECK(count > 0 && count < (std::size_t{1} << 32));
  const std::size_t before = particles_.size();
  std::vector<std::int64_t> from = resizeSlots(particles_, count);
  flockVelocity_.resize(count);
  repulsion_.resize(count);
  reportedDensity_.resize(count);
  spacing_ = std::sqrt(mesh_->totalArea() / static_cast<float>(count));
  updateScales();
  for (std::size_t i = before; i < count; ++i) placeRandomly(i, kPlacementStream);
  if (count > before) sampleFields(before, count);
  return from;
}

void MeshParticleSystem::updateScales() {
  scales_ =
      particleScales(rules_.motion, length(mesh_->boundsMax() - mesh_->boundsMin()), spacing_);
}

void MeshParticleSystem::placeRandomly(std::size_t i, std::uint64_t stream) {
  MeshParticles& p = particles_;
  CounterRandom random(seed_, (stream << 32) | p.id[i], p.generation[i]);
  // Area-uniform: a face by its area, then a uniform point of the triangle.
  // In double: with millions of faces a float running total cannot resolve one face's area.
  const double target =
      (static_cast<double>(random.next() >> 11) * 0x1.0p-53) * faceAreaPrefix_.back();
  const auto it = std::upper_bound(faceAreaPrefix_.begin(), faceAreaPrefix_.end(), target);
  const auto face = static_cast<std::uint32_t>(std::min<std::ptrdiff_t>(
      it - faceAreaPrefix_.begin(), static_cast<std::ptrdiff_t>(faceAreaPrefix_.size()) - 1));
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
  p.velocity[i] = headingInPlane(mesh_->faceNormals()[face], angle) * scales_.speed;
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
                               slice(p.direction, begin, end), slice(p.confidence, begin, end),
                               slice(p.curvature, begin, end), scratch);
  } else {
    std::fill(p.direction.begin() + static_cast<std::ptrdiff_t>(begin),
              p.direction.begin() + static_cast<std::ptrdiff_t>(end), Vec3f{});
    std::fill(p.confidence.begin() + static_cast<std::ptrdiff_t>(begin),
              p.confidence.begin() + static_cast<std::ptrdiff_t>(end), 0.0f);
    std::fill(p.curvature.begin() + static_cast<std::ptrdiff_t>(begin),
              p.curvature.begin() + static_cast<std::ptrdiff_t>(end), 0.0f);
  }
}

float MeshParticleSystem::reportedDivisor(std::size_t i, Vec3f eye) const {
  const MeshParticles& p = particles_;
  return densityBiasDivisor(rules_.density, p.curvature[i], medianCurvature_, [&] {
    return std::max(dot(p.normal[i], normalize(eye - p.position[i])), 0.0f);
  });
}

void MeshParticleSystem::rebirth(std::size_t i, int candidates, float meanDensity, Vec3f eye) {
  MeshParticles& p = particles_;
  ++p.generation[i];
  SurfacePoint best;
  Vec3f bestVelocity;  // a heading drawn in that candidate's face
  const bool holdsBest = rebirthAtSparsest(
      candidates, meanDensity,
      [&](int c) {
        placeRandomly(i, kRebirthStream + static_cast<std::uint64_t>(c));
        sampleFields(i, i + 1);
        return densityAt(p.position[i]) / reportedDivisor(i, eye);
      },
      [&] {
        best = {p.face[i], p.barycentric[i]};
        bestVelocity = p.velocity[i];
      });
  if (!holdsBest) {
    p.face[i] = best.face;
    p.barycentric[i] = best.barycentric;
    p.position[i] = mesh_->pointAt(best.face, best.barycentric);
    p.velocity[i] = bestVelocity;
    sampleFields(i, i + 1);
  }
  p.density[i] = densityAt(p.position[i]);
}

float MeshParticleSystem::densityAt(Vec3f point) const {
  return kernelDensityAt(grid_, point, scales_.radius, scales_.densityNormalizer);
}

StepStatistics MeshParticleSystem::step(float dt, const StepView& view) {
  KINVIS_CHECK(dt > 0);
  MeshParticles& p = particles_;
  const std::size_t n = p.size();
  const RuleSet& rules = rules_;
  ++stepCount_;
  updateScales();
  const float speed = scales_.speed;
  const bool needNeighbors = needsNeighbors(rules);
  const auto start = std::chrono::steady_clock::now();
  if (needNeighbors) grid_.build(p.position, scales_.radius);
  slotOrder_.update(p, needNeighbors ? &grid_ : nullptr, stepCount_);

  const double gridDone = secondsSince(start);
  // Neighbour sums: flock velocity, repulsion force, density, in one pass over neighbours.
  if (needNeighbors)
    neighborSums_.compute(grid_, p.velocity, {scales_.radius, spacing_, scales_.densityNormalizer},
                          {flockVelocity_, repulsion_, p.density});

  const double neighborsDone = secondsSince(start);
  // The velocity rules (applySteering), then the speed renormalisation of §3.1 in the face's
  // plane; then the move along the surface with the repulsion displacement P += c·F·h·dt
  // (§3.4). One pass, so that a chunk's particles come from memory once, with the rules'
  // scratch in a per-thread buffer that stays in cache.
  const SteeringWeights weights = steeringWeights(rules, dt);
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
    // Neighbours' velocities lie in their own tangent planes; renormalizeSpeed takes the
    // normal component of the flock blend off, which is the same as projecting vf first.
    SteeringInputs inputs{.randomPlane = faceNormal,
                          .id = slice(p.id, b, e),
                          .flockVelocity = slice(flockVelocity_, b, e),
                          .preferredPlane = faceNormal};
    if (curvature_) {
      inputs.direction = slice(p.direction, b, e);
      inputs.confidence = slice(p.confidence, b, e);
    }
    applySteering(velocity, inputs, rules, weights, seed_, stepCount_, speed);
    renormalizeSpeed(velocity, scratch.previousVelocity, faceNormal, speed);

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
    settleVelocities(velocity, scratch.carried, scratch.faceNormal, speed, slice(p.age, b, e), dt);
    sampleFields(b, e);
  });

  StepStatistics stats;
  const double moveDone = secondsSince(start);
  stats.gridSeconds = gridDone;
  stats.neighborSeconds = neighborsDone - gridDone;
  stats.moveSeconds = moveDone - neighborsDone;
  const DensityRule& rule = rules.density;
  const float fadeTime = std::max(rule.fadeTime, 0.0f);
  if (!rule.enabled) {
    // Particles already fading out finish dying and are reborn even after the rule is turned
    // off, so none is left invisible.
    stats.births = applyLifetimes(p.age, p.deathAge, {}, {.deaths = false, .fadeTime = fadeTime},
                                  [&](std::size_t i) {
                                    ++p.generation[i];
                                    placeRandomly(i, kRebirthStream);
                                    sampleFields(i, i + 1);
                                  })
                       .births;
    return stats;
  }

  // Density lifetimes (§3.4), on the densities measured at the start of the step.
  const Vec3f eye = view.eye;
  const float meanReported = reportDensities(
      p.density, [&](std::size_t i) { return reportedDivisor(i, eye); }, reportedDensity_);
  stats.meanDensity = meanReported;
  const int candidates = std::max(rule.candidates, 1);
  // The grid was built before the move, so it is the same for every slot's rebirth here.
  const LifetimeCounts counts =
      applyLifetimes(p.age, p.deathAge, reportedDensity_,
                     {.minAge = rule.minAge,
                      .deathThreshold = rule.deathFactor * meanReported,
                      .fadeTime = fadeTime},
                     [&](std::size_t i) { rebirth(i, candidates, meanReported, eye); });
  stats.deathsStarted = counts.deathsStarted;
  stats.births = counts.births;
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
