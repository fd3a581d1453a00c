// What `kinvis view` shows, without GL: a mesh (or the built-in distorted ball) or a store, its
// particle system and the animation over them. A change of settings is applied in place where
// it can be (rules, colours, shapes, lighting, camera: the particles stay where they are) and
// by seeding again where it must (the budget, the seed, the warm-up, a store's level, context
// and cache).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "base/interrupt.h"
#include "formats/transfer_function.h"
#include "runtime/render/particle_animation.h"
#include "runtime/render/render_settings.h"
#include "runtime/render/volume_context.h"
#include "runtime/surface/surface_mesh.h"

namespace kinvis {

class BrickCache;
class StoreScene;
class VolumeParticleSystem;

// What a click on the surface shows.
struct PickResult {
  Vec3f position;
  // Meshes: the nearest vertex's principal curvatures. Stores: the sample there, from `level`.
  float scalar = 0, gradientMagnitude = 0, k1 = 0, k2 = 0;
  int level = -1;  // stores: the level sampled (-1: none resident there yet)
  bool store = false;
  std::string text() const;  // one line
};

// How much neighbouring particles move alike: the particles binned into cubes `cell` wide, in
// each cube of at least 4 the length of the mean unit velocity, averaged over those cubes
// (weighted by their particles). About 1/sqrt(n) for independent directions, 1 for a flock.
double localVelocityCoherence(std::span<const Vec3f> positions, std::span<const Vec3f> velocities,
                              float cell);

// Frames over which a new particle budget is reached.
inline constexpr int kBudgetFrames = 30;

// Whether a change of `key` needs the particles seeded again.
bool settingNeedsReseed(std::string_view key);

class ViewerScene {
 public:
  // `input` empty: the built-in ball. A store is streamed (VolumeParticleSystem::Io::kAsync)
  // unless `reproducible`. Throws what reading the input throws.
  ViewerScene(std::string input, const RenderSettings& settings,
              std::optional<TransferFunction> transfer, bool reproducible,
              const Interrupter* interrupter = nullptr);
  ~ViewerScene();

  // The settings as given with the automatic ones resolved (particle count, disc size, tails).
  const RenderSettings& settings() const { return settings_; }
  // Applies new settings: in place, or seeding again when settingNeedsReseed of a changed key
  // (or `reseed`). The camera and frame size come from `settings` too. Returns whether the
  // particles were seeded again (the surface or volume may then have changed: surfaceVersion).
  bool apply(const RenderSettings& settings, bool reseed = false);
  // The next frame: the particle count a step nearer the budget (a change of output.particles
  // alone reaches it over about a second, particles born or retired gradually, not seeded
  // again), then the animation's frame.
  void advanceFrame();
  // The camera and frame size alone (every mouse move).
  void setView(const CameraSettings& camera, int width, int height);

  ParticleAnimation& animation() { return *animation_; }
  const ParticleAnimation& animation() const { return *animation_; }
  const Framing& framing() const { return animation_->framing(); }
  bool isStore() const { return isStore_; }
  const std::string& input() const { return input_; }
  // The transfer function given (--tf, a preset) or set in the editor; none while the store is
  // seen through its own.
  const std::optional<TransferFunction>& transfer() const { return transfer_; }
  // Stores: the function the store is seen through now (the one given or set, else the
  // store's own). Throws UsageError for a mesh.
  const TransferFunction& shownTransfer() const;
  // Stores: the function the store was preprocessed with.
  TransferFunction ownTransfer() const;
  // Stores: whether the function shown makes values opaque where the store kept no gradient,
  // curvature or direction (StoreScene::showsWithoutDerivedFields): no particles live there.
  bool showsWithoutDerivedFields() const;
  // Stores: sees the store through `transfer` from the next frame on, reading nothing again
  // (StoreScene::setTransferFunction); the surface or volume changes (surfaceVersion) and the
  // animation starts again on the particles as they are. UsageError for a mesh, or for a
  // function that makes nothing opaque (then nothing changes).
  void setTransferFunction(const TransferFunction& transfer);
  // Stores: the histogram the transfer-function editor draws: the scalar of one coarse level's
  // stored bricks (the finest with at most kHistogramVoxels voxels, never level 0 when there are
  // others), read once and kept. Bins over the store's value range.
  struct Histogram {
    int level = 0;
    double low = 0, high = 1;
    std::vector<std::uint64_t> counts;
  };
  const Histogram& histogram();
  static constexpr std::uint64_t kHistogramVoxels = std::uint64_t{1} << 21;
  // "2400 faces", "level 0 of 3, volume rendering of level 1".
  std::string description() const;

  // What the renderer draws besides the particles; surfaceVersion() changes when they do.
  const SurfaceMesh* mesh() const { return mesh_.get(); }
  const Isosurface* isosurface() const;
  const VolumeTexture* volume() const;
  int surfaceVersion() const { return surfaceVersion_; }
  // Changes when a store's context windows alone do (they follow the view, issue 15).
  int windowsVersion() const { return windowsVersion_; }
  // A store's context: the renderer has what isosurface() and volume() hold, so their host
  // copies go; restoreContext() makes them again for another renderer (StoreScene's).
  void contextUploaded();
  void restoreContext();

  // Stores only (null for meshes).
  BrickCache* cache();
  const VolumeParticleSystem* volumeSystem() const;
  // Bricks that failed to read, each once, since the last call.
  std::vector<std::string> takeFailures();

  // The fields at a world point on the surface (never waits for a brick).
  PickResult pick(Vec3f world);

 private:
  void build();
  // The store's scene; UsageError naming `what` a mesh lacks.
  StoreScene& storeScene(const char* what) const;
  // A new animation over the particles as they are, at `framing` (default: the current
  // animation's, else the store's).
  void makeAnimation(std::optional<Framing> framing = std::nullopt);

  std::string input_;
  RenderSettings settings_;
  std::optional<TransferFunction> transfer_;
  bool reproducible_;
  const Interrupter* interrupter_;
  bool isStore_ = false;
  int surfaceVersion_ = 0;
  int windowsVersion_ = 0;
  std::unique_ptr<SurfaceMesh> mesh_;
  std::unique_ptr<VertexCurvature> curvature_;
  std::optional<ScalarRange> meshRange_;
  std::unique_ptr<KineticSystem> meshSystem_;
  struct Store;
  std::unique_ptr<Store> store_;
  std::unique_ptr<ParticleAnimation> animation_;
  std::optional<Histogram> histogram_;
  std::size_t budgetStep_ = 0;  // particles added or retired a frame until the budget
  std::vector<std::string> reported_;
  std::set<std::string> seenFailures_;
};

}  // namespace kinvis
