// Simulation step time per rule set and frame time (simulate + render) against the particle
// count, on the built-in distorted ball (issue 3's benchmark; figures in benchmarks/README.md).
// Each benchmark checks its result: every particle must still sit on a face with valid
// barycentrics and the set's speed, or the run reports an error instead of a time.
#include <benchmark/benchmark.h>

#include <malloc.h>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <future>
#include <memory>
#include <string>

#include <tbb/info.h>

#include "runtime/particles/mesh_particles.h"
#include "runtime/render/frame_scene.h"
#include "runtime/render/gl/headless_context.h"
#include "runtime/render/gl/renderer.h"
#include "runtime/render/particle_animation.h"
#include "runtime/surface/mesh_curvature.h"
#include "runtime/surface/procedural_mesh.h"
#include "runtime/surface/surface_walk.h"

namespace kinvis {
namespace {

struct Ball {
  SurfaceMesh mesh = SurfaceMesh::build(distortedBall());
  VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
};
const Ball& ball() {
  static const Ball instance;
  return instance;
}

constexpr int kWarmUpSteps = 60;

enum RuleChoice { kRandom, kCurvature, kFlock, kRepulsion, kDensity, kAll };
const char* const kRuleNames[] = {"random", "curvature", "flock", "repulsion", "density", "all"};

RuleSet rulesFor(int choice) {
  RuleSet rules;
  rules.random.enabled = choice == kRandom || choice == kAll;
  rules.curvature.enabled = choice == kCurvature || choice == kAll;
  rules.flock.enabled = choice == kFlock || choice == kAll;
  rules.preferred.enabled = choice == kAll;
  rules.repulsion.enabled = choice == kRepulsion || choice == kAll;
  rules.density.enabled = choice == kDensity || choice == kAll;
  return rules;
}

bool particlesValid(const MeshParticleSystem& system, const SurfaceMesh& mesh) {
  const MeshParticles& p = system.particles();
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.face[i] >= mesh.faceCount() || !validBarycentric(p.barycentric[i])) return false;
    if (std::abs(length(p.velocity[i]) / system.speed() - 1) > 1e-3f) return false;
  }
  return true;
}

void stepBenchmark(benchmark::State& state) {
  const auto count = static_cast<std::size_t>(state.range(0));
  const int choice = static_cast<int>(state.range(1));
  state.SetLabel(kRuleNames[choice]);
  MeshParticleSystem system(ball().mesh, &ball().curvature, rulesFor(choice), count, 1);
  // Timed in the steady state, not on the uniform start: one second of simulated time (the
  // warm-up `kinvis render` uses) lets the rules clump and spread the particles, which changes
  // neighbour counts and lifetimes.
  for (int warm = 0; warm < kWarmUpSteps; ++warm) system.step(1.0f / 60);
  StepStatistics total;
  for (auto _ : state) {
    const StepStatistics s = system.step(1.0f / 60);
    total.gridSeconds += s.gridSeconds;
    total.neighborSeconds += s.neighborSeconds;
    total.moveSeconds += s.moveSeconds;
    total.lifetimeSeconds += s.lifetimeSeconds;
  }
  // Where a step's time goes, in milliseconds per step.
  const double perStep =
      1000.0 / static_cast<double>(std::max<benchmark::IterationCount>(state.iterations(), 1));
  state.counters["grid_ms"] = total.gridSeconds * perStep;
  state.counters["neighbors_ms"] = total.neighborSeconds * perStep;
  state.counters["move_ms"] = total.moveSeconds * perStep;
  state.counters["lifetimes_ms"] = total.lifetimeSeconds * perStep;
  if (!particlesValid(system, ball().mesh)) state.SkipWithError("a particle left its face");
  state.counters["steps/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["particles"] = static_cast<double>(count);
}

constexpr const char* kAntialiasingNames[] = {"msaa", "fxaa", "off"};

// With `overlap` the next frame's step runs on another thread while a snapshot of this one is
// drawn, as `kinvis render` does by default; without it the frame steps, then draws.
void frame(benchmark::State& state, Antialiasing antialiasing, bool overlap = false) {
  static std::unique_ptr<HeadlessContext> context;
  if (!context) context = std::make_unique<HeadlessContext>();
  RenderSettings settings;
  settings.output.width = 1280;
  settings.output.height = 720;
  settings.output.particles = static_cast<int>(state.range(0));
  settings.particles.pixelDiameter = 4;  // the workload before sizes followed the frame
  settings.rules = rulesFor(kAll);
  settings.surface.antialiasing = antialiasing;
  Renderer renderer(1280, 720);
  renderer.setSurface(ball().mesh);
  MeshParticleSystem system(ball().mesh, &ball().curvature, settings.rules,
                            static_cast<std::size_t>(settings.output.particles),
                            static_cast<std::uint64_t>(settings.output.seed));
  ParticleAnimation animation(system, settings, framingOf(ball().mesh),
                              curvatureRange(ball().curvature));
  Image image;
  animation.advanceFrame();
  renderer.render(animation.scene(), image);
  FrameSnapshot snapshot;
  for (auto _ : state) {
    if (!overlap) {
      animation.advanceFrame();
      renderer.render(animation.scene(), image);
      continue;
    }
    snapshot.take(animation.scene());
    std::future<void> next = std::async(std::launch::async, [&] { animation.advanceFrame(); });
    renderer.render(snapshot.scene(), image);
    next.get();
  }
  if (!particlesValid(system, ball().mesh)) state.SkipWithError("a particle left its face");
  state.counters["frames/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["particles"] = static_cast<double>(settings.output.particles);
  state.SetLabel(
      context->info().renderer + ", " +
      std::string(kAntialiasingNames[static_cast<int>(renderer.antialiasing(antialiasing))]));
}

// Argument: particles; the surface anti-aliased as by default.
void frameBenchmark(benchmark::State& state) {
  frame(state, Antialiasing::kMultisample);
}
// Argument: particles; the next frame stepped while this one is drawn.
void frameOverlapBenchmark(benchmark::State& state) {
  frame(state, Antialiasing::kMultisample, true);
}
// Arguments: particles, anti-aliasing (0 msaa, 1 fxaa, 2 off).
void frameAntialiasingBenchmark(benchmark::State& state) {
  frame(state, static_cast<Antialiasing>(state.range(1)));
}

BENCHMARK(stepBenchmark)
    ->ArgsProduct({{10000, 100000, 1000000},
                   {kRandom, kCurvature, kFlock, kRepulsion, kDensity, kAll}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(frameBenchmark)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(30000)
    ->Arg(100000)
    ->Arg(300000)
    ->Arg(1000000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(frameOverlapBenchmark)
    ->Arg(1000)
    ->Arg(100000)
    ->Arg(1000000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(frameAntialiasingBenchmark)
    ->ArgsProduct({{1000, 100000}, {0, 1, 2}})
    ->ArgNames({"particles", "aa"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace kinvis

int main(int argc, char** argv) {
  // As kinvis itself does (app/main.cpp): without it, the frames' freed llvmpipe buffers can go
  // back to the system every frame and be faulted in again, and the frame benchmarks at 100 000
  // particles came out at 47 or 113 ms from one run to the next.
  mallopt(M_TRIM_THRESHOLD, 64 << 20);
  benchmark::Initialize(&argc, argv);
  std::printf("machine: %d TBB threads; LP_NUM_THREADS=%s\n", tbb::info::default_concurrency(),
              std::getenv("LP_NUM_THREADS") ? std::getenv("LP_NUM_THREADS") : "(unset)");
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
}
