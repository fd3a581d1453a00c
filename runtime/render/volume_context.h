// What a volume's particles are drawn against (issue 4, "context"): levels of the store read
// into memory within a budget, and what is made of them: an isosurface mesh (OpenVDB's
// volumeToMesh) or the RGBA voxels direct volume rendering ray-marches through. Issue 15: where
// the whole volume's finest level does not fit, the context is one coarse level of the whole
// and windows of finer levels around where the view looks (planContext).
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "base/vec.h"
#include "formats/mesh.h"
#include "formats/store.h"
#include "formats/transfer_function.h"
#include "runtime/render/frame_scene.h"

namespace kinvis {

// A box of one level's voxels: [lo, hi) on each axis.
struct LevelBox {
  int level = 0;
  Index3 lo, hi;
  Index3 dims() const { return {hi.x - lo.x, hi.y - lo.y, hi.z - lo.z}; }
  bool operator==(const LevelBox&) const = default;
};

// An axis-aligned box in world units, bounds included.
struct WorldBox {
  Vec3f min, max;
  bool contains(Vec3f p) const {
    return p.x >= min.x && p.y >= min.y && p.z >= min.z && p.x <= max.x && p.y <= max.y &&
           p.z <= max.z;
  }
};

// One level's scalar and opacity as dense arrays, x fastest: the whole level, or a box of it.
struct DenseLevel {
  int level = 0;
  Index3 lo;                  // the first voxel's index in its level (0 for the whole level)
  Index3 dims;                // voxels held
  Vec3d origin, spacing;      // the first voxel's world position; the level's spacing
  std::vector<float> scalar;  // empty bricks hold the data's minimum
  std::vector<std::uint8_t> opacity;  // 255 × the stored opacity; 0 in empty bricks
  // Read only when asked (volume rendering's shading): per voxel the unit normal -g/|g| as
  // bytes (n + 1) × 127.5, and the gradient's strength |g| / gradientReference as a byte
  // (saturating at 255); {128, 128, 128, 0} (no normal, no weight) in empty bricks and where
  // g = 0.
  std::vector<std::array<std::uint8_t, 4>> normals;
  // The median of the stored bricks' gradient bounds: a boundary's gradient, so the strength
  // byte is near 255 on surfaces and near 0 inside homogeneous material.
  float gradientReference = 1;
  // Bricks that failed to read, as BrickCache reports them; their voxels are left empty.
  std::vector<std::string> failures;

