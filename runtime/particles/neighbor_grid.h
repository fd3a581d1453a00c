// Fixed-radius neighbour queries for particles, rebuilt every step: a uniform grid with cells
// one query radius wide over the particles' bounding box, filled by a counting sort. Cells are
// grouped in bricks of 16³ (x fastest inside a brick), and only the bricks that hold a
// particle are numbered, in ascending order of their place in the box: a cell's number is its
// brick's rank among the occupied bricks times 16³ plus its place in the brick. Particles on a
// surface occupy few of the box's bricks, so these numbers are dense: when the occupied
// bricks' cells number at most eight per particle, each cell has a bucket of its own and a
// query reads each row of cells as one range, with no check. Otherwise (particles scattered
// thinly over many bricks) a cell's bucket is its number modulo a table of about two buckets
// per particle and rows are checked for foreign cells; memory stays proportional to the
// particle count either way, however small the radius is against the data's extent. The
// numbering keeps cells near each other in space near each other in memory: the three cells
// of a row in x are consecutive buckets (two runs where the row crosses into the next brick),
// and the rows one step away in y and z are 16 and 256 cells away, not a whole plane of the
// box, so a pass over the cells in order keeps its neighbours' data in cache at millions of
// particles. A query visits the 27 cells around a point, so its cost is set by the local
// density, never by N (no O(N²)).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include "base/check.h"
#include "base/vec.h"

namespace kinvis {

class NeighborGrid {
 public:
  // Rebuilds the grid over `positions` (finite) for queries of radius `radius` (> 0).
  void build(std::span<const Vec3f> positions, float radius);

  float radius() const { return radius_; }
  // Whether every cell has a bucket of its own (the dense numbering; see above).
  bool collisionFree() const { return collisionFree_; }
  std::size_t occupiedBricks() const { return brickKeys_.size(); }

  // After the caller has moved its particles into grid order (slot k now holds what
  // particleAt(k) was), the same grid with particleAt(k) = k, without rebuilding it.
  void renumberInGridOrder();

  // Calls visit(j, offset, distanceSquared) for every indexed particle j within radius() of
  // `point` (offset = point - positions[j]), the query particle itself included when it is
  // one of them. Read-only, so many threads may query at once.
  template <typename Visit>
  void forEachNeighbor(Vec3f point, Visit&& visit) const {
    forEachSortedNeighbor(
        point, [&](std::uint32_t k, Vec3f offset, float d2) { visit(sorted_[k], offset, d2); });
  }

  // The grid-order entries [first, last) of the cell `point` lies in (adjacent: one cell's
  // particles are), empty when the cell holds none or the point lies outside the grid's box. A
  // look-up of one cell, for estimates cheaper than a query of its 27.
  void cellEntries(Vec3f point, std::uint32_t& first, std::uint32_t& last) const {
    first = last = 0;
    if (sortedCells_.empty()) return;
    for (int a = 0; a < 3; ++a) {
      const float v = (point[a] - origin_[a]) * inverseCell_;
      if (!(v >= 0 && v <= static_cast<float>(cells_[a]))) return;  // also NaN
    }
    std::int64_t c[3];
    cellCoordinates(point, c);  // the cell the build put such a point in
    const std::uint64_t cell = cellNumber(c);
    if (cell != kNoBrick) cellRange(cell, first, last);
  }

  // The particles in grid order: the same cell's particles are adjacent. Looping over queries
  // in this order, and reading per-particle data copied into it, keeps a neighbour pass in
  // cache; slot order would make every query a cache miss.
  std::size_t size() const { return sorted_.size(); }
  std::uint32_t particleAt(std::uint32_t k) const { return sorted_[k]; }
  std::span<const std::uint32_t> sortedSlots() const { return sorted_; }
  Vec3f sortedPosition(std::uint32_t k) const { return {sortedX_[k], sortedY_[k], sortedZ_[k]}; }
  // The same positions as three coordinate arrays, for vectorised loops.
  std::span<const float> sortedX() const { return sortedX_; }
  std::span<const float> sortedY() const { return sortedY_; }
  std::span<const float> sortedZ() const { return sortedZ_; }
  // The cell number of grid-order entry k; entries of one cell are adjacent.
  std::uint64_t sortedCell(std::uint32_t k) const { return sortedCells_[k]; }

  // Calls visit(begin, end) for ranges of grid-order entries that together are exactly the
  // entries of the 27 cells around `point`'s cell, in a fixed order, without a distance test:
  // for callers that test many points against one cell's neighbourhood at once.
  template <typename Visit>
  void forEachCandidate(Vec3f point, Visit&& visit) const;
  // Like forEachNeighbor, but visit(k, offset, distanceSquared) gets grid-order indices k.
  template <typename Visit>
  void forEachSortedNeighbor(Vec3f point, Visit&& visit) const;

