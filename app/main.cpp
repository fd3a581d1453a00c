// kinvis: one executable, one subcommand per job. CLI11 lives in this file only; the
// subcommands themselves are in app/*_command.cpp.
#include <malloc.h>
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <exception>
#include <new>

#include <CLI/CLI.hpp>

#include "app/commands.h"
#include "base/error.h"
#include "base/interrupt.h"
#include "formats/library_versions.h"
#include "runtime/render/render_settings.h"

namespace kinvis::app {

std::uint64_t parseByteSize(const std::string& text, const std::string& option) {
  std::size_t end = 0;
  double value = 0;
  try {
    value = std::stod(text, &end);
  } catch (const std::exception&) {
    throw UsageError(option + ": not a byte size: '" + text + "'", "for example 512M or 2G");
  }
  std::string unit = text.substr(end);
  for (char& c : unit) c = static_cast<char>(std::toupper(c));
  double scale = 1;
  if (unit == "" || unit == "B")
    scale = 1;
  else if (unit == "K" || unit == "KB" || unit == "KIB")
    scale = 1024.0;
  else if (unit == "M" || unit == "MB" || unit == "MIB")
    scale = 1024.0 * 1024;
  else if (unit == "G" || unit == "GB" || unit == "GIB")
    scale = 1024.0 * 1024 * 1024;
  else if (unit == "T" || unit == "TB" || unit == "TIB")
    scale = 1024.0 * 1024 * 1024 * 1024;
  else
    throw UsageError(option + ": unknown size unit in '" + text + "'", "use K, M, G or T");
  if (!(value > 0) || value * scale > 1e18)
    throw UsageError(option + ": byte size out of range: '" + text + "'");
  return static_cast<std::uint64_t>(value * scale);
}

Index3 parseSize(const std::string& text) {
  Index3 dims;
  long long x = 0, y = 0, z = 0;
  char tail = 0;
  if (std::sscanf(text.c_str(), "%lldx%lldx%lld%c", &x, &y, &z, &tail) != 3 || x < 1 || y < 1 ||
      z < 1)
    throw UsageError("not a size: '" + text + "'", "write it as XxYxZ, for example 256x256x128");
  dims = {x, y, z};
  return dims;
}

namespace {

ProgressStyle styleFor(bool quiet, bool plain) {
  if (quiet) return ProgressStyle::kQuiet;
  return plain ? ProgressStyle::kPlain : ProgressStyle::kAuto;
}

// "curvature.enabled" -> "--curvature", "density.min_age" -> "--density-min-age".
// The most used settings also have a short name.
std::string flagFor(std::string_view key) {
  for (std::string_view shortName : {"frames", "fps", "particles", "seed"})
    if (key == "output." + std::string(shortName))
      return "--" + std::string(shortName) + ",--output-" + std::string(shortName);
  std::string flag(key);
  if (flag.ends_with(".enabled")) flag.resize(flag.size() - 8);
  for (char& c : flag)
    if (c == '.' || c == '_') c = '-';
  return "--" + flag;
}

// Adds one option per render setting (runtime/render_settings.h), so every rule parameter is a
// flag without a second list of them here.
class SettingFlags final : public SettingsVisitor {
 public:
  explicit SettingFlags(CLI::App* command) : command_(command) {}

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
  void visitChoice(const SettingInfo& info, int& index,
                   std::span<const std::string_view> names) override {
    std::string options;
    for (std::string_view n : names) options += (options.empty() ? "" : "|") + std::string(n);
    add(info, std::string(names[static_cast<std::size_t>(index)]), options);
  }

