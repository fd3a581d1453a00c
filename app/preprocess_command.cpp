#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include <nlohmann/json.hpp>

#include <optional>
#include <thread>

#include <tbb/global_control.h>

#include "app/commands.h"
#include "app/mpi_ranks.h"
#include "base/error.h"
#include "formats/transfer_function.h"
#include "preprocess/procedural.h"

namespace kinvis::app {

namespace {

// The file part of an input: "file.h5:/dataset" is file.h5; "-" (standard input) is none.
std::string inputFile(const std::string& input) {
  if (input == "-") return {};
  if (std::filesystem::exists(input)) return input;
  const std::size_t colon = input.rfind(':');
  return colon == std::string::npos ? input : input.substr(0, colon);
}

// Issue 13: an output that is the input (the same file, by inode), or that is empty, is
// refused before any work, --force or not.
void checkOutputIsNotInput(const PreprocessCommand& command) {
  const std::string& output = command.options.outputPath;
  if (output.empty())
    throw UsageError("-o: the output name is empty", "give a file name for the store");
  const std::string input = command.generated ? std::string() : inputFile(command.volume.input);
  std::error_code error;
  if (!input.empty() && std::filesystem::equivalent(input, output, error))
    throw OutputError("the output is the input file", output, "choose another name for the store");
}

// Issue 17: started N times by mpirun or srun in a kinvis built without MPI, every copy
// would write the same store at once; refused, by every copy, before any of them writes.
void checkOneProcess(const PreprocessCommand& command) {
  const long processes = launchedProcesses();
  if (processes > 1)
    throw UsageError("preprocess was started as " + std::to_string(processes) +
                         " processes (mpirun or srun), and every one would write " +
                         command.options.outputPath,
                     "this kinvis is built without MPI: run it as one process, or build kinvis "
                     "with Open MPI (libopenmpi-dev) to split the work between processes");
}

// Several ranks on one machine share its cores: unless --threads says otherwise, each takes
// its share of them, not all.
std::optional<tbb::global_control> shareCores(Progress& progress) {
  const char* local = std::getenv("OMPI_COMM_WORLD_LOCAL_SIZE");
  const long sharing = local ? std::atol(local) : 1;
  const auto cores = static_cast<long>(std::max(1u, std::thread::hardware_concurrency()));
  const auto allowed = static_cast<long>(
      tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
  if (sharing <= 1 || allowed < cores) return std::nullopt;
  const long share = std::max(1L, cores / sharing);
  progress.note(std::to_string(sharing) + " processes share this machine's " +
                std::to_string(cores) + " cores: " + std::to_string(share) +
                " threads each ({threads} chooses)");
  return std::optional<tbb::global_control>(
      std::in_place, tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(share));
}

int preprocess(PreprocessCommand& command, ProcessRanks* ranks) {
  checkOutputIsNotInput(command);
  if (ranks && command.volume.input == "-")
    throw UsageError("several processes cannot share standard input: each reads the volume",
                     "give the volume as a file");
  if (!command.transferFunctionPath.empty())
    command.options.transfer = readTransferFunction(command.transferFunctionPath);
  const auto folder = std::filesystem::path(command.options.outputPath).parent_path();
  // Checked before the input is opened: a compressed input is spooled beside the output, and
  // a missing folder must be named as the output's, not blamed on the spool.
  if (!folder.empty() && !std::filesystem::is_directory(folder))
    throw OutputError("the output folder does not exist", command.options.outputPath,
                      "create " + folder.string() + " first");
  if (command.volume.spoolDir.empty()) {
    command.volume.spoolDir = command.options.tempDir.empty()
                                  ? (folder.empty() ? std::string(".") : folder.string())
                                  : command.options.tempDir;
  }
  const std::unique_ptr<VolumeSource> source =
      command.generated ? std::make_unique<ProceduralVolume>(*command.generated)
                        : openVolume(command.volume);
  // Only rank 0 reports; the others say only what fails.
  const bool quiet = ranks && ranks->rank() != 0;
  CommandProgress progress(quiet          ? ProgressStyle::kQuiet
                           : command.json ? ProgressStyle::kJson
                                          : command.progressStyle);
  for (const std::string& note : source->info().notes)
    progress.note("note: " + source->info().description + ": " + note);
  if (command.options.transfer && !command.options.transfer->ignored.empty())
    progress.note("note: " + command.transferFunctionPath +
                  ": not used: " + command.options.transfer->ignored);
  const std::optional<tbb::global_control> threads =
      ranks ? shareCores(progress) : std::optional<tbb::global_control>();
  command.options.ranks = ranks;
  PreprocessReport report;
  try {
    report = preprocessVolume(*source, command.options, progress);
  } catch (const CancelledError&) {
    // Testing: a process killed where the run stopped, as by the OOM killer or a node failing.
    if (command.killWhenStopped) std::raise(SIGKILL);
    throw;
  }
  if (quiet) return 0;
  const double rate = report.seconds > 0 ? double(report.voxels) / report.seconds : 0.0;
  if (command.json) {
    std::printf("%s\n", nlohmann::json{{"event", "done"},
                                       {"store", command.options.outputPath},
                                       {"levels", report.levels},
                                       {"bricks_stored", report.bricksStored},
                                       {"bricks_empty", report.bricksEmpty},
                                       {"stored_bytes", report.storedBytes},
                                       {"voxels", report.voxels},
                                       {"seconds", report.seconds},
                                       {"voxels_per_second", rate},
                                       {"tiles_resumed", report.tilesResumed},
                                       {"bricks_per_tile", report.bricksPerTile},
                                       {"threads", report.threads},
                                       {"processes", ranks ? ranks->size() : 1},
                                       {"modelled_bytes", report.modelledBytes},
                                       {"peak_rss_bytes", report.peakRssBytes}}
                            .dump()
                            .c_str());
  } else if (command.progressStyle != ProgressStyle::kQuiet) {
    std::fprintf(stderr,
                 "preprocessed %s -> %s: %d levels, %lld bricks stored, %lld empty, %s in %.2f s "
                 "(%.1f M voxels/s, peak RSS %s)\n",
                 source->info().description.c_str(), command.options.outputPath.c_str(),
                 report.levels, static_cast<long long>(report.bricksStored),
                 static_cast<long long>(report.bricksEmpty),
                 formatBytes(double(report.storedBytes)).c_str(), report.seconds, rate / 1e6,
                 formatBytes(double(report.peakRssBytes)).c_str());
  }
  return 0;
}

}  // namespace

int runPreprocess(PreprocessCommand& command) {
  const std::unique_ptr<ProcessRanks> ranks = startRanks();
  if (!ranks) {
    checkOneProcess(command);
    return preprocess(command, nullptr);
  }
  // A rank that fails says why, naming itself, and ends the whole job: the others would wait
  // for it for ever. What the ranks committed stays for --resume.
  FailureLine failure;
  try {
    return preprocess(command, ranks.get());
  } catch (const std::exception&) {
    failure = currentFailure();
  }
  std::fprintf(stderr, "kinvis (rank %d of %d): %s\n", ranks->rank(), ranks->size(),
               failure.text.c_str());
  std::fflush(stderr);
  ranks->abort(static_cast<int>(failure.code));
}

}  // namespace kinvis::app
