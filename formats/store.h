// The kinvis store: a multiresolution, bricked HDF5 file of scalar, gradient, curvature,
// first-principal-direction and opacity fields. formats/STORE.md is the specification; this
// header is its C++ face. Writing happens in preprocess/, reading in runtime/ and `kinvis info`.
#pragma once

#include <array>
#include <cstdint>
#include <cstring>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "base/vec.h"
#include "formats/volume.h"

namespace kinvis::store {

// The version kinvis writes, and the oldest it still reads (formats/STORE.md, "Versioning").
inline constexpr int kFormatVersion = 2;
inline constexpr int kOldestFormatVersion = 1;
// The version of a store written by several processes (`mpirun kinvis preprocess`): version 2's
// encodings, with a level's bricks in partition files beside the store (STORE.md, "Partitioned
// stores"). The newest version kinvis reads.
inline constexpr int kPartitionedFormatVersion = 3;
inline constexpr const char* kFormatName = "kinvis-store";

enum class Field : int { kScalar = 0, kGradient, kCurvature, kDirection, kOpacity };
inline constexpr int kFieldCount = 5;
inline constexpr std::array<Field, kFieldCount> kAllFields = {
    Field::kScalar, Field::kGradient, Field::kCurvature, Field::kDirection, Field::kOpacity};
const char* fieldName(Field field);
// Stored components of `field` in a store of format `version` (the direction: 3 in version 1,
// 2 octahedral from version 2).
int fieldComponents(Field field, int version);
struct StoreMetadata;
// The type of the scalar dataset's elements: the scalar type, except float scalars from format
// version 2, which are kept as uint16 over each brick's value range.
ScalarType scalarFileType(const StoreMetadata& meta);
// Bytes of one stored component of `field`.
std::size_t fieldComponentBytes(Field field, const StoreMetadata& meta);
// Stored gradient components run over [-levels, levels]: 32767 in version 1, 2047 from 2.
float gradientLevels(int version);

// The scalar type a store keeps for a source type: 8- and 16-bit integers and f32 as they are,
// everything else as f32.
ScalarType storedScalarType(ScalarType sourceType);

// One resolution level. Bricks hold brickSize^3 samples and start every brickSize - 1 voxels,
// so neighbouring bricks share one plane of samples and a trilinear sample anywhere in the
// level reads exactly one brick.
struct LevelGeometry {
  Index3 dims;
  Vec3d spacing;
  Vec3d origin;
  Index3 bricks;
  // Curvatures are stored multiplied by this length (the level's smallest spacing) so that
  // float16 keeps them in range whatever the world units.
  double curvatureLength = 1.0;
};
// Bricks needed along each axis to cover `dims` with stride brickSize - 1.
Index3 bricksForDims(Index3 dims, int brickSize);
// Dimensions of the next coarser level: every axis halved, rounded up.
Index3 coarserDims(Index3 dims);
// Levels from full resolution down to the first that fits in one brick.
std::vector<LevelGeometry> levelPyramid(const VolumeInfo& info, int brickSize);
// The samples of `brick` that are its own, per axis, from its first sample (stride × brick):
// neighbouring bricks share a plane, so each owns brickSize - 1 planes along an axis and the
// last brick the rest. Over a level's bricks, every voxel is owned once.
Index3 ownedSampleCounts(const LevelGeometry& level, int brickSize, Index3 brick);

inline std::uint64_t brickKey(Index3 brick, Index3 bricks) {
  return (static_cast<std::uint64_t>(brick.z) * bricks.y + brick.y) * bricks.x + brick.x;
}
inline Index3 brickFromKey(std::uint64_t key, Index3 bricks) {
  const auto nx = static_cast<std::uint64_t>(bricks.x), ny = static_cast<std::uint64_t>(bricks.y);
  return {static_cast<std::int64_t>(key % nx), static_cast<std::int64_t>(key / nx % ny),
          static_cast<std::int64_t>(key / nx / ny)};
}

// One row of a level's brick index: a stored (non-empty) brick.
struct BrickRecord {
  std::uint64_t key = 0;
  float scalarMin = 0, scalarMax = 0;
  float opacityMax = 0;
  float gradientScale = 0;  // gradient = stored / gradientLevels(version) * gradientScale
  std::array<std::uint32_t, kFieldCount> bytes{};  // compressed chunk sizes
  std::array<std::uint32_t, kFieldCount> crc32{};  // CRC-32 (zlib) of the compressed chunks
};

// A run of consecutive bricks (in key order) whose opacity is zero everywhere; not stored.
struct EmptyRun {
  std::uint64_t firstKey = 0;
  std::uint64_t count = 0;
  float scalarMin = 0, scalarMax = 0;
};

// Compression settings, written into the chunks' Blosc headers and the filter's cd_values.
struct Compression {
  int level = 5;        // Blosc clevel 0..9
  int compressor = 1;   // Blosc compressor code: 0 blosclz, 1 lz4, 2 lz4hc, 4 zlib, 5 zstd
  bool shuffle = true;  // byte shuffle
};

// CRC-32 (zlib) of a level's index rows, or of its empty runs, in file order: each record's
// fields in declaration order, little-endian, no padding (STORE.md, "Checksums").
class RecordChecksum {
 public:
  void add(const BrickRecord& row);
  void add(const EmptyRun& run);
  std::uint32_t value() const { return crc_; }

