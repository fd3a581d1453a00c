#include "formats/vdb_volume.h"

#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <new>
#include <stdexcept>

#include "base/check.h"
#include "base/error.h"

namespace kinvis {

namespace {

void initializeOpenVdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

std::string gridList(const openvdb::GridPtrVec& grids) {
  if (grids.empty()) return "the file has no grids";
  std::string list = "the file has";
  for (std::size_t i = 0; i < grids.size(); ++i)
    list += (i == 0 ? " \"" : ", \"") + grids[i]->getName() + "\" (" + grids[i]->valueType() + ")";
  return list;
}

bool isScalarGrid(const openvdb::GridBase& grid) {
  return grid.isType<openvdb::FloatGrid>() || grid.isType<openvdb::DoubleGrid>();
}

// Spacing from the grid's index-to-world map. kinvis volumes are axis-aligned boxes (world =
// origin + spacing * index per axis), so only maps whose linear part is diagonal and positive
// fit; anything else is rejected rather than silently resampled.
Vec3d voxelSpacing(const openvdb::math::Transform& transform, const std::string& where) {
  if (!transform.isLinear())
    throw InputError("the grid has a non-linear (frustum) transform", where,
                     "resample the grid to a linear transform, e.g. with vdb_tool or Houdini");
  const openvdb::Mat4d matrix = transform.baseMap()->getAffineMap()->getMat4();
  Vec3d spacing;
  for (int axis = 0; axis < 3; ++axis) spacing[axis] = matrix(axis, axis);
  const double scale = std::max({std::abs(spacing.x), std::abs(spacing.y), std::abs(spacing.z)});
  for (int row = 0; row < 3; ++row)
    for (int column = 0; column < 3; ++column)
      if (row != column && std::abs(matrix(row, column)) > 1e-9 * scale)
        throw InputError("the grid's transform rotates or shears its voxels", where,
                         "kinvis needs axis-aligned voxels; resample the grid first");
  for (int axis = 0; axis < 3; ++axis)
    if (!(spacing[axis] > 0.0))
      throw InputError(
          std::string("the grid's transform has a non-positive scale along ") + "xyz"[axis], where,
          "kinvis needs axis-aligned voxels; resample the grid first");
  return spacing;
}

template <typename GridT>
class VdbGridVolume final : public VolumeSource {
 public:
  VdbGridVolume(typename GridT::ConstPtr grid, VolumeInfo info, openvdb::Coord minVoxel)
      : grid_(std::move(grid)), info_(std::move(info)), minVoxel_(minVoxel) {}

  const VolumeInfo& info() const override { return info_; }
  // Each call reads through its own accessor on the const tree, so calls never share a cache.
  bool threadSafe() const override { return true; }

  void read(Index3 begin, Index3 count, float* out) override {
    checkBoxInside(begin, count, info_.dims);
    // getValue() returns the stored value whether the voxel is active or not: the background
    // away from any data, and e.g. -background inside a narrow-band level set, whose sign
    // carries the inside/outside information.
    auto accessor = grid_->getConstAccessor();
    for (std::int64_t z = 0; z < count.z; ++z)
      for (std::int64_t y = 0; y < count.y; ++y)
        for (std::int64_t x = 0; x < count.x; ++x) {
          const Index3 voxel{begin.x + x, begin.y + y, begin.z + z};
          const openvdb::Coord coord(minVoxel_.x() + static_cast<openvdb::Int32>(voxel.x),
                                     minVoxel_.y() + static_cast<openvdb::Int32>(voxel.y),
                                     minVoxel_.z() + static_cast<openvdb::Int32>(voxel.z));
          const float value = static_cast<float>(accessor.getValue(coord));
          if (!std::isfinite(value)) throwNonFiniteVoxel(value, voxel, info_.description);
          *out++ = value;
        }
  }

 private:
  typename GridT::ConstPtr grid_;
  VolumeInfo info_;
  openvdb::Coord minVoxel_;  // the VDB index of volume voxel (0, 0, 0)
};

template <typename GridT>
std::unique_ptr<VolumeSource> makeVolume(const openvdb::GridBase::Ptr& base, ScalarType type,
                                         const std::string& where) {
  typename GridT::ConstPtr grid = openvdb::gridConstPtrCast<GridT>(base);
  KINVIS_CHECK(grid != nullptr);
  const openvdb::CoordBBox box = grid->evalActiveVoxelBoundingBox();
  if (box.empty())
    throw InputError("the grid has no active voxels", where,
                     "pick another grid with {grid}, or check the file");
  VolumeInfo info;
  info.type = type;
  info.description = where;
  const openvdb::Coord extent = box.dim();
  info.dims = {extent.x(), extent.y(), extent.z()};
  info.spacing = voxelSpacing(grid->transform(), where);
  const openvdb::Vec3d origin = grid->transform().indexToWorld(box.min());
  info.origin = {origin.x(), origin.y(), origin.z()};
  validateVolumeInfo(info, where);
  return std::make_unique<VdbGridVolume<GridT>>(grid, info, box.min());
}

}  // namespace

constexpr const char* kVdbDamagedHint = "write the file again, or check it with vdb_print";

std::unique_ptr<VolumeSource> openVdbVolume(const std::string& path, const std::string& gridName) {
  initializeOpenVdb();
  std::error_code ignored;
  if (!std::filesystem::exists(path, ignored)) throw InputError("cannot open: no such file", path);
  try {
    openvdb::io::File file(path);
    // Without delayed loading every leaf is read now, so a truncated file fails here rather
    // than in the middle of preprocessing.
    file.open(/*delayLoad=*/false);
    // OpenVDB lists a file's grids by name, not in the order they were written, so "the first
    // scalar grid" is the first in name order; it is at least the same on every run.
    const openvdb::GridPtrVecPtr grids = file.readAllGridMetadata();
    const openvdb::GridBase* chosen = nullptr;
    for (const auto& grid : *grids) {
      if (gridName.empty() ? isScalarGrid(*grid) : grid->getName() == gridName) {
        chosen = grid.get();
        break;
      }
    }
    if (!chosen && gridName.empty())
      throw InputError("the file has no scalar (float or double) grid", path, gridList(*grids));
    if (!chosen)
      throw InputError("the file has no grid named \"" + gridName + "\"", path, gridList(*grids));
    if (!isScalarGrid(*chosen))
      throw InputError("grid \"" + chosen->getName() + "\" holds " + chosen->valueType() +
                           " values, not float or double scalars",
                       path, gridList(*grids));
    const std::string name = chosen->getName();
    const openvdb::GridBase::Ptr grid = file.readGrid(name);
    file.close();
    const std::string where = path + ":" + name;
    if (grid->isType<openvdb::FloatGrid>())
      return makeVolume<openvdb::FloatGrid>(grid, ScalarType::kF32, where);
    return makeVolume<openvdb::DoubleGrid>(grid, ScalarType::kF64, where);
  } catch (const openvdb::Exception& e) {
    throw InputError(std::string("cannot read the OpenVDB file: ") + e.what(), path);
  } catch (const std::bad_alloc&) {
    // OpenVDB allocates what a compressed block's size field says before reading it (io::
    // bloscFromStream), so a damaged size asks for terabytes (found by the vdb fuzz target).
    throw InputError(
        "cannot read the OpenVDB file: a size stored in it asks for more memory "
        "than there is, so the file is damaged",
        path, kVdbDamagedHint);
  } catch (const std::length_error&) {
    throw InputError(
        "cannot read the OpenVDB file: a size stored in it is impossible, so the "
        "file is damaged",
        path, kVdbDamagedHint);
  }
}

}  // namespace kinvis
