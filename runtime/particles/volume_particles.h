// Particles flowing over the surfaces of interest inside a scalar volume (issue 4; Lum et al.
// 2002, §3 for volumes): the opaque, high-gradient isosurfaces of a kinvis store, read through
// a BrickCache. No mesh holds the particles there, so each step removes the velocity's
// component along the gradient (in proportion to its strength) and pulls each particle gently
// back to the isosurface it was born on; the other rules (curvature following with the
// store's first principal direction, flocking, preferred direction, repulsion, density
// lifetimes) work as on meshes, with density reported higher in transparent regions.
//
// A step never waits on I/O (Io::kAsync): the particles' bricks are looked up once per step,
// particles whose brick is not resident sample the finest resident coarser level, and the
// missing bricks are requested in order of need: first the bricks particles are in (the most
// crowded first), then those they are heading for (VolumeRule::lookAheadSeconds). Io::kSync
// waits for the requested bricks instead, so that a run is reproducible to the bit whenever
// its bricks fit the cache (tests, golden images).
//
// The number of particle slots never changes; births and deaths fade, as on meshes.
#pragma once

#include <atomic>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "base/interrupt.h"
#include "base/vec.h"
#include "runtime/bricks/brick_cache.h"
#include "runtime/bricks/volume_sampler.h"
#include "runtime/bricks/volume_seeder.h"
#include "runtime/particles/kinetic_system.h"
#include "runtime/particles/neighbor_grid.h"
#include "runtime/particles/neighbor_sums.h"
#include "runtime/particles/particle_rules.h"
#include "runtime/particles/particle_slots.h"

namespace kinvis {

// The particle set, one array per field (particle_slots.h: the list declares, resizes and
// permutes them all).
#define KINVIS_VOLUME_PARTICLE_FIELDS(X)                                                        \
  X(Vec3f, position)   /* world space */                                                        \
  X(Vec3f, velocity)   /* world space, |v| = the rule set's speed */                            \
  X(Vec3f, normal)     /* -ĝ, the isosurface's normal toward lower values; zero where g = 0 */ \
  X(Vec3f, gradient)   /* the scalar's gradient at the particle */                              \
  X(float, age)        /* seconds since (re)birth */                                            \
  X(float, deathAge)   /* age at which fading out began; negative while alive */                \
  X(float, density)    /* last measured density (1 = uniform) */                                \
  X(float, curvature)  /* |k1| */                                                               \
  X(Vec3f, direction)  /* the store's first principal direction at the particle */              \
  X(float, confidence) /* of the direction, (|k1| - |k2|) / (|k1| + |k2|) */                    \
  X(float, gradientMagnitude)                                                                   \
  X(float, opacity)                                                                             \
  X(float, scalar)                                                                              \
  X(float, target)      /* the scalar at birth: the isosurface the particle keeps to */         \
  X(std::int8_t, level) /* the store level sampled, -1 when none could be */                    \
  X(std::uint32_t, id)                                                                          \
  X(std::uint32_t, generation)

struct VolumeParticles {
  KINVIS_PARTICLE_FIELD_MEMBERS(KINVIS_VOLUME_PARTICLE_FIELDS);
  std::size_t size() const { return position.size(); }
};

// What a step saw of the store, besides StepStatistics.
struct VolumeStepStatistics : StepStatistics {
  std::size_t fineSamples = 0;     // particles that sampled the level assigned to them
  std::size_t coarserSamples = 0;  // particles that fell back to a coarser level
  // Issue 15: particles that sampled the level the view wants where they are or a finer one
  // (the budget may assign a coarser one; a prefetch for the view expected ahead a finer one),
  // and the particles that sampled each level, finest first.
  std::size_t wantedSamples = 0;
  std::vector<std::size_t> levelSamples;
  // The bricks the budget keeps for the view, per level (empty without a view).
  std::vector<std::size_t> keptBricks;
  // The same for the particles the view sees (in its frustum, and in front: not behind a
  // nearer surface in their part of the screen); all zero without a view.
  std::size_t visibleParticles = 0, visibleWantedSamples = 0;
  std::vector<std::size_t> visibleLevelSamples;
  std::size_t lostParticles = 0;  // outside the volume or in a transparent region: reborn
  std::size_t lostBirths = 0;     // births that found no opaque place (lost again next step)
  std::size_t offViewDeaths = 0;  // deaths started off screen, to be reborn in view
  std::size_t birthsInView = 0;   // of the births under a view, those placed in it
  // At the first step a view sees (rules.volume.viewWeight > 0): the particles it did not see,
  // placed again where it looks.
  std::size_t seededForView = 0;
  std::size_t bricksRequested = 0;  // bricks queued for the reader threads this step
  double sampleSeconds = 0;         // looking bricks up and sampling them
};

class VolumeParticleSystem final : public KineticSystem {
 public:
  enum class Io { kAsync, kSync };

