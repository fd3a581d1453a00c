// The neighbour sums the flocking, repulsion and density rules need (Lum et al. 2002, §3.3,
// §3.4), for every particle in one pass over the neighbour grid. Particles of one grid cell
// share their neighbourhood, so its candidates are gathered once into contiguous arrays and
// every particle of the cell is tested against them in a branch-free loop the compiler
// vectorises; per-particle queries cost several times more.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "base/vec.h"
#include "runtime/particles/neighbor_grid.h"

namespace kinvis {

struct NeighborSumParams {
  float radius = 1;        // R, world units: the grid's radius
  float spacing = 1;       // h, world units: the mean particle spacing
  float densityScale = 1;  // multiplies the density sum (a normaliser)
};

// Outputs in slot order, one entry per particle: entry particleAt(k) of the grid holds the
// sums of grid entry k (the caller's slots, also after NeighborGrid::renumberInGridOrder):
//  * flockVelocity: Σ w v_j / Σ w with w = (1 - d/R)², zero when Σ w < 10⁻³ (alone, or
//    neighbours only at the rim, where taking the particle's own term off loses precision);
//  * repulsion: Σ (p - p_j)/d · (h/d)² over neighbours with d > 10⁻³h, not yet clamped (§3.4);
//  * density: densityScale · Σ (1 - d²/R²)² (§3.4).
// The particle itself is excluded. The result does not depend on the thread count.
struct NeighborSumOutputs {
  std::span<Vec3f> flockVelocity;
  std::span<Vec3f> repulsion;
  std::span<float> density;
};

// Keeps its scratch (per-thread candidate arrays, velocities as coordinate arrays) from one
// step to the next, so a step allocates nothing.
class NeighborSums {
 public:
  NeighborSums();
  ~NeighborSums();
  // `velocity` in slot order, like the outputs.
  void compute(const NeighborGrid& grid, std::span<const Vec3f> velocity,
               const NeighborSumParams& params, const NeighborSumOutputs& out);

 private:
  struct Scratch;
  std::unique_ptr<Scratch> scratch_;
};

}  // namespace kinvis
