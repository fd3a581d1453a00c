// The brick cache returns exactly what the store holds, keeps within its budget whatever the
// access pattern, evicts the least recently used brick, and reports a failing brick once.
#include "runtime/bricks/brick_cache.h"

#include <gtest/gtest.h>

#include <condition_variable>
#include <mutex>
#include <nlohmann/json.hpp>

#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "base/error.h"
#include "base/random.h"
#include "formats/brick_codec.h"
#include "formats/store.h"
#include "tests/support/ball_store.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

using store::BrickFields;
using store::BrickRecord;
using store::ChunkStatus;
using store::StoreReader;

class BrickCacheTest : public testing::BallStoreSuite {
 protected:
  static std::unique_ptr<StoreReader> open() { return StoreReader::open(storePath()); }
};

// A resident (packed) brick against the floats readBrick decodes: every sample, bit for bit.
bool sameFields(const store::PackedBrick& packed, const BrickFields& b) {
  return store::unpack(packed) == b;
}

struct Address {
  int level;
  Index3 brick;
};

std::vector<Address> everyBrick(const store::StoreMetadata& meta) {
  std::vector<Address> all;
  for (int level = 0; level < static_cast<int>(meta.levels.size()); ++level) {
    const Index3 n = meta.levels[static_cast<std::size_t>(level)].bricks;
    for (std::int64_t z = 0; z < n.z; ++z)
      for (std::int64_t y = 0; y < n.y; ++y)
        for (std::int64_t x = 0; x < n.x; ++x) all.push_back({level, {x, y, z}});
  }
  return all;
}

TEST_F(BrickCacheTest, ReturnsWhatTheStoreHoldsAndNeverExceedsItsBudget) {
  const auto reader = open();
  const store::StoreMetadata& meta = reader->metadata();
  ASSERT_EQ(meta.levels.size(), 3u);
  // What the store holds, read directly.
  std::map<std::pair<int, std::uint64_t>, BrickFields> expected;
  int emptyBricks = 0;
  for (const Address& a : everyBrick(meta)) {
    const auto record = reader->findBrick(a.level, a.brick);
    if (!record) {
      ++emptyBricks;
      continue;
    }
    BrickFields fields;
    ASSERT_EQ(reader->readBrick(a.level, *record, fields), ChunkStatus::kOk);
    expected.emplace(std::pair{a.level, record->key}, std::move(fields));
  }
  ASSERT_GT(emptyBricks, 0);
  // Room for the pinned coarsest brick and three more: bricks are evicted constantly.
  BrickCache probe(*reader, std::uint64_t{1} << 30, "ball.kvs");
  const std::uint64_t budget = 4 * probe.brickBytes();
  BrickCache cache(*reader, budget, "ball.kvs");
  const std::vector<Address> all = everyBrick(meta);
  std::vector<Address> storedOnes;
  for (const Address& a : all)
    if (reader->findBrick(a.level, a.brick)) storedOnes.push_back(a);
  CounterRandom random(5, 0, 0);
  for (int i = 0; i < 3000; ++i) {
    // Mostly a few stored bricks, sometimes any brick (empty ones too), as particles would.
    const bool near = random.uniform() < 0.8f;
    const std::size_t pick = static_cast<std::size_t>(random.uniform() * (near ? 6 : all.size()));
    const std::vector<Address>& from = near ? storedOnes : all;
    const Address& a = from[std::min(pick, from.size() - 1)];
    const auto fields = cache.get(a.level, a.brick);
    const std::uint64_t key =
        store::brickKey(a.brick, meta.levels[static_cast<std::size_t>(a.level)].bricks);
    const auto it = expected.find({a.level, key});
    ASSERT_EQ(fields != nullptr, it != expected.end()) << "level " << a.level << " key " << key;
    EXPECT_EQ(cache.stored(a.level, a.brick), it != expected.end());
    if (fields) {
      ASSERT_TRUE(sameFields(*fields, it->second)) << "level " << a.level << " key " << key;
    }
    ASSERT_LE(cache.statistics().residentBytes, budget) << "after access " << i;
  }
  const BrickCacheStatistics stats = cache.statistics();
  EXPECT_LE(stats.peakResidentBytes, budget);
  EXPECT_GT(stats.hits, 0u);
  EXPECT_GT(stats.evictions, 100u);
  EXPECT_GT(stats.emptyBricks, 0u);
  EXPECT_EQ(stats.failedBricks, 0u);
  EXPECT_TRUE(cache.failures().empty());
}

