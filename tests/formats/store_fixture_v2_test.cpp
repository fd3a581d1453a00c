// A version-2 store written by an earlier build (tests/data/store-v2-torus-f32.kvs) must stay
// readable, with the same values, by every later build (STYLE.md practice 4), as the version-1
// fixture beside it (store_fixture_test.cpp) is. Written on 2026-12-25 by the first kinvis that
// writes version 2, with
//
//   kinvis generate --shape torus --size 40x40x24 --type f32 -o torus.raw
//   kinvis preprocess torus.raw --dims 40 40 24 --type f32 --brick-size 16
//       --compressor zstd --clevel 9 -o store-v2-torus-f32.kvs
//
// so it has what version 2 added: a float scalar kept as uint16 over each brick's range,
// gradients over [-2047, 2047], octahedral directions, and derived fields cleared away from
// what the default transfer function shows. Never regenerate it to make this test pass.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <string>

#include "base/progress.h"
#include "formats/brick_codec.h"
#include "formats/store.h"
#include "formats/store_inspect.h"

namespace kinvis::store {
namespace {

const std::string kFixture = std::string(KINVIS_SOURCE_DIR) + "/tests/data/store-v2-torus-f32.kvs";

class StoreFixtureV2 : public ::testing::Test {
 protected:
  void SetUp() override { reader_ = StoreReader::open(kFixture); }
  std::unique_ptr<StoreReader> reader_;
};

TEST_F(StoreFixtureV2, Metadata) {
  const StoreMetadata& meta = reader_->metadata();
  EXPECT_TRUE(reader_->complete());
  EXPECT_EQ(meta.formatVersion, 2);
  EXPECT_EQ(meta.source.type, ScalarType::kF32);
  EXPECT_EQ(meta.scalarType, ScalarType::kF32);
  EXPECT_EQ(scalarFileType(meta), ScalarType::kU16);
  EXPECT_EQ(meta.source.dims, (Index3{40, 40, 24}));
  EXPECT_EQ(meta.brickSize, 16);
  EXPECT_EQ(meta.levels.size(), 3u);
  EXPECT_EQ(meta.compression.compressor, 5);  // zstd
  EXPECT_EQ(meta.compression.level, 9);
  EXPECT_EQ(reader_->indexRows(0), 4);
  EXPECT_EQ(reader_->indexRows(1), 1);
  EXPECT_EQ(reader_->indexRows(2), 0);
}

struct SampleCase {
  int level;
  Index3 brick, local;
  float scalar;
  Vec3f gradient;
  float k1, k2;
  std::int8_t octahedral[2];  // as stored: the direction is decoded from it
  int opacity;                // stored byte
};

// Read from the file with h5py when it was written (the decoding of tests/formats/
// store_example.py): a sample on the torus's surface at each level, and one at level 0 away
// from anything visible, whose derived fields are cleared.
const SampleCase kSamples[] = {
    {0,
     {1, 1, 0},
     {14, 4, 11},
     0.516571999f,
     {-0.14937219f, 0.00785389449f, 0.028081378f},
     0.37109375f,
     0.103393555f,
     {19, 21},
     52},
    {0, {0, 1, 0}, {10, 7, 8}, 0.23143521f, {0, 0, 0}, 0, 0, {-128, -128}, 0},
    {1,
     {0, 0, 0},
     {9, 5, 5},
     0.528694332f,
     {0.0104030231f, 0.0873253793f, 0.0376609452f},
     0.403320312f,
     0.107116699f,
     {-41, 32},
     108},
};

TEST_F(StoreFixtureV2, DecodedValues) {
  const int b = reader_->metadata().brickSize;
  for (const SampleCase& c : kSamples) {
    SCOPED_TRACE(::testing::Message() << "level " << c.level << " brick " << c.brick);
    const auto record = reader_->findBrick(c.level, c.brick);
    ASSERT_TRUE(record.has_value());
    BrickFields fields;
    ASSERT_EQ(reader_->readBrick(c.level, *record, fields), ChunkStatus::kOk);
    const auto s = static_cast<std::size_t>((c.local.z * b + c.local.y) * b + c.local.x);
    EXPECT_FLOAT_EQ(fields.scalar[s], c.scalar);
    for (int axis = 0; axis < 3; ++axis)
      EXPECT_FLOAT_EQ(fields.gradient[s][axis], c.gradient[axis]);
    EXPECT_FLOAT_EQ(fields.k1[s], c.k1);
    EXPECT_FLOAT_EQ(fields.k2[s], c.k2);
    EXPECT_FLOAT_EQ(fields.opacity[s], float(c.opacity) / 255.0f);
    // The octahedral pair (u, v) is the direction (x, y, z) = ((u + v) / 2, (u - v) / 2,
    // 127 - max(|u|, |v|)), normalised; (-128, -128) none.
    const float u = c.octahedral[0], v = c.octahedral[1];
    Vec3f expected{};
    if (!(u == -128 && v == -128))
      expected =
          normalize(Vec3f{(u + v) / 2, (u - v) / 2, 127 - std::max(std::abs(u), std::abs(v))});
    for (int axis = 0; axis < 3; ++axis)
      EXPECT_NEAR(fields.direction[s][axis], expected[axis], 0.5 / 127 + 1e-6);
  }
}

// Every defined direction decodes to a unit vector (within the in-memory rounding) with
// z >= 0, and the packed form decodes to the same floats, bit for bit.
TEST_F(StoreFixtureV2, DirectionsAreUnitLinesAndThePackedFormAgrees) {
  std::int64_t defined = 0;
  for (int level = 0; level < 2; ++level)
    for (const BrickRecord& record : reader_->readIndex(level, 0, reader_->indexRows(level))) {
      BrickFields fields;
      ASSERT_EQ(reader_->readBrick(level, record, fields), ChunkStatus::kOk);
      PackedBrick packed;
      ASSERT_EQ(reader_->readPackedBrick(level, record, packed), ChunkStatus::kOk);
      EXPECT_TRUE(unpack(packed) == fields) << "level " << level << " key " << record.key;
      for (const Vec3f& d : fields.direction) {
        if (d == Vec3f{}) continue;
        ++defined;
        ASSERT_NEAR(length(d), 1.0f, 0.01f);
        ASSERT_GE(d.z, 0.0f);
      }
      for (float scalar : fields.scalar) {
        ASSERT_GE(scalar, record.scalarMin);
        ASSERT_LE(scalar, record.scalarMax + (record.scalarMax - record.scalarMin) * 0x1p-20f +
                              0x1p-22f * std::abs(record.scalarMax));
      }
    }
  EXPECT_GT(defined, 1000);
}

TEST_F(StoreFixtureV2, VerifyPasses) {
  Progress quiet(ProgressStyle::kQuiet);
  const VerifyReport report = verifyStore(*reader_, quiet);
  EXPECT_EQ(report.chunksChecked, 25);
  EXPECT_EQ(report.problemCount, 0);
  EXPECT_TRUE(report.structural.empty());
}

}  // namespace
}  // namespace kinvis::store
