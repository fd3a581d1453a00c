#include "preprocess/preprocess.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>
#include <nlohmann/json.hpp>

#include "base/check.h"
#include "base/error.h"
#include "base/interrupt.h"
#include "base/memory_usage.h"
#include "base/min_max.h"
#include "base/value_histogram.h"
#include "formats/brick_codec.h"
#include "formats/oriented_volume.h"
#include "formats/store_inspect.h"
#include "preprocess/downsample.h"
#include "preprocess/ranks.h"
#include "preprocess/scratch_volume.h"

namespace kinvis {

namespace {

constexpr int kHalo = kDerivativeHalo;  // smoothing (1) + fourth-order differences (2)
constexpr int kTokens = 3;              // tiles in flight: one read ahead, two computing
constexpr double kBudgetShare = 0.75;   // the rest of --memory-limit is for HDF5 and tables
constexpr std::chrono::milliseconds kCommitInterval{1000};
constexpr const char* kResumeHint = "run the same command with {resume} to continue";

struct TileSpec {
  std::int64_t index = 0;
  Index3 firstBrick;
  std::int64_t brickCount = 0;
};

struct BrickOutcome {
  bool empty = true;
  store::EncodedBrick encoded;
  float scalarMin = 0, scalarMax = 0;
};

struct TileWork {
  TileSpec tile;
  Index3 regionBegin, regionDims;
  std::vector<float> raw;
  std::vector<BrickOutcome> bricks;
  std::vector<float> coarse;  // the tile's share of the next coarser level
  Index3 coarseBegin, coarseCount;
  float valueMin = 0, valueMax = 0;
};

// The next coarser level's voxels that one brick row (all the tiles of one brick y and z)
// owns, gathered tile by tile in the pipeline's ordered stage and written once the row is
// complete: as wide as the level, so its planes go out in one write each, where a tile
// narrower than the volume would write each of its rows separately (a system call a row).
struct CoarseRow {
  std::vector<float> values;
  Index3 begin, count;      // the rows the buffer holds (x: the whole level)
  std::int64_t xBegin = 0;  // x range filled so far
  std::int64_t xEnd = 0;
};

// One worker's buffers for the brick it is computing: the brick's voxels with their halo and
// everything derived from them. Bricks are computed one at a time in these small boxes rather
// than over the whole tile so that the nine derivative arrays stay in cache between being
// written and being read, and so that no work is spent on empty bricks; they are kept from
// brick to brick so that they are not allocated (and page-faulted) again.
struct BrickScratch {
  std::vector<float> raw, smoothed;
  DerivativeRegion derivatives;
  store::BrickFields fields;
};

struct Paths {
  std::string output, partial, salvaged;
  std::string scratch(int level) const {
    return scratchBase + ".level" + std::to_string(level) + ".f32";
  }
  std::string scratchBase;
};

Paths pathsFor(const std::string& output, const std::string& tempDir) {
  Paths paths;
  paths.output = output;
  paths.partial = output + ".partial";
  paths.salvaged = output + ".partial.old";
  if (tempDir.empty()) {
    paths.scratchBase = paths.partial;
  } else {
    paths.scratchBase =
        (std::filesystem::path(tempDir) / std::filesystem::path(paths.partial).filename()).string();
  }
  return paths;
}

// The file of partition `rank` of a partitioned store, beside the store (STORE.md).
std::string partitionName(const std::string& output, int rank) {
  return output + ".part-" + std::to_string(rank);
}

std::int64_t tileCount(const store::LevelGeometry& level, std::int64_t tileBricks) {
  const std::int64_t alongX = (level.bricks.x + tileBricks - 1) / tileBricks;
  return level.bricks.z * level.bricks.y * alongX;
}

TileSpec tileAt(const store::LevelGeometry& level, std::int64_t tileBricks, std::int64_t index) {
  const std::int64_t alongX = (level.bricks.x + tileBricks - 1) / tileBricks;
  TileSpec tile;
  tile.index = index;
  tile.firstBrick = {(index % alongX) * tileBricks, index / alongX % level.bricks.y,
                     index / alongX / level.bricks.y};
  tile.brickCount = std::min(tileBricks, level.bricks.x - tile.firstBrick.x);
  return tile;
}

// Coarse voxels J with 2J in [stride*first, stride*(first+count)) belong to these bricks; the
// last brick along an axis also takes any beyond.
std::pair<std::int64_t, std::int64_t> ownedCoarseRange(std::int64_t firstBrick, std::int64_t count,
                                                       std::int64_t bricks, std::int64_t stride,
                                                       std::int64_t coarseDim) {
  const std::int64_t begin = (stride * firstBrick + 1) / 2;
  std::int64_t end = (stride * (firstBrick + count) + 1) / 2;
  if (firstBrick + count == bricks) end = coarseDim;
  return {std::min(begin, coarseDim), std::min(end, coarseDim)};
}

struct LevelJob {
  int level = 0;
  const store::StoreMetadata* meta = nullptr;
  const OpacityLookup* opacity = nullptr;
  const FieldParams* fieldParams = nullptr;
  double valueRange = 1;
  std::int64_t tileBricks = 1;
  VolumeSource* input = nullptr;
  ScratchVolume* coarser = nullptr;  // next level's scalar, or null at the coarsest
  CoarseRow coarseRow;
  store::StoreWriter* writer = nullptr;
  Progress* progress = nullptr;
  std::string outputPath;  // for messages
  std::int64_t firstTile = 0;
  std::int64_t endTile = 0;          // the tiles [firstTile, endTile) are this run's
  std::int64_t stopAfterTiles = -1;  // absolute committed-tile budget across the run
  std::int64_t* tilesStarted = nullptr;
  std::int64_t tilesWritten = 0;  // of this level, in order
  std::chrono::steady_clock::time_point lastCommit = std::chrono::steady_clock::now();
  PreprocessReport* report = nullptr;
  // Whether to find the range of the values read (level 0 under --tf without --range, where
  // it becomes the store's value_range); valueMin and valueMax are set only then.
  bool findValueRange = false;
  float valueMin = std::numeric_limits<float>::infinity();
  float valueMax = -std::numeric_limits<float>::infinity();
};

void readTile(const LevelJob& job, TileWork& work) {
  const store::LevelGeometry& level = job.meta->levels[static_cast<std::size_t>(job.level)];
  const std::int64_t stride = job.meta->brickSize - 1;
  const TileSpec& tile = work.tile;
  Index3 firstSample = {tile.firstBrick.x * stride, tile.firstBrick.y * stride,
                        tile.firstBrick.z * stride};
  Index3 endSample = {(tile.firstBrick.x + tile.brickCount) * stride + 1,
                      (tile.firstBrick.y + 1) * stride + 1, (tile.firstBrick.z + 1) * stride + 1};
  for (int axis = 0; axis < 3; ++axis) {
    work.regionBegin[axis] = std::max<std::int64_t>(0, firstSample[axis] - kHalo);
    const std::int64_t end = std::min(level.dims[axis], endSample[axis] + kHalo);
    work.regionDims[axis] = end - work.regionBegin[axis];
  }
  work.raw.resize(static_cast<std::size_t>(work.regionDims.volume()));
  job.input->read(work.regionBegin, work.regionDims, work.raw.data());
}

// Copies the voxels of `brick` and their halo out of the tile's region into `buffer` and
// returns them as a region. The box is the tile's region cut to the brick's halo along x; the
// derivatives at the brick's samples see the same voxels through the same stencils as in the
// whole region, so they are bit for bit the same.
ScalarRegion brickBox(const ScalarRegion& tile, Index3 brick, std::int64_t stride,
                      std::int64_t levelDimX, std::vector<float>& buffer) {
  const std::int64_t first = std::max<std::int64_t>(tile.begin.x, brick.x * stride - kHalo);
  const std::int64_t end =
      std::min({tile.begin.x + tile.dims.x, levelDimX, (brick.x + 1) * stride + 1 + kHalo});
  const Index3 dims{end - first, tile.dims.y, tile.dims.z};
  buffer.resize(static_cast<std::size_t>(dims.volume()));
  const std::int64_t rows = dims.y * dims.z;
  for (std::int64_t row = 0; row < rows; ++row)
    std::copy_n(tile.values.data() + row * tile.dims.x + (first - tile.begin.x), dims.x,
                buffer.data() + row * dims.x);
  return {{first, tile.begin.y, tile.begin.z}, dims, buffer};
}

void computeTile(const LevelJob& job, TileWork& work, std::vector<BrickScratch>& scratch) {
  const store::StoreMetadata& meta = *job.meta;
  const store::LevelGeometry& level = meta.levels[static_cast<std::size_t>(job.level)];
  const int brickSize = meta.brickSize;
  const std::int64_t stride = brickSize - 1;
  if (job.findValueRange) {
    const FloatRange range = minMaxOf(work.raw, Ties::kLast);
    work.valueMin = range.min;
    work.valueMax = range.max;
  }
  const ScalarRegion raw{work.regionBegin, work.regionDims, work.raw};
  work.bricks.assign(static_cast<std::size_t>(work.tile.brickCount), BrickOutcome{});

  // Opacity comes from the raw scalar, so empty bricks are found before any derivative.
  std::atomic<bool> anyVisible{false};
  tbb::parallel_for(std::int64_t(0), work.tile.brickCount, [&](std::int64_t i) {
    const Index3 brick{work.tile.firstBrick.x + i, work.tile.firstBrick.y, work.tile.firstBrick.z};
    BrickOutcome& outcome = work.bricks[static_cast<std::size_t>(i)];
    // Samples past the level's end replicate its last voxel, so the brick's unclamped voxels
    // give the same minimum, maximum and visibility; for ties, in the order of the samples.
    const std::int64_t x0 = brick.x * stride, y0 = brick.y * stride, z0 = brick.z * stride;
    const std::int64_t rowLength = std::min<std::int64_t>(brickSize, level.dims.x - x0);
    FloatRows voxels;
    voxels.first = &raw.values[static_cast<std::size_t>(
        ((z0 - raw.begin.z) * raw.dims.y + (y0 - raw.begin.y)) * raw.dims.x + (x0 - raw.begin.x))];
    voxels.rowLength = static_cast<std::size_t>(rowLength);
    voxels.rows = static_cast<std::size_t>(std::min<std::int64_t>(brickSize, level.dims.y - y0));
    voxels.planes = static_cast<std::size_t>(std::min<std::int64_t>(brickSize, level.dims.z - z0));
    voxels.rowStride = raw.dims.x;
    voxels.planeStride = raw.dims.x * raw.dims.y;
    const auto [low, high] = minMaxOf(voxels, Ties::kFirst);
    // No visible value in [low, high] settles it at once; otherwise look for a visible sample.
    bool visible = false;
    if (job.opacity->mayBeVisible(low, high)) {
      for (std::int64_t k = 0; k < brickSize && !visible; ++k) {
        const std::int64_t z = std::min(brick.z * stride + k, level.dims.z - 1);
        for (std::int64_t j = 0; j < brickSize && !visible; ++j) {
          const std::int64_t y = std::min(brick.y * stride + j, level.dims.y - 1);
          for (std::int64_t s = 0; s < rowLength; ++s)
            if ((*job.opacity)(raw.at(x0 + s, y, z)) != 0) {
              visible = true;
              break;
            }
        }
      }
    }
    outcome.empty = !visible;
    outcome.scalarMin = low;
    outcome.scalarMax = high;
    if (visible) anyVisible = true;
  });

  if (anyVisible) {
    tbb::parallel_for(std::int64_t(0), work.tile.brickCount, [&](std::int64_t i) {
      BrickOutcome& outcome = work.bricks[static_cast<std::size_t>(i)];
      if (outcome.empty) return;
      const Index3 brick{work.tile.firstBrick.x + i, work.tile.firstBrick.y,
                         work.tile.firstBrick.z};
      // By the worker's slot in the arena, not by thread: over a run different threads of
      // TBB's pool can take a slot, and only as many sets as slots are in the memory model.
      BrickScratch& local =
          scratch[static_cast<std::size_t>(tbb::this_task_arena::current_thread_index())];
      const ScalarRegion box = brickBox(raw, brick, stride, level.dims.x, local.raw);
      ScalarRegion smoothed = box;
      if (job.fieldParams->smooth) {
        local.smoothed.resize(local.raw.size());
        smoothRegion(box, local.smoothed);
        smoothed.values = local.smoothed;
      }
      computeDerivatives(smoothed, level.dims, level.spacing,
                         brickVoxels(brick, brickSize, level.dims), local.derivatives);
      computeBrickFields(box, local.derivatives, brick, level, brickSize, *job.opacity,
                         job.valueRange, *job.fieldParams, local.fields);
      outcome.encoded = store::encodeBrick(local.fields, brick, meta, job.level);
    });
  }

  if (job.coarser) {
    const Index3 coarseDims = job.coarser->info().dims;
    Index3 begin, count;
    const std::int64_t firstBricks[3] = {work.tile.firstBrick.x, work.tile.firstBrick.y,
                                         work.tile.firstBrick.z};
    const std::int64_t counts[3] = {work.tile.brickCount, 1, 1};
    for (int axis = 0; axis < 3; ++axis) {
      const auto [low, high] = ownedCoarseRange(firstBricks[axis], counts[axis], level.bricks[axis],
                                                stride, coarseDims[axis]);
      begin[axis] = low;
      count[axis] = high - low;
    }
    work.coarseBegin = begin;
    work.coarseCount = count;
    if (count.volume() > 0) {
      work.coarse.resize(static_cast<std::size_t>(count.volume()));
      downsampleBox(raw, level.dims, begin, count, work.coarse);
    }
  }
}

// Writes what the coarse row holds to the scratch file and empties it.
void flushCoarseRow(LevelJob& job) {
  CoarseRow& row = job.coarseRow;
  if (!job.coarser || row.xEnd <= row.xBegin) return;
  const Index3 count{row.xEnd - row.xBegin, row.count.y, row.count.z};
  if (row.xBegin == 0 && row.xEnd == row.count.x) {
    job.coarser->write(row.begin, row.count, row.values.data());
  } else {
    // A row cut short (a stop, or a run resumed within a row): the part filled, a row a write.
    for (std::int64_t z = 0; z < count.z; ++z)
      for (std::int64_t y = 0; y < count.y; ++y)
        job.coarser->write({row.xBegin, row.begin.y + y, row.begin.z + z}, {count.x, 1, 1},
                           row.values.data() + (z * count.y + y) * row.count.x + row.xBegin);
  }
  row.xBegin = row.xEnd = 0;
}

// Adds a tile's coarse voxels to the row (in tile order: the ordered stage calls it).
void addToCoarseRow(LevelJob& job, const TileWork& work) {
  if (!job.coarser || work.coarseCount.volume() <= 0) return;
  CoarseRow& row = job.coarseRow;
  const Index3 dims = job.coarser->info().dims;
  const bool sameRow = row.xEnd > row.xBegin && row.begin.y == work.coarseBegin.y &&
                       row.begin.z == work.coarseBegin.z && row.xEnd == work.coarseBegin.x;
  if (!sameRow) {
    flushCoarseRow(job);
    row.begin = {0, work.coarseBegin.y, work.coarseBegin.z};
    row.count = {dims.x, work.coarseCount.y, work.coarseCount.z};
    row.values.resize(static_cast<std::size_t>(row.count.volume()));
    row.xBegin = row.xEnd = work.coarseBegin.x;
  }
  const Index3 count = work.coarseCount;
  for (std::int64_t r = 0; r < count.y * count.z; ++r)
    std::copy_n(work.coarse.data() + r * count.x, count.x,
                row.values.data() + r * row.count.x + work.coarseBegin.x);
  row.xEnd = work.coarseBegin.x + count.x;
}

void writeTile(LevelJob& job, TileWork& work) {
  const store::LevelGeometry& level = job.meta->levels[static_cast<std::size_t>(job.level)];
  // Consecutive empty bricks of the tile become one run. Runs never span tiles, so the table
  // does not depend on when commits happen.
  std::optional<store::EmptyRun> run;
  auto flushRun = [&] {
    if (run) job.writer->appendEmptyRun(job.level, *run);
    run.reset();
  };
  for (std::size_t i = 0; i < work.bricks.size(); ++i) {
    const BrickOutcome& outcome = work.bricks[i];
    if (outcome.empty) {
      const Index3 brick{work.tile.firstBrick.x + static_cast<std::int64_t>(i),
                         work.tile.firstBrick.y, work.tile.firstBrick.z};
      if (run) {
        ++run->count;
        run->scalarMin = std::min(run->scalarMin, outcome.scalarMin);
        run->scalarMax = std::max(run->scalarMax, outcome.scalarMax);
      } else {
        run = store::EmptyRun{store::brickKey(brick, level.bricks), 1, outcome.scalarMin,
                              outcome.scalarMax};
      }
      ++job.report->bricksEmpty;
    } else {
      flushRun();
      job.writer->writeBrick(job.level, outcome.encoded);
      ++job.report->bricksStored;
      for (std::uint32_t bytes : outcome.encoded.record.bytes) job.report->storedBytes += bytes;
    }
  }
  flushRun();
  addToCoarseRow(job, work);
  job.tilesWritten = work.tile.index + 1;
  // A commit promises the coarse voxels of every tile before it, so it comes at the end of a
  // brick row, once the row's coarse voxels are written. Each commit flushes HDF5 twice, which
  // costs milliseconds: at most one a second bounds that cost, and a killed run redoes the
  // work since the last commit, about a second or one brick row, whichever is longer.
  const bool rowEnds = work.tile.firstBrick.x + work.tile.brickCount == level.bricks.x;
  if (rowEnds) flushCoarseRow(job);
  const auto now = std::chrono::steady_clock::now();
  if (rowEnds && now - job.lastCommit >= kCommitInterval) {
    job.writer->commit(job.level, job.tilesWritten);
    job.lastCommit = now;
  }
  if (job.findValueRange) {
    job.valueMin = std::min(job.valueMin, work.valueMin);
    job.valueMax = std::max(job.valueMax, work.valueMax);
  }
  const std::int64_t stride = job.meta->brickSize - 1;
  job.progress->advance(
      static_cast<std::uint64_t>(work.tile.brickCount * stride * stride * stride));
}

void runLevel(LevelJob& job) {
  const store::LevelGeometry& level = job.meta->levels[static_cast<std::size_t>(job.level)];
  const std::int64_t tiles = job.endTile;
  std::vector<TileWork> pool(kTokens);
  std::vector<BrickScratch> scratch(
      static_cast<std::size_t>(tbb::this_task_arena::max_concurrency()));
  std::int64_t nextTile = job.firstTile;
  bool stopped = false;
  tbb::parallel_pipeline(
      kTokens,
      tbb::make_filter<void, TileWork*>(
          tbb::filter_mode::serial_in_order,
          [&](tbb::flow_control& control) -> TileWork* {
            // Every tile that is read is committed, so counting reads stops after exactly
            // stopAfterTiles commits.
            const bool budgetSpent =
                job.stopAfterTiles >= 0 && *job.tilesStarted >= job.stopAfterTiles;
            if (nextTile >= tiles || job.progress->cancelled() || budgetSpent) {
              stopped = nextTile < tiles;
              control.stop();
              return nullptr;
            }
            TileWork& work = pool[static_cast<std::size_t>(nextTile % kTokens)];
            work.tile = tileAt(level, job.tileBricks, nextTile);
            readTile(job, work);
            ++nextTile;
            ++*job.tilesStarted;
            return &work;
          }) &
          tbb::make_filter<TileWork*, TileWork*>(tbb::filter_mode::parallel,
                                                 [&](TileWork* work) {
                                                   computeTile(job, *work, scratch);
                                                   return work;
                                                 }) &
          tbb::make_filter<TileWork*, void>(tbb::filter_mode::serial_in_order,
                                            [&](TileWork* work) { writeTile(job, *work); }));
  // Everything written is committed at the end of a level and on a clean stop.
  flushCoarseRow(job);
  job.writer->commit(job.level, job.tilesWritten);
  if (stopped) throw CancelledError(job.outputPath, kResumeHint);
}

// The values of the whole input, for the default transfer function and the recorded range.
// In a partitioned run each rank scans a share of the boxes, and every rank gets the merged
// histogram: the same counts as one process's.
ValueHistogram scanValues(VolumeSource& source, std::uint64_t budgetBytes, int threads,
                          Progress& progress, const std::string& outputPath, Ranks* ranks) {
  const Index3 dims = source.info().dims;
  // Boxes of whole rows, each thread's in half of its share of the budget (its reads' buffers
  // in the rest).
  const std::int64_t rowBytes = dims.x * 4;
  const std::int64_t rowsPerBox = std::clamp<std::int64_t>(
      static_cast<std::int64_t>(budgetBytes / (2 * static_cast<std::uint64_t>(threads))) /
          std::max<std::int64_t>(rowBytes, 1),
      1, dims.y);
  const std::int64_t boxesPerZ = (dims.y + rowsPerBox - 1) / rowsPerBox;
  const std::int64_t allBoxes = boxesPerZ * dims.z;
  const std::int64_t rankCount = ranks ? ranks->size() : 1, rank = ranks ? ranks->rank() : 0;
  const std::int64_t firstBox = allBoxes * rank / rankCount;
  const std::int64_t boxes = allBoxes * (rank + 1) / rankCount - firstBox;
  progress.beginStage("scan", static_cast<std::uint64_t>(dims.volume() * boxes /
                                                         std::max<std::int64_t>(allBoxes, 1)));
  struct Local {
    std::vector<float> buffer;
    ValueHistogram histogram;
  };
  auto scanBox = [&](std::int64_t box, Local& local) {
    if (progress.cancelled()) throw CancelledError(outputPath);
    box += firstBox;
    const std::int64_t z = box / boxesPerZ, y = box % boxesPerZ * rowsPerBox;
    const Index3 count{dims.x, std::min(rowsPerBox, dims.y - y), 1};
    local.buffer.resize(static_cast<std::size_t>(count.volume()));
    source.read({0, y, z}, count, local.buffer.data());
    local.histogram.add(local.buffer);
    progress.advance(static_cast<std::uint64_t>(count.volume()));
  };
  ValueHistogram histogram;
  if (source.threadSafe()) {
    tbb::enumerable_thread_specific<Local> locals;
    tbb::parallel_for(std::int64_t(0), boxes,
                      [&](std::int64_t box) { scanBox(box, locals.local()); });
    for (const Local& local : locals) histogram.merge(local.histogram);
  } else {
    Local local;
    for (std::int64_t box = 0; box < boxes; ++box) scanBox(box, local);
    histogram = std::move(local.histogram);
  }
  progress.endStage();
  if (rankCount > 1) {
    const std::vector<std::uint64_t> all = ranks->allGather(histogram.words());
    histogram = ValueHistogram();
    for (std::int64_t r = 0; r < rankCount; ++r)
      histogram.merge(ValueHistogram::fromWords(std::span(all).subspan(
          static_cast<std::size_t>(r * ValueHistogram::kWords), ValueHistogram::kWords)));
  }
  return histogram;
}

// The tile width, in bricks, of the interrupted run a resume would continue (from the
// parameters its partial store records), or 0 when there is none to read or it was made of
// another volume or brick size (the resume then refuses it, saying so).
std::int64_t interruptedTileBricks(const Paths& paths, Index3 dims, int brickSize) {
  for (const std::string& path : {paths.salvaged, paths.partial}) {
    std::error_code error;
    if (!std::filesystem::exists(path, error)) continue;
    try {
      const auto reader = store::StoreReader::openInterrupted(path);
      if (!(reader->metadata().source.dims == dims) || reader->metadata().brickSize != brickSize)
        return 0;
      const auto parameters = nlohmann::json::parse(reader->metadata().parameters);
      const auto width = parameters.find("tile_bricks");
      if (width != parameters.end() && width->is_number_integer())
        return std::max<std::int64_t>(0, width->get<std::int64_t>());
    } catch (const std::exception&) {
      // Unreadable: the resume itself says so, and starts over.
    }
    return 0;
  }
  return 0;
}

// Floats as unsigned integers in the same order (for a minimum over ranks), and back.
std::uint64_t orderedBits(float value) {
  std::uint32_t bits;
  std::memcpy(&bits, &value, sizeof bits);
  return (bits & 0x80000000u) ? ~bits : bits | 0x80000000u;
}
float floatOfBits(std::uint64_t ordered) {
  auto bits = static_cast<std::uint32_t>(ordered);
  bits = (bits & 0x80000000u) ? bits & 0x7fffffffu : ~bits;
  float value;
  std::memcpy(&value, &bits, sizeof value);
  return value;
}

std::vector<std::uint64_t> gathered(Ranks& ranks, std::uint64_t value) {
  return ranks.allGather(std::span(&value, 1));
}
std::uint64_t maxOverRanks(Ranks& ranks, std::uint64_t value) {
  const auto all = gathered(ranks, value);
  return *std::max_element(all.begin(), all.end());
}
std::uint64_t minOverRanks(Ranks& ranks, std::uint64_t value) {
  const auto all = gathered(ranks, value);
  return *std::min_element(all.begin(), all.end());
}

void removeQuietly(const std::string& path) {
  std::error_code ignored;
  std::filesystem::remove(path, ignored);
}

// The partial store a run writes into: a fresh one, or with --resume a fresh one that the
// committed work of the interrupted run's is first copied into; `done` says how far each level
// got then.
std::unique_ptr<store::StoreWriter> openWriter(const Paths& paths, const store::StoreMetadata& meta,
                                               bool resume, Progress& progress,
                                               std::vector<store::LevelProgress>& done) {
  done.assign(meta.levels.size(), store::LevelProgress{});
  bool salvage =
      resume && (std::filesystem::exists(paths.partial) || std::filesystem::exists(paths.salvaged));
  if (resume && !salvage)
    progress.note("nothing to resume for " + paths.output + "; starting from the beginning");
  // Issue 13: killed within moments of starting, a run leaves a partial store that HDF5
  // cannot open (48 bytes of superblock, nothing committed). There is nothing in it to
  // salvage, so the run starts over, saying so, instead of failing on every --resume.
  if (salvage) {
    const std::string& interrupted =
        std::filesystem::exists(paths.salvaged) ? paths.salvaged : paths.partial;
    try {
      store::StoreReader::openInterrupted(interrupted);
    } catch (const InputError& error) {
      progress.note("the interrupted run's partial store cannot be read (" + error.problem() +
                    "), so nothing can be salvaged; starting from the beginning");
      salvage = false;
    }
  }
  if (salvage) {
    // The interrupted file is read, never written: its committed bricks are copied into a
    // fresh partial store. A crash during the copy leaves .partial.old for the next try.
    if (!std::filesystem::exists(paths.salvaged))
      std::filesystem::rename(paths.partial, paths.salvaged);
    removeQuietly(paths.partial);
    auto writer = store::StoreWriter::create(paths.partial, meta);
    done = writer->salvage(paths.salvaged);
    removeQuietly(paths.salvaged);
    return writer;
  }
  if (!resume &&
      (std::filesystem::exists(paths.partial) || std::filesystem::exists(paths.salvaged)))
    progress.note("replacing the partial store of an interrupted run ({force})");
  removeQuietly(paths.partial);
  removeQuietly(paths.salvaged);
  return store::StoreWriter::create(paths.partial, meta);
}

// Rank 0 of a partitioned run, once every partition is complete: the level's index rows and
// empty runs copied from the partitions into the store, partition after partition (so in key
// order), unless an interrupted run's store has them already (`merged`); returns the partitions
// with their index checksums, which tie them to the store.
std::vector<store::Partition> mergePartitions(store::StoreWriter& writer,
                                              std::vector<store::Partition> partitions,
                                              const std::vector<std::string>& files, int level,
                                              std::int64_t tiles, bool merged) {
  for (std::size_t p = 0; p < partitions.size(); ++p) {
    const auto part = store::StoreReader::openInterrupted(files[p]);
    partitions[p].indexCrc32 =
        part->metadata().indexCrc32[static_cast<std::size_t>(level)].value_or(0);
    if (merged) continue;
    // Checked, so that a partition of a run split another way can never enter the store.
    auto outside = [&](std::uint64_t first, std::uint64_t end) {
      if (first < partitions[p].firstKey || end > partitions[p].endKey)
        throw InputError("the partition holds bricks outside its keys " +
                             std::to_string(partitions[p].firstKey) + " .. " +
                             std::to_string(partitions[p].endKey - 1),
                         files[p], "run again with {force}");
    };
    const std::int64_t rows = part->indexRows(level);
    constexpr std::int64_t kBatch = 4096;
    for (std::int64_t row = 0; row < rows; row += kBatch)
      for (const store::BrickRecord& record :
           part->readIndex(level, row, std::min(kBatch, rows - row))) {
        outside(record.key, record.key + 1);
        writer.appendBrickRecord(level, record);
      }
    for (const store::EmptyRun& run : part->readEmptyRuns(level)) {
      outside(run.firstKey, run.firstKey + run.count);
      writer.appendEmptyRun(level, run);
    }
  }
  if (!merged) writer.commit(level, tiles);
  return partitions;
}

// The partitions, from number `first` on, of a partitioned store that --force replaced with one
// of fewer partitions (or none), once the new store is in place: files of the store's name and
// ".part-<p>" that are such partitions, and nothing else, are removed.
void removeStalePartitions(const std::string& output, int first) {
  for (int p = first;; ++p) {
    const std::string file = partitionName(output, p);
    std::error_code error;
    if (!std::filesystem::is_regular_file(file, error)) return;
    try {
      if (store::StoreReader::openInterrupted(file)->metadata().partitionIndex != p) return;
    } catch (const InputError&) {
      return;
    }
    removeQuietly(file);
  }
}

// Fails early, with the output's name, when the output cannot be written.
void checkOutput(const PreprocessOptions& options, const Paths& paths) {
  namespace fs = std::filesystem;
  std::error_code error;
  if (fs::is_directory(paths.output, error))
    throw OutputError("the output is a folder", paths.output, "give a file name for the store");
  if (paths.output.empty()) throw OutputError("the output name is empty", "", "give a file name");
  if (fs::exists(paths.output, error)) {
    if (!options.force)
      throw OutputError("the store already exists", paths.output,
                        "pass {force} to replace it, or choose another name");
    // Issue 13: --force replaces a store, never another file (a text file, a device node).
    if (!fs::is_regular_file(paths.output, error))
      throw OutputError("is not a regular file; {force} replaces only a kinvis store", paths.output,
                        "choose another name");
    try {
      store::StoreReader::openInterrupted(paths.output);
    } catch (const InputError&) {
      throw OutputError("is not a kinvis store; {force} replaces only a store", paths.output,
                        "choose another name, or remove the file yourself");
    }
  }
  // The committed work of an interrupted run is never thrown away unasked.
  if (!options.resume && !options.force &&
      (fs::exists(paths.partial, error) || fs::exists(paths.salvaged, error)))
    throw OutputError("an interrupted run left a partial store", paths.partial,
                      "pass {resume} to continue it, or {force} to start over");
  fs::path folder = fs::path(paths.output).parent_path();
  if (folder.empty()) folder = ".";
  if (!fs::is_directory(folder, error))
    throw OutputError("the output folder does not exist", paths.output);
  if (::access(folder.c_str(), W_OK) != 0)
    throw OutputError("the output folder is not writable", paths.output);
}

}  // namespace

PipelineBytes pipelineBytes(int brickSize, std::int64_t levelWidth) {
  const std::uint64_t b = static_cast<std::uint64_t>(brickSize);
  const std::uint64_t stride = b - 1;
  const std::uint64_t side = b + 2 * kHalo;
  const std::uint64_t coarseSide = b / 2 + 1;
  PipelineBytes bytes;
  // A tile's voxels with their halo, its encoded bricks (at most 18 bytes a sample: Blosc
  // grows no buffer by more than its header) and its share of the next level, per brick of
  // its width; the region's two ends of halo and the coarse share's rounding once a tile.
  bytes.perTileBrick =
      side * side * stride * 4 + b * b * b * 18 + coarseSide * coarseSide * stride / 2 * 4;
  bytes.perTile = side * side * (1 + 2 * kHalo) * 4 + coarseSide * coarseSide * 2 * 4;
  // A worker computes one brick at a time in a box with its halo: raw, smoothed, the
  // smoothing's scratch and nine derivatives; then a BrickFields (40 bytes a sample) and the
  // encoder's buffers (about 10). Any thread may read a tile, through a raw file's buffer, a
  // reoriented file's (NIfTI's axes turned to the world's) and a scratch file's (256 KiB).
  bytes.perThread = 12 * side * side * side * 4 + 50 * b * b * b + kRawReadBufferBytes +
                    kOrientBufferBytes + (std::uint64_t(256) << 10);
  // The coarse row the ordered stage gathers, as wide as the level.
  bytes.fixed = coarseSide * coarseSide * (static_cast<std::uint64_t>(levelWidth) / 2 + 1) * 4;
  return bytes;
}

PipelinePlan planPipeline(int brickSize, std::int64_t levelWidth, std::int64_t bricksAlongX,
                          std::uint64_t budget, int threads, std::int64_t tileBricks) {
  const PipelineBytes bytes = pipelineBytes(brickSize, levelWidth);
  const std::int64_t narrowest = tileBricks > 0 ? tileBricks : 1;
  const std::uint64_t oneWorker = bytes.total(narrowest, kTokens, 1);
  PipelinePlan plan;
  if (oneWorker > budget) return plan;  // not even one worker on the narrowest tiles
  plan.threads = static_cast<int>(std::clamp<std::uint64_t>(
      (budget - oneWorker) / bytes.perThread + 1, 1, static_cast<std::uint64_t>(threads)));
  if (tileBricks > 0) {
    plan.tileBricks = tileBricks;
    plan.bytes = bytes.total(tileBricks, kTokens, plan.threads);
    return plan;
  }
  const std::uint64_t withThreads = bytes.total(1, kTokens, plan.threads);
  const std::uint64_t widest =
      std::clamp<std::uint64_t>((budget - withThreads) / (kTokens * bytes.perTileBrick) + 1, 1,
                                static_cast<std::uint64_t>(bricksAlongX));
  // As many tiles a row as the widest that fits needs, and all of them about as wide.
  const std::int64_t tilesPerRow =
      (bricksAlongX + static_cast<std::int64_t>(widest) - 1) / static_cast<std::int64_t>(widest);
  plan.tileBricks = (bricksAlongX + tilesPerRow - 1) / tilesPerRow;
  plan.bytes = bytes.total(plan.tileBricks, kTokens, plan.threads);
  return plan;
}

PreprocessReport preprocessVolume(VolumeSource& source, const PreprocessOptions& options,
                                  Progress& progress) {
  const auto start = std::chrono::steady_clock::now();
  const VolumeInfo& info = source.info();
  const std::uint64_t voxels = validateVolumeInfo(info, info.description);
  if (options.brickSize < 8 || options.brickSize > 256)
    throw UsageError("{brick_size} must be between 8 and 256");
  const Paths paths = pathsFor(options.outputPath, options.tempDir);
  checkOutput(options, paths);
  // Issue 17: run as several processes, each writes level 0's bricks of a range of brick rows
  // into a partition file of its own; rank 0 then writes the store itself (the master file:
  // the tables of every level, the coarse levels' bricks) and renames everything into place.
  Ranks* const ranks = options.ranks && options.ranks->size() > 1 ? options.ranks : nullptr;
  const int rank = ranks ? ranks->rank() : 0;
  const int rankCount = ranks ? ranks->size() : 1;
  std::optional<Paths> partPaths;
  if (ranks) {
    partPaths = pathsFor(partitionName(options.outputPath, rank), options.tempDir);
    // A run stopped between moving its partitions into place and moving the store: without a
    // store of that name, --resume takes such a partition back as its partial one.
    std::error_code error;
    if (options.resume && !std::filesystem::exists(paths.output, error) &&
        std::filesystem::exists(partPaths->output, error) &&
        !std::filesystem::exists(partPaths->partial, error))
      std::filesystem::rename(partPaths->output, partPaths->partial, error);
    checkOutput(options, *partPaths);
  }
  // Issue 13: say before the work, not when the disk fills, that the store may not fit. A
  // store's size depends on how much of the volume is opaque (its bricks of air are not
  // stored), so this warns instead of refusing; a full disk still stops the run cleanly.
  {
    std::error_code error;
    const std::filesystem::path folder =
        std::filesystem::absolute(options.outputPath, error).parent_path();
    const auto space = std::filesystem::space(folder, error);
    const std::uint64_t inputBytes = voxels * scalarTypeSize(info.type);
    if (!error && space.available < inputBytes)
      progress.note("warning: " + folder.string() + " has " +
                    formatBytes(static_cast<double>(space.available)) +
                    " free, less than the volume itself (" +
                    formatBytes(static_cast<double>(inputBytes)) +
                    "); a store of a mostly opaque volume is larger than its input");
  }

  // The tile width and the workers: the widest tiles that fit the memory budget with every
  // worker TBB allows (--threads included), or fewer workers where even tiles one brick wide
  // do not fit with all of them.
  const int threads = static_cast<int>(std::min<std::size_t>(
      static_cast<std::size_t>(tbb::this_task_arena::max_concurrency()),
      tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism)));
  const auto levels = store::levelPyramid(info, options.brickSize);
  const std::uint64_t budget =
      static_cast<std::uint64_t>(double(options.memoryLimit) * kBudgetShare);
  // A resumed run cuts its tiles as the interrupted one did: its progress counts them.
  std::int64_t resumedTileBricks =
      options.resume
          ? interruptedTileBricks(partPaths ? *partPaths : paths, info.dims, options.brickSize)
          : 0;
  if (ranks && rank == 0 && options.resume)
    resumedTileBricks =
        std::max(resumedTileBricks, interruptedTileBricks(paths, info.dims, options.brickSize));
  if (ranks) resumedTileBricks = static_cast<std::int64_t>(maxOverRanks(*ranks, resumedTileBricks));
  PipelinePlan plan = planPipeline(options.brickSize, levels[0].dims.x, levels[0].bricks.x, budget,
                                   threads, resumedTileBricks);
  // Every rank cuts the same tiles (they are in the store's parameters): the narrowest any
  // rank's memory and threads allow.
  if (ranks) {
    const auto narrowest = static_cast<std::int64_t>(
        minOverRanks(*ranks, plan.threads > 0 ? static_cast<std::uint64_t>(plan.tileBricks)
                                              : std::numeric_limits<std::uint64_t>::max()));
    if (plan.threads > 0 && narrowest < plan.tileBricks)
      plan = planPipeline(options.brickSize, levels[0].dims.x, levels[0].bricks.x, budget, threads,
                          narrowest);
  }
  if (plan.threads == 0) {
    const std::int64_t narrowest = std::max<std::int64_t>(resumedTileBricks, 1);
    const double needed =
        double(pipelineBytes(options.brickSize, levels[0].dims.x).total(narrowest, kTokens, 1)) /
        kBudgetShare;
    if (resumedTileBricks > 0)
      throw ResourceError("{memory_limit} " + formatBytes(double(options.memoryLimit)) +
                              " is too small to resume a run that cut tiles of " +
                              std::to_string(resumedTileBricks) + " bricks",
                          paths.partial, "allow at least " + formatBytes(needed) + " to resume it");
    throw ResourceError("{memory_limit} " + formatBytes(double(options.memoryLimit)) +
                            " is too small for {brick_size} " + std::to_string(options.brickSize),
                        info.description, "allow at least " + formatBytes(needed));
  }
  if (plan.threads < threads)
    progress.note("{memory_limit} " + formatBytes(double(options.memoryLimit)) +
                  " leaves room for " + std::to_string(plan.threads) + " of " +
                  std::to_string(threads) + " threads; a larger limit uses them all");
  const std::int64_t tileBricks = plan.tileBricks;
  // Ranks take whole brick rows of level 0: rank r the rows [R r / N, R (r + 1) / N).
  const std::int64_t brickRows = levels[0].bricks.y * levels[0].bricks.z;
  if (brickRows < rankCount)
    throw UsageError("level 0 has " + std::to_string(brickRows) + " brick rows, fewer than the " +
                         std::to_string(rankCount) + " processes started",
                     "start at most " + std::to_string(brickRows) +
                         " (each takes whole rows of bricks), or use a smaller {brick_size}");
  const std::int64_t tilesPerRow = tileCount(levels[0], tileBricks) / brickRows;
  const std::int64_t rankFirstTile = brickRows * rank / rankCount * tilesPerRow;
  const std::int64_t rankEndTile = brickRows * (rank + 1) / rankCount * tilesPerRow;
  // Every parallel stage runs in an arena of the plan's workers.
  tbb::task_arena arena(plan.threads);

