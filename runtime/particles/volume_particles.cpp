#include "runtime/particles/volume_particles.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <numbers>
#include <queue>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include "base/check.h"
#include "base/error.h"
#include "base/key_table.h"
#include "base/random.h"
#include "base/timing.h"
#include "runtime/bricks/volume_sampler.h"
#include "runtime/particles/particle_slots.h"

namespace kinvis {
namespace {

// Steps between two re-estimates of the particle spacing from the measured density.
constexpr std::uint64_t kSpacingInterval = 64;
// Steps after the first view's seeding whose measured density sets h most of the way (step()).
constexpr int kRespaceRounds = 3;
// Candidates a rebirth tries in the fine level's resident bricks before it takes the coarsest
// level's seeding (which never waits) instead.
constexpr int kResidentTries = 32;
// The look-ahead pass covers one particle in this many per step, in turn.
constexpr std::uint32_t kLookAheadStride = 4;

// No brick: a particle outside a level's domain (the brick key locators' own marker).
constexpr std::uint64_t kNoBrick = kNoBrickKey;
constexpr float kKeepResident = 0.8f;
// View weighting (rules.volume.viewWeight): the frustum's margin as a share of its
// half-extents, and a rebirth's tries at a place in view.
constexpr float kViewMargin = 0.1f;
constexpr int kInViewTries = 16;
// Rounds of rebirths the first view's seeding may take for a particle it does not see.
constexpr int kViewSeedRounds = 4;
// How many times the particles a view's widened frustum holds per world area its seeding
// puts on screen, at most.
constexpr float kViewSeedConcentration = 4;
// What a view sees (markSeen): the screen's tiles, in pixels; how much deeper than the nearest
// particle of its tile a particle may be and still be in front: a tenth deeper, or three tiles'
// widths (a surface slanted at 70 degrees spans that much depth over a tile); how much farther
// the level of detail takes a particle it does not see to be (two levels coarser).
constexpr float kSeenTilePixels = 16;
constexpr float kFrontDepth = 1.1f;
constexpr float kSlantTiles = 3;
constexpr float kUnseenDistance = 4;
// Facings (the cosine between a particle's normal and the way to the eye) over which the back
// face weight comes in, from -kBackFaceRamp (full) to 0 (none).
constexpr float kBackFaceRamp = 0.2f;
// A brick of a level as one key, as the cache keys them.
std::uint64_t levelKey(int level, std::uint64_t brickKey) {
  return BrickCache::keyOf(level, brickKey);
}
constexpr std::uint32_t kEmptySlot = ~std::uint32_t{0}, kMissingSlot = kEmptySlot - 1;

Vec3d toDouble(Vec3f v) {
  return {v.x, v.y, v.z};
}

float median(std::vector<float> values, float fallback) {
  if (values.empty()) return fallback;
  auto middle = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), middle, values.end());
  return *middle > 0 ? *middle : fallback;
}

// A unit vector perpendicular to n (any, when n is zero), and a heading in the plane from a
// random angle.
Vec3f randomTangent(Vec3f n, CounterRandom& random) {
  const float nl = length(n);
  const float angle = random.uniform(0, 2 * std::numbers::pi_v<float>);
  if (!(nl > 0)) {
    // No surface here: any direction (the particle is about to die anyway).
    const float z = random.uniform(-1, 1), r = std::sqrt(std::max(0.0f, 1 - z * z));
    return {r * std::cos(angle), r * std::sin(angle), z};
  }
  return headingInPlane(n * (1 / nl), angle);
}

}  // namespace

// One step's brick lookups: each particle's level and brick, and the bricks held for the step
// (shared pointers, so an eviction meanwhile frees nothing under a sampling thread).
struct VolumeParticleSystem::Resolved {
  std::vector<std::uint64_t> key;                 // per pending particle, at the level looked at
  std::vector<const store::PackedBrick*> fields;  // per particle; null: empty or none
  std::vector<BrickCell> cells;                   // per particle, in the brick it samples
  std::vector<std::uint32_t> pending, nextPending;
  std::vector<std::shared_ptr<const store::PackedBrick>> held;
  KeyTable<std::uint32_t> slotOfBrick;
  KeyTable<std::uint32_t> missing;    // fine bricks wanted -> particles
  KeyTable<std::uint32_t> lookAhead;  // fine bricks ahead -> particles
  // Per piece of the particles, the keys of this step's turn where they change.
  std::vector<std::vector<std::uint64_t>> aheadKeys;
  // Level of detail (issue 15), per particle: the level the view wants there, and the level
  // the budget gives (the wanted one or coarser); both level_ without a view.
  std::vector<std::int8_t> wanted, assigned;
  // The budget's refinement (assignLevels), per particle: the level budgeted for (the view's
  // wish, or the view ahead's where finer), the pixels a unit of length spans there, and its
  // brick key at each level; the bricks split; the bricks kept, in the order kept.
  std::vector<std::int8_t> budgeted;
  std::vector<float> pixelsPerUnit;
  // markSeen's: per particle, whether the view (and the view ahead) sees it, its screen tile
  // (-1 off screen) and depth; per tile, the nearest depth.
  std::vector<std::uint8_t> seen, seenAhead;
  std::vector<int> tile;
  std::vector<float> depth;
  std::vector<std::uint64_t> levelKeys;  // [particle * levels + level]
  struct Node {
    int level;
    std::uint64_t key;
    float pixels;  // what keeping it is worth: the largest voxel of the level above on screen
                   // at a particle in it, in pixels
    std::vector<int> children;
    bool stored;
  };
  std::vector<Node> nodes;
  KeyTable<int> nodeOf;  // levelKey -> node
  // The bricks the particles are in at each level, per piece of the particles, in the order
  // of their first particle there: the brick key, that particle and the most pixels a
  // particle in the brick gains; and where each key is in the piece's list.
  struct BrickOfPiece {
    std::uint64_t key;
    std::uint32_t first;
    float pixels;
  };
  struct PieceLevel {
    std::vector<BrickOfPiece> bricks;
    KeyTable<std::uint32_t> indexOf;
    std::uint64_t lastKey;  // the brick of the piece's last particle at the level
    std::uint32_t current;  // and its place in `bricks`
  };
  std::vector<std::vector<PieceLevel>> pieces;  // [piece][level]
  std::vector<std::uint64_t> keptOrder;
  KeyTable<bool> kept;  // levelKey of the bricks the budget keeps
  struct Scratch {
    std::vector<Vec3f> zeros;
    std::vector<VolumeSample> samples;
    std::vector<std::uint64_t> keys;  // a piece's keys at one level
  };
  tbb::enumerable_thread_specific<Scratch> perThread;
};

int VolumeParticleSystem::autoLevel(const BrickCache& cache) {
  const int levels = static_cast<int>(cache.metadata().levels.size());
  for (int level = 0; level < levels; ++level) {
    const std::uint64_t bytes = cache.storedBricks(level).size() * cache.brickBytes();
    if (2 * bytes <= cache.budgetBytes()) return level;
  }
  return levels - 1;
}

VolumeParticleSystem::~VolumeParticleSystem() = default;

