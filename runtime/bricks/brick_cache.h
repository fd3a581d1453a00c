// The bricks of a store that a volume's particles sample, held within a byte budget (issue 4:
// the brick cache), each in the store's own encodings (store::PackedBrick, decoded where a
// sample reads it: 18 bytes a voxel rather than 40 as floats). Resident bricks are evicted by
// recency (least recently used first) and the budget is never exceeded; the coarsest level is
// pinned, so a sample always has some level to fall back to. A brick whose chunks fail their
// checksum (or do not decode) is reported once, by store, level and brick, and from then on treated
// as missing.
//
// Two ways in: get() loads a missing brick on the calling thread; find() never waits, and
// request() queues a load for the cache's reader threads, which read and decode bricks in
// parallel (HDF5 reads take turns under the library's lock; decoding does not), so a frame
// can sample whatever is resident and pick up the rest when it arrives.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <list>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <string_view>
#include <thread>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include "base/interrupt.h"
#include "base/vec.h"
#include "formats/store.h"
#include "formats/transfer_function.h"

namespace kinvis {

struct BrickCacheStatistics {
  std::uint64_t hits = 0, misses = 0;  // get() or find() on a resident brick, and on any other
  std::uint64_t loads = 0;             // bricks read and decoded
  std::uint64_t bytesRead = 0;         // compressed bytes those loads read
  std::uint64_t evictions = 0;
  std::uint64_t emptyBricks = 0;   // get() on a brick the store does not hold
  std::uint64_t failedBricks = 0;  // bricks that failed to load (each counted once)
  std::uint64_t residentBytes = 0, peakResidentBytes = 0;
  std::vector<std::uint64_t> levelHits;  // hits per level, finest first
};

// One line of `--stats` (JSON lines): what happened between two snapshots of the statistics,
// typically one frame's worth, and the state after it:
// {"frame":F,"hits":…,"misses":…,"hit_rate":…,"loads":…,"bytes_read":…,"evictions":…,
//  "failed_bricks":…,"resident_bytes":…,"peak_resident_bytes":…,"level_hits":[…]}
// then the caller's `extra` fields in their order, then its `lists` (arrays of counts). hit_rate
// is hitRate() over the interval. No newline.
using StatisticsList = std::pair<std::string_view, std::span<const std::size_t>>;
std::string statisticsLine(std::int64_t frame, const BrickCacheStatistics& before,
                           const BrickCacheStatistics& after,
                           std::span<const std::pair<std::string_view, std::int64_t>> extra = {},
                           std::span<const StatisticsList> lists = {});

// How a brick that failed to load is reported, once:
// "<store>: level L brick (x, y, z): checksum mismatch" (or "corrupt chunk").
std::string brickFailureLine(const std::string& storeName, int level, Index3 brick,
                             store::ChunkStatus status);

// What share of lookups found their brick resident: hits / (hits + misses), 1 with none.
inline double hitRate(std::uint64_t hits, std::uint64_t misses) {
  return hits + misses > 0 ? static_cast<double>(hits) / static_cast<double>(hits + misses) : 1.0;
}

class BrickCache {
 public:
  // Reads every level's brick index and loads (and pins) the coarsest level's bricks.
  // Throws ResourceError when the coarsest level alone does not fit `budgetBytes`. `storeName`
  // names the store in failure reports.
  BrickCache(const store::StoreReader& reader, std::uint64_t budgetBytes, std::string storeName,
             int readerThreads = 2);
  // Stops the reader threads; loads in flight finish first.
  ~BrickCache();
  BrickCache(const BrickCache&) = delete;
  BrickCache& operator=(const BrickCache&) = delete;

  // The fields of `brick` of `level`, loading it if it is not resident (and evicting
  // the least recently used bricks to make room); null when the store does not hold it (an
  // empty brick: opacity zero everywhere) or when it failed to load. A brick too large for
  // what the pinned level leaves of the budget is returned without being kept.
  std::shared_ptr<const store::PackedBrick> get(int level, Index3 brick);

  // The brick's fields if it is resident (it counts as used), null otherwise; never loads.
  std::shared_ptr<const store::PackedBrick> find(int level, Index3 brick);
  // The same without counting a hit or a miss and without marking it used: for looking over
  // what is resident (e.g. where rebirths may go) rather than for sampling.
  std::shared_ptr<const store::PackedBrick> peek(int level, Index3 brick) const;
  // Queues a load of the brick for the reader threads, unless it is resident, already queued,
  // empty or failed. Returns at once. Requests are served first come, first served.
  void request(int level, Index3 brick);
  // Replaces every queued load (loads in flight finish) with `bricks`, served in the order
  // given: the caller's priorities, e.g. the bricks particles are in, the most crowded first,
  // then the bricks they are heading for. Bricks among them that are resident are marked as
  // used, so eviction keeps them, without counting as hits. Returns how many were queued.
  struct Address {
    int level = 0;
    Index3 brick;
  };
  std::size_t requestInOrder(std::span<const Address> bricks);
  // Waits until no load is queued or in flight; with `interrupter`, asks it every 50 ms and
  // throws CancelledError (the queued loads dropped, those in flight finishing) when it says so.
  void waitForLoads(const Interrupter* interrupter = nullptr);

  // Whether `brick` of `level` is stored (not empty), from the index read at construction.
  bool stored(int level, Index3 brick) const;
  // The index records of `level`'s stored bricks, in key order.
  std::vector<store::BrickRecord> storedBricks(int level) const;

  const store::StoreMetadata& metadata() const { return reader_.metadata(); }