  store::StoreMetadata meta;
  meta.source = info;
  meta.scalarType = store::storedScalarType(info.type);
  meta.brickSize = options.brickSize;
  meta.levels = levels;
  meta.compression = options.compression;
  meta.kinvisVersion = KINVIS_VERSION_STRING;

  // The value range sets the gradient threshold; the values' histogram, the default transfer
  // function.
  double valueMin = 0, valueMax = 1;
  bool rangeKnown = false;
  std::optional<TransferFunction> chosen = options.transfer;
  if (!chosen) {
    // Every rank cuts the scan's boxes the same way (their size depends on the threads).
    const int scanThreads =
        ranks ? static_cast<int>(minOverRanks(*ranks, static_cast<std::uint64_t>(plan.threads)))
              : plan.threads;
    const ValueHistogram histogram = arena.execute([&] {
      return scanValues(source, budget, scanThreads, progress, options.outputPath, ranks);
    });
    valueMin = histogram.min();
    valueMax = histogram.max();
    const DefaultTransfer automatic = TransferFunction::defaultForHistogram(histogram);
    chosen = automatic.function;
    progress.note("transfer function (default, from the histogram): " + automatic.explanation +
                  "; --tf FILE chooses another, and `kinvis info` shows the histogram");
    rangeKnown = true;
  }
  if (options.valueRange) {
    std::tie(valueMin, valueMax) = *options.valueRange;
    rangeKnown = true;
  }
  const TransferFunction& transfer = *chosen;
  if (!rangeKnown) {
    valueMin = transfer.opacity.front().value;
    valueMax = transfer.opacity.back().value;
  }
  meta.valueMin = valueMin;
  meta.valueMax = valueMax;
  meta.transferFunction = transfer.toJson();
  // A float scalar is kept to within a 65535th of its brick's range (STORE.md), at most the
  // data's, so the derived fields are kept for values that far beyond what is visible too.
  const OpacityLookup opacityLookup(transfer, meta.scalarType, (valueMax - valueMin) / 65535);
  nlohmann::json parameters = nlohmann::json::parse(options.fields.toJson());
  parameters["downsample"] = "cubic B-spline [1 3 3 1]/8 per axis, coarse voxel j at fine 2j+1/2";
  parameters["tile_bricks"] = tileBricks;
  parameters["gradient_threshold_range"] = valueMax - valueMin;
  meta.parameters = parameters.dump();