 private:
  std::uint32_t bucketOf(std::uint64_t cell) const {
    return static_cast<std::uint32_t>(cell & bucketMask_);
  }
  // The cell coordinates of a point, relative to the box's first cell, clamped to the box (a
  // point outside it then queries a superset of its true neighbour cells, which the distance
  // test filters). Clamped in float, then truncated: the same cells as flooring and clamping
  // the integer (below 0 both give 0, and the last cell's index is exact in float), without a
  // floor (a branchy sequence on baseline x86-64) and safe for NaN (std::max(0, NaN) is 0).
  void cellCoordinates(Vec3f p, std::int64_t c[3]) const {
    for (int a = 0; a < 3; ++a)
      c[a] = static_cast<std::int32_t>(
          std::min(std::max(0.0f, (p[a] - origin_[a]) * inverseCell_), lastCell_[a]));
  }
  static constexpr int kBrickBits = 4;  // bricks of 16³ cells
  static constexpr int kBrickCellBits = 3 * kBrickBits;
  // At most 2^21 cells along an axis (build clamps), so 2^(21 - kBrickBits) bricks: a brick's
  // place in the box, times 16³, is below 2^(3·21) = 2^63 whatever the brick size.
  static_assert(kBrickBits >= 1 && kBrickBits <= 21);
  static constexpr std::int64_t kBrickMask = (std::int64_t{1} << kBrickBits) - 1;
  static constexpr std::uint64_t kNoBrick = ~std::uint64_t{0};
  // The brick of cell coordinates c, by its place in the box (x fastest).
  std::uint64_t brickKey(const std::int64_t c[3]) const {
    return static_cast<std::uint64_t>(
        (c[0] >> kBrickBits) +
        bricks_[0] * ((c[1] >> kBrickBits) + bricks_[1] * (c[2] >> kBrickBits)));
  }
  static std::uint64_t placeInBrick(const std::int64_t c[3]) {
    return static_cast<std::uint64_t>((c[0] & kBrickMask) + ((c[1] & kBrickMask) << kBrickBits) +
                                      ((c[2] & kBrickMask) << (2 * kBrickBits)));
  }
  // The rank of an occupied brick among the occupied bricks, or kNoBrick: open addressing in
  // a table of at least two entries per occupied brick.
  std::uint64_t rankOfBrick(std::uint64_t key) const {
    for (std::uint64_t at = (key * 0x9E3779B97F4A7C15ull) >> brickTableShift_;;
         at = (at + 1) & brickTableMask_) {
      const std::uint64_t k = brickTableKeys_[at];
      if (k == key) return brickTableRanks_[at];
      if (k == kNoBrick) return kNoBrick;
    }
  }
  // The number of the cell at coordinates c, or kNoBrick when its brick holds no particle.
  std::uint64_t cellNumber(const std::int64_t c[3]) const {
    const std::uint64_t rank = rankOfBrick(brickKey(c));
    return rank == kNoBrick ? kNoBrick : (rank << kBrickCellBits) + placeInBrick(c);
  }
  // Fills brickKeys_ and the rank table from the keys the build's threads collected.
  struct CollectedKeys;
  void rankOccupiedBricks(CollectedKeys& collected);
  // Entries of `cell` within its bucket, as [first, last); empty when the cell has none.
  void cellRange(std::uint64_t cell, std::uint32_t& first, std::uint32_t& last) const {
    const std::uint32_t bucket = bucketOf(cell);
    const std::uint32_t end = bucketStart_[bucket + 1];
    first = bucketStart_[bucket];
    while (first < end && sortedCells_[first] != cell) ++first;
    last = first;
    while (last < end && sortedCells_[last] == cell) ++last;
  }

