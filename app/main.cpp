// kinvis: one executable, one subcommand per job. CLI11 lives in this file only; the
// subcommands themselves are in app/*_command.cpp. Each subcommand has one function here that
// declares its flags and returns what turns the parsed flags into its command and runs it.
#include <malloc.h>
#include <stdlib.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <exception>
#include <functional>
#include <memory>
#include <new>
#include <optional>
#include <set>
#include <sstream>
#include <string_view>

#include <tbb/global_control.h>
#include <CLI/CLI.hpp>

#include "app/commands.h"
#include "base/byte_size.h"
#include "base/error.h"
#include "base/interrupt.h"
#include "formats/library_versions.h"
#include "runtime/render/render_settings.h"

namespace kinvis::app {
namespace {

Index3 parseSize(const std::string& text) {
  long long x = 0, y = 0, z = 0;
  char tail = 0;
  if (std::sscanf(text.c_str(), "%lldx%lldx%lld%c", &x, &y, &z, &tail) != 3 || x < 1 || y < 1 ||
      z < 1)
    throw UsageError("not a size: '" + text + "'", "write it as XxYxZ, for example 256x256x128");
  return {x, y, z};
}

// The flags every subcommand reads the same way.
struct CommonFlags {
  bool quiet = false, plain = false;
  int threads = 0;  // --threads: 0 leaves every core to TBB and llvmpipe
  ProgressStyle style() const {
    if (quiet) return ProgressStyle::kQuiet;
    return plain ? ProgressStyle::kPlain : ProgressStyle::kAuto;
  }
};

// --threads N for the subcommands that compute on several cores.
void addThreadsFlag(CLI::App* command, CommonFlags& common) {
  command
      ->add_option("--threads", common.threads,
                   "Compute on at most N threads (the parallel work, and the software "
                   "renderer's unless LP_NUM_THREADS is set); default: every core")
      ->check(CLI::Validator(
          [](std::string& value) -> std::string {
            int n = 0;
            const char* end = value.data() + value.size();
            const auto [stop, error] = std::from_chars(value.data(), end, n);
            if (error != std::errc{} || stop != end)
              return "'" + value + "' is not a whole number of threads";
            if (n < 1 || n > 4096) return "must be 1 to 4096 threads, not " + value;
            return {};
          },
          "1 to 4096", "threads"))
      ->type_name("N");
}

// A subcommand: its CLI11 node, and what runs it once the command line is parsed.
struct Subcommand {
  CLI::App* command;
  std::function<int()> run;
};

// "curvature.enabled" -> "--curvature", "density.min_age" -> "--density-min-age"; a row with a
// short flag also has it ("--frames,--output-frames").
std::string flagFor(const Setting& setting) {
  std::string flag(setting.info.key);
  if (flag.ends_with(".enabled")) flag.resize(flag.size() - 8);
  for (char& c : flag)
    if (c == '.' || c == '_') c = '-';
  if (setting.shortFlag.empty()) return "--" + flag;
  return "--" + std::string(setting.shortFlag) + ",--" + flag;
}

// Adds one option per row of the settings table (runtime/render/render_settings.h), or per row
// of `keys` when given, with the defaults of `defaults`: every rule parameter is a flag without
// a second list of them here.
class SettingFlags final : public SettingsVisitor {
 public:
  SettingFlags(CLI::App* command, RenderSettings defaults, std::set<std::string_view> keys = {})
      : command_(command), keys_(std::move(keys)) {
    visitSettings(defaults, *this);
  }

  void visit(const SettingInfo& info, float& value) override { add(info, text(value), "NUMBER"); }
  void visit(const SettingInfo& info, int& value) override {
    add(info, std::to_string(value), "INT");
  }
  void visit(const SettingInfo& info, bool& value) override {
    add(info, value ? "on" : "off", "on|off");
  }
  void visit(const SettingInfo& info, std::array<float, 3>& value) override {
    add(info, text(value[0]) + "," + text(value[1]) + "," + text(value[2]), "X,Y,Z");
  }
  void visit(const SettingInfo& info, ByteSize& value) override {
    add(info, byteSizeText(value.bytes), "SIZE");
  }
  void visitChoice(const SettingInfo& info, int& index,
                   std::span<const std::string_view> names) override {
    std::string options;
    for (std::string_view n : names) options += (options.empty() ? "" : "|") + std::string(n);
    add(info, std::string(names[static_cast<std::size_t>(index)]), options);
  }

