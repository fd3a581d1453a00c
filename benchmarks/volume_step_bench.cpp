// A store's simulation without drawing (issue 16): the frame's steps and their phases at a
// particle budget, and the sampler alone on the particles' cells, at 1 and 2 threads. The store
// is KINVIS_BENCH_STORE (figures in benchmarks/README.md: a generated 512³ torus,
// `kinvis preprocess --generate torus --dims 512 512 512 --type u16 -o torus512.kvs`), seen as
// `kinvis bench` sees it: 640×360, the overview camera, the default rules.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include <tbb/global_control.h>

#include "runtime/bricks/volume_sampler.h"
#include "runtime/particles/volume_particles.h"
#include "runtime/render/particle_animation.h"
#include "runtime/render/render_settings.h"
#include "runtime/render/store_scene.h"

namespace kinvis {
namespace {

std::string storePath() {
  const char* path = std::getenv("KINVIS_BENCH_STORE");
  return path ? path : "";
}

RenderSettings settingsFor(int particles) {
  RenderSettings settings = benchDefaults();
  settings.output.particles = particles;
  return settings;
}

constexpr int kWarmUpFrames = 20;

// Per iteration one frame's simulation (its steps), as `kinvis bench` times it, with the phases
// of each frame's last step.
void volumeFrameBenchmark(benchmark::State& state) {
  if (storePath().empty()) {
    state.SkipWithError("set KINVIS_BENCH_STORE to a store");
    return;
  }
  tbb::global_control threads(tbb::global_control::max_allowed_parallelism,
                              static_cast<std::size_t>(state.range(1)));
  StoreScene scene(storePath(), settingsFor(static_cast<int>(state.range(0))),
                   VolumeParticleSystem::Io::kAsync);
  ParticleAnimation& animation = scene.animation();
  for (int f = 0; f < kWarmUpFrames; ++f) animation.advanceFrame();
  double sample = 0, neighbors = 0, move = 0, lifetimes = 0, births = 0;
  for (auto _ : state) {
    animation.advanceFrame();
    const VolumeStepStatistics& step = scene.system().lastStep();
    sample += step.sampleSeconds;
    neighbors += step.gridSeconds;
    move += step.moveSeconds;
    lifetimes += step.lifetimeSeconds;
    births += static_cast<double>(step.births);
  }
  const double perFrame =
      1000.0 / static_cast<double>(std::max<benchmark::IterationCount>(state.iterations(), 1));
  state.counters["sample_ms"] = sample * perFrame;
  state.counters["neighbors_ms"] = neighbors * perFrame;
  state.counters["move_ms"] = move * perFrame;
  state.counters["lifetimes_ms"] = lifetimes * perFrame;
  state.counters["births"] = births * perFrame / 1000.0;
  state.counters["particles"] = static_cast<double>(scene.system().particles().size());
  state.counters["threads"] = static_cast<double>(state.range(1));
}

// sampleBricks over the cells the particles are in after the warm-up (in their order, which
// keeps neighbours together), each brick loaded first: the sampler's own cost.
void sampleBricksBenchmark(benchmark::State& state) {
  if (storePath().empty()) {
    state.SkipWithError("set KINVIS_BENCH_STORE to a store");
    return;
  }
  tbb::global_control threads(tbb::global_control::max_allowed_parallelism, 1);
  StoreScene scene(storePath(), settingsFor(static_cast<int>(state.range(0))),
                   VolumeParticleSystem::Io::kAsync);
  for (int f = 0; f < kWarmUpFrames; ++f) scene.animation().advanceFrame();
  BrickCache& cache = scene.cache();
  const store::StoreMetadata& meta = cache.metadata();
  const VolumeParticles& p = scene.system().particles();
  std::vector<std::shared_ptr<const store::PackedBrick>> held;
  std::vector<const store::PackedBrick*> fields;
  std::vector<BrickCell> cells;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const int level = std::max<int>(p.level[i], 0);
    const auto cell = locateInLevel(meta.levels[static_cast<std::size_t>(level)], meta.brickSize,
                                    Vec3d{p.position[i].x, p.position[i].y, p.position[i].z}, true);
    if (!cell) continue;
    auto brick = cache.get(level, cell->brick);
    if (!brick) continue;
    fields.push_back(brick.get());
    held.push_back(std::move(brick));
    cells.push_back(*cell);
  }
  std::vector<VolumeSample> out(fields.size());
  for (auto _ : state) {
    sampleBricks(fields, cells, meta.brickSize, nullptr, out);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["ns_per_sample"] = benchmark::Counter(
      static_cast<double>(fields.size()) * static_cast<double>(state.iterations()),
      benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["samples"] = static_cast<double>(fields.size());
}

BENCHMARK(volumeFrameBenchmark)
    ->ArgsProduct({{100000, 1000000}, {1, 2}})
    ->ArgNames({"particles", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(sampleBricksBenchmark)
    ->Arg(100000)
    ->ArgNames({"particles"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace kinvis

BENCHMARK_MAIN();