VolumeParticleSystem::VolumeParticleSystem(BrickCache& cache, const RuleSet& rules,
                                           std::size_t count, std::uint64_t seed, Io io,
                                           const Interrupter* interrupter)
    : cache_(cache),
      meta_(cache.metadata()),
      rules_(rules),
      seed_(seed),
      io_(io),
      level_(
          rules.volume.level < 0
              ? autoLevel(cache)
              : std::min(rules.volume.level, static_cast<int>(cache.metadata().levels.size()) - 1)),
      seeder_(cache, level_, VolumeSeeder::Weight::kOpacityGradient),
      coarseSeeder_(cache, static_cast<int>(cache.metadata().levels.size()) - 1,
                    VolumeSeeder::Weight::kOpacityGradient),
      resolved_(std::make_unique<Resolved>()) {
  KINVIS_CHECK(count > 0);
  KINVIS_CHECK(count < (std::size_t{1} << 32));
  for (const store::LevelGeometry& geometry : meta_.levels)
    levelVoxel_.push_back(
        static_cast<float>(std::min({geometry.spacing.x, geometry.spacing.y, geometry.spacing.z})));
  // Requests no more than the budget holds besides the pinned level: more would only evict
  // bricks loaded a moment before (under a budget too small for the particles' working set,
  // the most crowded bricks are the ones kept).
  const std::uint64_t pinned = cache.storedBricks(static_cast<int>(meta_.levels.size()) - 1).size();
  const std::uint64_t slots = cache.budgetBytes() / cache.brickBytes();
  requestLimit_ = slots > pinned ? static_cast<std::size_t>(slots - pinned) : 0;
  if (seeder_.empty() && coarseSeeder_.empty())
    throw InputError("the store holds no opacity anywhere: there is no surface for particles", {},
                     "preprocess it with a transfer function that makes the data opaque");
  const store::LevelGeometry& fine = meta_.levels[0];
  for (int a = 0; a < 3; ++a) {
    boundsMin_[a] = static_cast<float>(fine.origin[a]);
    boundsMax_[a] = static_cast<float>(fine.origin[a] +
                                       fine.spacing[a] * static_cast<double>(fine.dims[a] - 1));
  }
  particles_.resize(count);
  for (auto* v : {&flockVelocity_, &repulsion_, &previous_, &constraint_}) v->resize(count);
  reportedDensity_.resize(count);
  resolved_->fields.resize(count);
  VolumeParticles& p = particles_;
  for (std::size_t i = 0; i < count; ++i) {
    p.id[i] = static_cast<std::uint32_t>(i);
    p.generation[i] = 0;
  }
  // Seeded from the pinned coarsest level (no I/O), then the bricks those particles are in
  // are fetched (the one wait, before any frame) and each particle takes the scalar it finds
  // as the isosurface it keeps to.
  updateScales();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count, kParticleGrain),
                    [&](const auto& range) {
                      for (std::size_t i = range.begin(); i < range.end(); ++i)
                        place(i, kPlacementStream, true);
                    });
  const std::string where = "seeding particles";
  if (interrupter) interrupter->throwIfInterrupted(where);
  VolumeStepStatistics ignored;
  sampleFields(ignored);
  requestBricks(ignored);
  cache_.waitForLoads(interrupter);
  sampleFields(ignored);
  // The coarse level blurs: a seed it found opaque may be transparent at the fine level. Those
  // are placed again from the fine level itself (still before any frame). Where every opaque
  // brick of the level fits what the budget holds beside the pinned level, a draw loads what it
  // needs, each brick once. Where they do not, loading on every try would evict the bricks
  // loaded a moment before, for every particle in turn (issue 15: 16 minutes without finishing
  // on a working set ten times the budget): draws then take resident bricks only.
  std::size_t opaque = 0;
  for (const store::BrickRecord& record : cache_.storedBricks(level_))
    if (record.opacityMax > 0) ++opaque;
  const bool fits = opaque <= requestLimit_;
  if (!fits) seeder_.holdResident();
  bool replaced = false;
  try {
    for (std::size_t i = 0; i < count; ++i) {
      if (interrupter && i % 1024 == 0) interrupter->throwIfInterrupted(where);
      if (p.level[i] == level_ && p.opacity[i] > 0) continue;
      CounterRandom random(seed_, (kPlacementStream << 32) | p.id[i], 1);
      // (Not requesting what they miss: the bricks wanted are the particles', requested next.)
      const auto drawn =
          fits ? seeder_.draw(random) : seeder_.draw(random, false, kResidentTries, false);
      if (drawn) {
        p.position[i] = {static_cast<float>(drawn->x), static_cast<float>(drawn->y),
                         static_cast<float>(drawn->z)};
        replaced = true;
      }
    }
  } catch (...) {
    seeder_.release();
    throw;
  }
  seeder_.release();
  if (replaced) {
    requestBricks(ignored);
    cache_.waitForLoads(interrupter);
    sampleFields(ignored);
  }
  std::vector<float> gradients, curvatures;
  for (std::size_t i = 0; i < count; ++i) {
    p.target[i] = p.scalar[i];
    if (p.level[i] >= 0 && p.opacity[i] > 0) {
      gradients.push_back(p.gradientMagnitude[i]);
      curvatures.push_back(p.curvature[i]);
    }
    CounterRandom random(seed_, (kPlacementStream << 32) | p.id[i], 1000003);
    p.velocity[i] = randomTangent(p.gradient[i], random) * scales_.speed;
  }
  medianGradient_ = median(std::move(gradients), 1.0f);
  medianCurvature_ = median(std::move(curvatures), 1e-12f);
  estimateSpacing();
}

void VolumeParticleSystem::transferChanged() {
  seeder_.rebuild();
  coarseSeeder_.rebuild();
  if (lodSeeder_) lodSeeder_->rebuild();
}

void VolumeParticleSystem::setRules(const RuleSet& rules) {
  rules_ = rules;
  updateScales();
}

std::vector<std::int64_t> VolumeParticleSystem::resize(std::size_t count) {
  KINVIS_CHECK(count > 0 && count < (std::size_t{1} << 32));
  const std::size_t before = particles_.size();
  std::vector<std::int64_t> from = resizeSlots(particles_, count);
  for (auto* v : {&flockVelocity_, &repulsion_, &previous_, &constraint_}) v->resize(count);
  reportedDensity_.resize(count);
  resolved_->fields.resize(count);
  // The same surfaces shared by more or fewer particles.
  spacing_ = static_cast<float>(
      spacing_ * std::sqrt(static_cast<double>(before) / static_cast<double>(count)));
  updateScales();
  // Born as any rebirth is, from what is resident when streaming (never waiting).
  if (io_ == Io::kAsync) seeder_.holdResident();
  for (std::size_t i = before; i < count; ++i) rebirth(i, 1, 1.0f, false);
  seeder_.release();
  return from;
}

void VolumeParticleSystem::updateScales() {
  // As on meshes: particles on a surface with N/A per unit area read 1.
  scales_ = particleScales(rules_.motion, length(boundsMax_ - boundsMin_), spacing_);
}

void VolumeParticleSystem::estimateSpacing() {
  // The surfaces' area is not known in advance. A first guess: every opaque brick of the
  // level is crossed by about one brick face of surface. Then, twice, the particles' own
  // density: a kernel sum K̄ over radius R means σ = 3K̄ / (πR²) particles per unit area.
  const store::LevelGeometry& geometry = meta_.levels[static_cast<std::size_t>(level_)];
  double area = 0;
  const double stride = meta_.brickSize - 1;
  for (const store::BrickRecord& record : cache_.storedBricks(level_))
    if (record.opacityMax > 0) area += stride * stride * geometry.spacing.x * geometry.spacing.y;
  const auto n = static_cast<double>(particles_.size());
  if (area > 0) spacing_ = static_cast<float>(std::sqrt(area / n));
  updateScales();
  for (int round = 0; round < 2; ++round) {
    grid_.build(particles_.position, scales_.radius);
    neighborSums_.compute(grid_, particles_.velocity,
                          {scales_.radius, spacing_, scales_.densityNormalizer},
                          {flockVelocity_, repulsion_, particles_.density});
    double sum = 0;
    for (float d : particles_.density) sum += d;
    const double mean = sum / n;
    if (!(mean > 1e-3)) break;  // too few neighbours to tell
    spacing_ = static_cast<float>(spacing_ / std::sqrt(mean));
    updateScales();
  }
}

void VolumeParticleSystem::place(std::size_t i, std::uint64_t stream, bool initial) {
  VolumeParticles& p = particles_;
  CounterRandom random(seed_, (stream << 32) | p.id[i], p.generation[i]);
  std::optional<Vec3d> where;
  if (!initial && lodActive_) {
    // With the level of detail from the view, births go where the bricks the view chose are
    // resident (the finest first), never requesting a brick of a level it did not choose:
    // that would evict the bricks it did. The finest level takes only its resident bricks'
    // share of the births, the coarser levels the rest: drawing every birth among them
    // crowded births into the few resident while fine bricks stream in (issue 16).
    if (lodSeeder_ && !lodSeeder_->empty() && random.uniform() < lodSeeder_->heldShare())
      where = lodSeeder_->drawHeld(random, kResidentTries);
    if (!where && !seeder_.empty()) where = seeder_.draw(random, false, kResidentTries, false);
  } else if (!initial && !seeder_.empty()) {
    where = io_ == Io::kSync ? seeder_.draw(random) : seeder_.draw(random, false, kResidentTries);
  }
  if (!where && !coarseSeeder_.empty()) where = coarseSeeder_.draw(random);
  // Streaming, a step never waits for a brick (issue 14: a viewer's frame would stall): a
  // particle no resident brick took is placed again at a later step.
  if (!where && !seeder_.empty() && (initial || (io_ == Io::kSync && !lodActive_)))
    where = seeder_.draw(random);
  if (!where) where = toDouble((boundsMin_ + boundsMax_) * 0.5f);  // reported lost next step
  p.position[i] = {static_cast<float>(where->x), static_cast<float>(where->y),
                   static_cast<float>(where->z)};
  p.velocity[i] = randomTangent({}, random) * scales_.speed;
  p.age[i] = 0;
  p.deathAge[i] = -1;
  p.density[i] = 1;
}

