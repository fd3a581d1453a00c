#include "runtime/bricks/volume_seeder.h"

#include <algorithm>
#include <cmath>

#include "base/check.h"

namespace kinvis {

VolumeSeeder::VolumeSeeder(BrickCache& cache, int level, Weight weight)
    : cache_(cache), level_(level), weight_(weight) {
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(cache.metadata().levels.size()));
  rebuild();
}

void VolumeSeeder::rebuild() {
  KINVIS_CHECK(!holding_);
  focusing_ = false;
  BrickCache& cache = cache_;
  const int level = level_;
  const Weight weight = weight_;
  bricks_.clear();
  cumulative_.clear();
  const store::StoreMetadata& meta = cache.metadata();
  const store::LevelGeometry& geometry = meta.levels[static_cast<std::size_t>(level)];
  const double stride = meta.brickSize - 1;
  double sum = 0;
  for (const store::BrickRecord& record : cache.storedBricks(level)) {
    if (!(record.opacityMax > 0)) continue;
    Candidate c;
    c.brick = store::brickFromKey(record.key, geometry.bricks);
    c.weightMax = record.opacityMax;
    if (weight == Weight::kOpacityGradient) c.weightMax *= std::sqrt(3.0f) * record.gradientScale;
    if (!(c.weightMax > 0)) continue;
    double volume = 1;
    for (int a = 0; a < 3; ++a) {
      c.low[a] = stride * static_cast<double>(c.brick[a]);
      const double high = std::min(c.low[a] + stride, static_cast<double>(geometry.dims[a] - 1));
      c.extent[a] = std::max(high - c.low[a], 0.0);
      volume *= c.extent[a];
    }
    if (!(volume > 0)) continue;
    if (level == static_cast<int>(meta.levels.size()) - 1) c.pinned = cache.get(level, c.brick);
    sum += volume * c.weightMax;
    bricks_.push_back(c);
    cumulative_.push_back(sum);
  }
}

void VolumeSeeder::holdResident() {
  held_.resize(bricks_.size());
  for (std::size_t c = 0; c < bricks_.size(); ++c)
    held_[c] = bricks_[c].pinned ? nullptr : cache_.peek(level_, bricks_[c].brick);
  holding_ = true;
}

void VolumeSeeder::release() {
  held_.clear();
  holding_ = false;
}

std::optional<Vec3d> VolumeSeeder::draw(CounterRandom& random, bool wait, int maxTries,
                                        bool request) {
  if (empty()) return std::nullopt;
  const store::LevelGeometry& geometry = cache_.metadata().levels[static_cast<std::size_t>(level_)];
  const int b = cache_.metadata().brickSize;
  for (int attempt = 0; attempt < maxTries; ++attempt) {
    const std::vector<double>& sums = focusing_ ? focusCumulative_ : cumulative_;
    const double target = (static_cast<double>(random.next() >> 11) * 0x1.0p-53) * sums.back();
    const auto it = std::upper_bound(sums.begin(), sums.end(), target);
    const auto pick = static_cast<std::size_t>(
        std::min<std::ptrdiff_t>(it - sums.begin(), static_cast<std::ptrdiff_t>(sums.size()) - 1));
    const std::size_t index = focusing_ ? focusIndex_[pick] : pick;
    const Candidate& c = bricks_[index];
    // A point of the brick's domain, and its cell in this brick (not the neighbour's, which
    // shares the domain's last plane).
    Vec3d world;
    BrickCell cell;
    cell.brick = c.brick;
    for (int a = 0; a < 3; ++a) {
      const double v =
          c.low[a] + c.extent[a] * (static_cast<double>(random.next() >> 11) * 0x1.0p-53);
      world[a] = geometry.origin[a] + geometry.spacing[a] * v;
      const double local = v - c.low[a];
      cell.i0[a] = std::min(static_cast<int>(std::floor(local)), b - 2);
      cell.t[a] = static_cast<float>(local - cell.i0[a]);
    }
    const float accept = random.uniform() * c.weightMax;
    // A pinned brick is read through a plain pointer: copying its shared pointer on every
    // try would make the threads that rebirth particles contend for one reference count.
    const store::BrickFields* fields = c.pinned.get();
    if (!fields && holding_ && !wait) {
      fields = held_[index].get();
      if (!fields) {
        if (request) cache_.request(level_, c.brick);
        continue;
      }
    }
    std::shared_ptr<const store::BrickFields> held;
    if (!fields) {
      held = wait ? cache_.get(level_, c.brick) : cache_.find(level_, c.brick);
      if (!held) {
        if (!wait && request) cache_.request(level_, c.brick);
        continue;
      }
      fields = held.get();
    }
    float value = sampleOpacity(*fields, b, cell, cache_.transferFunction());
    if (weight_ == Weight::kOpacityGradient) value *= length(sampleGradient(*fields, b, cell));
    if (value > accept) return world;
  }
  return std::nullopt;
}

}  // namespace kinvis
