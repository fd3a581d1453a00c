// What a volume's particles are drawn against (issue 4, "context"): one level of the store read
// whole into memory, the finest that fits a budget, and what is made of it: an isosurface mesh
// (OpenVDB's volumeToMesh) or the RGBA voxels direct volume rendering ray-marches through.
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

namespace kinvis {

// One level's scalar and opacity as dense arrays, x fastest.
struct DenseLevel {
  int level = 0;
  Index3 dims;
  Vec3d origin, spacing;
  std::vector<float> scalar;          // empty bricks hold the data's minimum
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
};

// Bytes a DenseLevel of `dims` holds (with its normals or without), and the finest level
// whose DenseLevel fits `budgetBytes` (the coarsest when none does).
std::uint64_t denseLevelBytes(Index3 dims, bool withNormals = false);
int contextLevel(const store::StoreMetadata& meta, std::uint64_t budgetBytes,
                 bool withNormals = false);

// Reads every stored brick of `level` (in parallel), with the normals when asked. `storeName`
// names the store in failures.
DenseLevel readDenseLevel(const store::StoreReader& reader, int level, const std::string& storeName,
                          bool withNormals = false);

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

// The voxels of direct volume rendering: RGB from the transfer function's colour of the
// scalar, alpha the stored opacity, 4 bytes a voxel, x fastest.
std::vector<std::array<std::uint8_t, 4>> volumeColors(const DenseLevel& level,
                                                      const TransferFunction& transfer);

}  // namespace kinvis
