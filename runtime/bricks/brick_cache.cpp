#include "runtime/bricks/brick_cache.h"

#include <malloc.h>

#include <algorithm>
#include <thread>
#include <utility>

#include <nlohmann/json.hpp>

#include "base/check.h"
#include "base/error.h"

namespace kinvis {
namespace {

// Bytes the packed fields hold (their arrays' capacities): what residency costs.
std::uint64_t bytesOf(const store::PackedBrick& f) {
  return f.bytes();
}

std::string mebibytes(std::uint64_t bytes) {
  return std::to_string((bytes + (1u << 20) - 1) >> 20) + " MiB";
}

}  // namespace

struct BrickCache::Recycler {
  static constexpr std::size_t kLimit = 16;  // bricks kept for reuse at the most
  std::mutex mutex;
  std::vector<std::unique_ptr<store::PackedBrick>> spare;

  std::unique_ptr<store::PackedBrick> take() {
    std::lock_guard lock(mutex);
    if (spare.empty()) return std::make_unique<store::PackedBrick>();
    std::unique_ptr<store::PackedBrick> fields = std::move(spare.back());
    spare.pop_back();
    return fields;
  }
  void give(std::unique_ptr<store::PackedBrick> fields) {
    std::lock_guard lock(mutex);
    if (spare.size() < kLimit) spare.push_back(std::move(fields));
  }
};

std::string brickFailureLine(const std::string& storeName, int level, Index3 brick,
                             store::ChunkStatus status) {
  return storeName + ": level " + std::to_string(level) + " brick (" + std::to_string(brick.x) +
         ", " + std::to_string(brick.y) + ", " + std::to_string(brick.z) + "): " +
         (status == store::ChunkStatus::kChecksumMismatch ? "checksum mismatch" : "corrupt chunk");
}

std::string statisticsLine(std::int64_t frame, const BrickCacheStatistics& before,
                           const BrickCacheStatistics& after,
                           std::span<const std::pair<std::string_view, std::int64_t>> extra,
                           std::span<const StatisticsList> lists) {
  KINVIS_CHECK_EQ(before.levelHits.size(), after.levelHits.size());
  const std::uint64_t hits = after.hits - before.hits, misses = after.misses - before.misses;
  nlohmann::ordered_json line;
  line["frame"] = frame;
  line["hits"] = hits;
  line["misses"] = misses;
  line["hit_rate"] = hitRate(hits, misses);
  line["loads"] = after.loads - before.loads;
  line["bytes_read"] = after.bytesRead - before.bytesRead;
  line["evictions"] = after.evictions - before.evictions;
  line["failed_bricks"] = after.failedBricks - before.failedBricks;
  line["resident_bytes"] = after.residentBytes;
  line["peak_resident_bytes"] = after.peakResidentBytes;
  std::vector<std::uint64_t> levelHits(after.levelHits.size());
  for (std::size_t l = 0; l < levelHits.size(); ++l)
    levelHits[l] = after.levelHits[l] - before.levelHits[l];
  line["level_hits"] = levelHits;
  for (const auto& [key, value] : extra) line[std::string(key)] = value;
  for (const auto& [key, values] : lists)
    line[std::string(key)] = std::vector<std::uint64_t>(values.begin(), values.end());
  return line.dump();
}

BrickCache::BrickCache(const store::StoreReader& reader, std::uint64_t budgetBytes,
                       std::string storeName, int readerThreads)
    : recycler_(std::make_shared<Recycler>()),
      reader_(reader),
      storeName_(std::move(storeName)),
      budgetBytes_(budgetBytes) {
  KINVIS_CHECK(readerThreads >= 1);
  const store::StoreMetadata& meta = reader.metadata();
  KINVIS_CHECK(!meta.levels.empty());
  const auto samples = static_cast<std::uint64_t>(meta.brickSize) * meta.brickSize * meta.brickSize;
  brickBytes_ = samples * (sizeof(float) + 3 * sizeof(std::int16_t) + 2 * sizeof(std::uint16_t) +
                           3 * sizeof(std::int8_t) + sizeof(std::uint8_t));
  index_.resize(meta.levels.size());
  for (std::size_t level = 0; level < meta.levels.size(); ++level) {
    const int l = static_cast<int>(level);
    for (const store::BrickRecord& record : reader.readIndex(l, 0, reader.indexRows(l)))
      index_[level].emplace(record.key, record);
  }
  stats_.levelHits.assign(meta.levels.size(), 0);
  // The coarsest level, pinned: it must fit, or no sample could ever fall back to it.
  const int coarsest = static_cast<int>(meta.levels.size()) - 1;
  auto budgetTooSmall = [&] {
    return ResourceError("the cache budget (" + mebibytes(budgetBytes_) +
                             ") is smaller than the store's coarsest level (" +
                             mebibytes(index_.back().size() * brickBytes_) + ")",
                         storeName_, "raise {cache.budget}");
  };
  if (index_.back().size() * brickBytes_ > budgetBytes_) throw budgetTooSmall();
  {
    std::lock_guard lock(mutex_);
    for (const auto& [key, record] : index_.back()) {
      store::ChunkStatus status;
      auto fields = read(coarsest, record, status);
      if (fields && stats_.residentBytes + bytesOf(*fields) > budgetBytes_) throw budgetTooSmall();
      admit(coarsest, record, std::move(fields), status, true);  // a failure is reported
    }
  }
  for (int t = 0; t < readerThreads; ++t) readers_.emplace_back([this] { readerLoop(); });
}

BrickCache::~BrickCache() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  work_.notify_all();
  for (std::thread& reader : readers_) reader.join();
}