  // `cache` must outlive the system. The particles are seeded with density proportional to
  // opacity × |g| (VolumeSeeder::Weight::kOpacityGradient: on the boundaries inside the opaque
  // regions); throws InputError when the store holds no opacity at all.
  // Seeding never thrashes the cache: where the level's opaque bricks outnumber what the budget
  // holds, particles the coarse seeding put outside the fine bricks it fetched are placed again
  // in resident bricks only (those no resident brick takes sample a coarser level until
  // rebirth finds them a place), so seeding reads at most two budgets' worth of bricks.
  // `interrupter` (null: never) is asked between its stages and while it waits for bricks:
  // CancelledError unwinds it.
  VolumeParticleSystem(BrickCache& cache, const RuleSet& rules, std::size_t count,
                       std::uint64_t seed, Io io = Io::kAsync,
                       const Interrupter* interrupter = nullptr);
  ~VolumeParticleSystem();

  void setRules(const RuleSet& rules) override;
  std::vector<std::int64_t> resize(std::size_t count) override;
  const RuleSet& rules() const { return rules_; }

  // The finest level whose stored bricks fit half of the cache's budget (level 0 if all do,
  // the coarsest if none does): the working set of particles spread over a whole surface.
  static int autoLevel(const BrickCache& cache);

  // Issue 12: every particle keeps to the isosurface of `value` (the one the context shows),
  // not to the one it was born on. Particles farther from it than kIsosurfaceBand voxel
  // spacings (by |s - value| / |g|) are placed again, up to kIsosurfaceTries times, now and at
  // each rebirth, so none floats where the shown surface is not. NaN goes back to each
  // particle's own birth value (the default).
  void keepToIsosurface(float value, const Interrupter* interrupter = nullptr);
  float isosurfaceKept() const { return fixedTarget_; }
  static constexpr float kIsosurfaceBand = 2;
  static constexpr int kIsosurfaceTries = 16;

  // After BrickCache::setTransferFunction: births follow the new opacity from now on, and
  // every particle now where it is transparent fades and is reborn on the new surfaces at the
  // next step (as any particle lost to the surfaces is). Particles that stay keep their
  // isosurface.
  void transferChanged();
  // Whether any stored brick is opaque (there is somewhere to be born).
  bool hasOpacity() const { return !seeder_.empty() || !coarseSeeder_.empty(); }

  // Advances every particle by dt seconds.
  VolumeStepStatistics step(float dt, const StepView& view = {});

  const VolumeParticles& particles() const { return particles_; }
  void fadeAlpha(std::span<float> alpha) const override;
  // As MeshParticleSystem::reordered.
  std::span<const std::uint32_t> reordered() const override { return slotOrder_.reordered(); }
  void advance(float dt, const StepView& view) override { lastStep_ = step(dt, view); }
  // With a level of detail from the view: the bricks the expected view will want at the
  // particles it sees compete for the budget beside those of the view now (each brick at the
  // finer of the two levels, nearer to either eye first), so they are read before the camera
  // gets there.
  void expectView(const std::optional<StepView>& view) override { aheadView_ = view; }
  ParticleState state() const override;
  // What the last advance() saw.
  const VolumeStepStatistics& lastStep() const { return lastStep_; }

  int level() const { return level_; }  // the finest level sampled
  // Issue 15: the point the last step's view looks at on the surfaces it sees: along its axis,
  // at the median depth of the nearest particles in the tiles of the middle third of the
  // screen each way; nullopt before a view has seen particles there.
  std::optional<Vec3f> viewFocus() const;
  Vec3f boundsMin() const { return boundsMin_; }  // the volume's world domain
  Vec3f boundsMax() const { return boundsMax_; }
  float spacing() const override { return spacing_; }  // h, world units, estimated
  float speed() const override { return scales_.speed; }
  float neighborRadius() const { return scales_.radius; }
  float medianGradient() const { return medianGradient_; }
  std::uint64_t stepCount() const { return stepCount_; }

