// The HDF5 store (formats/STORE.md): a hand-made store of several levels, with stored bricks
// and empty runs, round-trips through StoreWriter and StoreReader; a damaged chunk is found
// and named; files that are not version-1 stores, incomplete stores and interrupted writes are
// reported as the specification says.
#include "formats/store.h"

#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "base/error.h"
#include "base/progress.h"
#include "formats/brick_codec.h"
#include "formats/hdf5_lock.h"
#include "formats/store_inspect.h"
#include "formats/transfer_function.h"
#include "tests/support/store_damage.h"
#include "tests/support/test_support.h"

namespace kinvis::store {
namespace {

using kinvis::testing::ChunkPlace;
using kinvis::testing::chunkPlace;
using kinvis::testing::flipByte;
using kinvis::testing::ScratchDir;

::testing::AssertionResult contains(const std::string& text, const std::string& part) {
  if (text.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "\"" << text << "\" lacks \"" << part << "\"";
}

// What a test expects to find in a store: per level, the encoded bricks by key and the keys of
// the empty ones.
struct Expected {
  StoreMetadata meta;
  std::vector<std::map<std::uint64_t, EncodedBrick>> stored;
  std::vector<std::vector<std::uint64_t>> empty;
};

StoreMetadata handMadeMetadata() {
  StoreMetadata meta;
  meta.source.dims = {40, 30, 20};
  meta.source.type = ScalarType::kU16;
  meta.source.spacing = {0.5, 0.5, 1.25};
  meta.source.origin = {-10, -7.5, 3};
  meta.source.description = "hand-made test volume";
  meta.scalarType = storedScalarType(meta.source.type);
  meta.brickSize = 8;
  meta.levels = levelPyramid(meta.source, meta.brickSize);
  meta.valueMin = 0;
  meta.valueMax = 1000;
  meta.transferFunction = TransferFunction::defaultForRange(0, 1000).toJson();
  meta.parameters = R"({"made by":"store_test"})";
  meta.kinvisVersion = "0.0.0-test";
  meta.compression = {7, 5, true};
  return meta;
}

// Some of every level's bricks are stored, in runs of three, and the rest empty in runs of
// two; a level whose only brick is empty is also covered.
bool isStored(int level, std::uint64_t key) {
  return (key + static_cast<std::uint64_t>(level)) % 5 < 3;
}

// Fields that differ at every sample, level and brick, so a brick read from the wrong place
// cannot pass.
BrickFields fieldsOf(const StoreMetadata& meta, int level, Index3 brick) {
  const LevelGeometry& geometry = meta.levels[static_cast<std::size_t>(level)];
  const std::int64_t b = meta.brickSize, stride = b - 1;
  BrickFields fields;
  for (std::int64_t k = 0; k < b; ++k)
    for (std::int64_t j = 0; j < b; ++j)
      for (std::int64_t i = 0; i < b; ++i) {
        const auto x = double(std::min(brick.x * stride + i, geometry.dims.x - 1));
        const auto y = double(std::min(brick.y * stride + j, geometry.dims.y - 1));
        const auto z = double(std::min(brick.z * stride + k, geometry.dims.z - 1));
        fields.scalar.push_back(static_cast<float>(x + 40 * y + 1200 * z + 10000 * level));
        fields.gradient.push_back(Vec3f{float(std::sin(x)), float(y / 10), float(-z)});
        fields.k1.push_back(static_cast<float>(0.5 + x / 100));
        fields.k2.push_back(static_cast<float>(-y / 100));
        fields.direction.push_back(normalize(Vec3f{1, float(x - y), float(z + 1)}));
        fields.opacity.push_back(static_cast<float>((x + y + z + 1) / (40 + 30 + 20)));
      }
  return fields;
}

// Writes the hand-made store, committing after every brick row as preprocessing does after
// every tile. With `levelsToFinish` < level count the writer stops early without finish().
Expected writeHandMadeStore(const std::string& path, int levelsToFinish = -1,
                            bool writeUncommitted = false) {
  Expected expected;
  expected.meta = handMadeMetadata();
  const StoreMetadata& meta = expected.meta;
  const int levelCount = static_cast<int>(meta.levels.size());
  if (levelsToFinish < 0) levelsToFinish = levelCount;
  expected.stored.resize(meta.levels.size());
  expected.empty.resize(meta.levels.size());
  auto writer = StoreWriter::create(path, meta);
  for (int level = 0; level < levelsToFinish; ++level) {
    const Index3 bricks = meta.levels[static_cast<std::size_t>(level)].bricks;
    std::int64_t rows = 0;
    for (std::int64_t z = 0; z < bricks.z; ++z)
      for (std::int64_t y = 0; y < bricks.y; ++y) {
        for (std::int64_t x = 0; x < bricks.x; ++x) {
          const Index3 brick{x, y, z};
          const std::uint64_t key = brickKey(brick, bricks);
          if (isStored(level, key)) {
            EncodedBrick encoded = encodeBrick(fieldsOf(meta, level, brick), brick, meta, level);
            writer->writeBrick(level, encoded);
            expected.stored[static_cast<std::size_t>(level)][key] = std::move(encoded);
          } else {
            writer->appendEmptyRun(level, {key, 1, float(key), float(key) + 0.5f});
            expected.empty[static_cast<std::size_t>(level)].push_back(key);
          }
        }
        writer->commit(level, ++rows);
      }
  }
  if (levelsToFinish < levelCount) {
    if (writeUncommitted) {
      // A brick and an empty run written after the last commit: an interruption loses them.
      const int level = levelsToFinish;
      const Index3 brick{0, 0, 0};
      writer->writeBrick(level, encodeBrick(fieldsOf(meta, level, brick), brick, meta, level));
      writer->appendEmptyRun(level, {1, 1, 0, 0});
    }
    writer.reset();  // destroyed without finish(), as after an error
    return expected;
  }
  writer->finish(-5, 1234.5);
  return expected;
}

void expectSameRecord(const BrickRecord& got, const BrickRecord& want) {
  EXPECT_EQ(got.key, want.key);
  EXPECT_EQ(got.scalarMin, want.scalarMin);
  EXPECT_EQ(got.scalarMax, want.scalarMax);
  EXPECT_EQ(got.opacityMax, want.opacityMax);
  EXPECT_EQ(got.gradientScale, want.gradientScale);
  EXPECT_EQ(got.bytes, want.bytes);
  EXPECT_EQ(got.crc32, want.crc32);
}

class StoreRoundTrip : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    directory_ = new ScratchDir("store-round-trip");
    path_ = directory_->file("hand-made.kvs");
    expected_ = new Expected(writeHandMadeStore(path_));
  }
  static void TearDownTestSuite() {
    delete expected_;
    delete directory_;
  }
  static ScratchDir* directory_;
  static std::string path_;
  static Expected* expected_;
};
ScratchDir* StoreRoundTrip::directory_ = nullptr;
std::string StoreRoundTrip::path_;
Expected* StoreRoundTrip::expected_ = nullptr;

TEST_F(StoreRoundTrip, HandMadeStoreHasSeveralLevels) {
  const StoreMetadata& meta = expected_->meta;
  ASSERT_EQ(meta.levels.size(), 4u);
  EXPECT_EQ(meta.levels[0].bricks, (Index3{6, 5, 3}));
  EXPECT_EQ(meta.levels[3].bricks, (Index3{1, 1, 1}));
  // The last level's only brick is empty: a level may have no stored brick at all.
  EXPECT_TRUE(expected_->stored[3].empty());
}

TEST_F(StoreRoundTrip, Metadata) {
  const auto reader = StoreReader::open(path_);
  const StoreMetadata& got = reader->metadata();
  const StoreMetadata& want = expected_->meta;
  EXPECT_TRUE(reader->complete());
  EXPECT_EQ(got.source.dims, want.source.dims);
  EXPECT_EQ(got.source.type, want.source.type);
  EXPECT_EQ(got.source.spacing, want.source.spacing);
  EXPECT_EQ(got.source.origin, want.source.origin);
  EXPECT_EQ(got.source.description, want.source.description);
  EXPECT_EQ(got.scalarType, ScalarType::kU16);
  EXPECT_EQ(got.brickSize, 8);
  // finish() replaces the range given at creation.
  EXPECT_EQ(got.valueMin, -5);
  EXPECT_EQ(got.valueMax, 1234.5);
  EXPECT_EQ(got.transferFunction, want.transferFunction);
  EXPECT_EQ(got.parameters, want.parameters);
  EXPECT_EQ(got.kinvisVersion, want.kinvisVersion);
  EXPECT_EQ(got.compression.level, 7);
  EXPECT_EQ(got.compression.compressor, 5);
  EXPECT_TRUE(got.compression.shuffle);
  ASSERT_EQ(got.levels.size(), want.levels.size());
  for (std::size_t l = 0; l < got.levels.size(); ++l) {
    SCOPED_TRACE(l);
    EXPECT_EQ(got.levels[l].dims, want.levels[l].dims);
    EXPECT_EQ(got.levels[l].spacing, want.levels[l].spacing);
    EXPECT_EQ(got.levels[l].origin, want.levels[l].origin);
    EXPECT_EQ(got.levels[l].bricks, want.levels[l].bricks);
    EXPECT_EQ(got.levels[l].curvatureLength, want.levels[l].curvatureLength);
    const LevelProgress progress = reader->progress(static_cast<int>(l));
    EXPECT_EQ(progress.tilesDone, want.levels[l].bricks.y * want.levels[l].bricks.z);
    EXPECT_EQ(progress.indexRows, static_cast<std::int64_t>(expected_->stored[l].size()));
  }
}

TEST_F(StoreRoundTrip, IndexAndEmptyRuns) {
  const auto reader = StoreReader::open(path_);
  for (std::size_t l = 0; l < expected_->stored.size(); ++l) {
    SCOPED_TRACE(l);
    const int level = static_cast<int>(l);
    const auto& stored = expected_->stored[l];
    ASSERT_EQ(reader->indexRows(level), static_cast<std::int64_t>(stored.size()));
    const auto records = reader->readIndex(level, 0, reader->indexRows(level));
    ASSERT_EQ(records.size(), stored.size());
    auto want = stored.begin();  // std::map: in key order, as the index must be
    for (const BrickRecord& record : records) expectSameRecord(record, (want++)->second.record);

    const auto runs = reader->readEmptyRuns(level);
    const auto& emptyKeys = expected_->empty[l];
    // The writer stores runs as given (callers merge neighbours): one row per appended run.
    EXPECT_EQ(runs.size(), emptyKeys.size());
    EXPECT_EQ(reader->progress(level).emptyRows, static_cast<std::int64_t>(runs.size()));
    std::vector<std::uint64_t> covered;
    for (const EmptyRun& run : runs) {
      for (std::uint64_t k = 0; k < run.count; ++k) covered.push_back(run.firstKey + k);
      EXPECT_EQ(run.count, 1u);
      EXPECT_EQ(run.scalarMin, float(run.firstKey));
      EXPECT_EQ(run.scalarMax, float(run.firstKey) + 0.5f);
    }
    EXPECT_EQ(covered, emptyKeys);
  }
}

TEST_F(StoreRoundTrip, FindBrick) {
  const auto reader = StoreReader::open(path_);
  for (std::size_t l = 0; l < expected_->stored.size(); ++l) {
    const int level = static_cast<int>(l);
    const Index3 bricks = expected_->meta.levels[l].bricks;
    for (std::uint64_t key = 0; key < static_cast<std::uint64_t>(bricks.volume()); ++key) {
      SCOPED_TRACE(::testing::Message() << "level " << l << " key " << key);
      const auto found = reader->findBrick(level, brickFromKey(key, bricks));
      const auto want = expected_->stored[l].find(key);
      if (want == expected_->stored[l].end()) {
        EXPECT_FALSE(found.has_value());
      } else {
        ASSERT_TRUE(found.has_value());
        expectSameRecord(*found, want->second.record);
      }
    }
  }
}

TEST_F(StoreRoundTrip, ReadBrickGivesTheEncodedValues) {
  const auto reader = StoreReader::open(path_);
  const StoreMetadata& meta = expected_->meta;
  for (std::size_t l = 0; l < expected_->stored.size(); ++l) {
    const int level = static_cast<int>(l);
    for (const auto& [key, encoded] : expected_->stored[l]) {
      SCOPED_TRACE(::testing::Message() << "level " << l << " key " << key);
      for (Field field : kAllFields)
        EXPECT_EQ(reader->readChunk(level, field, encoded.brick),
                  encoded.chunks[static_cast<int>(field)]);
      BrickFields got;
      ASSERT_EQ(reader->readBrick(level, encoded.record, got), ChunkStatus::kOk);
      const BrickFields original = fieldsOf(meta, level, encoded.brick);
      EXPECT_EQ(got.scalar, original.scalar);  // integers below 65536: exact
      for (std::size_t i = 0; i < got.scalar.size(); i += 37) {
        // STORE.md's bounds of version 2: half of 1/2047 of the scale, and the octahedral
        // direction's 0.0150 rad.
        ASSERT_NEAR(got.gradient[i].x, original.gradient[i].x, encoded.record.gradientScale / 4000);
        ASSERT_NEAR(got.gradient[i].z, original.gradient[i].z, encoded.record.gradientScale / 4000);
        ASSERT_NEAR(got.k1[i], original.k1[i], 1e-3 * std::abs(original.k1[i]));
        ASSERT_NEAR(got.direction[i].y, original.direction[i].y, 0.015);
        ASSERT_NEAR(got.opacity[i], original.opacity[i], 1.0 / 500);
      }
      // Kept in the stored encodings, each sample decodes to the same floats, bit for bit,
      // in less than half the bytes.
      PackedBrick packed;
      ASSERT_EQ(reader->readPackedBrick(level, encoded.record, packed), ChunkStatus::kOk);
      EXPECT_TRUE(unpack(packed) == got);
      const auto samples = got.scalar.size();
      EXPECT_LE(packed.bytes(), samples * 18 + 64);
    }
  }
}

TEST_F(StoreRoundTrip, VerifyChunkAndVerifyStorePass) {
  const auto reader = StoreReader::open(path_);
  std::int64_t chunks = 0;
  for (std::size_t l = 0; l < expected_->stored.size(); ++l)
    for (const auto& [key, encoded] : expected_->stored[l])
      for (Field field : kAllFields) {
        EXPECT_EQ(reader->verifyChunk(static_cast<int>(l), encoded.record, field),
                  ChunkStatus::kOk);
        ++chunks;
      }
  Progress quiet(ProgressStyle::kQuiet);
  const VerifyReport report = verifyStore(*reader, quiet);
  EXPECT_EQ(report.chunksChecked, chunks);
  EXPECT_EQ(report.problemCount, 0);
  EXPECT_TRUE(report.problems.empty());
  EXPECT_TRUE(report.structural.empty()) << report.structural.front();
}

// --- damage -------------------------------------------------------------------------------

TEST(StoreDamage, FlippedByteIsAChecksumMismatchOfThatChunkOnly) {
  ScratchDir directory("store-damage");
  const std::string path = directory.file("damaged.kvs");
  const Expected expected = writeHandMadeStore(path);
  const int level = 1;
  const auto& [key, victim] = *std::next(expected.stored[1].begin(), 2);
  const Field field = Field::kCurvature;
  const ChunkPlace place = chunkPlace(path, level, field, victim.brick, expected.meta.brickSize);
  ASSERT_NE(place.address, HADDR_UNDEF);
  ASSERT_EQ(place.size, victim.record.bytes[static_cast<int>(field)]);
  // An absent (empty) brick has no chunk.
  const Index3 emptyBrick = brickFromKey(expected.empty[1].front(), expected.meta.levels[1].bricks);
  EXPECT_EQ(chunkPlace(path, level, field, emptyBrick, expected.meta.brickSize).address,
            HADDR_UNDEF);
  flipByte(path, place.address + place.size / 2);

  const auto reader = StoreReader::open(path);
  for (std::size_t l = 0; l < expected.stored.size(); ++l)
    for (const auto& [k, encoded] : expected.stored[l])
      for (Field f : kAllFields) {
        const bool isVictim = static_cast<int>(l) == level && k == key && f == field;
        EXPECT_EQ(reader->verifyChunk(static_cast<int>(l), encoded.record, f),
                  isVictim ? ChunkStatus::kChecksumMismatch : ChunkStatus::kOk)
            << "level " << l << " key " << k << " " << fieldName(f);
      }
  BrickFields fields;
  EXPECT_EQ(reader->readBrick(level, victim.record, fields), ChunkStatus::kChecksumMismatch);
  const auto& neighbour = std::next(expected.stored[1].begin(), 1)->second;
  EXPECT_EQ(reader->readBrick(level, neighbour.record, fields), ChunkStatus::kOk);
  PackedBrick packed;
  EXPECT_EQ(reader->readPackedBrick(level, victim.record, packed), ChunkStatus::kChecksumMismatch);
  EXPECT_EQ(reader->readPackedBrick(level, neighbour.record, packed), ChunkStatus::kOk);

  Progress quiet(ProgressStyle::kQuiet);
  const VerifyReport report = verifyStore(*reader, quiet);
  ASSERT_EQ(report.problemCount, 1);
  ASSERT_EQ(report.problems.size(), 1u);
  EXPECT_EQ(report.problems[0].level, level);
  EXPECT_EQ(report.problems[0].brick, victim.brick);
  EXPECT_EQ(report.problems[0].field, field);
  EXPECT_EQ(report.problems[0].status, ChunkStatus::kChecksumMismatch);
  EXPECT_TRUE(report.structural.empty());
}

// --- files that are not readable stores ---------------------------------------------------

void writeStringAttribute(hid_t object, const char* name, const std::string& value) {
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, value.size());
  H5Tset_strpad(type, H5T_STR_NULLPAD);
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t attribute = H5Acreate2(object, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(attribute, type, value.data());
  H5Aclose(attribute);
  H5Sclose(space);
  H5Tclose(type);
}

// An HDF5 file with the given root attributes (format_version only when >= 0).
void writeHdf5File(const std::string& path, const std::string& format, std::int64_t version) {
  Hdf5Lock lock(hdf5Mutex());
  const hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  if (!format.empty()) writeStringAttribute(file, "format", format);
  if (version >= 0) {
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t attribute =
        H5Acreate2(file, "format_version", H5T_STD_I64LE, space, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(attribute, H5T_NATIVE_INT64, &version);
    H5Aclose(attribute);
    H5Sclose(space);
  }
  H5Fclose(file);
}

// The message of the InputError that opening `path` throws.
std::string openError(const std::string& path) {
  try {
    StoreReader::open(path);
  } catch (const InputError& error) {
    return error.what();
  } catch (const std::exception& error) {
    return std::string("not an InputError: ") + error.what();
  }
  return "no error";
}

// Issue 13: a level whose geometry no float can hold (spacing 1e308 made render abort on a
// camera check) is refused when the store is opened, with the level named.
TEST(StoreErrors, AnAbsurdLevelGeometryIsRefusedWhenOpening) {
  ScratchDir directory("store-geometry");
  const std::string path = directory.file("absurd.kvs");
  writeHandMadeStore(path);
  {
    Hdf5Lock lock(hdf5Mutex());
    const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(file, 0);
    const hid_t level = H5Gopen2(file, "/levels/1", H5P_DEFAULT);
    ASSERT_GE(level, 0);
    const hid_t attribute = H5Aopen(level, "spacing", H5P_DEFAULT);
    ASSERT_GE(attribute, 0);
    const double spacing[3] = {1e308, 1, 1};
    EXPECT_GE(H5Awrite(attribute, H5T_NATIVE_DOUBLE, spacing), 0);
    H5Aclose(attribute);
    H5Gclose(level);
    H5Fclose(file);
  }
  try {
    StoreReader::open(path);
    FAIL() << "opened a store with a level spacing of 1e308";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("level 1: the geometry along x (spacing 1e+308"),
              std::string::npos)
        << error.what();
    EXPECT_NE(std::string(error.what()).find("outside what kinvis can place"), std::string::npos)
        << error.what();
  }
}

// Overwrites one member (`name`, of memory type `type`) of one row of a level's index in the
// store at `path`, leaving the rest of the row as written.
template <typename T>
void overwriteIndexMember(const std::string& path, int level, hsize_t row, const char* name,
                          hid_t type, T value) {
  Hdf5Lock lock(hdf5Mutex());
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  const std::string setName = "/levels/" + std::to_string(level) + "/index";
  const hid_t index = H5Dopen2(file, setName.c_str(), H5P_DEFAULT);
  ASSERT_GE(index, 0);
  const hid_t member = H5Tcreate(H5T_COMPOUND, sizeof(T));
  H5Tinsert(member, name, 0, type);
  const hid_t space = H5Dget_space(index);
  const hsize_t count = 1;
  H5Sselect_hyperslab(space, H5S_SELECT_SET, &row, nullptr, &count, nullptr);
  const hid_t memory = H5Screate_simple(1, &count, nullptr);
  EXPECT_GE(H5Dwrite(index, member, memory, space, H5P_DEFAULT, &value), 0);
  H5Sclose(memory);
  H5Sclose(space);
  H5Tclose(member);
  H5Dclose(index);
  H5Fclose(file);
}

// Issue 13: an index row whose brick key lies outside the level's grid made info --verify
// die inside HDF5; it is refused as soon as the row is read, with the level and row named.
TEST(StoreErrors, AnIndexRowOutsideTheGridIsRefusedBeforeAnyChunkCall) {
  ScratchDir directory("store-index");
  const std::string path = directory.file("bad-key.kvs");
  writeHandMadeStore(path);
  // Only the "key" member of row 1.
  ASSERT_NO_FATAL_FAILURE(
      overwriteIndexMember(path, 1, 1, "key", H5T_NATIVE_UINT64, std::uint64_t{1} << 40));
  const auto reader = StoreReader::open(path);
  try {
    reader->readIndex(1, 0, reader->indexRows(1));
    FAIL() << "read an index row with a key outside the grid";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what())
                  .find("level 1, index row 1: brick key 1099511627776 is "
                        "outside the level's"),
              std::string::npos)
        << error.what();
  }
  // verifyStore reads the index the same way: one error, no crash.
  Progress quiet(ProgressStyle::kQuiet);
  EXPECT_THROW(verifyStore(*reader, quiet), InputError);
}

