// The whole pipeline on analytic volumes: curvature, gradient and direction against the exact
// answers at level 0 and coarser levels, with isotropic and anisotropic spacing; and the
// pipeline's contract (empty bricks, existing outputs, memory limits, interruption).
#include "preprocess/preprocess.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include <tbb/global_control.h>

#include "base/error.h"
#include "base/interrupt.h"
#include "formats/store.h"
#include "formats/transfer_function.h"
#include "preprocess/procedural.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

using testing::ScratchDir;

struct ErrorStats {
  std::vector<double> k1, k2, normal, direction;
  std::int64_t samples = 0, directionDefined = 0;
  static double quantile(std::vector<double> values, double q) {
    if (values.empty()) return NAN;
    std::sort(values.begin(), values.end());
    return values[static_cast<std::size_t>(q * double(values.size() - 1))];
  }
};

// Compares every stored sample near the isosurface (value in 20..80 % of the peak) with the
// analytic answer.
ErrorStats compareWithAnalytic(const store::StoreReader& reader, const ProceduralVolume& volume,
                               int level) {
  const store::StoreMetadata& meta = reader.metadata();
  const store::LevelGeometry& geometry = meta.levels[static_cast<std::size_t>(level)];
  const std::int64_t b = meta.brickSize, stride = b - 1;
  ErrorStats stats;
  const std::int64_t rows = reader.indexRows(level);
  for (const store::BrickRecord& record : reader.readIndex(level, 0, rows)) {
    store::BrickFields fields;
    EXPECT_EQ(reader.readBrick(level, record, fields), store::ChunkStatus::kOk);
    const Index3 brick = store::brickFromKey(record.key, geometry.bricks);
    for (std::int64_t k = 0; k < b; ++k)
      for (std::int64_t j = 0; j < b; ++j)
        for (std::int64_t i = 0; i < b; ++i) {
          const Index3 voxel{brick.x * stride + i, brick.y * stride + j, brick.z * stride + k};
          if (voxel.x < 2 || voxel.y < 2 || voxel.z < 2 || voxel.x >= geometry.dims.x - 2 ||
              voxel.y >= geometry.dims.y - 2 || voxel.z >= geometry.dims.z - 2)
            continue;
          const std::size_t s = static_cast<std::size_t>((k * b + j) * b + i);
          const double fraction = fields.scalar[s] / volume.peakValue();
          if (fraction < 0.2 || fraction > 0.8) continue;
          Vec3d world;
          for (int axis = 0; axis < 3; ++axis)
            world[axis] = geometry.origin[axis] + geometry.spacing[axis] * double(voxel[axis]);
          const AnalyticCurvature truth = volume.analyticCurvature(world);
          ++stats.samples;
          const double scale = std::max(std::abs(truth.k1), 1e-12);
          stats.k1.push_back(std::abs(fields.k1[s] - truth.k1) / scale);
          stats.k2.push_back(std::abs(fields.k2[s] - truth.k2) / scale);
          const Vec3f g = fields.gradient[s];
          const Vec3d n = normalize(Vec3d{-g.x, -g.y, -g.z});
          stats.normal.push_back(std::acos(std::clamp(dot(n, truth.normal), -1.0, 1.0)));
          const Vec3f d = fields.direction[s];
          if (d.x != 0 || d.y != 0 || d.z != 0) {
            ++stats.directionDefined;
            if (length(truth.direction1) > 0)
              stats.direction.push_back(std::acos(std::clamp(
                  std::abs(dot(normalize(Vec3d{d.x, d.y, d.z}), truth.direction1)), 0.0, 1.0)));
          }
        }
  }
  return stats;
}

struct AnalyticCase {
  const char* name;
  ProceduralShape shape;
  Index3 dims;
  Vec3d spacing;
  int level;
  double k1Median, k1P90;  // relative error bounds
  double k2Median;         // relative to |k1|
  double normalP90;        // radians
  double directionP90;     // radians; negative: direction must be mostly undefined
};
void PrintTo(const AnalyticCase& c, std::ostream* out) {
  *out << c.name;
}

constexpr double kDegree = 3.14159265358979 / 180.0;

class AnalyticVolumes : public ::testing::TestWithParam<AnalyticCase> {};