  // The settings given on the command line, as (key, text), in the order of the settings.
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
  void add(const SettingInfo& info, const std::string& defaultText, std::string type = {}) {
    auto value = std::make_unique<std::string>();
    std::string help(info.help);
    if (!info.unit.empty()) help += " [" + std::string(info.unit) + "]";
    help += " (default " + defaultText + ")";
    const std::string key(info.key);
    const std::string section = key.substr(0, key.find('.'));
    CLI::Option* option = command_->add_option(flagFor(key), *value, help)
                              ->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
    option->group(section == "output" || section == "camera" ? "Output and camera"
                  : section == "particles" || section == "surface" || section == "color" ||
                          section == "background"
                      ? "Appearance (paper 3.5, 3.6)"
                      : "Motion rules (paper 3)");
    if (!type.empty()) option->type_name(type);
    entries_.push_back({key, std::move(value), option});
  }

  CLI::App* command_;
  std::vector<Entry> entries_;
};

std::string versionText() {
  return std::string("kinvis ") + KINVIS_VERSION_STRING + " (store format " +
         std::to_string(store::kFormatVersion) + ")\n" + libraryVersions() + ", CLI11 " +
         CLI11_VERSION;
}

int run(int argc, char** argv) {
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
      "  kinvis info blobs.kvs --verify\n"
      "  kinvis render -o ball.mp4\n"
      "  kinvis render bunny.off --preset flock --turntable -o bunny.mp4\n"
      "Exit codes: 0 ok, 1 internal error, 2 bad command line, 3 bad input, 4 output problem,\n"
      "  5 memory limit or disk too small, 130 cancelled.");

  // --- preprocess ---
  PreprocessCommand preprocess;
  std::vector<std::int64_t> dims;
  std::vector<double> spacing, origin, range;
  std::string type, endian = "little", memoryLimit = "2G", compressor = "lz4";
  bool quiet = false, plain = false, noSmooth = false;
  auto* pre =
      app.add_subcommand("preprocess", "Brick a scalar volume into a multiresolution store");
  std::string generateShape;
  pre->add_option("input", preprocess.volume.input,
                  std::string("Volume to read: ") + supportedVolumeFormats() + "; - is stdin");
  pre->add_option("--generate", generateShape,
                  "Instead of an input: a procedural volume (" + proceduralShapeNames() +
                      ") of --dims and --type, computed as it is bricked (any size, no raw file)");
  pre->add_option("-o,--output", preprocess.options.outputPath, "Store to write (e.g. data.kvs)")
      ->required();
  pre->add_option("--dims", dims, "Raw input: dimensions X Y Z")->expected(3);
  pre->add_option("--type", type, "Raw input: u8|i8|u16|i16|u32|i32|f32|f64");
  pre->add_option("--spacing", spacing, "Voxel spacing X Y Z (overrides the file's)")->expected(3);
  pre->add_option("--origin", origin, "World position of voxel 0 (overrides the file's)")
      ->expected(3);
  pre->add_option("--endian", endian, "Raw input: little|big")
      ->check(CLI::IsMember({"little", "big"}));
  pre->add_option("--header-bytes", preprocess.volume.raw.headerBytes, "Raw input: bytes to skip");
  pre->add_option("--grid", preprocess.volume.gridName, "OpenVDB input: grid name");
  pre->add_option("--tf", preprocess.transferFunctionPath,
                  "Transfer function: ParaView JSON preset or 'value opacity' lines");
  pre->add_option("--range", range, "Data range MIN MAX (skips the range scan)")->expected(2);
  pre->add_option("--brick-size", preprocess.options.brickSize, "Brick edge in samples")
      ->capture_default_str();
  pre->add_option("--memory-limit", memoryLimit, "Peak memory bound, e.g. 512M, 2G")
      ->capture_default_str();
  pre->add_option("--temp-dir", preprocess.options.tempDir, "Folder for scratch files");
  pre->add_option("--compressor", compressor, "Blosc compressor")
      ->check(CLI::IsMember({"blosclz", "lz4", "lz4hc", "zlib", "zstd"}))
      ->capture_default_str();
  pre->add_option("--clevel", preprocess.options.compression.level, "Blosc level 0-9")
      ->check(CLI::Range(0, 9))
      ->capture_default_str();
  pre->add_flag("--no-smooth", noSmooth, "Differentiate the raw data without pre-smoothing");
  pre->add_flag("--force", preprocess.options.force, "Replace an existing store");
  pre->add_flag("--resume", preprocess.options.resume, "Continue an interrupted run");
  pre->add_flag("--json", preprocess.json, "Progress and result as JSON lines on stdout");
  pre->add_flag("--plain", plain, "Plain progress lines even on a terminal");
  pre->add_flag("-q,--quiet", quiet, "No progress output");
  pre->add_option("--stop-after-tiles", preprocess.options.stopAfterTiles,
                  "Testing: stop as if interrupted after N tiles")
      ->group("");

