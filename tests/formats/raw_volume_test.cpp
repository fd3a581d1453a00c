// Raw files read box by box: the rows of a box grouped into runs (forEachBoxRun), and boxes of
// every width read through those runs equal to the same voxels indexed directly.
#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "base/error.h"
#include "formats/volume.h"
#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

using testing::ScratchDir;

struct Row {
  std::int64_t fileVoxel, boxVoxel;
};

// The rows the runs cover, in the order visited, each checked against the limits.
std::vector<Row> rowsOfRuns(Index3 dims, Index3 begin, Index3 count, std::size_t voxelBytes,
                            BoxRunLimits limits, int* runs = nullptr) {
  std::vector<Row> rows;
  int visited = 0;
  forEachBoxRun(dims, begin, count, voxelBytes, limits, [&](const BoxRun& run) {
    ++visited;
    EXPECT_GE(run.rows, 1);
    EXPECT_EQ(run.rowVoxels, count.x);
    EXPECT_EQ(run.pitch, dims.x);
    const std::uint64_t spanBytes = static_cast<std::uint64_t>(run.spanVoxels()) * voxelBytes;
    const std::uint64_t limit = run.gapFree() ? limits.gapFree : limits.gapped;
    if (run.rows > 1) {
      EXPECT_LE(spanBytes, limit) << "a run of " << run.rows << " rows";
    }
    for (std::int64_t r = 0; r < run.rows; ++r)
      rows.push_back({run.fileVoxel + r * run.pitch, run.boxVoxel + r * run.rowVoxels});
  });
  if (runs) *runs = visited;
  return rows;
}

// Every row of the box, once, in box order, at its place in the file.
void expectEveryRowOnce(Index3 dims, Index3 begin, Index3 count, const std::vector<Row>& rows) {
  ASSERT_EQ(rows.size(), static_cast<std::size_t>(count.y * count.z));
  for (std::int64_t z = 0; z < count.z; ++z)
    for (std::int64_t y = 0; y < count.y; ++y) {
      const Row& row = rows[static_cast<std::size_t>(z * count.y + y)];
      EXPECT_EQ(row.fileVoxel, ((begin.z + z) * dims.y + begin.y + y) * dims.x + begin.x);
      EXPECT_EQ(row.boxVoxel, (z * count.y + y) * count.x);
    }
}

// A box of `dims` at random: its first voxel and its size along each axis.
std::pair<Index3, Index3> randomBox(Index3 dims, std::mt19937& random) {
  Index3 begin, count;
  for (int axis = 0; axis < 3; ++axis) {
    begin[axis] = std::uniform_int_distribution<std::int64_t>(0, dims[axis] - 1)(random);
    count[axis] = std::uniform_int_distribution<std::int64_t>(1, dims[axis] - begin[axis])(random);
  }
  return {begin, count};
}

TEST(BoxRuns, CoverEveryRowOnceWithinTheirLimits) {
  std::mt19937 random(7);
  const Index3 dims{37, 23, 11};
  const BoxRunLimits limits[] = {{0, 0}, {1, 1}, {400, 300}, {4096, 1024}, {~0ull, ~0ull}};
  for (int trial = 0; trial < 300; ++trial) {
    auto [begin, count] = randomBox(dims, random);
    if (trial % 3 == 0) begin.x = 0, count.x = dims.x;  // whole rows
    if (trial % 6 == 0) begin.y = 0, count.y = dims.y;  // whole planes
    for (const BoxRunLimits& limit : limits)
      for (std::size_t bytes : {1, 2, 8}) {
        SCOPED_TRACE(::testing::Message()
                     << "box at " << begin.x << "," << begin.y << "," << begin.z << " of "
                     << count.x << "x" << count.y << "x" << count.z << ", limits " << limit.gapFree
                     << "/" << limit.gapped << ", " << bytes << " bytes");
        expectEveryRowOnce(dims, begin, count, rowsOfRuns(dims, begin, count, bytes, limit));
      }
  }
}

TEST(BoxRuns, MergeRowsAndPlanesUpToTheLimits) {
  const Index3 dims{100, 50, 20};
  int runs = 0;
  // A narrow box: a run a row without a gapped limit. With 2 KiB (1024 two-byte voxels) a run
  // holds 10 rows (9 pitches of 100 and a row of 40: 940 voxels; 11 rows would span 1040), so a
  // plane of 30 rows is three runs.
  rowsOfRuns(dims, {10, 5, 3}, {40, 30, 4}, 2, {~0ull, 0}, &runs);
  EXPECT_EQ(runs, 30 * 4);
  rowsOfRuns(dims, {10, 5, 3}, {40, 30, 4}, 2, {~0ull, 2048}, &runs);
  EXPECT_EQ(runs, 3 * 4);
  // Whole rows: one run a plane, or the whole box once the planes fit.
  rowsOfRuns(dims, {0, 5, 3}, {100, 30, 4}, 2, {~0ull, 0}, &runs);
  EXPECT_EQ(runs, 4);
  rowsOfRuns(dims, {0, 0, 3}, {100, 50, 4}, 2, {~0ull, 0}, &runs);
  EXPECT_EQ(runs, 1);
  rowsOfRuns(dims, {0, 0, 3}, {100, 50, 4}, 2, {2 * 100 * 50 * 2, 0}, &runs);
  EXPECT_EQ(runs, 2);  // two planes a run
  // A row longer than the limit is still one run.
  rowsOfRuns(dims, {0, 0, 0}, {100, 2, 1}, 8, {16, 16}, &runs);
  EXPECT_EQ(runs, 2);
}

