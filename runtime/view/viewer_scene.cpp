#include "runtime/view/viewer_scene.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <utility>

#include "base/error.h"
#include "formats/mesh_reader.h"
#include "formats/store.h"
#include "formats/store_inspect.h"
#include "runtime/bricks/brick_cache.h"
#include "runtime/bricks/volume_sampler.h"
#include "runtime/particles/mesh_particles.h"
#include "runtime/particles/volume_particles.h"
#include "runtime/render/store_scene.h"
#include "runtime/surface/mesh_curvature.h"
#include "runtime/surface/procedural_mesh.h"

namespace kinvis {

double localVelocityCoherence(std::span<const Vec3f> positions, std::span<const Vec3f> velocities,
                              float cell) {
  struct Sum {
    Vec3d direction{0, 0, 0};
    int count = 0;
  };
  std::map<std::array<std::int64_t, 3>, Sum> cubes;
  for (std::size_t i = 0; i < positions.size() && i < velocities.size(); ++i) {
    const float speed = length(velocities[i]);
    if (!(speed > 0)) continue;
    const std::array<std::int64_t, 3> key{
        static_cast<std::int64_t>(std::floor(positions[i].x / cell)),
        static_cast<std::int64_t>(std::floor(positions[i].y / cell)),
        static_cast<std::int64_t>(std::floor(positions[i].z / cell))};
    Sum& sum = cubes[key];
    sum.direction = sum.direction + Vec3d{velocities[i].x / speed, velocities[i].y / speed,
                                          velocities[i].z / speed};
    ++sum.count;
  }
  double weighted = 0;
  std::size_t counted = 0;
  for (const auto& [key, sum] : cubes) {
    if (sum.count < 4) continue;
    weighted += length(sum.direction);  // = count x |mean direction|
    counted += static_cast<std::size_t>(sum.count);
  }
  return counted > 0 ? weighted / static_cast<double>(counted) : 0.0;
}

bool settingNeedsReseed(std::string_view key) {
  static constexpr std::string_view kPrefixes[] = {
      "output.particles", "output.seed", "output.warmup", "volume.level", "context.", "cache."};
  for (std::string_view prefix : kPrefixes)
    if (key.starts_with(prefix)) return true;
  return false;
}

struct ViewerScene::Store {
  std::unique_ptr<StoreScene> scene;
};

ViewerScene::ViewerScene(std::string input, const RenderSettings& settings,
                         std::optional<TransferFunction> transfer, bool reproducible,
                         const Interrupter* interrupter)
    : input_(std::move(input)),
      settings_(settings),
      transfer_(std::move(transfer)),
      reproducible_(reproducible),
      interrupter_(interrupter) {
  if (!input_.empty() && !std::filesystem::exists(input_))
    throw InputError("no such file", input_, "check the path");
  isStore_ = !input_.empty() && store::hasStoreSignature(input_);
  if (!isStore_ && transfer_)
    throw UsageError("--tf: only a store has a scalar to map, and " +
                         (input_.empty() ? std::string("the built-in ball") : input_) +
                         " is a mesh",
                     "give a store made by kinvis preprocess");
  if (!isStore_) {
    TriangleMesh triangles = input_.empty() ? distortedBall() : readMesh(input_);
    try {
      mesh_ = std::make_unique<SurfaceMesh>(SurfaceMesh::build(std::move(triangles)));
    } catch (const InputError& error) {
      if (!error.where().empty()) throw;
      throw InputError(error.problem(), input_.empty() ? "built-in mesh" : input_, error.hint());
    }
    curvature_ = std::make_unique<VertexCurvature>(
        vertexPrincipalCurvatures(*mesh_, {.interrupter = interrupter_}));
    meshRange_ = curvatureRange(*curvature_);
    settings_ = withAutoParticles(settings_, framingOf(*mesh_), mesh_->totalArea());
  }
  build();
}

ViewerScene::~ViewerScene() = default;

void ViewerScene::build() {
  animation_.reset();
  if (isStore_) {
    store_.reset();
    auto store = std::make_unique<Store>();
    store->scene = std::make_unique<StoreScene>(
        input_, settings_,
        reproducible_ ? VolumeParticleSystem::Io::kSync : VolumeParticleSystem::Io::kAsync,
        interrupter_, transfer_ ? &*transfer_ : nullptr);
    const RenderSettings resolved = store->scene->settings();
    settings_.output.particles = resolved.output.particles;
    settings_.particles.pixelDiameter = resolved.particles.pixelDiameter;
    store_ = std::move(store);
    for (const std::string& failure : store_->scene->contextFailures())
      reported_.push_back(failure);
    ++surfaceVersion_;
  } else {
    meshSystem_.reset();
    meshSystem_ = std::make_unique<MeshParticleSystem>(
        *mesh_, curvature_.get(), settings_.rules,
        static_cast<std::size_t>(std::max(settings_.output.particles, 1)),
        static_cast<std::uint64_t>(settings_.output.seed));
    if (surfaceVersion_ == 0) ++surfaceVersion_;
  }
  makeAnimation();
  animation_->warmUp();
  animation_->advanceFrame();
}

void ViewerScene::makeAnimation(std::optional<Framing> given) {
  if (isStore_) {
    StoreScene& scene = *store_->scene;
    RenderSettings shown = settings_;
    shown.surface.visible =
        settings_.context.mode == VolumeContext::kIsosurface && settings_.surface.visible;
    // The store's own animation was made at the store's framing; a new one starts from it.
    Framing framing = given ? std::move(*given) : scene.animation().framing();
    if (animation_ && !given) framing = animation_->framing();
    scene.system().setRules(settings_.rules);
    animation_ = std::make_unique<ParticleAnimation>(scene.system(), shown, std::move(framing),
                                                     std::nullopt);
  } else {
    meshSystem_->setRules(settings_.rules);
    animation_ =
        std::make_unique<ParticleAnimation>(*meshSystem_, settings_, framingOf(*mesh_), meshRange_);
  }
  // What the animation resolved (tails from the camera, the disc size from the frame).
  settings_.output.tailFrames = animation_->settings().output.tailFrames;
  settings_.particles.pixelDiameter = animation_->settings().particles.pixelDiameter;
}

bool ViewerScene::apply(const RenderSettings& wanted, bool reseed) {
  validateSettings(wanted);
  const std::vector<std::string> changed = changedSettings(settings_, wanted);
  if (changed.empty() && !reseed) return false;
  for (const std::string& key : changed)
    reseed = reseed || (settingNeedsReseed(key) && key != "output.particles");
  // The budget alone is reached gradually (advanceFrame); an automatic one (0) is resolved.
  const bool budgetChanged =
      std::find(changed.begin(), changed.end(), "output.particles") != changed.end();
  if (budgetChanged && isStore_ && wanted.output.particles <= 0) reseed = true;
  // A mesh's automatic budget (0) is resolved again; a store resolves its own.
  RenderSettings next = wanted;
  if (!isStore_ && next.output.particles <= 0)
    next = withAutoParticles(next, framingOf(*mesh_), mesh_->totalArea());
  settings_ = next;
  if (reseed) {
    budgetStep_ = 0;
    build();
    return true;
  }
  if (budgetChanged) {
    const std::size_t now = animation_->system().state().position.size();
    const auto target = static_cast<std::size_t>(std::max(settings_.output.particles, 1));
    const std::size_t difference = now > target ? now - target : target - now;
    budgetStep_ = std::max<std::size_t>(1, (difference + kBudgetFrames - 1) / kBudgetFrames);
  }
  // In place: the same animation, its colours, trails and frame count going on.
  RenderSettings shown = settings_;
  if (isStore_)
    shown.surface.visible =
        settings_.context.mode == VolumeContext::kIsosurface && settings_.surface.visible;
  if (isStore_)
    store_->scene->system().setRules(settings_.rules);
  else
    meshSystem_->setRules(settings_.rules);
  animation_->changeSettings(shown);
  settings_.output.tailFrames = animation_->settings().output.tailFrames;
  settings_.particles.pixelDiameter = animation_->settings().particles.pixelDiameter;
  return false;
}

void ViewerScene::advanceFrame() {
  KineticSystem& system =
      *(isStore_ ? static_cast<KineticSystem*>(&store_->scene->system()) : meshSystem_.get());
  const std::size_t now = system.state().position.size();
  const auto target = static_cast<std::size_t>(std::max(settings_.output.particles, 1));
  if (budgetStep_ > 0 && now != target) {
    const std::size_t next = now < target ? std::min(target, now + budgetStep_)
                                          : std::max(target, now - std::min(now, budgetStep_));
    animation_->followResize(system.resize(std::max<std::size_t>(next, 1)));
  }
  if (system.state().position.size() == target) budgetStep_ = 0;
  animation_->advanceFrame();
  if (isStore_) {
    const ContextChange change =
        store_->scene->updateContext(animation_->camera(), settings_.output.height);
    if (change.whole) ++surfaceVersion_;
    if (change.windows) ++windowsVersion_;
  }
}

void ViewerScene::setView(const CameraSettings& camera, int width, int height) {
  settings_.camera = camera;
  settings_.output.width = width;
  settings_.output.height = height;
  animation_->setView(camera, width, height);
}

StoreScene& ViewerScene::storeScene(const char* what) const {
  if (!isStore_)
    throw UsageError(std::string("a mesh has no ") + what + ": only a store has a scalar");
  return *store_->scene;
}

const TransferFunction& ViewerScene::shownTransfer() const {
  return storeScene("transfer function").transferFunction();
}

TransferFunction ViewerScene::ownTransfer() const {
  return TransferFunction::fromJson(storeScene("transfer function").metadata().transferFunction,
                                    input_);
}

bool ViewerScene::showsWithoutDerivedFields() const {
  return storeScene("transfer function").showsWithoutDerivedFields();
}

void ViewerScene::setTransferFunction(const TransferFunction& transfer) {
  StoreScene& scene = storeScene("transfer function");
  // The store's scene may seed its particles again (an isosurface that follows them), so the
  // animation over them goes first and is made again after, at the same framing.
  Framing framing = animation_->framing();
  animation_.reset();
  try {
    scene.setTransferFunction(transfer);
  } catch (...) {
    makeAnimation(std::move(framing));
    animation_->setView(settings_.camera, settings_.output.width, settings_.output.height);
    throw;
  }
  transfer_ = transfer;
  ++surfaceVersion_;
  for (const std::string& failure : scene.contextFailures()) reported_.push_back(failure);
  makeAnimation(std::move(framing));
  animation_->advanceFrame();
  animation_->setView(settings_.camera, settings_.output.width, settings_.output.height);
}

const ViewerScene::Histogram& ViewerScene::histogram() {
  const store::StoreReader& reader = storeScene("histogram of values").reader();
  if (histogram_) return *histogram_;
  const auto& levels = reader.metadata().levels;
  int level = static_cast<int>(levels.size()) - 1;
  for (int l = level; l >= (levels.size() > 1 ? 1 : 0); --l) {
    const Index3 dims = levels[static_cast<std::size_t>(l)].dims;
    if (static_cast<std::uint64_t>(dims.x) * static_cast<std::uint64_t>(dims.y) *
            static_cast<std::uint64_t>(dims.z) >
        kHistogramVoxels)
      break;
    level = l;
  }
  const store::ScalarDistribution distribution = store::scalarDistribution(reader, level, 128);
  Histogram& h = histogram_.emplace();
  h.level = level;
  h.low = distribution.histogramLow;
  h.high = distribution.histogramHigh;
  h.counts = distribution.histogram;
  return h;
}

std::string PickResult::text() const {
  char line[256];
  if (store && level < 0)
    std::snprintf(line, sizeof line, "(%.4g, %.4g, %.4g): no level resident there yet",
                  static_cast<double>(position.x), static_cast<double>(position.y),
                  static_cast<double>(position.z));
  else if (store)
    std::snprintf(line, sizeof line,
                  "(%.4g, %.4g, %.4g): scalar %.4g, |g| %.4g, k1 %.4g, k2 %.4g (level %d)",
                  static_cast<double>(position.x), static_cast<double>(position.y),
                  static_cast<double>(position.z), static_cast<double>(scalar),
                  static_cast<double>(gradientMagnitude), static_cast<double>(k1),
                  static_cast<double>(k2), level);
  else
    std::snprintf(line, sizeof line, "(%.4g, %.4g, %.4g): k1 %.4g, k2 %.4g",
                  static_cast<double>(position.x), static_cast<double>(position.y),
                  static_cast<double>(position.z), static_cast<double>(k1),
                  static_cast<double>(k2));
  return line;
}

PickResult ViewerScene::pick(Vec3f world) {
  PickResult result;
  result.position = world;
  if (isStore_) {
    result.store = true;
    VolumeSampler sampler(store_->scene->cache());
    const VolumeSample sample = sampler.sample({world.x, world.y, world.z});
    result.level = sample.level;
    result.scalar = sample.scalar;
    result.gradientMagnitude = length(sample.gradient);
    result.k1 = sample.k1;
    result.k2 = sample.k2;
    return result;
  }
  // The nearest vertex: a click lands on a face, whose corners are the nearest few.
  const auto positions = mesh_->positions();
  std::size_t nearest = 0;
  float best = std::numeric_limits<float>::max();
  for (std::size_t v = 0; v < positions.size(); ++v) {
    const Vec3f d = positions[v] - world;
    if (dot(d, d) < best) {
      best = dot(d, d);
      nearest = v;
    }
  }
  if (!positions.empty()) {
    result.k1 = curvature_->k1[nearest];
    result.k2 = curvature_->k2[nearest];
  }
  return result;
}

std::string ViewerScene::description() const {
  if (!isStore_) return std::to_string(mesh_->faceCount()) + " faces";
  return store_->scene->contextDescription();
}

const Isosurface* ViewerScene::isosurface() const {
  if (!isStore_ || !store_->scene->isosurface()) return nullptr;
  return &*store_->scene->isosurface();
}
const VolumeTexture* ViewerScene::volume() const {
  if (!isStore_ || !store_->scene->volume()) return nullptr;
  return &*store_->scene->volume();
}
void ViewerScene::contextUploaded() {
  if (isStore_) store_->scene->contextUploaded();
}
void ViewerScene::restoreContext() {
  if (isStore_) store_->scene->restoreContext();
}
BrickCache* ViewerScene::cache() {
  return isStore_ ? &store_->scene->cache() : nullptr;
}
const VolumeParticleSystem* ViewerScene::volumeSystem() const {
  return isStore_ ? &store_->scene->system() : nullptr;
}

std::vector<std::string> ViewerScene::takeFailures() {
  std::vector<std::string> all = std::exchange(reported_, {});
  if (isStore_)
    for (const std::string& failure : store_->scene->cache().failures()) all.push_back(failure);
  std::vector<std::string> fresh;
  for (std::string& failure : all)
    if (seenFailures_.insert(failure).second) fresh.push_back(std::move(failure));
  return fresh;
}

}  // namespace kinvis
