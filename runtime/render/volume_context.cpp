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
// planes belong to one brick) within `dense`'s box, with its index in the brick's b³ arrays and
// in the dense arrays, x fastest.
template <typename Visit>
void forEachOwnedSample(const store::LevelGeometry& geometry, int b, Index3 brick,
                        const DenseLevel& dense, Visit&& visit) {
  const std::int64_t stride = b - 1;
  const Index3 count = store::ownedSampleCounts(geometry, b, brick);
  // The brick's owned samples that lie in the box, in the brick's coordinates.
  Index3 from, to;
  for (int a = 0; a < 3; ++a) {
    const std::int64_t first = stride * brick[a];
    from[a] = std::max<std::int64_t>(0, dense.lo[a] - first);
    to[a] = std::min<std::int64_t>(count[a], dense.lo[a] + dense.dims[a] - first);
    if (from[a] >= to[a]) return;
  }
  for (std::int64_t z = from.z; z < to.z; ++z)
    for (std::int64_t y = from.y; y < to.y; ++y) {
      const std::int64_t row = (stride * brick.x - dense.lo.x) +
                               dense.dims.x * ((stride * brick.y + y - dense.lo.y) +
                                               dense.dims.y * (stride * brick.z + z - dense.lo.z));
      const std::int64_t first = b * (y + b * z);
      for (std::int64_t x = from.x; x < to.x; ++x)
        visit(static_cast<std::size_t>(first + x), static_cast<std::size_t>(row + x));
    }
}

// Does `brick` hold any sample of `box`? Its samples span stride·brick to stride·(brick + 1).
bool brickMeets(Index3 brick, int b, const LevelBox& box) {
  const std::int64_t stride = b - 1;
  for (int a = 0; a < 3; ++a)
    if (stride * brick[a] >= box.hi[a] || stride * (brick[a] + 1) < box.lo[a]) return false;
  return true;
}

}  // namespace

std::uint64_t denseLevelBytes(Index3 dims, bool withNormals) {
  const std::uint64_t perVoxel = sizeof(float) + sizeof(std::uint8_t) + (withNormals ? 4 : 0);
  return static_cast<std::uint64_t>(dims.x) * static_cast<std::uint64_t>(dims.y) *
         static_cast<std::uint64_t>(dims.z) * perVoxel;
}

namespace {

std::uint64_t voxelsBytes(Index3 dims, double perVoxel) {
  return static_cast<std::uint64_t>(std::ceil(static_cast<double>(dims.volume()) * perVoxel));
}

}  // namespace

std::uint64_t contextWholeBytes(Index3 dims, bool withNormals, const ContextCosts& costs) {
  return denseLevelBytes(dims, withNormals) +
         voxelsBytes(dims, costs.shownPerVoxel + costs.madePerVoxel);
}

std::uint64_t contextWindowBytes(Index3 dims, bool withNormals, const ContextCosts& costs) {
  return 2 * denseLevelBytes(dims, withNormals) +
         voxelsBytes(dims, costs.shownPerVoxel + costs.madePerVoxel);
}

int contextLevel(const store::StoreMetadata& meta, std::uint64_t budgetBytes, bool withNormals,
                 const ContextCosts& costs) {
  const int levels = static_cast<int>(meta.levels.size());
  for (int level = 0; level < levels; ++level)
    if (contextWholeBytes(meta.levels[static_cast<std::size_t>(level)].dims, withNormals, costs) <=
        budgetBytes)
      return level;
  return levels - 1;
}

std::uint64_t contextPlanBytes(const store::StoreMetadata& meta, const ContextPlan& plan,
                               bool withNormals, const ContextCosts& costs) {
  std::uint64_t bytes = contextWholeBytes(
      meta.levels[static_cast<std::size_t>(plan.wholeLevel)].dims, withNormals, costs);
  for (const LevelBox& box : plan.windows)
    bytes += contextWindowBytes(box.dims(), withNormals, costs);
  return bytes;
}

