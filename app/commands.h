// The subcommands of `kinvis`, free of CLI11: main.cpp parses the command line into these
// structs and calls the run functions, which return the process exit code.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "base/progress.h"
#include "formats/open_volume.h"
#include "preprocess/preprocess.h"
#include "preprocess/procedural.h"

namespace kinvis::app {

struct PreprocessCommand {
  VolumeRequest volume;
  // Set by --generate: a procedural volume instead of volume.input.
  std::optional<ProceduralParams> generated;
  PreprocessOptions options;
  std::string transferFunctionPath;
  ProgressStyle progressStyle = ProgressStyle::kAuto;
  bool json = false;
};
int runPreprocess(PreprocessCommand& command);

struct InfoCommand {
  std::string store;
  bool json = false;
  bool verify = false;
  ProgressStyle progressStyle = ProgressStyle::kAuto;
};
int runInfo(const InfoCommand& command);

struct GenerateCommand {
  ProceduralParams params;
  std::string output;  // "-" is standard output
  bool force = false;
  ProgressStyle progressStyle = ProgressStyle::kAuto;
};
int runGenerate(const GenerateCommand& command);

struct RenderCommand {
  std::string input;   // a mesh file or a kinvis store; empty renders the built-in distorted ball
  std::string output;  // a folder of PNG frames, or a .mp4 / .webm movie
  std::string preset;  // a built-in preset name or a JSON file; empty keeps the defaults
  // Settings from the command line, by key ("curvature.s"), applied after the preset in order.
  std::vector<std::pair<std::string, std::string>> settings;
  bool force = false;
  ProgressStyle progressStyle = ProgressStyle::kAuto;
  // Stores only: the brick cache's budget, a JSON-lines file of per-frame brick statistics,
  // and whether each step waits for the bricks it asks for (the same frames on every run).
  std::uint64_t cacheBudget = std::uint64_t{1} << 30;
  std::string statsPath;
  bool reproducible = false;
};
int runRender(const RenderCommand& command);

struct BenchCommand {
  std::string store;
  int particles = 100000;
  int frames = 60;        // measured
  int warmupFrames = 60;  // simulated and drawn first, not measured
  int width = 640, height = 360;
  int level = -1;  // volume.level: -1 is the automatic choice
  std::uint64_t cacheBudget = std::uint64_t{1} << 30;
  bool json = false;
  ProgressStyle progressStyle = ProgressStyle::kAuto;
};
int runBench(const BenchCommand& command);

// After a frame in which the cache evicted bricks, hands the heap's free memory back to the
// system (malloc_trim). Bricks are six arrays of 128-384 KiB that come and go by the thousand;
// glibc serves them from a heap whose freed holes it keeps, which would let the RSS grow past
// the cache budget while bricks are being replaced. A fixed mmap threshold would avoid that
// too, but makes llvmpipe's per-frame allocations fault their pages in every frame.
void releaseEvictedMemory(std::uint64_t evictionsNow, std::uint64_t& evictionsAtLastRelease);

// "2G", "512M", "64MiB", "1048576" -> bytes; throws UsageError naming `option`.
std::uint64_t parseByteSize(const std::string& text, const std::string& option);
// "256x256x128" -> dims; throws UsageError.
Index3 parseSize(const std::string& text);

}  // namespace kinvis::app