  // --- info ---
  InfoCommand info;
  auto* infoCommand = app.add_subcommand("info", "Describe a store; --verify checks every brick");
  infoCommand->add_option("store", info.store, "Store file")->required();
  infoCommand->add_flag("--json", info.json, "One JSON object on stdout");
  infoCommand->add_flag("--verify", info.verify, "Verify every chunk's checksum and decoding");

  // --- generate ---
  GenerateCommand generate;
  std::string size = "128x128x128", shape = "blobs", generateType = "u16";
  std::vector<double> generateSpacing;
  auto* gen = app.add_subcommand("generate", "Stream a procedural test volume to a raw file");
  gen->add_option("-o,--output", generate.output, "Raw file to write, - for stdout")->required();
  gen->add_option("--size", size, "Dimensions XxYxZ")->capture_default_str();
  gen->add_option("--shape", shape, "sphere|cylinder|torus|blobs")
      ->check(CLI::IsMember({"sphere", "cylinder", "torus", "blobs"}))
      ->capture_default_str();
  gen->add_option("--type", generateType, "u8|i8|u16|i16|u32|i32|f32|f64")->capture_default_str();
  gen->add_option("--spacing", generateSpacing, "Voxel spacing X Y Z")->expected(3);
  gen->add_option("--seed", generate.params.seed, "Seed for blobs")->capture_default_str();
  gen->add_flag("--force", generate.force, "Replace an existing file");

  // --- render ---
  RenderCommand render;
  std::string renderSize, camera;
  float turntable = 0;
  std::string presetNames;
  for (std::string_view name : builtInPresetNames())
    presetNames += (presetNames.empty() ? "" : ", ") + std::string(name);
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
  ren->add_option(
      "--preset", render.preset,
      "A built-in preset (" + presetNames + ") or a JSON file, e.g. one written by a run");
  // A later flag overrides an earlier one of the same name, so a script can append to a base
  // command line. --size, --camera and --turntable are applied before the settings' own flags
  // (--output-width, --camera-azimuth, ...), which therefore win over them.
  ren->add_option("--size", renderSize, "Image size WxH (output.width, output.height)")
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  ren->add_option("--camera", camera, "View AZIMUTH,ELEVATION[,MARGIN] in degrees")
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  ren->add_flag("--turntable", turntable,
                "Orbit the camera: --turntable for one full turn, --turntable=N for N turns");
  ren->add_flag("--force", render.force, "Replace an existing output and preset file");
  std::string cacheBudget = "1G";
  ren->add_option("--cache-budget", cacheBudget,
                  "Stores: memory the resident bricks may take (e.g. 512M, 4G)")
      ->capture_default_str();
  ren->add_option("--stats", render.statsPath,
                  "Stores: write per-frame brick cache statistics to FILE (JSON lines)");
  ren->add_flag("--reproducible", render.reproducible,
                "Stores: each step waits for the bricks it asks for, so every run gives the same "
                "frames (when they fit the cache)");
  ren->add_flag("-q,--quiet", quiet, "No progress output");
  SettingFlags settingFlags(ren);
  RenderSettings defaults;
  visitSettings(defaults, settingFlags);

