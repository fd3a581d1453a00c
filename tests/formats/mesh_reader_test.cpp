#include "formats/mesh_reader.h"

#include <grp.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <random>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "base/error.h"
#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

using testing::NameOfCase;
using testing::randomBytes;
using testing::ScratchDir;
using testing::scratchName;
using testing::throwsInputError;
using testing::writeFile;

// The unit cube [0, 1]^3 as eight corners and six quads, counter-clockwise seen from outside.
constexpr std::array<std::array<float, 3>, 8> kCorners = {
    {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}}};
constexpr std::array<std::array<int, 4>, 6> kQuads = {
    {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4}, {2, 3, 7, 6}, {0, 4, 7, 3}, {1, 2, 6, 5}}};

// Each quad as two triangles (0, 1, 2) and (0, 2, 3), for the formats without polygons.
std::vector<std::array<int, 3>> cubeTriangles() {
  std::vector<std::array<int, 3>> triangles;
  for (const auto& q : kQuads) {
    triangles.push_back({q[0], q[1], q[2]});
    triangles.push_back({q[0], q[2], q[3]});
  }
  return triangles;
}

std::string coordinates(int corner) {
  const auto& p = kCorners[corner];
  return std::to_string(p[0]) + " " + std::to_string(p[1]) + " " + std::to_string(p[2]);
}

std::string cubeObj() {
  std::string text = "# unit cube\no cube\n";
  for (int v = 0; v < 8; ++v) text += "v " + coordinates(v) + "\n";
  for (const auto& q : kQuads)
    text += "f " + std::to_string(q[0] + 1) + " " + std::to_string(q[1] + 1) + " " +
            std::to_string(q[2] + 1) + " " + std::to_string(q[3] + 1) + "\n";
  return text;
}

std::string cubeOff() {
  std::string text = "OFF\n# unit cube\n8 6 12\n";
  for (int v = 0; v < 8; ++v) text += coordinates(v) + "\n";
  for (const auto& q : kQuads)
    text += "4 " + std::to_string(q[0]) + " " + std::to_string(q[1]) + " " + std::to_string(q[2]) +
            " " + std::to_string(q[3]) + "\n";
  return text;
}

// The same cube with what OFF allows and assimp's OFF reader trips over: comments and blank
// lines anywhere, inline comments, RGB vertex colours without alpha, per-face colours.
std::string cubeOffDecorated() {
  std::string text = "# a cube\n\nCOFF\n# counts follow\n8 6 12   # vertices faces edges\n\n";
  for (int v = 0; v < 8; ++v) text += "  " + coordinates(v) + " 0.9 0.1 0.1  # corner\n";
  text += "\n# facets\n";
  for (const auto& q : kQuads)
    text += "4 " + std::to_string(q[0]) + " " + std::to_string(q[1]) + " " + std::to_string(q[2]) +
            " " + std::to_string(q[3]) + " 0.2 0.2 0.2\n\n";
  return text + "# end\n";
}

// Counts on the keyword's line, no trailing newline.
std::string cubeOffOneLineHeader() {
  std::string text = cubeOff();
  text.replace(0, text.find("8 6 12\n") + 7, "OFF 8 6 12\n");
  text.pop_back();
  return text;
}

// OFF without the optional keyword and with the edge count on a line of its own.
std::string cubeOffHeaderless() {
  std::string text = cubeOff();
  text.replace(0, text.find("8 6 12\n") + 7, "8 6\n12\n");
  return text;
}

std::string plyHeader(const std::string& format, std::size_t vertices, std::size_t faces) {
  return "ply\nformat " + format + " 1.0\ncomment unit cube\nelement vertex " +
         std::to_string(vertices) +
         "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
         std::to_string(faces) + "\nproperty list uchar int vertex_indices\nend_header\n";
}

// Three vertices and one face whose corner list is counted by `countType`.
std::string plyHeaderWithList(const std::string& format, const std::string& countType) {
  return "ply\nformat " + format +
         " 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
         "element face 1\nproperty list " +
         countType + " int vertex_indices\nend_header\n";
}

std::string cubePlyAscii() {
  std::string text = plyHeader("ascii", 8, 6);
  for (int v = 0; v < 8; ++v) text += coordinates(v) + "\n";
  for (const auto& q : kQuads)
    text += "4 " + std::to_string(q[0]) + " " + std::to_string(q[1]) + " " + std::to_string(q[2]) +
            " " + std::to_string(q[3]) + "\n";
  return text;
}

