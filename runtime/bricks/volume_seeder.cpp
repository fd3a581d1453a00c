#include "runtime/bricks/volume_seeder.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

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
  candidateOf_.clear();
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
    c.volume = volume;
    // (The pinned coarsest level, which places the first seeds, keeps the index's bound.)
    if (level == static_cast<int>(meta.levels.size()) - 1) c.pinned = cache.get(level, c.brick);
    sum += c.envelope ? c.envelope->cumulative.back() : volume * c.weightMax;
    candidateOf_.emplace(record.key, bricks_.size());
    bricks_.push_back(c);
    cumulative_.push_back(sum);
  }
}

VolumeSeeder::Envelope VolumeSeeder::envelopeOf(const Candidate& c,
                                                const store::PackedBrick& fields) const {
  const int b = cache_.metadata().brickSize;
  const TransferFunction* transfer = cache_.transferFunction();
  Envelope e;
  Index3 cells;
  for (int a = 0; a < 3; ++a) {
    cells[a] = static_cast<std::int64_t>(std::ceil(c.extent[a] - 1e-9));
    e.blocks[a] = std::max<std::int64_t>((cells[a] + kSubBlock - 1) / kSubBlock, 1);
  }
  const auto count = static_cast<std::size_t>(e.blocks.x * e.blocks.y * e.blocks.z);
  e.bound.assign(count, 0);
  e.cumulative.resize(count);
  // Per voxel of the domain (its cells' corners) what the blocks read: the scalar, the weight
  // (the opacity, times |g| when weighted by it) and |g|², each decoded once although the
  // blocks' corner planes overlap.
  const std::size_t voxels = static_cast<std::size_t>(b) * b * b;
  std::vector<float> scalars(voxels), weights(voxels), opacities(voxels), gradients2(voxels);
  for (std::int64_t k = 0; k <= cells.z; ++k)
    for (std::int64_t j = 0; j <= cells.y; ++j)
      for (std::int64_t i = 0; i <= cells.x; ++i) {
        const auto v = static_cast<std::size_t>((k * b + j) * b + i);
        const float scalar = fields.scalarAt(v);
        scalars[v] = scalar;
        const float here =
            transfer ? static_cast<float>(transfer->opacityAt(scalar)) : fields.opacityAt(v);
        opacities[v] = here;
        float weight = here;
        if (weight_ == Weight::kOpacityGradient) {
          const Vec3f g = fields.gradientAt(v);
          gradients2[v] = dot(g, g);
          weight *= std::sqrt(dot(g, g));
        }
        weights[v] = weight;
      }
  // Per block its voxels' scalar (or stored opacity) range and largest |g|: the corners of
  // every cell in it, so the bound holds for the trilinear samples inside.
  double sum = 0;
  for (std::int64_t z = 0; z < e.blocks.z; ++z)
    for (std::int64_t y = 0; y < e.blocks.y; ++y)
      for (std::int64_t x = 0; x < e.blocks.x; ++x) {
        const Index3 block{x, y, z};
        Index3 from, to;
        double blockVolume = 1;
        for (int a = 0; a < 3; ++a) {
          from[a] = block[a] * kSubBlock;
          to[a] = std::min<std::int64_t>(from[a] + kSubBlock, cells[a]);  // last corner plane
          blockVolume *=
              std::min(static_cast<double>(to[a]), c.extent[a]) - static_cast<double>(from[a]);
        }
        float low = std::numeric_limits<float>::max(), high = -low, opacity = 0, gradient = 0;
        // The trapezoid rule over the block's cells (exact for a trilinear weight): a corner
        // voxel counts 1/2 along each axis it ends.
        double trapezoid = 0;
        const auto end = [&](int a, std::int64_t i) {
          return from[a] < to[a] && (i == from[a] || i == to[a]) ? 0.5 : 1.0;
        };
        for (std::int64_t k = from.z; k <= to.z; ++k)
          for (std::int64_t j = from.y; j <= to.y; ++j)
            for (std::int64_t i = from.x; i <= to.x; ++i) {
              const auto v = static_cast<std::size_t>((k * b + j) * b + i);
              low = std::min(low, scalars[v]);
              high = std::max(high, scalars[v]);
              if (!transfer) opacity = std::max(opacity, opacities[v]);
              if (weight_ == Weight::kOpacityGradient) gradient = std::max(gradient, gradients2[v]);
              trapezoid += weights[v] * end(0, i) * end(1, j) * end(2, k);
            }
        double cellsInBlock = 1;
        for (int a = 0; a < 3; ++a) cellsInBlock *= std::max<std::int64_t>(to[a] - from[a], 1);
        e.mass += trapezoid / cellsInBlock * std::max(blockVolume, 0.0);
        if (transfer) opacity = static_cast<float>(transfer->maxOpacityOver(low, high));
        float bound = opacity;
        if (weight_ == Weight::kOpacityGradient) bound *= std::sqrt(gradient);
        const std::size_t index = static_cast<std::size_t>((z * e.blocks.y + y) * e.blocks.x + x);
        e.bound[index] = bound;
        sum += static_cast<double>(bound) * std::max(blockVolume, 0.0);
        e.cumulative[index] = sum;
      }
  return e;
}

