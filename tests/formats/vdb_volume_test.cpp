#include "formats/vdb_volume.h"

#include <gtest/gtest.h>
#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>

#include <cmath>
#include <limits>
#include <vector>

#include "base/error.h"
#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

::testing::AssertionResult contains(const std::string& text, const std::string& part) {
  if (text.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "\"" << text << "\" lacks \"" << part << "\"";
}

// A value that differs at every voxel, so a read from the wrong place cannot pass.
float valueAt(const openvdb::Coord& c) {
  return static_cast<float>(c.x() + 10 * c.y() + 100 * c.z()) + 0.25f;
}

const openvdb::Coord kMin(-3, 2, 5), kMax(4, 6, 9);  // an 8 x 5 x 5 active box
const openvdb::Coord kBackgroundVoxel(0, 4, 7);      // inactive, holding the background
const openvdb::Coord kInsideVoxel(1, 4, 7);          // inactive, holding -background

template <typename GridT>
typename GridT::Ptr makeBoxGrid(const std::string& name) {
  auto grid = GridT::create(/*background=*/7);
  grid->setName(name);
  auto transform = openvdb::math::Transform::createLinearTransform(1.0);
  transform->preScale(openvdb::Vec3d(0.5, 0.25, 2.0));
  transform->postTranslate(openvdb::Vec3d(10.0, -1.0, 3.0));
  grid->setTransform(transform);
  auto accessor = grid->getAccessor();
  for (openvdb::Coord c : openvdb::CoordBBox(kMin, kMax)) accessor.setValue(c, valueAt(c));
  accessor.setValueOff(kBackgroundVoxel, 7);
  accessor.setValueOff(kInsideVoxel, -7);
  return grid;
}

std::string writeGrids(const testing::ScratchDir& dir, const openvdb::GridPtrVec& grids) {
  const std::string path = dir.file("grids.vdb");
  openvdb::io::File(path).write(grids);
  return path;
}

class VdbVolume : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { openvdb::initialize(); }
  testing::ScratchDir dir_{"vdb-volume"};
};

TEST_F(VdbVolume, RoundTripsInfoAndEveryVoxelOfASubBox) {
  const std::string path = writeGrids(dir_, {makeBoxGrid<openvdb::FloatGrid>("density")});
  const auto volume = openVdbVolume(path, "density");
  const VolumeInfo& info = volume->info();
  EXPECT_EQ(info.dims, (Index3{8, 5, 5}));
  EXPECT_EQ(info.type, ScalarType::kF32);
  EXPECT_EQ(info.spacing, (Vec3d{0.5, 0.25, 2.0}));
  // World position of the bounding box's minimum voxel (-3, 2, 5).
  EXPECT_EQ(info.origin, (Vec3d{10.0 - 1.5, -1.0 + 0.5, 3.0 + 10.0}));
  EXPECT_TRUE(contains(info.description, path));
  EXPECT_TRUE(contains(info.description, "density"));
  EXPECT_TRUE(volume->threadSafe());

  const Index3 begin{1, 1, 1}, count{5, 3, 4};
  std::vector<float> voxels(static_cast<std::size_t>(count.volume()));
  volume->read(begin, count, voxels.data());
  std::size_t i = 0;
  for (int z = 0; z < count.z; ++z)
    for (int y = 0; y < count.y; ++y)
      for (int x = 0; x < count.x; ++x, ++i) {
        const openvdb::Coord c =
            kMin + openvdb::Coord(static_cast<int>(begin.x) + x, static_cast<int>(begin.y) + y,
                                  static_cast<int>(begin.z) + z);
        const float expected = c == kBackgroundVoxel ? 7.0f
                               : c == kInsideVoxel   ? -7.0f
                                                     : valueAt(c);
        ASSERT_EQ(voxels[i], expected) << "at VDB voxel " << c;
      }
}

TEST_F(VdbVolume, DoubleGridReportsF64) {
  const std::string path = writeGrids(dir_, {makeBoxGrid<openvdb::DoubleGrid>("sdf")});
  const auto volume = openVdbVolume(path, "");
  EXPECT_EQ(volume->info().type, ScalarType::kF64);
  EXPECT_EQ(volume->info().dims, (Index3{8, 5, 5}));
  float corner = 0;
  volume->read({7, 4, 4}, {1, 1, 1}, &corner);
  EXPECT_EQ(corner, valueAt(kMax));
}

TEST_F(VdbVolume, EmptyNamePicksTheFirstScalarGridInNameOrder) {
  auto attenuation = openvdb::Vec3SGrid::create();  // first by name, but not scalar
  attenuation->setName("attenuation");
  attenuation->tree().setValue(openvdb::Coord(0, 0, 0), openvdb::Vec3s(1, 2, 3));
  auto temperature = makeBoxGrid<openvdb::FloatGrid>("temperature");
  auto density = makeBoxGrid<openvdb::FloatGrid>("density");
  const std::string path = writeGrids(dir_, {temperature, attenuation, density});
  EXPECT_TRUE(contains(openVdbVolume(path, "")->info().description, ":density"));
  EXPECT_TRUE(contains(openVdbVolume(path, "temperature")->info().description, ":temperature"));
}