void VolumeParticleSystem::sampleOne(std::size_t i) {
  VolumeParticles& p = particles_;
  {
    // During rebirths the seeder drawing at the level sampled (the finest one with the level
    // of detail) holds its resident bricks: the place drawn is sampled from its brick there
    // without the cache's lock, which the threads rebirthing particles contend for (the same
    // sample the sampler would give; not marked used, as the step's own look-up marks it).
    const int level = lodActive_ ? lodFinest() : level_;
    const VolumeSeeder* seeder = lodActive_ && lodSeeder_ ? &*lodSeeder_ : &seeder_;
    if (seeder->level() == level) {
      const auto cell = locateInLevel(meta_.levels[static_cast<std::size_t>(level)],
                                      meta_.brickSize, toDouble(p.position[i]), false);
      if (cell)
        if (const store::PackedBrick* fields = seeder->held(cell->brick)) {
          VolumeSample s = sampleBrick(*fields, meta_.brickSize, *cell, cache_.transferFunction());
          s.level = level;
          p.level[i] = static_cast<std::int8_t>(level);
          keepSample(i, s);
          return;
        }
    }
  }
  VolumeSampler sampler(cache_);
  // With levels from the view, from the finest level the births draw from, requesting
  // nothing: a brick the budget did not choose would evict one it did.
  const VolumeSample s = lodActive_ ? sampler.sample(toDouble(p.position[i]), lodFinest(), false)
                                    : sampler.sample(toDouble(p.position[i]), level_);
  p.level[i] = static_cast<std::int8_t>(s.level);
  keepSample(i, s);
}

void VolumeParticleSystem::keepSample(std::size_t i, const VolumeSample& s) {
  VolumeParticles& p = particles_;
  p.scalar[i] = s.scalar;
  p.gradient[i] = s.gradient;
  const float g = length(s.gradient);
  p.gradientMagnitude[i] = g;
  p.normal[i] = g > 0 ? s.gradient * (-1 / g) : Vec3f{};
  p.opacity[i] = s.opacity;
  p.curvature[i] = std::abs(s.k1);
  const float sum = std::abs(s.k1) + std::abs(s.k2);
  p.confidence[i] = sum > 0 ? (std::abs(s.k1) - std::abs(s.k2)) / sum : 0;
  p.direction[i] = s.direction;
}

void VolumeParticleSystem::markSeen(const StepView& view, Sight& sight,
                                    std::vector<std::uint8_t>& seen) const {
  const VolumeParticles& p = particles_;
  Resolved& r = *resolved_;
  const std::size_t n = p.size();
  // The screen in tiles of about kSeenTilePixels; per particle in the frustum its tile and
  // depth, per tile the depth of the nearest particle.
  sight.view = view;
  const float height = view.focalPixels * 2 * view.tanHalfFov;
  sight.rows = std::clamp(static_cast<int>(height / kSeenTilePixels), 1, 256);
  sight.columns = std::clamp(static_cast<int>(height * view.aspect / kSeenTilePixels), 1, 256);
  r.tile.resize(n);
  r.depth.resize(n);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kParticleGrain), [&](const auto& range) {
    for (std::size_t i = range.begin(); i < range.end(); ++i) {
      float depth = 0;
      r.tile[i] = sight.tileOf(p.position[i], depth);
      r.depth[i] = depth;
    }
  });
  // Per tile the nearest depth: per piece of the particles, then the pieces' minima (a minimum
  // in any order is the same).
  const auto tiles = static_cast<std::size_t>(sight.rows * sight.columns);
  sight.front = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, n, 16 * kParticleGrain),
      std::vector<float>(tiles, std::numeric_limits<float>::max()),
      [&](const auto& range, std::vector<float> front) {
        for (std::size_t i = range.begin(); i < range.end(); ++i)
          if (r.tile[i] >= 0) {
            float& nearest = front[static_cast<std::size_t>(r.tile[i])];
            nearest = std::min(nearest, r.depth[i]);
          }
        return front;
      },
      [](std::vector<float> a, const std::vector<float>& b) {
        for (std::size_t t = 0; t < a.size(); ++t) a[t] = std::min(a[t], b[t]);
        return a;
      });
  seen.resize(n);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kParticleGrain), [&](const auto& range) {
    for (std::size_t i = range.begin(); i < range.end(); ++i)
      seen[i] =
          r.tile[i] >= 0 &&
          r.depth[i] <= sight.deepestInFront(sight.front[static_cast<std::size_t>(r.tile[i])]);
  });
}

void VolumeParticleSystem::seeNow(const StepView& view) {
  markSeen(view, sight_, resolved_->seen);
  learnFrontSide(view, resolved_->seen);
  sightStep_ = stepCount_;
}

void VolumeParticleSystem::learnFrontSide(const StepView& view,
                                          const std::vector<std::uint8_t>& seen) {
  // An isosurface has no outside of its own: the side the view's rays enter (a solid's front)
  // is the one the particles seen in front show, by majority, with their normals -g / |g|.
  const VolumeParticles& p = particles_;
  using Votes = std::pair<std::int64_t, std::int64_t>;  // towards, away
  const auto [towards, away] = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, std::min(p.size(), seen.size()), kParticleGrain),
      Votes{0, 0},
      [&](const auto& range, Votes votes) {
        for (std::size_t i = range.begin(); i < range.end(); ++i) {
          if (!seen[i] || p.level[i] < 0) continue;
          const float facing = dot(p.normal[i], view.eye - p.position[i]);
          votes.first += facing > 0;
          votes.second += facing < 0;
        }
        return votes;
      },
      [](Votes a, Votes b) {
        return Votes{a.first + b.first, a.second + b.second};
      });
  if (towards + away >= 16) frontSide_ = towards >= away ? 1 : -1;
}

namespace {

// The tile row (or column) of a screen coordinate v in -1 … 1, of `count` across.
int tileAlong(float v, int count) {
  return std::clamp(static_cast<int>((v + 1) * 0.5f * static_cast<float>(count)), 0, count - 1);
}

}  // namespace

std::optional<Vec3f> VolumeParticleSystem::viewFocus() const {
  const Sight& sight = sight_;
  std::vector<float> depths;
  for (int row = sight.rows / 3; row < sight.rows - sight.rows / 3; ++row)
    for (int column = sight.columns / 3; column < sight.columns - sight.columns / 3; ++column) {
      const float depth = sight.front[static_cast<std::size_t>(row * sight.columns + column)];
      if (depth < std::numeric_limits<float>::max()) depths.push_back(depth);
    }
  if (depths.empty()) return std::nullopt;
  auto middle = depths.begin() + static_cast<std::ptrdiff_t>(depths.size() / 2);
  std::nth_element(depths.begin(), middle, depths.end());
  return sight.view.eye + sight.view.forward * *middle;
}

int VolumeParticleSystem::Sight::tileOf(Vec3f point, float& depth) const {
  if (!view.sees(point)) return -1;
  const StepView::ScreenPoint screen = view.project(point);
  depth = screen.depth;
  return tileAlong(screen.y, rows) * columns + tileAlong(screen.x, columns);
}

float VolumeParticleSystem::Sight::deepestInFront(float nearest) const {
  // A surface slanted at 70 degrees spans about three tiles' widths of depth over a tile.
  const float tileWidth = nearest * 2 * view.tanHalfFov / static_cast<float>(rows);
  return nearest + std::max((kFrontDepth - 1) * nearest, kSlantTiles * tileWidth);
}

bool VolumeParticleSystem::Sight::inFront(Vec3f point) const {
  float depth = 0;
  const int tile = tileOf(point, depth);
  return tile >= 0 && depth <= deepestInFront(front[static_cast<std::size_t>(tile)]);
}

bool VolumeParticleSystem::Sight::mayBeInFront(Vec3f low, Vec3f high) const {
  float nearest = std::numeric_limits<float>::max();
  float x0 = 1, x1 = -1, y0 = 1, y1 = -1;
  for (int corner = 0; corner < 8; ++corner) {
    const StepView::ScreenPoint screen = view.project(
        {corner & 1 ? high.x : low.x, corner & 2 ? high.y : low.y, corner & 4 ? high.z : low.z});
    if (!(screen.depth > 0)) return true;  // reaches behind the eye: it may hold anything
    nearest = std::min(nearest, screen.depth);
    x0 = std::min(x0, screen.x);
    x1 = std::max(x1, screen.x);
    y0 = std::min(y0, screen.y);
    y1 = std::max(y1, screen.y);
  }
  // The box's corners span the tiles between their projections (a box's projection lies
  // within its corners'); its nearest depth is its nearest corner's.
  if (x1 < -1 || x0 > 1 || y1 < -1 || y0 > 1) return true;  // in the margin, if anywhere
  for (int row = tileAlong(y0, rows); row <= tileAlong(y1, rows); ++row)
    for (int column = tileAlong(x0, columns); column <= tileAlong(x1, columns); ++column)
      if (nearest <= deepestInFront(front[static_cast<std::size_t>(row * columns + column)]))
        return true;
  return false;
}