  PreprocessReport report;
  report.levels = static_cast<int>(levels.size());
  report.voxels = voxels;
  report.bricksPerTile = static_cast<int>(tileBricks);
  report.threads = plan.threads;
  report.modelledBytes = plan.bytes;

  // The store's writer (in a partitioned run the master file's, rank 0's alone) and, in a
  // partitioned run, this rank's partition's.
  std::vector<store::LevelProgress> done(levels.size()), partDone(levels.size());
  std::unique_ptr<store::StoreWriter> writer, partWriter;
  std::vector<store::Partition> partitions;
  std::vector<std::string> partitionPartials;
  for (int r = 0; ranks && r < rankCount; ++r) {
    const auto bricksX = static_cast<std::uint64_t>(levels[0].bricks.x);
    partitions.push_back(
        {std::filesystem::path(partitionName(options.outputPath, r)).filename().string(), 0,
         static_cast<std::uint64_t>(brickRows * r / rankCount) * bricksX,
         static_cast<std::uint64_t>(brickRows * (r + 1) / rankCount) * bricksX, 0});
    partitionPartials.push_back(
        pathsFor(partitionName(options.outputPath, r), options.tempDir).partial);
  }
  if (rank == 0) {
    store::StoreMetadata storeMeta = meta;
    if (ranks) {
      storeMeta.formatVersion = store::kPartitionedFormatVersion;
      storeMeta.partitions = partitions;  // their checksums are known once they are complete
    }
    writer = openWriter(paths, storeMeta, options.resume, progress, done);
    for (const auto& level : done) report.tilesResumed += level.tilesDone;
  }
  if (ranks) {
    store::StoreMetadata partMeta = meta;
    partMeta.formatVersion = store::kPartitionedFormatVersion;
    partMeta.partitionIndex = rank;
    partMeta.partitionKeys = {partitions[static_cast<std::size_t>(rank)].firstKey,
                              partitions[static_cast<std::size_t>(rank)].endKey};
    partWriter = openWriter(*partPaths, partMeta, options.resume, progress, partDone);
    // The merged level 0 in the store counts its tiles again: only the partition's count.
    if (rank == 0) report.tilesResumed -= done[0].tilesDone;
    report.tilesResumed += std::max<std::int64_t>(0, partDone[0].tilesDone - rankFirstTile);
    // Every rank's, for rank 0 to report.
    std::int64_t resumed = 0;
    for (std::uint64_t tiles : gathered(*ranks, static_cast<std::uint64_t>(report.tilesResumed)))
      resumed += static_cast<std::int64_t>(tiles);
    report.tilesResumed = resumed;
  }
  if (report.tilesResumed > 0)
    progress.note("resuming: " + std::to_string(report.tilesResumed) +
                  " committed tiles recovered");