void VolumeSeeder::refreshSums() {
  double sum = 0;
  for (std::size_t c = 0; c < bricks_.size(); ++c) {
    const Candidate& candidate = bricks_[c];
    sum += candidate.envelope ? candidate.envelope->cumulative.back()
                              : candidate.volume * candidate.weightMax;
    cumulative_[c] = sum;
  }
  if (!focusing_ && focusIndex_.empty()) return;
  double focused = 0;
  for (std::size_t k = 0; k < focusIndex_.size(); ++k) {
    const std::size_t c = focusIndex_[k];
    focused += weightOf(c);
    focusCumulative_[k] = focused;
  }
  if (!focusIndex_.empty()) focusing_ = focusing_ && focused > 0;
}

void VolumeSeeder::holdResident() {
  held_.assign(bricks_.size(), nullptr);
  std::vector<std::size_t> missing;  // held, without an envelope yet
  // When focusing, the focused candidates only: draws take no others, and a place sampled in
  // one that is not held is sampled through the cache instead (the same sample). Looking each
  // candidate up in the cache costs a few hundred nanoseconds, and a 1024³ torus's finest level
  // has about ten thousand, a third of them in view.
  const auto peekAt = [&](std::size_t c) {
    if (bricks_[c].pinned) return;
    held_[c] = cache_.peek(level_, bricks_[c].brick);
    if (held_[c] && !bricks_[c].envelope && missing.size() < kEnvelopesPerHold)
      missing.push_back(c);
  };
  forEachInScope(peekAt);
  // Each brick's envelope on its own (a third of a millisecond each on the 1024³ torus, about
  // ten a step while bricks stream in), in parallel.
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, missing.size(), 1), [&](const auto& range) {
    for (std::size_t k = range.begin(); k < range.end(); ++k) {
      Candidate& c = bricks_[missing[k]];
      c.envelope = std::make_shared<const Envelope>(envelopeOf(c, *held_[missing[k]]));
    }
  });
  if (!missing.empty()) refreshSums();
  heldIndex_.clear();
  heldCumulative_.clear();
  // The share by the weight's estimated integral (the envelope's mass; a brick without one, by
  // its bound), since draws reject against the bounds: the bricks whose bounds are looser do
  // not get more of the births.
  double held = 0, heldMass = 0, allMass = 0;
  const auto take = [&](std::size_t c) {
    const Candidate& candidate = bricks_[c];
    const double w = weightOf(c);
    const double mass = candidate.envelope ? candidate.envelope->mass : w;
    allMass += mass;
    if (!candidate.pinned && !held_[c]) return;
    held += w;
    heldMass += mass;
    heldIndex_.push_back(c);
    heldCumulative_.push_back(held);
  };
  forEachInScope(take);
  heldShare_ = allMass > 0 ? heldMass / allMass : 0.0;
  holding_ = true;
}

std::optional<Vec3d> VolumeSeeder::drawHeld(CounterRandom& random, int maxTries) {
  if (!holding_ || heldCumulative_.empty() || !(heldCumulative_.back() > 0)) return std::nullopt;
  return drawAmong(random, heldCumulative_, &heldIndex_, false, maxTries, false);
}

