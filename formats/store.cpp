#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <string_view>

#include <nlohmann/json.hpp>

#include "base/check.h"
#include "formats/store.h"

namespace kinvis::store {

const char* fieldName(Field field) {
  static const char* const kNames[] = {"scalar", "gradient", "curvature", "direction", "opacity"};
  return kNames[static_cast<int>(field)];
}

int fieldComponents(Field field, int version) {
  if (field == Field::kDirection && version >= 2) return 2;
  static const int kComponents[] = {1, 3, 2, 3, 1};
  return kComponents[static_cast<int>(field)];
}

ScalarType scalarFileType(const StoreMetadata& meta) {
  if (meta.formatVersion >= 2 && meta.scalarType == ScalarType::kF32) return ScalarType::kU16;
  return meta.scalarType;
}

float gradientLevels(int version) {
  return version >= 2 ? 2047.0f : 32767.0f;
}

std::size_t fieldComponentBytes(Field field, const StoreMetadata& meta) {
  switch (field) {
    case Field::kScalar:
      return scalarTypeSize(scalarFileType(meta));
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

void RecordChecksum::addBytes(const void* bytes, std::size_t count) {
  crc_ = static_cast<std::uint32_t>(
      crc32(crc_, static_cast<const Bytef*>(bytes), static_cast<uInt>(count)));
}

// x86-64 and every platform kinvis builds on are little-endian; the fields are copied one by
// one so that struct padding never enters the sum.
void RecordChecksum::add(const BrickRecord& row) {
  addBytes(&row.key, sizeof row.key);
  addBytes(&row.scalarMin, sizeof row.scalarMin);
  addBytes(&row.scalarMax, sizeof row.scalarMax);
  addBytes(&row.opacityMax, sizeof row.opacityMax);
  addBytes(&row.gradientScale, sizeof row.gradientScale);
  addBytes(row.bytes.data(), sizeof row.bytes);
  addBytes(row.crc32.data(), sizeof row.crc32);
}

void RecordChecksum::add(const EmptyRun& run) {
  addBytes(&run.firstKey, sizeof run.firstKey);
  addBytes(&run.count, sizeof run.count);
  addBytes(&run.scalarMin, sizeof run.scalarMin);
  addBytes(&run.scalarMax, sizeof run.scalarMax);
}

std::uint32_t metadataChecksum(const StoreMetadata& meta) {
  const std::pair<const char*, std::string> attributes[] = {
      {"kinvis_version", meta.kinvisVersion},
      {"source", meta.source.description},
      {"source_type", std::string(scalarTypeName(meta.source.type))},
      {"scalar_type", std::string(scalarTypeName(meta.scalarType))},
      {"up_axis", meta.source.upAxis},
      {"brick_size", std::to_string(meta.brickSize)},
      {"level_count", std::to_string(meta.levels.size())},
      {"transfer_function", meta.transferFunction},
      {"parameters", meta.parameters},
      {"compression", meta.compressionJson},
  };
  std::string text;
  for (const auto& [name, value] : attributes) ((text += name) += '=') += value + '\n';
  // Format version 3's, only where present, so the sums of versions 1 and 2 are unchanged.
  if (!meta.partitions.empty()) text += "partitions=" + partitionsToJson(meta.partitions) + '\n';
  if (meta.partitionIndex >= 0) text += "partition=" + std::to_string(meta.partitionIndex) + '\n';
  return static_cast<std::uint32_t>(crc32(crc32(0, nullptr, 0),
                                          reinterpret_cast<const Bytef*>(text.data()),
                                          static_cast<uInt>(text.size())));
}

std::string partitionsToJson(const std::vector<Partition>& partitions) {
  nlohmann::json list = nlohmann::json::array();
  for (const Partition& partition : partitions)
    list.push_back({{"file", partition.file},
                    {"level", partition.level},
                    {"first_key", partition.firstKey},
                    {"end_key", partition.endKey},
                    {"index_crc32", partition.indexCrc32}});
  return list.dump();
}

std::vector<Partition> partitionsFromJson(const std::string& json) {
  std::vector<Partition> partitions;
  const nlohmann::json list = nlohmann::json::parse(json);
  if (!list.is_array()) throw std::invalid_argument("not a list");
  for (const nlohmann::json& entry : list) {
    Partition partition;
    partition.file = entry.at("file").get<std::string>();
    partition.level = entry.at("level").get<int>();
    partition.firstKey = entry.at("first_key").get<std::uint64_t>();
    partition.endKey = entry.at("end_key").get<std::uint64_t>();
    partition.indexCrc32 = entry.at("index_crc32").get<std::uint32_t>();
    partitions.push_back(std::move(partition));
  }
  return partitions;
}

bool hasStoreSignature(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char signature[8] = {};
  in.read(signature, sizeof signature);
  return in.gcount() == 8 &&
         std::string_view(signature, 8) == std::string_view("\x89HDF\r\n\x1a\n", 8);
}

}  // namespace kinvis::store
