// A store's particles and what is drawn around them, assembled once for every program that
// shows a store (`kinvis render`, `kinvis bench`, a viewer): the reader, the brick cache within
// settings.cache.budget, the particle system, the context of settings.context read from the
// store (an isosurface or the voxels of volume rendering), and the animation over them.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "base/interrupt.h"
#include "formats/store.h"
#include "formats/transfer_function.h"
#include "runtime/bricks/brick_cache.h"
#include "runtime/particles/volume_particles.h"
#include "runtime/render/frame_scene.h"
#include "runtime/render/particle_animation.h"
#include "runtime/render/render_settings.h"
#include "runtime/render/volume_context.h"

namespace kinvis {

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

  // The context, made from the store's finest level that fits settings.context.budget: one of
  // them, or neither with context.mode none.
  const std::optional<Isosurface>& isosurface() const { return isosurface_; }
  const std::optional<VolumeTexture>& volume() const { return volume_; }
  // "isosurface 2.9 of level 0 (1234 triangles)", "volume rendering of level 1", "no context".
  const std::string& contextDescription() const { return contextDescription_; }
  // Bricks the context could not read, as BrickCache reports them.
  const std::vector<std::string>& contextFailures() const { return contextFailures_; }

 private:
  void seed(int count);
  // The context from dense_ through transfer_ (and the isosurface value the particles keep).
  void makeContext();

  RenderSettings settings_;
  VolumeParticleSystem::Io io_;
  const Interrupter* interrupter_;
  Vec3f up_{0, 0, 1};
  std::unique_ptr<store::StoreReader> reader_;
  TransferFunction transfer_;
  // The context level read from the store (scalar and opacity; the normals move to volume_).
  std::optional<DenseLevel> dense_;
  std::uint64_t unshownOpaqueBricks_ = 0;
  std::unique_ptr<BrickCache> cache_;
  std::unique_ptr<VolumeParticleSystem> system_;
  std::optional<Isosurface> isosurface_;
  std::optional<VolumeTexture> volume_;
  std::string contextDescription_ = "no context";
  std::vector<std::string> contextFailures_;
  std::unique_ptr<ParticleAnimation> animation_;
};

}  // namespace kinvis
