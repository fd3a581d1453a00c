#include "formats/hdf5_volume.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <cstdint>
#include <limits>
#include <vector>

#include "base/error.h"
#include "formats/hdf5_lock.h"
#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

::testing::AssertionResult contains(const std::string& text, const std::string& part) {
  if (text.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "\"" << text << "\" lacks \"" << part << "\"";
}

// A value that differs at every voxel, so a read from the wrong place cannot pass.
double valueAt(std::int64_t x, std::int64_t y, std::int64_t z) {
  return static_cast<double>(x + 10 * y + 100 * z);
}

struct Attribute {
  std::string name;
  std::vector<double> values;
};

// Writes a (z, y, x) dataset with file type `fileType`, creating any groups on the way.
// `chunkFilter`, when non-zero, adds that (mandatory) filter to a chunked layout.
void writeDataset(const std::string& path, const std::string& name, hid_t fileType,
                  std::vector<hsize_t> dims, const std::vector<double>& values,
                  const std::vector<Attribute>& attributes = {}, H5Z_filter_t chunkFilter = 0) {
  Hdf5Lock lock(hdf5Mutex());
  const hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  const hid_t links = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(links, 1);
  const hid_t creation = H5Pcreate(H5P_DATASET_CREATE);
  if (chunkFilter != 0) {
    H5Pset_chunk(creation, static_cast<int>(dims.size()), dims.data());
    ASSERT_GE(H5Pset_filter(creation, chunkFilter, 0, 0, nullptr), 0);
  }
  const hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
  const hid_t dataset =
      H5Dcreate2(file, name.c_str(), fileType, space, links, creation, H5P_DEFAULT);
  ASSERT_GE(dataset, 0);
  ASSERT_GE(H5Dwrite(dataset, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()), 0);
  for (const Attribute& attribute : attributes) {
    const hsize_t count = attribute.values.size();
    const hid_t attributeSpace = H5Screate_simple(1, &count, nullptr);
    const hid_t id = H5Acreate2(dataset, attribute.name.c_str(), H5T_IEEE_F64LE, attributeSpace,
                                H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(id, H5T_NATIVE_DOUBLE, attribute.values.data());
    H5Aclose(id);
    H5Sclose(attributeSpace);
  }
  H5Dclose(dataset);
  H5Sclose(space);
  H5Pclose(creation);
  H5Pclose(links);
  H5Fclose(file);
}

// Values of a dims.x x dims.y x dims.z volume, x fastest.
std::vector<double> volumeValues(Index3 dims) {
  std::vector<double> values;
  for (std::int64_t z = 0; z < dims.z; ++z)
    for (std::int64_t y = 0; y < dims.y; ++y)
      for (std::int64_t x = 0; x < dims.x; ++x) values.push_back(valueAt(x, y, z));
  return values;
}

std::vector<hsize_t> zyx(Index3 dims) {
  return {static_cast<hsize_t>(dims.z), static_cast<hsize_t>(dims.y), static_cast<hsize_t>(dims.x)};
}

class Hdf5Volume : public ::testing::Test {
 protected:
  testing::ScratchDir dir_{"hdf5-volume"};
  std::string path_ = dir_.file("volume.h5");
};

TEST_F(Hdf5Volume, RoundTripsInfoAndEveryVoxelOfASubBox) {
  const Index3 dims{7, 5, 4};
  writeDataset(path_, "/scan/raw/volume", H5T_IEEE_F32BE, zyx(dims), volumeValues(dims),
               {{"spacing", {0.5, 0.25, 2.0}}, {"origin", {-1.0, 2.0, 30.0}}});
  const auto volume = openHdf5Volume(path_, "/scan/raw/volume");
  const VolumeInfo& info = volume->info();
  EXPECT_EQ(info.dims, dims);
  EXPECT_EQ(info.type, ScalarType::kF32);
  EXPECT_EQ(info.spacing, (Vec3d{0.5, 0.25, 2.0}));
  EXPECT_EQ(info.origin, (Vec3d{-1.0, 2.0, 30.0}));
  EXPECT_EQ(info.description, path_ + ":/scan/raw/volume");
  EXPECT_TRUE(volume->threadSafe());

  const Index3 begin{2, 1, 1}, count{4, 3, 2};
  std::vector<float> voxels(static_cast<std::size_t>(count.volume()), -1.0f);
  volume->read(begin, count, voxels.data());
  std::size_t i = 0;
  for (std::int64_t z = 0; z < count.z; ++z)
    for (std::int64_t y = 0; y < count.y; ++y)
      for (std::int64_t x = 0; x < count.x; ++x, ++i)
        ASSERT_EQ(voxels[i], valueAt(begin.x + x, begin.y + y, begin.z + z))
            << "at (" << begin.x + x << ", " << begin.y + y << ", " << begin.z + z << ")";
}

struct TypeCase {
  const char* name;
  hid_t fileType;
  ScalarType expected;
};
void PrintTo(const TypeCase& c, std::ostream* out) {
  *out << c.name;
}

class Hdf5VolumeTypes : public ::testing::TestWithParam<TypeCase> {};

TEST_P(Hdf5VolumeTypes, MapToScalarTypeAndReadAsFloat) {
  testing::ScratchDir dir("hdf5-types");
  const std::string path = dir.file("typed.h5");
  const Index3 dims{3, 2, 2};  // values up to 111 fit every type
  writeDataset(path, "data", GetParam().fileType, zyx(dims), volumeValues(dims));
  const auto volume = openHdf5Volume(path, "/data");
  EXPECT_EQ(volume->info().type, GetParam().expected);
  EXPECT_EQ(volume->info().spacing, (Vec3d{1.0, 1.0, 1.0}));
  std::vector<float> voxels(12);
  volume->read({0, 0, 0}, dims, voxels.data());
  const std::vector<double> expected = volumeValues(dims);
  for (std::size_t i = 0; i < voxels.size(); ++i) EXPECT_EQ(voxels[i], expected[i]);
}

INSTANTIATE_TEST_SUITE_P(Cases, Hdf5VolumeTypes,
                         ::testing::Values(TypeCase{"U8", H5T_STD_U8LE, ScalarType::kU8},
                                           TypeCase{"I8", H5T_STD_I8LE, ScalarType::kI8},
                                           TypeCase{"U16", H5T_STD_U16BE, ScalarType::kU16},
                                           TypeCase{"I16", H5T_STD_I16LE, ScalarType::kI16},
                                           TypeCase{"U32", H5T_STD_U32LE, ScalarType::kU32},
                                           TypeCase{"I32", H5T_STD_I32BE, ScalarType::kI32},
                                           TypeCase{"F32", H5T_IEEE_F32LE, ScalarType::kF32},
                                           TypeCase{"F64", H5T_IEEE_F64BE, ScalarType::kF64}),
                         [](const auto& testCase) { return std::string(testCase.param.name); });

TEST_F(Hdf5Volume, ElementSizeIsReadInZyxOrder) {
  const Index3 dims{2, 3, 4};
  writeDataset(path_, "stack", H5T_STD_U16LE, zyx(dims), volumeValues(dims),
               {{"element_size_um", {2.0, 0.3, 0.1}}});
  EXPECT_EQ(openHdf5Volume(path_, "/stack")->info().spacing, (Vec3d{0.1, 0.3, 2.0}));
}

TEST_F(Hdf5Volume, SpacingWinsOverElementSize) {
  const Index3 dims{2, 3, 4};
  writeDataset(path_, "stack", H5T_STD_U16LE, zyx(dims), volumeValues(dims),
               {{"element_size_um", {2.0, 0.3, 0.1}}, {"spacing", {1.0, 2.0, 3.0}}});
  EXPECT_EQ(openHdf5Volume(path_, "/stack")->info().spacing, (Vec3d{1.0, 2.0, 3.0}));
}

TEST_F(Hdf5Volume, ConcurrentReadsAgree) {
  const Index3 dims{16, 8, 8};
  writeDataset(path_, "v", H5T_IEEE_F32LE, zyx(dims), volumeValues(dims));
  const auto volume = openHdf5Volume(path_, "/v");
  const std::vector<float> reference = testing::readAllVoxels(*volume);
  for (const auto& result :
       testing::readAllVoxelsConcurrently(*volume, /*threadCount=*/4, /*repeats=*/20))
    EXPECT_EQ(result, reference);
}

struct SpecCase {
  std::string spec;
  bool ok;
  std::string file, dataset;
};
void PrintTo(const SpecCase& c, std::ostream* out) {
  *out << '"' << c.spec << '"';
}

class Hdf5VolumeSpec : public ::testing::TestWithParam<SpecCase> {};

TEST_P(Hdf5VolumeSpec, SplitsAtTheLastColonBeforeASlash) {
  std::string file = "unchanged", dataset = "unchanged";
  EXPECT_EQ(splitHdf5Spec(GetParam().spec, file, dataset), GetParam().ok) << GetParam().spec;
  EXPECT_EQ(file, GetParam().ok ? GetParam().file : "unchanged");
  EXPECT_EQ(dataset, GetParam().ok ? GetParam().dataset : "unchanged");
}

INSTANTIATE_TEST_SUITE_P(
    Cases, Hdf5VolumeSpec,
    ::testing::Values(SpecCase{"scan.h5:/volume", true, "scan.h5", "/volume"},
                      SpecCase{"data/a:b.h5:/g/d", true, "data/a:b.h5", "/g/d"},
                      SpecCase{"host:/x/scan.h5:/g/d", true, "host:/x/scan.h5", "/g/d"},
                      SpecCase{"scan.h5", false, "", ""}, SpecCase{"scan.h5:volume", false, "", ""},
                      SpecCase{":/volume", false, "", ""}, SpecCase{"scan.h5:/", false, "", ""}));

void expectOpenError(const std::string& path, const std::string& dataset,
                     const std::vector<std::string>& parts) {
  try {
    openHdf5Volume(path, dataset);
    FAIL() << "opened " << path << ":" << dataset;
  } catch (const InputError& e) {
    EXPECT_TRUE(contains(e.what(), path));
    for (const auto& part : parts) EXPECT_TRUE(contains(e.what(), part));
  }
}

TEST_F(Hdf5Volume, MissingFileIsRejected) {
  expectOpenError(path_, "/v", {"cannot open HDF5 dataset /v", "no such file"});
}

TEST_F(Hdf5Volume, NonHdf5FileIsRejected) {
  testing::writeFile(path_, "plain text, not HDF5");
  expectOpenError(path_, "/v", {"cannot open HDF5 dataset /v", "signature"});
}

TEST_F(Hdf5Volume, MissingDatasetIsRejected) {
  const Index3 dims{2, 2, 2};
  writeDataset(path_, "present", H5T_IEEE_F32LE, zyx(dims), volumeValues(dims));
  expectOpenError(path_, "/absent", {"cannot open HDF5 dataset /absent", "h5ls"});
}

TEST_F(Hdf5Volume, TwoDimensionalDatasetIsRejected) {
  writeDataset(path_, "image", H5T_IEEE_F32LE, {3, 4}, std::vector<double>(12, 1.0));
  expectOpenError(path_, "/image", {"cannot open HDF5 dataset /image", "2 dimensions, not 3"});
}

TEST_F(Hdf5Volume, SixtyFourBitIntegersAreRejected) {
  const Index3 dims{2, 2, 2};
  writeDataset(path_, "labels", H5T_STD_I64LE, zyx(dims), volumeValues(dims));
  expectOpenError(path_, "/labels", {"cannot open HDF5 dataset /labels", "64-bit integers"});
}

TEST_F(Hdf5Volume, SpacingOfTwoValuesIsRejected) {
  const Index3 dims{2, 2, 2};
  writeDataset(path_, "v", H5T_IEEE_F32LE, zyx(dims), volumeValues(dims),
               {{"spacing", {1.0, 2.0}}});
  expectOpenError(path_, "/v", {"attribute \"spacing\" holds 2 values, not 3"});
}

TEST_F(Hdf5Volume, NonPositiveSpacingIsRejected) {
  const Index3 dims{2, 2, 2};
  writeDataset(path_, "v", H5T_IEEE_F32LE, zyx(dims), volumeValues(dims),
               {{"spacing", {1.0, 0.0, 1.0}}});
  expectOpenError(path_, "/v", {"spacing along y must be positive"});
}

TEST_F(Hdf5Volume, NanOriginIsRejected) {
  const Index3 dims{2, 2, 2};
  writeDataset(path_, "v", H5T_IEEE_F32LE, zyx(dims), volumeValues(dims),
               {{"origin", {0.0, std::numeric_limits<double>::quiet_NaN(), 0.0}}});
  expectOpenError(path_, "/v", {"attribute \"origin\" holds NaN or infinity"});
}

// A chunk filter that copies its input: registered only while the file is written, so the
// reader sees a dataset that needs a filter it does not have (like a Blosc-compressed file).
size_t identityFilter(unsigned, size_t, const unsigned[], size_t bytes, size_t*, void**) {
  return bytes;
}

TEST_F(Hdf5Volume, UnavailableFilterIsRejectedAtOpen) {
  constexpr H5Z_filter_t kFilter = 32123;
  const H5Z_class2_t filterClass = {H5Z_CLASS_T_VERS,       kFilter, 1,       1,
                                    "kinvis-test-identity", nullptr, nullptr, identityFilter};
  {
    Hdf5Lock lock(hdf5Mutex());
    ASSERT_GE(H5Zregister(&filterClass), 0);
  }
  const Index3 dims{4, 4, 4};
  writeDataset(path_, "packed", H5T_IEEE_F32LE, zyx(dims), volumeValues(dims), {}, kFilter);
  {
    Hdf5Lock lock(hdf5Mutex());
    ASSERT_GE(H5Zunregister(kFilter), 0);
  }
  expectOpenError(path_, "/packed", {"filter 32123", "kinvis-test-identity", "h5repack"});
}

TEST_F(Hdf5Volume, NanVoxelIsRejectedOnRead) {
  const Index3 dims{4, 3, 2};
  std::vector<double> values = volumeValues(dims);
  values[(1 * 3 + 2) * 4 + 3] = std::numeric_limits<double>::quiet_NaN();  // voxel (3, 2, 1)
  writeDataset(path_, "v", H5T_IEEE_F64LE, zyx(dims), values);
  const auto volume = openHdf5Volume(path_, "/v");
  std::vector<float> voxels(static_cast<std::size_t>(dims.volume()));
  EXPECT_NO_THROW(volume->read({0, 0, 0}, {4, 3, 1}, voxels.data()));
  try {
    volume->read({1, 1, 1}, {3, 2, 1}, voxels.data());
    FAIL() << "read a NaN voxel";
  } catch (const InputError& e) {
    EXPECT_TRUE(contains(e.what(), path_ + ":/v"));
    EXPECT_TRUE(contains(e.what(), "NaN voxel at (3, 2, 1)"));
  }
}

// Issue 13: data never written reads as the fill value, so a 2 KB file could declare a
// 100000^3 dataset and preprocessing would scan all of it. Writes a dataset of `dims` (z, y, x)
// and, when `chunk` is given, writes only the chunk at the origin.
void writeUnwrittenDataset(const std::string& path, std::vector<hsize_t> dims,
                           std::vector<hsize_t> chunk, bool writeFirstChunk) {
  Hdf5Lock lock(hdf5Mutex());
  const hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  const hid_t creation = H5Pcreate(H5P_DATASET_CREATE);
  if (!chunk.empty()) H5Pset_chunk(creation, 3, chunk.data());
  const hid_t space = H5Screate_simple(3, dims.data(), nullptr);
  const hid_t dataset =
      H5Dcreate2(file, "v", H5T_STD_U8LE, space, H5P_DEFAULT, creation, H5P_DEFAULT);
  ASSERT_GE(dataset, 0);
  if (writeFirstChunk) {
    const hsize_t start[3] = {0, 0, 0};
    H5Sselect_hyperslab(space, H5S_SELECT_SET, start, nullptr, chunk.data(), nullptr);
    const hid_t memory = H5Screate_simple(3, chunk.data(), nullptr);
    const std::vector<std::uint8_t> ones(chunk[0] * chunk[1] * chunk[2], 1);
    EXPECT_GE(H5Dwrite(dataset, H5T_NATIVE_UINT8, memory, space, H5P_DEFAULT, ones.data()), 0);
    H5Sclose(memory);
  }
  H5Dclose(dataset);
  H5Sclose(space);
  H5Pclose(creation);
  H5Fclose(file);
}

TEST_F(Hdf5Volume, ADatasetWhoseDataWasNeverWrittenIsRejected) {
  writeUnwrittenDataset(path_, {100000, 100000, 100000}, {64, 64, 64}, false);
  expectOpenError(path_, "/v",
                  {"declares 909.49 TiB of voxels but only 0 of its 3818360547 "
                   "chunks (0 %) were ever written"});
  writeUnwrittenDataset(path_, {16, 16, 16}, {}, false);  // contiguous
  expectOpenError(path_, "/v", {"declares 4.00 KiB of voxels but none were ever written"});
  writeUnwrittenDataset(path_, {1024, 1024, 1024}, {64, 64, 64}, true);
  expectOpenError(path_, "/v", {"only 1 of its 4096 chunks (0.0244 %) were ever written"});
}

// A sparse dataset of a reasonable size, or one with enough of it written, still opens: the
// fill value is real data there.
TEST_F(Hdf5Volume, APartlyWrittenDatasetOpens) {
  writeUnwrittenDataset(path_, {64, 64, 64}, {16, 16, 16}, true);
  {
    const auto small = openHdf5Volume(path_, "/v");
    std::vector<float> voxels(64 * 64 * 64);
    small->read({0, 0, 0}, {64, 64, 64}, voxels.data());
    EXPECT_EQ(voxels[0], 1.0f);
    EXPECT_EQ(voxels.back(), 0.0f);
  }
  writeUnwrittenDataset(path_, {1024, 1024, 1024}, {512, 512, 512}, true);  // 1 of 8 chunks
  EXPECT_NO_THROW(openHdf5Volume(path_, "/v"));
}

}  // namespace
}  // namespace kinvis
