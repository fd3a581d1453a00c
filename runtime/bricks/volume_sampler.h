// Trilinear samples of a store's fields at world positions, read through a BrickCache, as
// formats/STORE.md ("Finding the brick of a world position") specifies: a sample reads exactly
// one brick of one level. The sampler never waits for I/O unless asked to: where the brick of
// the level wanted is not resident it requests it and samples the finest resident coarser
// level instead (the coarsest is pinned), so particles keep moving while bricks stream in.
// Opacity follows the cache's transfer function where one is set (BrickCache::
// setTransferFunction).
#pragma once

#include <optional>

#include "base/vec.h"
#include "formats/store.h"
#include "runtime/bricks/brick_cache.h"

namespace kinvis {

struct VolumeSample {
  float scalar = 0;
  Vec3f gradient;  // scalar units per world unit
  float k1 = 0, k2 = 0;
  Vec3f direction;  // unit, or zero where undefined
  float opacity = 0;
  // The level sampled, or -1 when none could be: outside the volume, or the brick of every
  // level there failed to load.
  int level = -1;
  // The level's brick there is not stored: opacity is zero throughout it (so are the other
  // fields here; STORE.md keeps only the scalar's range of such bricks).
  bool empty = false;
};

// Where a world position falls in a level: the brick and, per axis, the trilinear cell's first
// sample i0 in the brick and the weight t of the next one. Null outside the level's domain
// (0 <= v <= dims - 1 per axis) unless `clamp`, which clamps v into it first.
struct BrickCell {
  Index3 brick;
  int i0[3] = {0, 0, 0};
  float t[3] = {0, 0, 0};
};
std::optional<BrickCell> locateInLevel(const store::LevelGeometry& level, int brickSize,
                                       Vec3d world, bool clamp);

// The trilinear sample of a brick at a cell, each corner decoded as store::BrickFields would
// hold it (so the sample equals the one of the decoded floats, bit for bit). With `transfer` the
// opacity is the function of the interpolated scalar (BrickCache::setTransferFunction); without,
// the stored opacity interpolated.
VolumeSample sampleBrick(const store::PackedBrick& fields, int brickSize, const BrickCell& cell);
VolumeSample sampleBrick(const store::PackedBrick& fields, int brickSize, const BrickCell& cell,
                         const TransferFunction* transfer);
// The same for the opacity and the gradient alone (seeding reads nothing else).
float sampleOpacity(const store::PackedBrick& fields, int brickSize, const BrickCell& cell,
                    const TransferFunction* transfer = nullptr);
Vec3f sampleGradient(const store::PackedBrick& fields, int brickSize, const BrickCell& cell);

class VolumeSampler {
 public:
  explicit VolumeSampler(BrickCache& cache);

  // Never waits: the sample from level `finest` if its brick is resident; otherwise that brick
  // is requested and the finest coarser level whose brick is resident answers. Coarser levels
  // clamp the position into their slightly different domains (STORE.md); level `finest`
  // does not, so a position outside the volume gives level -1. `request` false: a brick that
  // is not resident is not requested either (a budget that chose its bricks keeps them), and
  // the bricks are only peeked at, not counted as hits or misses.
  VolumeSample sample(Vec3d world, int finest = 0, bool request = true);

  // The sample from `level` itself, loading its brick on this thread if needed (for tests
  // and for work that may wait). Level -1 when outside that level or when the brick failed.
  VolumeSample sampleLoaded(Vec3d world, int level);

 private:
  BrickCache& cache_;
  const store::StoreMetadata& meta_;
};

}  // namespace kinvis
