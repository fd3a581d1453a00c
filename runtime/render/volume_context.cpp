#include "runtime/render/volume_context.h"

#include <algorithm>
#include <cmath>
#include <mutex>

#include <openvdb/openvdb.h>
#include <openvdb/tools/Dense.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <tbb/parallel_for.h>

#include "base/check.h"
#include "base/error.h"
#include "runtime/bricks/brick_cache.h"

namespace kinvis {

namespace {

// Calls visit(from, to) for each sample `brick` owns (store::ownedSampleCounts: the shared
// planes belong to one brick), with its index in the brick's b³ arrays and in the level's
// dense arrays, x fastest.
template <typename Visit>
void forEachOwnedSample(const store::LevelGeometry& geometry, int b, Index3 brick, Visit&& visit) {
  const std::int64_t stride = b - 1;
  const Index3 count = store::ownedSampleCounts(geometry, b, brick);
  for (std::int64_t z = 0; z < count[2]; ++z)
    for (std::int64_t y = 0; y < count[1]; ++y) {
      const auto row = static_cast<std::size_t>(
          stride * brick.x +
          geometry.dims.x * ((stride * brick.y + y) + geometry.dims.y * (stride * brick.z + z)));
      const auto first = static_cast<std::size_t>(b * (y + b * z));
      for (std::int64_t x = 0; x < count[0]; ++x)
        visit(first + static_cast<std::size_t>(x), row + static_cast<std::size_t>(x));
    }
}

}  // namespace

std::uint64_t denseLevelBytes(Index3 dims, bool withNormals) {
  const std::uint64_t perVoxel = sizeof(float) + sizeof(std::uint8_t) + (withNormals ? 4 : 0);
  return static_cast<std::uint64_t>(dims.x) * static_cast<std::uint64_t>(dims.y) *
         static_cast<std::uint64_t>(dims.z) * perVoxel;
}

int contextLevel(const store::StoreMetadata& meta, std::uint64_t budgetBytes, bool withNormals) {
  const int levels = static_cast<int>(meta.levels.size());
  for (int level = 0; level < levels; ++level)
    if (denseLevelBytes(meta.levels[static_cast<std::size_t>(level)].dims, withNormals) <=
        budgetBytes)
      return level;
  return levels - 1;
}

DenseLevel readDenseLevel(const store::StoreReader& reader, int level, const std::string& storeName,
                          bool withNormals) {
  const store::StoreMetadata& meta = reader.metadata();
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(meta.levels.size()));
  const store::LevelGeometry& geometry = meta.levels[static_cast<std::size_t>(level)];
  DenseLevel dense;
  dense.level = level;
  dense.dims = geometry.dims;
  dense.origin = geometry.origin;
  dense.spacing = geometry.spacing;
  dense.scalar.assign(dense.voxelCount(), static_cast<float>(meta.valueMin));
  dense.opacity.assign(dense.voxelCount(), 0);
  const std::vector<store::BrickRecord> records =
      reader.readIndex(level, 0, reader.indexRows(level));
  if (withNormals) {
    dense.normals.assign(dense.voxelCount(), {128, 128, 128, 0});  // no normal, no weight
    std::vector<float> bounds;
    for (const store::BrickRecord& record : records)
      if (record.gradientScale > 0) bounds.push_back(record.gradientScale);
    if (!bounds.empty()) {
      auto middle = bounds.begin() + static_cast<std::ptrdiff_t>(bounds.size() / 2);
      std::nth_element(bounds.begin(), middle, bounds.end());
      dense.gradientReference = *middle;
    }
  }
  const int b = meta.brickSize;
  std::mutex failuresMutex;
  tbb::parallel_for(std::size_t{0}, records.size(), [&](std::size_t r) {
    const store::BrickRecord& record = records[r];
    store::BrickFields fields;
    const store::ChunkStatus status = reader.readBrick(level, record, fields);
    const Index3 brick = store::brickFromKey(record.key, geometry.bricks);
    if (status != store::ChunkStatus::kOk) {
      std::lock_guard lock(failuresMutex);
      dense.failures.push_back(brickFailureLine(storeName, level, brick, status));
      return;
    }
    // Each brick writes the samples it owns, so no voxel is written twice.
    forEachOwnedSample(geometry, b, brick, [&](std::size_t from, std::size_t to) {
      dense.scalar[to] = fields.scalar[from];
      dense.opacity[to] = static_cast<std::uint8_t>(
          std::lround(std::clamp(fields.opacity[from], 0.0f, 1.0f) * 255));
      if (withNormals) {
        const Vec3f g = fields.gradient[from];
        const float magnitude = length(g);
        if (magnitude > 0) {
          auto& packed = dense.normals[to];
          for (int a = 0; a < 3; ++a)
            packed[static_cast<std::size_t>(a)] =
                static_cast<std::uint8_t>(std::lround((1 - g[a] / magnitude) * 127.5f));
          packed[3] = static_cast<std::uint8_t>(
              std::lround(std::min(magnitude / dense.gradientReference, 1.0f) * 255));
        }
      }
    });
  });
  std::sort(dense.failures.begin(), dense.failures.end());
  return dense;
}

