#include "runtime/render/store_scene.h"

#include <algorithm>
#include <cstdio>

#include "base/error.h"

#include "formats/store_transfer.h"
#include "formats/transfer_function.h"

namespace kinvis {

namespace {

Vec3f upAxisOfStore(const store::StoreMetadata& meta) {
  const std::string& axis = meta.source.upAxis;
  if (axis.size() != 2) return {0, 0, 1};
  Vec3f up;
  up[axis[1] - 'x'] = axis[0] == '-' ? -1.0f : 1.0f;
  return up;
}

}  // namespace

StoreScene::~StoreScene() = default;

StoreScene::StoreScene(const std::string& path, const RenderSettings& settings,
                       VolumeParticleSystem::Io io, const Interrupter* interrupter,
                       const TransferFunction* transfer)
    : settings_(settings),
      io_(io),
      interrupter_(interrupter),
      reader_(store::StoreReader::open(path)) {
  const store::StoreMetadata& meta = reader_->metadata();
  cache_ = std::make_unique<BrickCache>(*reader_, settings.cache.budget.bytes, path);
  if (transfer) {
    unshownOpaqueBricks_ = store::unshownOpaqueBricks(*reader_, 0, *transfer);
    transfer_ = *transfer;
    cache_->setTransferFunction(std::make_shared<const TransferFunction>(transfer_));
  } else {
    transfer_ = TransferFunction::fromJson(meta.transferFunction, path);
  }
  // Volumes are z up (the slice axis of CT and MRI), unless the file said otherwise.
  up_ = upAxisOfStore(meta);
  constexpr int kFirstGuess = 8000;
  seed(settings.output.particles > 0 ? settings.output.particles : kFirstGuess);
  Framing framing = framingOf(system_->particles().position, up_);
  // The surfaces' area, as the seeding's spacing estimate gives it: N particles, h apart.
  const double spacing = system_->spacing();
  settings_ = withAutoParticles(
      settings, framing, static_cast<double>(system_->particles().size()) * spacing * spacing);
  if (settings_.output.particles != static_cast<int>(system_->particles().size())) {
    if (interrupter) interrupter->throwIfInterrupted(path);
    seed(settings_.output.particles);
  }
  if (interrupter) interrupter->throwIfInterrupted(path);

  const VolumeContext& wanted = settings.context;
  if (wanted.mode != VolumeContext::kNone) {
    const bool shaded = wanted.mode == VolumeContext::kVolumeRendering && wanted.shaded;
    const int level =
        contextLevel(meta, static_cast<std::uint64_t>(wanted.budgetMiB) << 20, shaded);
    dense_ = readDenseLevel(*reader_, level, path, shaded);
    contextFailures_ = dense_->failures;
  }
  makeContext();
  framing = framingOf(system_->particles().position, up_);
  RenderSettings shown = settings_;
  // A volume's context is drawn from the store, not from a mesh's surface settings.
  shown.surface.visible = wanted.mode == VolumeContext::kIsosurface && settings.surface.visible;
  animation_ = std::make_unique<ParticleAnimation>(*system_, shown, framing, std::nullopt);
  settings_.output.tailFrames = animation_->settings().output.tailFrames;
  settings_.particles.pixelDiameter = animation_->settings().particles.pixelDiameter;
}

void StoreScene::seed(int count) {
  system_.reset();
  system_ = std::make_unique<VolumeParticleSystem>(
      *cache_, settings_.rules, static_cast<std::size_t>(std::max(count, 1)),
      static_cast<std::uint64_t>(settings_.output.seed), io_, interrupter_);
}

void StoreScene::makeContext() {
  // Shading normals do not change with the transfer function: moved into the first texture,
  // then from each texture into the next.
  std::vector<std::array<std::uint8_t, 4>> normals =
      volume_ ? std::move(volume_->normals)
              : (dense_ ? std::move(dense_->normals) : decltype(normals){});
  isosurface_.reset();
  volume_.reset();
  contextDescription_ = "no context";
  if (!dense_) return;
  const VolumeContext& wanted = settings_.context;
  DenseLevel& dense = *dense_;
  if (cache_->transferFunction())
    remapOpacity(dense, cache_->storedBricks(dense.level),
                 reader_->metadata().levels[static_cast<std::size_t>(dense.level)],
                 reader_->metadata().brickSize, transfer_);
  if (wanted.mode == VolumeContext::kIsosurface) {
    float iso = wanted.isoValue;
    if (wanted.isoAuto) {
      std::vector<float> targets(system_->particles().target);
      auto middle = targets.begin() + static_cast<std::ptrdiff_t>(targets.size() / 2);
      std::nth_element(targets.begin(), middle, targets.end());
      iso = *middle;
    }
    // The particles keep to the surface shown, and none is left where it does not reach.
    system_->keepToIsosurface(iso, interrupter_);
    isosurface_ = extractIsosurface(dense, iso);
    char text[160];
    std::snprintf(text, sizeof text, "isosurface %g of level %d (%zu triangles)",
                  static_cast<double>(iso), dense.level, isosurface_->mesh.triangles.size());
    contextDescription_ = text;
  } else {
    VolumeTexture& texture = volume_.emplace();
    texture.dims = dense.dims;
    texture.origin = {static_cast<float>(dense.origin.x), static_cast<float>(dense.origin.y),
                      static_cast<float>(dense.origin.z)};
    texture.spacing = {static_cast<float>(dense.spacing.x), static_cast<float>(dense.spacing.y),
                       static_cast<float>(dense.spacing.z)};
    texture.voxels = volumeColors(dense, transfer_);
    texture.normals = std::move(normals);
    texture.opacityScale = wanted.opacityScale;
    contextDescription_ = "volume rendering of level " + std::to_string(dense.level);
  }
}

void StoreScene::setTransferFunction(const TransferFunction& transfer) {
  const std::shared_ptr<const TransferFunction> before =
      cache_->transferFunction() ? std::make_shared<const TransferFunction>(transfer_) : nullptr;
  cache_->setTransferFunction(std::make_shared<const TransferFunction>(transfer));
  system_->transferChanged();
  if (!system_->hasOpacity()) {
    cache_->setTransferFunction(before);
    system_->transferChanged();
    throw UsageError("the transfer function makes nothing of the store opaque",
                     "raise an opacity point over the values the histogram shows");
  }
  transfer_ = transfer;
  unshownOpaqueBricks_ = store::unshownOpaqueBricks(*reader_, 0, transfer_);
  if (settings_.context.mode == VolumeContext::kIsosurface && settings_.context.isoAuto) {
    // The isosurface shown is where the particles are born: seeded again on the same cache.
    const RenderSettings shown = animation_->settings();
    Framing framing = animation_->framing();
    animation_.reset();
    seed(static_cast<int>(system_->particles().size()));
    makeContext();
    animation_ =
        std::make_unique<ParticleAnimation>(*system_, shown, std::move(framing), std::nullopt);
    return;
  }
  makeContext();
}

}  // namespace kinvis
