// Fixed-radius neighbour queries for particles, rebuilt every step: a hashed uniform grid with
// cells one query radius wide, filled by a counting sort. Hashing keeps memory proportional to
// the particle count however small the radius is against the data's extent. A query visits the
// 27 cells around a point, so its cost is set by the local density, never by N (no O(N²)).
#pragma once

#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include "base/vec.h"

namespace kinvis {

class NeighborGrid {
 public:
  // Rebuilds the grid over `positions` for queries of radius `radius` (> 0).
  void build(std::span<const Vec3f> positions, float radius);

  float radius() const { return radius_; }

  // Calls visit(j, offset, distanceSquared) for every indexed particle j within radius() of
  // `point` (offset = point - positions[j]), the query particle itself included when it is
  // one of them. Read-only, so many threads may query at once.
  template <typename Visit>
  void forEachNeighbor(Vec3f point, Visit&& visit) const;

 private:
  // A cell's coordinates packed 21 bits each. Far-apart cells can share a key only when they
  // are 2^21 cells apart, never two of the 27 cells of one query.
  static std::uint64_t cellKey(std::int64_t x, std::int64_t y, std::int64_t z) {
    constexpr std::uint64_t mask = (1u << 21) - 1;
    return (static_cast<std::uint64_t>(x) & mask) | ((static_cast<std::uint64_t>(y) & mask) << 21) |
           ((static_cast<std::uint64_t>(z) & mask) << 42);
  }
  std::uint32_t bucketOf(std::uint64_t key) const {
    const std::uint64_t h = (key ^ (key >> 31)) * 0x9E3779B97F4A7C15ull;
    return static_cast<std::uint32_t>((h >> 24) & bucketMask_);
  }
  std::uint64_t cellOf(Vec3f p) const {
    return cellKey(static_cast<std::int64_t>(std::floor(p.x * inverseCell_)),
                   static_cast<std::int64_t>(std::floor(p.y * inverseCell_)),
                   static_cast<std::int64_t>(std::floor(p.z * inverseCell_)));
  }

  float radius_ = 1, inverseCell_ = 1;
  std::uint64_t bucketMask_ = 0;
  std::vector<std::uint32_t> bucketStart_;  // bucketMask_ + 2 entries
  std::vector<std::uint32_t> sorted_;       // particle indices grouped by bucket
  std::vector<Vec3f> sortedPositions_;      // positions in the same order, for locality
  std::vector<std::uint64_t> sortedCells_;  // and their cell keys: a bucket holds many cells
  std::vector<std::uint64_t> cellOfParticle_;  // build scratch, kept to avoid reallocating
  std::vector<std::uint32_t> cursor_;
};

template <typename Visit>
void NeighborGrid::forEachNeighbor(Vec3f point, Visit&& visit) const {
  const float r2 = radius_ * radius_;
  const auto cx = static_cast<std::int64_t>(std::floor(point.x * inverseCell_));
  const auto cy = static_cast<std::int64_t>(std::floor(point.y * inverseCell_));
  const auto cz = static_cast<std::int64_t>(std::floor(point.z * inverseCell_));
  // Distinct cells can share a bucket, so each entry's own cell is checked: a particle is
  // visited once, from the one cell it lies in.
  for (std::int64_t dz = -1; dz <= 1; ++dz)
    for (std::int64_t dy = -1; dy <= 1; ++dy)
      for (std::int64_t dx = -1; dx <= 1; ++dx) {
        const std::uint64_t key = cellKey(cx + dx, cy + dy, cz + dz);
        const std::uint32_t bucket = bucketOf(key);
        for (std::uint32_t k = bucketStart_[bucket]; k < bucketStart_[bucket + 1]; ++k) {
          if (sortedCells_[k] != key) continue;
          const Vec3f offset = point - sortedPositions_[k];
          const float d2 = dot(offset, offset);
          if (d2 <= r2) visit(sorted_[k], offset, d2);
        }
      }
}

}  // namespace kinvis