TEST_P(AnalyticVolumes, FieldsMatchTheExactIsosurfaceGeometry) {
  const AnalyticCase& c = GetParam();
  ScratchDir dir(std::string("analytic-") + c.name);
  ProceduralParams params;
  params.shape = c.shape;
  params.dims = c.dims;
  params.spacing = c.spacing;
  params.type = ScalarType::kU16;
  ProceduralVolume volume(params);
  PreprocessOptions options;
  options.outputPath = dir.file("store.kvs");
  // The band compared reaches values the default function leaves transparent.
  options.fields.derivedEverywhere = true;
  Progress quiet(ProgressStyle::kQuiet);
  preprocessVolume(volume, options, quiet);
  const auto reader = store::StoreReader::open(options.outputPath);
  ASSERT_GT(reader->metadata().levels.size(), static_cast<std::size_t>(c.level));
  const ErrorStats stats = compareWithAnalytic(*reader, volume, c.level);
  ASSERT_GT(stats.samples, 200) << "too few samples near the surface to judge";
  std::printf(
      "%s: %lld samples, k1 error median %.4f p90 %.4f, k2 median %.4f, normal p90 "
      "%.2f deg, direction defined %.1f %%, direction p90 %.2f deg\n",
      c.name, static_cast<long long>(stats.samples), ErrorStats::quantile(stats.k1, 0.5),
      ErrorStats::quantile(stats.k1, 0.9), ErrorStats::quantile(stats.k2, 0.5),
      ErrorStats::quantile(stats.normal, 0.9) / kDegree,
      100.0 * double(stats.directionDefined) / double(stats.samples),
      ErrorStats::quantile(stats.direction, 0.9) / kDegree);
  EXPECT_LT(ErrorStats::quantile(stats.k1, 0.5), c.k1Median);
  EXPECT_LT(ErrorStats::quantile(stats.k1, 0.9), c.k1P90);
  EXPECT_LT(ErrorStats::quantile(stats.k2, 0.5), c.k2Median);
  EXPECT_LT(ErrorStats::quantile(stats.normal, 0.9), c.normalP90);
  if (c.directionP90 < 0) {
    EXPECT_LT(double(stats.directionDefined), 0.2 * double(stats.samples))
        << "a sphere is umbilic: its first direction must be flagged undefined";
  } else {
    EXPECT_GT(double(stats.directionDefined), 0.8 * double(stats.samples));
    EXPECT_LT(ErrorStats::quantile(stats.direction, 0.9), c.directionP90);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Shapes, AnalyticVolumes,
    ::testing::Values(
        // Bounds are about twice the errors measured when they were set (2026-12-13).
        AnalyticCase{"sphere_level0",
                     ProceduralShape::kSphere,
                     {96, 96, 96},
                     {1, 1, 1},
                     0,
                     0.01,
                     0.04,
                     0.01,
                     1 * kDegree,
                     -1},
        AnalyticCase{"sphere_anisotropic",
                     ProceduralShape::kSphere,
                     {96, 96, 48},
                     {1, 1, 2},
                     0,
                     0.01,
                     0.02,
                     0.01,
                     1 * kDegree,
                     -1},
        AnalyticCase{"sphere_level1",
                     ProceduralShape::kSphere,
                     {96, 96, 96},
                     {1, 1, 1},
                     1,
                     0.03,
                     0.15,
                     0.03,
                     1 * kDegree,
                     -1},
        AnalyticCase{"cylinder_level0",
                     ProceduralShape::kCylinder,
                     {80, 80, 40},
                     {1, 1, 1},
                     0,
                     0.02,
                     0.04,
                     0.01,
                     1 * kDegree,
                     1 * kDegree},
        AnalyticCase{"cylinder_anisotropic",
                     ProceduralShape::kCylinder,
                     {40, 80, 40},
                     {2, 1, 1},
                     0,
                     0.01,
                     0.02,
                     0.01,
                     1 * kDegree,
                     1 * kDegree},
        AnalyticCase{"cylinder_level1",
                     ProceduralShape::kCylinder,
                     {96, 96, 48},
                     {1, 1, 1},
                     1,
                     0.05,
                     0.15,
                     0.01,
                     1 * kDegree,
                     1 * kDegree},
        AnalyticCase{"torus_level0",
                     ProceduralShape::kTorus,
                     {120, 120, 60},
                     {1, 1, 1},
                     0,
                     0.01,
                     0.02,
                     0.01,
                     1 * kDegree,
                     1 * kDegree},
        AnalyticCase{"torus_level1",
                     ProceduralShape::kTorus,
                     {160, 160, 80},
                     {1, 1, 1},
                     1,
                     0.03,
                     0.06,
                     0.01,
                     2 * kDegree,
                     2 * kDegree}),
    [](const auto& testCase) { return std::string(testCase.param.name); });

TEST(Preprocess, EmptyBricksAreMarkedAndNotStored) {
  ScratchDir dir("empty-bricks");
  ProceduralParams params;
  params.shape = ProceduralShape::kSphere;
  params.dims = {100, 100, 100};
  params.radius = 0.15;  // a small ball leaves most bricks empty
  ProceduralVolume volume(params);
  PreprocessOptions options;
  options.outputPath = dir.file("store.kvs");
  Progress quiet(ProgressStyle::kQuiet);
  const PreprocessReport report = preprocessVolume(volume, options, quiet);
  const auto reader = store::StoreReader::open(options.outputPath);
  const auto& level0 = reader->metadata().levels[0];
  std::int64_t empty = 0;
  for (const auto& run : reader->readEmptyRuns(0)) {
    empty += static_cast<std::int64_t>(run.count);
    // Empty bricks have no chunk on disk.
    const Index3 brick = store::brickFromKey(run.firstKey, level0.bricks);
    EXPECT_TRUE(reader->readChunk(0, store::Field::kOpacity, brick).empty());
  }
  EXPECT_GT(empty, 0);
  EXPECT_EQ(empty + reader->indexRows(0), level0.bricks.volume());
  // The pipeline merges neighbouring empty bricks of one tile (here a whole brick row) into a
  // run, and never across rows: a row with no stored brick is exactly one run.
  const auto runs = reader->readEmptyRuns(0);
  std::int64_t fullRows = 0;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const std::uint64_t rowOfFirst = runs[i].firstKey / static_cast<std::uint64_t>(level0.bricks.x);
    const std::uint64_t rowOfLast =
        (runs[i].firstKey + runs[i].count - 1) / static_cast<std::uint64_t>(level0.bricks.x);
    EXPECT_EQ(rowOfFirst, rowOfLast) << "run " << i << " spans brick rows";
    if (i > 0) {
      EXPECT_GT(runs[i].firstKey, runs[i - 1].firstKey + runs[i - 1].count - 1);
    }
    if (runs[i].count == static_cast<std::uint64_t>(level0.bricks.x)) ++fullRows;
  }
  EXPECT_GT(fullRows, 0) << "a small ball leaves whole brick rows empty";
  EXPECT_GT(report.bricksEmpty, 0);
  for (const auto& record : reader->readIndex(0, 0, reader->indexRows(0)))
    EXPECT_GT(record.opacityMax, 0.0f);
}