  // --- bench ---
  BenchCommand bench;
  std::string benchBudget = "1G", benchSize = "640x360";
  auto* benchCommand = app.add_subcommand(
      "bench", "Measure frame time, I/O, hit rate and peak RSS of a store at a particle budget");
  benchCommand->add_option("store", bench.store, "Store made by `kinvis preprocess`")->required();
  benchCommand->add_option("--particles", bench.particles, "Particle budget")
      ->capture_default_str();
  benchCommand->add_option("--frames", bench.frames, "Frames measured")->capture_default_str();
  benchCommand->add_option("--warmup-frames", bench.warmupFrames, "Frames run before measuring")
      ->capture_default_str();
  benchCommand->add_option("--cache-budget", benchBudget, "Memory the resident bricks may take")
      ->capture_default_str();
  benchCommand->add_option("--size", benchSize, "Frame size WxH")->capture_default_str();
  benchCommand->add_option("--level", bench.level, "Finest store level sampled; -1: automatic")
      ->capture_default_str();
  benchCommand->add_flag("--json", bench.json, "The result as one JSON object on stdout");
  benchCommand->add_flag("-q,--quiet", quiet, "No progress output");

  for (auto* command : {infoCommand, gen, ren, benchCommand})
    command->add_flag("--plain", plain, "Plain progress lines");
  gen->add_flag("-q,--quiet", quiet, "No progress output");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? 0 : static_cast<int>(ExitCode::kUsage);
  }
  installInterruptHandlers();

