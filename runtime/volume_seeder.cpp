#include "runtime/volume_seeder.h"

#include <algorithm>
#include <cmath>

#include "base/check.h"

namespace kinvis {

VolumeSeeder::VolumeSeeder(BrickCache& cache, int level, Weight weight)
    : cache_(cache), sampler_(cache), level_(level), weight_(weight) {
  const store::StoreMetadata& meta = cache.metadata();
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(meta.levels.size()));
  const store::LevelGeometry& geometry = meta.levels[static_cast<std::size_t>(level)];
  const double stride = meta.brickSize - 1;
  double sum = 0;
  for (const store::BrickRecord& record : cache.storedBricks(level)) {
    if (!(record.opacityMax > 0)) continue;
    Candidate c;
    c.brick = store::brickFromKey(record.key, geometry.bricks);
    c.weightMax = record.opacityMax;
    if (weight == Weight::kOpacityGradient)
      c.weightMax *= std::sqrt(3.0f) * record.gradientScale;
    if (!(c.weightMax > 0)) continue;
    double volume = 1;
    for (int a = 0; a < 3; ++a) {
      c.low[a] = stride * static_cast<double>(c.brick[a]);
      const double high = std::min(c.low[a] + stride, static_cast<double>(geometry.dims[a] - 1));
      c.extent[a] = std::max(high - c.low[a], 0.0);
      volume *= c.extent[a];
    }
    if (!(volume > 0)) continue;
    sum += volume * c.weightMax;
    bricks_.push_back(c);
    cumulative_.push_back(sum);
  }
}

std::optional<Vec3d> VolumeSeeder::draw(CounterRandom& random, bool wait, int maxTries) {
  if (empty()) return std::nullopt;
  const store::LevelGeometry& geometry = cache_.metadata().levels[static_cast<std::size_t>(level_)];
  for (int attempt = 0; attempt < maxTries; ++attempt) {
    const double target = (static_cast<double>(random.next() >> 11) * 0x1.0p-53) * cumulative_.back();
    const auto it = std::upper_bound(cumulative_.begin(), cumulative_.end(), target);
    const Candidate& c = bricks_[static_cast<std::size_t>(
        std::min<std::ptrdiff_t>(it - cumulative_.begin(), static_cast<std::ptrdiff_t>(bricks_.size()) - 1))];
    Vec3d world;
    for (int a = 0; a < 3; ++a) {
      const double v = c.low[a] + c.extent[a] * (static_cast<double>(random.next() >> 11) * 0x1.0p-53);
      world[a] = geometry.origin[a] + geometry.spacing[a] * v;
    }
    const VolumeSample s = wait ? sampler_.sampleLoaded(world, level_) : sampler_.sample(world, level_);
    const float accept = random.uniform() * c.weightMax;
    const float value = weight_ == Weight::kOpacity ? s.opacity : s.opacity * length(s.gradient);
    if (s.level == level_ && !s.empty && value > accept) return world;
  }
  return std::nullopt;
}

}  // namespace kinvis
