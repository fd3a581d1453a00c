#include "formats/nifti.h"

#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <numbers>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "base/error.h"
#include "formats/volume.h"
#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

using testing::encodeVoxels;
using testing::gzipBytes;
using testing::MalformedFileCase;
using testing::NameOfCase;
using testing::NiftiFields;
using testing::niftiHeader;
using testing::randomBytes;
using testing::readAllVoxels;
using testing::sampleValues;
using testing::ScratchDir;
using testing::scratchName;
using testing::throwsInputError;
using testing::voxelsEqual;
using testing::writeFile;

constexpr Index3 kDims{3, 4, 5};  // not a cube, so a swapped axis shows

struct TypeCode {
  ScalarType type;
  int datatype, bitpix;
};
constexpr TypeCode kTypes[] = {
    {ScalarType::kU8, 2, 8},    {ScalarType::kI8, 256, 8},   {ScalarType::kU16, 512, 16},
    {ScalarType::kI16, 4, 16},  {ScalarType::kU32, 768, 32}, {ScalarType::kI32, 8, 32},
    {ScalarType::kF32, 16, 32}, {ScalarType::kF64, 64, 64},
};

NiftiFields fieldsFor(ScalarType type) {
  NiftiFields f;
  for (const TypeCode& code : kTypes)
    if (code.type == type) {
      f.datatype = code.datatype;
      f.bitpix = code.bitpix;
    }
  return f;
}

// Writes `f` with `voxels` after it as `name` (a .nii, .nii.gz or .hdr whose .img is beside
// it) and returns the path to open.
std::string writeNifti(const ScratchDir& scratch, const std::string& name, const NiftiFields& f,
                       const std::string& voxels) {
  const std::string path = scratch.file(name);
  if (f.pair) {
    writeFile(path, niftiHeader(f));
    writeFile(path.substr(0, path.size() - 4) + ".img", voxels);
  } else if (name.ends_with(".gz")) {
    writeFile(path, gzipBytes(niftiHeader(f) + voxels));
  } else {
    writeFile(path, niftiHeader(f) + voxels);
  }
  return path;
}

// ---------------------------------------------------------------------------------------------
// Round trips: every type, both byte orders, both versions, single files, gzip and pairs.

struct RoundTripCase {
  const char* name;
  ScalarType type;
  Endian endian;
  int version;
  const char* file;  // volume.nii, volume.nii.gz or volume.hdr (a pair)
};
void PrintTo(const RoundTripCase& c, std::ostream* out) {
  *out << c.name;
}

const RoundTripCase kRoundTrips[] = {
    {"u8_le_nii", ScalarType::kU8, Endian::kLittle, 1, "volume.nii"},
    {"i8_be_nii_gz", ScalarType::kI8, Endian::kBig, 1, "volume.nii.gz"},
    {"u16_be_pair", ScalarType::kU16, Endian::kBig, 1, "volume.hdr"},
    {"i16_le_nii", ScalarType::kI16, Endian::kLittle, 1, "volume.nii"},
    {"i16_be_nii", ScalarType::kI16, Endian::kBig, 1, "volume.nii"},
    {"u32_le_nii_gz", ScalarType::kU32, Endian::kLittle, 1, "volume.nii.gz"},
    {"i32_be_nii", ScalarType::kI32, Endian::kBig, 1, "volume.nii"},
    {"f32_le_pair", ScalarType::kF32, Endian::kLittle, 1, "volume.hdr"},
    {"f32_be_nii_gz", ScalarType::kF32, Endian::kBig, 1, "volume.nii.gz"},
    {"f64_le_nii", ScalarType::kF64, Endian::kLittle, 1, "volume.nii"},
    {"v2_u8_be_nii", ScalarType::kU8, Endian::kBig, 2, "volume.nii"},
    {"v2_i16_le_nii_gz", ScalarType::kI16, Endian::kLittle, 2, "volume.nii.gz"},
    {"v2_f32_le_pair", ScalarType::kF32, Endian::kLittle, 2, "volume.hdr"},
    {"v2_f64_be_nii", ScalarType::kF64, Endian::kBig, 2, "volume.nii"},
};

