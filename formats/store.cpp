#include <algorithm>

#include "base/check.h"
#include "formats/store.h"

namespace kinvis::store {

const char* fieldName(Field field) {
  static const char* const kNames[] = {"scalar", "gradient", "curvature", "direction", "opacity"};
  return kNames[static_cast<int>(field)];
}

int fieldComponents(Field field) {
  static const int kComponents[] = {1, 3, 2, 3, 1};
  return kComponents[static_cast<int>(field)];
}

std::size_t fieldComponentBytes(Field field, ScalarType storedScalar) {
  switch (field) {
    case Field::kScalar:
      return scalarTypeSize(storedScalar);
    case Field::kGradient:
      return 2;
    case Field::kCurvature:
      return 2;
    case Field::kDirection:
      return 1;
    case Field::kOpacity:
      return 1;
  }
  return 0;
}

ScalarType storedScalarType(ScalarType sourceType) {
  switch (sourceType) {
    case ScalarType::kU8:
    case ScalarType::kI8:
    case ScalarType::kU16:
    case ScalarType::kI16:
    case ScalarType::kF32:
      return sourceType;
    default:
      return ScalarType::kF32;
  }
}

Index3 bricksForDims(Index3 dims, int brickSize) {
  KINVIS_CHECK(brickSize >= 4);
  const std::int64_t stride = brickSize - 1;
  Index3 bricks;
  for (int axis = 0; axis < 3; ++axis)
    bricks[axis] = std::max<std::int64_t>(1, (dims[axis] - 1 + stride - 1) / stride);
  return bricks;
}

Index3 ownedSampleCounts(const LevelGeometry& level, int brickSize, Index3 brick) {
  const std::int64_t stride = brickSize - 1;
  Index3 count;
  for (int a = 0; a < 3; ++a) {
    const std::int64_t start = stride * brick[a];
    const std::int64_t end = brick[a] == level.bricks[a] - 1 ? level.dims[a] : start + stride;
    count[a] = std::min<std::int64_t>(end, level.dims[a]) - start;
  }
  return count;
}

Index3 coarserDims(Index3 dims) {
  return {(dims.x + 1) / 2, (dims.y + 1) / 2, (dims.z + 1) / 2};
}

std::vector<LevelGeometry> levelPyramid(const VolumeInfo& info, int brickSize) {
  std::vector<LevelGeometry> levels;
  LevelGeometry level;
  level.dims = info.dims;
  level.spacing = info.spacing;
  level.origin = info.origin;
  for (;;) {
    level.bricks = bricksForDims(level.dims, brickSize);
    level.curvatureLength = std::min({level.spacing.x, level.spacing.y, level.spacing.z});
    levels.push_back(level);
    if (level.bricks == Index3{1, 1, 1}) break;
    // Coarse voxel j sits at fine coordinate 2j + 1/2 (preprocess/downsample.h).
    for (int axis = 0; axis < 3; ++axis) level.origin[axis] += 0.5 * level.spacing[axis];
    level.spacing = level.spacing * 2.0;
    level.dims = coarserDims(level.dims);
  }
  return levels;
}

}  // namespace kinvis::store
