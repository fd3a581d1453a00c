#include "runtime/render/store_scene.h"

#include <algorithm>
#include <chrono>
#include <cmath>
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
      path_(path),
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
      settings, framing, static_cast<double>(system_->particles().size()) * spacing * spacing,
      settings.rules.volume.viewWeight > 0 ? DensityPer::kScreenArea : DensityPer::kWorldArea);
  if (settings_.output.particles != static_cast<int>(system_->particles().size())) {
    if (interrupter) interrupter->throwIfInterrupted(path);
    seed(settings_.output.particles);
  }
  if (interrupter) interrupter->throwIfInterrupted(path);

  const VolumeContext& wanted = settings.context;
  if (wanted.mode == VolumeContext::kIsosurface) chooseIsoValue();
  framing = framingOf(system_->particles().position, up_);
  RenderSettings shown = settings_;
  // A volume's context is drawn from the store, not from a mesh's surface settings.
  shown.surface.visible = wanted.mode == VolumeContext::kIsosurface && settings.surface.visible;
  animation_ = std::make_unique<ParticleAnimation>(*system_, shown, framing, std::nullopt);
  settings_.output.tailFrames = animation_->settings().output.tailFrames;
  settings_.particles.pixelDiameter = animation_->settings().particles.pixelDiameter;
  // The first context: the finest level that fits whole, as no view has seen the particles
  // yet (updateContext adds windows where the view wants them).
  if (wanted.mode != VolumeContext::kNone) {
    adopt(build(planFor(nullptr), false));
    pending_ = {};
  }
}

void StoreScene::seed(int count) {
  system_.reset();
  system_ = std::make_unique<VolumeParticleSystem>(
      *cache_, settings_.rules, static_cast<std::size_t>(std::max(count, 1)),
      static_cast<std::uint64_t>(settings_.output.seed), io_, interrupter_);
}

void StoreScene::chooseIsoValue() {
  const VolumeContext& wanted = settings_.context;
  isoValue_ = wanted.isoValue;
  if (wanted.isoAuto) {
    std::vector<float> targets(system_->particles().target);
    auto middle = targets.begin() + static_cast<std::ptrdiff_t>(targets.size() / 2);
    std::nth_element(targets.begin(), middle, targets.end());
    isoValue_ = *middle;
  }
  // The particles keep to the surface shown, and none is left where it does not reach.
  system_->keepToIsosurface(isoValue_, interrupter_);
}

bool StoreScene::contextShaded() const {
  return settings_.context.mode == VolumeContext::kVolumeRendering && settings_.context.shaded;
}

ContextPlan StoreScene::planFor(const ContextFocus* focus) const {
  const VolumeContext& wanted = settings_.context;
  // A volume's window voxels are also its texels: RGBA, and the normals when shaded.
  const std::uint64_t texels =
      wanted.mode == VolumeContext::kVolumeRendering ? (contextShaded() ? 8 : 4) : 0;
  return planContext(reader_->metadata(), static_cast<std::uint64_t>(wanted.budgetMiB) << 20,
                     contextShaded(), focus, texels);
}