TEST_F(BrickCacheTest, EvictsTheLeastRecentlyUsedBrick) {
  const auto reader = open();
  // Three stored bricks of level 1 (its middle ones hold the ball's surface).
  std::vector<Index3> bricks;
  for (const BrickRecord& r : reader->readIndex(1, 0, reader->indexRows(1)))
    bricks.push_back(store::brickFromKey(r.key, reader->metadata().levels[1].bricks));
  ASSERT_GE(bricks.size(), 3u);
  BrickCache probe(*reader, std::uint64_t{1} << 30, "ball.kvs");
  // The pinned coarsest brick and two more.
  BrickCache cache(*reader, 3 * probe.brickBytes(), "ball.kvs");
  const Index3 a = bricks[0], b = bricks[1], c = bricks[2];
  auto loads = [&] { return cache.statistics().loads; };
  const std::uint64_t start = loads();
  cache.get(1, a);
  cache.get(1, b);
  cache.get(1, a);  // a is now the most recent
  EXPECT_EQ(loads() - start, 2u);
  cache.get(1, c);  // evicts b
  EXPECT_EQ(loads() - start, 3u);
  cache.get(1, a);  // still resident
  EXPECT_EQ(loads() - start, 3u);
  cache.get(1, b);  // was evicted: loaded again, evicting c
  EXPECT_EQ(loads() - start, 4u);
  cache.get(1, a);
  EXPECT_EQ(loads() - start, 4u);
  EXPECT_EQ(cache.statistics().evictions, 2u);
}

TEST_F(BrickCacheTest, ABudgetBelowTheCoarsestLevelIsAResourceError) {
  const auto reader = open();
  EXPECT_THROW(BrickCache(*reader, 1000, "ball.kvs"), ResourceError);
}

TEST_F(BrickCacheTest, RequestedBricksArriveThroughTheReaderThreads) {
  const auto reader = open();
  const auto records = reader->readIndex(1, 0, reader->indexRows(1));
  const Index3 bricks = reader->metadata().levels[1].bricks;
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs", 2);
  for (const BrickRecord& r : records)
    EXPECT_EQ(cache.find(1, store::brickFromKey(r.key, bricks)), nullptr);
  for (const BrickRecord& r : records) cache.request(1, store::brickFromKey(r.key, bricks));
  cache.waitForLoads();
  const std::uint64_t loads = cache.statistics().loads;
  for (const BrickRecord& r : records) {
    const auto fields = cache.find(1, store::brickFromKey(r.key, bricks));
    ASSERT_NE(fields, nullptr);
    BrickFields direct;
    ASSERT_EQ(reader->readBrick(1, r, direct), ChunkStatus::kOk);
    EXPECT_TRUE(sameFields(*fields, direct));
    cache.request(1, store::brickFromKey(r.key, bricks));  // resident: nothing to do
  }
  cache.waitForLoads();
  EXPECT_EQ(cache.statistics().loads, loads);
}

// Threads that get, find and request bricks at once, under a budget that evicts constantly:
// every brick returned is the store's, and the budget holds (run under ThreadSanitizer too).
TEST_F(BrickCacheTest, ConcurrentUseReturnsTheStoresBricksWithinTheBudget) {
  const auto reader = open();
  const store::StoreMetadata& meta = reader->metadata();
  std::vector<Address> storedOnes;
  std::vector<BrickFields> expected;
  for (const Address& a : everyBrick(meta)) {
    const auto record = reader->findBrick(a.level, a.brick);
    if (!record) continue;
    storedOnes.push_back(a);
    expected.emplace_back();
    ASSERT_EQ(reader->readBrick(a.level, *record, expected.back()), ChunkStatus::kOk);
  }
  BrickCache probe(*reader, std::uint64_t{1} << 30, "ball.kvs", 1);
  const std::uint64_t budget = 6 * probe.brickBytes();
  BrickCache cache(*reader, budget, "ball.kvs", 2);
  std::vector<int> mismatches(3, 0), overBudget(3, 0);
  std::vector<std::thread> users;
  for (int t = 0; t < 3; ++t) {
    users.emplace_back([&, t] {
      CounterRandom random(9, static_cast<std::uint64_t>(t), 0);
      for (int i = 0; i < 400; ++i) {
        const auto pick = std::min(static_cast<std::size_t>(random.uniform() * storedOnes.size()),
                                   storedOnes.size() - 1);
        const Address& a = storedOnes[pick];
        std::shared_ptr<const store::PackedBrick> fields;
        const float what = random.uniform();
        if (what < 0.4f) {
          fields = cache.get(a.level, a.brick);
        } else if (what < 0.8f) {
          fields = cache.find(a.level, a.brick);
        } else {
          cache.request(a.level, a.brick);
        }
        if (fields && !sameFields(*fields, expected[pick]))
          ++mismatches[static_cast<std::size_t>(t)];
        if (cache.statistics().residentBytes > budget) ++overBudget[static_cast<std::size_t>(t)];
      }
    });
  }
  for (std::thread& user : users) user.join();
  cache.waitForLoads();
  for (int t = 0; t < 3; ++t) {
    EXPECT_EQ(mismatches[static_cast<std::size_t>(t)], 0) << "thread " << t;
    EXPECT_EQ(overBudget[static_cast<std::size_t>(t)], 0) << "thread " << t;
  }
  const BrickCacheStatistics stats = cache.statistics();
  EXPECT_LE(stats.peakResidentBytes, budget);
  EXPECT_GT(stats.evictions, 0u);
}

