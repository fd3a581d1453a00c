// The coarse levels' scratch files: boxes of every width written (a row a call where the box
// is narrower than the level, whole planes where it is not) and read back (with the gaps
// between rows) give back what was written, and nothing beside it.
#include "preprocess/scratch_volume.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <vector>

#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

using testing::ScratchDir;

TEST(ScratchVolume, BoxesOfEveryWidthReadBackWhatWasWritten) {
  ScratchDir dir(testing::scratchName("scratch"));
  VolumeInfo info;
  info.dims = {173, 41, 13};
  ScratchVolume scratch(dir.file("level1.f32"), info, false);
  // What the file should hold: every voxel written through random boxes, in turn.
  std::vector<float> expected(static_cast<std::size_t>(info.dims.volume()), 0.0f);
  std::mt19937 random(3);
  float next = 1;
  for (int trial = 0; trial < 200; ++trial) {
    auto [begin, count] = testing::randomBox(info.dims, random);
    if (trial % 4 == 0) begin.x = 0, count.x = info.dims.x;
    if (trial % 8 == 0) begin.y = 0, count.y = info.dims.y;
    std::vector<float> box(static_cast<std::size_t>(count.volume()));
    auto at = [&](std::int64_t x, std::int64_t y, std::int64_t z) {
      return static_cast<std::size_t>(((begin.z + z) * info.dims.y + begin.y + y) * info.dims.x +
                                      begin.x + x);
    };
    if (std::bernoulli_distribution(0.5)(random)) {
      for (std::int64_t z = 0, i = 0; z < count.z; ++z)
        for (std::int64_t y = 0; y < count.y; ++y)
          for (std::int64_t x = 0; x < count.x; ++x, ++i)
            expected[at(x, y, z)] = box[static_cast<std::size_t>(i)] = next++;
      scratch.write(begin, count, box.data());
    } else {
      scratch.read(begin, count, box.data());
      std::int64_t mismatches = 0;
      for (std::int64_t z = 0, i = 0; z < count.z; ++z)
        for (std::int64_t y = 0; y < count.y; ++y)
          for (std::int64_t x = 0; x < count.x; ++x, ++i)
            mismatches += box[static_cast<std::size_t>(i)] != expected[at(x, y, z)];
      EXPECT_EQ(mismatches, 0) << "box at " << begin.x << "," << begin.y << "," << begin.z << " of "
                               << count.x << "x" << count.y << "x" << count.z;
    }
  }
  std::vector<float> whole(expected.size());
  scratch.read({0, 0, 0}, info.dims, whole.data());
  EXPECT_EQ(whole, expected);
}

}  // namespace
}  // namespace kinvis