StoreScene::Build StoreScene::build(const ContextPlan& plan, bool remake) const {
  const VolumeContext& wanted = settings_.context;
  const bool shaded = contextShaded();
  const store::StoreMetadata& meta = reader_->metadata();
  const bool remap = cache_->transferFunction() != nullptr;
  Build built;
  built.plan = plan;
  // A piece read (or the one given, made again through the transfer function).
  auto make = [&](const LevelBox& box, const PiecePtr& before) {
    auto piece = std::make_shared<Piece>();
    piece->dense = before ? before->dense : readDenseBox(*reader_, box, path_, shaded);
    DenseLevel& dense = piece->dense;
    if (!before)
      built.failures.insert(built.failures.end(), dense.failures.begin(), dense.failures.end());
    if (remap)
      remapOpacity(dense, reader_->readIndex(box.level, 0, reader_->indexRows(box.level)),
                   meta.levels[static_cast<std::size_t>(box.level)], meta.brickSize, transfer_);
    if (wanted.mode == VolumeContext::kIsosurface)
      piece->surface = extractIsosurface(dense, isoValue_);
    return PiecePtr(std::move(piece));
  };
  const LevelBox wholeBox{
      plan.wholeLevel, {}, meta.levels[static_cast<std::size_t>(plan.wholeLevel)].dims};
  const bool keepWhole = whole_ && whole_->dense.box() == wholeBox;
  built.wholeChanged = !keepWhole || remake;
  built.whole = keepWhole && !remake ? whole_ : make(wholeBox, keepWhole ? whole_ : nullptr);
  for (const LevelBox& box : plan.windows) {
    PiecePtr before;
    for (const PiecePtr& window : windows_)
      if (window->dense.box() == box) before = window;
    built.windows.push_back(before && !remake ? before : make(box, before));
  }

  std::vector<WorldBox> domains;
  for (const PiecePtr& window : built.windows) domains.push_back(window->dense.domain());
  if (wanted.mode == VolumeContext::kIsosurface) {
    // Each point from the finest piece that holds it; a coarser piece goes on one of its own
    // voxels under a finer one's edge, so the two overlap rather than leave a crack where
    // their surfaces differ.
    auto cutsFor = [&](std::size_t finer, const DenseLevel& coarse) {
      std::vector<WorldBox> cuts(domains.begin(),
                                 domains.begin() + static_cast<std::ptrdiff_t>(finer));
      for (WorldBox& cut : cuts)
        for (int a = 0; a < 3; ++a) {
          const auto overlap = static_cast<float>(coarse.spacing[a]);
          cut.min[a] += overlap;
          cut.max[a] = std::max(cut.max[a] - overlap, cut.min[a]);
        }
      return cuts;
    };
    std::vector<Isosurface> pieces;
    for (std::size_t w = 0; w < built.windows.size(); ++w)
      pieces.push_back(clipIsosurface(built.windows[w]->surface, &domains[w],
                                      cutsFor(w, built.windows[w]->dense)));
    pieces.push_back(
        clipIsosurface(built.whole->surface, nullptr, cutsFor(domains.size(), built.whole->dense)));
    built.isosurface = joinIsosurfaces(pieces);
    return built;
  }
  VolumeTexture& texture = built.volume.emplace();
  auto floats = [](Vec3d v) {
    return Vec3f{static_cast<float>(v.x), static_cast<float>(v.y), static_cast<float>(v.z)};
  };
  if (built.wholeChanged) {
    const DenseLevel& dense = built.whole->dense;
    texture.dims = dense.dims;
    texture.origin = floats(dense.origin);
    texture.spacing = floats(dense.spacing);
    texture.voxels = volumeColors(dense, transfer_);
    texture.normals = dense.normals;
    texture.opacityScale = wanted.opacityScale;
    const Vec3d fine = meta.levels[0].spacing;
    texture.opacitySpacing = static_cast<float>(std::min({fine.x, fine.y, fine.z}));
  }
  // The windows stacked along z.
  for (const PiecePtr& window : built.windows) {
    const DenseLevel& dense = window->dense;
    texture.windows.push_back(
        {dense.dims, texture.windowDims.z, floats(dense.origin), floats(dense.spacing)});
    texture.windowDims.x = std::max(texture.windowDims.x, dense.dims.x);
    texture.windowDims.y = std::max(texture.windowDims.y, dense.dims.y);
    texture.windowDims.z += dense.dims.z;
  }
  const auto texels = static_cast<std::size_t>(texture.windowDims.volume());
  texture.windowVoxels.assign(texels, {0, 0, 0, 0});
  if (shaded) texture.windowNormals.assign(texels, {128, 128, 128, 0});
  for (std::size_t w = 0; w < built.windows.size(); ++w) {
    const DenseLevel& dense = built.windows[w]->dense;
    const std::vector<std::array<std::uint8_t, 4>> colors = volumeColors(dense, transfer_);
    const Index3 d = texture.windowDims;
    for (std::int64_t z = 0; z < dense.dims.z; ++z)
      for (std::int64_t y = 0; y < dense.dims.y; ++y) {
        const auto from = static_cast<std::size_t>(dense.dims.x * (y + dense.dims.y * z));
        const auto to =
            static_cast<std::size_t>(d.x * (y + d.y * (texture.windows[w].zOffset + z)));
        const auto n = static_cast<std::ptrdiff_t>(dense.dims.x);
        std::copy_n(colors.begin() + static_cast<std::ptrdiff_t>(from), n,
                    texture.windowVoxels.begin() + static_cast<std::ptrdiff_t>(to));
        if (shaded)
          std::copy_n(dense.normals.begin() + static_cast<std::ptrdiff_t>(from), n,
                      texture.windowNormals.begin() + static_cast<std::ptrdiff_t>(to));
      }
  }
  return built;
}

