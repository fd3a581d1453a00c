// Particles flowing over a triangle mesh (Lum et al. 2002, §3): the particle set as a struct of
// arrays and the system that advances it one step at a time under a RuleSet.
//
// The number of particle slots never changes. A particle chosen to die by the density rule
// fades out, then its slot is reborn elsewhere and fades in, so births and deaths never pop
// and no step allocates.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "base/vec.h"
#include "runtime/particles/kinetic_system.h"
#include "runtime/particles/neighbor_grid.h"
#include "runtime/particles/neighbor_sums.h"
#include "runtime/particles/particle_rules.h"
#include "runtime/particles/particle_slots.h"
#include "runtime/surface/face_curvature_table.h"
#include "runtime/surface/mesh_curvature.h"
#include "runtime/surface/surface_mesh.h"
#include "runtime/surface/surface_walk.h"

namespace kinvis {

// The particle set, one array per field (particle_slots.h: the list declares, resizes and
// permutes them all).
#define KINVIS_MESH_PARTICLE_FIELDS(X)                                                            \
  X(std::uint32_t, face)                                                                          \
  X(Vec3f, barycentric)                                                                           \
  X(Vec3f, position)           /* world space, kept equal to the face point */                    \
  X(Vec3f, velocity)           /* world space, tangent to the face, |v| = the rule set's speed */ \
  X(Vec3f, normal)             /* the surface normal at the particle (interpolated) */            \
  X(float, age)                /* seconds since (re)birth */                                      \
  X(float, deathAge)           /* age at which fading out began; negative while alive */          \
  X(float, density)            /* last reported density (1 = uniform) */                          \
  X(float, curvature)          /* |k1| at the particle, for colour and density bias */            \
  X(Vec3f, direction)          /* first principal direction at the particle (zero: none) */       \
  X(float, confidence)         /* of the direction, (|k1| - |k2|) / (|k1| + |k2|) */              \
  X(std::uint32_t, id)         /* slot number, the key of every random draw for this slot */      \
  X(std::uint32_t, generation) /* births of this slot so far */

struct MeshParticles {
  KINVIS_PARTICLE_FIELD_MEMBERS(KINVIS_MESH_PARTICLE_FIELDS);
  std::size_t size() const { return face.size(); }
};

class MeshParticleSystem final : public KineticSystem {
 public:
  // `curvature` may be null when the curvature rule and bias are off. mesh and curvature must
  // outlive the system.
  MeshParticleSystem(const SurfaceMesh& mesh, const VertexCurvature* curvature,
                     const RuleSet& rules, std::size_t count, std::uint64_t seed);
  ~MeshParticleSystem();

  void setRules(const RuleSet& rules) override { rules_ = rules; }
  std::vector<std::int64_t> resize(std::size_t count) override;
  const RuleSet& rules() const { return rules_; }

  // Advances every particle by dt seconds.
  StepStatistics step(float dt, const StepView& view = {});

  const MeshParticles& particles() const { return particles_; }
  // Opacity of each particle from its birth and death fades, in [0, 1].
  void fadeAlpha(std::span<float> alpha) const override;

  void advance(float dt, const StepView& view) override { step(dt, view); }
  ParticleState state() const override;

  // When the last step moved particles to other slots (it does now and then, to keep memory
  // access local), the permutation: slot k now holds what slot reordered()[k] held. Empty
  // otherwise. Callers that keep per-slot data (colours, trails) apply it too.
  std::span<const std::uint32_t> reordered() const override { return slotOrder_.reordered(); }

  float spacing() const override { return spacing_; }      // h, world units
  float speed() const override { return scales_.speed; }   // world units per second
  float neighborRadius() const { return scales_.radius; }  // world units
  std::uint64_t stepCount() const { return stepCount_; }
  const NeighborGrid& grid() const { return grid_; }

 private:
  void updateScales();
  void placeRandomly(std::size_t i, std::uint64_t stream);
  void sampleFields(std::size_t begin, std::size_t end);
  float densityAt(Vec3f point) const;
  float reportedDivisor(std::size_t i, Vec3f eye) const;
  void rebirth(std::size_t i, int candidates, float meanDensity, Vec3f eye);

  const SurfaceMesh* mesh_;
  const VertexCurvature* curvature_;
  SurfaceWalker walker_;
  FaceCurvatureTable curvatureTable_;
  RuleSet rules_;
  std::uint64_t seed_;
  std::uint64_t stepCount_ = 0;
  std::vector<double> faceAreaPrefix_;  // cumulative face areas, for area-uniform placement
  // The vertex normals at each face's corners, face by face: the normal a particle samples
  // every step, read without going through the face's vertex indices.
  std::vector<Vec3f> cornerNormals_;
  float spacing_ = 0, medianCurvature_ = 1;
  ParticleScales scales_;
  MeshParticles particles_;
  NeighborGrid grid_;
  NeighborSums neighborSums_;
  // Per-step scratch, one entry per particle.
  std::vector<Vec3f> flockVelocity_, repulsion_;
  std::vector<float> reportedDensity_;
  SlotOrder slotOrder_;
  // Per-thread scratch of the rules and move pass, one chunk of particles long.
  struct ChunkScratch;
  std::unique_ptr<ChunkScratch> chunkScratch_;
};

}  // namespace kinvis