  std::size_t voxelCount() const {
    return static_cast<std::size_t>(dims.x) * static_cast<std::size_t>(dims.y) *
           static_cast<std::size_t>(dims.z);
  }
  // From the first voxel's centre to the last's: where samples interpolate within it.
  WorldBox domain() const;
  // The voxels held, as a box of the level's.
  LevelBox box() const { return {level, lo, {lo.x + dims.x, lo.y + dims.y, lo.z + dims.z}}; }
};

// Bytes a DenseLevel of `dims` holds (with its normals or without).
std::uint64_t denseLevelBytes(Index3 dims, bool withNormals = false);

// Issue 15, the budget holds all the context holds. What a voxel of the context costs beside
// its dense level: `shown`, held as long as it is shown (a volume's texels, in the driver; an
// isosurface's meshes, its piece's and the driver's copy of the one drawn); `made`, held
// while it is made and uploaded (a volume's texels before the driver has them, released once
// it has; an isosurface's cut and joined mesh). A window also counts its dense level twice: a
// build reads new windows while the old ones are shown.
struct ContextCosts {
  double shownPerVoxel = 0;
  double madePerVoxel = 0;
};
// The most bytes the whole level of `dims`, or a window of `dims`, takes at any time.
std::uint64_t contextWholeBytes(Index3 dims, bool withNormals, const ContextCosts& costs);
std::uint64_t contextWindowBytes(Index3 dims, bool withNormals, const ContextCosts& costs);
// The finest level whose contextWholeBytes fit `budgetBytes` (the coarsest when none does).
int contextLevel(const store::StoreMetadata& meta, std::uint64_t budgetBytes,
                 bool withNormals = false, const ContextCosts& costs = {});

// Reads every stored brick of `level` (in parallel), with the normals when asked. `storeName`
// names the store in failures.
DenseLevel readDenseLevel(const store::StoreReader& reader, int level, const std::string& storeName,
                          bool withNormals = false);
// The same for the voxels of `box` alone, reading the bricks it meets.
DenseLevel readDenseBox(const store::StoreReader& reader, const LevelBox& box,
                        const std::string& storeName, bool withNormals = false);

// Issue 15, the context follows the view. What the context is made of: the whole volume at
// `wholeLevel`, and `windows` (finest first), a clipmap around the point the view looks at:
// each window `side` voxels of its level along each axis (fewer where the level is smaller),
// centred there (snapped to a quarter of the side, so that small moves keep it), the finest at
// the level the view wants there (the coarsest whose voxel spans at most the pixel error, as
// the particles choose theirs), each next one level coarser and so twice as wide, up to the
// level below the whole's. A point is drawn from the finest window
// that holds it, else from the whole.
struct ContextPlan {
  int wholeLevel = 0;
  std::vector<LevelBox> windows;
  bool operator==(const ContextPlan&) const = default;
};
// Where the view looks: a world point, the pixels a unit of length spans there, the pixel error.
struct ContextFocus {
  Vec3d point;
  double pixelsPerUnit = 0;
  double pixelError = 1;
};
// Without a focus, where level 0 fits `budgetBytes` whole, or where the finest level that fits
// whole (contextLevel) is as fine as the view wants where it looks: that level, no windows.
// Otherwise the whole takes the finest level that fits half the budget and the windows share
// what it leaves, as wide as that allows (at least kMinWindowSide voxels: fewer windows, the
// coarsest dropped, where more would be narrower; at most kMaxWindows). Every voxel counts
// what `costs` says besides its dense level (contextWholeBytes, contextWindowBytes), so the
// plan's sum is the most the context holds, a build's new windows beside the old included.
inline constexpr int kMaxWindows = VolumeTexture::kMaxWindows;
inline constexpr int kMinWindowSide = 32;
ContextPlan planContext(const store::StoreMetadata& meta, std::uint64_t budgetBytes,
                        bool withNormals, const ContextFocus* focus,
                        const ContextCosts& costs = {});
// The most bytes `plan` takes: its whole level's and its windows'.
std::uint64_t contextPlanBytes(const store::StoreMetadata& meta, const ContextPlan& plan,
                               bool withNormals, const ContextCosts& costs);

// The level's opacity through `transfer` instead of the store's own: in each of `stored` (the
// level's stored bricks) the function of each owned sample's scalar, zero elsewhere (bricks
// the store did not keep).
void remapOpacity(DenseLevel& level, std::span<const store::BrickRecord> stored,
                  const store::LevelGeometry& geometry, int brickSize,
                  const TransferFunction& transfer);

// The isosurface of the scalar at `isoValue`, world space, with area-weighted vertex normals.
struct Isosurface {
  TriangleMesh mesh;
  std::vector<Vec3f> normals;
};
Isosurface extractIsosurface(const DenseLevel& level, float isoValue);
// The part of `surface` inside `inside` (everywhere when null) and outside every box of
// `outside`, triangles cut exactly at the boxes' planes (the new vertices' positions and normals
// interpolated along the cut edges), so pieces of surfaces cut along the same planes meet there.
Isosurface clipIsosurface(const Isosurface& surface, const WorldBox* inside,
                          std::span<const WorldBox> outside);
// The pieces as one mesh.
Isosurface joinIsosurfaces(std::span<const Isosurface> pieces);

// The voxels of direct volume rendering: RGB from the transfer function's colour of the
// scalar, alpha the stored opacity, 4 bytes a voxel, x fastest.
std::vector<std::array<std::uint8_t, 4>> volumeColors(const DenseLevel& level,
                                                      const TransferFunction& transfer);

}  // namespace kinvis
