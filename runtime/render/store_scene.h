// A store's particles and what is drawn around them, assembled once for every program that
// shows a store (`kinvis render`, `kinvis bench`, a viewer): the reader, the brick cache within
// settings.cache.budget, the particle system, the context of settings.context read from the
// store (an isosurface or the voxels of volume rendering), and the animation over them.
#pragma once

#include <future>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "base/interrupt.h"
#include "formats/store.h"
#include "formats/transfer_function.h"
#include "runtime/bricks/brick_cache.h"
#include "runtime/particles/volume_particles.h"
#include "runtime/render/camera.h"
#include "runtime/render/frame_scene.h"
#include "runtime/render/particle_animation.h"
#include "runtime/render/render_settings.h"
#include "runtime/render/volume_context.h"

namespace kinvis {

// What StoreScene::updateContext changed since the last call.
struct ContextChange {
  bool whole = false;    // everything: upload the isosurface or the volume again
  bool windows = false;  // the windows alone: the isosurface, or the volume's windows
  explicit operator bool() const { return whole || windows; }
};

class StoreScene {
 public:
  // Opens the store at `path` (InputError when it is not one, ResourceError when the cache
  // budget cannot hold its coarsest level) and seeds the particles; `io` as
  // VolumeParticleSystem's. An automatic particle count is resolved from the surfaces' area
  // as the first seeding estimates it, and the particles seeded again at that count. `interrupter`
  // (null: never) is asked between the stages.
  // With `transfer` the store is seen through it instead of its own transfer function: the
  // particles' opacity derived from the scalar as they sample (BrickCache::
  // setTransferFunction), the volume rendering's from the context level's scalar.
  StoreScene(const std::string& path, const RenderSettings& settings, VolumeParticleSystem::Io io,
             const Interrupter* interrupter = nullptr, const TransferFunction* transfer = nullptr);
  ~StoreScene();

  const store::StoreMetadata& metadata() const { return reader_->metadata(); }
  const store::StoreReader& reader() const { return *reader_; }
  // With a transfer function given: the bricks of the finest level it would make opaque that
  // the store did not keep (0 without one).
  std::uint64_t unshownOpaqueBricks() const { return unshownOpaqueBricks_; }
  // Whether the transfer function shows values where the store kept no derived fields.
  bool showsWithoutDerivedFields() const { return showsWithoutDerivedFields_; }
  // The transfer function the store is seen through: the one given or set, else the store's
  // own.
  const TransferFunction& transferFunction() const { return transfer_; }
  // Issue 14, a viewer's transfer-function editor: sees the store through `transfer` from the
  // next step on, reading nothing again. Particles where it is transparent fade and are reborn
  // on what it makes opaque; volume rendering's voxels take its colour and opacity; with an
  // isosurface context (whose value follows the particles) the particles are seeded again on
  // the same cache and the isosurface extracted again from the context level kept. Throws
  // UsageError, changing nothing, when it makes no stored brick opaque. Another animation
  // over system() keeps working only where the particles were not seeded again (an isosurface
  // context with an automatic value); animation() is made again where they were.
  void setTransferFunction(const TransferFunction& transfer);
  // The settings given, with the automatic ones (particle count and size) resolved.
  const RenderSettings& settings() const { return settings_; }
  BrickCache& cache() { return *cache_; }
  VolumeParticleSystem& system() { return *system_; }
  const VolumeParticleSystem& system() const { return *system_; }
  ParticleAnimation& animation() { return *animation_; }

