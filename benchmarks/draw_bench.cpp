// Where a particle frame's draw goes on the renderer this runs on (issue 16: llvmpipe here):
// N lit discs on a sphere filling a 640×360 frame, as `kinvis bench` draws them (4 px, no
// surface), drawn and read back per iteration, with multisampling on (the renderer's default, 4
// samples) or off, and discs of 4 px or 1 px (the second leaves the per-particle costs:
// vertices, point set-up, binning). readBackBenchmark reads a finished frame back alone.
#include <benchmark/benchmark.h>

#include <cmath>
#include <memory>
#include <vector>

#include "base/random.h"
#include "runtime/render/camera.h"
#include "runtime/render/frame_scene.h"
#include "runtime/render/gl/headless_context.h"
#include "runtime/render/gl/renderer.h"

namespace kinvis {
namespace {

constexpr int kWidth = 640, kHeight = 360;

HeadlessContext& context() {
  static const std::unique_ptr<HeadlessContext> instance = std::make_unique<HeadlessContext>();
  return *instance;
}

// `count` particles uniform on the unit sphere, lit from their normals, in one colour with the
// alphas of a running animation (most opaque, some fading).
struct Particles {
  std::vector<Vec3f> positions, normals;
  std::vector<Rgba> colors;
  explicit Particles(std::size_t count) {
    CounterRandom random(16, count, 0);
    for (std::size_t i = 0; i < count; ++i) {
      const float z = random.uniform(-1, 1), phi = random.uniform(0, 6.2831853f);
      const float r = std::sqrt(std::max(0.0f, 1 - z * z));
      const Vec3f p{r * std::cos(phi), r * std::sin(phi), z};
      positions.push_back(p);
      normals.push_back(p);
      colors.push_back({0.9f, 0.6f, 0.2f, i % 10 == 0 ? random.uniform() : 1.0f});
    }
  }
};

FrameScene sceneOf(const Particles& particles, float pixelDiameter) {
  Camera camera;
  camera.fitToBounds({-1, -1, -1}, {1, 1, 1}, static_cast<float>(kWidth) / kHeight);
  FrameScene scene;
  scene.view = camera.viewMatrix();
  scene.projection = camera.projectionMatrix(static_cast<float>(kWidth) / kHeight);
  scene.surface.visible = false;
  scene.particles.positions = particles.positions;
  scene.particles.normals = particles.normals;
  scene.particles.colors = particles.colors;
  scene.particles.style.pixelDiameter = pixelDiameter;
  return scene;
}

// Arguments: particles, MSAA samples (1: off), disc diameter in pixels.
void drawBenchmark(benchmark::State& state) {
  context();
  const Particles particles(static_cast<std::size_t>(state.range(0)));
  const FrameScene scene = sceneOf(particles, static_cast<float>(state.range(2)));
  Renderer renderer(kWidth, kHeight, static_cast<int>(state.range(1)));
  Image image;
  renderer.render(scene, image);
  for (auto _ : state) {
    renderer.render(scene, image);
    benchmark::DoNotOptimize(image.rgba.data());
  }
  state.counters["samples"] = renderer.samples();
  state.SetLabel(context().info().renderer);
}

void readBackBenchmark(benchmark::State& state) {
  context();
  const Particles particles(100000);
  Renderer renderer(kWidth, kHeight, static_cast<int>(state.range(0)));
  Image image;
  renderer.render(sceneOf(particles, 4), image);
  for (auto _ : state) {
    renderer.readBack(image);
    benchmark::DoNotOptimize(image.rgba.data());
  }
}

BENCHMARK(drawBenchmark)
    ->ArgsProduct({{100000, 1000000}, {4, 1}, {4, 1}})
    ->ArgNames({"particles", "msaa", "px"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(readBackBenchmark)
    ->Arg(4)
    ->ArgNames({"msaa"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace kinvis

BENCHMARK_MAIN();
