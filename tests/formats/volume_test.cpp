// The rows of a box grouped into runs that one read or write moves (formats/volume.h
// forEachBoxRun): every row once, at its place in the file and the box, within the limits.
#include "formats/volume.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <utility>
#include <vector>

#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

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

TEST(BoxRuns, CoverEveryRowOnceWithinTheirLimits) {
  std::mt19937 random(7);
  const Index3 dims{37, 23, 11};
  const BoxRunLimits limits[] = {{0, 0}, {1, 1}, {400, 300}, {4096, 1024}, {~0ull, ~0ull}};
  for (int trial = 0; trial < 300; ++trial) {
    auto [begin, count] = testing::randomBox(dims, random);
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

}  // namespace
}  // namespace kinvis
