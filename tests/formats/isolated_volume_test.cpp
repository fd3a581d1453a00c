#include "formats/isolated_volume.h"

#include <gtest/gtest.h>
#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#include <tbb/parallel_for.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <random>
#include <vector>

#include "base/error.h"
#include "formats/open_volume.h"
#include "formats/vdb_volume.h"
#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

const IsolationSubject kSubject{"TestLib", "/data/v.bin", "check it"};

MemoryVolume rampVolume(Index3 dims) {
  VolumeInfo info;
  info.dims = dims;
  info.type = ScalarType::kI16;
  info.spacing = {0.5, 1.5, 2.0};
  info.origin = {-1, 2, 3};
  info.description = "ramp";
  info.upAxis = "+z";
  std::vector<float> voxels(static_cast<std::size_t>(dims.volume()));
  for (std::size_t i = 0; i < voxels.size(); ++i) voxels[i] = static_cast<float>(i) * 0.5f - 7;
  return MemoryVolume(info, std::move(voxels));
}

// A source that does what a library does on a hostile file, at a given box.
class CrashingVolume final : public VolumeSource {
 public:
  explicit CrashingVolume(VolumeInfo info) : info_(std::move(info)) {}
  const VolumeInfo& info() const override { return info_; }
  void read(Index3 begin, Index3 count, float* out) override {
    if (begin.z == 3) std::raise(SIGSEGV);
    if (begin.z == 4) throw InputError("voxel (0, 0, 4) is NaN", info_.description);
    std::fill(out, out + count.volume(), 1.0f);
  }

 private:
  VolumeInfo info_;
};

TEST(IsolatedVolume, GivesTheChildsInfoAndTheSameVoxelsAsReadingHere) {
  const Index3 dims{13, 7, 5};
  const auto volume = openIsolatedVolume(
      kSubject, 0, [dims] { return std::make_unique<MemoryVolume>(rampVolume(dims)); });
  MemoryVolume here = rampVolume(dims);
  const VolumeInfo& info = volume->info();
  EXPECT_EQ(info.dims, dims);
  EXPECT_EQ(info.type, ScalarType::kI16);
  EXPECT_EQ(info.spacing, here.info().spacing);
  EXPECT_EQ(info.origin, here.info().origin);
  EXPECT_EQ(info.description, "ramp");
  EXPECT_EQ(info.upAxis, "+z");
  EXPECT_TRUE(volume->threadSafe());
  std::mt19937 random(5);
  for (int i = 0; i < 50; ++i) {
    Index3 begin, count;
    for (int axis = 0; axis < 3; ++axis) {
      const std::int64_t size = axis == 0 ? dims.x : axis == 1 ? dims.y : dims.z;
      const std::int64_t b = std::uniform_int_distribution<std::int64_t>(0, size - 1)(random);
      (axis == 0 ? begin.x : axis == 1 ? begin.y : begin.z) = b;
      (axis == 0   ? count.x
       : axis == 1 ? count.y
                   : count.z) = std::uniform_int_distribution<std::int64_t>(1, size - b)(random);
    }
    std::vector<float> isolated(static_cast<std::size_t>(count.volume()), -1.0f),
        direct(isolated.size(), -2.0f);
    volume->read(begin, count, isolated.data());
    here.read(begin, count, direct.data());
    ASSERT_EQ(isolated, direct);
  }
  // Threads take turns with the one child; each gets its own answer.
  const std::vector<float> expected = here.voxels();
  for (const std::vector<float>& got : testing::readAllVoxelsConcurrently(*volume, 4, 1))
    EXPECT_EQ(got, expected);
}

TEST(IsolatedVolume, AnErrorWhileOpeningOrReadingComesBackAsItWasThrown) {
  EXPECT_TRUE(testing::throwsInputError(
      [] {
        openIsolatedVolume(kSubject, 0, []() -> std::unique_ptr<VolumeSource> {
          throw InputError("not a grid file", "/data/v.bin", "give a .vdb");
        });
      },
      {"not a grid file", "/data/v.bin", "give a .vdb"}));
  VolumeInfo info = rampVolume({4, 4, 8}).info();
  const auto volume =
      openIsolatedVolume(kSubject, 0, [info] { return std::make_unique<CrashingVolume>(info); });
  std::vector<float> slice(16);
  EXPECT_TRUE(testing::throwsInputError(
      [&] {
        volume->read({0, 0, 4}, {4, 4, 1}, slice.data());
      },
      {"voxel (0, 0, 4) is NaN", "ramp"}));
  volume->read({0, 0, 5}, {4, 4, 1}, slice.data());  // an error leaves the child serving
  EXPECT_EQ(slice, std::vector<float>(16, 1.0f));
}

TEST(IsolatedVolume, ACrashWhileOpeningOrReadingIsAnInputErrorAndThisProcessGoesOn) {
  EXPECT_TRUE(testing::throwsInputError(
      [] {
        openIsolatedVolume(kSubject, 0, []() -> std::unique_ptr<VolumeSource> {
          std::raise(SIGSEGV);
          return nullptr;
        });
      },
      {"TestLib", "/data/v.bin", "damaged", "check it"}));
  VolumeInfo info = rampVolume({4, 4, 8}).info();
  const auto volume =
      openIsolatedVolume(kSubject, 0, [info] { return std::make_unique<CrashingVolume>(info); });
  std::vector<float> slice(16);
  volume->read({0, 0, 2}, {4, 4, 1}, slice.data());
  EXPECT_TRUE(testing::throwsInputError(
      [&] {
        volume->read({0, 0, 3}, {4, 4, 1}, slice.data());
      },
      {"TestLib", "/data/v.bin", "damaged"}));
  EXPECT_TRUE(testing::throwsInputError(
      [&] {
        volume->read({0, 0, 2}, {4, 4, 1}, slice.data());
      },
      {"TestLib", "damaged"}))
      << "a dead reader must not answer again";
}

// openVolume reads .vdb files through OpenVDB in a child forked after this process has run TBB
// work (the child has one thread and a copy of TBB's state): the voxels equal reading here.
TEST(IsolatedVolume, OpenVolumeReadsAVdbInAChildExactlyAsHere) {
  openvdb::initialize();
  std::vector<double> sums(1000);
  tbb::parallel_for(0, 1000, [&](int i) { sums[static_cast<std::size_t>(i)] = i * 0.5; });
  testing::ScratchDir dir("isolated-vdb");
  auto grid = openvdb::FloatGrid::create(0.0f);
  grid->setName("density");
  auto accessor = grid->getAccessor();
  for (openvdb::Coord c : openvdb::CoordBBox({0, 0, 0}, {40, 30, 20}))
    accessor.setValue(c, static_cast<float>(c.x() * 3 + c.y() * 5 - c.z() * 7) + 0.125f);
  const std::string path = dir.file("grid.vdb");
  openvdb::io::File(path).write({grid});

  VolumeRequest request;
  request.input = path;
  const auto isolated = openVolume(request);
  const auto here = openVdbVolume(path, "");
  EXPECT_EQ(isolated->info().dims, here->info().dims);
  EXPECT_EQ(isolated->info().description, here->info().description);
  EXPECT_EQ(testing::readAllVoxels(*isolated), testing::readAllVoxels(*here));
}

}  // namespace
}  // namespace kinvis