TEST(Preprocess, RefusesToOverwriteWithoutForceAndReplacesOnlyAStoreWithIt) {
  ScratchDir dir("no-overwrite");
  testing::writeFile(dir.file("store.kvs"), "precious");
  ProceduralParams params;
  params.dims = {20, 20, 20};
  ProceduralVolume volume(params);
  PreprocessOptions options;
  options.outputPath = dir.file("store.kvs");
  Progress quiet(ProgressStyle::kQuiet);
  EXPECT_THROW(preprocessVolume(volume, options, quiet), OutputError);
  EXPECT_EQ(testing::readFile(options.outputPath), "precious");
  // Issue 13: --force replaces a store, never a file that is none.
  options.force = true;
  EXPECT_THROW(preprocessVolume(volume, options, quiet), OutputError);
  EXPECT_EQ(testing::readFile(options.outputPath), "precious");
  std::filesystem::remove(options.outputPath);
  options.force = false;
  preprocessVolume(volume, options, quiet);
  options.force = true;
  params.shape = ProceduralShape::kTorus;
  ProceduralVolume torus(params);
  preprocessVolume(torus, options, quiet);
  EXPECT_EQ(store::StoreReader::open(options.outputPath)->metadata().source.description,
            "generated torus");
}

TEST(Preprocess, TooSmallMemoryLimitIsAResourceError) {
  ScratchDir dir("memory-limit");
  ProceduralParams params;
  params.dims = {40, 40, 40};
  ProceduralVolume volume(params);
  PreprocessOptions options;
  options.outputPath = dir.file("store.kvs");
  options.memoryLimit = 1 << 20;
  Progress quiet(ProgressStyle::kQuiet);
  try {
    preprocessVolume(volume, options, quiet);
    FAIL() << "expected a ResourceError";
  } catch (const ResourceError& error) {
    EXPECT_NE(std::string(error.what()).find("`memory_limit`"), std::string::npos) << error.what();
  }
  EXPECT_FALSE(std::filesystem::exists(options.outputPath + ".partial"));
}

// Both stores hold the same bricks, key by key, to the checksum (below).
void expectSameBricks(const std::string& expectedPath, const std::string& actualPath);