  std::int64_t tilesStarted = 0;
  float levelZeroMin = std::numeric_limits<float>::infinity(), levelZeroMax = -levelZeroMin;
  bool levelZeroSeen = false;
  // The value range the store records: without a scan, the one the data showed (resumed runs
  // keep the transfer function's, since part of level 0 was not seen again).
  auto recordedRange = [&]() -> std::pair<double, double> {
    if (!options.valueRange && options.transfer && levelZeroSeen)
      return {levelZeroMin, levelZeroMax};
    return {valueMin, valueMax};
  };
  auto levelInfo = [&](std::size_t l) {
    VolumeInfo scratchInfo;
    scratchInfo.dims = levels[l].dims;
    scratchInfo.spacing = levels[l].spacing;
    scratchInfo.origin = levels[l].origin;
    scratchInfo.description = "level " + std::to_string(l);
    return scratchInfo;
  };
  try {
    std::unique_ptr<ScratchVolume> input;
    for (std::size_t l = 0; l < levels.size(); ++l) {
      const int level = static_cast<int>(l);
      const std::int64_t tiles = tileCount(levels[l], tileBricks);
      // A partitioned run splits level 0 between its ranks; rank 0 does the coarser levels.
      const bool split = ranks && l == 0;
      const std::int64_t firstTile =
          split ? std::max(rankFirstTile, partDone[0].tilesDone) : done[l].tilesDone;
      const std::int64_t endTile = split ? rankEndTile : tiles;
      const bool levelDone = firstTile >= endTile;
      const bool hasCoarser = l + 1 < levels.size();
      std::unique_ptr<ScratchVolume> coarser;
      if (split) {
        // Every rank writes its share of level 1's scratch file, which rank 0 creates (or, when
        // any rank resumes, reopens) first.
        const auto started = maxOverRanks(*ranks, firstTile > rankFirstTile ? 1 : 0) > 0;
        const auto allDone = minOverRanks(*ranks, levelDone ? 1 : 0) > 0;
        if (hasCoarser && rank == 0 &&
            (!allDone || done[1].tilesDone < tileCount(levels[1], tileBricks)))
          coarser = std::make_unique<ScratchVolume>(paths.scratch(1), levelInfo(1), started);
        ranks->barrier();
        if (hasCoarser && rank != 0 && !levelDone)
          coarser = std::make_unique<ScratchVolume>(paths.scratch(1), levelInfo(1), true);
      } else if (!levelDone && hasCoarser) {
        coarser = std::make_unique<ScratchVolume>(paths.scratch(level + 1), levelInfo(l + 1),
                                                  done[l].tilesDone > 0);
      }
      if (!levelDone) {
        if (l > 0 && !input)
          input = std::make_unique<ScratchVolume>(paths.scratch(level), levelInfo(l), true);
        LevelJob job;
        job.level = level;
        job.meta = &meta;
        job.opacity = &opacityLookup;
        job.fieldParams = &options.fields;
        job.valueRange = valueMax - valueMin;
        job.tileBricks = tileBricks;
        job.input = l == 0 ? &source : input.get();
        job.coarser = coarser.get();
        job.writer = split ? partWriter.get() : writer.get();
        job.progress = &progress;
        job.outputPath = options.outputPath;
        job.firstTile = firstTile;
        job.endTile = endTile;
        job.stopAfterTiles =
            options.stopRank < 0 || options.stopRank == rank ? options.stopAfterTiles : -1;
        job.tilesWritten = firstTile;
        job.tilesStarted = &tilesStarted;
        job.report = &report;
        job.findValueRange = l == 0 && !options.valueRange && options.transfer;
        const std::uint64_t stride = static_cast<std::uint64_t>(options.brickSize - 1);
        progress.beginStage("level " + std::to_string(l),
                            static_cast<std::uint64_t>(endTile - firstTile) *
                                static_cast<std::uint64_t>(tileBricks) * stride * stride * stride);
        arena.execute([&] { runLevel(job); });
        progress.endStage();
        if (l == 0) {
          levelZeroMin = job.valueMin;
          levelZeroMax = job.valueMax;
          levelZeroSeen = (split ? partDone[0].tilesDone : done[0].tilesDone) == 0;
        }
      }
      if (split) {
        // Every rank's share of level 0 is in: the values the ranks saw, the partitions
        // completed, and rank 0 alone goes on.
        levelZeroSeen = minOverRanks(*ranks, levelZeroSeen ? 1 : 0) > 0;
        levelZeroMin = floatOfBits(minOverRanks(*ranks, orderedBits(levelZeroMin)));
        levelZeroMax = floatOfBits(maxOverRanks(*ranks, orderedBits(levelZeroMax)));
        const auto [low, high] = recordedRange();
        partWriter->finish(low, high);
        partWriter.reset();
        // The scratch file's writes reach rank 0 through the file system: every other rank
        // closes it before the barrier and rank 0 opens it again after (close-to-open, as NFS
        // keeps it).
        if (rank != 0) coarser.reset();
        ranks->barrier();
        if (rank == 0 && coarser) {
          coarser.reset();
          coarser = std::make_unique<ScratchVolume>(paths.scratch(1), levelInfo(1), true);
        }
        if (rank != 0) {
          report.seconds =
              std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
          report.peakRssBytes = peakRssBytes();
          return report;
        }
        partitions = mergePartitions(*writer, partitions, partitionPartials, 0, tiles,
                                     done[0].tilesDone >= tiles);
        writer->recordPartitions(partitions);
      }
      if (input) input->discard();
      input = std::move(coarser);
    }
  } catch (const CancelledError&) {
    writer.reset();
    partWriter.reset();
    progress.abandonStage();
    // What a resume reuses stays, and the user is told what it is.
    std::string kept = rank == 0 ? paths.partial : std::string();
    if (partPaths) kept += (kept.empty() ? "" : ", ") + partPaths->partial;
    std::uint64_t scratchBytes = 0;
    for (std::size_t l = 1; l < levels.size() && rank == 0; ++l) {
      std::error_code error;
      const std::string scratch = paths.scratch(static_cast<int>(l));
      if (!std::filesystem::exists(scratch, error)) continue;
      kept += ", " + scratch;
      scratchBytes += std::filesystem::file_size(scratch, error);
    }
    progress.note("kept for {resume}: " + kept +
                  (scratchBytes > 0 ? " (scratch " + formatBytes(double(scratchBytes)) +
                                          "; a completed run removes it)"
                                    : ""));
    throw;
  } catch (...) {
    writer.reset();
    partWriter.reset();
    progress.abandonStage();
    // A partitioned run's files are shared by its ranks, which another rank's failure stops
    // at any point: they stay, for --resume (which checks them) or --force.
    if (!ranks) {
      removeQuietly(paths.partial);
      for (std::size_t l = 1; l < levels.size(); ++l)
        removeQuietly(paths.scratch(static_cast<int>(l)));
    }
    throw;
  }