void StoreScene::adopt(Build built) {
  const VolumeContext& wanted = settings_.context;
  pending_.whole = pending_.whole || built.wholeChanged;
  pending_.windows = true;
  plan_ = std::move(built.plan);
  whole_ = std::move(built.whole);
  windows_ = std::move(built.windows);
  contextFailures_.insert(contextFailures_.end(), built.failures.begin(), built.failures.end());
  std::string windows;
  if (!plan_.windows.empty()) {
    windows = ", windows of level " + std::to_string(plan_.windows.front().level);
    if (plan_.windows.size() > 1) windows += " to " + std::to_string(plan_.windows.back().level);
    const Index3 d = plan_.windows.front().dims();
    windows +=
        " (" + std::to_string(d.x) + "x" + std::to_string(d.y) + "x" + std::to_string(d.z) + ")";
  }
  if (wanted.mode == VolumeContext::kIsosurface) {
    isosurface_ = std::move(built.isosurface);
    char text[160];
    std::snprintf(text, sizeof text, "isosurface %g of level %d%s (%zu triangles)",
                  static_cast<double>(isoValue_), plan_.wholeLevel, windows.c_str(),
                  isosurface_->mesh.triangles.size());
    contextDescription_ = text;
  } else {
    VolumeTexture& texture = *built.volume;
    if (!built.wholeChanged) {
      // The whole level as shown, with the new windows.
      VolumeTexture& shown = *volume_;
      shown.windows = std::move(texture.windows);
      shown.windowDims = texture.windowDims;
      shown.windowVoxels = std::move(texture.windowVoxels);
      shown.windowNormals = std::move(texture.windowNormals);
    } else {
      volume_ = std::move(texture);
    }
    contextDescription_ = "volume rendering of level " + std::to_string(plan_.wholeLevel) + windows;
  }
}

ContextChange StoreScene::updateContext(const Camera& camera, int height, bool wait) {
  const VolumeContext& wanted = settings_.context;
  if (wanted.mode == VolumeContext::kNone) return {};
  wait = wait || io_ == VolumeParticleSystem::Io::kSync;
  if (building_.valid() &&
      (wait || building_.wait_for(std::chrono::seconds(0)) == std::future_status::ready))
    adopt(building_.get());
  // Where the view looks: on the surfaces its particles show at the middle of the screen, or
  // before they show any there, the camera's target.
  const Vec3f point = system_->viewFocus().value_or(camera.target);
  const float depth = dot(point - camera.position, camera.viewDirection());
  const float focal = static_cast<float>(height) / (2 * std::tan(0.5f * camera.verticalFovRadians));
  const ContextFocus focus{{point.x, point.y, point.z},
                           depth > 0 ? focal / depth : camera.pixelsPerUnitAtTarget(height),
                           settings_.rules.volume.lodPixelError};
  const ContextPlan plan = planFor(focus.pixelError > 0 ? &focus : nullptr);
  if (plan != plan_ && !building_.valid()) {
    if (wait) {
      adopt(build(plan, false));
    } else {
      building_ = std::async(std::launch::async, [this, plan] { return build(plan, false); });
    }
  }
  const ContextChange change = pending_;
  pending_ = {};
  return change;
}

void StoreScene::setTransferFunction(const TransferFunction& transfer) {
  // A build under way reads the transfer function: it ends first (what it made is shown, then
  // made again through the new function).
  if (building_.valid()) adopt(building_.get());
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
    chooseIsoValue();
    adopt(build(plan_, true));
    animation_ =
        std::make_unique<ParticleAnimation>(*system_, shown, std::move(framing), std::nullopt);
    return;
  }
  if (settings_.context.mode != VolumeContext::kNone) adopt(build(plan_, true));
}

}  // namespace kinvis
