// Per-voxel fields of a scalar volume: gradient, principal curvatures and the first principal
// direction of the isosurface through each voxel, and opacity (formats/STORE.md, "Fields").
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "base/vec.h"
#include "formats/brick_codec.h"
#include "formats/store.h"
#include "formats/transfer_function.h"

namespace kinvis {

struct FieldParams {
  // Pre-smooth with the binomial kernel [1 2 1]/4 along each axis (a Gaussian of variance
  // 1/2 voxel^2) before differencing; second differences of raw data are too noisy for
  // curvature.
  bool smooth = true;
  // Below this gradient magnitude (times the smallest spacing, relative to the value range)
  // the isosurface normal is undefined: curvature is set to zero and the direction flagged.
  double gradientEpsilon = 1e-4;
  // Direction is undefined where |k1 - k2| <= umbilicTolerance * (|k1| + |k2|) (near-umbilic,
  // e.g. a sphere) ...
  double umbilicTolerance = 0.05;
  // ... or where the surface is flat: max(|k1|, |k2|) * spacing < flatTolerance.
  double flatTolerance = 1e-3;
  // The gradient, curvatures and direction at every sample of a stored brick, instead of only
  // near values the transfer function makes visible (computeBrickFields): for viewing the store
  // through other functions that show what its own leaves transparent.
  bool derivedEverywhere = false;

  std::string toJson() const;
};

// A box of scalar voxels with a halo, as read for one tile; x fastest.
struct ScalarRegion {
  Index3 begin;  // level voxel coordinates of element 0
  Index3 dims;
  std::span<const float> values;
  float at(std::int64_t x, std::int64_t y, std::int64_t z) const {
    return values[static_cast<std::size_t>(((z - begin.z) * dims.y + (y - begin.y)) * dims.x +
                                           (x - begin.x))];
  }
};

// Smooths `raw` into `smoothed` (same box) with [1 2 1]/4 per axis, replicating the edge
// voxels. At the level's border that is the boundary rule; elsewhere the caller reads a halo
// wide enough that replicated edges never reach the voxels it uses.
void smoothRegion(const ScalarRegion& raw, std::span<float> smoothed);

// Isosurface curvature from a gradient g and Hessian H, as in Kindlmann et al. 2003:
// n = -g/|g|, P = I - n n^T, G = -P H P / |g|, k1,2 = (T +- sqrt(2|G|_F^2 - T^2)) / 2 with
// T = trace G, directions from G's eigenvectors. G is evaluated in an orthonormal basis of the
// tangent plane, where it is a symmetric 2x2 matrix whose eigenvalues are exactly these k1,2.
struct CurvatureSample {
  float k1 = 0, k2 = 0;  // |k1| >= |k2|
  Vec3f direction1;      // zero when undefined
};
// hessian = {xx, yy, zz, xy, xz, yz}.
CurvatureSample isosurfaceCurvature(Vec3f gradient, const float hessian[6], float lengthScale,
                                    float gradientThreshold, const FieldParams& params);

// Gradient and Hessian of the smoothed scalar over a region, one array per component
// (struct of arrays, x fastest), in world units. Inside the level, derivatives are fourth-order
// central differences: f' = (-f[+2] + 8f[+1] - 8f[-1] + f[-2]) / 12h and
// f'' = (-f[+2] + 16f[+1] - 30f + 16f[-1] - f[-2]) / 12h^2, mixed terms by applying f' twice.
// Their truncation error is O(h^4), where second-order stencils leave errors of order
// h^2 r / w^3 in the curvature of an edge of width w and radius r (10 % for w = 3, r = 33
// voxels). Within two voxels of the level's border they fall back to second-order and then
// one-sided differences. Values within three voxels of a region edge that is not a level
// border are not valid; callers read a halo of kDerivativeHalo voxels.
inline constexpr int kDerivativeHalo = 3;

struct DerivativeRegion {
  Index3 begin, dims;
  // gx gy gz hxx hyy hzz hxy hxz hyz
  std::array<std::vector<float>, 9> component;
  std::size_t indexOf(std::int64_t x, std::int64_t y, std::int64_t z) const {
    return static_cast<std::size_t>(((z - begin.z) * dims.y + (y - begin.y)) * dims.x +
                                    (x - begin.x));
  }
};

// Voxels [begin, end) per axis, in level coordinates.
struct VoxelBox {
  Index3 begin, end;
};

// The level voxels that brick `brick`'s samples are (the samples past the level's end repeat
// its last voxel).
VoxelBox brickVoxels(Index3 brick, int brickSize, Index3 levelDims);

// Fills `out` from `smoothed` at the voxels of `needed`, which must lie in the region (and
// kDerivativeHalo voxels inside its edges that are not level borders); other elements of
// `out` are not computed. levelDims and spacing set the border rules and units.
void computeDerivatives(const ScalarRegion& smoothed, Index3 levelDims, Vec3d spacing,
                        const VoxelBox& needed, DerivativeRegion& out);

// Opacity by scalar value, already quantised to the store's 8 bits. For integer stored types
// it is a table over every value of the type, applied to the value as it will be stored
// (rounded), so opacity is exactly the transfer function of the stored scalar; for float
// types it evaluates the transfer function.
class OpacityLookup {
 public:
  // `floatMargin`: for float types, how far the store's quantisation of the scalar may move a
  // value (nonZeroSomewhereIn then answers for values that far outside, too).
  OpacityLookup(const TransferFunction& transfer, ScalarType storedType, double floatMargin = 0);
  std::uint8_t operator()(float value) const {
    if (table_.empty())
      return store::quantizeOpacity(static_cast<float>(transfer_->opacityAt(value)));
    return table_[indexOf(value)];
  }
  // out[i] = (*this)(values[i]) / 255 (as float), for many values at once.
  void toUnitRange(std::span<const float> values, float* out) const;
  // False only when no value in [low, high] has non-zero opacity (exact for integer types, whose
  // table keeps a running count of visible values; always true for float types).
  bool mayBeVisible(float low, float high) const {
    if (table_.empty()) return true;
    const std::size_t first = indexOf(low), last = indexOf(high);
    return visibleBefore_[last + 1] - visibleBefore_[first] > 0;
  }
  // A value as the store keeps it: rounded and clamped for integer types, itself for float.
  float asStored(float value) const {
    if (table_.empty()) return value;
    return static_cast<float>(static_cast<std::int64_t>(indexOf(value)) +
                              static_cast<std::int64_t>(lowest_));
  }
  // Whether the function is non-zero anywhere in [low, high] (or only touches it at an end of
  // where it is): before quantisation, so at least wherever the stored opacity is non-zero.
  bool nonZeroSomewhereIn(float low, float high) const {
    for (const auto& [from, to] : nonZero_)
      if (low <= to && high >= from) return true;
    return false;
  }
  // Whether [low, high] lies inside one of those intervals, so that every range within it
  // meets one.
  bool nonZeroAroundAll(float low, float high) const {
    for (const auto& [from, to] : nonZero_)
      if (low >= from && high <= to) return true;
    return false;
  }

