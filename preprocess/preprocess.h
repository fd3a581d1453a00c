// Volume -> store: the out-of-core pipeline behind `kinvis preprocess`.
//
// The volume is processed one tile at a time (one brick row in z and y, as many bricks along x
// as the memory limit allows) through a three-stage TBB pipeline: read the tile's voxels with
// a halo (serial, so I/O overlaps compute), compute and encode the bricks and the tile's share
// of the next coarser level (parallel), write and commit (serial, in order). Each level's
// downsampled scalar goes to a scratch file that feeds the next level's pass.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>

#include "base/progress.h"
#include "formats/store.h"
#include "formats/transfer_function.h"
#include "formats/volume.h"
#include "preprocess/fields.h"

namespace kinvis {

class Ranks;

struct PreprocessOptions {
  std::string outputPath;
  bool force = false;   // replace an existing store
  bool resume = false;  // continue an interrupted run with the same options
  int brickSize = 32;
  std::uint64_t memoryLimit = std::uint64_t(2) << 30;
  std::optional<TransferFunction> transfer;             // --tf; default over the data range
  std::optional<std::pair<double, double>> valueRange;  // --range; skips the range scan
  FieldParams fields;
  store::Compression compression;
  // Where scratch files go; empty means beside the output.
  std::string tempDir;
  // For tests of interruption: stop (as if killed) after this many committed tiles; in a
  // partitioned run only rank `stopRank` does, or every rank when it is negative.
  std::int64_t stopAfterTiles = -1;
  int stopRank = -1;
  // The processes the run is split across (`mpirun`; preprocess/ranks.h), or null for one.
  Ranks* ranks = nullptr;
};

struct PreprocessReport {
  int levels = 0;
  std::int64_t bricksStored = 0, bricksEmpty = 0;
  std::uint64_t storedBytes = 0;
  std::uint64_t voxels = 0;  // of level 0
  double seconds = 0;
  std::int64_t tilesResumed = 0;
  int bricksPerTile = 0;
  int threads = 0;                  // the workers the memory limit left room for
  std::uint64_t modelledBytes = 0;  // what the memory model says the pipeline holds at most
  std::uint64_t peakRssBytes = 0;
};

// The memory model behind --memory-limit: what the pipeline holds at once, for tiles in flight
// (`tokens` of them), workers and the level (`levelWidth` voxels wide).
struct PipelineBytes {
  std::uint64_t perTileBrick = 0, perTile = 0, perThread = 0, fixed = 0;
  std::uint64_t total(std::int64_t tileBricks, int tokens, int threads) const {
    return static_cast<std::uint64_t>(tokens) *
               (perTile + static_cast<std::uint64_t>(tileBricks) * perTileBrick) +
           static_cast<std::uint64_t>(threads) * perThread + fixed;
  }
};
PipelineBytes pipelineBytes(int brickSize, std::int64_t levelWidth);

// The tile width and worker count for a budget: the widest tiles (up to `bricksAlongX`) that
// fit with `threads` workers, split evenly along a row, or tiles of `tileBricks` when it is
// positive (a resumed run's); fewer workers when the narrowest tiles do not fit with all of
// them; threads 0 when they do not fit with one.
struct PipelinePlan {
  int threads = 0;
  std::int64_t tileBricks = 0;
  std::uint64_t bytes = 0;  // the model's total for the plan
};
PipelinePlan planPipeline(int brickSize, std::int64_t levelWidth, std::int64_t bricksAlongX,
                          std::uint64_t budget, int threads, std::int64_t tileBricks = 0);

PreprocessReport preprocessVolume(VolumeSource& source, const PreprocessOptions& options,
                                  Progress& progress);

}  // namespace kinvis
