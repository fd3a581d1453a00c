// Choosing a reader by the input's name and the raw options, and overriding geometry.
#include "formats/open_volume.h"

#include <gtest/gtest.h>

#include <cstring>
#include <vector>

#include "base/error.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

using testing::ScratchDir;

std::string rawBytes(const std::vector<std::uint16_t>& values) {
  std::string bytes(values.size() * 2, '\0');
  std::memcpy(bytes.data(), values.data(), bytes.size());
  return bytes;
}

TEST(OpenVolume, RawNeedsDimsAndTypeAndTakesGeometryFromTheCommandLine) {
  ScratchDir dir("open-raw");
  const std::vector<std::uint16_t> values = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
  testing::writeFile(dir.file("v.raw"), rawBytes(values));
  VolumeRequest request;
  request.input = dir.file("v.raw");
  EXPECT_THROW(openVolume(request), InputError) << "a .raw name alone says nothing of its shape";
  request.raw.dims = Index3{3, 2, 2};
  EXPECT_THROW(openVolume(request), UsageError) << "--dims without --type";
  request.raw.type = ScalarType::kU16;
  request.spacing = Vec3d{0.5, 0.5, 2.0};
  request.origin = Vec3d{-1, 0, 1};
  const auto volume = openVolume(request);
  EXPECT_EQ(volume->info().dims, (Index3{3, 2, 2}));
  EXPECT_EQ(volume->info().spacing, (Vec3d{0.5, 0.5, 2.0}));
  EXPECT_EQ(volume->info().origin, (Vec3d{-1, 0, 1}));
  std::vector<float> voxels(12);
  volume->read({0, 0, 0}, {3, 2, 2}, voxels.data());
  for (std::size_t i = 0; i < voxels.size(); ++i) EXPECT_EQ(voxels[i], float(values[i]));
}

TEST(OpenVolume, UnknownFormatNamesTheFileAndTheFormatsKinvisReads) {
  ScratchDir dir("open-unknown");
  testing::writeFile(dir.file("volume.xyz"), "not a volume");
  VolumeRequest request;
  request.input = dir.file("volume.xyz");
  try {
    openVolume(request);
    FAIL() << "expected an InputError";
  } catch (const InputError& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find("volume.xyz"), std::string::npos) << message;
    EXPECT_NE(message.find("unknown volume format"), std::string::npos) << message;
    EXPECT_NE(message.find("NRRD"), std::string::npos) << message;
  }
}

TEST(OpenVolume, MissingFileAndHdf5WithoutDatasetAreClearErrors) {
  VolumeRequest request;
  request.input = "/nonexistent/volume.nrrd";
  EXPECT_THROW(openVolume(request), InputError);
  ScratchDir dir("open-h5");
  testing::writeFile(dir.file("data.h5"), "x");
  request.input = dir.file("data.h5");
  try {
    openVolume(request);
    FAIL() << "expected a UsageError";
  } catch (const UsageError& error) {
    EXPECT_NE(std::string(error.what()).find(":/path/to/dataset"), std::string::npos);
  }
}

TEST(OpenVolume, HeaderFormatsAreChosenByExtensionAndTheirGeometryCanBeOverridden) {
  const std::string skull = testing::cgalDataFile("images/skull_2.9.inr");
  if (skull.empty()) GTEST_SKIP() << "CGAL sample data (libcgal-demo) is not installed";
  VolumeRequest request;
  request.input = skull;
  const auto asIs = openVolume(request);
  EXPECT_EQ(asIs->info().dims, (Index3{64, 64, 64}));
  EXPECT_NEAR(asIs->info().spacing.z, 3.65079, 1e-5);
  request.spacing = Vec3d{1, 2, 3};
  const auto overridden = openVolume(request);
  EXPECT_EQ(overridden->info().spacing, (Vec3d{1, 2, 3}));
}

}  // namespace
}  // namespace kinvis
