#include "runtime/render/store_scene.h"

#include <algorithm>
#include <cstdio>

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
    : settings_(settings), reader_(store::StoreReader::open(path)) {
  if (transfer) {
    unshownOpaqueBricks_ = store::unshownOpaqueBricks(*reader_, 0, *transfer);
    reader_ = store::withTransferFunction(std::move(reader_), *transfer);
  }
  const store::StoreMetadata& meta = reader_->metadata();
  cache_ = std::make_unique<BrickCache>(*reader_, settings.cache.budget.bytes, path);
  auto seed = [&](int count) {
    system_.reset();
    system_ = std::make_unique<VolumeParticleSystem>(
        *cache_, settings.rules, static_cast<std::size_t>(std::max(count, 1)),
        static_cast<std::uint64_t>(settings.output.seed), io);
  };
  // Volumes are z up (the slice axis of CT and MRI), unless the file said otherwise.
  const Vec3f kVolumeUp = upAxisOfStore(meta);
  constexpr int kFirstGuess = 8000;
  seed(settings.output.particles > 0 ? settings.output.particles : kFirstGuess);
  Framing framing = framingOf(system_->particles().position, kVolumeUp);
  // The surfaces' area, as the seeding's spacing estimate gives it: N particles, h apart.
  const double spacing = system_->spacing();
  settings_ = withAutoParticles(
      settings, framing, static_cast<double>(system_->particles().size()) * spacing * spacing);
  if (settings_.output.particles != static_cast<int>(system_->particles().size())) {
    if (interrupter) interrupter->throwIfInterrupted(path);
    seed(settings_.output.particles);
    framing = framingOf(system_->particles().position, kVolumeUp);
  }
  if (interrupter) interrupter->throwIfInterrupted(path);

  const VolumeContext& wanted = settings.context;
  if (wanted.mode != VolumeContext::kNone) {
    const bool shaded = wanted.mode == VolumeContext::kVolumeRendering && wanted.shaded;
    const int level =
        contextLevel(meta, static_cast<std::uint64_t>(wanted.budgetMiB) << 20, shaded);
    DenseLevel dense = readDenseLevel(*reader_, level, path, shaded);
    contextFailures_ = dense.failures;
    if (wanted.mode == VolumeContext::kIsosurface) {
      float iso = wanted.isoValue;
      if (wanted.isoAuto) {
        std::vector<float> targets(system_->particles().target);
        auto middle = targets.begin() + static_cast<std::ptrdiff_t>(targets.size() / 2);
        std::nth_element(targets.begin(), middle, targets.end());
        iso = *middle;
      }
      // The particles keep to the surface shown, and none is left where it does not reach.
      system_->keepToIsosurface(iso);
      framing = framingOf(system_->particles().position, kVolumeUp);
      isosurface_ = extractIsosurface(dense, iso);
      char text[160];
      std::snprintf(text, sizeof text, "isosurface %g of level %d (%zu triangles)",
                    static_cast<double>(iso), level, isosurface_->mesh.triangles.size());
      contextDescription_ = text;
    } else {
      const TransferFunction colors = TransferFunction::fromJson(meta.transferFunction, path);
      VolumeTexture& texture = volume_.emplace();
      texture.dims = dense.dims;
      texture.origin = {static_cast<float>(dense.origin.x), static_cast<float>(dense.origin.y),
                        static_cast<float>(dense.origin.z)};
      texture.spacing = {static_cast<float>(dense.spacing.x), static_cast<float>(dense.spacing.y),
                         static_cast<float>(dense.spacing.z)};
      texture.voxels = volumeColors(dense, colors);
      texture.normals = std::move(dense.normals);
      texture.opacityScale = wanted.opacityScale;
      contextDescription_ = "volume rendering of level " + std::to_string(level);
    }
  }
  RenderSettings shown = settings_;
  // A volume's context is drawn from the store, not from a mesh's surface settings.
  shown.surface.visible = wanted.mode == VolumeContext::kIsosurface && settings.surface.visible;
  animation_ = std::make_unique<ParticleAnimation>(*system_, shown, framing, std::nullopt);
  settings_.output.tailFrames = animation_->settings().output.tailFrames;
  settings_.particles.pixelDiameter = animation_->settings().particles.pixelDiameter;
}

}  // namespace kinvis
