// `kinvis bench STORE`: the design's headline claim measured (issue 4). A fixed particle budget
// streams a store's bricks through the cache while the particles are simulated and drawn
// headless; after warm-up it times each frame (simulation and drawing apart) and counts the
// cache's traffic, then reports medians, I/O per frame, the hit rate and the process's peak
// RSS next to the cache budget. One store per process, so the peak RSS is that store's.
// benchmarks/volume_bench.py runs the matrix and writes benchmarks/README.md's figures.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <future>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include <tbb/global_control.h>
#include <tbb/info.h>
#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "base/error.h"
#include "base/interrupt.h"
#include "base/memory_usage.h"
#include "base/progress.h"
#include "base/timing.h"
#include "formats/store.h"
#include "runtime/bricks/brick_cache.h"
#include "runtime/particles/volume_particles.h"
#include "runtime/render/camera_path.h"
#include "runtime/render/frame_scene.h"
#include "runtime/render/gl/headless_context.h"
#include "runtime/render/gl/renderer.h"
#include "runtime/render/particle_animation.h"
#include "runtime/render/render_settings.h"
#include "runtime/render/store_scene.h"

namespace kinvis::app {
namespace {

double percentile(std::vector<double> values, double p) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  const double at = p / 100 * static_cast<double>(values.size() - 1);
  const auto low = static_cast<std::size_t>(at);
  const std::size_t high = std::min(low + 1, values.size() - 1);
  return values[low] + (at - static_cast<double>(low)) * (values[high] - values[low]);
}

// Issue 15's fly-in: from `overview` (resolved) down to the particle nearest its eye, turning
// to look along that surface's normal, to the distance where level 0's voxels span two pixels
// at the pixel error (so that level 0 is wanted on whatever is in view up to twice as far as
// the region, as on a curved surface's flanks), over the first four fifths of `frames`, the
// rest held. The zoom is even in the logarithm of the distance, eased in and out, and the point
// looked at moves towards the region as the distance shrinks, so the region keeps its place on
// screen as it grows.
CameraPath flyInPath(const ParticleAnimation& animation, const VolumeParticleSystem& system,
                     const store::StoreMetadata& meta, const RenderSettings& settings, int frames) {
  const CameraSettings overview = animation.resolvedCamera(settings.camera);
  const Camera camera = animation.camera();
  const VolumeParticles& p = system.particles();
  Vec3f region = overview.target, normal = normalize(camera.position - overview.target);
  float nearest = std::numeric_limits<float>::max();
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.level[i] < 0 || !(p.opacity[i] > 0) || !(length(p.normal[i]) > 0)) continue;
    const float distance = length(p.position[i] - camera.position);
    if (distance < nearest) {
      nearest = distance;
      region = p.position[i];
      normal = p.normal[i] * (dot(p.normal[i], camera.position - p.position[i]) < 0 ? -1.0f : 1.0f);
    }
  }
  // The normal as an azimuth and elevation about the run's up axis (viewBasis inverted), the
  // azimuth taken the short way round from the overview's.
  const Vec3f up = upAxis(settings.camera.up, animation.framing().up);
  const Vec3f right = std::abs(up.x) > 0.5f ? Vec3f{0, 1, 0} : Vec3f{1, 0, 0};
  const Vec3f front = cross(right, up);
  constexpr float kDegrees = 180 / std::numbers::pi_v<float>;
  const float elevation = std::asin(std::clamp(dot(normal, up), -1.0f, 1.0f)) * kDegrees;
  float azimuth = std::atan2(dot(normal, right), dot(normal, front)) * kDegrees;
  azimuth += 360 * std::round((overview.azimuthDegrees - azimuth) / 360);
  const float tanHalf = std::tan(0.5f * camera.verticalFovRadians);
  const float focal = static_cast<float>(settings.output.height) / (2 * tanHalf);
  const float error =
      settings.rules.volume.lodPixelError > 0 ? settings.rules.volume.lodPixelError : 1;
  const auto& spacing = meta.levels[0].spacing;
  const auto voxel = static_cast<float>(std::min({spacing.x, spacing.y, spacing.z}));
  const float end = std::min(0.5f * voxel * focal / error, overview.distance);
  const int flying = std::max(1, frames * 4 / 5);
  std::vector<CameraPath::Keyframe> keys;
  for (int k = 0; k <= flying; ++k) {
    const double u = static_cast<double>(k) / flying;
    const auto eased = static_cast<float>(u * u * (3 - 2 * u));
    CameraSettings c = overview;
    c.distance = static_cast<float>(overview.distance * std::pow(end / overview.distance, eased));
    const float share =
        overview.distance > end ? (c.distance - end) / (overview.distance - end) : 0;
    c.target = region + (overview.target - region) * share;
    c.azimuthDegrees = overview.azimuthDegrees + (azimuth - overview.azimuthDegrees) * eased;
    c.elevationDegrees =
        overview.elevationDegrees + (elevation - overview.elevationDegrees) * eased;
    keys.push_back({static_cast<double>(k), c});
  }
  return CameraPath(std::move(keys), CameraPath::Interpolation::kLinear, "--fly-in");
}

}  // namespace