bool VolumeParticleSystem::onScreen(Vec3f point) const {
  if (!seenView_->sees(point)) return false;
  return !sightKnown() || sight_.inFront(point);
}

bool VolumeParticleSystem::inSight(Vec3f point) const {
  if (!seenView_->sees(point, kViewMargin)) return false;
  // In front, where the sight of this step is known (a point off the unwidened screen counts
  // as in front: the margin is for what comes into view).
  if (!sightKnown() || !sight_.view.sees(point)) return true;
  return sight_.inFront(point);
}

void VolumeParticleSystem::assignLevels(const StepView* view) {
  const VolumeParticles& p = particles_;
  Resolved& r = *resolved_;
  const std::size_t n = p.size();
  r.wanted.assign(n, static_cast<std::int8_t>(level_));
  r.assigned.assign(n, static_cast<std::int8_t>(level_));
  r.kept.clear();
  r.keptOrder.clear();
  const float error = rules_.volume.lodPixelError;
  lodActive_ = view && view->focalPixels > 0 && error > 0;
  if (!lodActive_) return;
  const int levels = static_cast<int>(meta_.levels.size());
  const int coarsest = levels - 1;
  const int finest = lodFinest();
  if (!lodSeeder_ && finest < level_)
    lodSeeder_.emplace(cache_, finest, VolumeSeeder::Weight::kOpacityGradient);
  // The view's wish at each particle: the coarsest level whose voxel spans at most `error`
  // pixels there. With a view expected ahead, the finer of that and its wish where it will see
  // the particle, so the bricks it will want are read before the camera gets there.
  const StepView* ahead = aheadView_ && aheadView_->focalPixels > 0 ? &*aheadView_ : nullptr;
  auto levelFor = [&](float distance, float focalPixels) {
    const float reach = error * distance / focalPixels;
    int level = finest;
    while (level < coarsest && levelVoxel_[static_cast<std::size_t>(level + 1)] <= reach) ++level;
    return static_cast<std::int8_t>(level);
  };
  // Per particle: the level budgeted for, and the pixels a unit of length spans there (the
  // larger of the two views'). Particles a view does not see (off screen, or behind a nearer
  // surface in their part of the screen) count as kUnseenDistance times as far, so the budget
  // goes first to the surfaces in front.
  seeNow(*view);
  if (ahead) markSeen(*ahead, sightAhead_, r.seenAhead);
  r.budgeted.resize(n);
  r.pixelsPerUnit.resize(n);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kParticleGrain), [&](const auto& range) {
    for (std::size_t i = range.begin(); i < range.end(); ++i) {
      const float distance =
          std::max(length(p.position[i] - view->eye), 1e-6f) * (r.seen[i] ? 1.0f : kUnseenDistance);
      r.wanted[i] = r.budgeted[i] = levelFor(distance, view->focalPixels);
      r.pixelsPerUnit[i] = view->focalPixels / distance;
      if (!ahead || !r.seenAhead[i]) continue;
      const float there = std::max(length(p.position[i] - ahead->eye), 1e-6f);
      r.budgeted[i] = std::min(r.budgeted[i], levelFor(there, ahead->focalPixels));
      r.pixelsPerUnit[i] = std::max(r.pixelsPerUnit[i], ahead->focalPixels / there);
    }
  });
  // Each particle's brick at every level it may be given, from the finer of its budgeted level
  // and the finest up (the finer ones are never looked at), found in the pass below.
  const int b = meta_.brickSize;
  r.levelKeys.resize(n * static_cast<std::size_t>(levels));
  std::vector<BrickKeyLocator> locators;
  for (const store::LevelGeometry& geometry : meta_.levels) locators.emplace_back(geometry, b);
  auto keyAt = [&](std::uint32_t i, int level) {
    return r.levelKeys[i * static_cast<std::size_t>(levels) + static_cast<std::size_t>(level)];
  };
  // The budget, as a refinement from the coarsest level (pinned, free) down: of the bricks one
  // level finer than a kept one, that some particle wants, the one whose particles gain most
  // (the voxel of the level above at its nearest particle, in pixels) is kept first, while
  // the slots beside the pinned level last. So every particle gets the finest level the
  // budget allows where it is, the budget goes where the view shows most detail, and the
  // bricks wanted always fit: none is requested only to evict another the next step. A coarser
  // brick stays kept under a finer one, so that its particles fall back to it while the finer
  // ones load. A resident brick counts as a fifth larger on screen: bricks of about the same
  // size do not swap places (and get read again) as the particles in them move. A tenth of the
  // slots stays free for the bricks particles are heading for and are reborn in.
  const std::size_t slots = requestLimit_ - requestLimit_ / 10;
  // The bricks as a tree: a node per brick some particle wants at least its level of (an
  // empty one too: it costs nothing), its children the nodes of the next finer level below.
  r.nodes.clear();
  r.nodeOf.clear();
  // The bricks the particles are in at each level (their keys, too) are found in one parallel
  // pass, in pieces of the particles, and the nodes made from them level by level in order:
  // the same nodes in the same order as a pass over the particles one by one (a brick's node
  // is made at its first particle), the pixels maxima in any order.
  const std::size_t pieceSize = std::max<std::size_t>(kParticleGrain, (n + 63) / 64);
  r.pieces.resize((n + pieceSize - 1) / pieceSize);
  tbb::parallel_for(std::size_t{0}, r.pieces.size(), [&](std::size_t piece) {
    std::vector<Resolved::PieceLevel>& parts = r.pieces[piece];
    parts.resize(static_cast<std::size_t>(levels));
    for (Resolved::PieceLevel& part : parts) {
      part.bricks.clear();
      part.indexOf.clear();
      part.lastKey = kNoBrick;
      part.current = 0;
    }
    const std::size_t begin = piece * pieceSize, end = std::min(n, begin + pieceSize);
    int pieceFrom = coarsest;
    for (std::size_t i = begin; i < end; ++i)
      pieceFrom = std::min(pieceFrom, std::max<int>(r.budgeted[i], finest));
    const auto row = static_cast<std::size_t>(levels);
    for (std::size_t i = begin; i < end; ++i)
      std::fill_n(r.levelKeys.data() + i * row, pieceFrom, kNoBrick);
    std::vector<std::uint64_t>& pieceKeys = r.perThread.local().keys;
    pieceKeys.resize(end - begin);
    // Level by level, each level's keys of the whole piece at once (the particles of a level
    // in order, as a pass particle by particle would meet them).
    for (int level = pieceFrom; level <= coarsest; ++level) {
      locators[static_cast<std::size_t>(level)].keysOf(
          std::span(p.position).subspan(begin, end - begin), level > finest, pieceKeys);
      Resolved::PieceLevel& part = parts[static_cast<std::size_t>(level)];
      // Keeping a brick is worth the detail its particles gain over the level above: the
      // largest over a run of particles in one brick is kept in a register and added to the
      // brick's on a change (a maximum in any order is the same).
      const float voxelAbove =
          level < coarsest ? levelVoxel_[static_cast<std::size_t>(level + 1)] : 0.0f;
      float runPixels = 0;
      const auto endRun = [&] {
        if (part.lastKey == kNoBrick) return;
        float& pixels = part.bricks[part.current].pixels;
        pixels = std::max(pixels, runPixels);
      };
      for (std::size_t i = begin; i < end; ++i) {
        const std::uint64_t key =
            level >= std::max<int>(r.budgeted[i], finest) ? pieceKeys[i - begin] : kNoBrick;
        r.levelKeys[i * row + static_cast<std::size_t>(level)] = key;
        if (key == kNoBrick) continue;
        if (key != part.lastKey) {
          endRun();
          runPixels = 0;
          part.lastKey = key;
          const auto [index, inserted] =
              part.indexOf.tryEmplace(key, static_cast<std::uint32_t>(part.bricks.size()));
          if (inserted) part.bricks.push_back({key, static_cast<std::uint32_t>(i), 0.0f});
          part.current = index;
        }
        runPixels = std::max(runPixels, r.pixelsPerUnit[i] * voxelAbove);
      }
      endRun();
    }
  });
  for (int level = coarsest; level >= finest; --level) {
    const store::LevelGeometry& geometry = meta_.levels[static_cast<std::size_t>(level)];
    for (const std::vector<Resolved::PieceLevel>& parts : r.pieces)
      for (const Resolved::BrickOfPiece& brick : parts[static_cast<std::size_t>(level)].bricks) {
        const auto [found, inserted] =
            r.nodeOf.tryEmplace(levelKey(level, brick.key), static_cast<int>(r.nodes.size()));
        const int node = found;
        if (inserted) {
          // Its parent: the brick of the level above that its first particle is in.
          if (level < coarsest) {
            if (const int* up = r.nodeOf.find(levelKey(level + 1, keyAt(brick.first, level + 1))))
              r.nodes[static_cast<std::size_t>(*up)].children.push_back(node);
          }
          const bool stored = cache_.stored(level, store::brickFromKey(brick.key, geometry.bricks));
          r.nodes.push_back({level, brick.key, 0, {}, stored});
        }
        float& pixels = r.nodes[static_cast<std::size_t>(node)].pixels;
        pixels = std::max(pixels, brick.pixels);
      }
  }
  struct Queued {
    float pixels;
    int node;
    bool operator<(const Queued& other) const {
      return pixels != other.pixels ? pixels < other.pixels : node > other.node;
    }
  };
  std::priority_queue<Queued> queue;
  auto push = [&](int index) {
    const Resolved::Node& node = r.nodes[static_cast<std::size_t>(index)];
    float pixels = node.pixels;
    if (cache_.peek(node.level,
                    store::brickFromKey(node.key,
                                        meta_.levels[static_cast<std::size_t>(node.level)].bricks)))
      pixels /= kKeepResident;
    queue.push({pixels, index});
  };
  for (std::size_t k = 0; k < r.nodes.size() && r.nodes[k].level == coarsest; ++k)
    for (int child : r.nodes[k].children) push(child);
  std::size_t used = 0;
  while (!queue.empty()) {
    const Resolved::Node& node = r.nodes[static_cast<std::size_t>(queue.top().node)];
    queue.pop();
    if (node.stored) {
      if (used >= slots) continue;  // its particles stay at the level above
      ++used;
      r.keptOrder.push_back(levelKey(node.level, node.key));
    }
    // (An empty brick takes no room: its particles sample it, find nothing and are reborn.)
    r.kept.tryEmplace(levelKey(node.level, node.key), true);
    if (node.stored)
      for (int child : node.children) push(child);
  }
  // Each particle at the finest level down to which its chain of bricks is kept (consecutive
  // particles in grid order mostly share a chain; the levels' bricks do not quite nest, as
  // their domains differ slightly, so the whole chain is compared).
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kParticleGrain), [&](const auto& range) {
    const auto row = static_cast<std::size_t>(levels);
    int lastLimit = -1, lastLevel = coarsest;
    for (std::size_t i = range.begin(); i < range.end(); ++i) {
      const auto id = static_cast<std::uint32_t>(i);
      const int limit = std::max<int>(r.budgeted[i], finest);
      const bool same =
          i > range.begin() && limit == lastLimit &&
          std::equal(r.levelKeys.begin() + static_cast<std::ptrdiff_t>(i * row),
                     r.levelKeys.begin() + static_cast<std::ptrdiff_t>((i + 1) * row),
                     r.levelKeys.begin() + static_cast<std::ptrdiff_t>((i - 1) * row));
      if (!same) {
        lastLimit = limit;
        lastLevel = coarsest;
        while (lastLevel > limit &&
               r.kept.contains(levelKey(lastLevel - 1, keyAt(id, lastLevel - 1))))
          --lastLevel;
      }
      r.assigned[i] = static_cast<std::int8_t>(lastLevel);
    }
  });
  // The particles sample the level the view wants now where the budget gave it (the finer
  // level budgeted for the view ahead only prefetches).
  for (std::size_t i = 0; i < n; ++i) r.assigned[i] = std::max(r.assigned[i], r.wanted[i]);
  // Where the view chose level_ everywhere, everything goes on as with one level (births
  // included): the level of detail changes nothing it need not.
  lodActive_ = std::any_of(r.assigned.begin(), r.assigned.end(),
                           [&](std::int8_t level) { return level != level_; });
  if (!lodActive_) {
    r.kept.clear();
    r.keptOrder.clear();
  }
}