// Issue 13: one byte changed in the superblock (bytes 8 to 47 of a version 3 superblock, the
// end being its checksum) made the read-only SWMR open retry in HDF5's metadata cache with a
// sleep that doubles each time, forever. Every such store now fails to open with one error,
// opened either way; the suite's timeout is what a hang would meet.
TEST(StoreErrors, ADamagedSuperblockIsAnErrorNotAnEndlessRetry) {
  ScratchDir directory("store-superblock");
  const std::string pristine = directory.file("pristine.kvs");
  writeHandMadeStore(pristine);
  const std::string damaged = directory.file("damaged.kvs");
  for (std::uint64_t offset = 8; offset < 48; ++offset) {
    std::filesystem::copy_file(pristine, damaged,
                               std::filesystem::copy_options::overwrite_existing);
    ASSERT_NO_FATAL_FAILURE(testing::flipByte(damaged, offset));
    EXPECT_THROW(StoreReader::open(damaged), InputError) << "byte " << offset;
    EXPECT_THROW(StoreReader::openInterrupted(damaged), InputError) << "byte " << offset;
  }
  // Cut short anywhere, from inside the superblock to one byte short.
  const std::string bytes = testing::readFile(pristine);
  for (const std::size_t length :
       {std::size_t{47}, std::size_t{48}, std::size_t{200}, bytes.size() / 2, bytes.size() - 1}) {
    testing::writeFile(damaged, bytes.substr(0, length));
    EXPECT_THROW(StoreReader::open(damaged), InputError) << length << " bytes";
    EXPECT_THROW(StoreReader::openInterrupted(damaged), InputError) << length << " bytes";
  }
}

