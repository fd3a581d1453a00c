#include "formats/brick_codec.h"

#include <blosc.h>
#include <cpuid.h>
#include <immintrin.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

#include "base/check.h"
#include "base/min_max.h"
#include "base/target_clones.h"

namespace kinvis::store {

namespace {

// Batch float -> binary16 with the F16C instructions where the CPU has them.
__attribute__((target("avx,f16c"))) void floatsToHalvesF16c(const float* in, std::uint16_t* out,
                                                            std::size_t count) {
  std::size_t i = 0;
  for (; i + 8 <= count; i += 8) {
    const __m256 values = _mm256_loadu_ps(in + i);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + i),
                     _mm256_cvtps_ph(values, _MM_FROUND_TO_NEAREST_INT));
  }
  for (; i < count; ++i) {
    const __m128 value = _mm_set_ss(in[i]);
    out[i] = static_cast<std::uint16_t>(
        _mm_extract_epi16(_mm_cvtps_ph(value, _MM_FROUND_TO_NEAREST_INT), 0));
  }
}

// Batch binary16 -> float with F16C: exact, as the conversion in software is.
__attribute__((target("avx,f16c"))) void halvesToFloatsF16c(const std::uint16_t* in, float* out,
                                                            std::size_t count) {
  std::size_t i = 0;
  for (; i + 8 <= count; i += 8)
    _mm256_storeu_ps(out + i,
                     _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(in + i))));
  for (; i < count; ++i) out[i] = _cvtsh_ss(in[i]);
}

}  // namespace

bool cpuHasF16c() {
#if defined(__clang__)
  // Clang 14 knows no "f16c" feature string: CPUID leaf 1, ECX bit 29.
  static const bool has = [] {
    unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
    return __get_cpuid(1, &eax, &ebx, &ecx, &edx) != 0 && (ecx & (1u << 29)) != 0 &&
           __builtin_cpu_supports("avx");
  }();
#else
  static const bool has = __builtin_cpu_supports("f16c") && __builtin_cpu_supports("avx");
#endif
  return has;
}

namespace {

void floatsToHalves(const float* in, std::uint16_t* out, std::size_t count) {
  if (cpuHasF16c()) {
    floatsToHalvesF16c(in, out, count);
    return;
  }
  for (std::size_t i = 0; i < count; ++i) out[i] = floatToHalf(in[i]);
}

}  // namespace

void halvesToFloats(std::span<const std::uint16_t> in, std::span<float> out) {
  KINVIS_CHECK(out.size() == in.size());
  if (cpuHasF16c()) {
    halvesToFloatsF16c(in.data(), out.data(), in.size());
    return;
  }
  for (std::size_t i = 0; i < in.size(); ++i) out[i] = halfToFloat(in[i]);
}

// IEEE binary16 with round-to-nearest-even conversions: GCC's _Float16; clang 14 (the fuzz
// preset) has it only as __fp16 on x86-64.
#if defined(__clang__)
using Half = __fp16;
#else
using Half = _Float16;
#endif

std::uint16_t floatToHalf(float value) {
  const Half half = static_cast<Half>(value);
  std::uint16_t bits;
  std::memcpy(&bits, &half, sizeof bits);
  return bits;
}

float halfToFloat(std::uint16_t bits) {
  Half half;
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
  // Compress into a per-thread buffer and copy out only the compressed bytes, so no large
  // block is allocated (and faulted in) per chunk.
  thread_local std::vector<unsigned char> buffer;
  if (buffer.size() < raw.size() + BLOSC_MAX_OVERHEAD)
    buffer.resize(raw.size() + BLOSC_MAX_OVERHEAD);
  // The _ctx call keeps no global state, so TBB workers compress bricks concurrently.
  const int written =
      blosc_compress_ctx(compression.level, compression.shuffle ? BLOSC_SHUFFLE : BLOSC_NOSHUFFLE,
                         typeSize, raw.size(), raw.data(), buffer.data(),
                         raw.size() + BLOSC_MAX_OVERHEAD, kNames[compression.compressor], 0, 1);
  KINVIS_CHECK(written > 0);
  return std::vector<unsigned char>(buffer.begin(), buffer.begin() + written);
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
  return static_cast<std::uint8_t>(roundHalfAwayFromZero(std::clamp(opacity, 0.0f, 1.0f) * 255.0f));
}

bool brickIsEmpty(std::span<const float> opacity) {
  return std::all_of(opacity.begin(), opacity.end(),
                     [](float a) { return quantizeOpacity(a) == 0; });
}

