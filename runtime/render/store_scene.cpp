#include "runtime/render/store_scene.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include <malloc.h>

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

std::uint64_t meshBytes(const Isosurface& surface) {
  return surface.mesh.positions.size() * sizeof(Vec3f) + surface.normals.size() * sizeof(Vec3f) +
         surface.mesh.triangles.size() * sizeof(surface.mesh.triangles[0]);
}

std::uint64_t denseBytes(const DenseLevel& dense) {
  return dense.scalar.size() * sizeof(float) + dense.opacity.size() +
         dense.normals.size() * sizeof(dense.normals[0]);
}

// The host copies a texture holds.
std::uint64_t hostBytes(const VolumeTexture& texture) {
  return sizeof(texture.voxels[0]) * (texture.voxels.size() + texture.normals.size() +
                                      texture.windowVoxels.size() + texture.windowNormals.size());
}

template <typename T>
void release(std::vector<T>& values) {
  std::vector<T>().swap(values);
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
    showsWithoutDerivedFields_ = store::showsWithoutDerivedFields(meta, *transfer);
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
    // An isosurface's meshes are known once made: where they hold more than guessed, a
    // coarser level (its bytes per voxel only grow, so this ends).
    for (int again = 0; again < 3; ++again) {
      const ContextPlan plan = planFor(nullptr);
      if (plan == plan_) break;
      if (interrupter) interrupter->throwIfInterrupted(path);
      adopt(build(plan, false));
    }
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

ContextCosts StoreScene::contextCosts() const {
  const VolumeContext& wanted = settings_.context;
  if (wanted.mode == VolumeContext::kVolumeRendering) {
    // RGBA texels, and the normals when shaded: in the driver, and on the host until uploaded.
    const double texels = contextShaded() ? 8 : 4;
    return {texels, texels};
  }
  // The pieces' meshes and the driver's copy of the joined one; the cut and joined mesh.
  if (wanted.mode == VolumeContext::kIsosurface)
    return {2 * meshBytesPerVoxel_, 2 * meshBytesPerVoxel_};
  return {};
}

ContextPlan StoreScene::planFor(const ContextFocus* focus) const {
  return planContext(reader_->metadata(),
                     static_cast<std::uint64_t>(settings_.context.budgetMiB) << 20, contextShaded(),
                     focus, contextCosts());
}

std::uint64_t StoreScene::piecesBytes() const {
  std::uint64_t bytes = 0;
  auto add = [&](const PiecePtr& piece) {
    if (piece) bytes += denseBytes(piece->dense) + meshBytes(piece->surface);
  };
  add(whole_);
  for (const PiecePtr& window : windows_) add(window);
  return bytes;
}

std::uint64_t StoreScene::contextBytes() const {
  std::uint64_t bytes = piecesBytes() + uploadedBytes_;
  if (isosurface_) bytes += meshBytes(*isosurface_);
  if (volume_) bytes += hostBytes(*volume_);
  return bytes;
}

void StoreScene::contextUploaded() {
  // The pieces a build replaced and the host copies freed here leave holes in the heap that
  // glibc keeps (their arrays are large, but the mmap threshold has grown past them by now):
  // handed back, so the process holds what the context does (measured on the 25 GiB torus's
  // fly-in at a 256 MiB context budget: 323 MiB more than without a context before, 231 MiB
  // counted).
  const bool held =
      (isosurface_ && meshBytes(*isosurface_) > 0) || (volume_ && hostBytes(*volume_) > 0);
  if (isosurface_) {
    uploadedBytes_ = meshBytes(*isosurface_);
    release(isosurface_->mesh.positions);
    release(isosurface_->mesh.triangles);
    release(isosurface_->normals);
  }
  if (volume_) {
    VolumeTexture& texture = *volume_;
    const std::uint64_t texel = contextShaded() ? 8 : 4;
    uploadedBytes_ =
        texel * static_cast<std::uint64_t>(texture.dims.volume() + texture.windowDims.volume());
    release(texture.voxels);
    release(texture.normals);
    release(texture.windowVoxels);
    release(texture.windowNormals);
  }
  if (held) malloc_trim(0);
}

void StoreScene::restoreContext() {
  // What contextUploaded released (an isosurface without triangles is joined again: cheap).
  if (isosurface_ && isosurface_->mesh.triangles.empty())
    isosurface_ = joinPieces(whole_, windows_);
  if (volume_ &&
      (volume_->voxels.size() != static_cast<std::size_t>(volume_->dims.volume()) ||
       volume_->windowVoxels.size() != static_cast<std::size_t>(volume_->windowDims.volume())))
    volume_ = textureOf(whole_, windows_, true);
  peakContextBytes_ = std::max(peakContextBytes_, contextBytes());
}

Isosurface StoreScene::joinPieces(const PiecePtr& whole,
                                  const std::vector<PiecePtr>& windows) const {
  std::vector<WorldBox> domains;
  for (const PiecePtr& window : windows) domains.push_back(window->dense.domain());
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
  for (std::size_t w = 0; w < windows.size(); ++w)
    pieces.push_back(
        clipIsosurface(windows[w]->surface, &domains[w], cutsFor(w, windows[w]->dense)));
  pieces.push_back(clipIsosurface(whole->surface, nullptr, cutsFor(domains.size(), whole->dense)));
  return joinIsosurfaces(pieces);
}

VolumeTexture StoreScene::textureOf(const PiecePtr& whole, const std::vector<PiecePtr>& windows,
                                    bool withWhole) const {
  const bool shaded = contextShaded();
  VolumeTexture texture;
  auto floats = [](Vec3d v) {
    return Vec3f{static_cast<float>(v.x), static_cast<float>(v.y), static_cast<float>(v.z)};
  };
  {
    const DenseLevel& dense = whole->dense;
    texture.dims = dense.dims;
    texture.origin = floats(dense.origin);
    texture.spacing = floats(dense.spacing);
    if (withWhole) {
      texture.voxels = volumeColors(dense, transfer_);
      texture.normals = dense.normals;
    }
    texture.opacityScale = settings_.context.opacityScale;
    const Vec3d fine = reader_->metadata().levels[0].spacing;
    texture.opacitySpacing = static_cast<float>(std::min({fine.x, fine.y, fine.z}));
  }
  // The windows stacked along z.
  for (const PiecePtr& window : windows) {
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
  for (std::size_t w = 0; w < windows.size(); ++w) {
    const DenseLevel& dense = windows[w]->dense;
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
  return texture;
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
    built.newBytes += denseBytes(piece->dense) + meshBytes(piece->surface);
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
  if (wanted.mode == VolumeContext::kIsosurface) {
    built.isosurface = joinPieces(built.whole, built.windows);
    built.newBytes += meshBytes(*built.isosurface);
  } else {
    built.volume = textureOf(built.whole, built.windows, built.wholeChanged);
    built.newBytes += hostBytes(*built.volume);
  }
  return built;
}

void StoreScene::adopt(Build built) {
  const VolumeContext& wanted = settings_.context;
  // The new pieces were made beside the old.
  peakContextBytes_ = std::max(peakContextBytes_, contextBytes() + built.newBytes);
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
    // The meshes' bytes per voxel over the pieces shown, the most seen so far (so plans only
    // grow coarser with what is learnt, and settle).
    std::uint64_t voxels = 0, bytes = 0;
    auto learn = [&](const PiecePtr& piece) {
      voxels += piece->dense.voxelCount();
      bytes += meshBytes(piece->surface);
    };
    learn(whole_);
    for (const PiecePtr& window : windows_) learn(window);
    if (voxels > 0) {
      const double measured = static_cast<double>(bytes) / static_cast<double>(voxels);
      meshBytesPerVoxel_ = meshMeasured_ ? std::max(meshBytesPerVoxel_, measured) : measured;
    }
    meshMeasured_ = true;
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
  showsWithoutDerivedFields_ = store::showsWithoutDerivedFields(reader_->metadata(), transfer_);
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