const store::PackedBrick* VolumeSeeder::held(Index3 brick) const {
  if (!holding_) return nullptr;
  const store::LevelGeometry& geometry = cache_.metadata().levels[static_cast<std::size_t>(level_)];
  const auto it = candidateOf_.find(store::brickKey(brick, geometry.bricks));
  if (it == candidateOf_.end()) return nullptr;
  const Candidate& c = bricks_[it->second];
  return c.pinned ? c.pinned.get() : held_[it->second].get();
}

void VolumeSeeder::release() {
  held_.clear();
  heldIndex_.clear();
  heldCumulative_.clear();
  heldShare_ = 0;
  holding_ = false;
}

std::optional<Vec3d> VolumeSeeder::draw(CounterRandom& random, bool wait, int maxTries,
                                        bool request) {
  if (empty()) return std::nullopt;
  return focusing_ ? drawAmong(random, focusCumulative_, &focusIndex_, wait, maxTries, request)
                   : drawAmong(random, cumulative_, nullptr, wait, maxTries, request);
}

std::optional<Vec3d> VolumeSeeder::drawAmong(CounterRandom& random, const std::vector<double>& sums,
                                             const std::vector<std::size_t>* indices, bool wait,
                                             int maxTries, bool request) {
  const store::LevelGeometry& geometry = cache_.metadata().levels[static_cast<std::size_t>(level_)];
  const int b = cache_.metadata().brickSize;
  for (int attempt = 0; attempt < maxTries; ++attempt) {
    const double target = (static_cast<double>(random.next() >> 11) * 0x1.0p-53) * sums.back();
    const auto it = std::upper_bound(sums.begin(), sums.end(), target);
    const auto pick = static_cast<std::size_t>(
        std::min<std::ptrdiff_t>(it - sums.begin(), static_cast<std::ptrdiff_t>(sums.size()) - 1));
    const std::size_t index = indices ? (*indices)[pick] : pick;
    const Candidate& c = bricks_[index];
    // The region drawn in: the block its envelope picks (by bound × volume), or the whole
    // domain, in voxels from the brick's corner.
    Vec3d from{0, 0, 0}, size = c.extent;
    float bound = c.weightMax;
    if (c.envelope) {
      const Envelope& e = *c.envelope;
      const double at =
          (static_cast<double>(random.next() >> 11) * 0x1.0p-53) * e.cumulative.back();
      const auto k = static_cast<std::size_t>(std::min<std::ptrdiff_t>(
          std::upper_bound(e.cumulative.begin(), e.cumulative.end(), at) - e.cumulative.begin(),
          static_cast<std::ptrdiff_t>(e.cumulative.size()) - 1));
      const Index3 block{static_cast<std::int64_t>(k) % e.blocks.x,
                         (static_cast<std::int64_t>(k) / e.blocks.x) % e.blocks.y,
                         static_cast<std::int64_t>(k) / (e.blocks.x * e.blocks.y)};
      for (int a = 0; a < 3; ++a) {
        from[a] = static_cast<double>(block[a] * kSubBlock);
        size[a] = std::min(from[a] + kSubBlock, c.extent[a]) - from[a];
      }
      bound = e.bound[k];
    }
    // A point of the region, and its cell in this brick (not the neighbour's, which shares
    // the domain's last plane).
    Vec3d world;
    BrickCell cell;
    cell.brick = c.brick;
    for (int a = 0; a < 3; ++a) {
      const double local =
          from[a] + size[a] * (static_cast<double>(random.next() >> 11) * 0x1.0p-53);
      world[a] = geometry.origin[a] + geometry.spacing[a] * (c.low[a] + local);
      cell.i0[a] = std::min(static_cast<int>(std::floor(local)), b - 2);
      cell.t[a] = static_cast<float>(local - cell.i0[a]);
    }
    const float accept = random.uniform() * bound;
    if (focusing_ && focusPrefer_ && 2 * attempt < maxTries &&
        !focusPrefer_({static_cast<float>(world.x), static_cast<float>(world.y),
                       static_cast<float>(world.z)}))
      continue;
    // A pinned brick is read through a plain pointer: copying its shared pointer on every
    // try would make the threads that rebirth particles contend for one reference count.
    const store::PackedBrick* fields = c.pinned.get();
    if (!fields && holding_ && !wait) {
      fields = held_[index].get();
      if (!fields) {
        if (request) cache_.request(level_, c.brick);
        continue;
      }
    }
    std::shared_ptr<const store::PackedBrick> held;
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