// The memory model's plan: the widest tiles that fit, split evenly along a row, every worker
// that fits, and never more than the budget.
TEST(PipelinePlan, TheWidestEvenTilesAndTheWorkersThatFitTheBudget) {
  const int brick = 32;
  const std::int64_t width = 1024, bricks = 33;  // a 1024-wide level: 33 bricks of 31 voxels
  const PipelineBytes bytes = pipelineBytes(brick, width);
  constexpr int kTokens = 3;
  // Ample: whole rows, all workers.
  PipelinePlan plan = planPipeline(brick, width, bricks, std::uint64_t(1) << 32, 16);
  EXPECT_EQ(plan.tileBricks, bricks);
  EXPECT_EQ(plan.threads, 16);
  EXPECT_EQ(plan.bytes, bytes.total(bricks, kTokens, 16));
  // Room for 20 bricks a tile with two workers: two tiles a row, of 17 and 16, not 20 and 13.
  const std::uint64_t twenty = bytes.total(20, kTokens, 2);
  plan = planPipeline(brick, width, bricks, twenty, 2);
  EXPECT_EQ(plan.tileBricks, 17);
  EXPECT_EQ(plan.threads, 2);
  EXPECT_LE(plan.bytes, twenty);
  // Room for tiles one brick wide with three workers, but not for a fourth worker nor for a
  // second brick a tile: three workers of eight.
  const std::uint64_t three =
      bytes.total(1, kTokens, 3) + std::min(bytes.perThread, kTokens * bytes.perTileBrick) - 1;
  plan = planPipeline(brick, width, bricks, three, 8);
  EXPECT_EQ(plan.threads, 3);
  EXPECT_EQ(plan.tileBricks, 1);
  // No room for one worker on one brick: no plan.
  EXPECT_EQ(planPipeline(brick, width, bricks, bytes.total(1, kTokens, 1) - 1, 2).threads, 0);
  // A resumed run's tiles, kept whatever else would fit, with the workers that fit beside them.
  plan = planPipeline(brick, width, bricks, std::uint64_t(1) << 32, 2, 5);
  EXPECT_EQ(plan.tileBricks, 5);
  EXPECT_EQ(plan.threads, 2);
  EXPECT_EQ(planPipeline(brick, width, bricks, bytes.total(4, kTokens, 1), 2, 5).threads, 0);
  // Over many budgets: within the budget, and one more tile a row would have been no wider
  // than needed (the split is the fewest tiles that fit).
  for (std::uint64_t budget = bytes.total(1, kTokens, 2); budget < bytes.total(40, kTokens, 2);
       budget += 100'000) {
    plan = planPipeline(brick, width, bricks, budget, 2);
    ASSERT_EQ(plan.threads, 2);
    EXPECT_LE(plan.bytes, budget);
    const std::int64_t tilesPerRow = (bricks + plan.tileBricks - 1) / plan.tileBricks;
    if (tilesPerRow > 1) {
      const std::int64_t fewer = (bricks + tilesPerRow - 2) / (tilesPerRow - 1);
      EXPECT_GT(bytes.total(fewer, kTokens, 2), budget) << "budget " << budget;
    }
  }
}

// The memory limit cuts the work into tiles of one brick (the coarse level gathered from five
// tiles a row) or of whole rows; the store is the same either way.
TEST(Preprocess, TheStoreDoesNotDependOnTheTileWidth) {
  ScratchDir dir("tile-width");
  ProceduralParams params;
  params.shape = ProceduralShape::kBlobs;
  params.dims = {150, 70, 64};
  ProceduralVolume volume(params);
  Progress quiet(ProgressStyle::kQuiet);
  PreprocessOptions wide;
  wide.outputPath = dir.file("wide.kvs");
  const PreprocessReport wideReport = preprocessVolume(volume, wide, quiet);
  EXPECT_EQ(wideReport.bricksPerTile, 5);
  PreprocessOptions narrow = wide;
  narrow.outputPath = dir.file("narrow.kvs");
  // Tiles one brick wide, with one worker: the model's total for them, and less room than a
  // second worker or brick would need.
  narrow.memoryLimit = pipelineBytes(32, 150).total(1, 3, 1) * 4 / 3 + (1 << 20);
  const PreprocessReport narrowReport = preprocessVolume(volume, narrow, quiet);
  EXPECT_EQ(narrowReport.bricksPerTile, 1);
  EXPECT_EQ(narrowReport.threads, 1);
  expectSameBricks(wide.outputPath, narrow.outputPath);
}

// formats/STORE.md, "Where the derived fields are kept": the gradient, curvatures and
// direction are kept wherever a cell that can be visible reads them (every corner of every cell
// with a corner of non-zero opacity has them as a store that keeps them everywhere has them),
// and cleared elsewhere, which makes the store smaller.
struct DerivedCase {
  const char* name;
  ScalarType type;
  bool band;  // a function opaque on two bands of values with steps, instead of the default
};
void PrintTo(const DerivedCase& c, std::ostream* out) {
  *out << c.name;
}

class DerivedFieldsKept : public ::testing::TestWithParam<DerivedCase> {};

