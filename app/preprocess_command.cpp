#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "app/commands.h"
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

// The processes an MPI launcher (Open MPI's mpirun, MPICH's Hydra) or Slurm's srun started
// this one among, from the environment they set (srun's step, not a batch job's allocation);
// 1 when none did.
long launchedProcesses() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "SLURM_STEP_NUM_TASKS"})
    if (const char* value = std::getenv(name)) return std::max(1L, std::atol(value));
  return 1;
}

// Issue 17: preprocessing runs in one process. Started N times by mpirun or srun, every copy
// would write the same store at once; refused, by every copy, before any of them writes.
void checkOneProcess(const PreprocessCommand& command) {
  const long processes = launchedProcesses();
  if (processes > 1)
    throw UsageError("preprocess was started as " + std::to_string(processes) +
                         " processes (mpirun or srun), and every one would write " +
                         command.options.outputPath,
                     "run it as one process: it uses every core of its machine; preprocessing "
                     "across machines is not built yet");
}

}  // namespace

int runPreprocess(PreprocessCommand& command) {
  checkOneProcess(command);
  checkOutputIsNotInput(command);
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
  CommandProgress progress(command.json ? ProgressStyle::kJson : command.progressStyle);
  if (command.options.transfer && !command.options.transfer->ignored.empty())
    progress.note("note: " + command.transferFunctionPath +
                  ": not used: " + command.options.transfer->ignored);
  const PreprocessReport report = preprocessVolume(*source, command.options, progress);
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

}  // namespace kinvis::app
