// A version-1 store written by an earlier build (tests/data/store-v1-torus.kvs) must stay
// readable, with the same values, by every later build (STYLE.md practice 4). The expected
// numbers below come from the fixture written on 2026-12-13 by kinvis 0.1.0, with
//
//   printf '0 0\n120 0\n250 1\n' > torus-tf.txt     # (plus a comment line)
//   kinvis generate --shape torus --size 40x40x24 --type u8 -o torus.raw
//   kinvis preprocess torus.raw --dims 40 40 24 --type u8 --brick-size 16
//       --compressor zstd --clevel 9 --tf torus-tf.txt -o store-v1-torus.kvs
//
// Never regenerate the file to make this test pass: a failure means this build no longer
// reads what version 1 wrote. A new format gets a new fixture beside this one.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "base/error.h"
#include "base/progress.h"
#include "formats/brick_codec.h"
#include "formats/store.h"
#include "formats/store_inspect.h"
#include "formats/transfer_function.h"

namespace kinvis::store {
namespace {

const std::string kFixture = std::string(KINVIS_SOURCE_DIR) + "/tests/data/store-v1-torus.kvs";

std::size_t sampleIndex(Index3 local, int brickSize) {
  return static_cast<std::size_t>((local.z * brickSize + local.y) * brickSize + local.x);
}

class StoreFixture : public ::testing::Test {
 protected:
  void SetUp() override { reader_ = StoreReader::open(kFixture); }
  BrickFields brick(int level, Index3 brick) const {
    const auto record = reader_->findBrick(level, brick);
    EXPECT_TRUE(record.has_value()) << "level " << level << " brick " << brick;
    BrickFields fields;
    if (record) {
      EXPECT_EQ(reader_->readBrick(level, *record, fields), ChunkStatus::kOk);
    }
    return fields;
  }
  std::unique_ptr<StoreReader> reader_;
};

TEST_F(StoreFixture, Metadata) {
  const StoreMetadata& meta = reader_->metadata();
  EXPECT_TRUE(reader_->complete());
  EXPECT_EQ(meta.kinvisVersion, "0.1.0");
  EXPECT_EQ(meta.source.description, "torus.raw");
  EXPECT_EQ(meta.source.type, ScalarType::kU8);
  EXPECT_EQ(meta.scalarType, ScalarType::kU8);
  EXPECT_EQ(meta.source.dims, (Index3{40, 40, 24}));
  EXPECT_EQ(meta.source.spacing, (Vec3d{1, 1, 1}));
  EXPECT_EQ(meta.source.origin, (Vec3d{0, 0, 0}));
  EXPECT_EQ(meta.brickSize, 16);
  EXPECT_EQ(meta.valueMin, 0);
  EXPECT_EQ(meta.valueMax, 209);
  EXPECT_EQ(meta.compression.compressor, 5);  // zstd
  EXPECT_EQ(meta.compression.level, 9);
  EXPECT_TRUE(meta.compression.shuffle);

  struct LevelCase {
    Index3 dims, bricks;
    Vec3d origin, spacing;
    double curvatureLength;
    LevelProgress progress;
  };
  // Each level halves the dimensions (rounding up), doubles the spacing and moves the origin
  // half a fine voxel: coarse voxel j sits at fine coordinate 2j + 1/2.
  const LevelCase levels[] = {
      {{40, 40, 24}, {3, 3, 2}, {0, 0, 0}, {1, 1, 1}, 1.0, {6, 4, 6}},
      {{20, 20, 12}, {2, 2, 1}, {0.5, 0.5, 0.5}, {2, 2, 2}, 2.0, {2, 1, 2}},
      {{10, 10, 6}, {1, 1, 1}, {1.5, 1.5, 1.5}, {4, 4, 4}, 4.0, {1, 0, 1}},
  };
  ASSERT_EQ(meta.levels.size(), std::size(levels));
  for (std::size_t l = 0; l < meta.levels.size(); ++l) {
    SCOPED_TRACE(l);
    EXPECT_EQ(meta.levels[l].dims, levels[l].dims);
    EXPECT_EQ(meta.levels[l].bricks, levels[l].bricks);
    EXPECT_EQ(meta.levels[l].origin, levels[l].origin);
    EXPECT_EQ(meta.levels[l].spacing, levels[l].spacing);
    EXPECT_EQ(meta.levels[l].curvatureLength, levels[l].curvatureLength);
    const LevelProgress progress = reader_->progress(static_cast<int>(l));
    EXPECT_EQ(progress.tilesDone, levels[l].progress.tilesDone);
    EXPECT_EQ(progress.indexRows, levels[l].progress.indexRows);
    EXPECT_EQ(progress.emptyRows, levels[l].progress.emptyRows);
  }

  const TransferFunction transfer = TransferFunction::fromJson(meta.transferFunction, kFixture);
  EXPECT_EQ(transfer.name, "torus-tf");
  ASSERT_EQ(transfer.opacity.size(), 3u);
  EXPECT_EQ(transfer.opacity[1].value, 120);
  EXPECT_EQ(transfer.opacity[2].opacity, 1);

  const auto parameters = nlohmann::json::parse(meta.parameters);
  EXPECT_EQ(parameters.at("gradient_epsilon").get<double>(), 1e-4);
  EXPECT_EQ(parameters.at("umbilic_tolerance").get<double>(), 0.05);
  EXPECT_EQ(parameters.at("flat_tolerance").get<double>(), 1e-3);
  EXPECT_EQ(parameters.at("gradient_threshold_range").get<double>(), 250);
  EXPECT_EQ(parameters.at("tile_bricks").get<int>(), 3);
  EXPECT_EQ(parameters.at("smooth").get<std::string>(), "binomial [1 2 1]/4 per axis");
}

TEST_F(StoreFixture, IndexAndEmptyRuns) {
  std::vector<std::uint64_t> keys;
  for (const BrickRecord& record : reader_->readIndex(0, 0, reader_->indexRows(0)))
    keys.push_back(record.key);
  EXPECT_EQ(keys, (std::vector<std::uint64_t>{0, 1, 3, 4}));

  const auto record = reader_->findBrick(0, {1, 1, 0});
  ASSERT_TRUE(record.has_value());
  EXPECT_EQ(record->key, 4u);
  EXPECT_EQ(record->scalarMin, 0.0f);
  EXPECT_EQ(record->scalarMax, 209.0f);
  EXPECT_EQ(record->opacityMax, 175 / 255.0f);
  EXPECT_FLOAT_EQ(record->gradientScale, 38.651047f);
  EXPECT_EQ(record->bytes, (std::array<std::uint32_t, kFieldCount>{1445, 21943, 7359, 11528, 353}));
  EXPECT_EQ(record->crc32, (std::array<std::uint32_t, kFieldCount>{
                               3844822826u, 1345002338u, 3271479760u, 2398410889u, 2096156858u}));
  EXPECT_FALSE(reader_->findBrick(0, {2, 0, 0}).has_value());
  EXPECT_FALSE(reader_->findBrick(0, {1, 1, 1}).has_value());

  struct Run {
    std::uint64_t firstKey, count;
  };
  const std::vector<std::vector<Run>> runs = {
      {{2, 1}, {5, 1}, {6, 3}, {9, 3}, {12, 3}, {15, 3}}, {{1, 1}, {2, 2}}, {{0, 1}}};
  for (int level = 0; level < 3; ++level) {
    SCOPED_TRACE(level);
    const auto got = reader_->readEmptyRuns(level);
    ASSERT_EQ(got.size(), runs[static_cast<std::size_t>(level)].size());
    for (std::size_t i = 0; i < got.size(); ++i) {
      EXPECT_EQ(got[i].firstKey, runs[static_cast<std::size_t>(level)][i].firstKey);
      EXPECT_EQ(got[i].count, runs[static_cast<std::size_t>(level)][i].count);
    }
  }
  // The coarsest level is one empty brick: nothing stored at all.
  EXPECT_EQ(reader_->indexRows(2), 0);
  // Coarse levels record the unrounded range of the downsampled scalar.
  EXPECT_FLOAT_EQ(reader_->findBrick(1, {0, 0, 0})->scalarMax, 178.08398f);
}

struct SampleCase {
  int level;
  Index3 brick, voxel;  // voxel in level coordinates
  float scalar;
  Vec3f gradient;
  float k1, k2;
  std::array<int, 3> direction;  // stored int8 components (/127)
  int opacity;                   // stored uint8 (/255)
};
const SampleCase kSamples[] = {
    // On the torus's outer equator: k1 ~ 1/r (tube), k2 ~ 1/(R + r), k1's direction along z.
    {0,
     {1, 1, 0},
     {29, 19, 11},
     132,
     {-38.075413f, 2.0807655f, 7.160004f},
     0.3713379f,
     0.10668945f,
     {23, -2, 125},
     24},
    {0,
     {1, 1, 0},
     {26, 19, 11},
     205,
     {8.345474f, -0.75020796f, 12.249859f},
     1.65625f,
     -0.10003662f,
     {105, -8, -72},
     167},
    // The same point mirrored in x = y: the fields mirror too.
    {0,
     {1, 1, 0},
     {19, 26, 11},
     205,
     {-0.75020796f, 8.345474f, 12.249859f},
     1.65625f,
     -0.10003662f,
     {8, -105, 72},
     167},
    {0,
     {1, 1, 0},
     {24, 24, 13},
     175,
     {7.0821524f, 7.0821524f, -30.74909f},
     0.6298828f,
     -0.0435791f,
     {85, 85, 39},
     108},
    // Level 1 (spacing 2, curvature length 2): k = stored half / 2.
    {1,
     {0, 0, 0},
     {13, 9, 5},
     178,
     {-4.6635756f, 0.8278583f, 12.327042f},
     0.92089844f,
     0.05718994f,
     {117, -17, 46},
     114},
    {1,
     {0, 0, 0},
     {5, 5, 5},
     29,
     {10.788452f, 10.788452f, 2.4477198f},
     0.16259766f,
     0.0748291f,
     {14, 14, -125},
     0},
};

TEST_F(StoreFixture, DecodedValues) {
  const int b = reader_->metadata().brickSize;
  for (const SampleCase& c : kSamples) {
    SCOPED_TRACE(::testing::Message() << "level " << c.level << " voxel " << c.voxel);
    const BrickFields fields = brick(c.level, c.brick);
    ASSERT_EQ(fields.scalar.size(), static_cast<std::size_t>(b * b * b));
    const Index3 local{c.voxel.x - c.brick.x * (b - 1), c.voxel.y - c.brick.y * (b - 1),
                       c.voxel.z - c.brick.z * (b - 1)};
    const std::size_t s = sampleIndex(local, b);
    EXPECT_EQ(fields.scalar[s], c.scalar);
    for (int axis = 0; axis < 3; ++axis)
      EXPECT_FLOAT_EQ(fields.gradient[s][axis], c.gradient[axis]);
    EXPECT_FLOAT_EQ(fields.k1[s], c.k1);
    EXPECT_FLOAT_EQ(fields.k2[s], c.k2);
    for (int axis = 0; axis < 3; ++axis)
      EXPECT_FLOAT_EQ(fields.direction[s][axis], float(c.direction[axis]) / 127.0f);
    EXPECT_FLOAT_EQ(fields.opacity[s], float(c.opacity) / 255.0f);
  }
}

// STORE.md, "Fields": opacity is the quantised transfer function of the stored scalar.
TEST_F(StoreFixture, OpacityIsTheTransferFunctionOfTheScalar) {
  const TransferFunction transfer =
      TransferFunction::fromJson(reader_->metadata().transferFunction, kFixture);
  for (int level = 0; level < 2; ++level)
    for (const BrickRecord& record : reader_->readIndex(level, 0, reader_->indexRows(level))) {
      BrickFields fields;
      ASSERT_EQ(reader_->readBrick(level, record, fields), ChunkStatus::kOk);
      for (std::size_t s = 0; s < fields.scalar.size(); ++s)
        ASSERT_EQ(
            fields.opacity[s],
            quantizeOpacity(static_cast<float>(transfer.opacityAt(fields.scalar[s]))) / 255.0f)
            << "level " << level << " key " << record.key << " sample " << s;
    }
}

// STORE.md, "Levels": coarse voxel j is the [1 3 3 1]/8 B-spline of fine voxels 2j-1 .. 2j+2
// per axis, rounded to the stored type. Checked where the fine support lies in stored bricks.
TEST_F(StoreFixture, CoarseScalarIsTheDownsampledFineScalar) {
  const int b = reader_->metadata().brickSize, stride = b - 1;
  // Level-0 bricks 0, 1, 3, 4 cover fine voxels x, y in [0, 30], z in [0, 15].
  std::vector<float> fine(31 * 31 * 16, NAN);
  for (const Index3 brickCoord :
       {Index3{0, 0, 0}, Index3{1, 0, 0}, Index3{0, 1, 0}, Index3{1, 1, 0}}) {
    const BrickFields fields = brick(0, brickCoord);
    for (int z = 0; z < b; ++z)
      for (int y = 0; y < b; ++y)
        for (int x = 0; x < b; ++x)
          fine[static_cast<std::size_t>((z * 31 + brickCoord.y * stride + y) * 31 +
                                        brickCoord.x * stride + x)] =
              fields.scalar[sampleIndex({x, y, z}, b)];
  }
  const BrickFields coarse = brick(1, {0, 0, 0});
  const double weights[4] = {1.0 / 8, 3.0 / 8, 3.0 / 8, 1.0 / 8};
  int checked = 0, ties = 0;
  for (int z = 1; z <= 6; ++z)
    for (int y = 1; y <= 14; ++y)
      for (int x = 1; x <= 14; ++x) {
        double sum = 0;
        for (int c = 0; c < 4; ++c)
          for (int bb = 0; bb < 4; ++bb)
            for (int a = 0; a < 4; ++a)
              sum += weights[a] * weights[bb] * weights[c] *
                     fine[static_cast<std::size_t>(((2 * z - 1 + c) * 31 + 2 * y - 1 + bb) * 31 +
                                                   2 * x - 1 + a)];
        ties += sum - std::floor(sum) == 0.5;
        // kinvis 0.1.0 rounded half up (away from zero) when it wrote the fixture.
        ASSERT_EQ(coarse.scalar[sampleIndex({x, y, z}, b)],
                  static_cast<float>(std::floor(sum + 0.5)))
            << x << " " << y << " " << z << ": " << sum;
        ++checked;
      }
  EXPECT_EQ(checked, 1176);
  EXPECT_EQ(ties, 8);
}

// STORE.md, "Bricks": neighbours share one plane of samples. Fields decode identically there,
// except the gradient, whose per-brick scale makes the two agree within the quantisation bound.
// The x neighbours were written in one tile, the y neighbours in two (tile_bricks is 3).
TEST_F(StoreFixture, NeighboursShareAPlane) {
  const int b = reader_->metadata().brickSize;
  struct Pair {
    Index3 low, high;
    int axis;
  };
  const Pair pairs[] = {{{0, 0, 0}, {1, 0, 0}, 0},
                        {{0, 1, 0}, {1, 1, 0}, 0},
                        {{0, 0, 0}, {0, 1, 0}, 1},
                        {{1, 0, 0}, {1, 1, 0}, 1}};
  for (const Pair& pair : pairs) {
    SCOPED_TRACE(::testing::Message() << pair.low << " and " << pair.high);
    const BrickFields low = brick(0, pair.low), high = brick(0, pair.high);
    const float scale = std::max(reader_->findBrick(0, pair.low)->gradientScale,
                                 reader_->findBrick(0, pair.high)->gradientScale);
    for (int q = 0; q < b; ++q)
      for (int p = 0; p < b; ++p) {
        // (p, q) run over the shared plane; the pair's axis is b - 1 in one brick, 0 in the other.
        const Index3 last = pair.axis == 0 ? Index3{b - 1, p, q} : Index3{p, b - 1, q};
        const Index3 first = pair.axis == 0 ? Index3{0, p, q} : Index3{p, 0, q};
        const std::size_t l = sampleIndex(last, b), h = sampleIndex(first, b);
        ASSERT_EQ(low.scalar[l], high.scalar[h]);
        ASSERT_EQ(low.k1[l], high.k1[h]);
        ASSERT_EQ(low.k2[l], high.k2[h]);
        ASSERT_EQ(low.direction[l], high.direction[h]);
        ASSERT_EQ(low.opacity[l], high.opacity[h]);
        for (int axis = 0; axis < 3; ++axis)
          ASSERT_NEAR(low.gradient[l][axis], high.gradient[h][axis], 2 * scale / 65534 + 1e-6);
      }
  }
}

// Issue 12: info's percentiles and histogram for designing a transfer function.
TEST_F(StoreFixture, TheScalarDistributionCountsEachStoredVoxelOnce) {
  const StoreMetadata& meta = reader_->metadata();
  const LevelGeometry& level0 = meta.levels[0];
  const std::int64_t stride = meta.brickSize - 1;
  // Each stored brick owns b - 1 samples per axis, the last brick along an axis the rest.
  std::uint64_t owned = 0;
  for (const BrickRecord& record : reader_->readIndex(0, 0, reader_->indexRows(0))) {
    const Index3 brick = brickFromKey(record.key, level0.bricks);
    std::uint64_t voxels = 1;
    for (int a = 0; a < 3; ++a) {
      const std::int64_t start = stride * brick[a];
      const std::int64_t end = brick[a] == level0.bricks[a] - 1 ? level0.dims[a] : start + stride;
      voxels *= static_cast<std::uint64_t>(end - start);
    }
    owned += voxels;
  }
  const ScalarDistribution d = scalarDistribution(*reader_, 0, 10);
  EXPECT_EQ(d.voxels, owned);
  ASSERT_EQ(d.histogram.size(), 10u);
  std::uint64_t histogrammed = 0;
  for (std::uint64_t count : d.histogram) histogrammed += count;
  EXPECT_EQ(histogrammed, d.voxels);
  EXPECT_LE(d.min, d.percentiles.front());
  for (std::size_t p = 1; p < d.percentiles.size(); ++p)
    EXPECT_LE(d.percentiles[p - 1], d.percentiles[p]);
  EXPECT_LE(d.percentiles.back(), d.max);
  EXPECT_LT(d.min, d.max);
  EXPECT_GE(d.min, meta.valueMin - 1e-6 * std::abs(meta.valueMin) - 1e-6);
  EXPECT_LE(d.max, meta.valueMax + 1e-6 * std::abs(meta.valueMax) + 1e-6);
  // The coarsest level of this fixture stores nothing: nothing to count.
  EXPECT_EQ(scalarDistribution(*reader_, 2).voxels, 0u);
}

TEST_F(StoreFixture, VerifyStopsWhenItsJobIsCancelled) {
  CancelFlag cancel;
  cancel.cancel();
  Progress progress(ProgressStyle::kQuiet, stderr, &cancel);
  EXPECT_THROW(verifyStore(*reader_, progress), CancelledError);
  EXPECT_FALSE(signalInterrupter().interrupted());
}

TEST_F(StoreFixture, VerifyPasses) {
  Progress quiet(ProgressStyle::kQuiet);
  const VerifyReport report = verifyStore(*reader_, quiet);
  EXPECT_EQ(report.chunksChecked, 25);
  EXPECT_EQ(report.problemCount, 0);
  EXPECT_TRUE(report.structural.empty());
  const StoreSummary summary = summarizeStore(*reader_, kFixture);
  EXPECT_EQ(summary.levels[0].bricksStored, 4);
  EXPECT_EQ(summary.levels[0].bricksEmpty, 14);
  EXPECT_EQ(summary.levels[1].bricksStored, 1);
  EXPECT_EQ(summary.levels[2].bricksEmpty, 1);
  EXPECT_EQ(summary.storedBytes, 173849u);
}

}  // namespace
}  // namespace kinvis::store