TEST_P(DerivedFieldsKept, WhereverACellThatCanBeVisibleReadsThem) {
  ScratchDir dir("derived-fields");
  ProceduralParams params;
  params.shape = ProceduralShape::kBlobs;
  params.dims = {70, 60, 50};
  params.type = GetParam().type;
  ProceduralVolume volume(params);
  Progress quiet(ProgressStyle::kQuiet);
  PreprocessOptions visible;
  visible.outputPath = dir.file("visible.kvs");
  visible.brickSize = 16;
  if (GetParam().band) {
    // Fractions of the blobs' peak: a ramp up and down, a zero stretch, then a step up and down.
    const double peak = volume.peakValue();
    TransferFunction bands;
    bands.opacity = {{0.30 * peak, 0},   {0.35 * peak, 1},   {0.40 * peak, 0}, {0.60 * peak, 0},
                     {0.60 * peak, 0.8}, {0.70 * peak, 0.8}, {0.70 * peak, 0}};
    visible.transfer = bands;
  }
  preprocessVolume(volume, visible, quiet);
  PreprocessOptions everywhere = visible;
  everywhere.outputPath = dir.file("everywhere.kvs");
  everywhere.fields.derivedEverywhere = true;
  preprocessVolume(volume, everywhere, quiet);
  const auto kept = store::StoreReader::open(visible.outputPath);
  const auto all = store::StoreReader::open(everywhere.outputPath);
  const int b = kept->metadata().brickSize;
  std::int64_t read = 0, cleared = 0, replicated = 0;
  for (int level = 0; level < static_cast<int>(kept->metadata().levels.size()); ++level) {
    const store::LevelGeometry& geometry = kept->metadata().levels[static_cast<std::size_t>(level)];
    const auto keptRows = kept->readIndex(level, 0, kept->indexRows(level));
    const auto allRows = all->readIndex(level, 0, all->indexRows(level));
    ASSERT_EQ(keptRows.size(), allRows.size()) << "the same bricks are stored";
    for (std::size_t r = 0; r < keptRows.size(); ++r) {
      ASSERT_EQ(keptRows[r].key, allRows[r].key);
      store::BrickFields a, e;
      ASSERT_EQ(kept->readBrick(level, keptRows[r], a), store::ChunkStatus::kOk);
      ASSERT_EQ(all->readBrick(level, allRows[r], e), store::ChunkStatus::kOk);
      ASSERT_EQ(a.scalar, e.scalar);
      ASSERT_EQ(a.opacity, e.opacity);
      // The samples a cell with a corner of non-zero opacity reads.
      std::vector<char> readByVisible(a.scalar.size(), 0);
      auto at = [b](int i, int j, int k) { return static_cast<std::size_t>((k * b + j) * b + i); };
      for (int k = 0; k + 1 < b; ++k)
        for (int j = 0; j + 1 < b; ++j)
          for (int i = 0; i + 1 < b; ++i) {
            bool visibleCell = false;
            for (int c = 0; c < 8; ++c)
              visibleCell =
                  visibleCell || a.opacity[at(i + (c & 1), j + (c >> 1 & 1), k + (c >> 2))] > 0;
            if (!visibleCell) continue;
            for (int c = 0; c < 8; ++c)
              readByVisible[at(i + (c & 1), j + (c >> 1 & 1), k + (c >> 2))] = 1;
          }
      // A sample beyond the level's end replicates the last voxel along that axis, in every
      // field.
      const Index3 brick = store::brickFromKey(keptRows[r].key, geometry.bricks);
      for (int k = 0; k < b; ++k)
        for (int j = 0; j < b; ++j)
          for (int i = 0; i < b; ++i) {
            const Index3 voxel{brick.x * (b - 1) + i, brick.y * (b - 1) + j, brick.z * (b - 1) + k};
            Index3 source{i, j, k};
            for (int axis = 0; axis < 3; ++axis)
              source[axis] -= std::max<std::int64_t>(0, voxel[axis] - (geometry.dims[axis] - 1));
            if (source == Index3{i, j, k}) continue;
            ++replicated;
            const std::size_t s = at(i, j, k),
                              from = at(static_cast<int>(source.x), static_cast<int>(source.y),
                                        static_cast<int>(source.z));
            ASSERT_EQ(a.gradient[s], a.gradient[from]) << "sample " << s;
            ASSERT_EQ(a.direction[s], a.direction[from]) << "sample " << s;
            ASSERT_EQ(a.k1[s], a.k1[from]) << "sample " << s;
          }
      // Each brick's gradient has its own scale: the two agree within both steps.
      const double gradientTolerance =
          (keptRows[r].gradientScale + allRows[r].gradientScale) * (0.5 / 2047 + 1e-6);
      for (std::size_t s = 0; s < a.scalar.size(); ++s) {
        const bool zero =
            a.gradient[s] == Vec3f{} && a.k1[s] == 0 && a.k2[s] == 0 && a.direction[s] == Vec3f{};
        if (!readByVisible[s] && zero) {
          cleared += !(e.gradient[s] == Vec3f{});
          continue;
        }
        ++read;
        ASSERT_EQ(a.k1[s], e.k1[s])
            << "level " << level << " key " << keptRows[r].key << " sample " << s;
        ASSERT_EQ(a.k2[s], e.k2[s]);
        ASSERT_EQ(a.direction[s], e.direction[s]);
        for (int axis = 0; axis < 3; ++axis)
          ASSERT_NEAR(a.gradient[s][axis], e.gradient[s][axis], gradientTolerance);
      }
    }
  }
  EXPECT_GT(read, 1000);
  EXPECT_GT(replicated, 1000);
  EXPECT_GT(cleared, read / 4) << "blobs leave much of their bricks transparent";
  EXPECT_LT(std::filesystem::file_size(visible.outputPath),
            std::filesystem::file_size(everywhere.outputPath));
}

