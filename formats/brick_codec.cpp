#include "formats/brick_codec.h"

#include <blosc.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "base/check.h"

namespace kinvis::store {

std::uint16_t floatToHalf(float value) {
  const _Float16 half = static_cast<_Float16>(value);
  std::uint16_t bits;
  std::memcpy(&bits, &half, sizeof bits);
  return bits;
}

float halfToFloat(std::uint16_t bits) {
  _Float16 half;
  std::memcpy(&half, &bits, sizeof bits);
  return static_cast<float>(half);
}

std::uint32_t crc32Of(std::span<const unsigned char> bytes) {
  uLong crc = crc32(0L, Z_NULL, 0);
  std::size_t offset = 0;
  while (offset < bytes.size()) {
    const auto piece = static_cast<uInt>(std::min<std::size_t>(bytes.size() - offset, 1u << 30));
    crc = crc32(crc, bytes.data() + offset, piece);
    offset += piece;
  }
  return static_cast<std::uint32_t>(crc);
}

std::vector<unsigned char> bloscCompress(std::span<const unsigned char> raw, std::size_t typeSize,
                                         const Compression& compression) {
  static const char* const kNames[] = {"blosclz", "lz4", "lz4hc", "snappy", "zlib", "zstd"};
  KINVIS_CHECK(compression.compressor >= 0 && compression.compressor <= 5);
  std::vector<unsigned char> out(raw.size() + BLOSC_MAX_OVERHEAD);
  // The _ctx call keeps no global state, so TBB workers compress bricks concurrently.
  const int written = blosc_compress_ctx(
      compression.level, compression.shuffle ? BLOSC_SHUFFLE : BLOSC_NOSHUFFLE, typeSize,
      raw.size(), raw.data(), out.data(), out.size(), kNames[compression.compressor], 0, 1);
  KINVIS_CHECK(written > 0);
  out.resize(static_cast<std::size_t>(written));
  return out;
}

bool bloscDecompress(std::span<const unsigned char> compressed, std::size_t expectedBytes,
                     std::vector<unsigned char>& raw) {
  if (compressed.size() < BLOSC_MIN_HEADER_LENGTH) return false;
  std::size_t nbytes = 0, cbytes = 0, blocksize = 0;
  blosc_cbuffer_sizes(compressed.data(), &nbytes, &cbytes, &blocksize);
  if (nbytes != expectedBytes || cbytes != compressed.size()) return false;
  raw.resize(expectedBytes);
  const int got = blosc_decompress_ctx(compressed.data(), raw.data(), raw.size(), 1);
  return got == static_cast<int>(expectedBytes);
}

std::uint8_t quantizeOpacity(float opacity) {
  return static_cast<std::uint8_t>(std::lround(std::clamp(opacity, 0.0f, 1.0f) * 255.0f));
}

bool brickIsEmpty(std::span<const float> opacity) {
  return std::all_of(opacity.begin(), opacity.end(),
                     [](float a) { return quantizeOpacity(a) == 0; });
}

namespace {

template <typename T>
void encodeScalarAs(std::span<const float> values, std::vector<unsigned char>& raw) {
  raw.resize(values.size() * sizeof(T));
  for (std::size_t i = 0; i < values.size(); ++i) {
    T stored;
    if constexpr (std::is_floating_point_v<T>) {
      stored = values[i];
    } else {
      const double clamped = std::clamp<double>(std::nearbyint(values[i]),
                                                std::numeric_limits<T>::lowest(),
                                                std::numeric_limits<T>::max());
      stored = static_cast<T>(clamped);
    }
    std::memcpy(raw.data() + i * sizeof(T), &stored, sizeof(T));
  }
}

void encodeScalar(ScalarType type, std::span<const float> values,
                  std::vector<unsigned char>& raw) {
  switch (type) {
    case ScalarType::kU8: encodeScalarAs<std::uint8_t>(values, raw); break;
    case ScalarType::kI8: encodeScalarAs<std::int8_t>(values, raw); break;
    case ScalarType::kU16: encodeScalarAs<std::uint16_t>(values, raw); break;
    case ScalarType::kI16: encodeScalarAs<std::int16_t>(values, raw); break;
    case ScalarType::kF32: encodeScalarAs<float>(values, raw); break;
    default: KINVIS_CHECK(false && "stored scalar type must be u8, i8, u16, i16 or f32");
  }
}

template <typename T>
void decodeScalarAs(const unsigned char* raw, std::size_t count, std::vector<float>& out) {
  out.resize(count);
  for (std::size_t i = 0; i < count; ++i) {
    T stored;
    std::memcpy(&stored, raw + i * sizeof(T), sizeof(T));
    out[i] = static_cast<float>(stored);
  }
}

template <typename T>
void appendValue(std::vector<unsigned char>& raw, std::size_t index, T value) {
  std::memcpy(raw.data() + index * sizeof(T), &value, sizeof(T));
}

template <typename T>
T loadValue(const unsigned char* raw, std::size_t index) {
  T value;
  std::memcpy(&value, raw + index * sizeof(T), sizeof(T));
  return value;
}

// Curvatures beyond 1000 per smallest voxel edge are numerical noise from a vanishing gradient.
constexpr float kMaxScaledCurvature = 1000.0f;

}  // namespace

EncodedBrick encodeBrick(const BrickFields& fields, Index3 brick, const StoreMetadata& meta,
                         int level) {
  const std::size_t count = static_cast<std::size_t>(meta.brickSize) * meta.brickSize *
                            meta.brickSize;
  KINVIS_CHECK_EQ(fields.scalar.size(), count);
  KINVIS_CHECK_EQ(fields.gradient.size(), count);
  KINVIS_CHECK_EQ(fields.opacity.size(), count);
  const LevelGeometry& geometry = meta.levels[static_cast<std::size_t>(level)];
  EncodedBrick encoded;
  encoded.brick = brick;
  BrickRecord& record = encoded.record;
  record.key = brickKey(brick, geometry.bricks);
  const auto [minIt, maxIt] = std::minmax_element(fields.scalar.begin(), fields.scalar.end());
  record.scalarMin = *minIt;
  record.scalarMax = *maxIt;

  std::vector<unsigned char> raw;
  auto finishField = [&](Field field, std::size_t typeSize) {
    const int index = static_cast<int>(field);
    encoded.chunks[index] = bloscCompress(raw, typeSize, meta.compression);
    record.bytes[index] = static_cast<std::uint32_t>(encoded.chunks[index].size());
    record.crc32[index] = crc32Of(encoded.chunks[index]);
  };

  encodeScalar(meta.scalarType, fields.scalar, raw);
  finishField(Field::kScalar, scalarTypeSize(meta.scalarType));

  float gradientScale = 0;
  for (const Vec3f& g : fields.gradient)
    gradientScale = std::max({gradientScale, std::abs(g.x), std::abs(g.y), std::abs(g.z)});
  record.gradientScale = gradientScale;
  raw.resize(count * 3 * sizeof(std::int16_t));
  const float toStored = gradientScale > 0 ? 32767.0f / gradientScale : 0.0f;
  for (std::size_t i = 0; i < count; ++i)
    for (int axis = 0; axis < 3; ++axis)
      appendValue(raw, i * 3 + axis,
                  static_cast<std::int16_t>(std::lround(fields.gradient[i][axis] * toStored)));
  finishField(Field::kGradient, sizeof(std::int16_t));

  raw.resize(count * 2 * sizeof(std::uint16_t));
  const auto length = static_cast<float>(geometry.curvatureLength);
  for (std::size_t i = 0; i < count; ++i) {
    const float scaled1 =
        std::clamp(fields.k1[i] * length, -kMaxScaledCurvature, kMaxScaledCurvature);
    const float scaled2 =
        std::clamp(fields.k2[i] * length, -kMaxScaledCurvature, kMaxScaledCurvature);
    appendValue(raw, i * 2, floatToHalf(scaled1));
    appendValue(raw, i * 2 + 1, floatToHalf(scaled2));
  }
  finishField(Field::kCurvature, sizeof(std::uint16_t));

  raw.resize(count * 3);
  for (std::size_t i = 0; i < count; ++i)
    for (int axis = 0; axis < 3; ++axis)
      appendValue(raw, i * 3 + axis,
                  static_cast<std::int8_t>(std::lround(
                      std::clamp(fields.direction[i][axis], -1.0f, 1.0f) * 127.0f)));
  finishField(Field::kDirection, 1);

  raw.resize(count);
  float opacityMax = 0;
  for (std::size_t i = 0; i < count; ++i) {
    const std::uint8_t stored = quantizeOpacity(fields.opacity[i]);
    raw[i] = stored;
    opacityMax = std::max(opacityMax, stored / 255.0f);
  }
  record.opacityMax = opacityMax;
  finishField(Field::kOpacity, 1);
  return encoded;
}

ChunkStatus decodeField(Field field, std::span<const unsigned char> chunk,
                        const BrickRecord& record, const StoreMetadata& meta, int level,
                        BrickFields& fields) {
  const std::size_t count = static_cast<std::size_t>(meta.brickSize) * meta.brickSize *
                            meta.brickSize;
  const std::size_t expected =
      count * fieldComponents(field) * fieldComponentBytes(field, meta.scalarType);
  thread_local std::vector<unsigned char> raw;
  if (!bloscDecompress(chunk, expected, raw)) return ChunkStatus::kCorrupt;
  const unsigned char* data = raw.data();
  switch (field) {
    case Field::kScalar:
      switch (meta.scalarType) {
        case ScalarType::kU8: decodeScalarAs<std::uint8_t>(data, count, fields.scalar); break;
        case ScalarType::kI8: decodeScalarAs<std::int8_t>(data, count, fields.scalar); break;
        case ScalarType::kU16: decodeScalarAs<std::uint16_t>(data, count, fields.scalar); break;
        case ScalarType::kI16: decodeScalarAs<std::int16_t>(data, count, fields.scalar); break;
        case ScalarType::kF32: decodeScalarAs<float>(data, count, fields.scalar); break;
        default: return ChunkStatus::kCorrupt;
      }
      break;
    case Field::kGradient: {
      fields.gradient.resize(count);
      const float scale = record.gradientScale / 32767.0f;
      for (std::size_t i = 0; i < count; ++i)
        for (int axis = 0; axis < 3; ++axis)
          fields.gradient[i][axis] = loadValue<std::int16_t>(data, i * 3 + axis) * scale;
      break;
    }
    case Field::kCurvature: {
      fields.k1.resize(count);
      fields.k2.resize(count);
      const auto inverse =
          static_cast<float>(1.0 / meta.levels[static_cast<std::size_t>(level)].curvatureLength);
      for (std::size_t i = 0; i < count; ++i) {
        fields.k1[i] = halfToFloat(loadValue<std::uint16_t>(data, i * 2)) * inverse;
        fields.k2[i] = halfToFloat(loadValue<std::uint16_t>(data, i * 2 + 1)) * inverse;
      }
      break;
    }
    case Field::kDirection:
      fields.direction.resize(count);
      for (std::size_t i = 0; i < count; ++i)
        for (int axis = 0; axis < 3; ++axis)
          fields.direction[i][axis] = loadValue<std::int8_t>(data, i * 3 + axis) / 127.0f;
      break;
    case Field::kOpacity:
      fields.opacity.resize(count);
      for (std::size_t i = 0; i < count; ++i) fields.opacity[i] = data[i] / 255.0f;
      break;
  }
  return ChunkStatus::kOk;
}

}  // namespace kinvis::store