std::uint64_t BrickCache::addressKey(int level, Index3 brick, std::uint64_t* brickKey) const {
  const auto& levels = reader_.metadata().levels;
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(levels.size()));
  *brickKey = store::brickKey(brick, levels[static_cast<std::size_t>(level)].bricks);
  return keyOf(level, *brickKey);
}

std::shared_ptr<const store::PackedBrick> BrickCache::touch(std::uint64_t key, int level) {
  const auto it = resident_.find(key);
  if (it == resident_.end()) return nullptr;
  ++stats_.hits;
  ++stats_.levelHits[static_cast<std::size_t>(level)];
  Resident& r = it->second;
  if (r.recency != recency_.end()) recency_.splice(recency_.begin(), recency_, r.recency);
  return r.fields;
}

bool BrickCache::stored(int level, Index3 brick) const {
  std::uint64_t brickKey = 0;
  addressKey(level, brick, &brickKey);
  return index_[static_cast<std::size_t>(level)].count(brickKey) > 0;
}

void BrickCache::setTransferFunction(std::shared_ptr<const TransferFunction> transfer) {
  std::lock_guard lock(mutex_);
  if (storedOpacityMax_.empty()) {
    storedOpacityMax_.resize(index_.size());
    for (std::size_t level = 0; level < index_.size(); ++level)
      for (const auto& [key, record] : index_[level])
        storedOpacityMax_[level].emplace(key, record.opacityMax);
  }
  transfer_ = std::move(transfer);
  for (std::size_t level = 0; level < index_.size(); ++level)
    for (auto& [key, record] : index_[level])
      record.opacityMax =
          transfer_
              ? static_cast<float>(transfer_->maxOpacityOver(record.scalarMin, record.scalarMax))
              : storedOpacityMax_[level].at(key);
}

std::vector<store::BrickRecord> BrickCache::storedBricks(int level) const {
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(index_.size()));
  std::vector<store::BrickRecord> records;
  std::lock_guard lock(mutex_);
  for (const auto& [key, record] : index_[static_cast<std::size_t>(level)])
    records.push_back(record);
  std::sort(records.begin(), records.end(),
            [](const store::BrickRecord& a, const store::BrickRecord& b) { return a.key < b.key; });
  return records;
}