const DerivedCase kDerivedCases[] = {{"u16", ScalarType::kU16, false},
                                     {"f32", ScalarType::kF32, false},
                                     {"i16_bands", ScalarType::kI16, true},
                                     {"f32_bands", ScalarType::kF32, true}};
INSTANTIATE_TEST_SUITE_P(Cases, DerivedFieldsKept, ::testing::ValuesIn(kDerivedCases),
                         [](const ::testing::TestParamInfo<DerivedCase>& c) {
                           return std::string(c.param.name);
                         });

std::vector<store::BrickRecord> allRecords(const store::StoreReader& reader) {
  std::vector<store::BrickRecord> records;
  for (std::size_t level = 0; level < reader.metadata().levels.size(); ++level) {
    const auto rows =
        reader.readIndex(static_cast<int>(level), 0, reader.indexRows(static_cast<int>(level)));
    records.insert(records.end(), rows.begin(), rows.end());
  }
  return records;
}

// What a job says (its Progress notes, as plain lines) while `run` runs it with that Progress.
template <typename Run>
std::string notesOf(Run&& run) {
  std::FILE* log = std::tmpfile();
  EXPECT_NE(log, nullptr);
  if (!log) return {};
  {
    Progress plain(ProgressStyle::kPlain, log);
    run(plain);
  }
  std::rewind(log);
  std::string said;
  for (int c; (c = std::fgetc(log)) != EOF;) said += static_cast<char>(c);
  std::fclose(log);
  return said;
}

// Issue 12: running an interrupted job again without resume must not discard its work.
TEST(Preprocess, AnInterruptedRunIsNotDiscardedUnasked) {
  ScratchDir dir("unasked");
  ProceduralParams params;
  params.shape = ProceduralShape::kBlobs;
  params.dims = {130, 100, 90};
  ProceduralVolume volume(params);
  Progress quiet(ProgressStyle::kQuiet);
  PreprocessOptions options;
  options.outputPath = dir.file("store.kvs");
  options.memoryLimit = 24 << 20;
  options.stopAfterTiles = 5;
  // It says what it kept for a resume: the partial store and the coarser level's scratch.
  const std::string said = notesOf([&](Progress& progress) {
    EXPECT_THROW(preprocessVolume(volume, options, progress), CancelledError);
  });
  const std::string partial = options.outputPath + ".partial";
  EXPECT_NE(said.find("kept for `resume`: " + partial + ", " + partial + ".level1.f32"),
            std::string::npos)
      << said;
  ASSERT_TRUE(std::filesystem::exists(partial));
  EXPECT_TRUE(std::filesystem::exists(partial + ".level1.f32"));
  const auto sizeBefore = std::filesystem::file_size(partial);

  options.stopAfterTiles = -1;
  try {
    preprocessVolume(volume, options, quiet);
    FAIL() << "the interrupted run's work was replaced unasked";
  } catch (const OutputError& error) {
    EXPECT_NE(error.hint().find("{resume}"), std::string::npos) << error.what();
    EXPECT_NE(error.hint().find("{force}"), std::string::npos) << error.what();
  }
  EXPECT_EQ(std::filesystem::file_size(partial), sizeBefore);
  EXPECT_FALSE(std::filesystem::exists(options.outputPath));

  // Either way out works: resume continues it, force starts over.
  PreprocessOptions over = options;
  over.force = true;
  const PreprocessReport fresh = preprocessVolume(volume, over, quiet);
  EXPECT_EQ(fresh.tilesResumed, 0);
  EXPECT_TRUE(std::filesystem::exists(options.outputPath));
  EXPECT_FALSE(std::filesystem::exists(partial));
  EXPECT_FALSE(std::filesystem::exists(partial + ".level1.f32")) << "scratch left behind";
}