class NiftiRoundTrip : public ::testing::TestWithParam<RoundTripCase> {};

TEST_P(NiftiRoundTrip, ReadsEveryVoxel) {
  const RoundTripCase& c = GetParam();
  ScratchDir scratch(scratchName("nifti"));
  const std::vector<double> values = sampleValues(c.type, kDims.volume());
  NiftiFields f = fieldsFor(c.type);
  f.version = c.version;
  f.endian = c.endian;
  f.pair = std::string(c.file).ends_with(".hdr");
  f.pixdim = {1, 0.5, 1.25, 2, 0, 0, 0, 0};  // no affine: method 1, the voxel sizes alone
  const std::string path = writeNifti(scratch, c.file, f, encodeVoxels(values, c.type, c.endian));

  const NiftiHeader header = readNiftiHeader(path);
  EXPECT_EQ(header.version, c.version);
  EXPECT_EQ(header.endian, c.endian);
  EXPECT_EQ(header.type, c.type);
  EXPECT_EQ(header.dims, kDims);
  EXPECT_EQ(header.volumes, 1);
  EXPECT_EQ(header.gzip, std::string(c.file).ends_with(".gz"));
  EXPECT_EQ(header.affine, NiftiHeader::Affine::kNone);

  const auto volume = openNiftiVolume(path, std::nullopt, scratch.path().string());
  EXPECT_EQ(volume->info().dims, kDims);
  EXPECT_EQ(volume->info().type, c.type);
  EXPECT_EQ(volume->info().spacing, (Vec3d{0.5, 1.25, 2.0}));
  EXPECT_EQ(volume->info().origin, (Vec3d{0, 0, 0}));
  EXPECT_EQ(volume->info().upAxis, "");
  ASSERT_EQ(volume->info().notes.size(), 1u);
  EXPECT_NE(volume->info().notes[0].find("has no orientation"), std::string::npos);
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

INSTANTIATE_TEST_SUITE_P(Nifti, NiftiRoundTrip, ::testing::ValuesIn(kRoundTrips), NameOfCase());

// ---------------------------------------------------------------------------------------------
// Orientation: every voxel lands where the file's affine puts it in the world.

// Checks that each voxel of the file (values[i + nx (j + ny k)]) is read at the index of the
// oriented volume whose world position (origin + spacing · index) is the affine's for it.
void expectEachVoxelWhereTheAffinePutsIt(VolumeSource& volume, const std::vector<double>& values,
                                         const std::array<Vec3d, 3>& columns, Vec3d offset) {
  const VolumeInfo& info = volume.info();
  const std::vector<float> got = readAllVoxels(volume);
  std::vector<bool> seen(got.size(), false);
  for (std::int64_t k = 0; k < kDims.z; ++k)
    for (std::int64_t j = 0; j < kDims.y; ++j)
      for (std::int64_t i = 0; i < kDims.x; ++i) {
        const Vec3d world = offset + columns[0] * static_cast<double>(i) +
                            columns[1] * static_cast<double>(j) +
                            columns[2] * static_cast<double>(k);
        Index3 at;
        for (int w = 0; w < 3; ++w) {
          const double index = (world[w] - info.origin[w]) / info.spacing[w];
          at[w] = std::llround(index);
          ASSERT_NEAR(index, static_cast<double>(at[w]), 1e-4)
              << "voxel " << i << " " << j << " " << k;
          ASSERT_GE(at[w], 0);
          ASSERT_LT(at[w], info.dims[w]);
        }
        const auto n = static_cast<std::size_t>((at.z * info.dims.y + at.y) * info.dims.x + at.x);
        EXPECT_FALSE(seen[n]);
        seen[n] = true;
        EXPECT_EQ(got[n], static_cast<float>(
                              values[static_cast<std::size_t>(i + kDims.x * (j + kDims.y * k))]))
            << "file voxel " << i << " " << j << " " << k;
      }
}

TEST(NiftiOrientation, AnSformThatFlipsAndPermutesTheAxesIsReadIntoRasOrder) {
  ScratchDir scratch(scratchName("nifti"));
  const std::vector<double> values = sampleValues(ScalarType::kI16, kDims.volume());
  NiftiFields f = fieldsFor(ScalarType::kI16);
  f.sformCode = 2;
  f.qformCode = 1;  // ignored: the sform comes first
  f.quatern = {0.5, 0.5, 0.5, 100, 100, 100};
  // i runs towards posterior (-y), j towards superior, k towards left (-x): "PSL".
  f.srow = {{{0, 0, -3, 10}, {-0.5, 0, 0, 20}, {0, 2, 0, -30}}};
  const std::string path =
      writeNifti(scratch, "psl.nii", f, encodeVoxels(values, ScalarType::kI16, Endian::kLittle));
  EXPECT_EQ(readNiftiHeader(path).affine, NiftiHeader::Affine::kSform);
  const auto volume = openNiftiVolume(path, std::nullopt, scratch.path().string());
  EXPECT_EQ(volume->info().dims, (Index3{kDims.z, kDims.x, kDims.y}));
  EXPECT_EQ(volume->info().spacing, (Vec3d{3, 0.5, 2}));
  // The left-most, posterior-most, inferior-most voxel: k and i at their ends, j at 0.
  EXPECT_EQ(volume->info().origin,
            (Vec3d{10 - 3.0 * (kDims.z - 1), 20 - 0.5 * (kDims.x - 1), -30}));
  EXPECT_EQ(volume->info().upAxis, "+z");
  EXPECT_TRUE(volume->info().notes.empty());
  expectEachVoxelWhereTheAffinePutsIt(
      *volume, values, {Vec3d{0, -0.5, 0}, Vec3d{0, 0, 2}, Vec3d{-3, 0, 0}}, {10, 20, -30});
}

TEST(NiftiOrientation, AQformTurnedAQuarterAboutZWithANegativeQfacIsReadIntoRasOrder) {
  ScratchDir scratch(scratchName("nifti"));
  const std::vector<double> values = sampleValues(ScalarType::kF32, kDims.volume());
  NiftiFields f = fieldsFor(ScalarType::kF32);
  f.qformCode = 1;
  const double half = std::sqrt(0.5);
  f.quatern = {0, 0, half, -5, 6, 7};    // a = d = sin 45°: 90° about z
  f.pixdim = {-1, 2, 3, 4, 0, 0, 0, 0};  // qfac -1: k runs towards inferior
  f.endian = Endian::kBig;
  const std::string path =
      writeNifti(scratch, "q.nii", f, encodeVoxels(values, ScalarType::kF32, Endian::kBig));
  EXPECT_EQ(readNiftiHeader(path).affine, NiftiHeader::Affine::kQform);
  const auto volume = openNiftiVolume(path, std::nullopt, scratch.path().string());
  // R(90° about z): i -> +y, j -> -x; k -> -z.
  const std::array<Vec3d, 3> columns{Vec3d{0, 2, 0}, Vec3d{-3, 0, 0}, Vec3d{0, 0, -4}};
  EXPECT_EQ(volume->info().dims, (Index3{kDims.y, kDims.x, kDims.z}));
  for (int w = 0; w < 3; ++w) EXPECT_NEAR(volume->info().spacing[w], (Vec3d{3, 2, 4})[w], 1e-6);
  EXPECT_EQ(volume->info().upAxis, "+z");
  expectEachVoxelWhereTheAffinePutsIt(*volume, values, columns, {-5, 6, 7});
}

TEST(NiftiOrientation, AnObliqueSformIsReadInItsNearestFrameAndSaysSo) {
  ScratchDir scratch(scratchName("nifti"));
  const std::vector<double> values = sampleValues(ScalarType::kU8, kDims.volume());
  NiftiFields f = fieldsFor(ScalarType::kU8);
  f.sformCode = 1;
  const double angle = 20 * std::numbers::pi / 180, c = std::cos(angle), s = std::sin(angle);
  f.srow = {{{2, 0, 0, 1}, {0, 2 * c, -2 * s, 2}, {0, 2 * s, 2 * c, 3}}};  // 20° about x
  const std::string path =
      writeNifti(scratch, "oblique.nii", f, encodeVoxels(values, ScalarType::kU8, Endian::kLittle));
  const auto volume = openNiftiVolume(path, std::nullopt, scratch.path().string());
  EXPECT_EQ(volume->info().dims, kDims);
  for (int w = 0; w < 3; ++w) EXPECT_NEAR(volume->info().spacing[w], 2, 1e-6);
  ASSERT_EQ(volume->info().notes.size(), 1u);
  EXPECT_NE(volume->info().notes[0].find("oblique (up to 20.0°"), std::string::npos)
      << volume->info().notes[0];
  EXPECT_TRUE(voxelsEqual(*volume, values));  // the axes already nearest: no reordering
}

TEST(NiftiValues, TheSlopeAndInterceptMapEveryVoxelToFloat) {
  ScratchDir scratch(scratchName("nifti"));
  const std::vector<double> values = sampleValues(ScalarType::kI16, kDims.volume());
  NiftiFields f = fieldsFor(ScalarType::kI16);
  f.slope = 0.5;
  f.intercept = -1024;
  f.sformCode = 1;
  f.srow = {{{-1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}}};  // and flipped, so both apply at once
  const std::string path =
      writeNifti(scratch, "ct.nii", f, encodeVoxels(values, ScalarType::kI16, Endian::kLittle));
  const auto volume = openNiftiVolume(path, std::nullopt, scratch.path().string());
  EXPECT_EQ(volume->info().type, ScalarType::kF32);
  std::vector<double> expected(values.size());
  for (std::int64_t k = 0; k < kDims.z; ++k)
    for (std::int64_t j = 0; j < kDims.y; ++j)
      for (std::int64_t i = 0; i < kDims.x; ++i)
        expected[static_cast<std::size_t>(i + kDims.x * (j + kDims.y * k))] = static_cast<float>(
            0.5 * values[static_cast<std::size_t>(kDims.x - 1 - i + kDims.x * (j + kDims.y * k))] -
            1024);
  EXPECT_TRUE(voxelsEqual(*volume, expected));
}

TEST(NiftiValues, TheTypeIsDatatypesWhateverBitpixSaysAndAZeroVoxelSizeIsOne) {
  ScratchDir scratch(scratchName("nifti"));
  const std::vector<double> values = sampleValues(ScalarType::kI16, kDims.volume());
  NiftiFields f = fieldsFor(ScalarType::kI16);
  f.bitpix = 8;  // wrong, as some old writers leave it: nibabel and nifti1_io go by datatype
  f.qformCode = 1;
  f.pixdim = {1, 0, 2, 3, 0, 0, 0, 0};  // the x size unknown
  const std::string path =
      writeNifti(scratch, "old.nii", f, encodeVoxels(values, ScalarType::kI16, Endian::kLittle));
  const auto volume = openNiftiVolume(path, std::nullopt, scratch.path().string());
  EXPECT_EQ(volume->info().type, ScalarType::kI16);
  EXPECT_EQ(volume->info().spacing, (Vec3d{1, 2, 3}));
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

TEST(NiftiValues, ASlopeOfZeroOrNotANumberLeavesTheValuesAlone) {
  ScratchDir scratch(scratchName("nifti"));
  const std::vector<double> values = sampleValues(ScalarType::kU16, kDims.volume());
  for (const double slope : {0.0, std::nan("")}) {
    NiftiFields f = fieldsFor(ScalarType::kU16);
    f.slope = slope;
    f.intercept = 7;
    const std::string path = writeNifti(scratch, "plain.nii", f,
                                        encodeVoxels(values, ScalarType::kU16, Endian::kLittle));
    const auto volume = openNiftiVolume(path, std::nullopt, scratch.path().string());
    EXPECT_EQ(volume->info().type, ScalarType::kU16);
    EXPECT_TRUE(voxelsEqual(*volume, values)) << "slope " << slope;
  }
}

TEST(NiftiValues, AMapThatOverflowsFloatIsRefused) {
  ScratchDir scratch(scratchName("nifti"));
  NiftiFields f = fieldsFor(ScalarType::kF32);
  f.slope = 1e30;
  std::vector<double> values(static_cast<std::size_t>(kDims.volume()), 1e10);
  const std::string path =
      writeNifti(scratch, "huge.nii", f, encodeVoxels(values, ScalarType::kF32, Endian::kLittle));
  const auto volume = openNiftiVolume(path, std::nullopt, scratch.path().string());
  EXPECT_TRUE(throwsInputError([&] { readAllVoxels(*volume); }, {"huge.nii", "voxel"}));
}

// ---------------------------------------------------------------------------------------------
// Series: one volume of several.

TEST(NiftiSeries, EachVolumeOfASeriesIsReadAndTheDefaultSaysWhich) {
  ScratchDir scratch(scratchName("nifti"));
  const std::int64_t volumes = 3;
  const std::vector<double> values = sampleValues(ScalarType::kI16, kDims.volume() * volumes);
  NiftiFields f = fieldsFor(ScalarType::kI16);
  f.dim = {4, kDims.x, kDims.y, kDims.z, volumes, 1, 1, 1};
  const std::string bytes = encodeVoxels(values, ScalarType::kI16, Endian::kBig);
  f.endian = Endian::kBig;
  for (const char* name : {"series.nii", "series.nii.gz"}) {
    const std::string path = writeNifti(scratch, name, f, bytes);
    EXPECT_EQ(readNiftiHeader(path).volumes, volumes);
    for (std::int64_t t = 0; t < volumes; ++t) {
      const auto volume = openNiftiVolume(path, t, scratch.path().string());
      const auto first = values.begin() + static_cast<std::ptrdiff_t>(t * kDims.volume());
      EXPECT_TRUE(
          voxelsEqual(*volume, {first, first + static_cast<std::ptrdiff_t>(kDims.volume())}))
          << name << " volume " << t;
    }
    const auto byDefault = openNiftiVolume(path, std::nullopt, scratch.path().string());
    EXPECT_TRUE(voxelsEqual(
        *byDefault,
        {values.begin(), values.begin() + static_cast<std::ptrdiff_t>(kDims.volume())}));
    ASSERT_EQ(byDefault->info().notes.size(), 2u);
    EXPECT_NE(byDefault->info().notes[1].find("a series of 3 volumes: volume 0 is read"),
              std::string::npos);
    EXPECT_THROW(openNiftiVolume(path, 3, scratch.path().string()), UsageError);
    EXPECT_THROW(openNiftiVolume(path, -1, scratch.path().string()), UsageError);
  }
}

TEST(NiftiSeries, ALastVolumeCutShortIsATruncatedFile) {
  ScratchDir scratch(scratchName("nifti"));
  NiftiFields f = fieldsFor(ScalarType::kU8);
  f.dim = {4, kDims.x, kDims.y, kDims.z, 2, 1, 1, 1};
  const std::string path = writeNifti(
      scratch, "cut.nii", f, std::string(static_cast<std::size_t>(2 * kDims.volume() - 1), 'v'));
  EXPECT_NO_THROW(openNiftiVolume(path, 0, scratch.path().string()));
  EXPECT_TRUE(throwsInputError([&] { openNiftiVolume(path, 1, scratch.path().string()); },
                               {"cut.nii", "truncated"}));
}

// ---------------------------------------------------------------------------------------------
// Reads of any box, the buffer's planes at a time, and from several threads.

TEST(NiftiReads, AnyBoxOfAnOrientedVolumeIsThatPartOfTheWhole) {
  ScratchDir scratch(scratchName("nifti"));
  const Index3 dims{70, 64, 80};  // more than one buffer of planes (1 MiB) in a whole read
  NiftiFields f = fieldsFor(ScalarType::kU16);
  f.dim = {3, dims.x, dims.y, dims.z, 1, 1, 1, 1};
  f.sformCode = 1;
  f.srow = {{{0, 0, -1, 0}, {0, 1, 0, 0}, {-1, 0, 0, 0}}};  // i -> -z, j -> +y, k -> -x
  const std::vector<double> values = sampleValues(ScalarType::kU16, dims.volume());
  const std::string path =
      writeNifti(scratch, "big.nii", f, encodeVoxels(values, ScalarType::kU16, Endian::kLittle));
  const auto volume = openNiftiVolume(path, std::nullopt, scratch.path().string());
  const Index3 out = volume->info().dims;
  ASSERT_EQ(out, (Index3{dims.z, dims.y, dims.x}));  // x from k, y from j, z from i
  const std::vector<float> whole = readAllVoxels(*volume);
  // Index (x, y, z) holds file voxel (i, j, k) = (nx - 1 - z, y, nz - 1 - x).
  for (std::int64_t z = 0; z < out.z; z += 7)
    for (std::int64_t y = 0; y < out.y; y += 5)
      for (std::int64_t x = 0; x < out.x; x += 3)
        ASSERT_EQ(whole[static_cast<std::size_t>((z * out.y + y) * out.x + x)],
                  static_cast<float>(values[static_cast<std::size_t>(
                      dims.x - 1 - z + dims.x * (y + dims.y * (dims.z - 1 - x)))]));
  std::mt19937 random(5);
  for (int trial = 0; trial < 40; ++trial) {
    const auto [begin, count] = testing::randomBox(out, random);
    std::vector<float> box(static_cast<std::size_t>(count.volume()));
    volume->read(begin, count, box.data());
    for (std::int64_t z = 0; z < count.z; ++z)
      for (std::int64_t y = 0; y < count.y; ++y)
        for (std::int64_t x = 0; x < count.x; ++x)
          ASSERT_EQ(box[static_cast<std::size_t>((z * count.y + y) * count.x + x)],
                    whole[static_cast<std::size_t>(((begin.z + z) * out.y + begin.y + y) * out.x +
                                                   begin.x + x)]);
  }
  ASSERT_TRUE(volume->threadSafe());
  for (const std::vector<float>& got : testing::readAllVoxelsConcurrently(*volume, 4, 2))
    EXPECT_EQ(got, whole);
}

// ---------------------------------------------------------------------------------------------
// Malformed files: each throws InputError naming the file and the problem.

std::string withFields(void (*change)(NiftiFields&)) {
  NiftiFields f;
  change(f);
  return niftiHeader(f) + std::string(static_cast<std::size_t>(kDims.volume()), 'v');
}

const MalformedFileCase kMalformed[] = {
    {"EmptyFile", "", "too few for a NIfTI header"},
    {"ShortFile", std::string(200, '\0'), "too few for a NIfTI header"},
    {"BinaryFile", randomBytes(4096, 7), "sizeof_hdr"},
    {"CorruptGzip", std::string("\x1f\x8b\x08\x00", 4) + randomBytes(1000, 3), "corrupt gzip data"},
    {"AnalyzeHeader",
     withFields([](NiftiFields& f) { f.dim[0] = 3; }).replace(344, 4, std::string(4, '\0')),
     "an Analyze 7.5 header?"},
    {"DamagedNifti2LineEnds",
     withFields([](NiftiFields& f) { f.version = 2; }).replace(8, 4, "\n\n\032\n"),
     "transferred as text"},
    {"PairMagicInOneFile",
     [] {
       NiftiFields f;
       f.pair = true;
       return niftiHeader(f) + std::string(60, 'v');
     }(),
     "in a separate .img file"},
    {"NoDimensions", withFields([](NiftiFields& f) { f.dim[0] = 0; }), "dim[0] = 0"},
    {"EightDimensions", withFields([](NiftiFields& f) { f.dim[0] = 8; }), "dim[0] = 8"},
    {"ZeroDimension", withFields([](NiftiFields& f) { f.dim[2] = 0; }), "dim[2] = 0"},
    {"NegativeDimension", withFields([](NiftiFields& f) { f.dim[3] = -4; }), "dim[3] = -4"},
    {"VectorVoxels", withFields([](NiftiFields& f) { f.dim = {5, 3, 4, 5, 1, 3, 1, 1}; }),
     "3 values per voxel"},
    {"ComplexVoxels", withFields([](NiftiFields& f) {
       f.datatype = 32;
       f.bitpix = 64;
     }),
     "complex voxels"},
    {"RgbVoxels", withFields([](NiftiFields& f) {
       f.datatype = 128;
       f.bitpix = 24;
     }),
     "colour (RGB)"},
    {"Int64Voxels", withFields([](NiftiFields& f) {
       f.datatype = 1024;
       f.bitpix = 64;
     }),
     "64-bit integer"},
    {"UnknownDatatype", withFields([](NiftiFields& f) { f.datatype = 3; }), "unknown datatype 3"},
    {"VoxOffsetInsideTheHeader", withFields([](NiftiFields& f) { f.voxOffset = 100; }),
     "vox_offset 100"},
    {"FractionalVoxOffset", withFields([](NiftiFields& f) { f.voxOffset = 352.5; }),
     "vox_offset 352.5"},
    {"TruncatedVoxels", niftiHeader(NiftiFields{}) + std::string(59, 'v'), "truncated"},
    {"TrailingBytes", niftiHeader(NiftiFields{}) + std::string(61, 'v'), "does not match"},
    {"AbsurdDimensions", withFields([](NiftiFields& f) {
       f.version = 2;
       f.dim = {3, 1ll << 40, 1ll << 30, 5, 1, 1, 1, 1};
     }),
     "overflows"},
    {"SingularSform", withFields([](NiftiFields& f) {
       f.sformCode = 1;
       f.srow = {{{1, 1, 0, 0}, {0, 0, 0, 0}, {0, 0, 1, 0}}};
     }),
     "singular"},
    {"ZeroSformColumn", withFields([](NiftiFields& f) {
       f.sformCode = 1;
       f.srow = {{{1, 0, 0, 0}, {0, 0, 0, 0}, {0, 0, 1, 0}}};
     }),
     "the voxel axis j has no direction"},
    {"NotANumberInTheSform", withFields([](NiftiFields& f) {
       f.sformCode = 1;
       f.srow = {{{1, 0, 0, NAN}, {0, 1, 0, 0}, {0, 0, 1, 0}}};
     }),
     "offset is not finite"},
};

class NiftiMalformed : public ::testing::TestWithParam<MalformedFileCase> {};

TEST_P(NiftiMalformed, IsRefusedWithAClearMessage) {
  const MalformedFileCase& c = GetParam();
  ScratchDir scratch(scratchName("nifti"));
  const std::string path = scratch.file("bad.nii");
  writeFile(path, c.content);
  EXPECT_TRUE(throwsInputError(
      [&] { openNiftiVolume(path, std::nullopt, scratch.path().string()); }, {path, c.expected}));
}

INSTANTIATE_TEST_SUITE_P(Nifti, NiftiMalformed, ::testing::ValuesIn(kMalformed), NameOfCase());

TEST(NiftiPairs, APairMissingItsImageOrOpenedByItsImageIsHandled) {
  ScratchDir scratch(scratchName("nifti"));
  NiftiFields f;
  f.pair = true;
  const std::vector<double> values = sampleValues(ScalarType::kU8, kDims.volume());
  const std::string header =
      writeNifti(scratch, "p.hdr", f, encodeVoxels(values, ScalarType::kU8, Endian::kLittle));
  // Opened by either of its files.
  EXPECT_TRUE(voxelsEqual(
      *openNiftiVolume(scratch.file("p.img"), std::nullopt, scratch.path().string()), values));
  std::filesystem::remove(scratch.file("p.img"));
  EXPECT_TRUE(
      throwsInputError([&] { openNiftiVolume(header, std::nullopt, scratch.path().string()); },
                       {"p.img does not exist"}));
}

}  // namespace
}  // namespace kinvis
