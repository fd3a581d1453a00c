// Where particles are placed in a volume (issue 4, seeding and reinsertion): positions drawn
// with density proportional to opacity, so particles start where the data is opaque. Bricks
// are chosen from the store's brick index, weighted by their largest opacity and their extent,
// so empty space is never scanned (empty bricks are not even in the index); inside a brick a
// point is kept with probability opacity / the brick's largest opacity (rejection), which
// makes the overall density proportional to the interpolated opacity. Once a brick has been
// resident its envelope is exact to blocks of kSubBlock cells (issue 15), so a thin band in a
// brick is drawn from in the blocks it crosses rather than found by chance in the whole brick.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <unordered_map>
#include <vector>

#include "base/random.h"
#include "base/vec.h"
#include "runtime/bricks/brick_cache.h"
#include "runtime/bricks/volume_sampler.h"

namespace kinvis {

class VolumeSeeder {
 public:
  // What the density of positions is proportional to: the opacity, or the opacity times the
  // gradient magnitude, which puts particles on the boundaries inside the opaque regions (the
  // "opaque / high-gradient surfaces") rather than throughout them. Bricks are then weighted
  // by opacityMax × √3·gradientScale (a bound on |g| in the brick) and rejection uses that
  // bound too.
  enum class Weight { kOpacity, kOpacityGradient };

  // Seeds in `level` of the cache's store.
  VolumeSeeder(BrickCache& cache, int level, Weight weight = Weight::kOpacity);

  // A position drawn with density proportional to opacity, from `random`'s stream (so a
  // particle's counter makes it reproducible). With `wait` it loads the bricks it tries;
  // without, a candidate in a brick that is not resident is rejected (and the brick
  // requested), so the draw never waits on I/O but favours resident bricks. Null when the
  // level holds no opacity at all, or when `maxTries` candidates in a row were rejected.
  // `request` false: a candidate brick that is not resident is only rejected, not requested.
  std::optional<Vec3d> draw(CounterRandom& random, bool wait = true, int maxTries = kMaxTries,
                            bool request = true);

  // Takes hold of the candidate bricks that are resident now (BrickCache::peek; of the
  // focused ones when focusing), so that draws without waiting read them without the cache's
  // lock until release(); draws then request and reject the others. For a burst of draws
  // from many threads (rebirths). Focus first.
  void holdResident();
  void release();
  // While held (holdResident), the fields of `brick` of this seeder's level when it is a
  // candidate held resident (focused, when focusing; or the pinned level's), else null: for
  // sampling the places drawn without the cache's lock, which threads rebirthing particles at once
  // contend for. Many threads may ask at once.
  const store::PackedBrick* held(Index3 brick) const;
  // While held, for draws that may take resident bricks only (issue 16: on a 1024³ store a
  // ninth of the weight the view chose at the finest level was resident, and drawing every
  // birth among those bricks crowded births there while most tries failed on the others).
  // heldShare() is the held (or pinned) candidates' share of the weight (of the focused ones
  // when focusing), by its integral where a brick's envelope is known; drawHeld draws among those
  // candidates only, by their weight, with draw()'s tries. A caller takes drawHeld with probability
  // heldShare() and a coarser seeder otherwise. Null and 0 when not held.
  double heldShare() const { return heldShare_; }
  std::optional<Vec3d> drawHeld(CounterRandom& random, int maxTries = kMaxTries);
  int level() const { return level_; }

  // Takes the candidate bricks and their weights from the cache's index again: after
  // BrickCache::setTransferFunction changed which bricks are opaque.
  void rebuild();