// Issue 12: a transfer function that makes nothing opaque is said at preprocess time.
TEST(Preprocess, ATransferFunctionOutsideTheDataIsWarnedAbout) {
  ScratchDir dir("tf-outside");
  ProceduralParams params;
  params.shape = ProceduralShape::kSphere;
  params.dims = {40, 40, 40};
  ProceduralVolume volume(params);
  PreprocessOptions options;
  options.outputPath = dir.file("store.kvs");
  TransferFunction transfer;
  transfer.opacity = {{1e6, 0.0}, {2e6, 1.0}};  // far above any value of the data
  options.transfer = transfer;
  PreprocessReport report;
  const std::string said =
      notesOf([&](Progress& progress) { report = preprocessVolume(volume, options, progress); });
  EXPECT_EQ(report.bricksStored, 0);
  EXPECT_NE(said.find("warning: the transfer function makes no voxel opaque"), std::string::npos)
      << said;
  EXPECT_NE(said.find(options.outputPath + " has no surface for particles"), std::string::npos);
}

// Both stores hold the same bricks, key by key, to the checksum.
void expectSameBricks(const std::string& expectedPath, const std::string& actualPath) {
  const auto expected = store::StoreReader::open(expectedPath);
  const auto actual = store::StoreReader::open(actualPath);
  const auto expectedRecords = allRecords(*expected), actualRecords = allRecords(*actual);
  ASSERT_EQ(expectedRecords.size(), actualRecords.size());
  for (std::size_t i = 0; i < expectedRecords.size(); ++i) {
    EXPECT_EQ(expectedRecords[i].key, actualRecords[i].key);
    EXPECT_EQ(expectedRecords[i].crc32, actualRecords[i].crc32) << "record " << i;
  }
}

TEST(Preprocess, ResumeAfterInterruptionEqualsAnUninterruptedRun) {
  ScratchDir dir("resume");
  ProceduralParams params;
  params.shape = ProceduralShape::kBlobs;
  params.dims = {130, 100, 90};
  ProceduralVolume volume(params);
  Progress quiet(ProgressStyle::kQuiet);
  PreprocessOptions reference;
  reference.outputPath = dir.file("reference.kvs");
  reference.memoryLimit = 24 << 20;  // several tiles per level
  preprocessVolume(volume, reference, quiet);

  PreprocessOptions interrupted = reference;
  interrupted.outputPath = dir.file("resumed.kvs");
  // Stop in level 0, then in level 1, then finish.
  for (const std::int64_t stopAfter : {7, 9}) {
    interrupted.stopAfterTiles = stopAfter;
    EXPECT_THROW(preprocessVolume(volume, interrupted, quiet), CancelledError);
    EXPECT_FALSE(std::filesystem::exists(interrupted.outputPath));
    EXPECT_TRUE(std::filesystem::exists(interrupted.outputPath + ".partial"));
    interrupted.resume = true;
  }
  interrupted.stopAfterTiles = -1;
  const PreprocessReport report = preprocessVolume(volume, interrupted, quiet);
  EXPECT_EQ(report.tilesResumed, 16);

  expectSameBricks(reference.outputPath, interrupted.outputPath);
}

// A resume under another memory limit cuts its tiles as the interrupted run did (its progress
// counts those tiles) and gives the same store; under a limit too small for them it says so
// and keeps the interrupted run's work.
TEST(Preprocess, AResumeUnderAnotherMemoryLimitKeepsTheInterruptedRunsTiles) {
  ScratchDir dir("resume-limit");
  // One worker whatever the machine, so that the limits below give the same tiles everywhere.
  tbb::global_control oneWorker(tbb::global_control::max_allowed_parallelism, 1);
  const PipelineBytes bytes = pipelineBytes(32, 130);
  ProceduralParams params;
  params.shape = ProceduralShape::kBlobs;
  params.dims = {130, 100, 90};
  ProceduralVolume volume(params);
  Progress quiet(ProgressStyle::kQuiet);
  PreprocessOptions reference;
  reference.outputPath = dir.file("reference.kvs");
  EXPECT_EQ(preprocessVolume(volume, reference, quiet).bricksPerTile, 5);

  PreprocessOptions interrupted = reference;
  interrupted.outputPath = dir.file("resumed.kvs");
  // Room for tiles of 3 bricks but not 4: two tiles a row (of 3 and 2).
  interrupted.memoryLimit = (bytes.total(3, 3, 1) + bytes.perTileBrick) * 4 / 3;
  interrupted.stopAfterTiles = 7;
  EXPECT_THROW(preprocessVolume(volume, interrupted, quiet), CancelledError);
  interrupted.stopAfterTiles = -1;
  interrupted.resume = true;

  interrupted.memoryLimit = bytes.total(1, 3, 1) * 4 / 3 + (1 << 20);
  try {
    preprocessVolume(volume, interrupted, quiet);
    FAIL() << "resumed with tiles the limit has no room for";
  } catch (const ResourceError& error) {
    EXPECT_NE(
        std::string(error.what()).find("too small to resume a run that cut tiles of 3 bricks"),
        std::string::npos)
        << error.what();
  }
  EXPECT_TRUE(std::filesystem::exists(interrupted.outputPath + ".partial"));

  interrupted.memoryLimit = reference.memoryLimit;
  const PreprocessReport report = preprocessVolume(volume, interrupted, quiet);
  EXPECT_EQ(report.bricksPerTile, 3);
  EXPECT_EQ(report.tilesResumed, 7);
  expectSameBricks(reference.outputPath, interrupted.outputPath);
}

