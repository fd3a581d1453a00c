#include "formats/inr.h"

#include <gtest/gtest.h>
#include <zlib.h>

#include <cstdint>
#include <cstring>
#include <ostream>
#include <string>
#include <vector>

#include "formats/volume.h"
#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

using testing::cgalDataFile;
using testing::encodeVoxels;
using testing::gzipBytes;
using testing::MalformedFileCase;
using testing::NameOfCase;
using testing::randomBytes;
using testing::readAllVoxels;
using testing::readFile;
using testing::sampleValues;
using testing::ScratchDir;
using testing::scratchName;
using testing::throwsInputError;
using testing::voxelsEqual;
using testing::writeFile;

constexpr Index3 kDims{3, 4, 5};  // not a cube, so a swapped axis shows

// An INRIMAGE-4 header holding `lines`, padded with newlines to a multiple of 256 bytes.
std::string inrHeader(const std::string& lines) {
  std::string header = "#INRIMAGE-4#{\n" + lines;
  const std::size_t used = header.size() + 4;  // "##}\n"
  header.append((used + 255) / 256 * 256 - used, '\n');
  return header + "##}\n";
}

// ---------------------------------------------------------------------------------------------
// Round trips: every type, both byte orders, plain and gzip-compressed files.

struct InrRoundTripCase {
  const char* name;
  const char* typeLines;  // TYPE and PIXSIZE
  ScalarType type;
  const char* cpu;
  Endian endian;
  bool gzip;
};
// Names the case in gtest output instead of dumping its bytes.
void PrintTo(const InrRoundTripCase& c, std::ostream* out) {
  *out << c.name;
}

const InrRoundTripCase kRoundTrips[] = {
    {"u8_decm", "TYPE=unsigned fixed\nPIXSIZE=8 bits\n", ScalarType::kU8, "decm", Endian::kLittle,
     false},
    {"u8_sgi_gz", "TYPE=unsigned fixed\nPIXSIZE=8 bits\n", ScalarType::kU8, "sgi", Endian::kBig,
     true},
    {"i8_pc", "TYPE=signed fixed\nPIXSIZE=8 bits\n", ScalarType::kI8, "pc", Endian::kLittle, false},
    {"u16_sun", "TYPE=unsigned fixed\nPIXSIZE=16 bits\n", ScalarType::kU16, "sun", Endian::kBig,
     false},
    {"u16_decm_gz", "TYPE=unsigned fixed\nPIXSIZE=16 bits\n", ScalarType::kU16, "decm",
     Endian::kLittle, true},
    {"i16_alpha", "TYPE=signed fixed\nPIXSIZE=16 bits\n", ScalarType::kI16, "alpha",
     Endian::kLittle, false},
    {"i16_sgi_gz", "TYPE=signed fixed\nPIXSIZE=16 bits\n", ScalarType::kI16, "sgi", Endian::kBig,
     true},
    {"u32_sun_gz", "TYPE=unsigned fixed\nPIXSIZE=32 bits\n", ScalarType::kU32, "sun", Endian::kBig,
     true},
    {"i32_decm", "TYPE=signed fixed\nPIXSIZE=32 bits\n", ScalarType::kI32, "decm", Endian::kLittle,
     false},
    {"i32_sun", "TYPE=signed fixed\nPIXSIZE=32 bits\n", ScalarType::kI32, "sun", Endian::kBig,
     false},
    {"f32_decm", "TYPE=float\nPIXSIZE=32 bits\n", ScalarType::kF32, "decm", Endian::kLittle, false},
    {"f32_sun_gz", "TYPE=float\nPIXSIZE=32 bits\n", ScalarType::kF32, "sun", Endian::kBig, true},
    {"f64_sgi", "TYPE=float\nPIXSIZE=64 bits\n", ScalarType::kF64, "sgi", Endian::kBig, false},
    {"f64_pc_gz", "TYPE=float\nPIXSIZE=64 bits\n", ScalarType::kF64, "pc", Endian::kLittle, true},
};

class InrRoundTrip : public ::testing::TestWithParam<InrRoundTripCase> {};

