// The subcommands of `kinvis`, free of CLI11: main.cpp parses the command line into these
// structs and calls the run functions, which return the process exit code.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "base/error.h"
#include "base/progress.h"
#include "formats/open_volume.h"
#include "formats/transfer_function.h"
#include "preprocess/preprocess.h"
#include "preprocess/procedural.h"
#include "runtime/render/camera_path.h"
#include "runtime/render/render_settings.h"

namespace kinvis {
class StoreScene;
class Renderer;
struct ContextChange;
}  // namespace kinvis

namespace kinvis::app {

// How kinvis spells an option a library message names as {name} (base/error.h): "force" ->
// "--force", "cache.budget" -> "--cache-budget", "temp_dir" -> "--temp-dir".
std::string commandLineFlag(std::string_view option);
// The one line and the exit code for the exception being handled (call it in a catch block):
// an Error's message, running out of memory, or another std::exception as an internal error;
// anything else is thrown on.
struct FailureLine {
  std::string text;
  ExitCode code = ExitCode::kInternal;
};
FailureLine currentFailure();

// A job's progress as the command line shows it: its style, the process's SIGINT and SIGTERM as
// its interrupter, and options spelled as flags.
class CommandProgress : public Progress {
 public:
  explicit CommandProgress(ProgressStyle style) : Progress(style, stderr, &signalInterrupter()) {
    spellOptionsWith(commandLineFlag);
  }
};

struct PreprocessCommand {
  VolumeRequest volume;
  // Set by --generate: a procedural volume instead of volume.input.
  std::optional<ProceduralParams> generated;
  PreprocessOptions options;
  std::string transferFunctionPath;
  ProgressStyle progressStyle = ProgressStyle::kAuto;
  bool json = false;
  bool killWhenStopped = false;  // testing: --stop-after-tiles ends in SIGKILL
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

// The settings of a run: `base`, then the preset (a built-in name or a JSON file; empty: none),
// then each (key, text) in order; validated.
RenderSettings resolveSettings(RenderSettings base, const std::string& preset,
                               const std::vector<std::pair<std::string, std::string>>& settings);

struct RenderCommand {
  std::string input;   // a mesh file or a kinvis store; empty renders the built-in distorted ball
  std::string output;  // a folder of PNG frames, or a .mp4 / .webm movie
  std::string preset;  // a built-in preset name or a JSON file; empty keeps the defaults
  // Settings from the command line, by key ("curvature.s"), applied after the preset in order.
  std::vector<std::pair<std::string, std::string>> settings;
  bool force = false;
  ProgressStyle progressStyle = ProgressStyle::kAuto;
  // Stores only: a JSON-lines file of per-frame brick statistics, and whether each step waits
  // for the bricks it asks for (the same frames on every run).
  std::string statsPath;
  bool reproducible = false;
  // Stores only: a transfer function file (as preprocess --tf) to see the store through
  // instead of its own; recorded in the preset written beside the output.
  std::string transferFunctionPath;
  // Issue 15: a camera path file (runtime/render/camera_path.h), recorded in the preset
  // written beside the output.
  std::string cameraPathPath;
  // Issue 16: the next frame's step runs while one is drawn (the same frames either way).
  bool overlap = true;
};
int runRender(const RenderCommand& command);

// A store's context (isosurface or volume) into a renderer, as much of it as `change` says
// changed (issue 15: the windows follow the view).
void uploadContext(StoreScene& scene, Renderer& renderer, const ContextChange& change);

// What a preset written beside an output holds: every setting, and the input and transfer
// function it was made from (render_command.cpp).
std::string presetFileText(const RenderSettings& settings, const std::string& input,
                           const std::optional<TransferFunction>& transfer,
                           const std::optional<CameraPath>& cameraPath = std::nullopt);
// The preset file's text, at most 16 MiB; InputError when it cannot be read.
std::string readPresetFile(const std::string& path);

// The input and transfer function a run uses: the command's, else what its --preset FILE
// recorded (render_command.cpp).
struct RunSource {
  std::string input;
  std::optional<TransferFunction> transfer;
};
RunSource runSource(const RenderCommand& command, Progress& progress);
// The transfer function a preset file records, if any (the viewer's Load).
std::optional<TransferFunction> presetTransfer(const std::string& presetPath);

struct ViewCommand {
  std::string input;   // a mesh file or a store; empty: the built-in distorted ball
  std::string preset;  // as RenderCommand's; a preset file recording an input opens that input
  std::vector<std::pair<std::string, std::string>> settings;
  std::string transferFunctionPath;  // stores: as render --tf
  std::string scriptPath;            // actions to run (runtime/view/viewer_script.h)
  bool reproducible = false;         // stores: each step waits for its bricks
  bool force = false;                // screenshots and presets may replace existing files
  ProgressStyle progressStyle = ProgressStyle::kAuto;
};
int runView(const ViewCommand& command);

struct BenchCommand {
  std::string store;
  std::string preset;  // as RenderCommand's, applied over benchDefaults()
  // Settings from the command line: output.particles, output.frames (measured), output.width
  // and output.height, output.seed, volume.level, cache.budget.
  std::vector<std::pair<std::string, std::string>> settings;
  int warmupFrames = 60;  // simulated and drawn first, not measured
  // Issue 15: the camera follows this path (runtime/render/camera_path.h) over the measured
  // frames, or with flyIn a built-in one from the overview of the whole store down to a
  // region of its surface seen at level 0.
  std::string cameraPathPath;
  bool flyIn = false;
  // Issue 16: the next frame's step runs while a frame is drawn, as `render` does; a frame's
  // time is then its wall time, not the sum of its step and its draw. Off by default: on two
  // cores the two thread pools (TBB's and the software renderer's) then share the cores, and
  // a frame took longer (benchmarks/README.md).
  bool overlap = false;
  bool json = false;
  ProgressStyle progressStyle = ProgressStyle::kAuto;
};
int runBench(const BenchCommand& command);

}  // namespace kinvis::app