void VolumeParticleSystem::sampleFields(VolumeStepStatistics& stats, const StepView* view) {
  VolumeParticles& p = particles_;
  Resolved& r = *resolved_;
  const std::size_t n = p.size();
  const int levels = static_cast<int>(meta_.levels.size());
  const int b = meta_.brickSize;
  assignLevels(view);
  r.held.clear();
  r.missing.clear();
  r.pending.resize(n);
  r.cells.resize(n);
  for (std::size_t i = 0; i < n; ++i) r.pending[i] = static_cast<std::uint32_t>(i);
  std::fill(p.level.begin(), p.level.end(), std::int8_t{-1});
  std::fill(r.fields.begin(), r.fields.end(), nullptr);
  int first = level_;
  for (std::int8_t level : r.assigned) first = std::min<int>(first, level);
  // Level by level from the finest: each distinct brick is looked up once (particles are kept
  // in grid order, so runs of them share one), and the particles whose brick is not resident
  // go on to the next coarser level, which clamps (STORE.md: its domain differs slightly). A
  // particle starts at the level assigned to it.
  constexpr std::uint64_t kLater = kNoBrick - 1;  // not yet: its level is coarser
  for (int level = first; level < levels && !r.pending.empty(); ++level) {
    const store::LevelGeometry& geometry = meta_.levels[static_cast<std::size_t>(level)];
    r.key.resize(r.pending.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, r.pending.size(), kParticleGrain),
                      [&](const auto& range) {
                        for (std::size_t k = range.begin(); k < range.end(); ++k) {
                          const std::uint32_t i = r.pending[k];
                          if (r.assigned[i] > level) {
                            r.key[k] = kLater;
                            continue;
                          }
                          const auto cell = locateInLevel(geometry, b, toDouble(p.position[i]),
                                                          level > r.assigned[i]);
                          if (cell) r.cells[i] = *cell;  // kept for the level it samples
                          r.key[k] =
                              cell ? store::brickKey(cell->brick, geometry.bricks) : kNoBrick;
                        }
                      });
    r.slotOfBrick.clear();
    r.nextPending.clear();
    std::uint64_t lastKey = kNoBrick;
    std::uint32_t lastSlot = kMissingSlot;
    for (std::size_t k = 0; k < r.pending.size(); ++k) {
      const std::uint32_t i = r.pending[k];
      const std::uint64_t key = r.key[k];
      if (key == kLater) {
        r.nextPending.push_back(i);
        continue;
      }
      if (key == kNoBrick) continue;  // outside the volume: level -1
      if (key != lastKey) {
        auto [slot, inserted] = r.slotOfBrick.tryEmplace(key, kMissingSlot);
        if (inserted) {
          const Index3 brick = store::brickFromKey(key, geometry.bricks);
          if (!cache_.stored(level, brick)) {
            slot = kEmptySlot;
          } else if (auto fields = cache_.find(level, brick)) {
            slot = static_cast<std::uint32_t>(r.held.size());
            r.held.push_back(std::move(fields));
          }
        }
        lastKey = key;
        lastSlot = slot;
      }
      if (lastSlot == kMissingSlot) {
        r.nextPending.push_back(i);
        if (level == r.assigned[i]) ++r.missing[levelKey(level, key)];
        continue;
      }
      p.level[i] = static_cast<std::int8_t>(level);
      r.fields[i] = lastSlot == kEmptySlot ? nullptr : r.held[lastSlot].get();
    }
    r.pending.swap(r.nextPending);
  }

  const TransferFunction* transfer = cache_.transferFunction();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kParticleGrain), [&](const auto& range) {
    std::vector<VolumeSample>& samples = r.perThread.local().samples;
    samples.resize(range.size());
    const std::size_t begin = range.begin();
    sampleBricks(std::span(r.fields).subspan(begin, range.size()),
                 std::span(r.cells).subspan(begin, range.size()), b, transfer, samples);
    for (std::size_t i = begin; i < range.end(); ++i) keepSample(i, samples[i - begin]);
  });
  if (lodActive_) {
    stats.keptBricks.assign(static_cast<std::size_t>(levels), 0);
    for (std::uint64_t key : r.keptOrder)
      ++stats.keptBricks[static_cast<std::size_t>(BrickCache::levelOfKey(key))];
  }
  // The counts, in parallel (sums of counts in any order are the same).
  const bool viewed = view && view->focalPixels > 0;
  if (viewed && (!sightKnown() || r.seen.size() != n)) seeNow(*view);
  struct Counts {
    std::vector<std::size_t> level, visibleLevel;
    std::size_t fine = 0, coarser = 0, wanted = 0, visible = 0, visibleWanted = 0;
  };
  const auto levelCount = static_cast<std::size_t>(levels);
  const Counts empty{std::vector<std::size_t>(levelCount, 0),
                     std::vector<std::size_t>(levelCount, 0)};
  const Counts counts = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, n, kParticleGrain), empty,
      [&](const auto& range, Counts c) {
        for (std::size_t i = range.begin(); i < range.end(); ++i) {
          const int level = p.level[i];
          if (level < 0) continue;
          ++c.level[static_cast<std::size_t>(level)];
          c.fine += level == r.assigned[i];
          c.coarser += level > r.assigned[i];
          const bool wanted = level <= r.wanted[i];
          c.wanted += wanted;
          if (!viewed || !r.seen[i]) continue;
          ++c.visible;
          ++c.visibleLevel[static_cast<std::size_t>(level)];
          c.visibleWanted += wanted;
        }
        return c;
      },
      [](Counts a, const Counts& other) {
        for (std::size_t l = 0; l < a.level.size(); ++l) {
          a.level[l] += other.level[l];
          a.visibleLevel[l] += other.visibleLevel[l];
        }
        a.fine += other.fine;
        a.coarser += other.coarser;
        a.wanted += other.wanted;
        a.visible += other.visible;
        a.visibleWanted += other.visibleWanted;
        return a;
      });
  stats.levelSamples = counts.level;
  stats.fineSamples = counts.fine;
  stats.coarserSamples = counts.coarser;
  stats.wantedSamples = counts.wanted;
  if (viewed) {
    stats.visibleLevelSamples = counts.visibleLevel;
    stats.visibleParticles = counts.visible;
    stats.visibleWantedSamples = counts.visibleWanted;
  }
  // The fields are copied out: let go of the bricks, so that one the cache evicts meanwhile
  // is freed now rather than held past the budget until the next step.
  r.held.clear();
}