// Issue 13: the index rows' own fields (gradient_scale, the scalar range, opacity_max) and the
// JSON attributes had no checksum: a changed row or "parameters" = "{" passed verification.
TEST(StoreDamage, AChangedIndexFieldOrMetadataAttributeFailsItsChecksum) {
  ScratchDir directory("store-checksums");
  const std::string pristine = directory.file("pristine.kvs");
  writeHandMadeStore(pristine);
  Progress quiet(ProgressStyle::kQuiet);
  {
    const auto reader = StoreReader::open(pristine);
    const VerifyReport report = verifyStore(*reader, quiet);
    EXPECT_EQ(report.checksums, VerifyReport::Checksums::kPresent);
    EXPECT_TRUE(report.structural.empty()) << report.structural.front();
  }

  const std::string row = directory.file("row.kvs");
  std::filesystem::copy_file(pristine, row);
  // Finite and positive: every per-row check passes.
  ASSERT_NO_FATAL_FAILURE(
      overwriteIndexMember(row, 0, 0, "gradient_scale", H5T_NATIVE_FLOAT, 1234.5f));
  {
    const auto reader = StoreReader::open(row);
    const VerifyReport report = verifyStore(*reader, quiet);
    ASSERT_EQ(report.structural.size(), 1u);
    EXPECT_NE(report.structural[0].find("level 0: the brick index does not match its checksum"),
              std::string::npos)
        << report.structural[0];
  }

  const std::string attribute = directory.file("attribute.kvs");
  std::filesystem::copy_file(pristine, attribute);
  {
    Hdf5Lock lock(hdf5Mutex());
    const hid_t file = H5Fopen(attribute.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(file, 0);
    ASSERT_GE(H5Adelete(file, "parameters"), 0);
    const hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, 1);
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t id = H5Acreate2(file, "parameters", type, space, H5P_DEFAULT, H5P_DEFAULT);
    EXPECT_GE(H5Awrite(id, type, "{"), 0);
    H5Aclose(id);
    H5Sclose(space);
    H5Tclose(type);
    H5Fclose(file);
  }
  {
    const auto reader = StoreReader::open(attribute);
    EXPECT_EQ(reader->metadata().parameters, "{");
    const VerifyReport report = verifyStore(*reader, quiet);
    ASSERT_EQ(report.structural.size(), 2u);
    EXPECT_NE(report.structural[0].find("metadata attributes do not match their checksum"),
              std::string::npos)
        << report.structural[0];
    EXPECT_EQ(report.structural[1], "the 'parameters' attribute is not valid JSON");
  }
}