  // The settings given on the command line, as (key, text), in the order of the table.
  std::vector<std::pair<std::string, std::string>> given() const {
    std::vector<std::pair<std::string, std::string>> result;
    for (const Entry& e : entries_)
      if (e.option->count() > 0) result.emplace_back(e.key, *e.value);
    return result;
  }

 private:
  struct Entry {
    std::string key;
    std::unique_ptr<std::string> value;
    CLI::Option* option;
  };
  static std::string text(float v) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%g", static_cast<double>(v));
    return buffer;
  }
  void add(const SettingInfo& info, const std::string& defaultText, const std::string& type) {
    if (!keys_.empty() && !keys_.contains(info.key)) return;
    const Setting& setting = *findSetting(info.key);
    auto value = std::make_unique<std::string>();
    std::string help(info.help);
    if (!info.unit.empty()) help += " [" + std::string(info.unit) + "]";
    help += " (default " + defaultText + ")";
    CLI::Option* option = command_->add_option(flagFor(setting), *value, help)
                              ->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
    option->group(std::string(settingGroupTitle(setting.group)));
    option->type_name(type);
    entries_.push_back({std::string(info.key), std::move(value), option});
  }

  CLI::App* command_;
  std::set<std::string_view> keys_;
  std::vector<Entry> entries_;
};

// --size WxH as output.width and output.height, for render and bench.
void appendFrameSize(const std::string& size,
                     std::vector<std::pair<std::string, std::string>>& settings) {
  if (size.empty()) return;
  int width = 0, height = 0;
  char tail = 0;
  if (std::sscanf(size.c_str(), "%dx%d%c", &width, &height, &tail) != 2)
    throw UsageError("--size: not a size: '" + size + "'", "write it as WxH, e.g. 1280x720");
  settings.emplace_back("output.width", std::to_string(width));
  settings.emplace_back("output.height", std::to_string(height));
}

std::string presetHelp() {
  std::string names;
  for (std::string_view name : builtInPresetNames())
    names += (names.empty() ? "" : ", ") + std::string(name);
  return "A built-in preset (" + names + ") or a JSON file, e.g. one written by a run";
}

Subcommand addPreprocess(CLI::App& app, CommonFlags& common) {
  struct State {
    PreprocessCommand command;
    std::vector<std::int64_t> dims;
    std::vector<double> spacing, origin, range;
    std::string type, endian = "little", memoryLimit = "2G", compressor = "lz4", generateShape;
    bool noSmooth = false;
    std::string derivedFields = "visible";
  };
  auto state = std::make_shared<State>();
  PreprocessCommand& preprocess = state->command;
  auto* pre =
      app.add_subcommand("preprocess", "Brick a scalar volume into a multiresolution store");
  pre->add_option("input", preprocess.volume.input,
                  "Volume to read: " + spellOptions(supportedVolumeFormats(), commandLineFlag) +
                      "; - is stdin");
  pre->add_option("--generate", state->generateShape,
                  "Instead of an input: a procedural volume (" + proceduralShapeNames() +
                      ") of --dims and --type, computed as it is bricked (any size, no raw file)");
  pre->add_option("-o,--output", preprocess.options.outputPath, "Store to write (e.g. data.kvs)")
      ->required();
  pre->add_option("--dims", state->dims, "Raw input: dimensions X Y Z")->expected(3);
  pre->add_option("--type", state->type, "Raw input: u8|i8|u16|i16|u32|i32|f32|f64");
  pre->add_option("--spacing", state->spacing, "Voxel spacing X Y Z (overrides the file's)")
      ->expected(3);
  pre->add_option("--origin", state->origin, "World position of voxel 0 (overrides the file's)")
      ->expected(3);
  pre->add_option("--endian", state->endian, "Raw input: little|big")
      ->check(CLI::IsMember({"little", "big"}));
  pre->add_option("--header-bytes", preprocess.volume.raw.headerBytes, "Raw input: bytes to skip");
  pre->add_option("--grid", preprocess.volume.gridName, "OpenVDB input: grid name");
  pre->add_option("--volume-index", preprocess.volume.volumeIndex,
                  "NIfTI input: which volume of a series (a 4-D file) to read, from 0 (default 0)");
  pre->add_option("--tf", preprocess.transferFunctionPath,
                  "Transfer function: ParaView JSON preset or 'value opacity' lines");
  pre->add_option("--range", state->range, "Data range MIN MAX to record (else the scanned one)")
      ->expected(2);
  pre->add_option("--brick-size", preprocess.options.brickSize, "Brick edge in samples")
      ->capture_default_str();
  pre->add_option("--memory-limit", state->memoryLimit, "Peak memory bound, e.g. 512M, 2G")
      ->capture_default_str();
  pre->add_option("--temp-dir", preprocess.options.tempDir, "Folder for scratch files");
  pre->add_option("--compressor", state->compressor, "Blosc compressor")
      ->check(CLI::IsMember({"blosclz", "lz4", "lz4hc", "zlib", "zstd"}))
      ->capture_default_str();
  pre->add_option("--clevel", preprocess.options.compression.level, "Blosc level 0-9")
      ->check(CLI::Range(0, 9))
      ->capture_default_str();
  pre->add_flag("--no-smooth", state->noSmooth, "Differentiate the raw data without pre-smoothing");
  pre->add_option("--derived-fields", state->derivedFields,
                  "Where bricks keep gradient, curvature and direction: near values the transfer "
                  "function shows (small), or everywhere (to view through other functions)")
      ->check(CLI::IsMember({"visible", "everywhere"}))
      ->capture_default_str();
  pre->add_flag("--force", preprocess.options.force, "Replace an existing store");
  pre->add_flag("--resume", preprocess.options.resume, "Continue an interrupted run");
  pre->add_flag("--json", preprocess.json, "Progress and result as JSON lines on stdout");
  pre->add_flag("--plain", common.plain, "Plain progress lines even on a terminal");
  pre->add_flag("-q,--quiet", common.quiet, "No progress output");
  addThreadsFlag(pre, common);
  pre->add_option("--stop-after-tiles", preprocess.options.stopAfterTiles,
                  "Testing: stop as if interrupted after N tiles")
      ->group("");
  pre->add_option("--stop-rank", preprocess.options.stopRank,
                  "Testing: only this rank of a partitioned run stops")
      ->group("");
  pre->add_flag("--stop-by-kill", preprocess.killWhenStopped,
                "Testing: the stopped process kills itself (SIGKILL)")
      ->group("");
  return {pre, [state, &common] {
            State& s = *state;
            PreprocessCommand& parsed = s.command;
            if (parsed.volume.input.empty() == s.generateShape.empty())
              throw UsageError("preprocess needs an input file or --generate SHAPE (one of them)");
            if (!s.generateShape.empty()) {
              const auto generatedShape = parseProceduralShape(s.generateShape);
              if (!generatedShape)
                throw UsageError("--generate: unknown shape '" + s.generateShape + "'",
                                 "one of " + proceduralShapeNames());
              if (s.dims.empty()) throw UsageError("--generate needs --dims X Y Z");
              ProceduralParams params;
              params.shape = *generatedShape;
              params.dims = Index3{s.dims[0], s.dims[1], s.dims[2]};
              if (!s.type.empty()) {
                const auto scalarType = parseScalarType(s.type);
                if (!scalarType) throw UsageError("unknown --type '" + s.type + "'");
                params.type = *scalarType;
              }
              if (!s.spacing.empty())
                params.spacing = Vec3d{s.spacing[0], s.spacing[1], s.spacing[2]};
              if (!s.origin.empty()) params.origin = Vec3d{s.origin[0], s.origin[1], s.origin[2]};
              parsed.generated = params;
            }
            if (!s.dims.empty()) parsed.volume.raw.dims = Index3{s.dims[0], s.dims[1], s.dims[2]};
            if (!s.type.empty()) {
              parsed.volume.raw.type = parseScalarType(s.type);
              if (!parsed.volume.raw.type) throw UsageError("unknown --type '" + s.type + "'");
            }
            if (!s.spacing.empty())
              parsed.volume.spacing = Vec3d{s.spacing[0], s.spacing[1], s.spacing[2]};
            if (!s.origin.empty())
              parsed.volume.origin = Vec3d{s.origin[0], s.origin[1], s.origin[2]};
            if (!s.range.empty()) {
              if (!(s.range[0] < s.range[1])) throw UsageError("--range needs MIN < MAX");
              parsed.options.valueRange = std::make_pair(s.range[0], s.range[1]);
            }
            parsed.volume.raw.endian = s.endian == "big" ? Endian::kBig : Endian::kLittle;
            parsed.options.memoryLimit = parseByteSize(s.memoryLimit, "--memory-limit");
            // Brick buffers of 50-400 KiB are made and freed thousands of times a second;
            // keeping them on the heap instead of fresh mmaps saves page faults (about 10 % of
            // preprocessing). The thresholds scale with the memory limit so that retained free
            // memory stays a small part of it.
            const auto threshold = static_cast<int>(
                std::clamp<std::uint64_t>(parsed.options.memoryLimit / 32, 128 << 10, 64 << 20));
            mallopt(M_MMAP_THRESHOLD, threshold);
            mallopt(M_TRIM_THRESHOLD, 2 * threshold);
            const char* names[] = {"blosclz", "lz4", "lz4hc", "snappy", "zlib", "zstd"};
            for (int code = 0; code < 6; ++code)
              if (s.compressor == names[code]) parsed.options.compression.compressor = code;
            parsed.options.fields.smooth = !s.noSmooth;
            parsed.options.fields.derivedEverywhere = s.derivedFields == "everywhere";
            parsed.progressStyle = common.style();
            return runPreprocess(parsed);
          }};
}

Subcommand addInfo(CLI::App& app, CommonFlags& common) {
  auto info = std::make_shared<InfoCommand>();
  auto* command = app.add_subcommand("info", "Describe a store; --verify checks every brick");
  command->add_option("store", info->store, "Store file")->required();
  command->add_flag("--json", info->json, "One JSON object on stdout");
  command->add_flag("--verify", info->verify, "Verify every chunk's checksum and decoding");
  command->add_flag("--plain", common.plain, "Plain progress lines");
  addThreadsFlag(command, common);
  return {command, [info, &common] {
            info->progressStyle = CommonFlags{false, common.plain}.style();
            return runInfo(*info);
          }};
}

Subcommand addGenerate(CLI::App& app, CommonFlags& common) {
  struct State {
    GenerateCommand command;
    std::string size = "128x128x128", shape = "blobs", type = "u16";
    std::vector<double> spacing;
  };
  auto state = std::make_shared<State>();
  auto* gen = app.add_subcommand("generate", "Stream a procedural test volume to a raw file");
  gen->add_option("-o,--output", state->command.output, "Raw file to write, - for stdout")
      ->required();
  gen->add_option("--size", state->size, "Dimensions XxYxZ")->capture_default_str();
  gen->add_option("--shape", state->shape,
                  "sphere|cylinder|torus|blobs|head (head: a CT phantom in HU, z up)")
      ->check(CLI::IsMember({"sphere", "cylinder", "torus", "blobs", "head"}))
      ->capture_default_str();
  gen->add_option("--type", state->type, "u8|i8|u16|i16|u32|i32|f32|f64")->capture_default_str();
  gen->add_option("--spacing", state->spacing, "Voxel spacing X Y Z")->expected(3);
  gen->add_option("--seed", state->command.params.seed, "Seed for blobs")->capture_default_str();
  gen->add_flag("--force", state->command.force, "Replace an existing file");
  gen->add_flag("--plain", common.plain, "Plain progress lines");
  gen->add_flag("-q,--quiet", common.quiet, "No progress output");
  return {
      gen, [state, &common] {
        GenerateCommand& generate = state->command;
        generate.params.dims = parseSize(state->size);
        generate.params.shape = *parseProceduralShape(state->shape);
        const auto parsedType = parseScalarType(state->type);
        if (!parsedType) throw UsageError("unknown --type '" + state->type + "'");
        generate.params.type = *parsedType;
        if (!state->spacing.empty())
          generate.params.spacing = Vec3d{state->spacing[0], state->spacing[1], state->spacing[2]};
        generate.progressStyle = common.style();
        return runGenerate(generate);
      }};
}

Subcommand addRender(CLI::App& app, CommonFlags& common) {
  struct State {
    RenderCommand command;
    std::string size, camera;
    float turntable = 0;
    std::unique_ptr<SettingFlags> settings;
  };
  auto state = std::make_shared<State>();
  RenderCommand& render = state->command;
  auto* ren = app.add_subcommand(
      "render",
      "Kinetic visualization of a mesh or a volume store: particles flowing over its surfaces, "
      "to frames or a movie");
  ren->add_option("input", render.input,
                  "Mesh (OBJ, PLY, OFF or STL) or a store made by `kinvis preprocess`; omitted: "
                  "the built-in distorted ball");
  ren->add_option("-o,--output", render.output,
                  "A folder of PNG frames, or a .mp4 / .webm movie (needs ffmpeg)")
      ->required();
  ren->add_option("--preset", render.preset, presetHelp());
  // A later flag overrides an earlier one of the same name, so a script can append to a base
  // command line. --size, --camera and --turntable are applied before the settings' own flags
  // (--output-width, --camera-azimuth, ...), which therefore win over them.
  ren->add_option("--size", state->size, "Image size WxH (output.width, output.height)")
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  ren->add_option("--camera", state->camera,
                  "View AZIMUTH,ELEVATION[,MARGIN] in degrees about the up axis (--camera-up), "
                  "or along an axis: front, back, left, right, top, bottom")
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  ren->add_flag("--turntable", state->turntable,
                "Orbit the camera: --turntable for one full turn, --turntable=N for N turns");
  ren->add_option("--camera-path", render.cameraPathPath,
                  "Move the camera along the keyframes of this JSON file (frame, then any "
                  "camera.* keys: azimuth, elevation, distance, target, fov, roll)");
  ren->add_flag("--force", render.force, "Replace an existing output and preset file");
  ren->add_option("--stats", render.statsPath,
                  "Stores: write per-frame brick cache statistics to FILE (JSON lines)");
  ren->add_option("--tf", render.transferFunctionPath,
                  "Stores: see the store through this transfer function (ParaView JSON, FILE:NAME, "
                  "or 'value opacity' lines) instead of its own");
  ren->add_flag("--reproducible", render.reproducible,
                "Stores: each step waits for the bricks it asks for, so every run gives the same "
                "frames (when they fit the cache)");
  ren->add_flag("!--no-overlap", render.overlap,
                "Simulate each frame after the last was drawn (by default the next frame's step "
                "runs while one is drawn and written; the frames are the same)");
  ren->add_flag("--plain", common.plain, "Plain progress lines");
  ren->add_flag("-q,--quiet", common.quiet, "No progress output");
  addThreadsFlag(ren, common);
  state->settings = std::make_unique<SettingFlags>(ren, RenderSettings{});
  return {ren, [state, ren, &common] {
            RenderCommand& parsed = state->command;
            appendFrameSize(state->size, parsed.settings);
            std::string camera = state->camera;
            // Views along the axes: from the front (azimuth 0), the sides, above and below.
            static constexpr std::pair<std::string_view, std::string_view> kViews[] = {
                {"front", "0,0"},  {"back", "180,0"}, {"right", "90,0"},
                {"left", "-90,0"}, {"top", "0,89"},   {"bottom", "0,-89"}};
            for (const auto& [name, angles] : kViews)
              if (camera == name) camera = angles;
            if (!camera.empty()) {
              const char* keys[] = {"camera.azimuth", "camera.elevation", "camera.margin"};
              const auto parts = std::count(camera.begin(), camera.end(), ',');
              if (parts < 1 || parts > 2)
                throw UsageError("--camera: '" + camera + "' is not AZIMUTH,ELEVATION[,MARGIN]",
                                 "for example --camera 30,20, --camera 30,20,1.2 or --camera "
                                 "front (back, left, right, top, bottom)");
              std::size_t begin = 0;
              for (int part = 0; part <= parts; ++part) {
                const std::size_t comma = camera.find(',', begin);
                parsed.settings.emplace_back(keys[part], camera.substr(begin, comma - begin));
                begin = comma + 1;
              }
            }
            if (ren->count("--turntable") > 0)
              parsed.settings.emplace_back("camera.turntable", std::to_string(state->turntable));
            for (auto& entry : state->settings->given())
              parsed.settings.push_back(std::move(entry));
            parsed.progressStyle = common.style();
            return runRender(parsed);
          }};
}

Subcommand addView(CLI::App& app, CommonFlags& common) {
  struct State {
    ViewCommand command;
    std::string size, camera;
    std::unique_ptr<SettingFlags> settings;
  };
  auto state = std::make_shared<State>();
  ViewCommand& view = state->command;
  auto* command = app.add_subcommand(
      "view",
      "Explore a mesh or a store in a window: every setting of render in a panel, the camera "
      "under the mouse, screenshots and presets render reproduces");
  command->add_option("input", view.input,
                      "Mesh (OBJ, PLY, OFF or STL) or a store made by `kinvis preprocess`; "
                      "omitted: the built-in distorted ball");
  command->add_option("--preset", view.preset, presetHelp());
  command->add_option("--size", state->size, "Window size WxH (output.width, output.height)")
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  command->add_option("--tf", view.transferFunctionPath,
                      "Stores: see the store through this transfer function instead of its own");
  command->add_option("--script", view.scriptPath,
                      "Run the actions in FILE (set, orbit, zoom, wait, screenshot, "
                      "save-preset, quit, ...: see the README)");
  command->add_flag("--reproducible", view.reproducible,
                    "Stores: each step waits for the bricks it asks for");
  command->add_flag("--force", view.force, "Screenshots and presets may replace existing files");
  command->add_flag("--plain", common.plain, "Plain progress lines");
  command->add_flag("-q,--quiet", common.quiet, "No progress output");
  addThreadsFlag(command, common);
  state->settings = std::make_unique<SettingFlags>(command, RenderSettings{});
  return {command, [state, &common] {
            ViewCommand& parsed = state->command;
            appendFrameSize(state->size, parsed.settings);
            for (auto& entry : state->settings->given())
              parsed.settings.push_back(std::move(entry));
            parsed.progressStyle = common.style();
            return runView(parsed);
          }};
}

Subcommand addBench(CLI::App& app, CommonFlags& common) {
  struct State {
    BenchCommand command;
    std::string size;
    std::unique_ptr<SettingFlags> settings;
  };
  auto state = std::make_shared<State>();
  BenchCommand& bench = state->command;
  auto* command = app.add_subcommand(
      "bench", "Measure frame time, I/O, hit rate and peak RSS of a store at a particle budget");
  command->add_option("store", bench.store, "Store made by `kinvis preprocess`")->required();
  command->add_option("--preset", bench.preset, presetHelp());
  command->add_option("--warmup-frames", bench.warmupFrames, "Frames run before measuring")
      ->capture_default_str();
  command->add_option("--size", state->size, "Frame size WxH (default 640x360)");
  command->add_option("--camera-path", bench.cameraPathPath,
                      "The camera follows this keyframe file over the measured frames");
  command->add_flag("--fly-in", bench.flyIn,
                    "The camera flies from the overview down to a region of the surface at "
                    "level 0 over the measured frames (the last fifth held)");
  command->add_flag("--overlap", bench.overlap,
                    "Run the next frame's step while a frame is drawn, as render does, and count a "
                    "frame's wall time (by default each frame is stepped, then drawn)");
  command->add_flag("--json", bench.json, "The result as one JSON object on stdout");
  command->add_flag("--plain", common.plain, "Plain progress lines");
  command->add_flag("-q,--quiet", common.quiet, "No progress output");
  addThreadsFlag(command, common);
  // The workload's own settings, from the one table, with the benchmark's defaults; the rest
  // come from --preset.
  state->settings = std::make_unique<SettingFlags>(
      command, benchDefaults(),
      std::set<std::string_view>{"output.particles", "output.frames", "output.seed", "volume.level",
                                 "volume.lod_pixel_error", "cache.budget", "context.mode",
                                 "context.budget"});
  return {command, [state, &common] {
            BenchCommand& parsed = state->command;
            appendFrameSize(state->size, parsed.settings);
            for (auto& entry : state->settings->given())
              parsed.settings.push_back(std::move(entry));
            parsed.progressStyle = common.style();
            return runBench(parsed);
          }};
}

// Edits (insertions, deletions, substitutions) from a to b.
std::size_t editDistance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t above = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = above;
    }
  }
  return row[b.size()];
}

