// A version-3 (partitioned) store written by an earlier build (tests/data/store-v3-partitioned:
// the store torus.kvs and its partitions torus.kvs.part-0 and .part-1) must stay readable, with
// the same values, by every later build (STYLE.md practice 4), as the fixtures of versions 1
// and 2 are. Written on 2026-12-25 by the first kinvis that writes version 3, with
//
//   kinvis generate --shape torus --size 40x40x40 --type f32 -o torus.raw
//   mpirun -n 2 kinvis preprocess torus.raw --dims 40 40 40 --type f32 --brick-size 16
//       --compressor zstd --clevel 9 -o torus.kvs
//
// so level 0's 27 bricks (9 stored) are split between two partitions, keys [0, 12) and
// [12, 27), and the coarse levels are in the store itself. Never regenerate it to make this
// test pass.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <string>

#include "base/progress.h"
#include "formats/store.h"
#include "formats/store_inspect.h"

namespace kinvis::store {
namespace {

const std::string kFixture =
    std::string(KINVIS_SOURCE_DIR) + "/tests/data/store-v3-partitioned/torus.kvs";

class StoreFixtureV3 : public ::testing::Test {
 protected:
  void SetUp() override { reader_ = StoreReader::open(kFixture); }
  std::unique_ptr<StoreReader> reader_;
};

TEST_F(StoreFixtureV3, Metadata) {
  const StoreMetadata& meta = reader_->metadata();
  EXPECT_TRUE(reader_->complete());
  EXPECT_EQ(meta.formatVersion, 3);
  EXPECT_EQ(meta.partitionIndex, -1);
  EXPECT_EQ(meta.source.dims, (Index3{40, 40, 40}));
  EXPECT_EQ(meta.brickSize, 16);
  ASSERT_EQ(meta.levels.size(), 3u);
  ASSERT_EQ(meta.partitions.size(), 2u);
  EXPECT_EQ(meta.partitions[0].file, "torus.kvs.part-0");
  EXPECT_EQ(meta.partitions[0].level, 0);
  EXPECT_EQ(meta.partitions[0].firstKey, 0u);
  EXPECT_EQ(meta.partitions[0].endKey, 12u);
  EXPECT_EQ(meta.partitions[1].file, "torus.kvs.part-1");
  EXPECT_EQ(meta.partitions[1].firstKey, 12u);
  EXPECT_EQ(meta.partitions[1].endKey, 27u);
  EXPECT_EQ(reader_->indexRows(0), 9);
  EXPECT_EQ(reader_->indexRows(1), 3);
  EXPECT_EQ(reader_->indexRows(2), 1);
}

// On the torus's outer equator (major radius R = 0.3 * 39, tube radius r = 0.12 * 39 about
// the volume's centre, 19.5), read through partition 1: k1 = 1/r and k2 = 1/(R + r), to the
// discretisation's error; the same sample as the spec's Python example prints.
TEST_F(StoreFixtureV3, CurvaturesOnTheOuterEquatorComeFromAPartition) {
  const auto record = reader_->findBrick(0, {2, 1, 1});
  ASSERT_TRUE(record.has_value());
  EXPECT_GE(record->key, reader_->metadata().partitions[1].firstKey);
  BrickFields fields;
  ASSERT_EQ(reader_->readBrick(0, *record, fields), ChunkStatus::kOk);
  const int b = reader_->metadata().brickSize;
  // Voxel (36, 19, 19) and (36, 20, 20) straddle the equator at (35.88, 19.5, 19.5).
  const double r = 0.12 * 39, R = 0.3 * 39;
  double k1 = 0, k2 = 0;
  for (int j = 4; j <= 5; ++j) {
    const auto s = static_cast<std::size_t>((j * b + j) * b + 6);
    k1 += fields.k1[s] / 2;
    k2 += fields.k2[s] / 2;
  }
  EXPECT_NEAR(k1, 1 / r, 0.05 / r);
  EXPECT_NEAR(k2, 1 / (R + r), 0.05 / (R + r));
}

// The bricks on either side of the partitions' border (keys 11 and 14: neighbours along y)
// share a plane of samples, equal within the float scalar's quantisation.
TEST_F(StoreFixtureV3, NeighboursAcrossThePartitionBorderShareTheirPlane) {
  const auto below = reader_->findBrick(0, {2, 0, 1}), above = reader_->findBrick(0, {2, 1, 1});
  ASSERT_TRUE(below && above);
  EXPECT_LT(below->key, 12u);
  EXPECT_GE(above->key, 12u);
  BrickFields a, c;
  ASSERT_EQ(reader_->readBrick(0, *below, a), ChunkStatus::kOk);
  ASSERT_EQ(reader_->readBrick(0, *above, c), ChunkStatus::kOk);
  const int b = reader_->metadata().brickSize;
  const float tolerance =
      (below->scalarMax - below->scalarMin + above->scalarMax - above->scalarMin) / 65535.0f;
  for (int k = 0; k < b; ++k)
    for (int i = 0; i < b; ++i) {
      const auto last = static_cast<std::size_t>((k * b + (b - 1)) * b + i);
      const auto first = static_cast<std::size_t>((k * b + 0) * b + i);
      ASSERT_NEAR(a.scalar[last], c.scalar[first], tolerance) << "sample " << i << ", " << k;
      ASSERT_EQ(a.opacity[last] == 0, c.opacity[first] == 0) << "sample " << i << ", " << k;
    }
}

TEST_F(StoreFixtureV3, VerifyPassesAndAPartitionIsNotAStore) {
  Progress quiet(ProgressStyle::kQuiet);
  const VerifyReport report = verifyStore(*reader_, quiet);
  EXPECT_EQ(report.chunksChecked, 65);
  EXPECT_EQ(report.problemCount, 0);
  EXPECT_TRUE(report.structural.empty());
  // (HDF5 opens a file once per process with one set of flags: the store's reader, which holds
  // its partitions open, goes first.)
  reader_.reset();
  EXPECT_THROW(StoreReader::open(kFixture + ".part-1"), InputError);
  const auto partition = StoreReader::openInterrupted(kFixture + ".part-1");
  EXPECT_EQ(partition->metadata().partitionIndex, 1);
  EXPECT_EQ(partition->indexRows(0), 6);
}

}  // namespace
}  // namespace kinvis::store