// A store written before the checksums existed (the checked-in version-1 fixture) still
// verifies, and says it has none.
TEST(StoreDamage, AStoreWithoutChecksumsVerifiesAndSaysSo) {
  const auto reader =
      StoreReader::open(std::string(KINVIS_SOURCE_DIR) + "/tests/data/store-v1-torus.kvs");
  Progress quiet(ProgressStyle::kQuiet);
  const VerifyReport report = verifyStore(*reader, quiet);
  EXPECT_EQ(report.checksums, VerifyReport::Checksums::kAbsent);
  EXPECT_TRUE(report.structural.empty());
  EXPECT_EQ(report.problemCount, 0);
}

TEST(StoreErrors, MissingFile) {
  ScratchDir directory("store-errors-missing");
  EXPECT_TRUE(contains(openError(directory.file("nothing.kvs")), "no such file"));
}

TEST(StoreErrors, NotAnHdf5File) {
  ScratchDir directory("store-errors-text");
  const std::string path = directory.file("text.kvs");
  testing::writeFile(path, "this is not HDF5\n");
  const std::string message = openError(path);
  EXPECT_TRUE(contains(message, "not an HDF5 file"));
  EXPECT_TRUE(contains(message, path));
}

TEST(StoreErrors, Hdf5FileWithoutFormatAttribute) {
  ScratchDir directory("store-errors-plain");
  const std::string path = directory.file("plain.h5");
  writeHdf5File(path, "", -1);
  EXPECT_TRUE(contains(openError(path), "not a kinvis store"));
  writeHdf5File(path, "something-else", 1);
  EXPECT_TRUE(contains(openError(path), "not a kinvis store"));
}