// The name nearest to `given` among `names`, when it is near enough to be what was meant.
std::optional<std::string> nearest(std::string_view given, const std::vector<std::string>& names) {
  std::optional<std::string> best;
  std::size_t bestDistance = std::max<std::size_t>(2, given.size() / 3) + 1;
  for (const std::string& name : names) {
    const std::size_t d = editDistance(given, name);
    if (d < bestDistance) {
      bestDistance = d;
      best = name;
    }
  }
  return best;
}

// CLI11's error as kinvis's one line: with the nearest option or subcommand to each argument
// that was not expected, and the subcommands when none was given.
// Issue 13: "-inf" and "-nan" after an option look like options to CLI11 ("--origin nan -inf
// -inf" said "At least 3 required but received 1"). kinvis takes no non-finite number
// anywhere, so such a value is refused by name, with the option it was given to.
std::optional<std::string> nonFiniteValueLine(int argc, char** argv) {
  std::string option;
  for (int i = 1; i < argc; ++i) {
    std::string word = argv[i];
    if (word.starts_with("--")) {
      option = word.substr(0, word.find('='));
      continue;
    }
    std::string lower = word;
    for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (lower == "-inf" || lower == "-infinity" || lower == "-nan")
      return (option.empty() ? std::string() : option + ": ") + word +
             " is not a finite number (kinvis takes finite values only)";
  }
  return std::nullopt;
}