std::shared_ptr<const store::PackedBrick> BrickCache::get(int level, Index3 brick) {
  if (auto fields = find(level, brick)) return fields;  // counts the hit or the miss
  std::uint64_t brickKey = 0;
  const std::uint64_t key = addressKey(level, brick, &brickKey);
  std::unique_lock lock(mutex_);
  // A reader thread may have brought it in since.
  if (const auto it = resident_.find(key); it != resident_.end()) return it->second.fields;
  const auto& levelIndex = index_[static_cast<std::size_t>(level)];
  const auto record = levelIndex.find(brickKey);
  if (record == levelIndex.end()) {
    ++stats_.emptyBricks;
    return nullptr;
  }
  if (failed_.count(key)) return nullptr;
  // A reader thread may be loading it already: wait for that rather than read it twice.
  if (pending_.count(key)) {
    idle_.wait(lock, [&] { return !pending_.count(key); });
    if (const auto it = resident_.find(key); it != resident_.end()) return it->second.fields;
    if (failed_.count(key)) return nullptr;
  }
  pending_.insert(key);
  return load(lock, level, record->second);
}

std::shared_ptr<const store::PackedBrick> BrickCache::find(int level, Index3 brick) {
  std::uint64_t brickKey = 0;
  const std::uint64_t key = addressKey(level, brick, &brickKey);
  std::lock_guard lock(mutex_);
  if (auto fields = touch(key, level)) return fields;
  ++stats_.misses;
  return nullptr;
}

std::shared_ptr<const store::PackedBrick> BrickCache::peek(int level, Index3 brick) const {
  std::uint64_t brickKey = 0;
  const std::uint64_t key = addressKey(level, brick, &brickKey);
  std::lock_guard lock(mutex_);
  const auto it = resident_.find(key);
  return it == resident_.end() ? nullptr : it->second.fields;
}

void BrickCache::request(int level, Index3 brick) {
  std::uint64_t brickKey = 0;
  const std::uint64_t key = addressKey(level, brick, &brickKey);
  {
    std::lock_guard lock(mutex_);
    if (resident_.count(key) || pending_.count(key) || failed_.count(key)) return;
    const auto& levelIndex = index_[static_cast<std::size_t>(level)];
    const auto record = levelIndex.find(brickKey);
    if (record == levelIndex.end()) return;
    pending_.insert(key);
    queue_.emplace_back(level, record->second);
  }
  work_.notify_one();
}

std::size_t BrickCache::requestInOrder(std::span<const Address> bricks) {
  std::size_t queued = 0;
  {
    std::lock_guard lock(mutex_);
    // Queued loads nobody asks for any more are dropped; a get() waiting on one of them wakes
    // and reads it itself.
    for (const auto& [level, record] : queue_) pending_.erase(keyOf(level, record.key));
    queue_.clear();
    // Resident ones marked used last first, so that the first given is the most recent.
    for (auto address = bricks.rbegin(); address != bricks.rend(); ++address) {
      std::uint64_t brickKey = 0;
      const auto it = resident_.find(addressKey(address->level, address->brick, &brickKey));
      if (it != resident_.end() && it->second.recency != recency_.end())
        recency_.splice(recency_.begin(), recency_, it->second.recency);
    }
    for (const Address& address : bricks) {
      std::uint64_t brickKey = 0;
      const std::uint64_t key = addressKey(address.level, address.brick, &brickKey);
      if (resident_.count(key) || pending_.count(key) || failed_.count(key)) continue;
      const auto& levelIndex = index_[static_cast<std::size_t>(address.level)];
      const auto record = levelIndex.find(brickKey);
      if (record == levelIndex.end()) continue;
      pending_.insert(key);
      queue_.emplace_back(address.level, record->second);
      ++queued;
    }
  }
  idle_.notify_all();
  work_.notify_all();
  return queued;
}

void BrickCache::waitForLoads(const Interrupter* interrupter) {
  std::unique_lock lock(mutex_);
  if (!interrupter) {
    idle_.wait(lock, [&] { return pending_.empty(); });
    return;
  }
  while (!idle_.wait_for(lock, std::chrono::milliseconds(50), [&] { return pending_.empty(); })) {
    if (!interrupter->interrupted()) continue;
    for (const auto& [level, record] : queue_) pending_.erase(keyOf(level, record.key));
    queue_.clear();
    lock.unlock();
    interrupter->throwIfInterrupted(storeName_);
  }
}

