// CGAL's sample meshes (Debian libcgal-demo) through readMesh (formats/mesh_reader.h) and
// SurfaceMesh::build: every face of the file arrives, and the repair report says what the mesh
// really is (closed, with holes, non-manifold, badly oriented).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <optional>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

#include "base/error.h"
#include "formats/mesh_reader.h"
#include "runtime/surface/surface_mesh.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

using testing::cgalDataFile;
using testing::NameOfCase;
using testing::readFile;

// The lines of a text file without '#' comments and blank lines.
std::vector<std::string> contentLines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    line = line.substr(0, line.find('#'));
    if (line.find_first_not_of(" \t\r") != std::string::npos) lines.push_back(line);
  }
  return lines;
}

// The triangles a file's faces make, sum of (corners - 2), counted independently of assimp.
// Empty for a layout this small parser does not know (binary PLY).
std::optional<std::uint64_t> trianglesInFile(const std::string& path) {
  const std::string bytes = readFile(path);
  const std::string extension = std::filesystem::path(path).extension().string();
  std::uint64_t triangles = 0;
  auto addFace = [&](std::uint64_t corners) {
    if (corners >= 3) triangles += corners - 2;
  };
  if (extension == ".off") {
    // The optional keyword, then the vertex and face counts; faces follow the vertex lines.
    const std::vector<std::string> lines = contentLines(bytes);
    std::vector<std::uint64_t> counts;
    std::size_t line = 0;
    for (bool first = true; counts.size() < 2; ++line, first = false) {
      std::istringstream words(lines[line]);
      std::string word;
      for (bool firstWord = true; counts.size() < 2 && words >> word; firstWord = false)
        if (!(first && firstWord && word.find("OFF") != std::string::npos))
          counts.push_back(std::stoull(word));
    }
    for (std::uint64_t f = 0; f < counts[1]; ++f) {
      std::uint64_t corners = 0;
      std::istringstream(lines[line + counts[0] + f]) >> corners;
      addFace(corners);
    }
    return triangles;
  }
  if (extension == ".ply") {
    if (bytes.find("format ascii") == std::string::npos) return std::nullopt;
    const std::size_t end = bytes.find("end_header");
    std::istringstream header(bytes.substr(0, end));
    std::vector<std::pair<std::string, std::uint64_t>> elements;
    std::string line;
    while (std::getline(header, line)) {
      std::istringstream words(line);
      std::string keyword, name;
      std::uint64_t count = 0;
      if (words >> keyword >> name >> count && keyword == "element")
        elements.push_back({name, count});
    }
    std::istringstream body(bytes.substr(bytes.find('\n', end) + 1));
    for (const auto& [name, count] : elements)
      for (std::uint64_t i = 0; i < count; ++i) {
        std::getline(body, line);
        if (name != "face") continue;
        std::uint64_t corners = 0;
        std::istringstream(line) >> corners;
        addFace(corners);
      }
    return triangles;
  }
  if (extension == ".stl") {
    if (bytes.rfind("solid", 0) == 0 && bytes.find("endsolid") != std::string::npos) {
      for (std::size_t at = bytes.find("endfacet"); at != std::string::npos;
           at = bytes.find("endfacet", at + 1))
        ++triangles;
      return triangles;
    }
    std::uint32_t count = 0;
    std::memcpy(&count, bytes.data() + 80, sizeof count);
    return count;
  }
  return std::nullopt;
}

std::string describe(const MeshRepairReport& r) {
  std::ostringstream out;
  out << "welded " << r.weldedVertices << ", unused " << r.unusedVertices << ", degenerate "
      << r.degenerateFaces << ", duplicate " << r.duplicateFaces << ", non-manifold edges "
      << r.nonManifoldEdges << ", boundary edges " << r.boundaryEdges << ", flipped "
      << r.flippedFaces << ", components " << r.components;
  return out.str();
}

// Six times the signed volume of the surface: positive when closed and facing outwards.
double sixVolume(const SurfaceMesh& mesh) {
  double volume = 0;
  for (std::uint32_t f = 0; f < mesh.faceCount(); ++f) {
    const Vec3f a = mesh.corner(f, 0), b = mesh.corner(f, 1), c = mesh.corner(f, 2);
    volume += dot(Vec3d{a.x, a.y, a.z}, cross(Vec3d{b.x, b.y, b.z}, Vec3d{c.x, c.y, c.z}));
  }
  return volume;
}

struct RealMeshCase {
  const char* name;
  const char* file;
  std::size_t vertices;  // after SurfaceMesh::build
  std::size_t boundaryEdges;
  std::size_t components;
  std::size_t nonManifoldEdges;
  std::size_t degenerateFaces;
  int eulerCharacteristic;  // V - E + F of the built surface: 2 - 2 genus - boundary loops
  bool reoriented;          // some faces disagreed with their neighbours
};
void PrintTo(const RealMeshCase& c, std::ostream* out) {
  *out << c.name;
}

