// The store is plain HDF5 (formats/STORE.md): h5py with hdf5plugin reads a brick of every field
// by slicing and, decoding it by the spec's rules alone, gets what kinvis's StoreReader gets;
// the HDF5 command-line tools open the store and decode a chunk through the Blosc plugin.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <regex>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "formats/store.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

using testing::kinvisExecutable;
using testing::runCommand;
using testing::shellQuote;

// Debian's hdf5-filter-plugin-blosc-serial puts the Blosc filter here for the HDF5 tools.
constexpr const char* kPluginPath = "/usr/lib/x86_64-linux-gnu/hdf5/serial/plugins";

// A Python that can import h5py, hdf5plugin and numpy; empty when there is none. Debian's
// python3-h5py is for /usr/bin/python3, which may not be the python3 first on PATH.
std::string pythonWithH5py() {
  for (const std::string candidate : {"/usr/bin/python3", "python3"}) {
    if (runCommand(candidate + " -c 'import h5py, hdf5plugin, numpy'").exitCode == 0)
      return candidate;
  }
  return {};
}

std::vector<float> readFloats(const std::string& path) {
  const std::string bytes = testing::readFile(path);
  std::vector<float> values(bytes.size() / sizeof(float));
  std::memcpy(values.data(), bytes.data(), values.size() * sizeof(float));
  return values;
}

// kinvis's decoded field in the script's layout (x fastest, components innermost).
std::vector<float> flatten(const store::BrickFields& fields, store::Field field) {
  std::vector<float> out;
  const std::size_t count = fields.opacity.size();
  for (std::size_t i = 0; i < count; ++i) {
    switch (field) {
      case store::Field::kScalar:
        out.push_back(fields.scalar[i]);
        break;
      case store::Field::kGradient:
        for (int axis = 0; axis < 3; ++axis) out.push_back(fields.gradient[i][axis]);
        break;
      case store::Field::kCurvature:
        out.push_back(fields.k1[i]);
        out.push_back(fields.k2[i]);
        break;
      case store::Field::kDirection:
        for (int axis = 0; axis < 3; ++axis) out.push_back(fields.direction[i][axis]);
        break;
      case store::Field::kOpacity:
        out.push_back(fields.opacity[i]);
        break;
    }
  }
  return out;
}

// Both sides decode the same integers in float32; the spec divides where kinvis may multiply
// by an inverse, so allow a few units in the last place.
bool nearlyEqual(float a, float b) {
  return std::abs(a - b) <= 4e-7f * std::max({1.0f, std::abs(a), std::abs(b)});
}

class H5pyInterop : public ::testing::Test {
 protected:
  void SetUp() override {
    python_ = pythonWithH5py();
    if (python_.empty())
      GTEST_SKIP() << "no python3 with h5py, hdf5plugin and numpy (Debian python3-h5py, "
                      "python3-hdf5plugin)";
    writeTorusStore("u16", store_);
  }

  void writeTorusStore(const std::string& type, const std::string& store) {
    const std::string raw = dir_.file("torus-" + type + ".raw");
    const auto generated =
        runCommand(kinvisExecutable() + " generate --shape torus --size 80x70x60 --type " + type +
                   " -q -o " + shellQuote(raw));
    ASSERT_EQ(generated.exitCode, 0) << generated.output;
    const auto preprocessed =
        runCommand(kinvisExecutable() + " preprocess " + shellQuote(raw) +
                   " --dims 80 70 60 --type " + type + " -q -o " + shellQuote(store));
    ASSERT_EQ(preprocessed.exitCode, 0) << preprocessed.output;
  }

  // read_brick.py's decoding of the middle stored brick of every level against StoreReader's.
  void expectTheScriptReadsWhatStoreReaderReads(const std::string& store);

  testing::ScratchDir dir_{"h5py"};
  std::string store_ = dir_.file("torus.kvs");
  std::string python_;
};