 private:
  void addBytes(const void* bytes, std::size_t count);
  std::uint32_t crc_ = 0;
};

// CRC-32 of the store's descriptive attributes (STORE.md, "Checksums").
std::uint32_t metadataChecksum(const StoreMetadata& meta);

// Whether the file starts with HDF5's signature, as every store does (and no mesh format):
// how `render` and `view` tell a store from a mesh before opening either.
bool hasStoreSignature(const std::string& path);

// One partition of a partitioned store (format version 3): the bricks of keys
// [firstKey, endKey) of a level are in the file named `file`, in the store's folder.
struct Partition {
  std::string file;  // a file name, without a folder
  int level = 0;
  std::uint64_t firstKey = 0, endKey = 0;
  // The CRC-32 of the partition's index rows of the level (its `index_crc32`), which ties the
  // file to this store: a partition of another run is refused.
  std::uint32_t indexCrc32 = 0;
};
std::string partitionsToJson(const std::vector<Partition>& partitions);
// Throws std::exception for text that is not such a list.
std::vector<Partition> partitionsFromJson(const std::string& json);

struct StoreMetadata {
  int formatVersion = kFormatVersion;
  // A partitioned store's partitions (empty in every other store), and in a partition file,
  // which partition it is (-1 in a store).
  std::vector<Partition> partitions;
  int partitionIndex = -1;
  // In a partition file written since its `partition_keys` attribute: the keys [first, end) of
  // level 0 it holds, which a resume compares (a run split another way holds other bricks).
  std::pair<std::uint64_t, std::uint64_t> partitionKeys{0, 0};
  VolumeInfo source;  // dims, spacing and origin of level 0; type of the input
  ScalarType scalarType = ScalarType::kF32;  // as stored
  int brickSize = 32;
  std::vector<LevelGeometry> levels;
  double valueMin = 0, valueMax = 1;  // range of the source data
  std::string transferFunction;       // JSON (formats/transfer_function.h)
  std::string parameters;             // JSON: how the fields were computed
  std::string kinvisVersion;
  Compression compression;
  std::string compressionJson;  // the attribute as stored (what metadata_crc32 covers)
  // Checksums a finished store carries (absent in stores written before them).
  std::optional<std::uint32_t> metadataCrc32;
  std::vector<std::optional<std::uint32_t>> indexCrc32, emptyCrc32;  // per level
};

// A brick's five compressed chunks and its index record.
struct EncodedBrick {
  Index3 brick;
  BrickRecord record;
  std::array<std::vector<unsigned char>, kFieldCount> chunks;
};

// How far an interrupted write got, per level.
struct LevelProgress {
  std::int64_t tilesDone = 0;
  std::int64_t indexRows = 0;
  std::int64_t emptyRows = 0;
};

// Writes a store. Single-threaded: call it from one thread (the preprocess writer stage).
// The file is written in HDF5's SWMR mode, so a killed writer leaves a file that can still be
// read for --resume.
class StoreWriter {
 public:
  // Creates `path`, which must not exist.
  static std::unique_ptr<StoreWriter> create(const std::string& path, const StoreMetadata& meta);
  virtual ~StoreWriter() = default;
  virtual void writeBrick(int level, const EncodedBrick& brick) = 0;
  // The index row of a brick whose chunks are in a partition (a partitioned level).
  virtual void appendBrickRecord(int level, const BrickRecord& record) = 0;
  // Runs are stored as given, in key order; callers merge neighbours.
  virtual void appendEmptyRun(int level, const EmptyRun& run) = 0;
  // Makes everything written so far durable and records `tilesDone` for `level`.
  virtual void commit(int level, std::int64_t tilesDone) = 0;
  virtual LevelProgress progress(int level) const = 0;
  // Copies the committed bricks of an interrupted store (opened read-only) into this one and
  // returns how far it got; work after the last commit is dropped.
  virtual std::vector<LevelProgress> salvage(const std::string& interruptedPath) = 0;
  // Replaces the partitions the store lists (their checksums, once they are complete), for
  // finish() to record.
  virtual void recordPartitions(const std::vector<Partition>& partitions) = 0;
  // Records the data's value range, marks the store complete and closes it.
  virtual void finish(double valueMin, double valueMax) = 0;
};

// A brick's fields as floats, one array per field (struct of arrays), brickSize^3 samples each,
// x fastest: what preprocessing computes and what reading decodes.
struct BrickFields {
  std::vector<float> scalar;
  std::vector<Vec3f> gradient;   // world units
  std::vector<float> k1, k2;     // world units (1/length)
  std::vector<Vec3f> direction;  // unit, or zero where undefined
  std::vector<float> opacity;    // [0, 1]
  bool operator==(const BrickFields&) const = default;
};

// IEEE 754 binary16 to float, exact for every value (NaNs keep their payload's top bits).
inline float halfToFloatInline(std::uint16_t half) {
  const std::uint32_t sign = static_cast<std::uint32_t>(half & 0x8000u) << 16;
  const std::uint32_t magnitude = half & 0x7fffu;
  // Exponent and mantissa moved to float's places read as the value times 2^-112, exactly
  // (the half's subnormals become float subnormals); infinities and NaNs get float's all-ones
  // exponent instead.
  std::uint32_t bits = magnitude << 13;
  float value;
  std::memcpy(&value, &bits, sizeof value);
  value *= 0x1p112f;
  std::memcpy(&bits, &value, sizeof bits);
  if (magnitude >= 0x7c00u) bits = 0x7f800000u | (magnitude << 13);
  bits |= sign;
  std::memcpy(&value, &bits, sizeof value);
  return value;
}

// One sample of a brick in the store's own encodings (STORE.md, "Encodings and error bounds"),
// every field side by side: 18 bytes, so the two samples a trilinear cell reads along x are 36
// consecutive bytes and a cell's eight corners four such runs (issue 16: one array per field
// cost five times the cache lines). The scalar stays float, kept as its bytes so that the
// record needs no padding.
struct PackedSample {
  std::uint16_t scalarBits[2];
  std::int16_t gradient[3];
  std::uint16_t curvature[2];  // binary16 k1·L, k2·L
  std::int8_t direction[3];    // · 1/127
  std::uint8_t opacity;        // · 1/255