  float radius_ = 1, inverseCell_ = 1;
  Vec3f origin_;
  std::int64_t cells_[3] = {1, 1, 1};
  float lastCell_[3] = {0, 0, 0};       // cells_ - 1, exact in float (cells_ <= 2^21)
  std::int64_t bricks_[3] = {1, 1, 1};  // cells_ / 16, rounded up
  // The occupied bricks: keys in ascending order, and the table rankOfBrick probes.
  std::vector<std::uint64_t> brickKeys_;
  std::vector<std::uint64_t> brickTableKeys_, brickTableRanks_;
  std::uint64_t brickTableMask_ = 0;
  int brickTableShift_ = 64;
  bool collisionFree_ = false;  // every bucket holds one cell: bucketMask_ is all ones
  std::uint64_t bucketMask_ = 0;
  std::vector<std::uint32_t> bucketStart_;          // one more entry than there are buckets
  std::vector<std::uint32_t> sorted_;               // particle indices grouped by bucket, then cell
  std::vector<float> sortedX_, sortedY_, sortedZ_;  // their positions, for locality
  std::vector<std::uint64_t> sortedCells_;     // and their cell numbers: a bucket holds many cells
  std::vector<std::uint64_t> cellOfParticle_;  // build scratch, kept to avoid reallocating
  std::vector<std::uint32_t> bucketOfParticle_;
  std::vector<std::uint32_t> cursor_;
};

template <typename Visit>
void NeighborGrid::forEachCandidate(Vec3f point, Visit&& visit) const {
  std::int64_t c[3];
  cellCoordinates(point, c);
  std::uint32_t pendingBegin = 0, pendingEnd = 0;
  auto add = [&](std::uint32_t first, std::uint32_t last) {
    if (first == last) return;
    // Neighbouring rows often sit back to back: hand them over as one range.
    if (first == pendingEnd && pendingEnd > pendingBegin) {
      pendingEnd = last;
      return;
    }
    if (pendingEnd > pendingBegin) visit(pendingBegin, pendingEnd);
    pendingBegin = first;
    pendingEnd = last;
  };
  // Cells outside the box hold no particle. The cells of a row inside one brick have
  // consecutive numbers, so consecutive buckets: their entries form one range unless a far-away
  // cell shares one of the buckets (checked). Such a row never wraps around the table: its
  // numbers lie in one aligned block of 16 and the table's size is a multiple of 16.
  if (sortedCells_.empty()) return;
  const auto lastEntry = static_cast<std::uint32_t>(sortedCells_.size() - 1);
  auto addCells = [&](std::uint64_t lo, std::uint64_t hi) {
    const std::uint32_t bucketLo = bucketOf(lo), bucketHi = bucketOf(hi);
    KINVIS_DCHECK(bucketLo <= bucketHi);
    if (collisionFree_) {
      add(bucketStart_[bucketLo], bucketStart_[bucketHi + 1]);
      return;
    }
    // Clean when each non-empty bucket's first and last entries (sorted by cell) are the row's
    // cell of that bucket: one to three buckets, tested without scanning their entries and
    // without branches, which cost more here than the loads.
    bool clean = true;
    for (std::uint32_t b = bucketLo; b <= bucketHi; ++b) {
      const std::uint32_t begin = bucketStart_[b], end = bucketStart_[b + 1];
      const std::uint64_t expected = lo + (b - bucketLo);
      const std::uint32_t firstAt = std::min(begin, lastEntry), lastAt = end > 0 ? end - 1 : 0;
      clean &= (begin == end) |
               ((sortedCells_[firstAt] == expected) & (sortedCells_[lastAt] == expected));
    }
    if (clean) {
      add(bucketStart_[bucketLo], bucketStart_[bucketHi + 1]);
      return;
    }
    for (std::uint64_t cell = lo; cell <= hi; ++cell) {
      std::uint32_t first, last;
      cellRange(cell, first, last);
      add(first, last);
    }
  };
  bool insideBrick = true;
  for (int a = 0; a < 3; ++a) {
    const std::int64_t local = c[a] & kBrickMask;
    insideBrick &= (local >= 1) & (local <= kBrickMask - 1);
  }
  if (insideBrick) {
    // The whole neighbourhood lies in the point's brick (the usual case): its rows are fixed
    // offsets from the cell's number. Cells of the brick beyond the box's end are empty, and
    // so is the whole neighbourhood when the brick holds no particle.
    const std::uint64_t centre = cellNumber(c);
    if (centre == kNoBrick) return;
    constexpr std::uint64_t kRow = std::uint64_t{1} << kBrickBits, kPlane = kRow * kRow;
    for (std::uint64_t plane = centre - kPlane; plane <= centre + kPlane; plane += kPlane)
      for (std::uint64_t row = plane - kRow; row <= plane + kRow; row += kRow)
        addCells(row - 1, row + 1);
  } else {
    const std::int64_t x0 = std::max<std::int64_t>(c[0] - 1, 0);
    const std::int64_t x1 = std::min<std::int64_t>(c[0] + 1, cells_[0] - 1);
    for (std::int64_t z = std::max<std::int64_t>(c[2] - 1, 0);
         z <= std::min(c[2] + 1, cells_[2] - 1); ++z)
      for (std::int64_t y = std::max<std::int64_t>(c[1] - 1, 0);
           y <= std::min(c[1] + 1, cells_[1] - 1); ++y)
        // The row's cells, split where it crosses from one brick into the next.
        for (std::int64_t xa = x0; xa <= x1;) {
          const std::int64_t xb = std::min(x1, xa | kBrickMask);
          const std::int64_t segmentStart[3] = {xa, y, z};
          const std::uint64_t start = cellNumber(segmentStart);
          if (start != kNoBrick) addCells(start, start + static_cast<std::uint64_t>(xb - xa));
          xa = xb + 1;
        }
  }
  if (pendingEnd > pendingBegin) visit(pendingBegin, pendingEnd);
}

template <typename Visit>
void NeighborGrid::forEachSortedNeighbor(Vec3f point, Visit&& visit) const {
  const float r2 = radius_ * radius_;
  forEachCandidate(point, [&](std::uint32_t begin, std::uint32_t end) {
    for (std::uint32_t k = begin; k < end; ++k) {
      const Vec3f offset = point - sortedPosition(k);
      const float d2 = dot(offset, offset);
      if (d2 <= r2) visit(k, offset, d2);
    }
  });
}

}  // namespace kinvis