  // Issue 14: the store seen through `transfer` instead of the function it was preprocessed
  // with, from now on, without reading anything again: each stored brick's opacityMax becomes
  // the function's largest over the brick's scalar range (so seeding and brick selection follow
  // it), and samplers derive opacity from the sampled scalar through it (VolumeSampler,
  // VolumeSeeder) instead of interpolating the stored opacity. Bricks the store did not keep
  // stay empty (store::unshownOpaqueBricks counts what the function would need of them). Null
  // goes back to the store's own. Call between steps, never while samplers run.
  void setTransferFunction(std::shared_ptr<const TransferFunction> transfer);
  // The function set, or null for the store's own.
  const TransferFunction* transferFunction() const { return transfer_.get(); }

  // Bytes one resident brick takes: its packed fields.
  std::uint64_t brickBytes() const { return brickBytes_; }
  std::uint64_t budgetBytes() const { return budgetBytes_; }

  BrickCacheStatistics statistics() const;
  // A test hook: every brick read from now on takes at least this long, as from a slow disk
  // (issue 14: a viewer's frames must not wait for them). 0 turns it off.
  void setReadLatencyForTests(std::chrono::microseconds latency) { readLatency_ = latency; }
  // One line per brick that failed to load, in the order they failed:
  // "<store>: level L brick (x, y, z): checksum mismatch" (or "corrupt chunk").
  std::vector<std::string> failures() const;

  // A brick of a level as one key: the level in the top byte, the brick key (store::brickKey)
  // below it.
  static constexpr int kLevelShift = 56;
  static std::uint64_t keyOf(int level, std::uint64_t brickKey) {
    return (static_cast<std::uint64_t>(level) << kLevelShift) | brickKey;
  }
  static int levelOfKey(std::uint64_t key) { return static_cast<int>(key >> kLevelShift); }
  static std::uint64_t brickKeyOf(std::uint64_t key) {
    return key & ((std::uint64_t{1} << kLevelShift) - 1);
  }

 private:
  struct Resident {
    std::shared_ptr<const store::PackedBrick> fields;
    std::list<std::uint64_t>::iterator recency;  // into recency_; end() when pinned
  };
  std::uint64_t addressKey(int level, Index3 brick, std::uint64_t* brickKey) const;
  // A resident brick's fields, marked as used; null when not resident. With mutex_ held.
  std::shared_ptr<const store::PackedBrick> touch(std::uint64_t key, int level);
  // Reads and decodes a brick (without mutex_: reads may run in parallel).
  std::shared_ptr<store::PackedBrick> read(int level, const store::BrickRecord& record,
                                           store::ChunkStatus& status) const;
  // Reads a pending brick with `lock` (on mutex_) released, then admits it and marks it no
  // longer pending.
  std::shared_ptr<const store::PackedBrick> load(std::unique_lock<std::mutex>& lock, int level,
                                                 const store::BrickRecord& record);
  // Records a finished read: keeps the brick (evicting to make room) or reports the failure.
  // Returns the fields, null on failure. With mutex_ held.
  std::shared_ptr<const store::PackedBrick> admit(int level, const store::BrickRecord& record,
                                                  std::shared_ptr<store::PackedBrick> fields,
                                                  store::ChunkStatus status, bool pin);
  // Evicts least recently used bricks until `bytes` more fit the budget; false when they
  // cannot. With mutex_ held.
  bool makeRoom(std::uint64_t bytes);
  void readerLoop();

  // Decoded bricks nobody holds any more, kept for the next load to decode into: a brick's
  // arrays are then reused rather than freed and allocated again, which keeps the heap from
  // fragmenting (and the RSS from growing past the budget) while bricks are being replaced.
  // Shared with the deleters of the fields handed out, which may outlive the cache.
  struct Recycler;
  std::shared_ptr<Recycler> recycler_;

  const store::StoreReader& reader_;
  std::string storeName_;
  std::uint64_t budgetBytes_;
  std::atomic<std::chrono::microseconds> readLatency_{std::chrono::microseconds{0}};
  std::uint64_t brickBytes_ = 0;
  // Per level, the stored bricks' index records by brick key (opacityMax through transfer_).
  std::vector<std::unordered_map<std::uint64_t, store::BrickRecord>> index_;
  std::shared_ptr<const TransferFunction> transfer_;
  // The store's own opacityMax per record, kept while transfer_ replaces it.
  std::vector<std::unordered_map<std::uint64_t, float>> storedOpacityMax_;

  mutable std::mutex mutex_;
  std::unordered_map<std::uint64_t, Resident> resident_;
  std::list<std::uint64_t> recency_;  // unpinned resident keys, most recently used first
  std::unordered_set<std::uint64_t> failed_;
  std::vector<std::string> failures_;
  BrickCacheStatistics stats_;

  // The reader threads' queue: keys of queued loads in order, and the keys queued or in flight.
  std::deque<std::pair<int, store::BrickRecord>> queue_;
  std::unordered_set<std::uint64_t> pending_;
  std::condition_variable work_, idle_;
  bool stopping_ = false;
  std::vector<std::thread> readers_;  // last: started after everything else exists
};

// After frames in which the cache evicted bricks, hands the heap's free memory back to the
// system (malloc_trim). Bricks are six arrays of 128-384 KiB that come and go by the thousand;
// glibc serves them from a heap whose freed holes it keeps, which would let the RSS grow past
// the cache budget while bricks are being replaced. A fixed mmap threshold would avoid that
// too, but makes llvmpipe's per-frame allocations fault their pages in every frame.
// It runs once kReleaseEvictions bricks were evicted since the last time, not after every
// frame with one: malloc_trim walks the whole heap (about 70 ms with a 1 GiB cache), and a view
// whose working set fits the budget still replaces a few bricks a frame at its edges.
inline constexpr std::uint64_t kReleaseEvictions = 32;
void releaseEvictedMemory(std::uint64_t evictionsNow, std::uint64_t& evictionsAtLastRelease);

}  // namespace kinvis