void H5pyInterop::expectTheScriptReadsWhatStoreReaderReads(const std::string& storePath) {
  const auto reader = store::StoreReader::open(storePath);
  const store::StoreMetadata& meta = reader->metadata();
  const std::string script = std::string(KINVIS_SOURCE_DIR) + "/tests/app/read_brick.py";
  const int b = meta.brickSize;
  for (int level = 0; level < static_cast<int>(meta.levels.size()); ++level) {
    SCOPED_TRACE("level " + std::to_string(level));
    const std::int64_t rows = reader->indexRows(level);
    ASSERT_GT(rows, 0);
    // The middle stored brick: for the torus, one the surface passes through.
    const store::BrickRecord record = reader->readIndex(level, rows / 2, 1).at(0);
    const Index3 brick = store::brickFromKey(record.key, meta.levels[std::size_t(level)].bricks);
    store::BrickFields fields;
    ASSERT_EQ(reader->readBrick(level, record, fields), store::ChunkStatus::kOk);

    const std::string prefix = dir_.file("level" + std::to_string(level));
    const auto read = runCommand(python_ + " " + shellQuote(script) + " " + shellQuote(storePath) +
                                 " " + std::to_string(level) + " " + std::to_string(brick.x) + " " +
                                 std::to_string(brick.y) + " " + std::to_string(brick.z) + " " +
                                 shellQuote(prefix));
    ASSERT_EQ(read.exitCode, 0) << read.output;
    // The script's last line is its JSON report (warnings, if any, come before it).
    const std::string lastLine =
        read.output.substr(read.output.find_last_of('\n', read.output.size() - 2) + 1);
    const nlohmann::json described = nlohmann::json::parse(lastLine, nullptr, false);
    ASSERT_FALSE(described.is_discarded()) << read.output;
    EXPECT_EQ(described.at("brick_size").get<int>(), b);
    EXPECT_EQ(described.at("key").get<std::uint64_t>(), record.key);
    EXPECT_EQ(described.at("crc32").get<std::vector<std::uint32_t>>(),
              std::vector<std::uint32_t>(record.crc32.begin(), record.crc32.end()));
    EXPECT_FLOAT_EQ(described.at("gradient_scale").get<float>(), record.gradientScale);
    EXPECT_DOUBLE_EQ(described.at("curvature_length").get<double>(),
                     meta.levels[std::size_t(level)].curvatureLength);

    for (store::Field field : store::kAllFields) {
      const std::string name = store::fieldName(field);
      SCOPED_TRACE(name);
      const nlohmann::json& layout = described.at("layout").at(name);
      std::vector<int> chunk = {b, b, b};
      const int components = store::fieldComponents(field, store::kFormatVersion);
      if (field != store::Field::kScalar && field != store::Field::kOpacity)
        chunk.push_back(components);
      EXPECT_EQ(layout.at("chunks").get<std::vector<int>>(), chunk) << "one brick per chunk";

      const std::vector<float> expected = flatten(fields, field);
      const std::vector<float> actual = readFloats(prefix + "." + name + ".f32");
      ASSERT_EQ(actual.size(), expected.size());
      std::size_t mismatches = 0, first = 0;
      for (std::size_t i = 0; i < actual.size(); ++i)
        if (!nearlyEqual(actual[i], expected[i]) && mismatches++ == 0) first = i;
      EXPECT_EQ(mismatches, 0u) << "first at value " << first << ": h5py " << actual[first]
                                << ", kinvis " << expected[first];
      bool anyNonZero = false;
      for (float value : expected) anyNonZero = anyNonZero || value != 0.0f;
      EXPECT_TRUE(anyNonZero) << "a brick of zeros compares nothing";
    }
    // Version 2 keeps u16 scalars, and f32 ones, as uint16.
    const std::string dtypes[] = {"<u2", "<i2", "<f2", "|i1", "|u1"};
    for (store::Field field : store::kAllFields)
      EXPECT_EQ(described.at("layout").at(store::fieldName(field)).at("dtype"),
                dtypes[static_cast<int>(field)])
          << store::fieldName(field);
  }
}

TEST_F(H5pyInterop, SlicedBricksDecodeToWhatStoreReaderReads) {
  expectTheScriptReadsWhatStoreReaderReads(store_);
}