const RealMeshCase kRealMeshes[] = {
    // Closed and consistently oriented: nothing to repair.
    {"fandisk", "meshes/fandisk.off", 6475, 0, 1, 0, 0, 2, false},
    {"bunny00", "meshes/bunny00.off", 37706, 0, 1, 0, 0, 2, false},
    {"elephant", "meshes/elephant.off", 2775, 0, 1, 0, 0, -4, false},  // genus 3
    {"armadillo", "meshes/armadillo.off", 26002, 0, 1, 0, 0, 2, false},
    {"knot1", "meshes/knot1.off", 3200, 0, 1, 0, 0, 0, false},  // a torus knot: genus 1
    // Open surfaces: holes give boundary edges.
    {"elephant_with_holes", "meshes/elephant-with-holes.off", 2733, 1353, 1, 0, 0, -175, false},
    {"ChineseDragon", "meshes/ChineseDragon-10kv.off", 10000, 6, 1, 0, 0, 0, false},
    // Faces listed with random orientations, repaired by SurfaceMesh.
    {"blobby_shuffled", "meshes/blobby-shuffled.off", 2027, 0, 1, 0, 0, 2, true},
    // Two edges shared by four faces each.
    {"diplodocus", "meshes/diplodocus.off", 23980, 0, 1, 2, 0, 0, false},
    // Zero-area triangles, dropped and reported.
    {"degenerate", "meshes/degtri_sliding.off", 8, 8, 2, 0, 4, 2, false},  // two discs
    // Quads and a pentagon, RGB colours and inline comments (COFF).
    {"coff_polygons", "meshes/mesh_with_colors.off", 8, 8, 1, 0, 0, 1, false},  // a disc
    // The other formats: a welded STL and an ascii PLY of the same sphere.
    {"sphere_stl", "meshes/sphere.stl", 162, 0, 1, 0, 0, 2, false},
    {"sphere_ply", "meshes/sphere.ply", 162, 0, 1, 0, 0, 2, false},
    {"tetra_ply", "meshes/colored_tetra.ply", 4, 0, 1, 0, 0, 2, false},
};

class RealMesh : public ::testing::TestWithParam<RealMeshCase> {};

TEST_P(RealMesh, ReadsEveryFaceAndReportsTheRepair) {
  const RealMeshCase& c = GetParam();
  const std::string path = cgalDataFile(c.file);
  if (path.empty()) GTEST_SKIP() << "CGAL sample data not installed (libcgal-demo)";

  TriangleMesh mesh = readMesh(path);
  const std::optional<std::uint64_t> expected = trianglesInFile(path);
  ASSERT_TRUE(expected.has_value());
  EXPECT_EQ(mesh.triangles.size(), *expected);
  MeshRepairReport report;
  const SurfaceMesh surface = SurfaceMesh::build(std::move(mesh), &report);
  std::cout << "  " << c.file << ": " << surface.vertexCount() << " vertices, "
            << surface.faceCount() << " faces; " << describe(report) << '\n';

  EXPECT_EQ(surface.faceCount() + report.degenerateFaces + report.duplicateFaces, *expected);
  EXPECT_EQ(surface.vertexCount(), c.vertices);
  EXPECT_EQ(report.weldedVertices, 0u);  // assimp already joined identical corners
  EXPECT_EQ(report.boundaryEdges, c.boundaryEdges);
  EXPECT_EQ(report.components, c.components);
  EXPECT_EQ(report.nonManifoldEdges, c.nonManifoldEdges);
  EXPECT_EQ(report.degenerateFaces, c.degenerateFaces);
  EXPECT_EQ(report.duplicateFaces, 0u);
  EXPECT_EQ(report.flippedFaces > 0, c.reoriented);
  if (c.nonManifoldEdges == 0) {
    // Every interior edge has two faces, every boundary edge one.
    const std::size_t edges = (3 * surface.faceCount() + report.boundaryEdges) / 2;
    const auto euler = static_cast<long long>(surface.vertexCount() - report.unusedVertices) -
                       static_cast<long long>(edges) + static_cast<long long>(surface.faceCount());
    EXPECT_EQ(euler, c.eulerCharacteristic);
  }
  if (report.boundaryEdges == 0 && report.nonManifoldEdges == 0) {
    EXPECT_GT(sixVolume(surface), 0.0) << "closed surfaces face outwards";
  }
}

INSTANTIATE_TEST_SUITE_P(Cgal, RealMesh, ::testing::ValuesIn(kRealMeshes), NameOfCase());

// Every surface CGAL ships reads with all its faces; the two files that are no surface kinvis
// can read give a one-line InputError.
TEST(RealMesh, EverySampleMeshReadsOrIsRefusedWithAReason) {
  const std::string folder = cgalDataFile("meshes");
  if (folder.empty()) GTEST_SKIP() << "CGAL sample data not installed (libcgal-demo)";
  const std::vector<std::pair<std::string, std::string>> refused = {
      {"b9.ply", "holds no triangles (22300 vertices)"},  // a point cloud
      {"mpi.off", "face 6 has \"10\" corners"},           // beyond assimp's OFF limit of 9
  };
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(folder))
    files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  std::size_t read = 0;
  for (const std::filesystem::path& file : files) {
    const std::string name = file.filename().string();
    const auto refusal = std::find_if(refused.begin(), refused.end(),
                                      [&](const auto& r) { return r.first == name; });
    try {
      TriangleMesh mesh = readMesh(file);
      EXPECT_EQ(refusal, refused.end()) << name << " was expected to be refused";
      const std::optional<std::uint64_t> expected = trianglesInFile(file.string());
      if (expected) {
        EXPECT_EQ(mesh.triangles.size(), *expected) << name;
      }
      MeshRepairReport report;
      const SurfaceMesh surface = SurfaceMesh::build(std::move(mesh), &report);
      std::cout << "  " << name << ": " << surface.faceCount() << " faces; " << describe(report)
                << '\n';
      ++read;
    } catch (const InputError& error) {
      ASSERT_NE(refusal, refused.end()) << name << ": " << error.what();
      EXPECT_NE(std::string(error.what()).find(refusal->second), std::string::npos) << error.what();
      std::cout << "  " << name << ": refused: " << error.what() << '\n';
    }
  }
  EXPECT_GE(read, 130u);
}

}  // namespace
}  // namespace kinvis