void VolumeParticleSystem::requestBricks(VolumeStepStatistics& stats) {
  VolumeParticles& p = particles_;
  Resolved& r = *resolved_;
  const int b = meta_.brickSize;
  // Where a share of the particles will be lookAheadSeconds from now, in turn, at the level
  // assigned to them.
  r.lookAhead.clear();
  const float ahead = std::max(rules_.volume.lookAheadSeconds, 0.0f);
  if (ahead > 0) {
    const auto turn = static_cast<std::uint32_t>(stepCount_ % kLookAheadStride);
    // In pieces, each piece's keys as a list without repeats in a row: the pass over them
    // in order below meets the same keys, and most particles are not of this turn.
    const std::size_t pieceSize = std::max<std::size_t>(kParticleGrain, (p.size() + 63) / 64);
    r.aheadKeys.resize((p.size() + pieceSize - 1) / pieceSize);
    tbb::parallel_for(std::size_t{0}, r.aheadKeys.size(), [&](std::size_t piece) {
      std::vector<std::uint64_t>& keys = r.aheadKeys[piece];
      keys.clear();
      const std::size_t end = std::min(p.size(), (piece + 1) * pieceSize);
      for (std::size_t i = piece * pieceSize; i < end; ++i) {
        if (p.id[i] % kLookAheadStride != turn) continue;
        const int level = r.assigned[i];
        const store::LevelGeometry& geometry = meta_.levels[static_cast<std::size_t>(level)];
        const Vec3f there = p.position[i] + p.velocity[i] * ahead;
        const auto cell = locateInLevel(geometry, b, toDouble(there), false);
        if (!cell) continue;
        const std::uint64_t key = levelKey(level, store::brickKey(cell->brick, geometry.bricks));
        if (keys.empty() || keys.back() != key) keys.push_back(key);
      }
    });
    std::uint64_t lastKey = kNoBrick;
    for (const std::vector<std::uint64_t>& keys : r.aheadKeys)
      for (std::uint64_t key : keys) {
        if (key == lastKey) continue;
        lastKey = key;
        // With levels from the view, only what the budget keeps (or the pinned level): another
        // brick would evict one it keeps.
        const bool allowed =
            !lodActive_ || r.kept.contains(key) || BrickCache::levelOfKey(key) == coarsestLevel();
        if (allowed && !r.missing.contains(key)) ++r.lookAhead[key];
      }
  }
  // The bricks particles are in, most crowded first; then those they are heading for. Ties
  // by key, so the order does not depend on hashing.
  using Wanted = std::pair<std::uint32_t, std::uint64_t>;  // particles, key
  auto ordered = [](const KeyTable<std::uint32_t>& counts) {
    std::vector<Wanted> list;
    list.reserve(counts.size());
    counts.forEach(
        [&](std::uint64_t key, std::uint32_t particles) { list.emplace_back(particles, key); });
    std::sort(list.begin(), list.end(), [](const Wanted& x, const Wanted& y) {
      return x.first != y.first ? x.first > y.first : x.second < y.second;
    });
    return list;
  };
  std::vector<BrickCache::Address> addresses;
  auto add = [&](std::uint64_t key) {
    if (addresses.size() >= requestLimit_) return;
    const int level = BrickCache::levelOfKey(key);
    addresses.push_back(
        {level, store::brickFromKey(BrickCache::brickKeyOf(key),
                                    meta_.levels[static_cast<std::size_t>(level)].bricks)});
  };
  // The bricks particles are in; those the budget keeps, coarse before fine (resident ones
  // marked used, so that eviction keeps them; among them those the view expected ahead will
  // want); those particles are heading for.
  for (const auto& [particles, key] : ordered(r.missing)) add(key);
  for (std::uint64_t key : r.keptOrder) add(key);
  for (const auto& [particles, key] : ordered(r.lookAhead)) add(key);
  stats.bricksRequested = cache_.requestInOrder(addresses);
}

bool VolumeParticleSystem::offIsosurface(std::size_t i) const {
  if (std::isnan(fixedTarget_)) return false;
  const VolumeParticles& p = particles_;
  return p.level[i] < 0 || !(std::abs(p.scalar[i] - fixedTarget_) <=
                             kIsosurfaceBand * voxelSpacing_ * p.gradientMagnitude[i]);
}

void VolumeParticleSystem::placeNearIsosurface(std::size_t i) {
  for (int attempt = 0; attempt < kIsosurfaceTries && offIsosurface(i); ++attempt) {
    place(i, kIsosurfaceStream + static_cast<std::uint64_t>(attempt), false);
    sampleOne(i);
  }
}

void VolumeParticleSystem::keepToIsosurface(float value, const Interrupter* interrupter) {
  fixedTarget_ = value;
  voxelSpacing_ = levelVoxel_[static_cast<std::size_t>(level_)];
  VolumeParticles& p = particles_;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (interrupter && i % 1024 == 0) interrupter->throwIfInterrupted("placing particles");
    placeNearIsosurface(i);
    p.target[i] = std::isnan(value) ? p.scalar[i] : value;
  }
}

float VolumeParticleSystem::densityAt(Vec3f point) const {
  return kernelDensityAt(grid_, point, scales_.radius, scales_.densityNormalizer);
}

float VolumeParticleSystem::cellDensity(Vec3f point) const {
  std::uint32_t first, last;
  grid_.cellEntries(point, first, last);
  if (first == last) return 0;
  float sum = 0;
  for (std::uint32_t k = first; k < last; ++k) sum += reportedDensity_[grid_.particleAt(k)];
  return sum / static_cast<float>(last - first);
}

float VolumeParticleSystem::reportedDivisor(std::size_t i, Vec3f eye) const {
  const VolumeParticles& p = particles_;
  // An isosurface has no outside as a mesh does: either side facing the viewer counts.
  const float divisor = densityBiasDivisor(rules_.density, p.curvature[i], medianCurvature_, [&] {
    return std::abs(dot(p.normal[i], normalize(eye - p.position[i])));
  });
  const float b = rules_.volume.opacityBias;
  return divisor * std::max(1 - b + b * std::clamp(p.opacity[i], 0.0f, 1.0f), 0.05f) *
         viewDivisor(p.position[i]) * faceDivisor(i);
}

