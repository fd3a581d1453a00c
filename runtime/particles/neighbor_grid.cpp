#include "runtime/particles/neighbor_grid.h"

#include <algorithm>
#include <bit>
#include <utility>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include "base/check.h"

namespace kinvis {

// The brick keys each thread meets while the build computes cells, with the filter that keeps
// most repeats out.
struct NeighborGrid::CollectedKeys {
  static constexpr std::uint64_t kRecent = 4096;  // the filter's entries: 12 bits of hash
  struct PerThread {
    std::vector<std::uint64_t> keys;
    std::vector<std::uint64_t> recent;
  };
  tbb::enumerable_thread_specific<PerThread> perThread;
};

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
  for (int a = 0; a < 3; ++a) {
    lastCell_[a] = static_cast<float>(cells_[a] - 1);
    bricks_[a] = (cells_[a] + kBrickMask) >> kBrickBits;
  }
  const std::size_t n = positions.size();
  cellOfParticle_.resize(n);
  bucketOfParticle_.resize(n);
  // Each particle's brick key and place in it, as key · 16³ + place for now; each thread
  // collects the keys it meets, skipping those it has already collected (a direct-mapped
  // filter of recent keys catches nearly all repeats).
  CollectedKeys collected;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 8192), [&](const auto& range) {
    CollectedKeys::PerThread& local = collected.perThread.local();
    if (local.recent.empty()) local.recent.assign(CollectedKeys::kRecent, kNoBrick);
    std::uint64_t lastKey = kNoBrick;
    for (std::size_t i = range.begin(); i < range.end(); ++i) {
      std::int64_t c[3];
      cellCoordinates(positions[i], c);
      const std::uint64_t key = brickKey(c);
      cellOfParticle_[i] = (key << kBrickCellBits) + placeInBrick(c);
      // Neighbours in slot order mostly share a brick (the slots are in grid order every few
      // steps): that repeat costs one comparison.
      if (key == lastKey) continue;
      lastKey = key;
      std::uint64_t& recent = local.recent[(key * 0x9E3779B97F4A7C15ull) >> 52];
      if (recent == key) continue;
      recent = key;
      local.keys.push_back(key);
    }
  });
  rankOccupiedBricks(collected);
  // Dense numbers when the occupied bricks are few enough; two buckets per particle
  // otherwise, which keeps collisions rare (a power of two makes the modulo a mask).
  const std::uint64_t denseCells = std::uint64_t{brickKeys_.size()} << kBrickCellBits;
  collisionFree_ = denseCells <= 8 * std::uint64_t{n} && denseCells <= (std::uint64_t{1} << 31);
  const std::uint64_t buckets =
      collisionFree_ ? denseCells : std::bit_ceil(std::max<std::uint64_t>(64, 2 * n));
  bucketMask_ = collisionFree_ ? ~std::uint64_t{0} : buckets - 1;
  bucketStart_.resize(buckets + 1);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 8192), [&](const auto& range) {
    // Particles near each other in slot order mostly share a brick: look it up on a change.
    std::uint64_t lastKey = kNoBrick, rank = 0;
    for (std::size_t i = range.begin(); i < range.end(); ++i) {
      const std::uint64_t key = cellOfParticle_[i] >> kBrickCellBits;
      if (key != lastKey) {
        lastKey = key;
        rank = rankOfBrick(key);
      }
      const std::uint64_t place = cellOfParticle_[i] & ((std::uint64_t{1} << kBrickCellBits) - 1);
      cellOfParticle_[i] = (rank << kBrickCellBits) + place;
      bucketOfParticle_[i] = bucketOf(cellOfParticle_[i]);
    }
  });
  sorted_.resize(n);
  sortedX_.resize(n);
  sortedY_.resize(n);
  sortedZ_.resize(n);
  sortedCells_.resize(n);
  cursor_.resize(buckets);
  // A counting sort in parallel that gives exactly the sequential one's order: each part owns
  // a range of buckets, scans every particle (in slot order) and counts and places only those
  // of its own buckets. Scanning the buckets is cheap next to placing particles, and no two
  // parts write the same entry. One part per thread that may run, and none for fewer than
  // 32k particles: each part costs a scan of them all (400 KB of bucket numbers at 100k).
  const auto threads = std::min<std::size_t>(
      static_cast<std::size_t>(tbb::this_task_arena::max_concurrency()),
      tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
  const std::size_t parts =
      std::clamp<std::size_t>(std::min(threads, positions.size() >> 15), 1, 64);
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
      sortedX_[k] = positions[i].x;
      sortedY_[k] = positions[i].y;
      sortedZ_[k] = positions[i].z;
      sortedCells_[k] = cellOfParticle_[i];
    }
  });
  bucketStart_[buckets] = static_cast<std::uint32_t>(positions.size());
  // Cells sharing a bucket are interleaved in slot order; a stable insertion sort by cell key
  // makes each cell's entries adjacent (buckets hold about one particle, so this is cheap).
  if (!collisionFree_)
    tbb::parallel_for(tbb::blocked_range<std::uint64_t>(0, buckets, 16384), [&](const auto& range) {
      for (std::uint64_t b = range.begin(); b < range.end(); ++b) {
        const std::uint32_t begin = bucketStart_[b], end = bucketStart_[b + 1];
        for (std::uint32_t k = begin + 1; k < end; ++k) {
          std::uint32_t j = k;
          while (j > begin && sortedCells_[j - 1] > sortedCells_[j]) {
            std::swap(sortedCells_[j - 1], sortedCells_[j]);
            std::swap(sorted_[j - 1], sorted_[j]);
            std::swap(sortedX_[j - 1], sortedX_[j]);
            std::swap(sortedY_[j - 1], sortedY_[j]);
            std::swap(sortedZ_[j - 1], sortedZ_[j]);
            --j;
          }
        }
      }
    });
}

void NeighborGrid::rankOccupiedBricks(CollectedKeys& collected) {
  // The union of the threads' keys, sorted: the ranks do not depend on the thread count.
  brickKeys_.clear();
  for (const CollectedKeys::PerThread& local : collected.perThread)
    brickKeys_.insert(brickKeys_.end(), local.keys.begin(), local.keys.end());
  std::sort(brickKeys_.begin(), brickKeys_.end());
  brickKeys_.erase(std::unique(brickKeys_.begin(), brickKeys_.end()), brickKeys_.end());
  // The table rankOfBrick probes: at least twice as many entries as occupied bricks.
  const std::uint64_t size = std::bit_ceil(std::max<std::uint64_t>(16, 2 * brickKeys_.size()));
  brickTableMask_ = size - 1;
  brickTableShift_ = 64 - std::countr_zero(size);
  brickTableKeys_.assign(size, kNoBrick);
  brickTableRanks_.resize(size);
  for (std::uint64_t rank = 0; rank < brickKeys_.size(); ++rank) {
    const std::uint64_t key = brickKeys_[rank];
    std::uint64_t at = (key * 0x9E3779B97F4A7C15ull) >> brickTableShift_;
    while (brickTableKeys_[at] != kNoBrick) at = (at + 1) & brickTableMask_;
    brickTableKeys_[at] = key;
    brickTableRanks_[at] = rank;
  }
}

void NeighborGrid::renumberInGridOrder() {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, sorted_.size(), 16384),
                    [&](const auto& range) {
                      for (std::size_t k = range.begin(); k < range.end(); ++k)
                        sorted_[k] = static_cast<std::uint32_t>(k);
                    });
}

}  // namespace kinvis