TEST_F(BrickCacheTest, PeekingNeitherCountsNorRefreshesABrick) {
  const auto reader = open();
  const Index3 bricks = reader->metadata().levels[0].bricks;
  const auto records = reader->readIndex(0, 0, reader->indexRows(0));
  ASSERT_GE(records.size(), 3u);
  const Index3 a = store::brickFromKey(records[0].key, bricks);
  const Index3 b = store::brickFromKey(records[1].key, bricks);
  const Index3 c = store::brickFromKey(records[2].key, bricks);
  BrickCache probe(*reader, std::uint64_t{1} << 30, "ball.kvs", 1);
  // Room for the pinned level and two bricks.
  const std::uint64_t budget = probe.statistics().residentBytes + 2 * probe.brickBytes();
  BrickCache cache(*reader, budget, "ball.kvs", 1);
  EXPECT_EQ(cache.peek(0, a), nullptr);
  ASSERT_NE(cache.get(0, a), nullptr);
  ASSERT_NE(cache.get(0, b), nullptr);
  const BrickCacheStatistics before = cache.statistics();
  EXPECT_NE(cache.peek(0, a), nullptr);
  const BrickCacheStatistics after = cache.statistics();
  EXPECT_EQ(after.hits, before.hits);
  EXPECT_EQ(after.misses, before.misses);
  // a is still the least recently used, so c evicts it, not b.
  ASSERT_NE(cache.get(0, c), nullptr);
  EXPECT_EQ(cache.peek(0, a), nullptr);
  EXPECT_NE(cache.peek(0, b), nullptr);
}

TEST_F(BrickCacheTest, AnEvictedBricksArraysAreReusedForTheNextLoad) {
  const auto reader = open();
  const Index3 bricks = reader->metadata().levels[0].bricks;
  const auto records = reader->readIndex(0, 0, reader->indexRows(0));
  ASSERT_GE(records.size(), 3u);
  BrickCache probe(*reader, std::uint64_t{1} << 30, "ball.kvs", 1);
  // Room for the pinned level and one brick.
  BrickCache cache(*reader, probe.statistics().residentBytes + probe.brickBytes(), "ball.kvs", 1);
  const store::PackedSample* first = nullptr;
  {
    const auto fields = cache.get(0, store::brickFromKey(records[0].key, bricks));
    ASSERT_NE(fields, nullptr);
    first = fields->samples.data();
  }
  // Loading the second evicts the first, which nobody holds, so its arrays are kept; the
  // third load (evicting the second, still held here) decodes into them.
  const auto second = cache.get(0, store::brickFromKey(records[1].key, bricks));
  ASSERT_NE(second, nullptr);
  EXPECT_NE(second->samples.data(), first);
  EXPECT_EQ(cache.find(0, store::brickFromKey(records[0].key, bricks)), nullptr);
  const auto third = cache.get(0, store::brickFromKey(records[2].key, bricks));
  ASSERT_NE(third, nullptr);
  EXPECT_EQ(third->samples.data(), first);
  BrickFields direct;
  ASSERT_EQ(reader->readBrick(0, records[2], direct), ChunkStatus::kOk);
  EXPECT_TRUE(sameFields(*third, direct));
  ASSERT_EQ(reader->readBrick(0, records[1], direct), ChunkStatus::kOk);
  EXPECT_TRUE(sameFields(*second, direct)) << "a held brick is never reused";
}