WorldBox DenseLevel::domain() const {
  WorldBox box;
  for (int a = 0; a < 3; ++a) {
    box.min[a] = static_cast<float>(origin[a]);
    box.max[a] = static_cast<float>(origin[a] + spacing[a] * static_cast<double>(dims[a] - 1));
  }
  return box;
}

DenseLevel readDenseLevel(const store::StoreReader& reader, int level, const std::string& storeName,
                          bool withNormals) {
  const store::StoreMetadata& meta = reader.metadata();
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(meta.levels.size()));
  return readDenseBox(reader, {level, {}, meta.levels[static_cast<std::size_t>(level)].dims},
                      storeName, withNormals);
}

DenseLevel readDenseBox(const store::StoreReader& reader, const LevelBox& box,
                        const std::string& storeName, bool withNormals) {
  const store::StoreMetadata& meta = reader.metadata();
  const int level = box.level;
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(meta.levels.size()));
  const store::LevelGeometry& geometry = meta.levels[static_cast<std::size_t>(level)];
  for (int a = 0; a < 3; ++a)
    KINVIS_CHECK(0 <= box.lo[a] && box.lo[a] < box.hi[a] && box.hi[a] <= geometry.dims[a]);
  DenseLevel dense;
  dense.level = level;
  dense.lo = box.lo;
  dense.dims = box.dims();
  dense.spacing = geometry.spacing;
  for (int a = 0; a < 3; ++a)
    dense.origin[a] = geometry.origin[a] + geometry.spacing[a] * static_cast<double>(box.lo[a]);
  dense.scalar.assign(dense.voxelCount(), static_cast<float>(meta.valueMin));
  dense.opacity.assign(dense.voxelCount(), 0);
  std::vector<store::BrickRecord> records = reader.readIndex(level, 0, reader.indexRows(level));
  if (withNormals) {
    // The reference is the whole level's, so that windows shade as the level does.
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
  std::erase_if(records, [&](const store::BrickRecord& record) {
    return !brickMeets(store::brickFromKey(record.key, geometry.bricks), b, box);
  });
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
    forEachOwnedSample(geometry, b, brick, dense, [&](std::size_t from, std::size_t to) {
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
  std::fill(level.opacity.begin(), level.opacity.end(), std::uint8_t{0});
  tbb::parallel_for(std::size_t{0}, stored.size(), [&](std::size_t r) {
    const Index3 brick = store::brickFromKey(stored[r].key, geometry.bricks);
    forEachOwnedSample(geometry, brickSize, brick, level, [&](std::size_t, std::size_t to) {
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

ContextPlan planContext(const store::StoreMetadata& meta, std::uint64_t budgetBytes,
                        bool withNormals, const ContextFocus* focus, const ContextCosts& costs) {
  ContextPlan plan;
  plan.wholeLevel = contextLevel(meta, budgetBytes, withNormals, costs);
  if (!focus || plan.wholeLevel == 0 || !(focus->pixelsPerUnit > 0) || !(focus->pixelError > 0))
    return plan;
  auto level = [&](int l) -> const store::LevelGeometry& {
    return meta.levels[static_cast<std::size_t>(l)];
  };
  auto voxel = [&](int l) {
    const Vec3d s = level(l).spacing;
    return std::min({s.x, s.y, s.z});
  };
  // As the particles choose: the coarsest level whose voxel spans at most the pixel error.
  const double reach = focus->pixelError / focus->pixelsPerUnit;
  int finest = 0;
  while (finest < plan.wholeLevel && voxel(finest + 1) <= reach) ++finest;
  // The finest level that fits whole is fine enough where the view looks.
  if (finest >= plan.wholeLevel) return plan;
  const int whole = contextLevel(meta, budgetBytes / 2, withNormals, costs);
  plan.wholeLevel = whole;
  const std::uint64_t wholeBytes = contextWholeBytes(level(whole).dims, withNormals, costs);
  const std::uint64_t left = budgetBytes > wholeBytes ? budgetBytes - wholeBytes : 0;
  const double perVoxel = 2.0 * static_cast<double>(denseLevelBytes({1, 1, 1}, withNormals)) +
                          costs.shownPerVoxel + costs.madePerVoxel;
  int count = std::min(whole - finest, kMaxWindows);
  std::int64_t side = 0;
  for (;; --count) {
    const double voxels = static_cast<double>(left) / perVoxel / count;
    side = static_cast<std::int64_t>(std::cbrt(voxels)) / 4 * 4;
    if (side >= kMinWindowSide || count == 1) break;
  }
  if (side < kMinWindowSide) return plan;
  const std::int64_t grid = side / 4;
  for (int l = finest; l < finest + count; ++l) {
    const store::LevelGeometry& g = level(l);
    LevelBox box{l, {}, {}};
    bool wholeLevel = true;
    for (int a = 0; a < 3; ++a) {
      const std::int64_t n = std::min(side, g.dims[a]);
      const double extent = static_cast<double>(g.dims[a]);
      const double centre =
          std::clamp((focus->point[a] - g.origin[a]) / g.spacing[a], -extent, 2 * extent);
      const std::int64_t snapped = std::llround(centre / static_cast<double>(grid)) * grid;
      box.lo[a] = std::clamp<std::int64_t>(snapped - n / 2, 0, g.dims[a] - n);
      box.hi[a] = box.lo[a] + n;
      wholeLevel = wholeLevel && n == g.dims[a];
    }
    plan.windows.push_back(box);
    // The coarser windows would lie wholly behind this one.
    if (wholeLevel) break;
  }
  return plan;
}

namespace {

struct ClipVertex {
  Vec3f position, normal;
};
// A convex polygon of a clipped triangle: each of the six planes of a box adds at most one
// vertex to the three.
struct ClipPolygon {
  std::array<ClipVertex, 12> vertices;
  int count = 0;
};

// The part of `polygon` where position[axis] <= value (`below`) or >= value.
ClipPolygon clipByPlane(const ClipPolygon& polygon, int axis, float value, bool below) {
  ClipPolygon out;
  auto inside = [&](const ClipVertex& v) {
    return below ? value - v.position[axis] : v.position[axis] - value;
  };
  for (int i = 0; i < polygon.count; ++i) {
    const ClipVertex& a = polygon.vertices[static_cast<std::size_t>(i)];
    const ClipVertex& b = polygon.vertices[static_cast<std::size_t>((i + 1) % polygon.count)];
    const float da = inside(a), db = inside(b);
    if (da >= 0) out.vertices[static_cast<std::size_t>(out.count++)] = a;
    if ((da >= 0) != (db >= 0)) {
      const float t = da / (da - db);
      ClipVertex cut{a.position + (b.position - a.position) * t,
                     normalize(a.normal + (b.normal - a.normal) * t)};
      cut.position[axis] = value;  // exactly on the plane, as the neighbouring piece's cut
      out.vertices[static_cast<std::size_t>(out.count++)] = cut;
    }
  }
  if (out.count < 3) out.count = 0;
  return out;
}

// The six half-spaces outside a box, as (axis, value, below).
struct HalfSpace {
  int axis;
  float value;
  bool below;
};
std::array<HalfSpace, 6> outsideOf(const WorldBox& box) {
  return {{{0, box.min.x, true},
           {0, box.max.x, false},
           {1, box.min.y, true},
           {1, box.max.y, false},
           {2, box.min.z, true},
           {2, box.max.z, false}}};
}

}  // namespace

Isosurface clipIsosurface(const Isosurface& surface, const WorldBox* inside,
                          std::span<const WorldBox> outside) {
  const auto& positions = surface.mesh.positions;
  Isosurface out;
  std::vector<std::uint32_t> remap(positions.size(), ~std::uint32_t{0});
  auto keep = [&](std::uint32_t v) {
    if (remap[v] == ~std::uint32_t{0}) {
      remap[v] = static_cast<std::uint32_t>(out.mesh.positions.size());
      out.mesh.positions.push_back(positions[v]);
      out.normals.push_back(surface.normals[v]);
    }
    return remap[v];
  };
  auto emit = [&](const ClipPolygon& polygon) {
    const auto first = static_cast<std::uint32_t>(out.mesh.positions.size());
    for (int i = 0; i < polygon.count; ++i) {
      out.mesh.positions.push_back(polygon.vertices[static_cast<std::size_t>(i)].position);
      out.normals.push_back(polygon.vertices[static_cast<std::size_t>(i)].normal);
    }
    for (int i = 1; i + 1 < polygon.count; ++i)
      out.mesh.triangles.push_back({first, first + static_cast<std::uint32_t>(i),
                                    first + static_cast<std::uint32_t>(i + 1)});
  };
  // Where all three corners lie beyond one of the half-spaces' planes (w.r.t. `below`).
  auto allBeyond = [&](const std::array<std::uint32_t, 3>& t, const HalfSpace& h) {
    for (std::uint32_t v : t) {
      const float c = positions[v][h.axis];
      if (h.below ? !(c < h.value) : !(c > h.value)) return false;
    }
    return true;
  };
  std::vector<ClipPolygon> pieces, next;
  for (const auto& t : surface.mesh.triangles) {
    // Wholly out of `inside`, wholly in a box cut out, or wholly kept: no cutting.
    bool dropped = false, whole = true;
    if (inside)
      for (const HalfSpace& h : outsideOf(*inside)) {
        if (allBeyond(t, h)) dropped = true;
        for (std::uint32_t v : t) {
          const float c = positions[v][h.axis];
          if (h.below ? c < h.value : c > h.value) whole = false;
        }
      }
    for (const WorldBox& box : outside) {
      if (dropped) break;
      bool clear = false;
      for (const HalfSpace& h : outsideOf(box)) clear = clear || allBeyond(t, h);
      if (clear) continue;
      whole = false;
      if (box.contains(positions[t[0]]) && box.contains(positions[t[1]]) &&
          box.contains(positions[t[2]]))
        dropped = true;
    }
    if (dropped) continue;
    if (whole) {
      out.mesh.triangles.push_back({keep(t[0]), keep(t[1]), keep(t[2])});
      continue;
    }
    ClipPolygon polygon;
    for (std::uint32_t v : t)
      polygon.vertices[static_cast<std::size_t>(polygon.count++)] = {positions[v],
                                                                     surface.normals[v]};
    if (inside)
      for (const HalfSpace& h : outsideOf(*inside))
        if (polygon.count > 0) polygon = clipByPlane(polygon, h.axis, h.value, !h.below);
    if (polygon.count == 0) continue;
    // Outside each box: the parts beyond each of its six planes in turn, what is left
    // after the six being inside it.
    pieces.assign(1, polygon);
    for (const WorldBox& box : outside) {
      next.clear();
      for (ClipPolygon rest : pieces) {
        for (const HalfSpace& h : outsideOf(box)) {
          if (rest.count == 0) break;
          const ClipPolygon beyond = clipByPlane(rest, h.axis, h.value, h.below);
          if (beyond.count > 0) next.push_back(beyond);
          rest = clipByPlane(rest, h.axis, h.value, !h.below);
        }
      }
      pieces.swap(next);
    }
    for (const ClipPolygon& piece : pieces) emit(piece);
  }
  return out;
}

Isosurface joinIsosurfaces(std::span<const Isosurface> pieces) {
  Isosurface out;
  for (const Isosurface& piece : pieces) {
    const auto first = static_cast<std::uint32_t>(out.mesh.positions.size());
    out.mesh.positions.insert(out.mesh.positions.end(), piece.mesh.positions.begin(),
                              piece.mesh.positions.end());
    out.normals.insert(out.normals.end(), piece.normals.begin(), piece.normals.end());
    for (const auto& t : piece.mesh.triangles)
      out.mesh.triangles.push_back({first + t[0], first + t[1], first + t[2]});
  }
  return out;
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