void remapOpacity(DenseLevel& level, std::span<const store::BrickRecord> stored,
                  const store::LevelGeometry& geometry, int brickSize,
                  const TransferFunction& transfer) {
  KINVIS_CHECK(level.dims.x == geometry.dims.x && level.dims.y == geometry.dims.y &&
               level.dims.z == geometry.dims.z);
  std::fill(level.opacity.begin(), level.opacity.end(), std::uint8_t{0});
  tbb::parallel_for(std::size_t{0}, stored.size(), [&](std::size_t r) {
    const Index3 brick = store::brickFromKey(stored[r].key, geometry.bricks);
    forEachOwnedSample(geometry, brickSize, brick, [&](std::size_t, std::size_t to) {
      // As the stored opacity is packed (readDenseLevel): through a float.
      const auto opacity = static_cast<float>(transfer.opacityAt(level.scalar[to]));
      level.opacity[to] =
          static_cast<std::uint8_t>(std::lround(std::clamp(opacity, 0.0f, 1.0f) * 255));
    });
  });
}

Isosurface extractIsosurface(const DenseLevel& level, float isoValue) {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
  const openvdb::CoordBBox box(
      openvdb::Coord(0, 0, 0),
      openvdb::Coord(level.dims.x - 1, level.dims.y - 1, level.dims.z - 1));
  // OpenVDB's LayoutXYZ is x fastest, as the dense arrays are. The grid copies the values.
  openvdb::tools::Dense<const float, openvdb::tools::LayoutXYZ> dense(box, level.scalar.data());
  auto grid = openvdb::FloatGrid::create(level.scalar.empty() ? 0.0f : level.scalar.front());
  openvdb::math::Mat4d matrix = openvdb::math::Mat4d::identity();
  matrix.preScale(openvdb::Vec3d(level.spacing.x, level.spacing.y, level.spacing.z));
  matrix.postTranslate(openvdb::Vec3d(level.origin.x, level.origin.y, level.origin.z));
  grid->setTransform(openvdb::math::Transform::createLinearTransform(matrix));
  openvdb::tools::copyFromDense(dense, *grid, 0.0f);
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> triangles;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*grid, points, triangles, quads, static_cast<double>(isoValue), 0.0);

  Isosurface surface;
  surface.mesh.positions.reserve(points.size());
  for (const openvdb::Vec3s& q : points) surface.mesh.positions.push_back({q.x(), q.y(), q.z()});
  auto& out = surface.mesh.triangles;
  out.reserve(triangles.size() + 2 * quads.size());
  for (const openvdb::Vec3I& t : triangles) out.push_back({t[0], t[1], t[2]});
  for (const openvdb::Vec4I& q : quads) {
    out.push_back({q[0], q[1], q[2]});
    out.push_back({q[0], q[2], q[3]});
  }
  // Area-weighted vertex normals (the cross products' lengths are twice the areas). The
  // renderer lights both sides, so their orientation does not matter.
  surface.normals.assign(surface.mesh.positions.size(), Vec3f{});
  const auto& p = surface.mesh.positions;
  for (const auto& t : out) {
    const Vec3f n = cross(p[t[1]] - p[t[0]], p[t[2]] - p[t[0]]);
    for (std::uint32_t corner : t) surface.normals[corner] = surface.normals[corner] + n;
  }
  for (Vec3f& n : surface.normals) {
    const float len = length(n);
    n = len > 0 ? n * (1 / len) : Vec3f{0, 0, 1};
  }
  return surface;
}

std::vector<std::array<std::uint8_t, 4>> volumeColors(const DenseLevel& level,
                                                      const TransferFunction& transfer) {
  std::vector<std::array<std::uint8_t, 4>> colors(level.voxelCount());
  // The colour through a table of 1024 entries over the value range of the colour points:
  // one lookup a voxel instead of a search.
  constexpr int kEntries = 1024;
  double lo = 0, hi = 1;
  if (!transfer.color.empty()) {
    lo = transfer.color.front().value;
    hi = transfer.color.back().value;
  }
  if (!(hi > lo)) hi = lo + 1;
  std::array<std::array<std::uint8_t, 3>, kEntries> table;
  for (int e = 0; e < kEntries; ++e) {
    const auto rgb = transfer.colorAt(lo + (hi - lo) * e / (kEntries - 1));
    for (int c = 0; c < 3; ++c)
      table[static_cast<std::size_t>(e)][static_cast<std::size_t>(c)] = static_cast<std::uint8_t>(
          std::lround(std::clamp(rgb[static_cast<std::size_t>(c)], 0.0, 1.0) * 255));
  }
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, colors.size(), 1 << 16),
                    [&](const auto& range) {
                      for (std::size_t v = range.begin(); v < range.end(); ++v) {
                        const double t = (static_cast<double>(level.scalar[v]) - lo) / (hi - lo);
                        const auto e = static_cast<std::size_t>(
                            std::clamp(std::lround(t * (kEntries - 1)), 0L, long{kEntries - 1}));
                        colors[v] = {table[e][0], table[e][1], table[e][2], level.opacity[v]};
                      }
                    });
  return colors;
}

}  // namespace kinvis