// An interrupter that says stop once it has been asked `limit` times: a cancel button pressed
// while the job runs.
class CancelAfter final : public Interrupter {
 public:
  explicit CancelAfter(int limit) : limit_(limit) {}
  bool interrupted() const override { return asked_.fetch_add(1) >= limit_; }
  int asked() const { return asked_.load(); }

 private:
  int limit_;
  mutable std::atomic<int> asked_{0};
};

// Issue 12: without --tf the default comes from the values' histogram. On the CT-like head
// phantom (air, soft tissue, bone, a table) only the bone is opaque, and the choice is said.
TEST(Preprocess, TheDefaultTransferFunctionOfACtMakesTheBoneOpaqueAndNotTheSkinOrTable) {
  ScratchDir dir("default-tf");
  ProceduralParams params;
  params.shape = ProceduralShape::kHead;
  params.type = ScalarType::kI16;
  // Fine enough for a skull a few voxels thick (at 64^3 it blurs into the skin).
  params.dims = {96, 96, 96};
  ProceduralVolume volume(params);
  PreprocessOptions options;
  options.outputPath = dir.file("head.kvs");
  std::string said;
  {
    char* text = nullptr;
    std::size_t size = 0;
    FILE* sink = open_memstream(&text, &size);
    Progress progress(ProgressStyle::kPlain, sink);
    preprocessVolume(volume, options, progress);
    std::fclose(sink);
    said.assign(text, size);
    std::free(text);
  }
  EXPECT_NE(said.find("transfer function (default, from the histogram): opaque above"),
            std::string::npos)
      << said;
  EXPECT_NE(said.find("three classes"), std::string::npos) << said;
  const auto reader = store::StoreReader::open(options.outputPath);
  const TransferFunction chosen =
      TransferFunction::fromJson(reader->metadata().transferFunction, "head.kvs");
  for (double hu : {-1000.0, 30.0, 40.0, 150.0}) EXPECT_EQ(chosen.opacityAt(hu), 0.0) << hu;
  EXPECT_EQ(chosen.opacityAt(1000.0), 1.0);
}

TEST(Preprocess, CancellingOneJobStopsItAndNoOtherAndItResumes) {
  ScratchDir dir("cancel");
  ProceduralParams params;
  params.shape = ProceduralShape::kBlobs;
  params.dims = {130, 100, 90};
  ProceduralVolume volume(params);
  PreprocessOptions reference;
  reference.outputPath = dir.file("reference.kvs");
  reference.memoryLimit = 24 << 20;  // several tiles per level
  // Given a transfer function, the job skips the value scan: every question comes from the
  // tiles.
  reference.transfer = TransferFunction::defaultForRange(0.0, 1.0);
  reference.valueRange = std::make_pair(0.0, 1.0);

  // A job that runs to the end, counting how often it asks whether to stop.
  CancelAfter counting(1 << 30);
  Progress progress(ProgressStyle::kQuiet, stderr, &counting);
  preprocessVolume(volume, reference, progress);
  ASSERT_GT(counting.asked(), 4);

  // The same job cancelled halfway stops with CancelledError and keeps what it did,
  // resumable; the process's own interrupt (SIGINT) is not involved, and the other job's
  // interrupter is not asked.
  PreprocessOptions cancelled = reference;
  cancelled.outputPath = dir.file("cancelled.kvs");
  CancelAfter button(counting.asked() / 2);
  Progress cancelledProgress(ProgressStyle::kQuiet, stderr, &button);
  const int askedBefore = counting.asked();
  EXPECT_THROW(preprocessVolume(volume, cancelled, cancelledProgress), CancelledError);
  EXPECT_FALSE(std::filesystem::exists(cancelled.outputPath));
  EXPECT_TRUE(std::filesystem::exists(cancelled.outputPath + ".partial"));
  EXPECT_FALSE(signalInterrupter().interrupted());
  EXPECT_EQ(counting.asked(), askedBefore);

  cancelled.resume = true;
  CancelFlag untouched;
  Progress resumed(ProgressStyle::kQuiet, stderr, &untouched);
  const PreprocessReport report = preprocessVolume(volume, cancelled, resumed);
  EXPECT_GT(report.tilesResumed, 0);
  expectSameBricks(reference.outputPath, cancelled.outputPath);
}

}  // namespace
}  // namespace kinvis
