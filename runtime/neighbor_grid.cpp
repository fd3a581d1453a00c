#include "runtime/neighbor_grid.h"

#include <algorithm>
#include <bit>

#include "base/check.h"

namespace kinvis {

void NeighborGrid::build(std::span<const Vec3f> positions, float radius) {
  KINVIS_CHECK(radius > 0);
  radius_ = radius;
  inverseCell_ = 1.0f / radius;
  // About two buckets per particle keeps collisions rare; a power of two makes the hash a mask.
  const std::uint64_t buckets = std::bit_ceil(std::max<std::uint64_t>(64, 2 * positions.size()));
  bucketMask_ = buckets - 1;
  bucketStart_.assign(buckets + 1, 0);
  cellOfParticle_.resize(positions.size());
  for (std::size_t i = 0; i < positions.size(); ++i) {
    cellOfParticle_[i] = cellOf(positions[i]);
    ++bucketStart_[bucketOf(cellOfParticle_[i]) + 1];
  }
  for (std::uint64_t b = 0; b < buckets; ++b) bucketStart_[b + 1] += bucketStart_[b];
  sorted_.resize(positions.size());
  sortedPositions_.resize(positions.size());
  sortedCells_.resize(positions.size());
  cursor_.assign(bucketStart_.begin(), bucketStart_.end() - 1);
  for (std::size_t i = 0; i < positions.size(); ++i) {
    const std::uint32_t k = cursor_[bucketOf(cellOfParticle_[i])]++;
    sorted_[k] = static_cast<std::uint32_t>(i);
    sortedPositions_[k] = positions[i];
    sortedCells_[k] = cellOfParticle_[i];
  }
}

}  // namespace kinvis