void BrickCache::readerLoop() {
  std::unique_lock lock(mutex_);
  while (true) {
    work_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
    if (stopping_) return;
    const auto [level, record] = queue_.front();
    queue_.pop_front();
    load(lock, level, record);
  }
}

std::shared_ptr<const store::PackedBrick> BrickCache::load(std::unique_lock<std::mutex>& lock,
                                                           int level,
                                                           const store::BrickRecord& record) {
  lock.unlock();
  store::ChunkStatus status;
  auto fields = read(level, record, status);
  lock.lock();
  pending_.erase(keyOf(level, record.key));
  auto admitted = admit(level, record, std::move(fields), status, false);
  idle_.notify_all();
  return admitted;
}

std::shared_ptr<store::PackedBrick> BrickCache::read(int level, const store::BrickRecord& record,
                                                     store::ChunkStatus& status) const {
  std::unique_ptr<store::PackedBrick> fields = recycler_->take();
  if (const auto latency = readLatency_.load(); latency.count() > 0)
    std::this_thread::sleep_for(latency);
  status = reader_.readPackedBrick(level, record, *fields);
  if (status != store::ChunkStatus::kOk) {
    recycler_->give(std::move(fields));
    return nullptr;
  }
  // When the last holder lets go, the arrays go back to the recycler for the next load.
  return std::shared_ptr<store::PackedBrick>(
      fields.release(), [recycler = recycler_](store::PackedBrick* done) {
        recycler->give(std::unique_ptr<store::PackedBrick>(done));
      });
}

std::shared_ptr<const store::PackedBrick> BrickCache::admit(
    int level, const store::BrickRecord& record, std::shared_ptr<store::PackedBrick> fields,
    store::ChunkStatus status, bool pin) {
  ++stats_.loads;
  for (std::uint32_t bytes : record.bytes) stats_.bytesRead += bytes;
  const std::uint64_t key = keyOf(level, record.key);
  if (!fields) {
    const Index3 brick = store::brickFromKey(
        record.key, reader_.metadata().levels[static_cast<std::size_t>(level)].bricks);
    failed_.insert(key);
    ++stats_.failedBricks;
    failures_.push_back(brickFailureLine(storeName_, level, brick, status));
    return nullptr;
  }
  std::shared_ptr<const store::PackedBrick> kept = std::move(fields);
  if (resident_.count(key)) return resident_.at(key).fields;  // loaded twice: keep the first
  const std::uint64_t bytes = bytesOf(*kept);
  if (!pin && !makeRoom(bytes)) return kept;  // used once, not kept
  const auto recency = pin ? recency_.end() : recency_.insert(recency_.begin(), key);
  resident_.emplace(key, Resident{kept, recency});
  stats_.residentBytes += bytes;
  stats_.peakResidentBytes = std::max(stats_.peakResidentBytes, stats_.residentBytes);
  return kept;
}

bool BrickCache::makeRoom(std::uint64_t bytes) {
  while (stats_.residentBytes + bytes > budgetBytes_) {
    if (recency_.empty()) return false;
    const std::uint64_t victim = recency_.back();
    recency_.pop_back();
    const auto it = resident_.find(victim);
    KINVIS_CHECK(it != resident_.end());
    stats_.residentBytes -= bytesOf(*it->second.fields);
    resident_.erase(it);
    ++stats_.evictions;
  }
  return true;
}

BrickCacheStatistics BrickCache::statistics() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

std::vector<std::string> BrickCache::failures() const {
  std::lock_guard lock(mutex_);
  return failures_;
}

void releaseEvictedMemory(std::uint64_t evictionsNow, std::uint64_t& evictionsAtLastRelease) {
  if (evictionsNow < evictionsAtLastRelease + kReleaseEvictions) return;
  evictionsAtLastRelease = evictionsNow;
  malloc_trim(0);
}

}  // namespace kinvis