namespace {

// out[i] = T(roundHalfAwayFromZero(transform(in[i]))): every quantised field is this loop, which
// GCC vectorises when it is written once over plain arrays like this. Cloned for AVX2 and the
// x86-64 baseline like the curvature loop (no FMA, so both give the same bytes); narrowing
// 32-bit integers to 16 or 8 bits takes many more shuffles in SSE2.
template <typename T, typename Transform>
KINVIS_CLONE_FOR_AVX2 void quantizeInto(std::span<const float> in, T* out, Transform transform) {
  for (std::size_t i = 0; i < in.size(); ++i)
    out[i] = static_cast<T>(roundHalfAwayFromZero(transform(in[i])));
}

// The components of vectors in order x0 y0 z0 x1 ..., which is how the store interleaves them,
// so vector fields quantise in one flat loop.
std::span<const float> componentsOf(std::span<const Vec3f> vectors) {
  static_assert(sizeof(Vec3f) == 3 * sizeof(float) && alignof(Vec3f) == alignof(float));
  return {reinterpret_cast<const float*>(vectors.data()), vectors.size() * 3};
}

template <typename T>
void encodeScalarAs(std::span<const float> values, std::vector<unsigned char>& raw) {
  raw.resize(values.size() * sizeof(T));
  if constexpr (std::is_floating_point_v<T>) {
    std::memcpy(raw.data(), values.data(), values.size_bytes());
  } else {
    const auto lowest = float(std::numeric_limits<T>::lowest());
    const auto highest = float(std::numeric_limits<T>::max());
    quantizeInto(values, reinterpret_cast<T*>(raw.data()),
                 [=](float v) { return std::clamp(v, lowest, highest); });
  }
}

// Float scalars from format version 2: uint16 over the brick's range [low, high], in double
// arithmetic, so that no range of floats (wider than the largest float, or narrower than its
// smallest step) overflows.
void encodeScalarOverRange(std::span<const float> values, float low, float high,
                           std::vector<unsigned char>& raw) {
  raw.resize(values.size() * sizeof(std::uint16_t));
  const double from = low, toStored = high > low ? 65535.0 / (double(high) - from) : 0.0;
  quantizeInto(values, reinterpret_cast<std::uint16_t*>(raw.data()), [=](float v) {
    return static_cast<float>(std::clamp((double(v) - from) * toStored, 0.0, 65535.0));
  });
}

void encodeScalar(ScalarType type, std::span<const float> values, std::vector<unsigned char>& raw) {
  switch (type) {
    case ScalarType::kU8:
      encodeScalarAs<std::uint8_t>(values, raw);
      break;
    case ScalarType::kI8:
      encodeScalarAs<std::int8_t>(values, raw);
      break;
    case ScalarType::kU16:
      encodeScalarAs<std::uint16_t>(values, raw);
      break;
    case ScalarType::kI16:
      encodeScalarAs<std::int16_t>(values, raw);
      break;
    case ScalarType::kF32:
      encodeScalarAs<float>(values, raw);
      break;
    default:
      KINVIS_CHECK(false && "stored scalar type must be u8, i8, u16, i16 or f32");
  }
}

// sink(i, value) for every stored scalar sample as float; false for a type a store does not
// keep.
template <typename T, typename Sink>
void forEachScalarAs(const unsigned char* raw, std::size_t count, Sink sink) {
  for (std::size_t i = 0; i < count; ++i) {
    T stored;
    std::memcpy(&stored, raw + i * sizeof(T), sizeof(T));
    sink(i, static_cast<float>(stored));
  }
}

template <typename Sink>
bool forEachScalar(ScalarType type, const unsigned char* raw, std::size_t count, Sink sink) {
  switch (type) {
    case ScalarType::kU8:
      forEachScalarAs<std::uint8_t>(raw, count, sink);
      return true;
    case ScalarType::kI8:
      forEachScalarAs<std::int8_t>(raw, count, sink);
      return true;
    case ScalarType::kU16:
      forEachScalarAs<std::uint16_t>(raw, count, sink);
      return true;
    case ScalarType::kI16:
      forEachScalarAs<std::int16_t>(raw, count, sink);
      return true;
    case ScalarType::kF32:
      forEachScalarAs<float>(raw, count, sink);
      return true;
    default:
      return false;
  }
}

template <typename T>
T loadValue(const unsigned char* raw, std::size_t index) {
  T value;
  std::memcpy(&value, raw + index * sizeof(T), sizeof(T));
  return value;
}

// sink(i, value) for every scalar sample of a brick as the store's encoding decodes it (float
// scalars from version 2 over the brick's range); false for a type a store does not keep.
template <typename Sink>
bool forEachStoredScalar(const StoreMetadata& meta, const BrickRecord& record,
                         const unsigned char* raw, std::size_t count, Sink sink) {
  if (scalarFileType(meta) != meta.scalarType) {
    const double low = record.scalarMin,
                 step = (double(record.scalarMax) - double(record.scalarMin)) / 65535.0;
    forEachScalarAs<std::uint16_t>(raw, count, [&](std::size_t i, float stored) {
      sink(i, static_cast<float>(low + stored * step));
    });
    return true;
  }
  return forEachScalar(meta.scalarType, raw, count, sink);
}

// Octahedral directions (format version 2): a line's orientation with z >= 0, divided by its
// 1-norm, is a point (x, y) of the diamond |x| + |y| <= 1, stored rotated to fill the square as
// u = x + y, v = x - y, each times 127 in an int8; (-128, -128) means undefined (and is read
// so wherever either is -128, which no defined direction stores).
constexpr std::int8_t kUndefinedOctahedral = -128;

// Directions (x0 y0 z0 x1 ...) to octahedral pairs; loops without branches, so they vectorise.
KINVIS_CLONE_FOR_AVX2 void encodeOctahedral(std::span<const float> xyz, std::int8_t* out) {
  const std::size_t count = xyz.size() / 3;
  for (std::size_t i = 0; i < count; ++i) {
    const float dx = xyz[3 * i], dy = xyz[3 * i + 1], dz = xyz[3 * i + 2];
    const float norm = std::abs(dx) + std::abs(dy) + std::abs(dz);
    const bool defined = norm > 0;
    const float scale = (dz < 0 ? -127.0f : 127.0f) / (defined ? norm : 1.0f);
    const float u = std::clamp((dx + dy) * scale, -127.0f, 127.0f);
    const float v = std::clamp((dx - dy) * scale, -127.0f, 127.0f);
    out[2 * i] =
        defined ? static_cast<std::int8_t>(roundHalfAwayFromZero(u)) : kUndefinedOctahedral;
    out[2 * i + 1] =
        defined ? static_cast<std::int8_t>(roundHalfAwayFromZero(v)) : kUndefinedOctahedral;
  }
}

// Octahedral pairs to directions as kinvis keeps them in memory, 3 x int8 times 1/127 (the
// PackedSample form, and so what BrickFields decode to): the unit vector, rounded; undefined
// gives zeros.
KINVIS_CLONE_FOR_AVX2 void octahedralToComponents(const std::int8_t* in, std::size_t count,
                                                  std::int8_t* out) {
  for (std::size_t i = 0; i < count; ++i) {
    const float u = in[2 * i], v = in[2 * i + 1];
    const bool defined = (u != kUndefinedOctahedral) & (v != kUndefinedOctahedral);
    const float x = (u + v) * 0.5f, y = (u - v) * 0.5f;
    const float z = 127 - std::max(std::abs(u), std::abs(v));
    const float toStored = defined ? 127 / std::sqrt(x * x + y * y + z * z) : 0.0f;
    out[3 * i] = static_cast<std::int8_t>(roundHalfAwayFromZero(x * toStored));
    out[3 * i + 1] = static_cast<std::int8_t>(roundHalfAwayFromZero(y * toStored));
    out[3 * i + 2] = static_cast<std::int8_t>(roundHalfAwayFromZero(z * toStored));
  }
}

// A brick's stored directions (`raw`, decompressed) as 3 x int8 per sample, the form both
// decodings read: version 1's bytes themselves, version 2's converted into a per-thread buffer.
const std::int8_t* directionComponents(const StoreMetadata& meta, const unsigned char* raw,
                                       std::size_t count) {
  const auto* stored = reinterpret_cast<const std::int8_t*>(raw);
  if (meta.formatVersion < 2) return stored;
  thread_local std::vector<std::int8_t> components;
  components.resize(3 * count);
  octahedralToComponents(stored, count, components.data());
  return components.data();
}

// Curvatures beyond 1000 per smallest voxel edge are numerical noise from a vanishing gradient.
constexpr float kMaxScaledCurvature = 1000.0f;

}  // namespace