TEST(StoreErrors, FormatVersion4SaysWhichVersionsAreSupported) {
  ScratchDir directory("store-errors-version");
  const std::string path = directory.file("future.kvs");
  writeHdf5File(path, "kinvis-store", 4);
  const std::string message = openError(path);
  EXPECT_TRUE(contains(message, "store format version 4 is not supported"));
  EXPECT_TRUE(contains(message, "this kinvis reads versions 1 to 3"));
  EXPECT_TRUE(contains(message, "preprocess the volume again"));
}

TEST(StoreErrors, CreateOnAnExistingPathIsAnOutputError) {
  ScratchDir directory("store-errors-exists");
  const std::string path = directory.file("exists.kvs");
  testing::writeFile(path, "precious");
  EXPECT_THROW(StoreWriter::create(path, handMadeMetadata()), OutputError);
  EXPECT_EQ(testing::readFile(path), "precious");
  EXPECT_THROW(StoreWriter::create(directory.file("no-folder/x.kvs"), handMadeMetadata()),
               OutputError);
}

// --- partitioned stores (format version 3) ---------------------------------------------------

// The hand-made store written as a partitioned run writes it: level 0's bricks of each key
// range in a partition file of its own (beside the store, named as listed), the tables of
// every level and the coarse levels' bricks in the store. `partitions` may list hostile entries:
// the files are written for the ranges of the well-formed list `files` and `ranges`.
Expected writePartitionedStore(const std::string& folder, std::vector<Partition> listed,
                               const std::vector<std::pair<std::uint64_t, std::uint64_t>>& ranges,
                               const std::vector<std::string>& files) {
  Expected expected;
  expected.meta = handMadeMetadata();
  expected.meta.formatVersion = kPartitionedFormatVersion;
  const StoreMetadata& meta = expected.meta;
  expected.stored.resize(meta.levels.size());
  expected.empty.resize(meta.levels.size());
  auto writeLevel = [&](StoreWriter& writer, int level, std::uint64_t first, std::uint64_t end,
                        bool chunks) {
    const Index3 bricks = meta.levels[static_cast<std::size_t>(level)].bricks;
    for (std::uint64_t key = first; key < end; ++key) {
      const Index3 brick = brickFromKey(key, bricks);
      if (isStored(level, key)) {
        EncodedBrick encoded = encodeBrick(fieldsOf(meta, level, brick), brick, meta, level);
        if (chunks)
          writer.writeBrick(level, encoded);
        else
          writer.appendBrickRecord(level, encoded.record);
        expected.stored[static_cast<std::size_t>(level)][key] = std::move(encoded);
      } else {
        writer.appendEmptyRun(level, {key, 1, float(key), float(key) + 0.5f});
        if (!chunks) expected.empty[static_cast<std::size_t>(level)].push_back(key);
      }
    }
    writer.commit(level, static_cast<std::int64_t>(end));
  };
  for (std::size_t p = 0; p < ranges.size(); ++p) {
    StoreMetadata partMeta = meta;
    partMeta.partitionIndex = static_cast<int>(p);
    auto part = StoreWriter::create(folder + "/" + files[p], partMeta);
    writeLevel(*part, 0, ranges[p].first, ranges[p].second, true);
    part->finish(-5, 1234.5);
    listed[p].indexCrc32 =
        *StoreReader::openInterrupted(folder + "/" + files[p])->metadata().indexCrc32[0];
  }
  StoreMetadata storeMeta = meta;
  storeMeta.partitions = listed;
  auto writer = StoreWriter::create(folder + "/store.kvs", storeMeta);
  for (const auto& [first, end] : ranges) writeLevel(*writer, 0, first, end, false);
  for (int level = 1; level < static_cast<int>(meta.levels.size()); ++level)
    writeLevel(
        *writer, level, 0,
        static_cast<std::uint64_t>(meta.levels[static_cast<std::size_t>(level)].bricks.volume()),
        true);
  writer->recordPartitions(listed);
  writer->finish(-5, 1234.5);
  return expected;
}

