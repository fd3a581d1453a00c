#include "runtime/brick_cache.h"

#include <algorithm>
#include <utility>

#include "base/check.h"
#include "base/error.h"

namespace kinvis {
namespace {

// Bytes the decoded fields hold (their arrays' capacities): what residency costs.
std::uint64_t bytesOf(const store::BrickFields& f) {
  return f.scalar.capacity() * sizeof(float) + f.gradient.capacity() * sizeof(Vec3f) +
         f.k1.capacity() * sizeof(float) + f.k2.capacity() * sizeof(float) +
         f.direction.capacity() * sizeof(Vec3f) + f.opacity.capacity() * sizeof(float);
}

std::string mebibytes(std::uint64_t bytes) {
  return std::to_string((bytes + (1u << 20) - 1) >> 20) + " MiB";
}

}  // namespace

BrickCache::BrickCache(const store::StoreReader& reader, std::uint64_t budgetBytes,
                       std::string storeName)
    : reader_(reader), storeName_(std::move(storeName)), budgetBytes_(budgetBytes) {
  const store::StoreMetadata& meta = reader.metadata();
  KINVIS_CHECK(!meta.levels.empty());
  const auto samples = static_cast<std::uint64_t>(meta.brickSize) * meta.brickSize * meta.brickSize;
  brickBytes_ = samples * (4 * sizeof(float) + 2 * sizeof(Vec3f));
  index_.resize(meta.levels.size());
  for (std::size_t level = 0; level < meta.levels.size(); ++level) {
    const int l = static_cast<int>(level);
    for (const store::BrickRecord& record : reader.readIndex(l, 0, reader.indexRows(l)))
      index_[level].emplace(record.key, record);
  }
  stats_.levelHits.assign(meta.levels.size(), 0);
  // The coarsest level, pinned: it must fit, or no sample could ever fall back to it.
  const int coarsest = static_cast<int>(meta.levels.size()) - 1;
  const std::uint64_t pinnedBytes = index_.back().size() * brickBytes_;
  if (pinnedBytes > budgetBytes_)
    throw ResourceError("the cache budget (" + mebibytes(budgetBytes_) +
                            ") is smaller than the store's coarsest level (" +
                            mebibytes(pinnedBytes) + ")",
                        storeName_, "raise --cache-budget");
  std::lock_guard lock(mutex_);
  for (const auto& [key, record] : index_.back()) {
    std::shared_ptr<const store::BrickFields> fields = load(coarsest, record);
    if (!fields) continue;  // reported; samples there see no data
    const std::uint64_t bytes = bytesOf(*fields);
    if (stats_.residentBytes + bytes > budgetBytes_)
      throw ResourceError("the cache budget (" + mebibytes(budgetBytes_) +
                              ") is smaller than the store's coarsest level",
                          storeName_, "raise --cache-budget");
    resident_.emplace(keyOf(coarsest, key), Resident{std::move(fields), recency_.end()});
    stats_.residentBytes += bytes;
  }
  stats_.peakResidentBytes = stats_.residentBytes;
}

bool BrickCache::stored(int level, Index3 brick) const {
  const auto& levels = reader_.metadata().levels;
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(levels.size()));
  return index_[static_cast<std::size_t>(level)].count(
             store::brickKey(brick, levels[static_cast<std::size_t>(level)].bricks)) > 0;
}

std::shared_ptr<const store::BrickFields> BrickCache::get(int level, Index3 brick) {
  const auto& levels = reader_.metadata().levels;
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(levels.size()));
  const std::uint64_t brickKey =
      store::brickKey(brick, levels[static_cast<std::size_t>(level)].bricks);
  const std::uint64_t key = keyOf(level, brickKey);
  std::lock_guard lock(mutex_);
  if (auto it = resident_.find(key); it != resident_.end()) {
    ++stats_.hits;
    ++stats_.levelHits[static_cast<std::size_t>(level)];
    Resident& r = it->second;
    if (r.recency != recency_.end()) recency_.splice(recency_.begin(), recency_, r.recency);
    return r.fields;
  }
  ++stats_.misses;
  const auto& levelIndex = index_[static_cast<std::size_t>(level)];
  const auto record = levelIndex.find(brickKey);
  if (record == levelIndex.end()) {
    ++stats_.emptyBricks;
    return nullptr;
  }
  if (failed_.count(key)) return nullptr;
  std::shared_ptr<const store::BrickFields> fields = load(level, record->second);
  if (!fields) return nullptr;
  const std::uint64_t bytes = bytesOf(*fields);
  if (!makeRoom(bytes)) return fields;  // used once, not kept
  recency_.push_front(key);
  resident_.emplace(key, Resident{fields, recency_.begin()});
  stats_.residentBytes += bytes;
  stats_.peakResidentBytes = std::max(stats_.peakResidentBytes, stats_.residentBytes);
  return fields;
}

std::shared_ptr<const store::BrickFields> BrickCache::load(int level,
                                                           const store::BrickRecord& record) {
  auto fields = std::make_shared<store::BrickFields>();
  const store::ChunkStatus status = reader_.readBrick(level, record, *fields);
  ++stats_.loads;
  for (std::uint32_t bytes : record.bytes) stats_.bytesRead += bytes;
  if (status == store::ChunkStatus::kOk) return fields;
  const Index3 brick =
      store::brickFromKey(record.key, reader_.metadata().levels[static_cast<std::size_t>(level)].bricks);
  failed_.insert(keyOf(level, record.key));
  ++stats_.failedBricks;
  failures_.push_back(storeName_ + ": level " + std::to_string(level) + " brick (" +
                      std::to_string(brick.x) + ", " + std::to_string(brick.y) + ", " +
                      std::to_string(brick.z) + "): " +
                      (status == store::ChunkStatus::kChecksumMismatch ? "checksum mismatch"
                                                                        : "corrupt chunk"));
  return nullptr;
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

}  // namespace kinvis