EncodedBrick encodeBrick(const BrickFields& fields, Index3 brick, const StoreMetadata& meta,
                         int level) {
  const std::size_t count =
      static_cast<std::size_t>(meta.brickSize) * meta.brickSize * meta.brickSize;
  KINVIS_CHECK_EQ(fields.scalar.size(), count);
  KINVIS_CHECK_EQ(fields.gradient.size(), count);
  KINVIS_CHECK_EQ(fields.opacity.size(), count);
  KINVIS_CHECK_EQ(fields.k1.size(), count);
  KINVIS_CHECK_EQ(fields.k2.size(), count);
  KINVIS_CHECK_EQ(fields.direction.size(), count);
  const LevelGeometry& geometry = meta.levels[static_cast<std::size_t>(level)];
  EncodedBrick encoded;
  encoded.brick = brick;
  BrickRecord& record = encoded.record;
  record.key = brickKey(brick, geometry.bricks);
  const FloatRange scalarRange = minMaxOf(fields.scalar, Ties::kLast);
  record.scalarMin = scalarRange.min;
  record.scalarMax = scalarRange.max;

  thread_local std::vector<unsigned char> raw;
  auto finishField = [&](Field field, std::size_t typeSize) {
    const int index = static_cast<int>(field);
    encoded.chunks[index] = bloscCompress(raw, typeSize, meta.compression);
    record.bytes[index] = static_cast<std::uint32_t>(encoded.chunks[index].size());
    record.crc32[index] = crc32Of(encoded.chunks[index]);
  };

  if (scalarFileType(meta) != meta.scalarType)
    encodeScalarOverRange(fields.scalar, record.scalarMin, record.scalarMax, raw);
  else
    encodeScalar(meta.scalarType, fields.scalar, raw);
  finishField(Field::kScalar, scalarTypeSize(scalarFileType(meta)));

  const std::span<const float> gradient = componentsOf(fields.gradient);
  const float gradientScale = maxMagnitudeOf(gradient);
  record.gradientScale = gradientScale;
  raw.resize(count * 3 * sizeof(std::int16_t));
  const float toStored =
      gradientScale > 0 ? gradientLevels(meta.formatVersion) / gradientScale : 0.0f;
  quantizeInto(gradient, reinterpret_cast<std::int16_t*>(raw.data()),
               [=](float g) { return g * toStored; });
  finishField(Field::kGradient, sizeof(std::int16_t));

  raw.resize(count * 2 * sizeof(std::uint16_t));
  const auto length = static_cast<float>(geometry.curvatureLength);
  {
    thread_local std::vector<float> scaled;
    scaled.resize(count * 2);
    for (std::size_t i = 0; i < count; ++i) {
      scaled[2 * i] = std::clamp(fields.k1[i] * length, -kMaxScaledCurvature, kMaxScaledCurvature);
      scaled[2 * i + 1] =
          std::clamp(fields.k2[i] * length, -kMaxScaledCurvature, kMaxScaledCurvature);
    }
    floatsToHalves(scaled.data(), reinterpret_cast<std::uint16_t*>(raw.data()), count * 2);
  }
  finishField(Field::kCurvature, sizeof(std::uint16_t));

  raw.resize(count *
             static_cast<std::size_t>(fieldComponents(Field::kDirection, meta.formatVersion)));
  if (meta.formatVersion >= 2) {
    encodeOctahedral(componentsOf(fields.direction), reinterpret_cast<std::int8_t*>(raw.data()));
  } else {
    quantizeInto(componentsOf(fields.direction), reinterpret_cast<std::int8_t*>(raw.data()),
                 [](float d) { return std::clamp(d, -1.0f, 1.0f) * 127.0f; });
  }
  finishField(Field::kDirection, 1);

  raw.resize(count);
  // quantizeOpacity, in the vectorised loop.
  quantizeInto(fields.opacity, raw.data(),
               [](float a) { return std::clamp(a, 0.0f, 1.0f) * 255.0f; });
  // The largest stored byte gives the largest decoded opacity, since division is monotonic.
  std::uint8_t opacityMax = 0;
  for (const std::uint8_t stored : raw) opacityMax = std::max(opacityMax, stored);
  record.opacityMax = opacityMax / 255.0f;
  finishField(Field::kOpacity, 1);
  return encoded;
}

