// The decoded bricks of a store that a volume's particles sample, held within a byte budget
// (issue 4: the brick cache). Resident bricks are evicted by recency (least recently used
// first) and the budget is never exceeded; the coarsest level is pinned, so a sample always
// has some level to fall back to. A brick whose chunks fail their checksum (or do not decode)
// is reported once, by store, level and brick, and from then on treated as missing.
//
// This is the cache's synchronous core: a miss loads the brick on the calling thread. Reader
// threads that fetch ahead of the particles build on it.
#pragma once

#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "base/vec.h"
#include "formats/store.h"

namespace kinvis {

struct BrickCacheStatistics {
  std::uint64_t hits = 0, misses = 0;  // get() on a resident brick, and on any other
  std::uint64_t loads = 0;             // bricks read and decoded
  std::uint64_t bytesRead = 0;         // compressed bytes those loads read
  std::uint64_t evictions = 0;
  std::uint64_t emptyBricks = 0;       // get() on a brick the store does not hold
  std::uint64_t failedBricks = 0;      // bricks that failed to load (each counted once)
  std::uint64_t residentBytes = 0, peakResidentBytes = 0;
  std::vector<std::uint64_t> levelHits;  // hits per level, finest first
};

class BrickCache {
 public:
  // Reads every level's brick index and loads (and pins) the coarsest level's bricks.
  // Throws ResourceError when the coarsest level alone does not fit `budgetBytes`. `storeName`
  // names the store in failure reports.
  BrickCache(const store::StoreReader& reader, std::uint64_t budgetBytes,
             std::string storeName);

  // The decoded fields of `brick` of `level`, loading it if it is not resident (and evicting
  // the least recently used bricks to make room); null when the store does not hold it (an
  // empty brick: opacity zero everywhere) or when it failed to load. A brick too large for
  // what the pinned level leaves of the budget is returned without being kept.
  std::shared_ptr<const store::BrickFields> get(int level, Index3 brick);

  // Whether `brick` of `level` is stored (not empty), from the index read at construction.
  bool stored(int level, Index3 brick) const;

  // Bytes one resident brick takes: its decoded fields.
  std::uint64_t brickBytes() const { return brickBytes_; }
  std::uint64_t budgetBytes() const { return budgetBytes_; }

  BrickCacheStatistics statistics() const;
  // One line per brick that failed to load, in the order they failed:
  // "<store>: level L brick (x, y, z): checksum mismatch" (or "corrupt chunk").
  std::vector<std::string> failures() const;

 private:
  static std::uint64_t keyOf(int level, std::uint64_t brickKey) {
    return (static_cast<std::uint64_t>(level) << 56) | brickKey;
  }
  struct Resident {
    std::shared_ptr<const store::BrickFields> fields;
    std::list<std::uint64_t>::iterator recency;  // into recency_; end() when pinned
  };
  // Loads a brick; null (and reported) when it fails. Called with mutex_ held.
  std::shared_ptr<const store::BrickFields> load(int level, const store::BrickRecord& record);
  // Evicts least recently used bricks until `bytes` more fit the budget; false when they
  // cannot. Called with mutex_ held.
  bool makeRoom(std::uint64_t bytes);

  const store::StoreReader& reader_;
  std::string storeName_;
  std::uint64_t budgetBytes_;
  std::uint64_t brickBytes_ = 0;
  // Per level, the stored bricks' index records by brick key.
  std::vector<std::unordered_map<std::uint64_t, store::BrickRecord>> index_;

  mutable std::mutex mutex_;
  std::unordered_map<std::uint64_t, Resident> resident_;
  std::list<std::uint64_t> recency_;  // unpinned resident keys, most recently used first
  std::unordered_set<std::uint64_t> failed_;
  std::vector<std::string> failures_;
  BrickCacheStatistics stats_;
};

}  // namespace kinvis