  float scalar() const {
    float value;
    std::memcpy(&value, scalarBits, sizeof value);
    return value;
  }
  void setScalar(float value) { std::memcpy(scalarBits, &value, sizeof value); }
};
static_assert(sizeof(PackedSample) == 18);

// A brick's samples as PackedSample, x fastest, decoded sample by sample where they are read,
// with the same float32 arithmetic as BrickFields' decoding, so each decoded sample equals
// BrickFields' bit for bit: what the runtime's brick cache keeps, 18 bytes a sample against
// BrickFields' 40, so a budget holds more than twice the bricks.
struct PackedBrick {
  std::vector<PackedSample> samples;
  float gradientStep = 0;      // gradient_scale / gradientLevels(version)
  float curvatureInverse = 0;  // 1 / L

  std::size_t size() const { return samples.size(); }
  float scalarAt(std::size_t i) const { return samples[i].scalar(); }
  Vec3f gradientAt(std::size_t i) const {
    const std::int16_t* g = samples[i].gradient;
    return {g[0] * gradientStep, g[1] * gradientStep, g[2] * gradientStep};
  }
  float k1At(std::size_t i) const {
    return halfToFloatInline(samples[i].curvature[0]) * curvatureInverse;
  }
  float k2At(std::size_t i) const {
    return halfToFloatInline(samples[i].curvature[1]) * curvatureInverse;
  }
  Vec3f directionAt(std::size_t i) const {
    const std::int8_t* d = samples[i].direction;
    return {d[0] / 127.0f, d[1] / 127.0f, d[2] / 127.0f};
  }
  float opacityAt(std::size_t i) const { return samples[i].opacity / 255.0f; }
  // The bytes its arrays hold.
  std::uint64_t bytes() const { return samples.capacity() * sizeof(PackedSample); }
};

enum class ChunkStatus { kOk, kEmpty, kChecksumMismatch, kCorrupt };

class StoreReader {
 public:
  // Opens a complete store; throws InputError for anything that is not one.
  static std::unique_ptr<StoreReader> open(const std::string& path);
  // Opens a store whose writer may have been killed (for --resume), read-only; also a
  // partition file.
  static std::unique_ptr<StoreReader> openInterrupted(const std::string& path);
  virtual ~StoreReader() = default;
  virtual const StoreMetadata& metadata() const = 0;
  virtual bool complete() const = 0;
  virtual LevelProgress progress(int level) const = 0;
  virtual std::int64_t indexRows(int level) const = 0;
  virtual std::vector<BrickRecord> readIndex(int level, std::int64_t firstRow,
                                             std::int64_t rowCount) const = 0;
  virtual std::vector<EmptyRun> readEmptyRuns(int level) const = 0;
  // The index row of a brick, by binary search over the index dataset; nullopt if empty.
  virtual std::optional<BrickRecord> findBrick(int level, Index3 brick) const = 0;
  // The stored (compressed) bytes of one field of a brick.
  virtual std::vector<unsigned char> readChunk(int level, Field field, Index3 brick) const = 0;
  // Reads, verifies and decodes all fields of a stored brick.
  virtual ChunkStatus readBrick(int level, const BrickRecord& record, BrickFields& out) const = 0;
  // The same, keeping the stored encodings (PackedBrick).
  virtual ChunkStatus readPackedBrick(int level, const BrickRecord& record,
                                      PackedBrick& out) const = 0;
  // Verifies one field's checksum and that it decompresses.
  virtual ChunkStatus verifyChunk(int level, const BrickRecord& record, Field field) const = 0;
};

}  // namespace kinvis::store
