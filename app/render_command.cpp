// `kinvis render`: a mesh (or the built-in distorted ball) -> particles -> frames or a movie,
// headless through EGL, with the exact settings written beside the output.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <future>
#include <optional>
#include <set>
#include <string>
#include <string_view>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "base/atomic_file.h"
#include "base/error.h"
#include "base/interrupt.h"
#include "base/progress.h"
#include "base/text_file.h"
#include "formats/file_fingerprint.h"
#include "formats/mesh_reader.h"
#include "formats/movie_writer.h"
#include "formats/open_volume.h"
#include "formats/store.h"
#include "formats/transfer_function.h"
#include "runtime/bricks/brick_cache.h"
#include "runtime/particles/mesh_particles.h"
#include "runtime/particles/volume_particles.h"
#include "runtime/render/gl/headless_context.h"
#include "runtime/render/gl/renderer.h"
#include "runtime/render/particle_animation.h"
#include "runtime/render/render_settings.h"
#include "runtime/render/store_scene.h"
#include "runtime/render/volume_context.h"
#include "runtime/surface/mesh_curvature.h"
#include "runtime/surface/procedural_mesh.h"
#include "runtime/surface/surface_mesh.h"

namespace kinvis::app {
namespace {

namespace fs = std::filesystem;

// movie.mp4 -> movie.preset.json; frames/ -> frames.preset.json, beside the output.
fs::path presetPathFor(const fs::path& output) {
  fs::path base = output;
  if (base.has_filename() == false) base = base.parent_path();
  const std::string extension = base.extension().string();
  if (extension == ".mp4" || extension == ".webm" || extension == ".png") base.replace_extension();
  return base.string() + ".preset.json";
}

// Refuses a job that cannot fit this machine's memory before any work, instead of letting the
// kernel kill it part-way: particles (about 400 bytes each with the simulation's scratch and
// the renderer's buffers), their trails, and the multisampled framebuffer.
void checkMemory(const RenderSettings& settings) {
  const OutputSettings& out = settings.output;
  const double particles = out.particles > 0 ? out.particles : AutoParticles::kMost;
  const double tail = settings.particles.shape == ParticleShape::kPoints ? 0
                      : out.tailFrames > 0                               ? out.tailFrames
                                                                         : 64;
  const double pixels = static_cast<double>(out.width) * out.height;
  const double bytes = particles * (400 + 48 * tail) + pixels * (4 * 8 + 8);
  const double physical = static_cast<double>(::sysconf(_SC_PHYS_PAGES)) *
                          static_cast<double>(::sysconf(_SC_PAGE_SIZE));
  if (physical > 0 && bytes > 0.8 * physical)
    throw ResourceError("the render needs about " + formatBytes(bytes) + " of memory, more than " +
                            "this machine's " + formatBytes(physical) + " allows",
                        {}, "use fewer --particles, a smaller --size or points instead of trails");
}

// The frame loop both inputs share; `beforeDraw` runs after each frame's step, before it is
// drawn, `afterStep` after the step too, before the next one starts (it may read the step's
// statistics). With `overlap` (issue 16) the next frame's step runs on another thread while
// this frame is drawn and written: the renderer draws a snapshot of the particles
// (FrameSnapshot), so the frames are the same as without it, byte for byte.
template <typename BeforeDraw, typename AfterStep>
void renderFrames(ParticleAnimation& animation, Renderer& renderer, FrameSink& sink,
                  Progress& progress, int frames, bool overlap, BeforeDraw&& beforeDraw,
                  AfterStep&& afterStep) {
  animation.warmUp();
  Image image;
  FrameSnapshot snapshot;
  progress.beginStage("render", static_cast<std::uint64_t>(frames), "frames");
  if (frames > 0) {
    progress.throwIfCancelled("render");
    animation.advanceFrame();
    beforeDraw();
  }
  for (int frame = 0; frame < frames; ++frame) {
    afterStep(frame);
    const bool last = frame + 1 == frames;
    if (!overlap) {
      renderer.render(animation.scene(), image);
      sink.write(image);
    } else {
      snapshot.take(animation.scene());
      // Joined before anything else touches the animation, also when drawing or writing
      // throws (the future's destructor waits).
      std::future<void> next;
      if (!last) next = std::async(std::launch::async, [&] { animation.advanceFrame(); });
      renderer.render(snapshot.scene(), image);
      sink.write(image);
      if (next.valid()) next.get();
    }
    progress.advance(1);
    if (last) break;
    progress.throwIfCancelled("render");
    if (!overlap) animation.advanceFrame();
    beforeDraw();
  }
  progress.endStage();
  sink.finish();
}

// Particles on a mesh (or the built-in ball); returns what the summary line says of the input,
// and fills in the automatic settings (particle count and size) as they were resolved.
std::string renderMesh(const RenderCommand& command, RenderSettings& settings,
                       const std::optional<CameraPath>& path, FrameSink& sink, Progress& progress) {
  TriangleMesh triangles = command.input.empty() ? distortedBall() : readMesh(command.input);
  MeshRepairReport report;
  const SurfaceMesh mesh = [&] {
    try {
      return SurfaceMesh::build(std::move(triangles), &report);
    } catch (const InputError& error) {
      // The mesh checks know no file name; the message must name one.
      if (!error.where().empty()) throw;
      throw InputError(error.problem(), command.input.empty() ? "built-in mesh" : command.input,
                       error.hint());
    }
  }();
  if (!report.empty()) progress.note("mesh repaired: " + report.summary());
  const VertexCurvature curvature =
      vertexPrincipalCurvatures(mesh, {.interrupter = progress.interrupter()});
  progress.throwIfCancelled("render");

  settings = withAutoParticles(settings, framingOf(mesh), mesh.totalArea());
  const OutputSettings& out = settings.output;
  HeadlessContext context;
  Renderer renderer(out.width, out.height);
  renderer.setSurface(mesh);
  MeshParticleSystem system(mesh, &curvature, settings.rules,
                            static_cast<std::size_t>(std::max(out.particles, 1)),
                            static_cast<std::uint64_t>(out.seed));
  ParticleAnimation animation(system, settings, framingOf(mesh), curvatureRange(curvature));
  settings.output.tailFrames = animation.settings().output.tailFrames;
  settings.particles.pixelDiameter = animation.settings().particles.pixelDiameter;
  if (path) animation.setCameraPath(*path);
  renderFrames(
      animation, renderer, sink, progress, out.frames, command.overlap, [] {}, [](int) {});
  return std::to_string(mesh.faceCount()) + " faces";
}

// Writes `text` lines to the --stats file as they come, atomically: the file appears, whole,
// when the render completes. Opened before the render starts, so an unwritable path fails
// first.
class StatsFile {
 public:
  StatsFile(const std::string& path, bool force) {
    if (path.empty()) return;
    if (!force && fs::exists(path))
      throw OutputError("the statistics file already exists", path, "use --force to replace it");
    file_.emplace(path);
  }
  void line(const std::string& text) {
    if (file_) file_->write(text + '\n');
  }
  void finish() {
    if (file_) file_->commit();
  }