  const auto [recordedMin, recordedMax] = recordedRange();
  writer->finish(recordedMin, recordedMax);
  writer.reset();
  // The partitions first, so that a store under its final name always has its partitions.
  for (std::size_t p = 0; p < partitions.size(); ++p) {
    const std::string file = partitionName(options.outputPath, static_cast<int>(p));
    std::error_code error;
    std::filesystem::rename(partitionPartials[p], file, error);
    if (error)
      throw OutputError("cannot move a finished partition into place: " + error.message(), file);
  }
  std::error_code error;
  std::filesystem::rename(paths.partial, paths.output, error);
  if (error)
    throw OutputError("cannot move the finished store into place: " + error.message(),
                      paths.output);
  if (options.force) removeStalePartitions(options.outputPath, rankCount > 1 ? rankCount : 0);
  if (report.tilesResumed > 0 || ranks) {
    // Count what the store holds, salvaged bricks and other ranks' included, not only this
    // run's.
    const auto reader = store::StoreReader::open(paths.output);
    const store::StoreSummary summary = store::summarizeStore(*reader, paths.output);
    report.bricksStored = report.bricksEmpty = 0;
    for (const auto& level : summary.levels) {
      report.bricksStored += level.bricksStored;
      report.bricksEmpty += level.bricksEmpty;
    }
    report.storedBytes = summary.storedBytes;
  }
  // A transfer function that makes nothing opaque gives a store with no surface at all.
  if (report.bricksStored == 0) {
    char range[96];
    std::snprintf(range, sizeof range, "[%g, %g]", recordedMin, recordedMax);
    progress.note("warning: the transfer function makes no voxel opaque in the data's range " +
                  std::string(range) + ": " + paths.output +
                  " has no surface for particles (give opacity to values in that range)");
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  report.peakRssBytes = peakRssBytes();
  return report;
}

}  // namespace kinvis
