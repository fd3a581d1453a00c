// Real volumes nobody here wrote (CGAL's sample images) through `kinvis preprocess` and
// `kinvis info`: the store verifies, and it reports the dimensions, spacing, type and value
// range that the file itself holds, read here independently of kinvis's readers.
#include <gtest/gtest.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <map>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "tests/support/test_support.h"

namespace kinvis {
namespace {

using testing::kinvisExecutable;
using testing::runCommand;
using testing::shellQuote;

// What an INRIMAGE-4 file says about itself: the KEY=VALUE lines of its 256-byte header and the
// range of its voxels. zlib reads plain and gzip files alike.
struct InrFile {
  std::map<std::string, std::string> keys;
  bool voxelsRead = false;
  double low = 0, high = 0;
};

InrFile readInr(const std::string& path) {
  InrFile inr;
  gzFile file = gzopen(path.c_str(), "rb");
  if (!file) return inr;
  std::string header(256, '\0');
  gzread(file, header.data(), 256);
  std::istringstream lines(header);
  for (std::string line; std::getline(lines, line);)
    if (const auto equals = line.find('='); equals != std::string::npos)
      inr.keys[line.substr(0, equals)] = line.substr(equals + 1);
  const std::int64_t count = std::atoll(inr.keys["XDIM"].c_str()) *
                             std::atoll(inr.keys["YDIM"].c_str()) *
                             std::atoll(inr.keys["ZDIM"].c_str());
  const bool isFloat = inr.keys["TYPE"] == "float";
  const std::size_t voxelBytes = isFloat ? 4 : 1;  // the two files used here: f32 and u8
  std::vector<unsigned char> bytes(static_cast<std::size_t>(count) * voxelBytes);
  const int got = gzread(file, bytes.data(), static_cast<unsigned>(bytes.size()));
  gzclose(file);
  if (count <= 0 || got != static_cast<int>(bytes.size())) return inr;
  inr.low = std::numeric_limits<double>::infinity();
  inr.high = -inr.low;
  for (std::size_t i = 0; i < static_cast<std::size_t>(count); ++i) {
    double value = bytes[i];
    if (isFloat) {
      float voxel;
      std::memcpy(&voxel, &bytes[i * 4], 4);  // CPU=decm: little endian, as this machine
      value = voxel;
    }
    inr.low = std::min(inr.low, value);
    inr.high = std::max(inr.high, value);
  }
  inr.voxelsRead = true;
  return inr;
}

struct RealDataCase {
  const char* name;
  const char* file;  // in CGAL's data
  const char* sourceType;
  double maxBytesPerVoxel;  // issue 17's target for the CT (format version 2); 0: none
};
void PrintTo(const RealDataCase& c, std::ostream* out) {
  *out << c.file;
}

class RealData : public ::testing::TestWithParam<RealDataCase> {};

TEST_P(RealData, PreprocessesVerifiesAndReportsTheFilesGeometry) {
  const RealDataCase& c = GetParam();
  const std::string input = testing::cgalDataFile(c.file);
  if (input.empty()) GTEST_SKIP() << c.file << " is not installed (Debian package libcgal-demo)";
  const InrFile inr = readInr(input);
  ASSERT_TRUE(inr.voxelsRead) << "cannot read " << input << " here";

  const testing::ScratchDir dir(std::string("real-data-") + c.name);
  const std::string store = dir.file("store.kvs");
  const auto preprocessed = runCommand(kinvisExecutable() + " preprocess " + shellQuote(input) +
                                       " -o " + shellQuote(store) + " --quiet");
  ASSERT_EQ(preprocessed.exitCode, 0) << preprocessed.output;

  const auto verified = runCommand(kinvisExecutable() + " info --verify " + shellQuote(store));
  EXPECT_EQ(verified.exitCode, 0) << verified.output;
  EXPECT_NE(verified.output.find(", 0 bad"), std::string::npos) << verified.output;

  // Only stdout: the JSON object.
  const auto described =
      runCommand("(" + kinvisExecutable() + " info --json " + shellQuote(store) + " 2>/dev/null)");
  ASSERT_EQ(described.exitCode, 0) << described.output;
  const nlohmann::json info = nlohmann::json::parse(described.output, nullptr, false);
  ASSERT_FALSE(info.is_discarded()) << "not JSON: " << described.output;

  const std::array<const char*, 3> dimKeys = {"XDIM", "YDIM", "ZDIM"};
  const std::array<const char*, 3> spacingKeys = {"VX", "VY", "VZ"};
  for (std::size_t axis = 0; axis < 3; ++axis) {
    SCOPED_TRACE("axis " + std::to_string(axis));
    EXPECT_EQ(info.at("dims").at(axis).get<std::int64_t>(),
              std::atoll(inr.keys.at(dimKeys[axis]).c_str()));
    EXPECT_EQ(info.at("levels").at(0).at("dims").at(axis).get<std::int64_t>(),
              std::atoll(inr.keys.at(dimKeys[axis]).c_str()));
    EXPECT_DOUBLE_EQ(info.at("spacing").at(axis).get<double>(),
                     std::strtod(inr.keys.at(spacingKeys[axis]).c_str(), nullptr));
    EXPECT_DOUBLE_EQ(info.at("origin").at(axis).get<double>(), 0.0);
  }
  EXPECT_EQ(info.at("source_type").get<std::string>(), c.sourceType);
  EXPECT_DOUBLE_EQ(info.at("value_range").at(0).get<double>(), inr.low);
  EXPECT_DOUBLE_EQ(info.at("value_range").at(1).get<double>(), inr.high);
  EXPECT_GT(info.at("levels").at(0).at("bricks_stored").get<std::int64_t>(), 0)
      << "the default transfer function shows nothing of " << c.file;
  EXPECT_EQ(info.at("format_version").get<int>(), 2);
  if (c.maxBytesPerVoxel > 0) {
    EXPECT_LT(info.at("stored_bytes_per_voxel").get<double>(), c.maxBytesPerVoxel);
  }
}

// `info` says which format a store is, and describes its fields in that format's encodings.
TEST(StoreFixtures, InfoReportsEachFormatVersionAndItsEncodings) {
  const struct {
    const char* file;
    int version;
    const char* direction;
  } fixtures[] = {
      {"store-v1-torus.kvs", 1, "3 x int8 snorm (/127), zero = undefined"},
      {"store-v2-torus-f32.kvs", 2, "2 x int8 octahedral (z >= 0), (-128, -128) = undefined"}};
  for (const auto& fixture : fixtures) {
    SCOPED_TRACE(fixture.file);
    const std::string store = std::string(KINVIS_SOURCE_DIR) + "/tests/data/" + fixture.file;
    const auto described = runCommand("(" + kinvisExecutable() + " info --json " +
                                      shellQuote(store) + " 2>/dev/null)");
    ASSERT_EQ(described.exitCode, 0) << described.output;
    const nlohmann::json info = nlohmann::json::parse(described.output, nullptr, false);
    ASSERT_FALSE(info.is_discarded()) << described.output;
    EXPECT_EQ(info.at("format_version").get<int>(), fixture.version);
    EXPECT_EQ(info.at("fields").at("direction").get<std::string>(), fixture.direction);
  }
}

// nibabel's sample series (Debian python3-nibabel), oblique by 9°: preprocess says both, reads
// the volume asked for, and refuses one the file does not have or a volume index for a format
// without series. (tests/formats/nifti_matches_nibabel.py compares the voxels with nibabel's.)
TEST(NiftiInput, PreprocessSaysWhatItReadOfAnObliqueSeries) {
  const std::string series = "/usr/lib/python3/dist-packages/nibabel/tests/data/example4d.nii.gz";
  const testing::ScratchDir dir("real-data-nifti");
  const std::string store = dir.file("series.kvs");
  const std::string preprocess = kinvisExecutable() + " preprocess " + shellQuote(series) + " -o " +
                                 shellQuote(store) + " --plain";
  const auto first = runCommand(preprocess);
  ASSERT_EQ(first.exitCode, 0) << first.output;
  EXPECT_NE(first.output.find("example4d.nii.gz: a series of 2 volumes: volume 0 is read "
                              "(--volume-index chooses another)"),
            std::string::npos)
      << first.output;
  EXPECT_NE(first.output.find("the sform is oblique (up to 9.3°"), std::string::npos)
      << first.output;
  const auto second = runCommand(preprocess + " --force --volume-index 1");
  EXPECT_EQ(second.exitCode, 0) << second.output;
  EXPECT_NE(second.output.find("volume 1 is read"), std::string::npos) << second.output;

  const auto missing = runCommand(preprocess + " --force --volume-index 2");
  EXPECT_EQ(missing.exitCode, 2) << missing.output;
  EXPECT_NE(missing.output.find("has 2 volumes; there is no volume 2"), std::string::npos)
      << missing.output;
  const auto raw =
      runCommand(kinvisExecutable() + " preprocess " + shellQuote(series) + ".raw -o " +
                 shellQuote(dir.file("raw.kvs")) + " --dims 2 2 2 --type u8 --volume-index 0");
  EXPECT_EQ(raw.exitCode, 2) << raw.output;
  EXPECT_NE(raw.output.find("is not a NIfTI file"), std::string::npos) << raw.output;
  const std::string inr = testing::cgalDataFile("images/skull_2.9.inr");
  if (!inr.empty()) {
    const auto notNifti =
        runCommand(kinvisExecutable() + " preprocess " + shellQuote(inr) + " -o " +
                   shellQuote(dir.file("inr.kvs")) + " --volume-index 0");
    EXPECT_EQ(notNifti.exitCode, 2) << notNifti.output;
    EXPECT_NE(notNifti.output.find("is not a NIfTI file"), std::string::npos) << notNifti.output;
  }
}

INSTANTIATE_TEST_SUITE_P(Cgal, RealData,
                         ::testing::Values(RealDataCase{"Skull", "images/skull_2.9.inr", "f32", 6},
                                           RealDataCase{"Liver", "images/liver.inr.gz", "u8", 0}),
                         [](const auto& testCase) { return std::string(testCase.param.name); });

}  // namespace
}  // namespace kinvis