  // The context: an isosurface or the voxels of volume rendering, or neither with context.mode
  // none. Made from the store's finest level that fits settings.context.budget; where level 0
  // does not fit, from a coarse level of the whole and windows of finer levels around where
  // the view looks (planContext), which updateContext moves with the view.
  const std::optional<Isosurface>& isosurface() const { return isosurface_; }
  const std::optional<VolumeTexture>& volume() const { return volume_; }
  // Issue 15: the context for the view of `camera` on a frame `height` pixels tall. When its
  // plan (planContext, about the surface the particles show at the middle of the screen, or
  // the camera's target before they show any) differs from the one shown, the windows it
  // needs are read and made, the whole level and the windows that stay kept: at once with
  // Io::kSync or `wait` (a render, whose frames should not show a context still coarse), else
  // on a thread of their own while frames go on, shown from the first call after they are
  // ready (one build at a time; then the plan of the view at that call). Returns what
  // changed since the last call, for the renderer to upload.
  ContextChange updateContext(const Camera& camera, int height, bool wait = false);
  // The plan shown.
  const ContextPlan& contextPlan() const { return plan_; }
  // Issue 15, the budget holds all the context holds. The renderer has uploaded what
  // isosurface() and volume() hold: their host copies are released (the driver has its own),
  // until restoreContext() makes them again from the levels kept, for another renderer (a
  // viewer's screenshot). A build's new context comes with host copies again.
  void contextUploaded();
  void restoreContext();
  // What the context holds now and the most it has held, in bytes: the levels and windows read,
  // their isosurfaces, the host copies of what is shown, and the copy the renderer was given
  // (its textures or its mesh), counted once uploaded; the most includes a build's new pieces
  // beside the old ones. Within settings.context.budget but where its coarsest level alone
  // does not fit.
  std::uint64_t contextBytes() const;
  std::uint64_t peakContextBytes() const { return peakContextBytes_; }
  // What a voxel of the context costs beside its dense level (planContext): the volume
  // rendering's texels (4 bytes, 8 shaded), or the isosurface's meshes at the bytes per voxel
  // the last build measured (kMeshBytesPerVoxelGuess before one has).
  ContextCosts contextCosts() const;
  static constexpr double kMeshBytesPerVoxelGuess = 4;
  // "isosurface 2.9 of level 0 (1234 triangles)", "volume rendering of level 1", with the
  // windows' levels, or "no context".
  const std::string& contextDescription() const { return contextDescription_; }
  // Bricks the context could not read, as BrickCache reports them.
  const std::vector<std::string>& contextFailures() const { return contextFailures_; }

 private:
  // One level or window of the context as read (and seen through the transfer function), with
  // its unclipped isosurface in that mode.
  struct Piece {
    DenseLevel dense;
    Isosurface surface;
  };
  using PiecePtr = std::shared_ptr<const Piece>;
  struct Build {
    ContextPlan plan;
    PiecePtr whole;
    std::vector<PiecePtr> windows;
    bool wholeChanged = false;
    std::optional<Isosurface> isosurface;
    std::optional<VolumeTexture> volume;
    std::vector<std::string> failures;
    std::uint64_t newBytes = 0;  // the pieces it read and the host copies it made
  };

  void seed(int count);
  // The isosurface value (settings or the median of the particles' birth scalars), and the
  // particles kept to it.
  void chooseIsoValue();
  // Reads and makes what `plan` needs, reusing the pieces shown (made again with `remake`).
  // Touches no member the frames use, so it runs on a thread of its own.
  Build build(const ContextPlan& plan, bool remake) const;
  // Shows what a build made, and notes in pending_ what changed.
  void adopt(Build built);
  // The isosurface of `whole` and `windows` cut and joined; the volume's texture of them (the
  // whole level's voxels only `withWhole`).
  Isosurface joinPieces(const PiecePtr& whole, const std::vector<PiecePtr>& windows) const;
  VolumeTexture textureOf(const PiecePtr& whole, const std::vector<PiecePtr>& windows,
                          bool withWhole) const;
  // The bytes the pieces shown hold, and what the renderer holds of them once uploaded.
  std::uint64_t piecesBytes() const;
  // Whether volume rendering is lit, and so reads normals; the plan for `focus` (planContext
  // within settings.context.budget, a window's texels counted).
  bool contextShaded() const;
  ContextPlan planFor(const ContextFocus* focus) const;

  RenderSettings settings_;
  VolumeParticleSystem::Io io_;
  const Interrupter* interrupter_;
  std::string path_;
  Vec3f up_{0, 0, 1};
  std::unique_ptr<store::StoreReader> reader_;
  TransferFunction transfer_;
  std::uint64_t unshownOpaqueBricks_ = 0;
  bool showsWithoutDerivedFields_ = false;
  std::unique_ptr<BrickCache> cache_;
  std::unique_ptr<VolumeParticleSystem> system_;
  float isoValue_ = 0;
  ContextPlan plan_;
  PiecePtr whole_;
  std::vector<PiecePtr> windows_;
  std::future<Build> building_;
  ContextChange pending_;
  std::optional<Isosurface> isosurface_;
  std::optional<VolumeTexture> volume_;
  // What the renderer was given (contextUploaded).
  std::uint64_t uploadedBytes_ = 0;
  std::uint64_t peakContextBytes_ = 0;
  double meshBytesPerVoxel_ = kMeshBytesPerVoxelGuess;
  bool meshMeasured_ = false;
  std::string contextDescription_ = "no context";
  std::vector<std::string> contextFailures_;
  std::unique_ptr<ParticleAnimation> animation_;
};

}  // namespace kinvis