ChunkStatus decodeField(Field field, std::span<const unsigned char> chunk,
                        const BrickRecord& record, const StoreMetadata& meta, int level,
                        BrickFields& fields) {
  const std::size_t count =
      static_cast<std::size_t>(meta.brickSize) * meta.brickSize * meta.brickSize;
  const int version = meta.formatVersion;
  const std::size_t expected = count * static_cast<std::size_t>(fieldComponents(field, version)) *
                               fieldComponentBytes(field, meta);
  thread_local std::vector<unsigned char> raw;
  if (!bloscDecompress(chunk, expected, raw)) return ChunkStatus::kCorrupt;
  const unsigned char* data = raw.data();
  switch (field) {
    case Field::kScalar: {
      fields.scalar.resize(count);
      float* values = fields.scalar.data();
      if (!forEachStoredScalar(meta, record, data, count,
                               [values](std::size_t i, float v) { values[i] = v; }))
        return ChunkStatus::kCorrupt;
      break;
    }
    case Field::kGradient: {
      fields.gradient.resize(count);
      const float scale = record.gradientScale / gradientLevels(version);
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
      // The halves converted in one batch (F16C where the CPU has it: issue 16, converting
      // them one by one in software was half of `info --verify`'s time), then split and scaled.
      thread_local std::vector<std::uint16_t> halves;
      thread_local std::vector<float> scaled;
      halves.resize(2 * count);
      scaled.resize(2 * count);
      std::memcpy(halves.data(), data, halves.size() * sizeof(std::uint16_t));
      halvesToFloats(halves, scaled);
      for (std::size_t i = 0; i < count; ++i) {
        fields.k1[i] = scaled[2 * i] * inverse;
        fields.k2[i] = scaled[2 * i + 1] * inverse;
      }
      break;
    }
    case Field::kDirection: {
      fields.direction.resize(count);
      const std::int8_t* components = directionComponents(meta, data, count);
      for (std::size_t i = 0; i < count; ++i)
        for (int axis = 0; axis < 3; ++axis)
          fields.direction[i][axis] = components[3 * i + static_cast<std::size_t>(axis)] / 127.0f;
      break;
    }
    case Field::kOpacity:
      fields.opacity.resize(count);
      for (std::size_t i = 0; i < count; ++i) fields.opacity[i] = data[i] / 255.0f;
      break;
  }
  return ChunkStatus::kOk;
}