TEST_P(InrRoundTrip, ReadsEveryVoxel) {
  const InrRoundTripCase& c = GetParam();
  ScratchDir scratch(scratchName("inr"));
  const std::vector<double> values = sampleValues(c.type, kDims.volume());
  const std::string header = inrHeader(
      "XDIM=3\nYDIM=004\nZDIM=5\nVDIM=1\n" + std::string(c.typeLines) + "SCALE=2**0\nCPU=" + c.cpu +
      "\nVX=0.5\nVY=1.25\nVZ=2\nTX=1.5\nTY=-2\nTZ=3\n#GEOMETRY=CARTESIAN\n");
  std::string bytes = header + encodeVoxels(values, c.type, c.endian);
  if (c.gzip) bytes = gzipBytes(bytes);
  const std::string path = scratch.file(c.gzip ? "volume.inr.gz" : "volume.inr");
  writeFile(path, bytes);

  const RawLayout layout = readInrHeader(path);
  EXPECT_EQ(layout.info.dims, kDims);
  EXPECT_EQ(layout.info.type, c.type);
  EXPECT_EQ(layout.info.spacing, (Vec3d{0.5, 1.25, 2.0}));
  EXPECT_EQ(layout.info.origin, (Vec3d{1.5, -2.0, 3.0}));
  EXPECT_EQ(layout.info.description, path);
  EXPECT_EQ(layout.endian, c.endian);
  EXPECT_EQ(layout.gzip, c.gzip);
  EXPECT_EQ(layout.offset, 256u);
  EXPECT_EQ(layout.compressedOffset, 0u);
  EXPECT_TRUE(layout.exactSize);
  EXPECT_EQ(layout.dataPath, path);

  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

INSTANTIATE_TEST_SUITE_P(Inr, InrRoundTrip, ::testing::ValuesIn(kRoundTrips), NameOfCase());

TEST(InrHeader, HeaderLongerThanOneBlock) {
  ScratchDir scratch(scratchName("inr"));
  const std::vector<double> values = sampleValues(ScalarType::kU8, kDims.volume());
  // ZDIM, VX..VZ and CPU are left to their defaults (1, 1 and little endian).
  const std::string header = inrHeader("XDIM=3\nYDIM=4\nTYPE=unsigned fixed\nPIXSIZE=8 bits\n#" +
                                       std::string(300, 'c') + "\n");
  ASSERT_EQ(header.size(), 512u);
  const std::string path = scratch.file("long.inr");
  writeFile(path, header + encodeVoxels(values, ScalarType::kU8, Endian::kLittle).substr(0, 12));
  const RawLayout layout = readInrHeader(path);
  EXPECT_EQ(layout.offset, 512u);
  EXPECT_EQ(layout.info.dims, (Index3{3, 4, 1}));
  EXPECT_EQ(layout.info.spacing, (Vec3d{1, 1, 1}));
  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, std::vector<double>(values.begin(), values.begin() + 12)));
}

TEST(InrHeader, ExtraDataIsCaughtWhenOpening) {
  ScratchDir scratch(scratchName("inr"));
  const std::string path = scratch.file("long.inr");
  writeFile(path, inrHeader("XDIM=2\nYDIM=2\nZDIM=2\nTYPE=unsigned fixed\nPIXSIZE=8 bits\n") +
                      std::string(9, 'x'));
  const RawLayout layout = readInrHeader(path);
  EXPECT_TRUE(throwsInputError([&] { openRawVolume(layout, scratch.path().string()); },
                               {path, "does not match the dimensions"}));
}

TEST(InrHeader, TruncatedGzipDataIsCaughtWhenOpening) {
  ScratchDir scratch(scratchName("inr"));
  const std::string path = scratch.file("short.inr.gz");
  writeFile(path, gzipBytes(inrHeader("XDIM=2\nYDIM=2\nZDIM=2\nTYPE=unsigned fixed\n"
                                      "PIXSIZE=8 bits\n") +
                            std::string(7, 'x')));
  const RawLayout layout = readInrHeader(path);
  EXPECT_TRUE(layout.gzip);
  EXPECT_TRUE(throwsInputError([&] { openRawVolume(layout, scratch.path().string()); },
                               {path, "truncated: got 7 of 8 bytes"}));
}

// ---------------------------------------------------------------------------------------------
// CGAL's sample images.

