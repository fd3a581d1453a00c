#include "formats/ply_layout.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "base/error.h"
#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

// What readMesh makes of PLY files, good and bad, is tested in mesh_reader_test.cpp; here the
// layout the header check returns and the data check on its own.

namespace kinvis {
namespace {

using testing::ScratchDir;
using testing::scratchName;
using testing::throwsInputError;
using testing::writeFile;

const char* const kTriangleHeader =
    "ply\nformat %s 1.0\ncomment one triangle\nelement vertex 3\nproperty float x\n"
    "property float y\nproperty float z\nelement face 1\nproperty list %s int vertex_indices\n"
    "element camera 2\nproperty float view\nend_header\n";

std::string triangleHeader(const std::string& format, const std::string& countType = "uchar") {
  char text[512];
  std::snprintf(text, sizeof text, kTriangleHeader, format.c_str(), countType.c_str());
  return text;
}

PlyLayout layoutOf(const std::string& path, const std::string& bytes) {
  writeFile(path, bytes);
  return checkPlyHeader(path, path, bytes.size());
}

TEST(PlyLayout, ReadsTheElementsAndTheirPropertiesInOrder) {
  ScratchDir scratch(scratchName("ply"));
  const std::string header = triangleHeader("binary_big_endian", "ushort");
  const PlyLayout layout =
      layoutOf(scratch.file("t.ply"), header + std::string(36 + 2 + 12 + 8, '\0'));
  EXPECT_EQ(layout.encoding, PlyEncoding::kBinaryBigEndian);
  ASSERT_EQ(layout.elements.size(), 3u);
  EXPECT_EQ(layout.elements[0].name, "vertex");
  EXPECT_EQ(layout.elements[0].count, 3u);
  ASSERT_EQ(layout.elements[0].properties.size(), 3u);
  EXPECT_EQ(layout.elements[0].properties[2].name, "z");
  EXPECT_FALSE(layout.elements[0].properties[2].list);
  EXPECT_EQ(layout.elements[0].properties[2].type, ScalarType::kF32);
  ASSERT_EQ(layout.elements[1].properties.size(), 1u);
  const PlyProperty& corners = layout.elements[1].properties[0];
  EXPECT_TRUE(corners.list);
  EXPECT_EQ(corners.countType, ScalarType::kU16);
  EXPECT_EQ(corners.type, ScalarType::kI32);
  EXPECT_EQ(corners.name, "vertex_indices");
  EXPECT_TRUE(layout.elements[0].readByAssimp);
  EXPECT_TRUE(layout.elements[1].readByAssimp);
  EXPECT_FALSE(layout.elements[2].readByAssimp);
  EXPECT_EQ(layout.headerEnd, header.size() - 11);
  EXPECT_EQ(layout.dataBegin, header.size());
}

// assimp's ascii lines begin past the character that ended "end_header": the '\r' of "\r\n",
// whose '\n' its next line read passes over.
TEST(PlyLayout, AsciiLinesBeginPastTheEndHeaderLinesFirstLineEnd) {
  ScratchDir scratch(scratchName("ply"));
  const std::string data = "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n5\n6\n";
  const std::string header = triangleHeader("ascii");
  const PlyLayout lf = layoutOf(scratch.file("lf.ply"), header + data);
  EXPECT_EQ(lf.encoding, PlyEncoding::kAscii);
  EXPECT_EQ(lf.linesBegin, header.size());
  EXPECT_EQ(lf.linesBeginNumber, 13u);
  EXPECT_TRUE(lf.endsWithLineFeed);

  std::string windows = header;
  windows.insert(windows.size() - 1, "\r");
  const PlyLayout crlf = layoutOf(scratch.file("crlf.ply"), windows + data.substr(0, 29));
  EXPECT_EQ(crlf.dataBegin, windows.size());
  EXPECT_EQ(crlf.linesBegin, windows.size() - 1);
  EXPECT_EQ(crlf.linesBeginNumber, 12u);  // the '\n' of "end_header\r\n" is still to come
  EXPECT_FALSE(crlf.endsWithLineFeed);
  EXPECT_NO_THROW(checkPlyData("crlf.ply", scratch.file("crlf.ply"), crlf));
}

// assimp reads none of the instances of an element it does not know (its count, read from
// the start of its name, is 0), so their data is not checked.
TEST(PlyLayout, AnElementAssimpDoesNotKnowIsNotRead) {
  ScratchDir scratch(scratchName("ply"));
  const std::string path = scratch.file("t.ply");
  const PlyLayout layout =
      layoutOf(path, triangleHeader("ascii") + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\nfront\nleft side\n");
  EXPECT_NO_THROW(checkPlyData(path, path, layout));
  const PlyLayout cutShort =
      layoutOf(path, triangleHeader("ascii") + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\nfront\n");
  EXPECT_NO_THROW(checkPlyData(path, path, cutShort));
  const std::string header = triangleHeader("binary_little_endian");
  const PlyLayout binary = layoutOf(path, header + std::string(36, '\0') + "\3" +
                                              std::string(12, '\0') + "\xff\xff\xff\xff" + "!!!!");
  EXPECT_NO_THROW(checkPlyData(path, path, binary));
}

// assimp looks for the line feed after a '\r', '\0' or '\f' that begins a line without minding
// the end of its buffer.
TEST(PlyLayout, ALineBeginningWithAnotherLineEndIsRefused) {
  ScratchDir scratch(scratchName("ply"));
  const std::string path = scratch.file("t.ply");
  const PlyLayout doubled =
      layoutOf(path, triangleHeader("ascii") + "0 0 0\r\r\n1 0 0\n0 1 0\n3 0 1 2\n5\n6\n");
  EXPECT_TRUE(
      throwsInputError([&] { checkPlyData(path, path, doubled); },
                       {"line 13 holds a line end (\\r\\r)", "convert the file's line ends"}));
  const PlyLayout nul = layoutOf(path, triangleHeader("ascii") + "0 0 0\n" + std::string(1, '\0') +
                                           "\n1 0 0\n0 1 0\n3 0 1 2\n");
  EXPECT_TRUE(
      throwsInputError([&] { checkPlyData(path, path, nul); }, {"line 14 holds a line end (\\0)"}));
}

TEST(PlyLayout, AHeaderLongerThanWhatIsReadIsRefused) {
  ScratchDir scratch(scratchName("ply"));
  const std::string path = scratch.file("t.ply");
  std::string header = triangleHeader("ascii");
  const std::string comment = "comment " + std::string(90, 'x') + "\n";
  while (header.size() < 64 * 1024 - comment.size()) header.insert(4, comment);
  // "end_header" ends exactly at 64 KiB, its line feed just past it.
  header.insert(4, "comment " + std::string(64 * 1024 + 1 - 9 - header.size(), 'y') + "\n");
  ASSERT_EQ(header.size(), 64u * 1024 + 1);
  writeFile(path, header + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  EXPECT_TRUE(throwsInputError([&] { checkPlyHeader(path, path, header.size() + 26); },
                               {"header runs past the first 65536 bytes"}));
}

TEST(PlyLayout, NumbersBeyond32BitsAndBareSignsAreRefused) {
  ScratchDir scratch(scratchName("ply"));
  const std::string path = scratch.file("t.ply");
  const PlyLayout wraps =
      layoutOf(path, triangleHeader("ascii") + "0 0 0\n1 0 0\n0 1 0\n4294967299 0 1 2\n5\n6\n");
  EXPECT_TRUE(throwsInputError([&] { checkPlyData(path, path, wraps); },
                               {"face 0 (line 16) holds \"4294967299\"", "at most 32 bits"}));
  const PlyLayout sign =
      layoutOf(path, triangleHeader("ascii", "char") + "0 0 0\n1 0 0\n0 1 0\n3 0 - 2\n5\n6\n");
  EXPECT_TRUE(throwsInputError([&] { checkPlyData(path, path, sign); },
                               {"face 0 (line 16) holds \"-\" where its \"vertex_indices\""}));
  // What assimp reads of a double, by either name.
  const std::string header =
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty double64 x\n"
      "property float64 y\nend_header\n";
  const PlyLayout doubles = layoutOf(path, header + "1e300 -2.5\n");
  EXPECT_EQ(doubles.elements[0].properties[0].type, ScalarType::kF64);
  EXPECT_NO_THROW(checkPlyData(path, path, doubles));
}

TEST(PlyLayout, AsciiValuesAreReadAsAssimpReadsThem) {
  ScratchDir scratch(scratchName("ply"));
  const std::string path = scratch.file("t.ply");
  const std::string tail = "3 0 1 2\n5\n6\n";
  // Signs, exponents, a comma for the point, nan and inf (which readMesh refuses later on).
  const PlyLayout numbers = layoutOf(
      path, triangleHeader("ascii") + "-0 +1. 2e-3\n1,5 .5E+2 -inf\nNaN infinity 0\n" + tail);
  EXPECT_NO_THROW(checkPlyData(path, path, numbers));
  const PlyLayout exponent =
      layoutOf(path, triangleHeader("ascii") + "0 0 0\n1 0 1e\n0 1 0\n" + tail);
  EXPECT_TRUE(throwsInputError([&] { checkPlyData(path, path, exponent); },
                               {"vertex 1 (line 14) holds \"1e\" where its \"z\""}));
  // Tabs separate as spaces do; values beyond the element's are left alone.
  const PlyLayout tabs =
      layoutOf(path, triangleHeader("ascii") + "0\t0\t0\t7\n1 0 0\n0 1 0\n3\t0 1 2 9 9\n5\n6\n");
  EXPECT_NO_THROW(checkPlyData(path, path, tabs));
}

TEST(PlyLayout, BinaryCountsAreReadInTheFilesByteOrderAndSign) {
  ScratchDir scratch(scratchName("ply"));
  const std::string path = scratch.file("t.ply");
  const std::string vertices(36, '\0'), corners(12, '\0'), cameras(8, '\0');
  // 0x0003 big endian: three corners.
  const PlyLayout good = layoutOf(path, triangleHeader("binary_big_endian", "short") + vertices +
                                            std::string("\0\3", 2) + corners + cameras);
  EXPECT_NO_THROW(checkPlyData(path, path, good));
  // Read little endian, the same bytes count 768 corners.
  const PlyLayout swapped =
      layoutOf(path, triangleHeader("binary_little_endian", "short") + vertices +
                         std::string("\0\3", 2) + corners + cameras);
  EXPECT_TRUE(throwsInputError([&] { checkPlyData(path, path, swapped); },
                               {"face 0", "declares 768 entries", "3072 bytes", "only 20"}));
  const PlyLayout negative = layoutOf(path, triangleHeader("binary_big_endian", "short") +
                                                vertices + "\xff\xfe" + corners + cameras);
  EXPECT_TRUE(throwsInputError([&] { checkPlyData(path, path, negative); },
                               {"face 0", "negative count (-2)"}));
  // The last corner is missing (the cameras, which assimp does not read, are not either).
  const PlyLayout cut = layoutOf(path, triangleHeader("binary_big_endian", "short") + vertices +
                                           std::string("\0\3", 2) + std::string(8, '\0'));
  EXPECT_TRUE(throwsInputError([&] { checkPlyData(path, path, cut); },
                               {"face 0", "declares 3 entries", "only 8 bytes follow"}));
}

}  // namespace
}  // namespace kinvis
