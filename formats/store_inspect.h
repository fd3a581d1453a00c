// What `kinvis info` reports about a store, and `--verify`'s checksum pass.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "base/progress.h"
#include "formats/store.h"

namespace kinvis::store {

struct LevelSummary {
  LevelGeometry geometry;
  std::int64_t bricksTotal = 0, bricksStored = 0, bricksEmpty = 0;
  std::uint64_t storedBytes = 0;        // compressed, all fields
  std::uint64_t uncompressedBytes = 0;  // of the stored bricks, all fields
  std::uint64_t fieldBytes[kFieldCount] = {};
};

struct StoreSummary {
  std::string path;
  std::uint64_t fileBytes = 0;
  std::vector<LevelSummary> levels;
  std::uint64_t storedBytes = 0, uncompressedBytes = 0;
  // Raw size of the source at level 0, in its own type.
  std::uint64_t sourceBytes = 0;
};

// Reads the brick tables level by level in batches, never all at once.
StoreSummary summarizeStore(const StoreReader& reader, const std::string& path);

struct VerifyProblem {
  int level;
  Index3 brick;
  Field field;
  ChunkStatus status;
};
struct VerifyReport {
  std::int64_t chunksChecked = 0;
  std::vector<VerifyProblem> problems;  // the first 100
  std::int64_t problemCount = 0;
  std::vector<std::string> structural;  // index/empty tables inconsistent with the brick grid
  // Whether the store carries checksums of its metadata and index (stores finished before
  // issue 13 do not; their index rows' own fields are then checked for consistency only).
  enum class Checksums { kAbsent, kPresent } checksums = Checksums::kAbsent;
};

// Checks every stored chunk's size and CRC-32 and that it decodes, and that stored and empty
// bricks together cover every brick of every level exactly once.
VerifyReport verifyStore(const StoreReader& reader, Progress& progress);

// The scalar's distribution over one level's stored bricks, each voxel once: what `info` shows
// for designing a transfer function. Bricks the transfer function made wholly transparent are
// not stored, so their values are not counted.
struct ScalarDistribution {
  int level = 0;
  std::uint64_t voxels = 0;
  double min = 0, max = 0;
  static constexpr std::array<double, 7> kPercents = {1, 5, 25, 50, 75, 95, 99};
  std::array<double, 7> percentiles{};  // at kPercents
  // Equal bins over [histogramLow, histogramHigh] (the store's value range).
  double histogramLow = 0, histogramHigh = 1;
  std::vector<std::uint64_t> histogram;
};
ScalarDistribution scalarDistribution(const StoreReader& reader, int level, int bins = 20);

const char* chunkStatusName(ChunkStatus status);

}  // namespace kinvis::store