TEST(InrCgalData, SkullHeaderAndVoxels) {
  const std::string path = cgalDataFile("images/skull_2.9.inr");
  if (path.empty()) GTEST_SKIP() << "CGAL sample data is not installed";
  const RawLayout layout = readInrHeader(path);
  EXPECT_EQ(layout.info.dims, (Index3{64, 64, 64}));
  EXPECT_EQ(layout.info.type, ScalarType::kF32);
  EXPECT_DOUBLE_EQ(layout.info.spacing.x, 3.943050);
  EXPECT_DOUBLE_EQ(layout.info.spacing.y, 3.943050);
  EXPECT_DOUBLE_EQ(layout.info.spacing.z, 3.650790);
  EXPECT_EQ(layout.info.origin, (Vec3d{0, 0, 0}));
  EXPECT_EQ(layout.endian, Endian::kLittle);
  EXPECT_FALSE(layout.gzip);
  EXPECT_EQ(layout.offset, 256u);

  // Every voxel against the file's bytes decoded here, independently of the reader.
  const std::string bytes = readFile(path);
  ASSERT_EQ(bytes.size(), 256u + 64u * 64u * 64u * 4u);
  std::vector<double> expected(64 * 64 * 64);
  for (std::size_t i = 0; i < expected.size(); ++i) {
    float value;
    std::memcpy(&value, bytes.data() + 256 + 4 * i, 4);
    expected[i] = value;
  }
  ScratchDir scratch(scratchName("inr"));
  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, expected));
}

TEST(InrCgalData, LiverReadsFullyAndSumsLikeZlib) {
  const std::string path = cgalDataFile("images/liver.inr.gz");
  if (path.empty()) GTEST_SKIP() << "CGAL sample data is not installed";
  const RawLayout layout = readInrHeader(path);
  const Index3 dims{438, 353, 165};
  EXPECT_EQ(layout.info.dims, dims);
  EXPECT_EQ(layout.info.type, ScalarType::kU8);
  EXPECT_DOUBLE_EQ(layout.info.spacing.x, 0.617188);
  EXPECT_DOUBLE_EQ(layout.info.spacing.z, 1.33333);
  EXPECT_TRUE(layout.gzip);
  EXPECT_EQ(layout.offset, 256u);

  // The reference: the whole file inflated here, header skipped, bytes summed.
  const std::string compressed = readFile(path);
  z_stream stream = {};
  ASSERT_EQ(inflateInit2(&stream, MAX_WBITS + 16), Z_OK);
  std::string inflated(256 + static_cast<std::size_t>(dims.volume()) + 1, '\0');
  stream.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(compressed.data()));
  stream.avail_in = static_cast<uInt>(compressed.size());
  stream.next_out = reinterpret_cast<Bytef*>(inflated.data());
  stream.avail_out = static_cast<uInt>(inflated.size());
  ASSERT_EQ(inflate(&stream, Z_FINISH), Z_STREAM_END);
  ASSERT_EQ(stream.total_out, inflated.size() - 1);
  inflateEnd(&stream);
  std::uint64_t expectedSum = 0;
  for (std::size_t i = 256; i < inflated.size() - 1; ++i)
    expectedSum += static_cast<unsigned char>(inflated[i]);

  ScratchDir scratch(scratchName("inr"));
  auto volume = openRawVolume(layout, scratch.path().string());
  std::uint64_t sum = 0;
  for (float voxel : readAllVoxels(*volume)) sum += static_cast<std::uint64_t>(voxel);
  EXPECT_GT(expectedSum, 0u);
  EXPECT_EQ(sum, expectedSum);
}

TEST(InrCgalData, TinyImageHoldsItsKnownVoxels) {
  const std::string path = cgalDataFile("images/12323.inr");
  if (path.empty()) GTEST_SKIP() << "CGAL sample data is not installed";
  const RawLayout layout = readInrHeader(path);
  EXPECT_EQ(layout.info.dims, (Index3{2, 2, 2}));
  EXPECT_EQ(layout.info.spacing, (Vec3d{100, 100, 100}));
  ScratchDir scratch(scratchName("inr"));
  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, {0, 0, 0, 1, 2, 3, 2, 3}));
}

// ---------------------------------------------------------------------------------------------
// Malformed headers: each throws InputError naming the file and the problem.

const std::string kGoodLines =
    "XDIM=2\nYDIM=2\nZDIM=2\nVDIM=1\nTYPE=unsigned fixed\nPIXSIZE=8 bits\n";

std::string withLine(const std::string& replaced, const std::string& replacement) {
  std::string lines = kGoodLines;
  const std::size_t at = lines.find(replaced);
  EXPECT_NE(at, std::string::npos) << replaced;
  lines.replace(at, replaced.size(), replacement);
  return inrHeader(lines) + std::string(8, 'v');
}

