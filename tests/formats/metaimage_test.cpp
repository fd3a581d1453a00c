#include "formats/metaimage.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

#include "formats/volume.h"
#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

using testing::encodeVoxels;
using testing::MalformedFileCase;
using testing::NameOfCase;
using testing::randomBytes;
using testing::sampleValues;
using testing::ScratchDir;
using testing::scratchName;
using testing::throwsInputError;
using testing::voxelsEqual;
using testing::writeFile;
using testing::zlibBytes;

constexpr Index3 kDims{3, 4, 5};  // not a cube, so a swapped axis shows

// ---------------------------------------------------------------------------------------------
// Round trips: every element type, both byte orders, LOCAL and detached, raw and zlib.

struct MetaImageRoundTripCase {
  const char* name;
  const char* elementType;
  ScalarType type;
  Endian endian;
  bool local;       // .mha with ElementDataFile = LOCAL, or .mhd with a separate file
  bool compressed;  // CompressedData = True: a zlib stream
  const char* byteOrderKey;
  const char* spacingKey;
  const char* originKey;
};
// Names the case in gtest output instead of dumping its bytes.
void PrintTo(const MetaImageRoundTripCase& c, std::ostream* out) {
  *out << c.name;
}

const MetaImageRoundTripCase kRoundTrips[] = {
    {"uchar_local_raw", "MET_UCHAR", ScalarType::kU8, Endian::kLittle, true, false,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Offset"},
    {"uchar_detached_zlib", "MET_UCHAR", ScalarType::kU8, Endian::kLittle, false, true,
     "ElementByteOrderMSB", "ElementSize", "Origin"},
    {"char_local_zlib", "MET_CHAR", ScalarType::kI8, Endian::kBig, true, true,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Position"},
    {"ushort_msb_local_raw", "MET_USHORT", ScalarType::kU16, Endian::kBig, true, false,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Offset"},
    {"ushort_lsb_detached_zlib", "MET_USHORT", ScalarType::kU16, Endian::kLittle, false, true,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Offset"},
    {"short_msb_detached_raw", "MET_SHORT", ScalarType::kI16, Endian::kBig, false, false,
     "ElementByteOrderMSB", "ElementSpacing", "Origin"},
    {"short_lsb_local_zlib", "MET_SHORT", ScalarType::kI16, Endian::kLittle, true, true,
     "ElementByteOrderMSB", "ElementSize", "Offset"},
    {"uint_msb_local_zlib", "MET_UINT", ScalarType::kU32, Endian::kBig, true, true,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Offset"},
    {"uint_lsb_detached_raw", "MET_UINT", ScalarType::kU32, Endian::kLittle, false, false,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Offset"},
    {"int_lsb_local_raw", "MET_INT", ScalarType::kI32, Endian::kLittle, true, false,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Offset"},
    {"int_msb_detached_zlib", "MET_INT", ScalarType::kI32, Endian::kBig, false, true,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Offset"},
    {"float_lsb_local_raw", "MET_FLOAT", ScalarType::kF32, Endian::kLittle, true, false,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Offset"},
    {"float_msb_local_zlib", "MET_FLOAT", ScalarType::kF32, Endian::kBig, true, true,
     "ElementByteOrderMSB", "ElementSpacing", "Offset"},
    {"float_msb_detached_raw", "MET_FLOAT", ScalarType::kF32, Endian::kBig, false, false,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Offset"},
    {"double_msb_detached_raw", "MET_DOUBLE", ScalarType::kF64, Endian::kBig, false, false,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Offset"},
    {"double_lsb_local_zlib", "MET_DOUBLE", ScalarType::kF64, Endian::kLittle, true, true,
     "BinaryDataByteOrderMSB", "ElementSpacing", "Offset"},
};

class MetaImageRoundTrip : public ::testing::TestWithParam<MetaImageRoundTripCase> {};

TEST_P(MetaImageRoundTrip, ReadsEveryVoxel) {
  const MetaImageRoundTripCase& c = GetParam();
  ScratchDir scratch(scratchName("metaimage"));
  const std::vector<double> values = sampleValues(c.type, kDims.volume());
  std::string data = encodeVoxels(values, c.type, c.endian);
  if (c.compressed) data = zlibBytes(data);

  std::string header = "ObjectType = Image\nNDims = 3\nDimSize = 3 4 5\nElementType = " +
                       std::string(c.elementType) + "\n" + c.spacingKey + " = 0.5 1.25 2\n" +
                       c.originKey + " = 1.5 -2 3\nBinaryData = True\n" + c.byteOrderKey + " = " +
                       (c.endian == Endian::kBig ? "True" : "False") +
                       "\nCompressedData = " + (c.compressed ? "True" : "False") +
                       "\nCompressedDataSize = " + std::to_string(data.size()) +
                       "\nTransformMatrix = 1 0 0 0 1 0 0 0 1\nElementNumberOfChannels = 1\n"
                       "AnatomicalOrientation = RAI\n";
  const std::string headerPath = scratch.file(c.local ? "volume.mha" : "volume.mhd");
  const std::string dataName = c.compressed ? "volume.zraw" : "volume.raw";
  if (c.local) {
    header += "ElementDataFile = LOCAL\n";
    writeFile(headerPath, header + data);
  } else {
    writeFile(headerPath, header + "ElementDataFile = " + dataName + "\n");
    writeFile(scratch.file(dataName), data);
  }

  const RawLayout layout = readMetaImageHeader(headerPath);
  EXPECT_EQ(layout.info.dims, kDims);
  EXPECT_EQ(layout.info.type, c.type);
  EXPECT_EQ(layout.info.spacing, (Vec3d{0.5, 1.25, 2.0}));
  EXPECT_EQ(layout.info.origin, (Vec3d{1.5, -2.0, 3.0}));
  EXPECT_EQ(layout.info.description, headerPath);
  EXPECT_EQ(layout.endian, c.endian);
  EXPECT_EQ(layout.zlib, c.compressed);
  EXPECT_FALSE(layout.gzip);
  EXPECT_EQ(layout.dataPath, c.local ? headerPath : scratch.file(dataName));
  const std::uint64_t dataStart = c.local ? header.size() : 0;
  EXPECT_EQ(c.compressed ? layout.compressedOffset : layout.offset, dataStart);

  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

INSTANTIATE_TEST_SUITE_P(MetaImage, MetaImageRoundTrip, ::testing::ValuesIn(kRoundTrips),
                         NameOfCase());

// ---------------------------------------------------------------------------------------------
// Other accepted headers.

TEST(MetaImageHeader, HeaderSizeSkipsBytesOfTheDataFile) {
  ScratchDir scratch(scratchName("metaimage"));
  const std::vector<double> values = sampleValues(ScalarType::kI16, kDims.volume());
  writeFile(
      scratch.file("scan.raw"),
      std::string(40, 'h') + encodeVoxels(values, ScalarType::kI16, Endian::kLittle) + "tail");
  const std::string path = scratch.file("scan.mhd");
  writeFile(path,
            "NDims = 3\r\nDimSize = 3 4 5\r\nElementType = MET_SHORT\r\nHeaderSize = 40\r\n"
            "ElementDataFile = scan.raw\r\n");
  const RawLayout layout = readMetaImageHeader(path);
  EXPECT_EQ(layout.offset, 40u);
  EXPECT_EQ(layout.info.spacing, (Vec3d{1, 1, 1}));
  EXPECT_EQ(layout.endian, Endian::kLittle);
  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

TEST(MetaImageHeader, HeaderSizeMinusOneFindsTheDataAtTheEnd) {
  ScratchDir scratch(scratchName("metaimage"));
  const std::vector<double> values = sampleValues(ScalarType::kF32, kDims.volume());
  writeFile(scratch.file("scan.raw"),
            std::string(77, 'h') + encodeVoxels(values, ScalarType::kF32, Endian::kBig));
  const std::string path = scratch.file("scan.mhd");
  writeFile(path,
            "NDims = 3\nDimSize = 3 4 5\nElementType = MET_FLOAT\nElementByteOrderMSB = True\n"
            "HeaderSize = -1\nElementDataFile = scan.raw");  // no final newline
  const RawLayout layout = readMetaImageHeader(path);
  EXPECT_EQ(layout.offset, 77u);
  auto volume = openRawVolume(layout, scratch.path().string());
  EXPECT_TRUE(voxelsEqual(*volume, values));
}

TEST(MetaImageHeader, FlippedAxesAreAccepted) {
  ScratchDir scratch(scratchName("metaimage"));
  const std::string path = scratch.file("flip.mha");
  writeFile(path,
            "NDims = 3\nDimSize = 1 1 1\nElementType = MET_UCHAR\n"
            "TransformMatrix = -1 0 0 0 1 1e-9 0 0 -1\nElementDataFile = LOCAL\nx");
  EXPECT_EQ(readMetaImageHeader(path).info.dims, (Index3{1, 1, 1}));
}

// Issue 12: AnatomicalOrientation in ITK's convention (each letter the side an axis runs from)
// gives the axis towards the head.
TEST(MetaImageHeader, AnatomicalOrientationGivesTheUpAxis) {
  ScratchDir scratch(scratchName("metaimage"));
  const std::string path = scratch.file("up.mha");
  auto upOf = [&](const std::string& orientation) {
    writeFile(path, "NDims = 3\nDimSize = 1 1 1\nElementType = MET_UCHAR\n" + orientation +
                        "ElementDataFile = LOCAL\nx");
    return readMetaImageHeader(path).info.upAxis;
  };
  EXPECT_EQ(upOf("AnatomicalOrientation = RAI\n"), "+z");
  EXPECT_EQ(upOf("AnatomicalOrientation = LPS\n"), "-z");
  EXPECT_EQ(upOf("AnatomicalOrientation = SAR\n"), "-x");
  EXPECT_EQ(upOf("AnatomicalOrientation = ???\n"), "");
  EXPECT_EQ(upOf(""), "");
}

// Issue 13: LOCAL data longer than DimSize says is refused, as INR's is.
TEST(MetaImageHeader, LocalDataLongerThanTheHeaderSaysIsRefused) {
  ScratchDir scratch(scratchName("metaimage"));
  const std::string path = scratch.file("longer.mha");
  writeFile(path,
            "NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\n"
            "ElementDataFile = LOCAL\n" +
                std::string(8 + 5, 'x'));
  EXPECT_TRUE(
      throwsInputError([&] { openRawVolume(readMetaImageHeader(path), scratch.path().string()); },
                       {path, "does not match the dimensions"}));
}

// A header for 10 x 10 x 10 bytes stored as a zlib stream right after it.
const std::string kZlibCubeHeader =
    "NDims = 3\nDimSize = 10 10 10\nElementType = MET_UCHAR\nCompressedData = True\n"
    "ElementDataFile = LOCAL\n";

TEST(MetaImageHeader, CorruptZlibDataIsCaughtWhenOpening) {
  ScratchDir scratch(scratchName("metaimage"));
  const std::string path = scratch.file("corrupt.mha");
  std::string data = zlibBytes(std::string(1000, 'a'));
  data[1] = static_cast<char>(data[1] ^ 1);  // breaks the zlib header's check bits
  writeFile(path, kZlibCubeHeader + data);
  const RawLayout layout = readMetaImageHeader(path);
  EXPECT_TRUE(throwsInputError([&] { openRawVolume(layout, scratch.path().string()); },
                               {path, "corrupt zlib data"}));
}

TEST(MetaImageHeader, TruncatedZlibDataIsCaughtWhenOpening) {
  ScratchDir scratch(scratchName("metaimage"));
  const std::string path = scratch.file("short.mha");
  const std::string data = zlibBytes(std::string(999, 'a'));
  writeFile(path, kZlibCubeHeader + data);
  const RawLayout layout = readMetaImageHeader(path);
  EXPECT_TRUE(throwsInputError([&] { openRawVolume(layout, scratch.path().string()); },
                               {path, "truncated: got 999 of 1000 bytes"}));
}

// ---------------------------------------------------------------------------------------------
// Malformed headers: each throws InputError naming the file and the problem.

const std::string kGood =
    "ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\n"
    "ElementDataFile = LOCAL\n";

std::string withKey(const std::string& replaced, const std::string& replacement) {
  std::string header = kGood;
  const std::size_t at = header.find(replaced);
  EXPECT_NE(at, std::string::npos) << replaced;
  header.replace(at, replaced.size(), replacement);
  return header + std::string(8, 'v');
}

const MalformedFileCase kMalformed[] = {
    {"BinaryFile", randomBytes(3 << 20, 1), "line 1: expected \"Key = Value\""},
    {"EmptyFile", "", "ends without an ElementDataFile line"},
    {"NoElementDataFile", kGood.substr(0, kGood.find("ElementDataFile")),
     "ends without an ElementDataFile line"},
    {"HeaderNeverEnds", "NDims = 3\nComment = " + std::string(3 << 20, 'c'),
     "does not end within its first 1 MiB"},
    {"LineWithoutEquals", withKey("NDims = 3", "NDims 3"), "line 2: expected \"Key = Value\""},
    {"DuplicateKey", withKey("NDims = 3", "NDims = 3\nNDims = 3"),
     "key 'NDims' appears twice (lines 2 and 3)"},
    {"NotAnImage", withKey("ObjectType = Image", "ObjectType = Mesh"), "\"Mesh\" is not an image"},
    {"MissingNDims", withKey("NDims = 3\n", ""), "required key 'NDims' is missing"},
    {"NonNumericNDims", withKey("NDims = 3", "NDims = three"),
     "key 'NDims' (line 2): expected an integer, got \"three\""},
    {"TwoDimensions", withKey("NDims = 3\nDimSize = 2 2 2", "NDims = 2\nDimSize = 2 2"), "not 2-D"},
    {"MissingDimSize", withKey("DimSize = 2 2 2\n", ""), "required key 'DimSize' is missing"},
    {"TooFewSizes", withKey("DimSize = 2 2 2", "DimSize = 2 2"),
     "key 'DimSize' (line 3): expected 3 sizes"},
    {"NonNumericSize", withKey("DimSize = 2 2 2", "DimSize = 2 two 2"),
     "\"two\" is not a positive integer"},
    {"NegativeSize", withKey("DimSize = 2 2 2", "DimSize = 2 -2 2"),
     "\"-2\" is not a positive integer"},
    {"AbsurdSize", withKey("DimSize = 2 2 2", "DimSize = 2 2 99999999999999"), "out of range"},
    {"OverflowingSizes",
     withKey("DimSize = 2 2 2", "DimSize = 1099511627776 1099511627776 1099511627776"),
     "overflows"},
    {"MissingElementType", withKey("ElementType = MET_UCHAR\n", ""),
     "required key 'ElementType' is missing"},
    {"UnknownElementType", withKey("MET_UCHAR", "MET_QUATERNION"),
     "element type \"MET_QUATERNION\" is not supported"},
    {"Int64ElementType", withKey("MET_UCHAR", "MET_LONG_LONG"), "64-bit integer voxels"},
    {"ThreeChannels", withKey("ElementType", "ElementNumberOfChannels = 3\nElementType"),
     "scalar volumes (1 channel)"},
    {"AsciiData", withKey("ElementType", "BinaryData = False\nElementType"),
     "ASCII voxel data is not supported"},
    {"NonNumericSpacing", withKey("ElementType", "ElementSpacing = 1 x 1\nElementType"),
     "key 'ElementSpacing' (line 4): \"x\" is not a finite number"},
    {"TwoSpacings", withKey("ElementType", "ElementSize = 1 1\nElementType"),
     "key 'ElementSize' (line 4): expected 3 numbers"},
    {"ZeroSpacing", withKey("ElementType", "ElementSpacing = 1 0 1\nElementType"),
     "spacings must be positive"},
    {"InfiniteOrigin", withKey("ElementType", "Offset = 0 inf 0\nElementType"),
     "\"inf\" is not a finite number"},
    {"RotatedVolume", withKey("ElementType", "TransformMatrix = 0 1 0 1 0 0 0 0 1\nElementType"),
     "the volume is rotated"},
    {"BadByteOrder", withKey("ElementType", "BinaryDataByteOrderMSB = Maybe\nElementType"),
     "expected True or False, got \"Maybe\""},
    {"BadCompressedFlag", withKey("ElementType", "CompressedData = zip\nElementType"),
     "key 'CompressedData' (line 4): expected True or False"},
    {"NonNumericHeaderSize", withKey("ElementType", "HeaderSize = some\nElementType"),
     "key 'HeaderSize' (line 4): expected an integer"},
    {"NegativeHeaderSize", withKey("ElementType", "HeaderSize = -5\nElementType"),
     "must be -1 or more"},
    {"HeaderSizeMinusOneWithCompression",
     withKey("ElementType", "CompressedData = True\nHeaderSize = -1\nElementType"),
     "valid only for uncompressed data"},
    {"DataEndsBeforeHeaderSizeMinusOne",
     withKey("DimSize = 2 2 2", "DimSize = 9 9 9\nHeaderSize = -1"), "fewer than the 729 bytes"},
    {"MissingDataFile", withKey("LOCAL", "nowhere.raw"), "nowhere.raw\" does not exist"},
    {"EmptyDataFile", withKey("LOCAL", ""), "no file name is given"},
    {"DataFileList", withKey("LOCAL", "LIST"), "lists of data files are not supported"},
    {"NumberedDataFiles", withKey("LOCAL", "slice%03d.raw 1 10 1"),
     "lists of data files are not supported"},
};

class MetaImageMalformed : public ::testing::TestWithParam<MalformedFileCase> {};

TEST_P(MetaImageMalformed, ThrowsInputErrorNamingFileAndProblem) {
  ScratchDir scratch(scratchName("metaimage"));
  const std::string path = scratch.file("bad.mha");
  writeFile(path, GetParam().content);
  EXPECT_TRUE(throwsInputError([&] { readMetaImageHeader(path); }, {path, GetParam().expected}));
}

INSTANTIATE_TEST_SUITE_P(MetaImage, MetaImageMalformed, ::testing::ValuesIn(kMalformed),
                         NameOfCase());

TEST(MetaImageHeader, MissingFileThrowsInputError) {
  EXPECT_TRUE(throwsInputError([] { readMetaImageHeader("/nonexistent/volume.mhd"); },
                               {"/nonexistent/volume.mhd", "cannot open"}));
}

}  // namespace
}  // namespace kinvis