template <typename T>
void appendLittleEndian(std::string& bytes, T value) {
  // x86-64 and every platform kinvis builds on are little endian.
  char raw[sizeof(T)];
  std::memcpy(raw, &value, sizeof(T));
  bytes.append(raw, sizeof(T));
}

std::string cubePlyBinary() {
  std::string bytes = plyHeader("binary_little_endian", 8, 6);
  for (const auto& p : kCorners)
    for (float c : p) appendLittleEndian(bytes, c);
  for (const auto& q : kQuads) {
    bytes += static_cast<char>(4);
    for (int i : q) appendLittleEndian(bytes, static_cast<std::int32_t>(i));
  }
  return bytes;
}

template <typename T>
void appendBigEndian(std::string& bytes, T value) {
  char raw[sizeof(T)];
  std::memcpy(raw, &value, sizeof(T));
  std::reverse(raw, raw + sizeof(T));
  bytes.append(raw, sizeof(T));
}

std::string cubePlyBinaryBigEndian() {
  std::string bytes = plyHeader("binary_big_endian", 8, 6);
  for (const auto& p : kCorners)
    for (float c : p) appendBigEndian(bytes, c);
  for (const auto& q : kQuads) {
    bytes += static_cast<char>(4);
    for (int i : q) appendBigEndian(bytes, static_cast<std::int32_t>(i));
  }
  return bytes;
}