struct PartitionLayout {
  std::vector<Partition> listed;
  std::vector<std::pair<std::uint64_t, std::uint64_t>> ranges;
  std::vector<std::string> files;
};

// Level 0 of the hand-made store (6 x 5 x 3 = 90 bricks) in three partitions.
PartitionLayout threePartitions() {
  PartitionLayout layout;
  layout.ranges = {{0, 30}, {30, 48}, {48, 90}};
  for (std::size_t p = 0; p < layout.ranges.size(); ++p) {
    layout.files.push_back("store.kvs.part-" + std::to_string(p));
    layout.listed.push_back(
        {layout.files.back(), 0, layout.ranges[p].first, layout.ranges[p].second, 0});
  }
  return layout;
}

TEST(StorePartitioned, ChunksAreReadFromTheirPartitionsAndTheRestAsInAnyStore) {
  ScratchDir directory("store-partitioned");
  const PartitionLayout layout = threePartitions();
  ASSERT_EQ(handMadeMetadata().levels[0].bricks.volume(), 90);
  const Expected expected =
      writePartitionedStore(directory.path().string(), layout.listed, layout.ranges, layout.files);
  const auto reader = StoreReader::open(directory.file("store.kvs"));
  EXPECT_EQ(reader->metadata().formatVersion, 3);
  ASSERT_EQ(reader->metadata().partitions.size(), 3u);
  for (int level = 0; level < static_cast<int>(expected.stored.size()); ++level) {
    const auto& stored = expected.stored[static_cast<std::size_t>(level)];
    const auto rows = reader->readIndex(level, 0, reader->indexRows(level));
    ASSERT_EQ(rows.size(), stored.size()) << "level " << level;
    for (const BrickRecord& row : rows) {
      const EncodedBrick& want = stored.at(row.key);
      expectSameRecord(row, want.record);
      for (Field field : kAllFields)
        EXPECT_EQ(reader->readChunk(level, field, want.brick), want.chunks[static_cast<int>(field)])
            << "level " << level << " key " << row.key << " " << fieldName(field);
    }
  }
  Progress quiet(ProgressStyle::kQuiet);
  const VerifyReport report = verifyStore(*reader, quiet);
  EXPECT_EQ(report.problemCount, 0);
  EXPECT_TRUE(report.structural.empty());
  EXPECT_EQ(reader->metadata().metadataCrc32, metadataChecksum(reader->metadata()));
}