TEST_F(BrickCacheTest, StatisticsLinesCountOneIntervalEach) {
  const auto reader = open();
  BrickCache cache(*reader, std::uint64_t{1} << 30, "ball.kvs", 1);
  const auto records = reader->readIndex(1, 0, reader->indexRows(1));
  const Index3 bricks = reader->metadata().levels[1].bricks;
  const Index3 a = store::brickFromKey(records.at(0).key, bricks);
  const Index3 b = store::brickFromKey(records.at(1).key, bricks);
  const BrickCacheStatistics start = cache.statistics();
  cache.get(1, a);  // miss and load
  cache.get(1, a);  // hit
  cache.get(1, b);  // miss and load
  const BrickCacheStatistics end = cache.statistics();
  const std::string line = statisticsLine(7, start, end);
  EXPECT_EQ(line.find('\n'), std::string::npos);
  const auto json = nlohmann::json::parse(line);
  EXPECT_EQ(json["frame"], 7);
  EXPECT_EQ(json["hits"], 1);
  EXPECT_EQ(json["misses"], 2);
  EXPECT_DOUBLE_EQ(json["hit_rate"].get<double>(), 1.0 / 3);
  EXPECT_EQ(json["loads"], 2);
  EXPECT_EQ(json["bytes_read"].get<std::uint64_t>(),
            std::uint64_t{records[0].bytes[0]} + records[0].bytes[1] + records[0].bytes[2] +
                records[0].bytes[3] + records[0].bytes[4] + records[1].bytes[0] +
                records[1].bytes[1] + records[1].bytes[2] + records[1].bytes[3] +
                records[1].bytes[4]);
  EXPECT_EQ(json["evictions"], 0);
  EXPECT_EQ(json["resident_bytes"].get<std::uint64_t>(), end.residentBytes);
  EXPECT_EQ(json["level_hits"], (nlohmann::json{0, 1, 0}));
  // The caller's counts and lists follow, in their order.
  const std::pair<std::string_view, std::int64_t> counts[] = {{"particles", 5}};
  const std::size_t levels[] = {3, 0, 2};
  const StatisticsList lists[] = {{"level_samples", levels}};
  const auto extended = nlohmann::ordered_json::parse(statisticsLine(7, start, end, counts, lists));
  EXPECT_EQ(extended["particles"], 5);
  EXPECT_EQ(extended["level_samples"], (nlohmann::json{3, 0, 2}));
  EXPECT_EQ(std::prev(extended.end()).key(), "level_samples");
  // An interval with no access reads as a perfect hit rate, not a division by zero.
  EXPECT_DOUBLE_EQ(nlohmann::json::parse(statisticsLine(8, end, end))["hit_rate"].get<double>(),
                   1.0);
}

// A reader whose one brick fails its checksum, as a flipped byte on disk makes it
// (formats/store_test.cpp checks that a flipped byte gives exactly this status).
// A reader that passes everything on to a real one; doubles below change readPackedBrick (what
// the cache reads).
class ForwardingReader : public StoreReader {
 public:
  explicit ForwardingReader(const StoreReader& real) : real_(real) {}
  const store::StoreMetadata& metadata() const override { return real_.metadata(); }
  bool complete() const override { return real_.complete(); }
  store::LevelProgress progress(int level) const override { return real_.progress(level); }
  std::int64_t indexRows(int level) const override { return real_.indexRows(level); }
  std::vector<BrickRecord> readIndex(int level, std::int64_t first,
                                     std::int64_t count) const override {
    return real_.readIndex(level, first, count);
  }
  std::vector<store::EmptyRun> readEmptyRuns(int level) const override {
    return real_.readEmptyRuns(level);
  }
  std::optional<BrickRecord> findBrick(int level, Index3 brick) const override {
    return real_.findBrick(level, brick);
  }
  std::vector<unsigned char> readChunk(int level, store::Field field, Index3 brick) const override {
    return real_.readChunk(level, field, brick);
  }
  ChunkStatus readBrick(int level, const BrickRecord& record, BrickFields& out) const override {
    return real_.readBrick(level, record, out);
  }
  ChunkStatus readPackedBrick(int level, const BrickRecord& record,
                              store::PackedBrick& out) const override {
    return real_.readPackedBrick(level, record, out);
  }
  ChunkStatus verifyChunk(int level, const BrickRecord& record, store::Field field) const override {
    return real_.verifyChunk(level, record, field);
  }

 private:
  const StoreReader& real_;
};

class OneBadBrick final : public ForwardingReader {
 public:
  OneBadBrick(const StoreReader& real, int level, std::uint64_t key)
      : ForwardingReader(real), level_(level), key_(key) {}
  ChunkStatus readPackedBrick(int level, const BrickRecord& record,
                              store::PackedBrick& out) const override {
    if (level == level_ && record.key == key_) return ChunkStatus::kChecksumMismatch;
    return ForwardingReader::readPackedBrick(level, record, out);
  }

