// The low-pass filter between resolution levels (formats/STORE.md, "Levels").
//
// Coarse voxel J sits at fine coordinate 2J + 1/2 and is the separable weighted sum of fine
// voxels 2J-1 .. 2J+2 with weights [1 3 3 1] / 8 per axis (a cubic B-spline, which removes
// what a factor-2 grid cannot hold far better than a 2x2x2 box), fine indices clamped to the
// volume.
#pragma once

#include <span>

#include "base/vec.h"
#include "preprocess/fields.h"

namespace kinvis {

// The coarse voxels of a tile: [begin, begin + count) in coarse coordinates. `fine` must cover
// fine voxels 2*begin - 1 .. 2*(begin + count - 1) + 2 (clamped to fineDims).
void downsampleBox(const ScalarRegion& fine, Index3 fineDims, Index3 begin, Index3 count,
                   std::span<float> out);

}  // namespace kinvis