// The partitions attribute is input like any other: a file outside the store's folder, keys
// outside the level or overlapping, a level the store lacks, or text that is not a list are
// refused when the store opens, naming the entry.
TEST(StorePartitioned, HostilePartitionEntriesAreRefused) {
  struct Case {
    const char* name;
    std::function<void(PartitionLayout&)> change;
    const char* message;
  };
  const Case cases[] = {
      {"parent folder", [](PartitionLayout& l) { l.listed[1].file = "../store.kvs.part-1"; },
       "partition 1 (../store.kvs.part-1): not a file name"},
      {"absolute", [](PartitionLayout& l) { l.listed[0].file = "/etc/passwd"; },
       "partition 0 (/etc/passwd): not a file name"},
      {"beyond the level", [](PartitionLayout& l) { l.listed[2].endKey = 91; },
       "partition 2 (store.kvs.part-2): its keys are outside the level's bricks"},
      {"empty range", [](PartitionLayout& l) { l.listed[1].endKey = 30; },
       "its keys are outside the level's bricks"},
      {"overlapping", [](PartitionLayout& l) { l.listed[1].firstKey = 29; },
       "partition 1 (store.kvs.part-1): its keys overlap"},
      {"no such level", [](PartitionLayout& l) { l.listed[0].level = 9; },
       "partition 0 (store.kvs.part-0): not a file name of one of the store's levels"},
      {"itself", [](PartitionLayout& l) { l.listed[0].file = "store.kvs"; },
       "partition 0 (store.kvs): the file lists partitions of its own"},
      {"another number", [](PartitionLayout& l) { std::swap(l.listed[0].file, l.listed[1].file); },
       "partition 0 (store.kvs.part-1): the file is not this store's complete partition 0"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    ScratchDir directory(std::string("store-partitioned-hostile"));
    PartitionLayout layout = threePartitions();
    PartitionLayout hostile = layout;
    c.change(hostile);
    writePartitionedStore(directory.path().string(), hostile.listed, layout.ranges, layout.files);
    const std::string message = openError(directory.file("store.kvs"));
    EXPECT_TRUE(contains(message, c.message)) << message;
  }
  ScratchDir directory("store-partitioned-text");
  const PartitionLayout layout = threePartitions();
  writePartitionedStore(directory.path().string(), layout.listed, layout.ranges, layout.files);
  {
    Hdf5Lock lock(hdf5Mutex());
    const hid_t file = H5Fopen(directory.file("store.kvs").c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(file, 0);
    H5Adelete(file, "partitions");
    writeStringAttribute(file, "partitions", R"({"file": "store.kvs.part-0"})");
    H5Fclose(file);
  }
  EXPECT_TRUE(contains(openError(directory.file("store.kvs")),
                       "the partitions attribute is not a list of partitions"));
}

// --- interrupted writes -------------------------------------------------------------------

TEST(StoreInterrupted, IncompleteStoreNeedsResumeAndOpensInterrupted) {
  ScratchDir directory("store-incomplete");
  const std::string path = directory.file("incomplete.kvs");
  // Levels 0 and 1 committed, then a brick of level 2 written but never committed.
  const Expected expected = writeHandMadeStore(path, 2, true);
  const std::string message = openError(path);
  EXPECT_TRUE(contains(message, "incomplete"));
  EXPECT_TRUE(contains(message, "`resume`"));  // the option; kinvis spells it --resume

  const auto reader = StoreReader::openInterrupted(path);
  EXPECT_FALSE(reader->complete());
  for (int level = 0; level < 4; ++level) {
    SCOPED_TRACE(level);
    const LevelProgress progress = reader->progress(level);
    const Index3 bricks = expected.meta.levels[static_cast<std::size_t>(level)].bricks;
    EXPECT_EQ(progress.tilesDone, level < 2 ? bricks.y * bricks.z : 0);
    EXPECT_EQ(progress.indexRows,
              static_cast<std::int64_t>(expected.stored[static_cast<std::size_t>(level)].size()));
    EXPECT_EQ(reader->indexRows(level), progress.indexRows);
    EXPECT_EQ(static_cast<std::int64_t>(reader->readEmptyRuns(level).size()), progress.emptyRows);
  }
  // The uncommitted brick is not in the index.
  EXPECT_FALSE(reader->findBrick(2, {0, 0, 0}).has_value());
  const auto& committed = expected.stored[1].begin()->second;
  BrickFields fields;
  EXPECT_EQ(reader->readBrick(1, committed.record, fields), ChunkStatus::kOk);
}

// A writer that dies (SIGKILL, power loss) never closes the file. The child process writes and
// commits two brick rows of level 0, then ends without any destructor running.
void writeAndDie(const std::string& path) {
  const StoreMetadata meta = handMadeMetadata();
  auto writer = StoreWriter::create(path, meta);
  const Index3 bricks = meta.levels[0].bricks;
  for (std::int64_t y = 0; y < 2; ++y) {
    for (std::int64_t x = 0; x < bricks.x; ++x) {
      const Index3 brick{x, y, 0};
      writer->writeBrick(0, encodeBrick(fieldsOf(meta, 0, brick), brick, meta, 0));
    }
    writer->commit(0, y + 1);
  }
  writer->writeBrick(0, encodeBrick(fieldsOf(meta, 0, {0, 2, 0}), {0, 2, 0}, meta, 0));
  ::_exit(0);
}

// Runs writeAndDie(path) in a forked child and waits for it; `status` is what waitpid reports.
// Call it through ASSERT_NO_FATAL_FAILURE, so a failed fork or wait stops the test.
void writeAndDieInAChild(const std::string& path, int& status) {
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) writeAndDie(path);
  ASSERT_EQ(::waitpid(child, &status, 0), child);
}

TEST(StoreInterrupted, KilledWriterLeavesAStoreThatOpensInterrupted) {
  ScratchDir directory("store-killed");
  const std::string path = directory.file("killed.kvs");
  int status = 0;
  ASSERT_NO_FATAL_FAILURE(writeAndDieInAChild(path, status));
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);

  const auto reader = StoreReader::openInterrupted(path);
  EXPECT_FALSE(reader->complete());
  EXPECT_EQ(reader->progress(0).tilesDone, 2);
  EXPECT_EQ(reader->progress(0).indexRows, 2 * reader->metadata().levels[0].bricks.x);
  EXPECT_EQ(reader->indexRows(0), reader->progress(0).indexRows);
  for (const BrickRecord& record : reader->readIndex(0, 0, reader->progress(0).indexRows)) {
    BrickFields fields;
    EXPECT_EQ(reader->readBrick(0, record, fields), ChunkStatus::kOk) << record.key;
  }
}

