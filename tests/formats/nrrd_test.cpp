#include "formats/nrrd.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <iterator>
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
using testing::randomBytes;
using testing::sampleValues;
using testing::ScratchDir;
using testing::scratchName;
using testing::throwsInputError;
using testing::voxelsEqual;
using testing::writeFile;

constexpr Index3 kDims{3, 4, 5};  // not a cube, so a swapped axis shows

// ---------------------------------------------------------------------------------------------
// Round trips: every type, both byte orders, attached and detached, raw and gzip.

struct NrrdRoundTripCase {
  const char* name;
  const char* typeSpelling;
  ScalarType type;
  Endian endian;
  const char* encoding;
  bool detached;
};
// Names the case in gtest output instead of dumping its bytes.
void PrintTo(const NrrdRoundTripCase& c, std::ostream* out) {
  *out << c.name;
}

const NrrdRoundTripCase kRoundTrips[] = {
    {"uchar_attached_raw", "uchar", ScalarType::kU8, Endian::kLittle, "raw", false},
    {"unsigned_char_detached_gzip", "unsigned char", ScalarType::kU8, Endian::kBig, "gzip", true},
    {"uint8_t_attached_gz", "uint8_t", ScalarType::kU8, Endian::kLittle, "gz", false},
    {"signed_char_detached_raw", "signed char", ScalarType::kI8, Endian::kLittle, "raw", true},
    {"int8_attached_gzip", "int8", ScalarType::kI8, Endian::kBig, "gzip", false},
    {"ushort_big_attached_raw", "ushort", ScalarType::kU16, Endian::kBig, "raw", false},
    {"uint16_t_little_detached_gzip", "uint16_t", ScalarType::kU16, Endian::kLittle, "gzip", true},
    {"unsigned_short_int_big_detached_raw", "unsigned short int", ScalarType::kU16, Endian::kBig,
     "raw", true},
    {"short_big_detached_raw", "short", ScalarType::kI16, Endian::kBig, "raw", true},
    {"signed_short_int_little_attached_gzip", "signed short int", ScalarType::kI16, Endian::kLittle,
     "gzip", false},
    {"int16_little_attached_raw", "int16", ScalarType::kI16, Endian::kLittle, "raw", false},
    {"int_little_attached_raw", "int", ScalarType::kI32, Endian::kLittle, "raw", false},
    {"int32_t_big_attached_gzip", "int32_t", ScalarType::kI32, Endian::kBig, "gzip", false},
    {"uint_big_detached_raw", "uint", ScalarType::kU32, Endian::kBig, "raw", true},
    {"unsigned_int_little_attached_raw", "unsigned int", ScalarType::kU32, Endian::kLittle, "raw",
     false},
    {"float_little_attached_raw", "float", ScalarType::kF32, Endian::kLittle, "raw", false},
    {"float_big_attached_gzip", "float", ScalarType::kF32, Endian::kBig, "gzip", false},
    {"float_big_detached_raw", "float", ScalarType::kF32, Endian::kBig, "raw", true},
    {"double_big_detached_raw", "double", ScalarType::kF64, Endian::kBig, "raw", true},
    {"double_little_detached_gz", "double", ScalarType::kF64, Endian::kLittle, "gz", true},
};

class NrrdRoundTrip : public ::testing::TestWithParam<NrrdRoundTripCase> {};