 private:
  struct Resolved;
  void updateScales();
  void estimateSpacing();
  // What a view sees of the particles: its screen in tiles, and per tile the depth of the
  // nearest particle; a particle more than a tenth deeper than that lies behind a nearer
  // surface.
  struct Sight {
    StepView view;
    int rows = 0, columns = 0;
    std::vector<float> front;
    // The point's tile and depth, or -1 outside the frustum.
    int tileOf(Vec3f point, float& depth) const;
    // The deepest a point may be in a tile whose nearest particle is at depth `nearest` and
    // still be in front.
    float deepestInFront(float nearest) const;
    // Whether `point` is in the frustum and in front in its tile (a tile without particles
    // has nothing in front).
    bool inFront(Vec3f point) const;
    // Whether some of the box may be in front: false only when the whole box lies behind the
    // front of every tile it covers.
    bool mayBeInFront(Vec3f low, Vec3f high) const;
  };
  // `sight` of `view` from the particles now, and whether it sees each: in its frustum and in
  // front.
  void markSeen(const StepView& view, Sight& sight, std::vector<std::uint8_t>& seen) const;
  // Whether the view lifetimes weigh by sees `point`: in its frustum widened by the margin,
  // and, where this step's sight of the particles is known, in front in its tile.
  bool inSight(Vec3f point) const;
  // Whether the view lifetimes weigh by shows `point`: on its screen (no margin), and in
  // front in its tile where this step's sight is known.
  bool onScreen(Vec3f point) const;
  // Which side of the isosurfaces faces the view (frontSide_) from the particles it sees.
  void learnFrontSide(const StepView& view, const std::vector<std::uint8_t>& seen);
  // sight_ and the particles' seen flags of this step from `view`, and the front side.
  void seeNow(const StepView& view);
  // Whether sight_ is this step's.
  bool sightKnown() const { return sightStep_ == stepCount_ && !sight_.front.empty(); }
  // The back face weight's divisor of particle i's reported density (rules.volume.backFaceWeight).
  float faceDivisor(std::size_t i) const;
  // The level each particle is to sample (Resolved::wanted, ::assigned), from the view.
  void assignLevels(const StepView* view);
  int coarsestLevel() const { return static_cast<int>(meta_.levels.size()) - 1; }
  // The finest level the view may choose: level 0, or the level rules.volume.level forces.
  int lodFinest() const { return rules_.volume.level >= 0 ? level_ : 0; }
  void sampleFields(VolumeStepStatistics& stats, const StepView* view = nullptr);
  void requestBricks(VolumeStepStatistics& stats);
  void sampleOne(std::size_t i);
  // Writes a sample's fields into slot i (all but the level).
  void keepSample(std::size_t i, const VolumeSample& s);
  void place(std::size_t i, std::uint64_t stream, bool initial);
  float densityAt(Vec3f point) const;
  // A rebirth candidate's density, to compare with the mean reported one: the mean reported
  // density (this step's, reportedDensity_) of the particles in the grid cell `point` lies in,
  // zero in an empty cell. One cell's look-up instead of a kernel sum over 27 cells, the
  // candidates' largest cost (benchmarks/README.md); the born particle's own density is then
  // the kernel sum.
  float cellDensity(Vec3f point) const;
  float reportedDivisor(std::size_t i, Vec3f eye) const;
  // The view's share of the reported density's divisor at `point` (1 without a view).
  float viewDivisor(Vec3f point) const;
  void rebirth(std::size_t i, int candidates, float meanDensity, bool gridBuilt);
  // The seeders' draws for births: focused on the bricks the view sees (when there is one),
  // and held to the resident bricks while streaming; unfocusSeeders() undoes both.
  void focusSeedersOnView();
  void unfocusSeeders();
  // Whether slot i (sampled) is too far from the isosurface kept to; false when none is.
  bool offIsosurface(std::size_t i) const;
  // Places slot i again until it is near the isosurface kept to (or out of tries).
  void placeNearIsosurface(std::size_t i);

  BrickCache& cache_;
  const store::StoreMetadata& meta_;
  RuleSet rules_;
  std::uint64_t seed_;
  Io io_;
  int level_ = 0;
  std::size_t requestLimit_ =
      0;                 // bricks a step may queue: what the budget holds beyond the pinned level
  VolumeSeeder seeder_;  // at level_
  VolumeSeeder coarseSeeder_;  // at the pinned coarsest level: never waits
  // Issue 15: whether the last step's levels came from the view, and the births' seeder at the
  // finest level the view may choose (when finer than level_).
  bool lodActive_ = false;
  // The view this step's lifetimes weigh by (none: rules.volume.viewWeight 0, or no frame),
  // and the particles' mean distance from its eye.
  std::optional<StepView> seenView_;
  std::optional<StepView> aheadView_;  // expectView's
  // This step's sight of the view and of the view ahead, and the step it was taken at.
  Sight sight_, sightAhead_;
  // +1 where the normals -g / |g| of the surfaces seen in front point towards the eye, -1
  // where away, 0 before any view has seen enough particles.
  int frontSide_ = 0;
  std::uint64_t sightStep_ = ~std::uint64_t{0};
  // Whether a view has seen the particles: the first placed those it did not see again.
  bool viewSeeded_ = false;
  int respaceRounds_ = 0;  // steps left whose density sets h most of the way (step())
  float meanDistance_ = 1;
  // This step's rebirths under a view, and those in view; the last step's.
  std::atomic<std::size_t> rebirths_{0}, rebirthsInView_{0}, lostBirths_{0};
  std::size_t lastRebirths_ = 0, lastRebirthsInView_ = 0;
  std::optional<VolumeSeeder> lodSeeder_;
  std::uint64_t stepCount_ = 0;
  Vec3f boundsMin_, boundsMax_;
  float spacing_ = 1;
  float fixedTarget_ = std::numeric_limits<float>::quiet_NaN();
  float voxelSpacing_ = 1;         // the smallest of level_'s spacings
  std::vector<float> levelVoxel_;  // per level, the smallest of its spacings
  ParticleScales scales_;
  float medianGradient_ = 1, medianCurvature_ = 1;
  VolumeParticles particles_;
  NeighborGrid grid_;
  NeighborSums neighborSums_;
  // Per-step scratch, one entry per particle.
  std::vector<Vec3f> flockVelocity_, repulsion_, previous_, constraint_;
  std::vector<float> reportedDensity_;
  SlotOrder slotOrder_;
  std::unique_ptr<Resolved> resolved_;
  VolumeStepStatistics lastStep_;
};

}  // namespace kinvis