// HDF5 refuses a plain read-only open of a file whose SWMR writer died ("file is already open
// for write"), so StoreReader::open() reports "damaged HDF5 file?" where it should say the
// store is incomplete and point at --resume. Disabled until open() falls back to SWMR read.
TEST(StoreInterrupted, KilledWriterStoreOpenedAsCompleteAsksForResume) {
  ScratchDir directory("store-killed-open");
  const std::string path = directory.file("killed.kvs");
  int status = 0;
  ASSERT_NO_FATAL_FAILURE(writeAndDieInAChild(path, status));
  // No reader of this file may be open in this process: HDF5 would share it and skip the check.
  const std::string message = openError(path);
  EXPECT_TRUE(contains(message, "incomplete"));
  EXPECT_TRUE(contains(message, "`resume`"));  // the option; kinvis spells it --resume
}

TEST(StoreInterrupted, SalvageCopiesExactlyTheCommittedBricks) {
  ScratchDir directory("store-salvage");
  const std::string oldPath = directory.file("old.kvs"), newPath = directory.file("new.kvs");
  const Expected expected = writeHandMadeStore(oldPath, 2, true);
  const StoreMetadata& meta = expected.meta;
  {
    auto writer = StoreWriter::create(newPath, meta);
    const auto progress = writer->salvage(oldPath);
    ASSERT_EQ(progress.size(), meta.levels.size());
    for (std::size_t l = 0; l < meta.levels.size(); ++l) {
      SCOPED_TRACE(l);
      EXPECT_EQ(progress[l].tilesDone,
                l < 2 ? meta.levels[l].bricks.y * meta.levels[l].bricks.z : 0);
      EXPECT_EQ(progress[l].indexRows, static_cast<std::int64_t>(expected.stored[l].size()));
      const LevelProgress recorded = writer->progress(static_cast<int>(l));
      EXPECT_EQ(recorded.tilesDone, progress[l].tilesDone);
      EXPECT_EQ(recorded.indexRows, progress[l].indexRows);
      EXPECT_EQ(recorded.emptyRows, progress[l].emptyRows);
    }
    writer->finish(0, 1);
  }
  const auto reader = StoreReader::open(newPath);
  for (std::size_t l = 0; l < meta.levels.size(); ++l) {
    SCOPED_TRACE(l);
    const int level = static_cast<int>(l);
    ASSERT_EQ(reader->indexRows(level), static_cast<std::int64_t>(expected.stored[l].size()));
    auto want = expected.stored[l].begin();
    for (const BrickRecord& record : reader->readIndex(level, 0, reader->indexRows(level))) {
      expectSameRecord(record, want->second.record);
      for (Field field : kAllFields)
        EXPECT_EQ(reader->readChunk(level, field, want->second.brick),
                  want->second.chunks[static_cast<int>(field)]);
      ++want;
    }
    std::vector<std::uint64_t> covered;
    for (const EmptyRun& run : reader->readEmptyRuns(level))
      for (std::uint64_t k = 0; k < run.count; ++k) covered.push_back(run.firstKey + k);
    EXPECT_EQ(covered, expected.empty[l]);
  }
  EXPECT_FALSE(reader->findBrick(2, {0, 0, 0}).has_value());
  EXPECT_TRUE(reader->readChunk(2, Field::kScalar, {0, 0, 0}).empty());
}

TEST(StoreInterrupted, SalvageRefusesAStoreMadeWithOtherSettings) {
  ScratchDir directory("store-salvage-other");
  const std::string oldPath = directory.file("old.kvs"), newPath = directory.file("new.kvs");
  writeHandMadeStore(oldPath, 1);
  StoreMetadata other = handMadeMetadata();
  other.parameters = R"({"made by":"another run"})";
  auto writer = StoreWriter::create(newPath, other);
  try {
    writer->salvage(oldPath);
    ADD_FAILURE() << "salvage accepted other settings";
  } catch (const InputError& error) {
    EXPECT_TRUE(contains(error.what(), "other settings"));
  }
}

}  // namespace
}  // namespace kinvis::store
