#include "runtime/volume_seeder.h"

#include <algorithm>

#include "base/check.h"

namespace kinvis {

VolumeSeeder::VolumeSeeder(BrickCache& cache, int level)
    : cache_(cache), sampler_(cache), level_(level) {
  const store::StoreMetadata& meta = cache.metadata();
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(meta.levels.size()));
  const store::LevelGeometry& geometry = meta.levels[static_cast<std::size_t>(level)];
  const double stride = meta.brickSize - 1;
  double sum = 0;
  for (const store::BrickRecord& record : cache.storedBricks(level)) {
    if (!(record.opacityMax > 0)) continue;
    Candidate c;
    c.brick = store::brickFromKey(record.key, geometry.bricks);
    c.opacityMax = record.opacityMax;
    double volume = 1;
    for (int a = 0; a < 3; ++a) {
      c.low[a] = stride * static_cast<double>(c.brick[a]);
      const double high = std::min(c.low[a] + stride, static_cast<double>(geometry.dims[a] - 1));
      c.extent[a] = std::max(high - c.low[a], 0.0);
      volume *= c.extent[a];
    }
    if (!(volume > 0)) continue;
    sum += volume * c.opacityMax;
    bricks_.push_back(c);
    cumulative_.push_back(sum);
  }
}

std::optional<Vec3d> VolumeSeeder::draw(CounterRandom& random) {
  if (empty()) return std::nullopt;
  const store::LevelGeometry& geometry = cache_.metadata().levels[static_cast<std::size_t>(level_)];
  for (int attempt = 0; attempt < kMaxTries; ++attempt) {
    const double target = (static_cast<double>(random.next() >> 11) * 0x1.0p-53) * cumulative_.back();
    const auto it = std::upper_bound(cumulative_.begin(), cumulative_.end(), target);
    const Candidate& c = bricks_[static_cast<std::size_t>(
        std::min<std::ptrdiff_t>(it - cumulative_.begin(), static_cast<std::ptrdiff_t>(bricks_.size()) - 1))];
    Vec3d world;
    for (int a = 0; a < 3; ++a) {
      const double v = c.low[a] + c.extent[a] * (static_cast<double>(random.next() >> 11) * 0x1.0p-53);
      world[a] = geometry.origin[a] + geometry.spacing[a] * v;
    }
    const VolumeSample s = sampler_.sampleLoaded(world, level_);
    const float accept = random.uniform() * c.opacityMax;
    if (s.level == level_ && !s.empty && s.opacity > accept) return world;
  }
  return std::nullopt;
}

}  // namespace kinvis