// A float source: its scalar is uint16 over each brick's range (format version 2).
TEST_F(H5pyInterop, SlicedBricksOfAFloatStoreDecodeToWhatStoreReaderReads) {
  if (python_.empty()) GTEST_SKIP();
  const std::string store = dir_.file("torus-f32.kvs");
  writeTorusStore("f32", store);
  ASSERT_EQ(store::StoreReader::open(store)->metadata().scalarType, ScalarType::kF32);
  expectTheScriptReadsWhatStoreReaderReads(store);
}

TEST_F(H5pyInterop, Hdf5ToolsReadTheStore) {
  if (runCommand("h5dump --version").exitCode != 0 || runCommand("h5ls --version").exitCode != 0)
    GTEST_SKIP() << "h5dump and h5ls are not installed (Debian hdf5-tools)";
  if (!std::filesystem::is_directory(kPluginPath))
    GTEST_SKIP() << kPluginPath << " is missing (Debian hdf5-filter-plugin-blosc-serial)";
  const std::string tools = std::string("HDF5_PLUGIN_PATH=") + kPluginPath + " ";

  const auto listing = runCommand(tools + "h5ls -r " + shellQuote(store_));
  ASSERT_EQ(listing.exitCode, 0) << listing.output;
  for (const char* name :
       {"/levels/0/scalar", "/levels/0/gradient", "/levels/0/curvature", "/levels/0/direction",
        "/levels/0/opacity", "/levels/0/index", "/levels/0/empty"})
    EXPECT_NE(listing.output.find(name), std::string::npos) << name << " missing:\n"
                                                            << listing.output;

  const auto header = runCommand(tools + "h5dump -H " + shellQuote(store_));
  ASSERT_EQ(header.exitCode, 0) << header.output;
  for (const char* part : {"ATTRIBUTE \"format_version\"", "ATTRIBUTE \"curvature_length\"",
                           "H5T_ARRAY { [5] H5T_STD_U32LE } \"crc32\""})
    EXPECT_NE(header.output.find(part), std::string::npos) << part;

  // One brick of opacity, decompressed by the Blosc plugin, equals kinvis's bytes.
  const auto reader = store::StoreReader::open(store_);
  const int b = reader->metadata().brickSize;
  const store::BrickRecord record = reader->readIndex(0, reader->indexRows(0) / 2, 1).at(0);
  const Index3 brick = store::brickFromKey(record.key, reader->metadata().levels[0].bricks);
  store::BrickFields fields;
  ASSERT_EQ(reader->readBrick(0, record, fields), store::ChunkStatus::kOk);
  const std::string start = std::to_string(brick.z * b) + "," + std::to_string(brick.y * b) + "," +
                            std::to_string(brick.x * b);
  const std::string count = std::to_string(b) + "," + std::to_string(b) + "," + std::to_string(b);
  const auto dumped = runCommand("(" + tools + "h5dump -y -w 0 -d /levels/0/opacity -s " + start +
                                 " -c " + count + " " + shellQuote(store_) + " 2>/dev/null)");
  ASSERT_EQ(dumped.exitCode, 0) << dumped.output.substr(0, 2000);
  const std::size_t data = dumped.output.find("DATA {");
  ASSERT_NE(data, std::string::npos) << dumped.output.substr(0, 2000);
  const std::string values =
      dumped.output.substr(data + 6, dumped.output.find('}', data) - data - 6);
  std::vector<int> bytes;
  const std::regex number("[0-9]+");
  for (auto it = std::sregex_iterator(values.begin(), values.end(), number);
       it != std::sregex_iterator(); ++it)
    bytes.push_back(std::stoi(it->str()));
  ASSERT_EQ(bytes.size(), fields.opacity.size());
  std::size_t mismatches = 0;
  for (std::size_t i = 0; i < bytes.size(); ++i)
    if (bytes[i] != static_cast<int>(std::lround(fields.opacity[i] * 255.0f))) ++mismatches;
  EXPECT_EQ(mismatches, 0u);
  EXPECT_GT(*std::max_element(bytes.begin(), bytes.end()), 0) << "an all-zero brick";
}

}  // namespace
}  // namespace kinvis