std::array<float, 3> faceNormal(const std::array<int, 3>& t) {
  const auto& a = kCorners[t[0]];
  const auto& b = kCorners[t[1]];
  const auto& c = kCorners[t[2]];
  const float u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  const float v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
  return {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
}

std::string cubeStlAscii() {
  std::string text = "solid cube\n";
  for (const auto& t : cubeTriangles()) {
    const auto n = faceNormal(t);
    text += "  facet normal " + std::to_string(n[0]) + " " + std::to_string(n[1]) + " " +
            std::to_string(n[2]) + "\n    outer loop\n";
    for (int corner : t) text += "      vertex " + coordinates(corner) + "\n";
    text += "    endloop\n  endfacet\n";
  }
  return text + "endsolid cube\n";
}

std::string stlBinaryHeader(std::uint32_t triangles) {
  std::string bytes = "binary STL written by kinvis tests";
  bytes.resize(80, ' ');
  appendLittleEndian(bytes, triangles);
  return bytes;
}

std::string cubeStlBinary() {
  const auto triangles = cubeTriangles();
  std::string bytes = stlBinaryHeader(static_cast<std::uint32_t>(triangles.size()));
  for (const auto& t : triangles) {
    for (float c : faceNormal(t)) appendLittleEndian(bytes, c);
    for (int corner : t)
      for (float c : kCorners[corner]) appendLittleEndian(bytes, c);
    appendLittleEndian(bytes, std::uint16_t{0});
  }
  return bytes;
}

// Six times the signed volume: 6 for the unit cube when every face points outwards.
double sixSignedVolume(const TriangleMesh& mesh) {
  double volume = 0;
  for (const auto& t : mesh.triangles) {
    const Vec3d a{mesh.positions[t[0]].x, mesh.positions[t[0]].y, mesh.positions[t[0]].z};
    const Vec3d b{mesh.positions[t[1]].x, mesh.positions[t[1]].y, mesh.positions[t[1]].z};
    const Vec3d c{mesh.positions[t[2]].x, mesh.positions[t[2]].y, mesh.positions[t[2]].z};
    volume += dot(a, cross(b, c));
  }
  return volume;
}

::testing::AssertionResult indicesInRange(const TriangleMesh& mesh) {
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    for (std::uint32_t corner : mesh.triangles[f])
      if (corner >= mesh.positions.size())
        return ::testing::AssertionFailure()
               << "face " << f << " refers to vertex " << corner << " of " << mesh.positions.size();
  return ::testing::AssertionSuccess();
}

// ---------------------------------------------------------------------------------------------
// Every format reads the same cube back: 8 welded corners, 12 triangles, outward orientation.

struct CubeCase {
  const char* name;
  const char* fileName;
  std::string (*bytes)();
};
void PrintTo(const CubeCase& c, std::ostream* out) {
  *out << c.name;
}

// An element assimp does not know after the ones it reads (a scanner's range grid) is fine.
std::string cubePlyWithTrailingElement() {
  std::string text = cubePlyAscii();
  text.replace(text.find("end_header\n"), 11,
               "element range_grid 2\nproperty list uchar int vertex_indices\nend_header\n");
  return text + "1 0\n0\n";
}

// Windows line ends, and no line end after the last face.
std::string cubePlyAsciiCrlf() {
  std::string text;
  for (char c : cubePlyAscii()) text += c == '\n' ? std::string("\r\n") : std::string(1, c);
  return text;
}
std::string cubePlyAsciiUnended() {
  std::string text = cubePlyAscii();
  text.pop_back();
  return text;
}
std::string cubePlyBinaryCrlfHeader() {
  std::string bytes = cubePlyBinary();
  bytes.replace(bytes.find("end_header\n"), 11, "end_header\r\n");
  return bytes;
}

const CubeCase kCubes[] = {
    {"obj", "cube.obj", cubeObj},
    {"off", "cube.off", cubeOff},
    {"off_decorated", "cube.off", cubeOffDecorated},
    {"off_one_line_header", "cube.off", cubeOffOneLineHeader},
    {"off_headerless", "cube.off", cubeOffHeaderless},
    {"ply_ascii", "cube.ply", cubePlyAscii},
    {"ply_trailing_unknown_element", "cube.ply", cubePlyWithTrailingElement},
    {"ply_binary", "cube.ply", cubePlyBinary},
    {"ply_binary_big_endian", "cube.ply", cubePlyBinaryBigEndian},
    {"ply_ascii_crlf", "cube.ply", cubePlyAsciiCrlf},
    {"ply_ascii_unended", "cube.ply", cubePlyAsciiUnended},
    {"ply_binary_crlf_header", "cube.ply", cubePlyBinaryCrlfHeader},
    {"stl_ascii", "cube.stl", cubeStlAscii},
    {"stl_binary", "cube.stl", cubeStlBinary},
    {"upper_case_extension", "CUBE.OFF", cubeOff},
};

class MeshReaderCube : public ::testing::TestWithParam<CubeCase> {};

TEST_P(MeshReaderCube, ReadsEightCornersAndTwelveTriangles) {
  const CubeCase& c = GetParam();
  ScratchDir scratch(scratchName("mesh"));
  const std::string path = scratch.file(c.fileName);
  writeFile(path, c.bytes());

  const TriangleMesh mesh = readMesh(path);
  // STL repeats each corner per facet (36 corners); JoinIdenticalVertices welds them.
  EXPECT_EQ(mesh.positions.size(), 8u);
  EXPECT_EQ(mesh.triangles.size(), 12u);
  EXPECT_TRUE(indicesInRange(mesh));
  std::set<std::array<float, 3>> corners;
  for (const Vec3f& p : mesh.positions) corners.insert({p.x, p.y, p.z});
  const std::set<std::array<float, 3>> expected(kCorners.begin(), kCorners.end());
  EXPECT_EQ(corners, expected);
  // The file's winding survives: no face flipped, so the signed volume is the cube's.
  EXPECT_DOUBLE_EQ(sixSignedVolume(mesh), 6.0);
}

INSTANTIATE_TEST_SUITE_P(Formats, MeshReaderCube, ::testing::ValuesIn(kCubes), NameOfCase());

// assimp 5.2 drops the first byte of a binary PLY's data after "end_header\n" when it is a line
// feed (it takes it for the second half of "\r\n"), which is so for one binary file in 256.
TEST(MeshReader, ReadsABinaryPlyWhoseDataBeginsWithALineFeedByte) {
  ScratchDir scratch(scratchName("mesh"));
  std::uint32_t bits = 0x3f80000au;  // 1 + 10 ulp: its first byte, little endian, is 0x0A
  float x0;
  std::memcpy(&x0, &bits, sizeof x0);
  const std::array<std::array<float, 3>, 4> corners = {
      {{x0, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}}};
  std::string bytes = plyHeader("binary_little_endian", 4, 4);
  for (const auto& p : corners)
    for (float c : p) appendLittleEndian(bytes, c);
  for (const auto& f : {std::array<int, 3>{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}}) {
    bytes += static_cast<char>(3);
    for (int i : f) appendLittleEndian(bytes, static_cast<std::int32_t>(i));
  }
  ASSERT_EQ(bytes[bytes.find("end_header\n") + 11], '\n');
  const std::string path = scratch.file("tetrahedron.ply");
  writeFile(path, bytes);
  const TriangleMesh mesh = readMesh(path);
  ASSERT_EQ(mesh.positions.size(), 4u);
  ASSERT_EQ(mesh.triangles.size(), 4u);
  std::set<std::array<float, 3>> read;
  for (const Vec3f& p : mesh.positions) read.insert({p.x, p.y, p.z});
  EXPECT_EQ(read, (std::set<std::array<float, 3>>(corners.begin(), corners.end())));
}

// assimp 5.2 reads an ascii PLY's last line, when no line end follows it, on into what a
// longer line before it left in its buffer: "3 0 1 20" after "3 100 101 120" read as corners
// 0, 1 and 201 (here a vertex too, so nothing else would notice).
TEST(MeshReader, ReadsAnAsciiPlysLastLineWithoutALineEnd) {
  ScratchDir scratch(scratchName("mesh"));
  std::string text = plyHeader("ascii", 300, 2);
  for (int v = 0; v < 300; ++v)
    text += std::to_string(v % 20) + " " + std::to_string(v / 20) + " 0\n";
  text += "3 100 101 120\n3 0 1 20";
  const std::string path = scratch.file("grid.ply");
  writeFile(path, text);
  const TriangleMesh mesh = readMesh(path);
  ASSERT_EQ(mesh.triangles.size(), 2u);
  std::set<std::array<float, 3>> last;
  for (std::uint32_t corner : mesh.triangles[1])
    last.insert({mesh.positions[corner].x, mesh.positions[corner].y, mesh.positions[corner].z});
  EXPECT_EQ(last, (std::set<std::array<float, 3>>{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}));
}

TEST(MeshReader, SupportedExtensions) {
  EXPECT_EQ(supportedMeshExtensions(), (std::vector<std::string>{".obj", ".off", ".ply", ".stl"}));
}

TEST(MeshReader, MergesEveryObjectAndDropsLinesAndPoints) {
  ScratchDir scratch(scratchName("mesh"));
  const std::string path = scratch.file("two.obj");
  // Two triangles in separate objects, plus a polyline and a point that are no surface.
  writeFile(path,
            "o first\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
            "o second\nv 0 0 5\nv 1 0 5\nv 0 1 5\nf 4 5 6\n"
            "o wire\nl 1 4\np 2\n");
  const TriangleMesh mesh = readMesh(path);
  EXPECT_EQ(mesh.triangles.size(), 2u);
  EXPECT_EQ(mesh.positions.size(), 6u);
  EXPECT_TRUE(indicesInRange(mesh));
  float maxZ = 0;
  for (const Vec3f& p : mesh.positions) maxZ = std::max(maxZ, p.z);
  EXPECT_EQ(maxZ, 5.0f);
}

TEST(MeshReader, TriangulatesPolygons) {
  ScratchDir scratch(scratchName("mesh"));
  const std::string path = scratch.file("hexagon.off");
  std::string text = "OFF\n6 1 0\n";
  for (int i = 0; i < 6; ++i)
    text += std::to_string(std::cos(i * 1.0471975512)) + " " +
            std::to_string(std::sin(i * 1.0471975512)) + " 0\n";
  writeFile(path, text + "6 0 1 2 3 4 5\n");
  const TriangleMesh mesh = readMesh(path);
  EXPECT_EQ(mesh.positions.size(), 6u);
  EXPECT_EQ(mesh.triangles.size(), 4u);
}

TEST(MeshReader, KeepsDegenerateAndDuplicateFacesForSurfaceMeshToReport) {
  ScratchDir scratch(scratchName("mesh"));
  const std::string path = scratch.file("faulty.off");
  // A triangle, the same triangle again and a zero-area sliver: the reader repairs nothing.
  writeFile(path, "OFF\n4 3 0\n0 0 0\n1 0 0\n0 1 0\n2 0 0\n3 0 1 2\n3 0 1 2\n3 0 1 3\n");
  const TriangleMesh mesh = readMesh(path);
  EXPECT_EQ(mesh.triangles.size(), 3u);
  EXPECT_EQ(mesh.positions.size(), 4u);
}

// assimp joins positions closer than about 1e-5; vertices further apart than that stay apart.
TEST(MeshReader, KeepsCloseButDistinctVertices) {
  ScratchDir scratch(scratchName("mesh"));
  const std::string path = scratch.file("close.off");
  writeFile(path, "OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n0.0001 0 0\n3 0 1 2\n3 3 2 1\n");
  const TriangleMesh mesh = readMesh(path);
  EXPECT_EQ(mesh.positions.size(), 4u);
  EXPECT_EQ(mesh.triangles.size(), 2u);
}

// ---------------------------------------------------------------------------------------------
// Bad files: each gives an InputError naming the file and the problem.

struct BadMeshCase {
  const char* name;
  const char* fileName;
  std::string content;
  std::vector<std::string> expected;
};
void PrintTo(const BadMeshCase& c, std::ostream* out) {
  *out << c.name;
}

std::string truncated(const std::string& bytes, double fraction) {
  return bytes.substr(0, static_cast<std::size_t>(bytes.size() * fraction));
}

const std::vector<BadMeshCase>& badMeshCases() {
  static const std::vector<BadMeshCase> cases = {
      {"empty_obj", "empty.obj", "", {"empty"}},
      {"empty_stl", "empty.stl", "", {"empty"}},
      {"tiny_obj", "tiny.obj", "# x\n", {"cannot be parsed as OBJ"}},
      {"comment_only_obj",
       "nothing.obj",
       "# an OBJ file with comments but not a single vertex or face\n# and a second line\n",
       {"no triangles", "no geometry"}},
      {"vertices_only_obj",
       "vertices.obj",
       "v 0 0 0\nv 1 0 0\nv 0 1 0\n",
       {"no triangles", "3 vertices"}},
      {"points_only_obj", "points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\np 1 2 3\n", {"no triangles"}},
      {"unknown_extension",
       "cube.xyz",
       cubeOff(),
       {"unsupported mesh format", ".xyz", ".obj, .off, .ply, .stl"}},
      {"no_extension", "cube", cubeOff(), {"no extension", ".obj, .off, .ply, .stl"}},
      {"garbage_ply", "garbage.ply", randomBytes(4096, 7), {"not a PLY file"}},
      {"ply_without_end_header",
       "open.ply",
       "ply\nformat ascii 1.0\nelement vertex 3\n",
       {"end_header"}},
      // Issue 13: assimp 5.2 looped forever on both (tests/fuzz/regressions/mesh_ply).
      {"ply_end_header_glued_to_the_line_before",
       "glued.ply",
       "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
       "property float zend_header\n0 0 0\n1 0 0\n0 1 0\n",
       {"no \"end_header\" line of its own"}},
      {"ply_end_header_followed_by_data_on_its_line",
       "trailing.ply",
       "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
       "property float z\nend_header 0 0 0\n1 0 0\n0 1 0\n",
       {"no \"end_header\" line of its own"}},
      // CI's fuzz campaign: assimp 5.2 read at the end of this file forever.
      {"ply_ending_in_end_header_without_a_line_end",
       "unended.ply",
       "ply\nformat ascii 1.0\nend_headerx\nend_header",
       {"no \"end_header\" line of its own"}},
      // CI's fuzz campaign: assimp 5.2 reads the count of an element it does not know from
      // the start of its name, here billions (tests/fuzz/regressions/mesh_ply).
      {"ply_element_name_starting_with_digits",
       "digits.ply",
       "ply\nformat ascii 1.0\nelement 33333333333333333333vertex 3\nproperty float x\n"
       "property float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n",
       {"element's name starts with a digit", "\"33333333333333333333vert...\""}},
      // The fresh clone's fuzz run: assimp 5.2 takes a header line it does not know for a
      // property of no element and corrupts its heap (tests/fuzz/regressions/mesh_ply).
      {"ply_unknown_header_line",
       "misspelt.ply",
       "ply\nformat ascii 1.0\nelemnt vertex 3\nproperty float x\nproperty float y\n"
       "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n",
       {"unknown header line \"elemnt vertex 3\"", "only format, comment, obj_info, element"}},
      {"ply_property_before_any_element",
       "orphan.ply",
       "ply\nformat ascii 1.0\nproperty float x\nelement vertex 3\nproperty float x\n"
       "property float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n",
       {"a property before any element"}},
      // assimp 5.2 reads no instances of an element it does not know, so the camera's line
      // would become the first vertex and the last vertex the face.
      {"ply_unknown_element_before_the_vertices",
       "camera.ply",
       "ply\nformat ascii 1.0\nelement camera 1\nproperty float a\nelement vertex 3\n"
       "property float x\nproperty float y\nproperty float z\nelement face 1\n"
       "property list uchar int vertex_indices\nend_header\n9\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
       {"element \"camera\" comes before \"vertex\"", "remove the \"camera\" element"}},
      {"ply_point_cloud",
       "cloud.ply",
       "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
       "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n",
       {"no triangles", "point cloud"}},
      {"ply_binary_truncated", "cut.ply", truncated(cubePlyBinary(), 0.8), {"truncated"}},
      {"ply_ascii_truncated", "cut.ply", truncated(cubePlyAscii(), 0.6), {"truncated"}},
      {"ply_absurd_count",
       "huge.ply",
       plyHeader("binary_little_endian", 3000000000u, 1),
       {"3000000000", "2^31"}},
      // assimp 5.2 allocates a list as long as its count says before it reads an entry: a
      // fuzzer's 300000000 on a line of four took gigabytes (tests/fuzz/regressions/mesh_ply).
      {"ply_ascii_list_longer_than_its_line",
       "long.ply",
       plyHeader("ascii", 3, 1) + "0 0 0\n1 0 0\n0 1 0\n300000000 0 1 2\n",
       {"corrupt PLY data", "face 0 (line 14)", "300000000 entries", "line ends after 3"}},
      {"ply_ascii_list_one_short",
       "short.ply",
       plyHeader("ascii", 3, 1) + "0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n",
       {"face 0 (line 14) declares 4 entries in \"vertex_indices\"", "ends after 3"}},
      {"ply_ascii_negative_count",
       "negative.ply",
       plyHeaderWithList("ascii", "int") + "0 0 0\n1 0 0\n0 1 0\n-5 0 1 2\n",
       {"face 0 (line 13) has a negative count (-5)"}},
      {"ply_binary_list_longer_than_the_file",
       "long.ply",
       plyHeader("binary_little_endian", 3, 1) + std::string(36, '\0') + "\xff" +
           std::string(12, '\0'),
       {"face 0 (at byte 223) declares 255 entries", "1020 bytes", "only 12 bytes follow"}},
      {"ply_binary_negative_count",
       "negative.ply",
       plyHeaderWithList("binary_little_endian", "char") + std::string(36, '\0') + "\xff" +
           std::string(12, '\0'),
       {"face 0", "negative count (-1)"}},
      // assimp 5.2 reads on past the end of the line, into the bytes of an earlier one.
      {"ply_ascii_short_vertex",
       "short.ply",
       plyHeader("ascii", 3, 1) + "0 0 0\n1 0\n0 1 0\n3 0 1 2\n",
       {"vertex 1 (line 12) ends before its \"z\""}},
      {"ply_ascii_word_for_a_corner",
       "word.ply",
       plyHeader("ascii", 3, 1) + "0 0 0\n1 0 0\n0 1 0\n3 0 one 2\n",
       {"face 0 (line 14) holds \"one\" where its \"vertex_indices\" should be a number"}},
      {"ply_ascii_word_for_a_coordinate",
       "word.ply",
       plyHeader("ascii", 3, 1) + "0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n",
       {"vertex 1 (line 12) holds \"zero\" where its \"y\" should be a number"}},
      // assimp 5.2 reads its last line again for each instance past the end.
      {"ply_ascii_data_ends_early",
       "early.ply",
       plyHeader("ascii", 3, 2) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
       {"truncated", "ends before face 1 of the 2"}},
      // assimp 5.2 ends an element's properties at a comment: y and z would be dropped.
      {"ply_comment_among_properties",
       "comment.ply",
       "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\ncomment the rest\n"
       "property float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n",
       {"a comment line among the properties of element \"vertex\"", "move the comment"}},
      // assimp 5.2 corrupts its heap on the second (tests/fuzz/regressions/mesh_ply).
      {"ply_two_vertex_elements",
       "twice.ply",
       "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nelement vertex 3\n"
       "property float x\nproperty float y\nproperty float z\nend_header\n0\n1\n0 0 0\n1 0 0\n"
       "0 1 0\n",
       {"declares the element \"vertex\" twice"}},
      {"ply_unknown_format",
       "format.ply",
       "ply\nformat binary_middle_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n0",
       {"unknown format \"binary_middle_endian\""}},
      {"ply_list_counted_by_a_float",
       "float.ply",
       plyHeaderWithList("ascii", "float") + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
       {"a list counted by a \"float\""}},
      {"ply_index_out_of_range",
       "range.ply",
       plyHeader("ascii", 3, 1) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n",
       {"face 0", "vertex index 5 is out of range (3 vertices)"}},
      {"ply_nan",
       "nan.ply",
       plyHeader("ascii", 3, 1) + "0 0 0\n1 0 0\n0 nan 0\n3 0 1 2\n",
       {"vertex 2", "non-finite"}},
      {"obj_index_out_of_range",
       "range.obj",
       "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
       {"cannot be parsed as OBJ", "out of range"}},
      {"obj_nan", "nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", {"vertex 1", "non-finite"}},
      {"obj_lines_only",
       "lines.obj",
       "v 0 0 0\nv 1 0 0\nl 1 2\n",
       {"no triangles", "2 vertices, 1 line)"}},
      {"ply_unknown_type",
       "type.ply",
       "ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n0\n",
       {"float128"}},
      {"off_truncated_in_vertices", "cut.off", truncated(cubeOff(), 0.3), {"truncated"}},
      {"off_truncated_in_faces",
       "cut.off",
       truncated(cubeOff(), 0.85),
       {"truncated", "8 vertices and 6 faces"}},
      {"off_short_face",
       "short.off",
       "OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1\n",
       {"face 0 lists 2 of its 4 corners"}},
      {"off_short_vertex",
       "short.off",
       "OFF\n3 1 0\n0 0 0\n1 0\n0 1 0\n3 0 1 2\n",
       {"vertex 1 has 2 of its 3 coordinates"}},
      {"off_ten_corners",
       "ten.off",
       "OFF\n10 1 0\n0 0 0\n1 0 0\n2 0 0\n3 1 0\n3 2 0\n2 3 0\n1 3 0\n0 3 0\n-1 2 0\n-1 1 0\n"
       "10 0 1 2 3 4 5 6 7 8 9\n",
       {"face 0", "\"10\" corners", "triangulate"}},
      {"off_unknown_keyword",
       "key.off",
       "XOFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
       {"unknown keyword \"XOFF\""}},
      {"off_absurd_count", "huge.off", "OFF\n4000000000 1 0\n0 0 0\n", {"4000000000", "2^31"}},
      {"off_no_counts", "bad.off", "OFF\nthree vertices\n", {"no vertex and face counts"}},
      {"off_no_faces", "cloud.off", "OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n", {"no faces"}},
      {"off_index_out_of_range",
       "range.off",
       "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
       {"face 0", "vertex index \"7\" is out of range"}},
      {"off_nan",
       "nan.off",
       "OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n",
       {"vertex 1", "non-finite", "nan"}},
      {"off_inf",
       "inf.off",
       "OFF\n3 1 0\n0 0 0\n1 0 0\n0 inf 0\n3 0 1 2\n",
       {"vertex 2", "non-finite", "inf"}},
      {"stl_binary_truncated", "cut.stl", truncated(cubeStlBinary(), 0.7), {"truncated"}},
      // 84 + 50 × 85899346 wraps to 88 in 32 bits: assimp would take these 88 bytes for a
      // complete binary STL and read 85899346 triangles past their end.
      {"stl_count_wraps_32_bits",
       "wrap.stl",
       stlBinaryHeader(85899346u) + std::string(4, '\0'),
       {"truncated", "85899346 triangles"}},
      {"stl_count_exceeds_size",
       "count.stl",
       stlBinaryHeader(1000u) + std::string(50, '\0'),
       {"truncated", "1000 triangles"}},
      {"stl_count_too_small",
       "extra.stl",
       stlBinaryHeader(1u) + std::string(150, '\0'),
       {"corrupt binary STL"}},
      {"stl_zero_triangles", "zero.stl", stlBinaryHeader(0u), {"no triangles"}},
      {"stl_binary_header_only", "short.stl", std::string(40, '\x01'), {"too short"}},
      {"stl_ascii_truncated", "cut.stl", truncated(cubeStlAscii(), 0.5), {"truncated", "endsolid"}},
      // assimp logs this error and reads on; the captured log fails the read.
      {"stl_ascii_four_vertex_facet",
       "quad.stl",
       "solid quad\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
       "vertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid quad\n",
       {"cannot be parsed as STL", "more than 3 vertices"}},
      {"stl_ascii_garbage",
       "junk.stl",
       "solid junk\nthis is no facet\nendsolid junk\n",
       {"no triangles"}},
  };
  return cases;
}

class MeshReaderBadFile : public ::testing::TestWithParam<BadMeshCase> {};

TEST_P(MeshReaderBadFile, ThrowsInputError) {
  const BadMeshCase& c = GetParam();
  ScratchDir scratch(scratchName("mesh"));
  const std::string path = scratch.file(c.fileName);
  writeFile(path, c.content);
  std::vector<std::string> parts = c.expected;
  parts.push_back(path);
  EXPECT_TRUE(throwsInputError([&] { readMesh(path); }, parts));
}

INSTANTIATE_TEST_SUITE_P(Cases, MeshReaderBadFile, ::testing::ValuesIn(badMeshCases()),
                         NameOfCase());

TEST(MeshReader, MissingFile) {
  ScratchDir scratch(scratchName("mesh"));
  const std::string path = scratch.file("absent.obj");
  EXPECT_TRUE(throwsInputError([&] { readMesh(path); }, {path, "no such mesh file"}));
}

TEST(MeshReader, Directory) {
  ScratchDir scratch(scratchName("mesh"));
  const std::string path = scratch.file("folder.obj");
  std::filesystem::create_directory(path);
  EXPECT_TRUE(throwsInputError([&] { readMesh(path); }, {path, "directory"}));
}

TEST(MeshReader, NotARegularFile) {
  EXPECT_TRUE(throwsInputError([] { readMesh("/dev/null"); }, {"/dev/null", "not a regular file"}));
}

TEST(MeshReader, UnreadableFile) {
  ScratchDir scratch(scratchName("mesh"));
  const std::string path = scratch.file("locked.off");
  writeFile(path, cubeOff());
  std::filesystem::permissions(path, std::filesystem::perms::none);
  if (::geteuid() != 0) {
    EXPECT_TRUE(throwsInputError([&] { readMesh(path); }, {path, "cannot be read"}));
    return;
  }
  // Root reads through permission bits: the check runs in a child that drops to nobody.
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    if (::setgroups(0, nullptr) != 0 || ::setgid(65534) != 0 || ::setuid(65534) != 0) ::_exit(3);
    if (std::ifstream(path).good()) ::_exit(4);
    ::_exit(throwsInputError([&] { readMesh(path); }, {path, "cannot be read"}) ? 0 : 5);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "3: cannot become nobody, 4: nobody reads the file, 5: "
                                       "the error is not the expected InputError";
}

TEST(MeshReader, ErrorsAreOneLine) {
  ScratchDir scratch(scratchName("mesh"));
  for (const BadMeshCase& c : badMeshCases()) {
    const std::string path = scratch.file(c.fileName);
    writeFile(path, c.content);
    try {
      readMesh(path);
      ADD_FAILURE() << c.name << " was read";
    } catch (const InputError& error) {
      EXPECT_EQ(std::string(error.what()).find('\n'), std::string::npos) << c.name;
      EXPECT_EQ(error.code(), ExitCode::kBadInput);
    }
  }
}

// assimp has a global logger; the reader must keep it from printing, also while failing.
TEST(MeshReader, PrintsNothing) {
  ScratchDir scratch(scratchName("mesh"));
  ::testing::internal::CaptureStdout();
  ::testing::internal::CaptureStderr();
  for (const CubeCase& c : kCubes) {
    const std::string path = scratch.file(c.fileName);
    writeFile(path, c.bytes());
    readMesh(path);
  }
  for (const BadMeshCase& c : badMeshCases()) {
    const std::string path = scratch.file(c.fileName);
    writeFile(path, c.content);
    try {
      readMesh(path);
    } catch (const InputError&) {
    }
  }
  const std::string out = ::testing::internal::GetCapturedStdout();
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(out, "");
  EXPECT_EQ(err, "");
}

// ---------------------------------------------------------------------------------------------
// Robustness: every prefix of every cube file, and randomly corrupted copies, either read as a
// valid mesh or give an InputError; none crashes, hangs or throws anything else.

::testing::AssertionResult readsOrRefuses(const std::string& path) {
  try {
    const TriangleMesh mesh = readMesh(path);
    if (mesh.triangles.empty()) return ::testing::AssertionFailure() << "no triangles returned";
    for (const Vec3f& p : mesh.positions)
      if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
        return ::testing::AssertionFailure() << "non-finite vertex returned";
    return indicesInRange(mesh);
  } catch (const InputError&) {
    return ::testing::AssertionSuccess();
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "threw " << e.what();
  }
}

TEST_P(MeshReaderCube, EveryTruncationReadsOrRefuses) {
  const CubeCase& c = GetParam();
  ScratchDir scratch(scratchName("mesh"));
  const std::string path = scratch.file(c.fileName);
  const std::string bytes = c.bytes();
  for (std::size_t size = 0; size < bytes.size(); ++size) {
    writeFile(path, bytes.substr(0, size));
    EXPECT_TRUE(readsOrRefuses(path)) << "first " << size << " of " << bytes.size() << " bytes";
  }
}

TEST_P(MeshReaderCube, CorruptBytesReadOrRefuse) {
  const CubeCase& c = GetParam();
  ScratchDir scratch(scratchName("mesh"));
  const std::string path = scratch.file(c.fileName);
  const std::string bytes = c.bytes();
  std::mt19937 random(2002);
  for (int trial = 0; trial < 200; ++trial) {
    std::string corrupt = bytes;
    const int changes = 1 + trial % 8;
    for (int i = 0; i < changes; ++i)
      corrupt[random() % corrupt.size()] = static_cast<char>(random() & 0xff);
    writeFile(path, corrupt);
    EXPECT_TRUE(readsOrRefuses(path)) << "trial " << trial;
  }
}

}  // namespace
}  // namespace kinvis