// A raw file of `dims` voxels of `type`, and the values it holds.
struct RawFile {
  std::string path;
  std::vector<double> values;
};

RawFile writeRaw(const ScratchDir& dir, Index3 dims, ScalarType type, Endian endian,
                 std::uint64_t offset) {
  RawFile file{dir.file(std::string("v.") + std::string(scalarTypeName(type)) + ".raw"),
               testing::sampleValues(type, dims.volume())};
  std::ofstream out(file.path, std::ios::binary);
  out << std::string(static_cast<std::size_t>(offset), 'h')
      << testing::encodeVoxels(file.values, type, endian);
  return file;
}

// Boxes of every shape, narrow ones included (their runs read the gaps between rows), equal to
// the file's voxels indexed directly, for every type and both byte orders.
TEST(RawFileVolume, BoxesOfEveryWidthEqualTheFilesVoxels) {
  ScratchDir dir(testing::scratchName("raw-boxes"));
  // Wide enough that a narrow box's runs hold several rows and planes do not fit one run.
  const Index3 dims{301, 47, 9};
  std::mt19937 random(11);
  for (ScalarType type : {ScalarType::kU8, ScalarType::kI16, ScalarType::kU32, ScalarType::kF64})
    for (Endian endian : {Endian::kLittle, Endian::kBig}) {
      SCOPED_TRACE(std::string(scalarTypeName(type)) + (endian == Endian::kBig ? " big" : ""));
      const RawFile file = writeRaw(dir, dims, type, endian, 13);
      RawLayout layout;
      layout.info.dims = dims;
      layout.info.type = type;
      layout.info.description = file.path;
      layout.dataPath = file.path;
      layout.offset = 13;
      layout.endian = endian;
      const auto volume = openRawVolume(layout, dir.path().string());
      for (int trial = 0; trial < 40; ++trial) {
        auto [begin, count] = randomBox(dims, random);
        if (trial % 4 == 0) begin.x = 0, count.x = dims.x;
        std::vector<float> box(static_cast<std::size_t>(count.volume()));
        volume->read(begin, count, box.data());
        std::int64_t mismatches = 0;
        for (std::int64_t z = 0; z < count.z; ++z)
          for (std::int64_t y = 0; y < count.y; ++y)
            for (std::int64_t x = 0; x < count.x; ++x) {
              const double expected = file.values[static_cast<std::size_t>(
                  ((begin.z + z) * dims.y + begin.y + y) * dims.x + begin.x + x)];
              mismatches += box[static_cast<std::size_t>((z * count.y + y) * count.x + x)] !=
                            static_cast<float>(expected);
            }
        EXPECT_EQ(mismatches, 0) << "box at " << begin.x << "," << begin.y << "," << begin.z
                                 << " of " << count.x << "x" << count.y << "x" << count.z;
      }
    }
}

// A NaN inside a narrow box is named at its own voxel, not at a gap's or a neighbour row's.
TEST(RawFileVolume, ANonFiniteVoxelOfANarrowBoxIsNamedWhereItIs) {
  ScratchDir dir(testing::scratchName("raw-nan"));
  const Index3 dims{200, 30, 4};
  std::vector<double> values(static_cast<std::size_t>(dims.volume()), 1.0);
  const Index3 bad{57, 21, 2};
  values[static_cast<std::size_t>((bad.z * dims.y + bad.y) * dims.x + bad.x)] = std::nan("");
  const std::string path = dir.file("nan.raw");
  std::ofstream(path, std::ios::binary)
      << testing::encodeVoxels(values, ScalarType::kF32, Endian::kLittle);
  RawLayout layout;
  layout.info.dims = dims;
  layout.info.type = ScalarType::kF32;
  layout.info.description = path;
  layout.dataPath = path;
  const auto volume = openRawVolume(layout, dir.path().string());
  // A box beside the NaN reads cleanly, though its runs read the NaN's bytes as a gap.
  std::vector<float> box(40 * 30 * 4);
  volume->read({10, 0, 0}, {40, 30, 4}, box.data());
  try {
    volume->read({50, 15, 1}, {20, 10, 3}, box.data());
    FAIL() << "the NaN was not found";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("NaN voxel at (57, 21, 2)"), std::string::npos)
        << error.what();
  }
}

}  // namespace
}  // namespace kinvis