float VolumeParticleSystem::faceDivisor(std::size_t i) const {
  const float weight = std::clamp(rules_.volume.backFaceWeight, 0.0f, 1.0f);
  if (!seenView_ || weight == 1 || frontSide_ == 0) return 1;
  const VolumeParticles& p = particles_;
  const Vec3f toEye = seenView_->eye - p.position[i];
  const float distance = length(toEye);
  if (!(distance > 0)) return 1;
  const float facing = static_cast<float>(frontSide_) * dot(p.normal[i], toEye) / distance;
  // Full weight from facing 0 up (silhouettes included), `weight` from -0.2 down.
  const float front = std::clamp(facing / kBackFaceRamp + 1, 0.0f, 1.0f);
  return std::max(weight + (1 - weight) * front, 0.05f);
}

float VolumeParticleSystem::viewDivisor(Vec3f point) const {
  if (!seenView_) return 1;
  // Density per screen area: particles a world spacing h apart at distance d are h f / d
  // pixels apart, so per pixel they are (d / mean)² as dense as at the mean distance: the
  // divisor (mean / d)² reports a far particle denser, a near one sparser.
  const float d = std::max(length(point - seenView_->eye), 1e-6f);
  const float factor = std::clamp((meanDistance_ / d) * (meanDistance_ / d), 0.05f, 20.0f);
  // (pow on every particle of every step is not free; at the default weight it is the factor.)
  const float weight = rules_.volume.viewWeight;
  return weight == 1 ? factor : std::pow(factor, weight);
}

void VolumeParticleSystem::rebirth(std::size_t i, int candidates, float meanDensity,
                                   bool gridBuilt) {
  VolumeParticles& p = particles_;
  ++p.generation[i];
  Vec3f best;
  const bool holdsBest = rebirthAtSparsest(
      candidates, meanDensity,
      [&](int c) {
        place(i, kRebirthStream + static_cast<std::uint64_t>(c), false);
        // Particles where they are seen: a few more tries at a place on screen (the margin
        // keeps those about to come into view; births go where the frame shows them).
        for (int t = 1; seenView_ && t < kInViewTries && !onScreen(p.position[i]); ++t)
          place(i,
                kInViewStream + 256 * static_cast<std::uint64_t>(t) + static_cast<std::uint64_t>(c),
                false);
        sampleOne(i);
        // Off screen only where no candidate is in view.
        if (seenView_ && !inSight(p.position[i])) return std::numeric_limits<float>::max();
        if (p.level[i] < 0 || !(p.opacity[i] > 0)) return std::numeric_limits<float>::max();
        return gridBuilt ? cellDensity(p.position[i]) : 0.0f;
      },
      [&] { best = p.position[i]; });
  if (!holdsBest) {
    p.position[i] = best;
    sampleOne(i);
  }
  placeNearIsosurface(i);
  if (p.level[i] < 0 || !(p.opacity[i] > 0)) lostBirths_.fetch_add(1, std::memory_order_relaxed);
  if (seenView_) {
    rebirths_.fetch_add(1, std::memory_order_relaxed);
    if (inSight(p.position[i])) rebirthsInView_.fetch_add(1, std::memory_order_relaxed);
  }
  p.target[i] = std::isnan(fixedTarget_) ? p.scalar[i] : fixedTarget_;
  CounterRandom random(seed_, (kRebirthStream << 32) | p.id[i], p.generation[i] + 1000003);
  p.velocity[i] = randomTangent(p.gradient[i], random) * scales_.speed;
  p.density[i] = gridBuilt ? densityAt(p.position[i]) : 1;
}

void VolumeParticleSystem::focusSeedersOnView() {
  if (seenView_) {
    // Births where the camera looks: only the bricks whose boxes reach into the view.
    const bool sighted = sightKnown();
    const auto seen = [&](Vec3f low, Vec3f high) {
      return seenView_->mayContain(low, high, kViewMargin) &&
             (!sighted || sight_.mayBeInFront(low, high));
    };
    // Within them, points the frame shows first.
    const auto shown = [this](Vec3f point) { return onScreen(point); };
    seeder_.focus(seen, shown);
    coarseSeeder_.focus(seen, shown);
    if (lodSeeder_) lodSeeder_->focus(seen, shown);
  }
  if (io_ == Io::kAsync) seeder_.holdResident();
  if (lodActive_ && lodSeeder_) lodSeeder_->holdResident();
}

void VolumeParticleSystem::unfocusSeeders() {
  seeder_.release();
  if (lodSeeder_) lodSeeder_->release();
  seeder_.unfocus();
  coarseSeeder_.unfocus();
  if (lodSeeder_) lodSeeder_->unfocus();
}