 private:
  // The table entry of the value as the store will keep it: clamped, then rounded half away
  // from zero like the brick codec rounds the scalar.
  std::size_t indexOf(float value) const {
    const float clamped = std::clamp(value, lowest_, highest_);
    return static_cast<std::size_t>(store::roundHalfAwayFromZero(clamped) -
                                    static_cast<std::int32_t>(lowest_));
  }
  const TransferFunction* transfer_;
  std::vector<std::array<float, 2>> nonZero_;  // nonZeroIntervals(), widened to floats
  std::vector<std::uint8_t> table_;
  std::vector<std::uint32_t> visibleBefore_;  // visible values below each table index
  float lowest_ = 0, highest_ = 0;
};

// Fills one brick's fields from the region's derivatives and raw scalar (which also gives the
// opacity). Samples outside the level replicate its border voxels. The gradient, curvatures
// and direction are zero at samples whose 3 x 3 x 3 neighbourhood of voxels (within the level)
// has no value where the opacity is non-zero: no cell with such a sample as a corner can be
// visible, so nothing reads them (formats/STORE.md, "Where the derived fields are kept"), and
// zeros compress to almost nothing.
void computeBrickFields(const ScalarRegion& raw, const DerivativeRegion& derivatives, Index3 brick,
                        const store::LevelGeometry& level, int brickSize,
                        const OpacityLookup& opacity, double valueRange, const FieldParams& params,
                        store::BrickFields& out);

}  // namespace kinvis
