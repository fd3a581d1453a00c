// Raw files read box by box: boxes of every width, read through runs of rows with the gaps
// between them (formats/volume.h forEachBoxRun), equal to the same voxels indexed directly.
#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "base/error.h"
#include "formats/volume.h"
#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

using testing::ScratchDir;

// A raw file of `dims` voxels of `type`, and the values it holds.
struct RawFile {
  std::string path;
  std::vector<double> values;
};

RawFile writeRaw(const ScratchDir& dir, Index3 dims, ScalarType type, Endian endian,
                 std::uint64_t offset) {
  RawFile file{dir.file(std::string("v.") + std::string(scalarTypeName(type)) + ".raw"),
               testing::sampleValues(type, dims.volume())};
  std::ofstream out(file.path, std::ios::binary);
  out << std::string(static_cast<std::size_t>(offset), 'h')
      << testing::encodeVoxels(file.values, type, endian);
  return file;
}

// Boxes of every shape, narrow ones included (their runs read the gaps between rows), equal to
// the file's voxels indexed directly, for every type and both byte orders.
TEST(RawFileVolume, BoxesOfEveryWidthEqualTheFilesVoxels) {
  ScratchDir dir(testing::scratchName("raw-boxes"));
  // Wide enough that a narrow box's plane of 4- and 8-byte voxels needs several runs of rows
  // with their gaps (256 KiB a run), and that whole planes of 1- and 2-byte voxels merge.
  const Index3 dims{3001, 23, 5};
  std::mt19937 random(11);
  for (ScalarType type : {ScalarType::kU8, ScalarType::kI16, ScalarType::kU32, ScalarType::kF64})
    for (Endian endian : {Endian::kLittle, Endian::kBig}) {
      SCOPED_TRACE(std::string(scalarTypeName(type)) + (endian == Endian::kBig ? " big" : ""));
      const RawFile file = writeRaw(dir, dims, type, endian, 13);
      RawLayout layout;
      layout.info.dims = dims;
      layout.info.type = type;
      layout.info.description = file.path;
      layout.dataPath = file.path;
      layout.offset = 13;
      layout.endian = endian;
      const auto volume = openRawVolume(layout, dir.path().string());
      for (int trial = 0; trial < 40; ++trial) {
        auto [begin, count] = testing::randomBox(dims, random);
        if (trial % 4 == 0) begin.x = 0, count.x = dims.x;
        if (trial % 8 == 0) begin.y = 0, count.y = dims.y;
        std::vector<float> box(static_cast<std::size_t>(count.volume()));
        volume->read(begin, count, box.data());
        std::int64_t mismatches = 0;
        for (std::int64_t z = 0; z < count.z; ++z)
          for (std::int64_t y = 0; y < count.y; ++y)
            for (std::int64_t x = 0; x < count.x; ++x) {
              const double expected = file.values[static_cast<std::size_t>(
                  ((begin.z + z) * dims.y + begin.y + y) * dims.x + begin.x + x)];
              mismatches += box[static_cast<std::size_t>((z * count.y + y) * count.x + x)] !=
                            static_cast<float>(expected);
            }
        EXPECT_EQ(mismatches, 0) << "box at " << begin.x << "," << begin.y << "," << begin.z
                                 << " of " << count.x << "x" << count.y << "x" << count.z;
      }
    }
}

// A NaN inside a narrow box is named at its own voxel, not at a gap's or a neighbour row's.
TEST(RawFileVolume, ANonFiniteVoxelOfANarrowBoxIsNamedWhereItIs) {
  ScratchDir dir(testing::scratchName("raw-nan"));
  const Index3 dims{200, 30, 4};
  std::vector<double> values(static_cast<std::size_t>(dims.volume()), 1.0);
  const Index3 bad{57, 21, 2};
  values[static_cast<std::size_t>((bad.z * dims.y + bad.y) * dims.x + bad.x)] = std::nan("");
  const std::string path = dir.file("nan.raw");
  std::ofstream(path, std::ios::binary)
      << testing::encodeVoxels(values, ScalarType::kF32, Endian::kLittle);
  RawLayout layout;
  layout.info.dims = dims;
  layout.info.type = ScalarType::kF32;
  layout.info.description = path;
  layout.dataPath = path;
  const auto volume = openRawVolume(layout, dir.path().string());
  // A box beside the NaN reads cleanly, though its runs read the NaN's bytes as a gap.
  std::vector<float> box(40 * 30 * 4);
  volume->read({10, 0, 0}, {40, 30, 4}, box.data());
  try {
    volume->read({50, 15, 1}, {20, 10, 3}, box.data());
    FAIL() << "the NaN was not found";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("NaN voxel at (57, 21, 2)"), std::string::npos)
        << error.what();
  }
}

}  // namespace
}  // namespace kinvis