TEST_F(VdbVolume, ConcurrentReadsAgree) {
  const std::string path = writeGrids(dir_, {makeBoxGrid<openvdb::FloatGrid>("density")});
  const auto volume = openVdbVolume(path, "");
  const std::vector<float> reference = testing::readAllVoxels(*volume);
  for (const auto& result :
       testing::readAllVoxelsConcurrently(*volume, /*threadCount=*/4, /*repeats=*/20))
    EXPECT_EQ(result, reference);
}

void expectInputError(const std::string& path, const std::string& grid,
                      const std::vector<std::string>& parts) {
  try {
    openVdbVolume(path, grid);
    FAIL() << "opened " << path << " grid \"" << grid << "\"";
  } catch (const InputError& e) {
    EXPECT_TRUE(contains(e.what(), path));
    for (const auto& part : parts) EXPECT_TRUE(contains(e.what(), part));
  }
}

TEST_F(VdbVolume, MissingGridNameListsTheGrids) {
  auto velocity = openvdb::Vec3SGrid::create();
  velocity->setName("velocity");
  const std::string path = writeGrids(dir_, {makeBoxGrid<openvdb::FloatGrid>("density"), velocity});
  expectInputError(path, "dens",
                   {"no grid named \"dens\"", "\"density\" (float)", "\"velocity\" (vec3s)"});
}

TEST_F(VdbVolume, VectorGridIsRejectedByName) {
  auto velocity = openvdb::Vec3SGrid::create();
  velocity->setName("velocity");
  velocity->tree().setValue(openvdb::Coord(0, 0, 0), openvdb::Vec3s(1, 2, 3));
  const std::string path = writeGrids(dir_, {velocity, makeBoxGrid<openvdb::FloatGrid>("density")});
  expectInputError(path, "velocity", {"grid \"velocity\" holds vec3s values", "\"density\""});
}

TEST_F(VdbVolume, FileWithoutScalarGridIsRejected) {
  auto flags = openvdb::Int32Grid::create();
  flags->setName("labels");
  flags->tree().setValue(openvdb::Coord(0, 0, 0), 3);
  const std::string path = writeGrids(dir_, {flags});
  expectInputError(path, "", {"no scalar (float or double) grid", "\"labels\" (int32)"});
}

TEST_F(VdbVolume, EmptyGridIsRejected) {
  auto empty = openvdb::FloatGrid::create();
  empty->setName("nothing");
  const std::string path = writeGrids(dir_, {empty});
  expectInputError(path, "nothing", {"no active voxels"});
}

TEST_F(VdbVolume, RotatedTransformIsRejected) {
  auto grid = makeBoxGrid<openvdb::FloatGrid>("density");
  grid->transform().postRotate(0.3, openvdb::math::Z_AXIS);
  const std::string path = writeGrids(dir_, {grid});
  expectInputError(path, "", {"rotates or shears"});
}

TEST_F(VdbVolume, MirroredTransformIsRejected) {
  auto grid = makeBoxGrid<openvdb::FloatGrid>("density");
  grid->transform().preScale(openvdb::Vec3d(1.0, -1.0, 1.0));
  const std::string path = writeGrids(dir_, {grid});
  expectInputError(path, "", {"non-positive scale along y"});
}

TEST_F(VdbVolume, NonVdbFileIsRejected) {
  const std::string path = dir_.file("fake.vdb");
  testing::writeFile(path, "this is not an OpenVDB file, just text");
  expectInputError(path, "", {"cannot read the OpenVDB file"});
}

TEST_F(VdbVolume, MissingFileIsRejected) {
  expectInputError(dir_.file("absent.vdb"), "", {"no such file"});
}

TEST_F(VdbVolume, NanVoxelIsRejectedOnRead) {
  auto grid = makeBoxGrid<openvdb::FloatGrid>("density");
  grid->tree().setValue(kMin + openvdb::Coord(2, 3, 4), std::numeric_limits<float>::quiet_NaN());
  const std::string path = writeGrids(dir_, {grid});
  const auto volume = openVdbVolume(path, "");
  std::vector<float> voxels(static_cast<std::size_t>(volume->info().dims.volume()));
  float one = 0;
  EXPECT_NO_THROW(volume->read({0, 0, 0}, {1, 1, 1}, &one));
  try {
    volume->read({0, 0, 0}, volume->info().dims, voxels.data());
    FAIL() << "read a NaN voxel";
  } catch (const InputError& e) {
    EXPECT_TRUE(contains(e.what(), path));
    EXPECT_TRUE(contains(e.what(), "NaN voxel at (2, 3, 4)"));
  }
}

}  // namespace
}  // namespace kinvis
