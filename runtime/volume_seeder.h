// Where particles are placed in a volume (issue 4, seeding and reinsertion): positions drawn
// with density proportional to opacity, so particles start where the data is opaque. Bricks
// are chosen from the store's brick index, weighted by their largest opacity and their extent,
// so empty space is never scanned (empty bricks are not even in the index); inside a brick a
// point is kept with probability opacity / the brick's largest opacity (rejection), which
// makes the overall density proportional to the interpolated opacity.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "base/random.h"
#include "base/vec.h"
#include "runtime/brick_cache.h"
#include "runtime/volume_sampler.h"

namespace kinvis {

class VolumeSeeder {
 public:
  // Seeds in `level` of the cache's store.
  VolumeSeeder(BrickCache& cache, int level);

  // A position drawn with density proportional to opacity, from `random`'s stream (so a
  // particle's counter makes it reproducible); loads the bricks it tries. Null when the level
  // holds no opacity at all, or when kMaxTries candidates in a row were rejected.
  std::optional<Vec3d> draw(CounterRandom& random);

  static constexpr int kMaxTries = 1000;
  bool empty() const { return cumulative_.empty() || cumulative_.back() <= 0; }

 private:
  struct Candidate {
    Index3 brick;
    Vec3d low, extent;  // the brick's domain in voxel coordinates
    float opacityMax;
  };
  BrickCache& cache_;
  VolumeSampler sampler_;
  int level_;
  std::vector<Candidate> bricks_;
  std::vector<double> cumulative_;  // running sum of opacityMax × domain volume
};

}  // namespace kinvis