int runBench(const BenchCommand& command) {
  if (command.warmupFrames < 0) throw UsageError("--warmup-frames must not be negative");
  if (command.flyIn && !command.cameraPathPath.empty())
    throw UsageError("--fly-in and --camera-path both give the camera's path: choose one");
  const RenderSettings settings =
      resolveSettings(benchDefaults(), command.preset, command.settings);
  std::optional<CameraPath> path;
  if (!command.cameraPathPath.empty()) path = CameraPath::read(command.cameraPathPath, settings);
  const OutputSettings& out = settings.output;
  CommandProgress progress(command.progressStyle);
  const auto startup = std::chrono::steady_clock::now();
  StoreScene scene(command.store, settings, VolumeParticleSystem::Io::kAsync,
                   progress.interrupter());
  const store::StoreMetadata& meta = scene.metadata();
  BrickCache& cache = scene.cache();
  VolumeParticleSystem& system = scene.system();
  ParticleAnimation& animation = scene.animation();
  HeadlessContext context;
  Renderer renderer(out.width, out.height);
  uploadContext(scene, renderer, {.whole = true});
  const double startupSeconds = secondsSince(startup);
  const std::uint64_t budget = cache.budgetBytes();

  Image image;
  std::uint64_t evictionsReleased = 0;
  // One frame: its step, then its draw. With overlap the step is the next frame's, run on
  // another thread while this one (stepped before) is drawn from a snapshot of the particles,
  // so the frames are the ones a serial run draws, and a frame's time is its wall time.
  // `readStep` runs while the frame's step is the last one, before the next starts.
  FrameSnapshot snapshot;
  bool stepped = false;  // the animation holds a frame not drawn yet
  double pendingSimulate = 0;
  // `overlapNext` false: no step is left running (the last frame, or before the camera's path
  // is set).
  auto frame = [&](double* simulate, double* draw, double* wall, bool overlapNext,
                   const auto& readStep) {
    progress.throwIfCancelled("bench");
    const auto start = std::chrono::steady_clock::now();
    if (!stepped) {
      animation.advanceFrame();
      pendingSimulate = secondsSince(start);
    }
    const double simulated = pendingSimulate;
    readStep();
    const auto afterStep = std::chrono::steady_clock::now();
    // The context's windows as the view moves: built on a thread of their own, uploaded here
    // (timed with the draw).
    const ContextChange change = scene.updateContext(animation.camera(), out.height);
    if (change) uploadContext(scene, renderer, change);
    if (!command.overlap || !overlapNext) {
      renderer.render(animation.scene(), image);
      stepped = false;
    } else {
      snapshot.take(animation.scene());
      // Joined before anything else touches the animation, also when drawing throws (the
      // future's destructor waits).
      std::future<void> next = std::async(std::launch::async, [&] {
        const auto stepStart = std::chrono::steady_clock::now();
        animation.advanceFrame();
        pendingSimulate = secondsSince(stepStart);
      });
      renderer.render(snapshot.scene(), image);
      next.get();
      stepped = true;
    }
    // Part of the frame's cost when bricks are being replaced, so it is timed with the draw.
    releaseEvictedMemory(cache.statistics().evictions, evictionsReleased);
    if (simulate) *simulate = simulated;
    if (draw) *draw = secondsSince(afterStep);
    if (wall) *wall = secondsSince(start);
  };
  const auto noStep = [] {};
  progress.beginStage("warm-up", static_cast<std::uint64_t>(command.warmupFrames), "frames");
  for (int f = 0; f < command.warmupFrames; ++f) {
    frame(nullptr, nullptr, nullptr, f + 1 < command.warmupFrames, noStep);
    progress.advance(1);
  }
  progress.endStage();
  if (command.flyIn) path = flyInPath(animation, system, meta, settings, out.frames);
  if (path) animation.setCameraPath(*path);

  std::vector<double> frameSeconds, simulateSeconds, drawSeconds, bytesPerFrame;
  // Per frame (issue 15): of the particles in view, the share at (or finer than) the level the
  // view wants and the share at level 0; the frame's hit rate and the resident bytes after it.
  std::vector<double> visibleWanted, visibleFinest, frameHitRate, residentBytes;
  std::vector<std::uint64_t> visibleCounts;
  std::vector<std::uint64_t> births, birthsInView, offViewDeaths;
  std::vector<std::vector<std::size_t>> visibleLevels, keptBricks;
  // The phases of each frame's last step.
  std::vector<double> sampleSeconds, neighborSeconds, moveSeconds, lifetimeSeconds;
  std::uint64_t fineSamples = 0, coarserSamples = 0, wantedSamples = 0, sampled = 0;
  std::vector<std::uint64_t> levelSamples(meta.levels.size(), 0);
  const BrickCacheStatistics before = cache.statistics();
  BrickCacheStatistics last = before;
  progress.beginStage("measure", static_cast<std::uint64_t>(out.frames), "frames");
  for (int f = 0; f < out.frames; ++f) {
    // The frame's step's statistics, read before the next step starts.
    const auto readStep = [&] {
      const BrickCacheStatistics now = cache.statistics();
      bytesPerFrame.push_back(static_cast<double>(now.bytesRead - last.bytesRead));
      frameHitRate.push_back(hitRate(now.hits - last.hits, now.misses - last.misses));
      residentBytes.push_back(static_cast<double>(now.residentBytes));
      last = now;
      const VolumeStepStatistics& step = system.lastStep();
      const auto visible = static_cast<double>(std::max<std::size_t>(step.visibleParticles, 1));
      visibleCounts.push_back(step.visibleParticles);
      births.push_back(step.births);
      birthsInView.push_back(step.birthsInView);
      offViewDeaths.push_back(step.offViewDeaths);
      visibleLevels.push_back(step.visibleLevelSamples);
      keptBricks.push_back(step.keptBricks);
      visibleWanted.push_back(static_cast<double>(step.visibleWantedSamples) / visible);
      visibleFinest.push_back(step.visibleLevelSamples.empty()
                                  ? 0.0
                                  : static_cast<double>(step.visibleLevelSamples[0]) / visible);
      sampleSeconds.push_back(step.sampleSeconds);
      neighborSeconds.push_back(step.gridSeconds);
      moveSeconds.push_back(step.moveSeconds);
      lifetimeSeconds.push_back(step.lifetimeSeconds);
      fineSamples += step.fineSamples;
      coarserSamples += step.coarserSamples;
      wantedSamples += step.wantedSamples;
      for (std::size_t l = 0; l < step.levelSamples.size() && l < levelSamples.size(); ++l) {
        levelSamples[l] += step.levelSamples[l];
        sampled += step.levelSamples[l];
      }
    };
    double simulate = 0, draw = 0, wall = 0;
    frame(&simulate, &draw, &wall, f + 1 < out.frames, readStep);
    frameSeconds.push_back(wall);
    simulateSeconds.push_back(simulate);
    drawSeconds.push_back(draw);
    progress.advance(1);
  }
  progress.endStage();
  const BrickCacheStatistics after = cache.statistics();
  const std::uint64_t hits = after.hits - before.hits, misses = after.misses - before.misses;
  const std::uint64_t peakRss = peakRssBytes();

  const store::LevelGeometry& fine = meta.levels[0];
  const double voxels = static_cast<double>(fine.dims.x) * static_cast<double>(fine.dims.y) *
                        static_cast<double>(fine.dims.z);
  nlohmann::ordered_json result;
  result["store"] = command.store;
  result["dims"] = {fine.dims.x, fine.dims.y, fine.dims.z};
  result["raw_bytes"] = voxels * static_cast<double>(scalarTypeSize(meta.source.type));
  result["particles"] = out.particles;
  result["level"] = system.level();
  result["frame_size"] = {out.width, out.height};
  result["warmup_frames"] = command.warmupFrames;
  result["frames"] = out.frames;
  result["startup_seconds"] = startupSeconds;
  result["frame_ms_median"] = 1e3 * percentile(frameSeconds, 50);
  result["frame_ms_p10"] = 1e3 * percentile(frameSeconds, 10);
  result["frame_ms_p90"] = 1e3 * percentile(frameSeconds, 90);
  result["frame_ms_p99"] = 1e3 * percentile(frameSeconds, 99);
  result["context"] = scene.contextDescription();
  result["context_peak_bytes"] = scene.peakContextBytes();
  result["context_budget_bytes"] = std::uint64_t(scene.settings().context.budgetMiB) << 20;
  result["camera"] = command.flyIn ? "fly-in" : path ? command.cameraPathPath : "static";
  result["overlap"] = command.overlap;
  // The threads the run's parallel work may use: `--threads` or every core, whichever is less.
  result["threads"] =
      std::min(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism),
               static_cast<std::size_t>(std::max(tbb::info::default_concurrency(), 1)));
  result["simulate_ms_median"] = 1e3 * percentile(simulateSeconds, 50);
  result["draw_ms_median"] = 1e3 * percentile(drawSeconds, 50);
  result["step_phases_ms_median"] = {{"sample", 1e3 * percentile(sampleSeconds, 50)},
                                     {"neighbors", 1e3 * percentile(neighborSeconds, 50)},
                                     {"move", 1e3 * percentile(moveSeconds, 50)},
                                     {"lifetimes", 1e3 * percentile(lifetimeSeconds, 50)}};
  result["hit_rate"] = hitRate(hits, misses);
  result["bytes_read_per_frame_mean"] =
      static_cast<double>(after.bytesRead - before.bytesRead) / out.frames;
  result["bytes_read_per_frame_max"] =
      *std::max_element(bytesPerFrame.begin(), bytesPerFrame.end());
  result["loads"] = after.loads - before.loads;
  result["evictions"] = after.evictions - before.evictions;
  result["fine_sample_share"] =
      fineSamples + coarserSamples > 0
          ? static_cast<double>(fineSamples) / static_cast<double>(fineSamples + coarserSamples)
          : 0.0;
  // Issue 15: the share of samples at the level the view wants there, and the levels in use
  // (samples per level, finest first, over the measured frames' last steps).
  result["wanted_level_share"] =
      sampled > 0 ? static_cast<double>(wantedSamples) / static_cast<double>(sampled) : 0.0;
  result["level_samples"] = levelSamples;
  result["cache_budget_bytes"] = budget;
  result["peak_resident_bytes"] = after.peakResidentBytes;
  result["peak_rss_bytes"] = peakRss;
  result["rss_over_budget_bytes"] = static_cast<double>(peakRss) - static_cast<double>(budget);
  result["visible_level0_share_last"] = visibleFinest.empty() ? 0.0 : visibleFinest.back();
  std::vector<double> frameMs;
  for (double seconds : frameSeconds) frameMs.push_back(1e3 * seconds);
  result["per_frame"] = {{"frame_ms", frameMs},
                         {"visible_particles", visibleCounts},
                         {"births", births},
                         {"births_in_view", birthsInView},
                         {"off_view_deaths", offViewDeaths},
                         {"visible_wanted_share", visibleWanted},
                         {"visible_level0_share", visibleFinest},
                         {"visible_level_samples", visibleLevels},
                         {"kept_bricks", keptBricks},
                         {"bytes_read", bytesPerFrame},
                         {"hit_rate", frameHitRate},
                         {"resident_bytes", residentBytes}};
  if (command.json) {
    std::printf("%s\n", result.dump().c_str());
  } else {
    char line[512];
    std::snprintf(line, sizeof line,
                  "%s: %d particles on level %d: frame %.1f ms median (simulate %.1f, draw %.1f), "
                  "hit rate %.4f, %s read per frame, peak RSS %s with a %s cache budget",
                  command.store.c_str(), out.particles, system.level(),
                  result["frame_ms_median"].get<double>(),
                  result["simulate_ms_median"].get<double>(),
                  result["draw_ms_median"].get<double>(), result["hit_rate"].get<double>(),
                  formatBytes(result["bytes_read_per_frame_mean"].get<double>()).c_str(),
                  formatBytes(static_cast<double>(peakRss)).c_str(),
                  formatBytes(static_cast<double>(budget)).c_str());
    progress.note(line);
  }
  return 0;
}

}  // namespace kinvis::app