TEST_P(NrrdRoundTrip, ReadsEveryVoxel) {
  const NrrdRoundTripCase& c = GetParam();
  ScratchDir scratch(scratchName("nrrd"));
  const std::vector<double> values = sampleValues(c.type, kDims.volume());
  std::string data = encodeVoxels(values, c.type, c.endian);
  const bool gzip = std::string(c.encoding) != "raw";
  if (gzip) data = gzipBytes(data);

  std::string header =
      "NRRD0005\n# written by nrrd_test\ntype: " + std::string(c.typeSpelling) +
      "\ndimension: 3\nsizes: 3 4 5\nendian: " + (c.endian == Endian::kBig ? "big" : "little") +
      "\nencoding: " + c.encoding +
      "\nspacings: 0.5 1.25 2\nspace origin: (1.5,-2,3)\nkinds: domain domain "
      "domain\nmodality:=synthetic\n";
  const std::string headerPath = scratch.file(c.detached ? "volume.nhdr" : "volume.nrrd");
  const std::string dataName = gzip ? "volume.raw.gz" : "volume.raw";
  if (c.detached) {
    writeFile(headerPath, header + "data file: " + dataName + "\n");
    writeFile(scratch.file(dataName), data);
  } else {
    header += "\n";
    writeFile(headerPath, header + data);
  }

  const RawLayout layout = readNrrdHeader(headerPath);
  EXPECT_EQ(layout.info.dims, kDims);
  EXPECT_EQ(layout.info.type, c.type);
  EXPECT_EQ(layout.info.spacing, (Vec3d{0.5, 1.25, 2.0}));
  EXPECT_EQ(layout.info.origin, (Vec3d{1.5, -2.0, 3.0}));
  EXPECT_EQ(layout.info.description, headerPath);
  EXPECT_EQ(layout.endian, c.endian);
  EXPECT_EQ(layout.gzip, gzip);
  EXPECT_FALSE(layout.zlib);
  EXPECT_EQ(layout.dataPath, c.detached ? scratch.file(dataName) : headerPath);
  if (!c.detached) {
    EXPECT_EQ(gzip ? layout.compressedOffset : layout.offset, header.size());
  }

  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

INSTANTIATE_TEST_SUITE_P(Nrrd, NrrdRoundTrip, ::testing::ValuesIn(kRoundTrips), NameOfCase());

// ---------------------------------------------------------------------------------------------
// Other accepted headers.

TEST(NrrdHeader, AxisAlignedSpaceDirectionsGiveSpacings) {
  ScratchDir scratch(scratchName("nrrd"));
  const std::vector<double> values = sampleValues(ScalarType::kU8, kDims.volume());
  const std::string path = scratch.file("directions.nrrd");
  // The flipped x axis (as in LPS files) reads with its length; 1e-12 is rounding, not rotation.
  writeFile(path,
            "NRRD0004\ntype: uint8\ndimension: 3\nspace: left-posterior-superior\n"
            "sizes: 3 4 5\nspace directions: (-0.75,0,0) (0, 1.5, 1e-12) (0,0,2.5)\n"
            "space origin: (10,20,30)\nencoding: raw\n\n" +
                encodeVoxels(values, ScalarType::kU8, Endian::kLittle));
  const RawLayout layout = readNrrdHeader(path);
  EXPECT_EQ(layout.info.spacing, (Vec3d{0.75, 1.5, 2.5}));
  EXPECT_EQ(layout.info.origin, (Vec3d{10, 20, 30}));
  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

// Issue 12: an anatomical space says which index axis points to the head: index z along the
// space's superior third axis, towards it or (a negative direction) away; other spaces and
// headers without one say nothing.
TEST(NrrdHeader, AnAnatomicalSpaceGivesTheUpAxis) {
  ScratchDir scratch(scratchName("nrrd"));
  const std::vector<double> values = sampleValues(ScalarType::kU8, kDims.volume());
  auto upOf = [&](const std::string& fields) {
    const std::string path = scratch.file("up.nrrd");
    writeFile(path, "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 3 4 5\n" + fields +
                        "encoding: raw\n\n" +
                        encodeVoxels(values, ScalarType::kU8, Endian::kLittle));
    return readNrrdHeader(path).info.upAxis;
  };
  EXPECT_EQ(upOf("space: left-posterior-superior\nspace directions: (1,0,0) (0,1,0) (0,0,2)\n"),
            "+z");
  EXPECT_EQ(upOf("space: RAS\nspace directions: (-1,0,0) (0,-1,0) (0,0,-2)\n"), "-z");
  EXPECT_EQ(upOf("space: scanner-xyz\nspace directions: (1,0,0) (0,1,0) (0,0,1)\n"), "");
  EXPECT_EQ(upOf("spacings: 1 1 1\n"), "");
}

TEST(NrrdHeader, FourDimensionsWithALeadingAxisOfOne) {
  ScratchDir scratch(scratchName("nrrd"));
  const std::vector<double> values = sampleValues(ScalarType::kI16, kDims.volume());
  const std::string path = scratch.file("four.nrrd");
  writeFile(
      path,
      "NRRD0004\ntype: int16_t\ndimension: 4\nsizes: 1 3 4 5\nendian: little\n"
      "space dimension: 3\nspace directions: none (2,0,0) (0,3,0) (0,0,4)\nencoding: raw\n\n" +
          encodeVoxels(values, ScalarType::kI16, Endian::kLittle));
  const RawLayout layout = readNrrdHeader(path);
  EXPECT_EQ(layout.info.dims, kDims);
  EXPECT_EQ(layout.info.spacing, (Vec3d{2, 3, 4}));
  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

TEST(NrrdHeader, ByteSkipMinusOneFindsTheDataAtTheEnd) {
  ScratchDir scratch(scratchName("nrrd"));
  const std::vector<double> values = sampleValues(ScalarType::kF32, kDims.volume());
  const std::string data = encodeVoxels(values, ScalarType::kF32, Endian::kBig);
  writeFile(scratch.file("scan.dat"), std::string(123, 'x') + data);
  const std::string path = scratch.file("scan.nhdr");
  writeFile(path,
            "NRRD0003\ntype: float\ndimension: 3\nsizes: 3 4 5\nendian: big\nencoding: raw\n"
            "byte skip: -1\ndata file: scan.dat");  // a detached header may end with the file
  const RawLayout layout = readNrrdHeader(path);
  EXPECT_EQ(layout.offset, 123u);
  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

TEST(NrrdHeader, LineSkipThenByteSkip) {
  ScratchDir scratch(scratchName("nrrd"));
  const std::vector<double> values = sampleValues(ScalarType::kU16, kDims.volume());
  const std::string data = encodeVoxels(values, ScalarType::kU16, Endian::kLittle);
  writeFile(scratch.file("scan.dat"), "first text line\nsecond\n" + std::string(7, '\0') + data);
  const std::string path = scratch.file("scan.nhdr");
  writeFile(path,
            "NRRD0004\r\ntype: ushort\r\ndimension: 3\r\nsizes: 3 4 5\r\nendian: little\r\n"
            "encoding: raw\r\nline skip: 2\r\nbyte skip: 7\r\ndatafile: ./scan.dat\r\n");
  const RawLayout layout = readNrrdHeader(path);
  EXPECT_EQ(layout.offset, 16u + 7u + 7u);
  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

TEST(NrrdHeader, GzipByteSkipCountsDecompressedBytes) {
  ScratchDir scratch(scratchName("nrrd"));
  const std::vector<double> values = sampleValues(ScalarType::kI32, kDims.volume());
  const std::string data =
      std::string(10, '\x7f') + encodeVoxels(values, ScalarType::kI32, Endian::kBig);
  const std::string path = scratch.file("skip.nrrd");
  const std::string header =
      "NRRD0004\ntype: int32\ndimension: 3\nsizes: 3 4 5\nendian: big\nencoding: gzip\n"
      "byte skip: 10\n\n";
  writeFile(path, header + gzipBytes(data));
  const RawLayout layout = readNrrdHeader(path);
  EXPECT_EQ(layout.compressedOffset, header.size());
  EXPECT_EQ(layout.offset, 10u);
  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

TEST(NrrdHeader, NanSpacingMeansUnknown) {
  ScratchDir scratch(scratchName("nrrd"));
  const std::string path = scratch.file("nan.nrrd");
  writeFile(path,
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1 1 1\nspacings: nan 2 NaN\n"
            "encoding: raw\n\nx");
  EXPECT_EQ(readNrrdHeader(path).info.spacing, (Vec3d{1, 2, 1}));
}

TEST(NrrdHeader, TruncatedAttachedDataIsCaughtWhenOpening) {
  ScratchDir scratch(scratchName("nrrd"));
  const std::string path = scratch.file("short.nrrd");
  writeFile(path, "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 3 4 5\nencoding: raw\n\n" +
                      std::string(59, 'a'));
  const RawLayout layout = readNrrdHeader(path);
  EXPECT_TRUE(throwsInputError([&] { openRawVolume(layout, scratch.path().string()); },
                               {path, "truncated"}));
}

// Issue 13: attached data longer than the header says, and a gzip stream that inflates to more,
// were accepted; like INR's, they are refused with the byte counts.
TEST(NrrdHeader, AttachedOrGzipDataLongerThanTheHeaderSaysIsRefused) {
  ScratchDir scratch(scratchName("nrrd"));
  const std::string header = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 3 4 5\nencoding: ";
  const std::string longer = scratch.file("longer.nrrd");
  writeFile(longer, header + "raw\n\n" + std::string(60 + 7, 'a'));
  EXPECT_TRUE(
      throwsInputError([&] { openRawVolume(readNrrdHeader(longer), scratch.path().string()); },
                       {longer, "does not match the dimensions"}));
  const std::string inflates = scratch.file("inflates.nrrd");
  writeFile(inflates, header + "gzip\n\n" + gzipBytes(std::string(10 << 20, 'a')));
  EXPECT_TRUE(
      throwsInputError([&] { openRawVolume(readNrrdHeader(inflates), scratch.path().string()); },
                       {inflates, "more data than the dimensions describe"}));
  // Exactly the volume still reads.
  const std::string exact = scratch.file("exact.nrrd");
  writeFile(exact, header + "gzip\n\n" + gzipBytes(std::string(60, 'a')));
  EXPECT_NO_THROW(openRawVolume(readNrrdHeader(exact), scratch.path().string()));
}

// Issue 13: a gzip body of a kilobyte may declare terabytes; the spool's free space is checked
// before anything is written, and the message says what would be needed.
TEST(NrrdHeader, AGzipVolumeLargerThanTheSpoolsFreeSpaceIsRefusedFirst) {
  ScratchDir scratch(scratchName("nrrd"));
  const std::string path = scratch.file("huge.nrrd");
  writeFile(path,
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 60000 60000 60000\n"
            "encoding: gzip\n\n" +
                gzipBytes(std::string(1000, '\0')));
  const auto before = std::filesystem::space(scratch.path());
  ASSERT_LT(before.available, std::uint64_t{216000} * 1000000000) << "a disk of 216 TB free";
  try {
    openRawVolume(readNrrdHeader(path), scratch.path().string());
    FAIL() << "spooled 196 TiB";
  } catch (const ResourceError& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find(path), std::string::npos) << message;
    EXPECT_NE(message.find("its voxels (196.45 TiB) must be spooled to " + scratch.path().string() +
                           ", which has only"),
              std::string::npos)
        << message;
  }
  // Nothing was left in the spool folder.
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(scratch.path()), {}), 1);
}

// ---------------------------------------------------------------------------------------------
// Malformed headers: each throws InputError naming the file and the problem.

const std::string kGood = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n";

std::string withField(const std::string& replaced, const std::string& replacement) {
  std::string header = kGood;
  const std::size_t at = header.find(replaced);
  EXPECT_NE(at, std::string::npos) << replaced;
  header.replace(at, replaced.size(), replacement);
  return header + "\n" + std::string(8, 'v');
}

const MalformedFileCase kMalformed[] = {
    {"BinaryFile", randomBytes(3 << 20, 1), "does not start with \"NRRD000N\""},
    {"EmptyFile", "", "does not start with \"NRRD000N\""},
    {"UnknownVersion", "NRRD0009\n" + kGood.substr(9) + "\n",
     "unsupported NRRD magic \"NRRD0009\""},
    {"BinaryAfterMagic", "NRRD0004\n" + randomBytes(3 << 20, 2), "expected \"field: value\""},
    {"HeaderNeverEnds", "NRRD0004\n" + std::string(3 << 20, '#'),
     "does not end within its first 1 MiB"},
    {"NoBlankLineAndNoDataFile", kGood, "no 'data file' field"},
    {"LineWithoutColon", withField("encoding: raw", "encoding raw"),
     "line 5: expected \"field: value\""},
    {"DuplicateField", withField("encoding: raw", "encoding: raw\nencoding: raw"),
     "field 'encoding' appears twice (lines 5 and 6)"},
    {"MissingType", withField("type: uchar\n", ""), "required field 'type' is missing"},
    {"UnknownType", withField("type: uchar", "type: quaternion"), "unknown type \"quaternion\""},
    {"Int64Type", withField("type: uchar", "type: long long int"), "64-bit integer voxels"},
    {"UInt64Type", withField("type: uchar", "type: uint64_t"), "64-bit integer voxels"},
    {"MissingDimension", withField("dimension: 3\n", ""), "required field 'dimension' is missing"},
    {"NonNumericDimension", withField("dimension: 3", "dimension: three"),
     "field 'dimension' (line 3): expected an integer, got \"three\""},
    {"TwoDimensions", withField("dimension: 3\nsizes: 2 2 2", "dimension: 2\nsizes: 2 2"),
     "not 2-D"},
    {"FourDimensionsWithAVector",
     withField("dimension: 3\nsizes: 2 2 2", "dimension: 4\nsizes: 3 2 2 2"),
     "the first of 4 axes has size 3"},
    {"MissingSizes", withField("sizes: 2 2 2\n", ""), "required field 'sizes' is missing"},
    {"TooFewSizes", withField("sizes: 2 2 2", "sizes: 2 2"),
     "field 'sizes' (line 4): expected 3 sizes"},
    {"NonNumericSize", withField("sizes: 2 2 2", "sizes: 2 x 2"),
     "\"x\" is not a positive integer"},
    {"ZeroSize", withField("sizes: 2 2 2", "sizes: 2 0 2"), "\"0\" is not a positive integer"},
    {"AbsurdSize", withField("sizes: 2 2 2", "sizes: 2 2 99999999999999"), "out of range"},
    {"OverflowingSizes",
     withField("sizes: 2 2 2", "sizes: 1099511627776 1099511627776 1099511627776"), "overflows"},
    {"MissingEncoding", withField("encoding: raw\n", ""), "required field 'encoding' is missing"},
    {"AsciiEncoding", withField("encoding: raw", "encoding: ascii"),
     "encoding \"ascii\" is not supported"},
    {"Bzip2Encoding", withField("encoding: raw", "encoding: bzip2"),
     "encoding \"bzip2\" is not supported"},
    {"MissingEndian", withField("type: uchar", "type: short"), "field 'endian' is missing"},
    {"BadEndian", withField("encoding: raw", "encoding: raw\nendian: middle"),
     "expected \"little\" or \"big\", got \"middle\""},
    {"NonNumericSpacing", withField("encoding: raw", "encoding: raw\nspacings: 1 abc 1"),
     "\"abc\" is not a number"},
    {"ZeroSpacing", withField("encoding: raw", "encoding: raw\nspacings: 1 0 1"),
     "must be finite and non-zero"},
    {"RotatedDirections",
     withField("encoding: raw",
               "encoding: raw\nspace directions: (0.7,0.7,0) (-0.7,0.7,0) (0,0,1)"),
     "only axis-aligned volumes"},
    {"PermutedDirections",
     withField("encoding: raw", "encoding: raw\nspace directions: (0,1,0) (1,0,0) (0,0,1)"),
     "axis x points along \"(0,1,0)\""},
    {"TwoDimensionalDirection",
     withField("encoding: raw", "encoding: raw\nspace directions: (1,0) (0,1) (0,0)"),
     "is not a 3-D vector"},
    {"SpacingsAndDirections",
     withField("encoding: raw",
               "encoding: raw\nspacings: 1 1 1\nspace directions: (1,0,0) (0,1,0) (0,0,1)"),
     "both 'spacings' (line 6) and 'space directions' (line 7)"},
    {"FourDimensionalSpace", withField("encoding: raw", "encoding: raw\nspace dimension: 4"),
     "kinvis needs a 3-D space, not 4-D"},
    {"BadOrigin", withField("encoding: raw", "encoding: raw\nspace origin: (1,2)"),
     "field 'space origin' (line 6): expected \"(x,y,z)\""},
    {"NonNumericByteSkip", withField("encoding: raw", "encoding: raw\nbyte skip: lots"),
     "field 'byte skip' (line 6): expected an integer"},
    {"NegativeByteSkip", withField("encoding: raw", "encoding: raw\nbyte skip: -2"),
     "must be -1 or more"},
    {"ByteSkipMinusOneWithGzip", withField("encoding: raw", "encoding: gzip\nbyte skip: -1"),
     "valid only with raw encoding"},
    {"LineSkipPastTheEnd", withField("encoding: raw", "encoding: raw\nline skip: 1"),
     "field 'line skip' (line 6): the data file ends before the lines to skip do"},
    {"DataEndsBeforeByteSkipMinusOne",
     "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 9 9 9\nencoding: raw\nbyte skip: -1\n\nabc",
     "fewer than the 729 bytes"},
    {"MissingDataFile", withField("encoding: raw", "encoding: raw\ndata file: nowhere.raw"),
     "nowhere.raw\" does not exist"},
    {"DataFileList", withField("encoding: raw", "encoding: raw\ndata file: LIST\na.raw\nb.raw"),
     "list of data files"},
    {"NumberedDataFiles",
     withField("encoding: raw", "encoding: raw\ndata file: slice%03d.raw 1 10 1"),
     "numbered lists of data files"},
};

class NrrdMalformed : public ::testing::TestWithParam<MalformedFileCase> {};

TEST_P(NrrdMalformed, ThrowsInputErrorNamingFileAndProblem) {
  ScratchDir scratch(scratchName("nrrd"));
  const std::string path = scratch.file("bad.nrrd");
  writeFile(path, GetParam().content);
  EXPECT_TRUE(throwsInputError([&] { readNrrdHeader(path); }, {path, GetParam().expected}));
}

INSTANTIATE_TEST_SUITE_P(Nrrd, NrrdMalformed, ::testing::ValuesIn(kMalformed), NameOfCase());

TEST(NrrdHeader, MissingFileThrowsInputError) {
  EXPECT_TRUE(throwsInputError([] { readNrrdHeader("/nonexistent/volume.nrrd"); },
                               {"/nonexistent/volume.nrrd", "cannot open"}));
}

}  // namespace
}  // namespace kinvis