  if (pre->parsed()) {
    if (preprocess.volume.input.empty() == generateShape.empty())
      throw UsageError("preprocess needs an input file or --generate SHAPE (one of them)");
    if (!generateShape.empty()) {
      const auto generatedShape = parseProceduralShape(generateShape);
      if (!generatedShape)
        throw UsageError("--generate: unknown shape '" + generateShape + "'",
                         "one of " + proceduralShapeNames());
      if (dims.empty()) throw UsageError("--generate needs --dims X Y Z");
      ProceduralParams params;
      params.shape = *generatedShape;
      params.dims = Index3{dims[0], dims[1], dims[2]};
      if (!type.empty()) {
        const auto parsed = parseScalarType(type);
        if (!parsed) throw UsageError("unknown --type '" + type + "'");
        params.type = *parsed;
      }
      if (!spacing.empty()) params.spacing = Vec3d{spacing[0], spacing[1], spacing[2]};
      if (!origin.empty()) params.origin = Vec3d{origin[0], origin[1], origin[2]};
      preprocess.generated = params;
    }
    if (!dims.empty()) preprocess.volume.raw.dims = Index3{dims[0], dims[1], dims[2]};
    if (!type.empty()) {
      preprocess.volume.raw.type = parseScalarType(type);
      if (!preprocess.volume.raw.type) throw UsageError("unknown --type '" + type + "'");
    }
    if (!spacing.empty()) preprocess.volume.spacing = Vec3d{spacing[0], spacing[1], spacing[2]};
    if (!origin.empty()) preprocess.volume.origin = Vec3d{origin[0], origin[1], origin[2]};
    if (!range.empty()) {
      if (!(range[0] < range[1])) throw UsageError("--range needs MIN < MAX");
      preprocess.options.valueRange = std::make_pair(range[0], range[1]);
    }
    preprocess.volume.raw.endian = endian == "big" ? Endian::kBig : Endian::kLittle;
    preprocess.options.memoryLimit = parseByteSize(memoryLimit, "--memory-limit");
    // Brick buffers of 50-400 KiB are made and freed thousands of times a second; keeping them
    // on the heap instead of fresh mmaps saves page faults (about 10 % of preprocessing). The
    // thresholds scale with the memory limit so that retained free memory stays a small part
    // of it.
    const auto threshold = static_cast<int>(
        std::clamp<std::uint64_t>(preprocess.options.memoryLimit / 32, 128 << 10, 64 << 20));
    mallopt(M_MMAP_THRESHOLD, threshold);
    mallopt(M_TRIM_THRESHOLD, 2 * threshold);
    const char* names[] = {"blosclz", "lz4", "lz4hc", "snappy", "zlib", "zstd"};
    for (int code = 0; code < 6; ++code)
      if (compressor == names[code]) preprocess.options.compression.compressor = code;
    preprocess.options.fields.smooth = !noSmooth;
    preprocess.progressStyle = styleFor(quiet, plain);
    return runPreprocess(preprocess);
  }
  if (benchCommand->parsed()) {
    bench.cacheBudget = parseByteSize(benchBudget, "--cache-budget");
    char tail = 0;
    if (std::sscanf(benchSize.c_str(), "%dx%d%c", &bench.width, &bench.height, &tail) != 2 ||
        bench.width < 16 || bench.height < 16)
      throw UsageError("--size: not a size of at least 16x16: '" + benchSize + "'");
    bench.progressStyle = styleFor(quiet, plain);
    return runBench(bench);
  }
  if (ren->parsed()) {
    if (!renderSize.empty()) {
      int width = 0, height = 0;
      char tail = 0;
      if (std::sscanf(renderSize.c_str(), "%dx%d%c", &width, &height, &tail) != 2)
        throw UsageError("--size: not a size: '" + renderSize + "'",
                         "write it as WxH, e.g. 1280x720");
      render.settings.emplace_back("output.width", std::to_string(width));
      render.settings.emplace_back("output.height", std::to_string(height));
    }
    if (!camera.empty()) {
      const char* keys[] = {"camera.azimuth", "camera.elevation", "camera.margin"};
      std::size_t begin = 0;
      int parts = 0;
      for (std::size_t comma = camera.find(','); comma != std::string::npos;
           comma = camera.find(',', comma + 1))
        ++parts;
      if (parts < 1 || parts > 2)
        throw UsageError("--camera: '" + camera + "' is not AZIMUTH,ELEVATION[,MARGIN]",
                         "for example --camera 30,20 or --camera 30,20,1.2");
      for (int part = 0; part <= parts; ++part) {
        const std::size_t comma = camera.find(',', begin);
        render.settings.emplace_back(keys[part], camera.substr(begin, comma - begin));
        begin = comma + 1;
      }
    }
    if (ren->count("--turntable") > 0)
      render.settings.emplace_back("camera.turntable", std::to_string(turntable));
    for (auto& entry : settingFlags.given()) render.settings.push_back(std::move(entry));
    render.progressStyle = styleFor(quiet, plain);
    render.cacheBudget = parseByteSize(cacheBudget, "--cache-budget");
    return runRender(render);
  }
  if (infoCommand->parsed()) {
    info.progressStyle = styleFor(false, plain);
    return runInfo(info);
  }
  generate.params.dims = parseSize(size);
  generate.params.shape = *parseProceduralShape(shape);
  const auto parsedType = parseScalarType(generateType);
  if (!parsedType) throw UsageError("unknown --type '" + generateType + "'");
  generate.params.type = *parsedType;
  if (!generateSpacing.empty())
    generate.params.spacing = Vec3d{generateSpacing[0], generateSpacing[1], generateSpacing[2]};
  generate.progressStyle = styleFor(quiet, plain);
  return runGenerate(generate);
}

}  // namespace
}  // namespace kinvis::app

int main(int argc, char** argv) {
  using kinvis::ExitCode;
  try {
    return kinvis::app::run(argc, argv);
  } catch (const kinvis::Error& error) {
    std::fprintf(stderr, "kinvis: %s\n", error.what());
    return static_cast<int>(error.code());
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "kinvis: out of memory (try a smaller --memory-limit or --brick-size)\n");
    return static_cast<int>(ExitCode::kResources);
  } catch (const std::exception& error) {
    std::fprintf(stderr, "kinvis: internal error: %s\n", error.what());
    return static_cast<int>(ExitCode::kInternal);
  }
}