VolumeStepStatistics VolumeParticleSystem::step(float dt, const StepView& view) {
  KINVIS_CHECK(dt > 0);
  ++stepCount_;
  updateScales();
  const auto start = std::chrono::steady_clock::now();
  VolumeStepStatistics stats;
  VolumeParticles& p = particles_;
  const std::size_t n = p.size();
  const RuleSet& rules = rules_;

  // The fields where the particles are, and the bricks they need next.
  sampleFields(stats, &view);
  requestBricks(stats);
  if (io_ == Io::kSync && !resolved_->missing.empty()) {
    cache_.waitForLoads();
    const std::size_t requested = stats.bricksRequested;
    stats = {};
    stats.bricksRequested = requested;
    sampleFields(stats, &view);
  }
  stats.sampleSeconds = secondsSince(start);

  const bool needNeighbors = needsNeighbors(rules);
  if (needNeighbors) grid_.build(p.position, scales_.radius);
  slotOrder_.update(p, needNeighbors ? &grid_ : nullptr, stepCount_);
  if (needNeighbors)
    neighborSums_.compute(grid_, p.velocity, {scales_.radius, spacing_, scales_.densityNormalizer},
                          {flockVelocity_, repulsion_, p.density});
  const double neighborsDone = secondsSince(start);
  stats.gridSeconds = neighborsDone - stats.sampleSeconds;

  // Velocity rules as on meshes (random, §3.2 curvature, §3.3 flock and preferred direction),
  // then §3.1 for volumes: the component along the gradient removed by its strength, speed
  // renormalised; then the move with the repulsion displacement (§3.4, constrained the same
  // way) and the pull back to the particle's isosurface.
  const SteeringWeights weights = steeringWeights(rules, dt);
  const float speed = scales_.speed;
  const float pullWeight = stepWeight(rules.volume.pull, dt);
  const float strong = std::max(rules.volume.strongGradient * medianGradient_, 1e-30f);
  const float minGradient = 1e-3f * medianGradient_;
  const float repulsionScale = rules.repulsion.enabled ? rules.repulsion.c * spacing_ * dt : 0;
  const float maxForce = rules.repulsion.maxForce;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kParticleGrain), [&](const auto& range) {
    const std::size_t b = range.begin(), e = range.end();
    std::vector<Vec3f>& zeros = resolved_->perThread.local().zeros;
    zeros.assign(e - b, Vec3f{});
    std::copy(p.velocity.begin() + static_cast<std::ptrdiff_t>(b),
              p.velocity.begin() + static_cast<std::ptrdiff_t>(e),
              previous_.begin() + static_cast<std::ptrdiff_t>(b));
    // The constraint's plane for the rules that project: ĝ scaled by sqrt(w), so that
    // d - n(n·d) = d - w(ĝ·d)ĝ, the same partial projection as the velocity's.
    for (std::size_t i = b; i < e; ++i) {
      const float g = p.gradientMagnitude[i];
      constraint_[i] =
          g > 0 ? p.gradient[i] * (std::sqrt(std::min(g / strong, 1.0f)) / g) : Vec3f{};
    }
    auto velocity = slice(p.velocity, b, e);
    applySteering(velocity,
                  {.randomPlane = slice(p.normal, b, e),
                   .id = slice(p.id, b, e),
                   .direction = slice(p.direction, b, e),
                   .confidence = slice(p.confidence, b, e),
                   .flockVelocity = slice(flockVelocity_, b, e),
                   .preferredPlane = slice(constraint_, b, e)},
                  rules, weights, seed_, stepCount_, speed);
    applyGradientConstraint(velocity, slice(p.gradient, b, e), strong);
    renormalizeSpeed(velocity, slice(previous_, b, e), zeros, speed);
    for (std::size_t i = b; i < e; ++i) {
      Vec3f move = p.velocity[i] * dt;
      if (repulsionScale > 0) {
        Vec3f force = repulsion_[i];
        const float magnitude = length(force);
        if (magnitude > maxForce) force = force * (maxForce / magnitude);
        const Vec3f c = constraint_[i];
        move = move + (force - c * dot(c, force)) * repulsionScale;
      }
      move = move + surfacePull(p.scalar[i], p.gradient[i], p.target[i], pullWeight, minGradient);
      p.position[i] = p.position[i] + move;
      p.age[i] += dt;
    }
  });
  const double moveDone = secondsSince(start);
  stats.moveSeconds = moveDone - neighborsDone;

  // Every particle lost to the surfaces (outside the volume, or where it is transparent)
  // starts fading out now, whatever its age: there is nothing there for it to show.
  for (std::size_t i = 0; i < n; ++i) {
    if (p.level[i] >= 0 && p.opacity[i] > 0) continue;
    ++stats.lostParticles;
    if (p.deathAge[i] < 0) {
      p.deathAge[i] = p.age[i];
      ++stats.deathsStarted;
    }
  }

  // Particles where they are seen (rules.volume.viewWeight): one off screen past its minimum
  // age fades out, to be born again in view, unless the last rebirths found no place in view
  // (the camera looks where there is nothing to show: the particles then stay).
  seenView_.reset();
  if (view.focalPixels > 0 && rules.volume.viewWeight > 0 && n > 0) {
    double sum = 0;
    for (std::size_t i = 0; i < n; ++i) sum += length(p.position[i] - view.eye);
    meanDistance_ = static_cast<float>(sum / static_cast<double>(n));
    if (meanDistance_ > 0) seenView_ = view;
  }
  // Seeding weighted by the view: at the first step a view sees, particles it does not show
  // (off screen, or behind a nearer surface in their tile) have never been shown; they are
  // placed again at once on screen, as a rebirth under the view places them, rather than
  // retiring over the next seconds; until kViewSeedConcentration times as many are on screen
  // as the widened frustum held per world area (a view of a few per cent of a surface would
  // otherwise take every particle, and the crowd would spread off screen and retire in a
  // wave). A small view of large bricks takes several rebirths' tries per place found, and
  // what is in front is known only roughly from particles seeded per world area (a screen
  // tile none of them reached has nothing in front): up to kViewSeedRounds rounds, each seeing
  // the particles as the last placed them, while a round still finds places for a tenth of
  // those it tries. Which particles move is decided in slot order, so the result does not
  // depend on the threads.
  const bool seededNow = seenView_ && !viewSeeded_;
  if (seededNow) {
    viewSeeded_ = true;
    respaceRounds_ = kRespaceRounds;
    std::size_t framed = 0;
    for (std::size_t i = 0; i < n; ++i) framed += seenView_->sees(p.position[i], kViewMargin);
    const std::size_t wanted =
        std::min(n, static_cast<std::size_t>(kViewSeedConcentration * static_cast<float>(framed)));
    std::vector<std::uint32_t> unseen;
    std::vector<std::uint8_t> moved(n, 0);
    for (int round = 0; round < kViewSeedRounds; ++round) {
      if (round > 0) seeNow(*seenView_);
      unseen.clear();
      for (std::size_t i = 0; i < n; ++i)
        if (!onScreen(p.position[i])) unseen.push_back(static_cast<std::uint32_t>(i));
      const std::size_t shown = n - unseen.size();
      if (shown >= wanted) break;
      unseen.resize(std::min(unseen.size(), wanted - shown));
      focusSeedersOnView();
      const std::size_t found = tbb::parallel_reduce(
          tbb::blocked_range<std::size_t>(0, unseen.size(), 256), std::size_t{0},
          [&](const auto& range, std::size_t count) {
            for (std::size_t k = range.begin(); k < range.end(); ++k) {
              rebirth(unseen[k], 1, 0, false);
              moved[unseen[k]] = 1;
              count += onScreen(p.position[unseen[k]]);
            }
            return count;
          },
          std::plus<>());
      unfocusSeeders();
      if (found * 10 < unseen.size()) break;
    }
    stats.seededForView = static_cast<std::size_t>(std::count(moved.begin(), moved.end(), 1));
  }
  // Hidden particles (in the frustum, behind a nearer surface in their tile) go the same way,
  // while the last rebirths found places in front for most of them.
  if (seenView_ && (lastRebirths_ == 0 || lastRebirthsInView_ > 0)) {
    const bool retireHidden = lastRebirths_ == 0 || 2 * lastRebirthsInView_ >= lastRebirths_;
    const std::size_t retired = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, n, kParticleGrain), std::size_t{0},
        [&](const auto& range, std::size_t count) {
          for (std::size_t i = range.begin(); i < range.end(); ++i) {
            // Unseen, a particle need not live its minimum age; each life waits its own share
            // of it, a half to one and a half, so particles born together (after the camera
            // moved) do not retire together again: with one age for all a close-up pulsed, up
            // to two thirds of the particles fading at once, every minimum age and fade.
            if (p.deathAge[i] >= 0 || p.age[i] < 0.5f * rules.density.minAge) continue;
            if (seenView_->sees(p.position[i], kViewMargin) &&
                (!retireHidden || inSight(p.position[i])))
              continue;
            CounterRandom wait(seed_, kRetireStream,
                               (std::uint64_t{p.id[i]} << 32) | p.generation[i]);
            if (p.age[i] < rules.density.minAge * (0.5f + wait.uniform())) continue;
            p.deathAge[i] = p.age[i];
            ++count;
          }
          return count;
        },
        std::plus<>());
    stats.deathsStarted += retired;
    stats.offViewDeaths += retired;
  }
  rebirths_ = 0;
  rebirthsInView_ = 0;
  lostBirths_ = 0;

  // Density lifetimes (§3.4), on the densities measured at the start of the step; with a view,
  // per screen area (rules.volume.viewWeight).
  const DensityRule& rule = rules.density;
  const Vec3f eye = view.eye;
  const float meanReported = reportDensities(
      p.density, [&](std::size_t i) { return reportedDivisor(i, eye); }, reportedDensity_);
  stats.meanDensity = meanReported;
  // (The densities of the seeding step itself were measured before it.)
  const bool respace = respaceRounds_ > 0 && !seededNow;
  if (needNeighbors && (stepCount_ % kSpacingInterval == 0 || respace)) {
    // The surfaces the particles settle on differ from the first guess: move h halfway (in
    // the logarithm) towards what the measured density says. After the first view's seeding
    // (which crowds the particles on screen up to kViewSeedConcentration times), most of the
    // way on each of the next kRespaceRounds steps: otherwise every neighbourhood held several
    // times the particles the radius means (neighbour sums and births as many times as
    // costly) for the seconds the halfway moves took. The measured density grows as h² on one
    // surface and up to h³ where the particles spread over a band of isosurfaces thicker than
    // the radius: h × density^-0.4 lies between, and three rounds settle it (tested).
    const double mean = deterministicSum(p.density) / static_cast<double>(n);
    if (mean > 1e-3)
      spacing_ =
          static_cast<float>(respace ? spacing_ * std::pow(std::clamp(mean, 1 / 16.0, 16.0), -0.4)
                                     : spacing_ * std::pow(std::clamp(mean, 0.25, 4.0), -0.25));
    if (respace) --respaceRounds_;
  }
  // Without a grid this step there is no density to compare rebirth positions by. The lost
  // particles above fade and are reborn even while the density rule is off.
  const int candidates = rule.enabled && needNeighbors ? std::max(rule.candidates, 1) : 1;
  // Rebirths draw from the resident fine bricks without taking the cache's lock on each try.
  focusSeedersOnView();
  const LifetimeCounts counts =
      applyLifetimes(p.age, p.deathAge, reportedDensity_,
                     {.deaths = rule.enabled,
                      .minAge = rule.minAge,
                      .deathThreshold = rule.deathFactor * meanReported,
                      .fadeTime = std::max(rule.fadeTime, 0.0f)},
                     [&](std::size_t i) { rebirth(i, candidates, meanReported, needNeighbors); });
  unfocusSeeders();
  lastRebirths_ = rebirths_.load();
  lastRebirthsInView_ = rebirthsInView_.load();
  stats.birthsInView = lastRebirthsInView_;
  stats.lostBirths = lostBirths_.load();
  stats.deathsStarted += counts.deathsStarted;
  stats.births = counts.births;
  stats.lifetimeSeconds = secondsSince(start) - moveDone;
  return stats;
}

ParticleState VolumeParticleSystem::state() const {
  const VolumeParticles& p = particles_;
  return {p.position, p.normal,    p.velocity,          p.age,
          p.density,  p.curvature, p.gradientMagnitude, p.generation};
}

void VolumeParticleSystem::fadeAlpha(std::span<float> alpha) const {
  fadeAlphas(particles_.age, particles_.deathAge, rules_.density.fadeTime, alpha);
}

}  // namespace kinvis