ChunkStatus decodePackedBrick(std::span<const std::vector<unsigned char>, kFieldCount> chunks,
                              const BrickRecord& record, const StoreMetadata& meta, int level,
                              PackedBrick& packed) {
  const std::size_t count =
      static_cast<std::size_t>(meta.brickSize) * meta.brickSize * meta.brickSize;
  thread_local std::array<std::vector<unsigned char>, kFieldCount> raws;
  std::array<const unsigned char*, kFieldCount> raw{};
  for (std::size_t f = 0; f < kFieldCount; ++f) {
    const Field field = kAllFields[f];
    const std::size_t expected =
        count * static_cast<std::size_t>(fieldComponents(field, meta.formatVersion)) *
        fieldComponentBytes(field, meta);
    if (!bloscDecompress(chunks[f], expected, raws[f])) return ChunkStatus::kCorrupt;
    raw[f] = raws[f].data();
  }
  // The stored bytes are little-endian, as this machine is, and are copied as they are.
  static_assert(std::endian::native == std::endian::little);
  if (packed.samples.size() != count) packed.samples.resize(count);
  PackedSample* out = packed.samples.data();
  // One pass writing each sample once, its scalar given by the stored type's decoding.
  const std::int8_t* directions = directionComponents(meta, raw[3], count);
  const bool known =
      forEachStoredScalar(meta, record, raw[0], count, [&](std::size_t i, float value) {
        PackedSample& s = out[i];
        s.setScalar(value);
        std::memcpy(s.gradient, raw[1] + i * sizeof s.gradient, sizeof s.gradient);
        std::memcpy(s.curvature, raw[2] + i * sizeof s.curvature, sizeof s.curvature);
        std::memcpy(s.direction, directions + i * sizeof s.direction, sizeof s.direction);
        s.opacity = raw[4][i];
      });
  if (!known) return ChunkStatus::kCorrupt;
  packed.gradientStep = record.gradientScale / gradientLevels(meta.formatVersion);
  packed.curvatureInverse =
      static_cast<float>(1.0 / meta.levels[static_cast<std::size_t>(level)].curvatureLength);
  return ChunkStatus::kOk;
}

BrickFields unpack(const PackedBrick& packed) {
  BrickFields fields;
  const std::size_t count = packed.size();
  fields.scalar.reserve(count);
  for (const PackedSample& sample : packed.samples) fields.scalar.push_back(sample.scalar());
  fields.gradient.resize(count);
  fields.k1.resize(count);
  fields.k2.resize(count);
  fields.direction.resize(count);
  fields.opacity.resize(count);
  for (std::size_t i = 0; i < count; ++i) {
    fields.gradient[i] = packed.gradientAt(i);
    fields.k1[i] = packed.k1At(i);
    fields.k2[i] = packed.k2At(i);
    fields.direction[i] = packed.directionAt(i);
    fields.opacity[i] = packed.opacityAt(i);
  }
  return fields;
}

}  // namespace kinvis::store