std::string parseErrorLine(const CLI::App& app, const CLI::ParseError& error, int argc,
                           char** argv) {
  std::string line = error.what();
  if (!line.empty()) line[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(line[0])));
  // The subcommand the words name, if any, and the names of them all.
  const std::vector<const CLI::App*> all =
      app.get_subcommands([](const CLI::App*) { return true; });
  std::vector<std::string> subcommands;
  for (const CLI::App* sub : all) subcommands.push_back(sub->get_name());
  const CLI::App* command = nullptr;
  for (int i = 1; i < argc && !command; ++i)
    for (const CLI::App* sub : all)
      if (sub->get_name() == argv[i]) command = sub;
  std::string hints;
  if (dynamic_cast<const CLI::ExtrasError*>(&error)) {
    std::vector<std::string> flags;
    if (command)
      for (const CLI::Option* option : command->get_options())
        for (const std::string& name : option->get_lnames()) flags.push_back("--" + name);
    const std::string list = line.substr(line.find(':') + 1);
    std::istringstream words(list);
    for (std::string word; words >> word;) {
      const std::string bare = word.substr(0, word.find('='));
      const auto guess = bare.starts_with("-") ? nearest(bare, flags) : nearest(bare, subcommands);
      if (guess) hints += (hints.empty() ? "" : "; ") + ("did you mean " + *guess + "?");
    }
  }
  if (!command && argc > 1 && argv[1][0] != '-') {
    line = "'" + std::string(argv[1]) + "' is not a subcommand";
    if (const auto guess = nearest(argv[1], subcommands)) hints = "did you mean " + *guess + "?";
  }
  if (!command) {
    std::string names;
    for (const std::string& name : subcommands) names += (names.empty() ? "" : ", ") + name;
    hints += (hints.empty() ? "" : "; ") + ("the subcommands are " + names);
  } else if (hints.empty()) {
    hints = "kinvis " + command->get_name() + " --help lists its options";
  }
  return line + " (" + hints + ")";
}