  // Draws from now on take only the candidate bricks whose world box `keep(low, high)` accepts
  // (issue 15: those the camera sees), until unfocus(); when it accepts none, draws go on over
  // every brick. With `prefer`, the first half of a draw's tries also rejects the points it
  // does not accept (before looking at the brick): a point the camera shows, where the box
  // test takes the whole brick; the later tries take any point of the bricks kept, so a draw
  // still finds a place where `prefer` accepts none. `prefer` is called from the drawing
  // threads. Not while draws run.
  template <typename Keep>
  void focus(Keep&& keep, std::function<bool(Vec3f)> prefer = {}) {
    focusPrefer_ = std::move(prefer);
    focusIndex_.clear();
    focusCumulative_.clear();
    const store::LevelGeometry& geometry =
        cache_.metadata().levels[static_cast<std::size_t>(level_)];
    double sum = 0;
    for (std::size_t c = 0; c < bricks_.size(); ++c) {
      Vec3f low, high;
      for (int a = 0; a < 3; ++a) {
        low[a] = static_cast<float>(geometry.origin[a] + geometry.spacing[a] * bricks_[c].low[a]);
        high[a] = static_cast<float>(
            geometry.origin[a] + geometry.spacing[a] * (bricks_[c].low[a] + bricks_[c].extent[a]));
      }
      if (!keep(low, high)) continue;
      sum += weightOf(c);
      focusIndex_.push_back(c);
      focusCumulative_.push_back(sum);
    }
    focusing_ = !focusIndex_.empty() && focusCumulative_.back() > 0;
  }
  void unfocus() {
    focusing_ = false;
    focusPrefer_ = {};
  }

  static constexpr int kMaxTries = 1000;
  // Issue 15: a resident brick's envelope is exact to kSubBlock cells: per block of that many
  // cells a side, a bound on the weight there (the transfer function's largest opacity over
  // the block's range of scalars, times its largest |g|), computed once per brick. Draws pick a
  // block by its bound times its volume and reject against that bound, so on a thin band only
  // the blocks it crosses are tried. At most kEnvelopesPerHold are computed per holdResident().
  static constexpr int kSubBlock = 4;
  static constexpr int kEnvelopesPerHold = 64;
  bool empty() const { return cumulative_.empty() || cumulative_.back() <= 0; }

 private:
  struct Envelope {
    Index3 blocks;                   // per axis
    std::vector<float> bound;        // per block, x fastest
    std::vector<double> cumulative;  // running sum of bound × the block's volume
    double mass = 0;                 // the weight's integral over the domain, by the trapezoid rule
  };
  struct Candidate {
    Index3 brick;
    Vec3d low, extent;  // the brick's domain in voxel coordinates
    float weightMax;    // a bound on the weight in the brick
    double volume = 0;  // of the domain, voxels
    // The brick's fields when its level is the pinned coarsest: read without the cache.
    std::shared_ptr<const store::PackedBrick> pinned;
    std::shared_ptr<const Envelope> envelope;  // once computed
  };
  Envelope envelopeOf(const Candidate& c, const store::PackedBrick& fields) const;
  // draw()'s tries over the candidates `indices` maps the running sums `sums` to (all
  // candidates when null).
  std::optional<Vec3d> drawAmong(CounterRandom& random, const std::vector<double>& sums,
                                 const std::vector<std::size_t>* indices, bool wait, int maxTries,
                                 bool request);
  // cumulative_ (and focusCumulative_) from the candidates' envelopes or bounds.
  void refreshSums();
  // Candidate c's weight in the running sums: its envelope's, or bound × volume.
  double weightOf(std::size_t c) const {
    return cumulative_[c] - (c > 0 ? cumulative_[c - 1] : 0.0);
  }
  // visit(c) for the focused candidates when focusing, else for every one.
  template <typename Visit>
  void forEachInScope(Visit&& visit) const {
    if (focusing_)
      for (std::size_t c : focusIndex_) visit(c);
    else
      for (std::size_t c = 0; c < bricks_.size(); ++c) visit(c);
  }
  BrickCache& cache_;
  int level_;
  Weight weight_;
  std::vector<Candidate> bricks_;
  std::unordered_map<std::uint64_t, std::size_t> candidateOf_;   // brick key -> bricks_ index
  std::vector<std::shared_ptr<const store::PackedBrick>> held_;  // per candidate, or empty
  bool holding_ = false;
  std::vector<double> cumulative_;  // running sum of weightMax × domain volume
  // focus(): the candidates kept, and the running sum of their weights.
  bool focusing_ = false;
  std::vector<std::size_t> focusIndex_;
  std::vector<double> focusCumulative_;
  std::function<bool(Vec3f)> focusPrefer_;
  // While held: the held or pinned candidates (among the focused ones when focusing), the
  // running sum of their weights, and their share of the weight.
  std::vector<std::size_t> heldIndex_;
  std::vector<double> heldCumulative_;
  double heldShare_ = 0;
};

}  // namespace kinvis