 private:
  std::optional<AtomicFile> file_;
};

// Particles on the surfaces inside a store, streaming its bricks through the cache.
std::string renderStore(const RenderCommand& command, RenderSettings& settings,
                        const std::optional<TransferFunction>& transfer,
                        const std::optional<CameraPath>& path, FrameSink& sink,
                        Progress& progress) {
  StatsFile stats(command.statsPath, command.force);
  StoreScene scene(
      command.input, settings,
      command.reproducible ? VolumeParticleSystem::Io::kSync : VolumeParticleSystem::Io::kAsync,
      progress.interrupter(), transfer ? &*transfer : nullptr);
  if (scene.unshownOpaqueBricks() > 0)
    progress.note("warning: the transfer function gives opacity to up to " +
                  std::to_string(scene.unshownOpaqueBricks()) + " bricks of " + command.input +
                  " that its own made transparent, so they were not stored and cannot be shown; "
                  "preprocess again with this --tf to see them");
  if (scene.showsWithoutDerivedFields())
    progress.note("warning: the transfer function makes values opaque that " + command.input +
                  "'s own leaves transparent, and the store keeps gradient, curvature and "
                  "direction only near what its own shows, so no particles live there; "
                  "preprocess again with this --tf, or with --derived-fields everywhere, to "
                  "see them");
  settings = scene.settings();
  const OutputSettings& out = settings.output;
  const store::StoreMetadata& meta = scene.metadata();
  BrickCache& cache = scene.cache();
  VolumeParticleSystem& system = scene.system();

  HeadlessContext context;
  Renderer renderer(out.width, out.height);
  uploadContext(scene, renderer, {.whole = true});
  // A bad brick is reported once, though the context and the cache may both read it.
  std::set<std::string> reported;
  for (const std::string& failure : scene.contextFailures())
    if (reported.insert(failure).second) progress.note(failure);

  // The first line also counts what seeding and warm-up loaded.
  BrickCacheStatistics before;
  before.levelHits.assign(meta.levels.size(), 0);
  std::uint64_t evictionsReleased = 0;
  if (path) scene.animation().setCameraPath(*path);
  auto followView = [&] {
    const ContextChange change =
        scene.updateContext(scene.animation().camera(), out.height, /*wait=*/true);
    if (change) uploadContext(scene, renderer, change);
  };
  renderFrames(
      scene.animation(), renderer, sink, progress, out.frames, command.overlap, followView,
      [&](int frame) {
        const BrickCacheStatistics after = cache.statistics();
        releaseEvictedMemory(after.evictions, evictionsReleased);
        for (const std::string& failure : cache.failures())
          if (reported.insert(failure).second) progress.note(failure);
        const VolumeStepStatistics& step = system.lastStep();
        const std::pair<std::string_view, std::int64_t> particles[] = {
            {"fine_level", system.level()},
            {"fine_samples", static_cast<std::int64_t>(step.fineSamples)},
            {"coarser_samples", static_cast<std::int64_t>(step.coarserSamples)},
            {"wanted_level_samples", static_cast<std::int64_t>(step.wantedSamples)},
            {"lost_particles", static_cast<std::int64_t>(step.lostParticles)},
            {"failed_bricks_total", static_cast<std::int64_t>(reported.size())},
            // Issue 15: what the view sees (all zero without levels from the view) and where the
            // births went, as bench reports them.
            {"visible_particles", static_cast<std::int64_t>(step.visibleParticles)},
            {"visible_wanted_samples", static_cast<std::int64_t>(step.visibleWantedSamples)},
            {"lost_births", static_cast<std::int64_t>(step.lostBirths)},
            {"off_view_deaths", static_cast<std::int64_t>(step.offViewDeaths)},
            {"births_in_view", static_cast<std::int64_t>(step.birthsInView)}};
        const StatisticsList lists[] = {{"level_samples", step.levelSamples},
                                        {"visible_level_samples", step.visibleLevelSamples}};
        stats.line(statisticsLine(frame, before, after, particles, lists));
        before = after;
      });
  stats.finish();
  // Issue 13: a render that met damaged bricks says so even with -q (the frames are complete,
  // drawn from coarser levels there, so the exit code stays 0).
  if (!reported.empty())
    std::fprintf(stderr,
                 "kinvis: warning: %zu damaged brick%s of %s %s skipped (particles there sampled "
                 "coarser levels); kinvis info --verify %s lists %s\n",
                 reported.size(), reported.size() == 1 ? "" : "s", command.input.c_str(),
                 reported.size() == 1 ? "was" : "were", command.input.c_str(),
                 reported.size() == 1 ? "it" : "them");
  const BrickCacheStatistics total = cache.statistics();
  // What the context held at most, against its budget, where it has one to show.
  std::string shown = scene.contextDescription();
  if (scene.settings().context.mode != VolumeContext::kNone)
    shown +=
        " (peak " + formatBytes(static_cast<double>(scene.peakContextBytes())) + " of " +
        formatBytes(static_cast<double>(std::uint64_t(scene.settings().context.budgetMiB) << 20)) +
        ")";
  char text[400];
  std::snprintf(text, sizeof text,
                "level %d of %zu, %s; cache: %.1f%% hits, %s read, peak %s of %s", system.level(),
                meta.levels.size(), shown.c_str(), 100.0 * hitRate(total.hits, total.misses),
                formatBytes(static_cast<double>(total.bytesRead)).c_str(),
                formatBytes(static_cast<double>(total.peakResidentBytes)).c_str(),
                formatBytes(static_cast<double>(cache.budgetBytes())).c_str());
  return text;
}

}  // namespace

void uploadContext(StoreScene& scene, Renderer& renderer, const ContextChange& change) {
  if (const auto& surface = scene.isosurface())
    renderer.setSurface(surface->mesh.positions, surface->normals, surface->mesh.triangles);
  if (const auto& volume = scene.volume()) {
    if (change.whole)
      renderer.setVolume(*volume);
    else
      renderer.setVolumeWindows(*volume);
  }
  // The renderer has its copy: the host's go (issue 15: the context's memory within its budget).
  scene.contextUploaded();
}

std::string readPresetFile(const std::string& path) {
  return readTextFile(path, "preset");
}

RenderSettings resolveSettings(RenderSettings base, const std::string& preset,
                               const std::vector<std::pair<std::string, std::string>>& settings) {
  if (!preset.empty()) {
    const std::string_view builtIn = builtInPreset(preset);
    if (!builtIn.empty()) {
      applyPresetJson(base, builtIn, "preset " + preset);
    } else if (fs::is_regular_file(preset)) {
      applyPresetJson(base, readPresetFile(preset), preset);
    } else {
      std::string names;
      for (std::string_view name : builtInPresetNames())
        names += (names.empty() ? "" : ", ") + std::string(name);
      throw UsageError("--preset: no built-in preset or file named '" + preset + "'",
                       "built-in presets: " + names);
    }
  }
  for (const auto& [key, text] : settings) applySettingText(base, key, text);
  validateSettings(base);
  return base;
}

// The preset file written beside an output: the settings, and what they were rendered from, so
// that `--preset FILE` alone renders the same input (kinvis.input; "" is the built-in ball).
std::string presetFileText(const RenderSettings& settings, const std::string& input,
                           const std::optional<TransferFunction>& transfer,
                           const std::optional<CameraPath>& cameraPath) {
  nlohmann::ordered_json file = nlohmann::ordered_json::parse(presetJson(settings));
  nlohmann::ordered_json kinvis = {{"version", KINVIS_VERSION_STRING}, {"input", ""}};
  if (!input.empty()) {
    kinvis["input"] = fs::absolute(input).lexically_normal().string();
    kinvis["input_fingerprint"] = fileFingerprint(input);
  }
  // The function itself, not its file's name: the preset reproduces the run without it.
  if (transfer) kinvis["transfer_function"] = nlohmann::ordered_json::parse(transfer->toJson());
  if (cameraPath) kinvis["camera_path"] = nlohmann::ordered_json::parse(cameraPath->toJson());
  file["kinvis"] = kinvis;
  return file.dump(2) + "\n";
}

// The "kinvis" section of a --preset FILE (what the run it was written beside used), or null:
// a built-in preset, no preset, or a file without one.
nlohmann::json recordedRun(const RenderCommand& command) {
  if (command.preset.empty() || !builtInPreset(command.preset).empty()) return nullptr;
  const nlohmann::json file = nlohmann::json::parse(readPresetFile(command.preset), nullptr, false);
  const auto kinvis = file.find("kinvis");
  if (file.is_discarded() || kinvis == file.end() || !kinvis->is_object()) return nullptr;
  return *kinvis;
}

// --tf FILE, or the transfer function the --preset FILE records.
std::optional<TransferFunction> chosenTransfer(const RenderCommand& command,
                                               const nlohmann::json& recorded) {
  if (!command.transferFunctionPath.empty())
    return readTransferFunction(command.transferFunctionPath);
  if (!recorded.is_object() || !recorded.contains("transfer_function")) return std::nullopt;
  return TransferFunction::fromJson(recorded["transfer_function"].dump(), command.preset);
}

// With --preset FILE and no input: the input FILE was rendered from, when it records one.
std::string recordedInput(const RenderCommand& command, const nlohmann::json& recorded,
                          Progress& progress) {
  if (!command.input.empty() || !recorded.is_object()) return command.input;
  const std::string input = recorded.value("input", "");
  if (input.empty()) return {};
  if (!fs::exists(input))
    throw InputError("the input this preset was rendered from is gone", input,
                     "give the input on the command line");
  if (recorded.value("input_fingerprint", "") != fileFingerprint(input))
    progress.note("warning: " + input + " changed since " + command.preset +
                  " was written from it; the frames will differ");
  return input;
}

std::optional<TransferFunction> presetTransfer(const std::string& presetPath) {
  RenderCommand command;
  command.preset = presetPath;
  return chosenTransfer(command, recordedRun(command));
}

RunSource runSource(const RenderCommand& command, Progress& progress) {
  const nlohmann::json recorded = recordedRun(command);
  RunSource source;
  source.input = recordedInput(command, recorded, progress);
  if (!source.input.empty() && std::filesystem::exists(source.input) &&
      kinvis::store::hasStoreSignature(source.input))
    source.transfer = chosenTransfer(command, recorded);
  else if (!command.transferFunctionPath.empty())
    source.transfer = readTransferFunction(command.transferFunctionPath);
  return source;
}

int runRender(const RenderCommand& request) {
  const auto started = std::chrono::steady_clock::now();
  RenderSettings settings = resolveSettings({}, request.preset, request.settings);
  CommandProgress progress(request.progressStyle);
  RenderCommand command = request;
  const nlohmann::json recorded = recordedRun(request);
  command.input = recordedInput(request, recorded, progress);
  checkMemory(settings);
  const OutputSettings& out = settings.output;
  const fs::path presetPath = presetPathFor(command.output);
  if (!command.force && fs::exists(presetPath))
    throw OutputError("the preset file beside the output already exists", presetPath.string(),
                      "use --force to replace it");
  if (!command.input.empty() && !fs::exists(command.input))
    throw InputError("no such file", command.input, "check the path");
  const bool store = !command.input.empty() && kinvis::store::hasStoreSignature(command.input);
  if (!store && looksLikeVolumeFile(command.input)) {
    const std::string name = fs::path(command.input).filename().string();
    throw InputError("is a volume: render draws meshes and stores", command.input,
                     "preprocess it into a store first, e.g. kinvis preprocess " + command.input +
                         " -o " + name.substr(0, name.find('.')) + ".kvs, then render the store");
  }
  if (!store && (!command.statsPath.empty()))
    throw UsageError("--stats: only a store has brick statistics", command.input);
  if (!store && !command.transferFunctionPath.empty())
    throw UsageError(
        "--tf: only a store has a scalar to map, and " +
            (command.input.empty() ? std::string("the built-in ball") : command.input) +
            " is a mesh",
        "give a store made by kinvis preprocess");
  const std::optional<TransferFunction> transfer =
      store ? chosenTransfer(command, recorded) : std::nullopt;
  if (transfer && !transfer->ignored.empty())
    progress.note("note: " + command.transferFunctionPath + ": not used: " + transfer->ignored);

  // --camera-path FILE, or the path the --preset FILE records.
  std::optional<CameraPath> cameraPath;
  if (!command.cameraPathPath.empty())
    cameraPath = CameraPath::read(command.cameraPathPath, settings);
  else if (recorded.is_object() && recorded.contains("camera_path"))
    cameraPath = CameraPath::fromJson(recorded["camera_path"].dump(), settings, command.preset);

  // Open the output first, so a bad path fails before any work.
  std::unique_ptr<FrameSink> sink = openFrameSink(command.output, out.fps, command.force);
  const std::string input =
      store ? renderStore(command, settings, transfer, cameraPath, *sink, progress)
            : renderMesh(command, settings, cameraPath, *sink, progress);
  writeFileAtomically(presetPath, presetFileText(settings, command.input, transfer, cameraPath));

  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  char line[768];
  std::snprintf(line, sizeof line,
                "rendered %d frames of %dx%d with %d particles on %s in %.1f s -> %s "
                "(settings: %s)",
                out.frames, out.width, out.height, out.particles, input.c_str(), seconds,
                sink->path().string().c_str(), presetPath.string().c_str());
  progress.note(line);
  return 0;
}

}  // namespace kinvis::app