 private:
  int level_;
  std::uint64_t key_;
};

// Records the order of level-0 reads; the first of them waits until open() is called, so a
// test can rearrange the queue behind it.
class GatedReader final : public ForwardingReader {
 public:
  using ForwardingReader::ForwardingReader;
  ChunkStatus readPackedBrick(int level, const BrickRecord& record,
                              store::PackedBrick& out) const override {
    if (level == 0) {
      std::unique_lock lock(mutex_);
      order_.push_back(record.key);
      if (order_.size() == 1) {
        started_.notify_all();
        gate_.wait(lock, [&] { return open_; });
      }
    }
    return ForwardingReader::readPackedBrick(level, record, out);
  }
  void waitForFirstRead() {
    std::unique_lock lock(mutex_);
    started_.wait(lock, [&] { return !order_.empty(); });
  }
  void open() {
    std::lock_guard lock(mutex_);
    open_ = true;
    gate_.notify_all();
  }
  std::vector<std::uint64_t> order() const {
    std::lock_guard lock(mutex_);
    return order_;
  }

 private:
  mutable std::mutex mutex_;
  mutable std::condition_variable gate_, started_;
  mutable std::vector<std::uint64_t> order_;
  bool open_ = false;
};

TEST_F(BrickCacheTest, OrderedRequestsReplaceTheQueueAndAreServedInTheirOrder) {
  const auto real = open();
  GatedReader reader(*real);
  const Index3 bricks = reader.metadata().levels[0].bricks;
  const auto records = reader.readIndex(0, 0, reader.indexRows(0));
  ASSERT_GE(records.size(), 5u);
  auto address = [&](std::size_t r) {
    return BrickCache::Address{0, store::brickFromKey(records[r].key, bricks)};
  };
  BrickCache cache(reader, std::uint64_t{1} << 30, "ball.kvs", 1);
  // The one reader thread takes brick 0 and waits at the gate; the queue behind it is then
  // replaced twice: brick 1 is dropped before anyone reads it.
  const std::vector<BrickCache::Address> first{address(0)};
  EXPECT_EQ(cache.requestInOrder(first), 1u);
  reader.waitForFirstRead();
  const std::vector<BrickCache::Address> second{address(1), address(2)};
  EXPECT_EQ(cache.requestInOrder(second), 2u);
  const std::vector<BrickCache::Address> third{address(4), address(0), address(3), address(2)};
  EXPECT_EQ(cache.requestInOrder(third), 3u);  // 0 is in flight already
  reader.open();
  cache.waitForLoads();
  EXPECT_EQ(reader.order(), (std::vector<std::uint64_t>{records[0].key, records[4].key,
                                                        records[3].key, records[2].key}));
  EXPECT_EQ(cache.find(0, address(1).brick), nullptr);
  for (std::size_t r : {0, 2, 3, 4}) EXPECT_NE(cache.find(0, address(r).brick), nullptr) << r;
  // Resident bricks are not queued again.
  EXPECT_EQ(cache.requestInOrder(third), 0u);
}

TEST_F(BrickCacheTest, ABrickThatFailsIsReportedOnceAndThenTreatedAsMissing) {
  const auto real = open();
  const BrickRecord victim = real->readIndex(1, 0, real->indexRows(1)).at(1);
  const Index3 brick = store::brickFromKey(victim.key, real->metadata().levels[1].bricks);
  const OneBadBrick reader(*real, 1, victim.key);
  BrickCache cache(reader, std::uint64_t{1} << 30, "ball.kvs");
  const std::uint64_t start = cache.statistics().loads;
  for (int i = 0; i < 3; ++i) EXPECT_EQ(cache.get(1, brick), nullptr);
  EXPECT_EQ(cache.statistics().loads - start, 1u);  // not read again
  EXPECT_EQ(cache.statistics().failedBricks, 1u);
  const std::string expected = "ball.kvs: level 1 brick (" + std::to_string(brick.x) + ", " +
                               std::to_string(brick.y) + ", " + std::to_string(brick.z) +
                               "): checksum mismatch";
  EXPECT_EQ(cache.failures(), std::vector<std::string>{expected});
  // Its neighbours in the index load as usual.
  const BrickRecord other = real->readIndex(1, 0, 1).at(0);
  EXPECT_NE(cache.get(1, store::brickFromKey(other.key, real->metadata().levels[1].bricks)),
            nullptr);
}

}  // namespace
}  // namespace kinvis
