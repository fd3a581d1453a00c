// Trilinear samples of a store's fields at world positions, read through a BrickCache, as
// formats/STORE.md ("Finding the brick of a world position") specifies: a sample reads exactly
// one brick of one level. The sampler never waits for I/O unless asked to: where the brick of
// the level wanted is not resident it requests it and samples the finest resident coarser
// level instead (the coarsest is pinned), so particles keep moving while bricks stream in.
// Opacity follows the cache's transfer function where one is set (BrickCache::
// setTransferFunction).
#pragma once

#include <optional>
#include <span>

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

// locateInLevel's brick, as store::brickKey, for float positions many times over (issue 16: a
// step asks it of every particle at every level): computed in float with the reciprocals of
// the spacing and the stride, and by locateInLevel itself where float rounding could tell
// another brick (within a margin of a brick's border, of the domain's edges, or outside).
// Returns exactly what locateInLevel's brick gives, or kNoBrickKey where it gives none.
inline constexpr std::uint64_t kNoBrickKey = ~std::uint64_t{0};
class BrickKeyLocator {
 public:
  BrickKeyLocator(const store::LevelGeometry& level, int brickSize);
  std::uint64_t keyOf(Vec3f world, bool clamp) const {
    std::int64_t brick[3];
    for (int a = 0; a < 3; ++a) {
      const float v = (world[a] - origin_[a]) * inverseSpacing_[a];
      if (!(v >= margin_ && v <= last_[a] - margin_)) return exactKey(world, clamp);
      const auto k = std::min(static_cast<std::int64_t>(v * inverseStride_), bricks_[a] - 1);
      // Near a border between bricks rounding could tell the neighbour: exactly there. (The
      // last brick reaches the domain's edge, which the test above keeps away from.)
      const float within = v - static_cast<float>(k) * stride_;
      if (!(within >= margin_) || (k < bricks_[a] - 1 && !(within <= stride_ - margin_)))
        return exactKey(world, clamp);
      brick[a] = k;
    }
    return store::brickKey({brick[0], brick[1], brick[2]}, {bricks_[0], bricks_[1], bricks_[2]});
  }
  // keyOf of each of `world` into `out` (as many): the same keys, the fast path computed for
  // many positions at once in 32-bit lanes the compiler vectorises.
  void keysOf(std::span<const Vec3f> world, bool clamp, std::span<std::uint64_t> out) const;

 private:
  std::uint64_t exactKey(Vec3f world, bool clamp) const;
  const store::LevelGeometry* level_;
  int brickSize_;
  float origin_[3], inverseSpacing_[3], last_[3];
  std::int64_t bricks_[3];
  std::int32_t lastBrick_[3];  // bricks_ - 1, for the 32-bit lanes
  bool keysFit32_ = false;     // every key of the level is below 2^31
  float stride_, inverseStride_, margin_;
};

// The trilinear sample of a brick at a cell: each field the sum of its eight corners' stored
// values weighted by the cell's trilinear weights, then scaled to its units (STORE.md's
// encodings), so a sample reads each corner's PackedSample once. Equal to interpolating the
// decoded floats (BrickFields) within float rounding. With `transfer` the opacity is the
// function of the interpolated scalar (BrickCache::setTransferFunction); without, the stored
// opacity interpolated. Halves are converted with F16C where the CPU has it (the same floats).
VolumeSample sampleBrick(const store::PackedBrick& fields, int brickSize, const BrickCell& cell);
VolumeSample sampleBrick(const store::PackedBrick& fields, int brickSize, const BrickCell& cell,
                         const TransferFunction* transfer);
// The same for many cells: out[i] is fields[i] sampled at cells[i], or an empty sample where
// fields[i] is null. Equal to sampleBrick's, bit for bit.
void sampleBricks(std::span<const store::PackedBrick* const> fields,
                  std::span<const BrickCell> cells, int brickSize, const TransferFunction* transfer,
                  std::span<VolumeSample> out);
// sampleBricks as on a CPU without F16C (halves converted by bit arithmetic): for tests, which
// check that both give the same floats.
void sampleBricksWithoutF16c(std::span<const store::PackedBrick* const> fields,
                             std::span<const BrickCell> cells, int brickSize,
                             const TransferFunction* transfer, std::span<VolumeSample> out);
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