const MalformedFileCase kMalformed[] = {
    {"BinaryFile", randomBytes(3 << 20, 1), "not an INRIMAGE-4 file"},
    {"EmptyFile", "", "not an INRIMAGE-4 file"},
    {"OtherMagic", "#INRIMAGE-5#{\n" + kGoodLines + "##}\n", "not an INRIMAGE-4 file"},
    {"NoEndMarker", "#INRIMAGE-4#{\n" + kGoodLines, "ends without its \"##}\" end marker"},
    {"HeaderNeverEnds", "#INRIMAGE-4#{\n" + std::string(3 << 20, '\n'),
     "does not end within its first 1 MiB"},
    {"BinaryAfterMagic", "#INRIMAGE-4#{\n" + randomBytes(3 << 20, 2),
     "does not end within its first 1 MiB"},
    {"CorruptGzip", std::string("\x1f\x8b\x08\x00", 4) + randomBytes(1000, 3), "corrupt gzip data"},
    {"LineWithoutEquals", withLine("VDIM=1", "VDIM 1"), "line 5: expected \"KEY=VALUE\""},
    {"DuplicateKey", withLine("VDIM=1", "VDIM=1\nVDIM=1"),
     "key 'VDIM' appears twice (lines 5 and 6)"},
    {"MissingXdim", withLine("XDIM=2\n", ""), "required key 'XDIM' is missing"},
    {"NonNumericYdim", withLine("YDIM=2", "YDIM=two"),
     "key 'YDIM' (line 3): expected a positive integer, got \"two\""},
    {"ZeroZdim", withLine("ZDIM=2", "ZDIM=0"), "expected a positive integer, got \"0\""},
    {"AbsurdXdim", withLine("XDIM=2", "XDIM=99999999999999"), "out of range"},
    {"OverflowingDims",
     withLine("XDIM=2\nYDIM=2\nZDIM=2",
              "XDIM=1099511627776\nYDIM=1099511627776\nZDIM=1099511627776"),
     "overflows"},
    {"VectorVoxels", withLine("VDIM=1", "VDIM=3"), "kinvis reads scalar volumes (VDIM=1)"},
    {"MissingType", withLine("TYPE=unsigned fixed\n", ""), "required key 'TYPE' is missing"},
    {"PackedType", withLine("TYPE=unsigned fixed", "TYPE=packed"), "unknown voxel type \"packed\""},
    {"MissingPixsize", withLine("PIXSIZE=8 bits\n", ""), "required key 'PIXSIZE' is missing"},
    {"NonNumericPixsize", withLine("PIXSIZE=8 bits", "PIXSIZE=eight bits"), "expected \"8 bits\""},
    {"PixsizeInBytes", withLine("PIXSIZE=8 bits", "PIXSIZE=1 byte"), "expected \"8 bits\""},
    {"TwelveBitIntegers", withLine("PIXSIZE=8 bits", "PIXSIZE=12 bits"),
     "integer voxels must have 8, 16 or 32 bits, not 12"},
    {"SixtyFourBitIntegers", withLine("PIXSIZE=8 bits", "PIXSIZE=64 bits"),
     "64-bit integer voxels are not supported"},
    {"SixteenBitFloats",
     withLine("TYPE=unsigned fixed\nPIXSIZE=8 bits", "TYPE=float\nPIXSIZE=16 bits"),
     "float voxels must have 32 or 64 bits, not 16"},
    {"UnknownCpu", withLine("VDIM=1", "VDIM=1\nCPU=vax"), "unknown CPU \"vax\""},
    {"NonNumericSpacing", withLine("VDIM=1", "VDIM=1\nVY=wide"),
     "key 'VY' (line 6): expected a finite number, got \"wide\""},
    {"NegativeSpacing", withLine("VDIM=1", "VDIM=1\nVZ=-1"),
     "key 'VZ' (line 6): the spacing must be positive"},
    {"NanOrigin", withLine("VDIM=1", "VDIM=1\nTX=nan"),
     "key 'TX' (line 6): expected a finite number"},
};

class InrMalformed : public ::testing::TestWithParam<MalformedFileCase> {};

TEST_P(InrMalformed, ThrowsInputErrorNamingFileAndProblem) {
  ScratchDir scratch(scratchName("inr"));
  const std::string path = scratch.file("bad.inr");
  writeFile(path, GetParam().content);
  EXPECT_TRUE(throwsInputError([&] { readInrHeader(path); }, {path, GetParam().expected}));
}

INSTANTIATE_TEST_SUITE_P(Inr, InrMalformed, ::testing::ValuesIn(kMalformed), NameOfCase());

TEST(InrHeader, MissingFileThrowsInputError) {
  EXPECT_TRUE(throwsInputError([] { readInrHeader("/nonexistent/volume.inr"); },
                               {"/nonexistent/volume.inr", "cannot open"}));
}

}  // namespace
}  // namespace kinvis
