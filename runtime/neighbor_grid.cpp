#include "runtime/neighbor_grid.h"

#include <algorithm>
#include <bit>
#include <utility>

#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include "base/check.h"

namespace kinvis {

void NeighborGrid::build(std::span<const Vec3f> positions, float radius) {
  KINVIS_CHECK(radius > 0);
  radius_ = radius;
  // Cells a hair wider than the radius, so that rounding in 1/radius can never put two points
  // within the radius two cells apart.
  inverseCell_ = (1.0f - 1e-6f) / radius;
  // The bounding box, in parallel: min and max are exact in any order.
  using Box = std::pair<Vec3f, Vec3f>;
  auto widen = [](Box box, Vec3f lo, Vec3f hi) {
    for (int a = 0; a < 3; ++a) {
      box.first[a] = std::min(box.first[a], lo[a]);
      box.second[a] = std::max(box.second[a], hi[a]);
    }
    return box;
  };
  const Vec3f first = positions.empty() ? Vec3f{0, 0, 0} : positions[0];
  const auto [lo, hi] = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, positions.size(), 16384), Box{first, first},
      [&](const auto& range, Box box) {
        for (std::size_t i = range.begin(); i < range.end(); ++i)
          box = widen(box, positions[i], positions[i]);
        return box;
      },
      [&](const Box& a, const Box& b) { return widen(a, b.first, b.second); });
  origin_ = lo;
  // Cell numbers must fit 64 bits: more than 2^21 cells along an axis would need a radius a
  // millionth of the data's extent, which no particle budget reaches; clamp rather than wrap.
  for (int a = 0; a < 3; ++a)
    cells_[a] = std::clamp<std::int64_t>(
        static_cast<std::int64_t>(std::floor((hi[a] - lo[a]) * inverseCell_)) + 1, 1,
        std::int64_t{1} << 21);
  for (int a = 0; a < 3; ++a) bricks_[a] = (cells_[a] + kBrickMask) >> kBrickBits;
  // About two buckets per particle keeps collisions rare; a power of two makes it a mask.
  const std::uint64_t buckets = std::bit_ceil(std::max<std::uint64_t>(64, 2 * positions.size()));
  bucketMask_ = buckets - 1;
  bucketStart_.resize(buckets + 1);
  cellOfParticle_.resize(positions.size());
  bucketOfParticle_.resize(positions.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, positions.size(), 8192),
                    [&](const auto& range) {
    for (std::size_t i = range.begin(); i < range.end(); ++i) {
      std::int64_t c[3];
      cellCoordinates(positions[i], c);
      cellOfParticle_[i] = cellNumber(c);
      bucketOfParticle_[i] = bucketOf(cellOfParticle_[i]);
    }
  });
  sorted_.resize(positions.size());
  sortedPositions_.resize(positions.size());
  sortedCells_.resize(positions.size());
  cursor_.resize(buckets);
  // A counting sort in parallel that gives exactly the sequential one's order: each part owns
  // a range of buckets, scans every particle (in slot order) and counts and places only those
  // of its own buckets. Scanning the buckets is cheap next to placing particles, and no two
  // parts write the same entry. One part per thread that may run, and none for fewer than
  // 64k particles: each part costs a scan of them all.
  const auto threads = std::min<std::size_t>(
      static_cast<std::size_t>(tbb::this_task_arena::max_concurrency()),
      tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
  const std::size_t parts =
      std::clamp<std::size_t>(std::min(threads, positions.size() >> 16), 1, 64);
  const std::uint64_t partBuckets = (buckets + parts - 1) / parts;
  auto bucketsOfPart = [&](std::size_t part) {
    const std::uint64_t begin = std::min<std::uint64_t>(part * partBuckets, buckets);
    return std::pair{begin, std::min<std::uint64_t>(begin + partBuckets, buckets)};
  };
  std::vector<std::uint32_t> partCount(parts + 1, 0);
  tbb::parallel_for(std::size_t{0}, parts, [&](std::size_t part) {
    const auto [begin, end] = bucketsOfPart(part);
    std::fill(cursor_.begin() + static_cast<std::ptrdiff_t>(begin),
              cursor_.begin() + static_cast<std::ptrdiff_t>(end), 0u);
    for (std::size_t i = 0; i < positions.size(); ++i) {
      const std::uint32_t bucket = bucketOfParticle_[i];
      if (bucket >= begin && bucket < end) ++cursor_[bucket];
    }
    std::uint32_t running = 0;
    for (std::uint64_t b = begin; b < end; ++b) running += std::exchange(cursor_[b], running);
    partCount[part + 1] = running;
  });
  for (std::size_t part = 0; part < parts; ++part) partCount[part + 1] += partCount[part];
  tbb::parallel_for(std::size_t{0}, parts, [&](std::size_t part) {
    const auto [begin, end] = bucketsOfPart(part);
    for (std::uint64_t b = begin; b < end; ++b) {
      cursor_[b] += partCount[part];
      bucketStart_[b] = cursor_[b];
    }
    for (std::size_t i = 0; i < positions.size(); ++i) {
      const std::uint32_t bucket = bucketOfParticle_[i];
      if (bucket < begin || bucket >= end) continue;
      const std::uint32_t k = cursor_[bucket]++;
      sorted_[k] = static_cast<std::uint32_t>(i);
      sortedPositions_[k] = positions[i];
      sortedCells_[k] = cellOfParticle_[i];
    }
  });
  bucketStart_[buckets] = static_cast<std::uint32_t>(positions.size());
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

void NeighborGrid::renumberInGridOrder() {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, sorted_.size(), 16384),
                    [&](const auto& range) {
    for (std::size_t k = range.begin(); k < range.end(); ++k)
      sorted_[k] = static_cast<std::uint32_t>(k);
  });
}

}  // namespace kinvis
