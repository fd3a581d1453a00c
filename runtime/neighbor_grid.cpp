#include "runtime/neighbor_grid.h"

#include <algorithm>
#include <bit>

#include "base/check.h"

namespace kinvis {

void NeighborGrid::build(std::span<const Vec3f> positions, float radius) {
  KINVIS_CHECK(radius > 0);
  radius_ = radius;
  // Cells a hair wider than the radius, so that rounding in 1/radius can never put two points
  // within the radius two cells apart.
  inverseCell_ = (1.0f - 1e-6f) / radius;
  Vec3f lo{0, 0, 0}, hi{0, 0, 0};
  if (!positions.empty()) lo = hi = positions[0];
  for (const Vec3f& p : positions)
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], p[a]);
      hi[a] = std::max(hi[a], p[a]);
    }
  origin_ = lo;
  // Cell numbers must fit 64 bits: more than 2^21 cells along an axis would need a radius a
  // millionth of the data's extent, which no particle budget reaches; clamp rather than wrap.
  for (int a = 0; a < 3; ++a)
    cells_[a] = std::clamp<std::int64_t>(
        static_cast<std::int64_t>(std::floor((hi[a] - lo[a]) * inverseCell_)) + 1, 1,
        std::int64_t{1} << 21);
  // About two buckets per particle keeps collisions rare; a power of two makes it a mask.
  const std::uint64_t buckets = std::bit_ceil(std::max<std::uint64_t>(64, 2 * positions.size()));
  bucketMask_ = buckets - 1;
  bucketStart_.assign(buckets + 1, 0);
  cellOfParticle_.resize(positions.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, positions.size(), 8192),
                    [&](const auto& range) {
    for (std::size_t i = range.begin(); i < range.end(); ++i) {
      std::int64_t c[3];
      cellCoordinates(positions[i], c);
      cellOfParticle_[i] = cellNumber(c);
    }
  });
  for (std::size_t i = 0; i < positions.size(); ++i)
    ++bucketStart_[bucketOf(cellOfParticle_[i]) + 1];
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
  // Cells sharing a bucket are interleaved in slot order; a stable insertion sort by cell key
  // makes each cell's entries adjacent (buckets hold about one particle, so this is cheap).
  tbb::parallel_for(tbb::blocked_range<std::uint64_t>(0, buckets, 16384), [&](const auto& range) {
    for (std::uint64_t b = range.begin(); b < range.end(); ++b) {
      const std::uint32_t begin = bucketStart_[b], end = bucketStart_[b + 1];
      for (std::uint32_t k = begin + 1; k < end; ++k) {
        std::uint32_t j = k;
        while (j > begin && sortedCells_[j - 1] > sortedCells_[j]) {
          std::swap(sortedCells_[j - 1], sortedCells_[j]);
          std::swap(sorted_[j - 1], sorted_[j]);
          std::swap(sortedPositions_[j - 1], sortedPositions_[j]);
          --j;
        }
      }
    }
  });
  sortedX_.resize(positions.size());
  sortedY_.resize(positions.size());
  sortedZ_.resize(positions.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, positions.size(), 8192),
                    [&](const auto& range) {
    for (std::size_t k = range.begin(); k < range.end(); ++k) {
      sortedX_[k] = sortedPositions_[k].x;
      sortedY_[k] = sortedPositions_[k].y;
      sortedZ_[k] = sortedPositions_[k].z;
    }
  });
}

}  // namespace kinvis