std::string versionText() {
  return std::string("kinvis ") + KINVIS_VERSION_STRING + " (store format " +
         std::to_string(store::kFormatVersion) + ")\n" + libraryVersions() + ", CLI11 " +
         CLI11_VERSION;
}

int run(int argc, char** argv) {
  // Frames allocate and free megabytes each (llvmpipe's new storage for the particle buffers):
  // with glibc's default the freed top of the heap, once past its threshold, can go back to
  // the system every frame and fault its pages in again the next. The viewer at 100 000
  // particles spent more than half of its frame so in some runs (benchmarks/README.md, tenth
  // session). Up to 64 MiB free is kept; the cache's evictions still hand memory back
  // (releaseEvictedMemory), and preprocess sets its own thresholds.
  mallopt(M_TRIM_THRESHOLD, 64 << 20);
  CLI::App app{"kinvis: kinetic visualization of 3D shape at any data size"};
  app.set_version_flag("--version", versionText());
  app.require_subcommand(1);
  app.footer(
      "Examples:\n"
      "  kinvis generate --shape blobs --size 256x256x256 --type u16 -o blobs.raw\n"
      "  kinvis preprocess blobs.raw --dims 256 256 256 --type u16 -o blobs.kvs\n"
      "  kinvis preprocess skull_2.9.inr -o skull.kvs --tf skull.json\n"
      "  kinvis generate --size 512x512x512 -o - | kinvis preprocess - --dims 512 512 512 "
      "--type u16 -o s.kvs\n"
      "  kinvis preprocess --generate torus --dims 2560 2560 2048 --type u16 -o huge.kvs\n"
      "  mpirun -n 8 kinvis preprocess ct.raw --dims 4096 4096 2048 --type u16 -o /shared/ct.kvs\n"
      "  kinvis info blobs.kvs --verify\n"
      "  kinvis render -o ball.mp4\n"
      "  kinvis render bunny.off --preset flock --turntable -o bunny.mp4\n"
      "  kinvis view skull.kvs\n"
      "Exit codes: 0 ok, 1 internal error, 2 bad command line, 3 bad input, 4 output problem,\n"
      "  5 memory limit or disk too small, 130 cancelled.");
  CommonFlags common;
  const Subcommand subcommands[] = {addPreprocess(app, common), addInfo(app, common),
                                    addGenerate(app, common),   addRender(app, common),
                                    addBench(app, common),      addView(app, common)};
  if (const auto line = nonFiniteValueLine(argc, argv)) {
    std::fprintf(stderr, "kinvis: %s\n", line->c_str());
    return static_cast<int>(ExitCode::kUsage);
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    // --help and --version print and succeed; every other error is one line.
    if (error.get_exit_code() == 0) return app.exit(error);
    std::fprintf(stderr, "kinvis: %s\n", parseErrorLine(app, error, argc, argv).c_str());
    return static_cast<int>(ExitCode::kUsage);
  }
  installInterruptHandlers();
  // --threads: TBB's workers for the whole run, and llvmpipe's rasteriser threads, which Mesa
  // reads from the environment when a context is made (a value the user set stays).
  std::optional<tbb::global_control> threadLimit;
  if (common.threads > 0) {
    threadLimit.emplace(tbb::global_control::max_allowed_parallelism,
                        static_cast<std::size_t>(common.threads));
    setenv("LP_NUM_THREADS", std::to_string(common.threads).c_str(), 0);
  }
  for (const Subcommand& subcommand : subcommands)
    if (subcommand.command->parsed()) return subcommand.run();
  return static_cast<int>(ExitCode::kUsage);
}

}  // namespace

std::string commandLineFlag(std::string_view option) {
  std::string flag = "--" + std::string(option);
  for (char& c : flag)
    if (c == '.' || c == '_') c = '-';
  return flag;
}

FailureLine currentFailure() {
  try {
    throw;
  } catch (const Error& error) {
    return {error.message(commandLineFlag), error.code()};
  } catch (const std::bad_alloc&) {
    return {"out of memory (try a smaller --memory-limit or --brick-size)", ExitCode::kResources};
  } catch (const std::exception& error) {
    return {std::string("internal error: ") + error.what(), ExitCode::kInternal};
  }
}

}  // namespace kinvis::app

int main(int argc, char** argv) {
  try {
    return kinvis::app::run(argc, argv);
  } catch (const std::exception&) {
    const kinvis::app::FailureLine failure = kinvis::app::currentFailure();
    std::fprintf(stderr, "kinvis: %s\n", failure.text.c_str());
    return static_cast<int>(failure.code);
  }
}
