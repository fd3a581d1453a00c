// SurfaceMesh::build's documented repairs, each on a small mesh with a known answer.
#include "runtime/surface/surface_mesh.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "base/error.h"

namespace kinvis {
namespace {

// A unit tetrahedron, outward and counter-clockwise.
TriangleMesh tetrahedron() {
  return {{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}},
          {{0, 2, 1}, {0, 1, 3}, {1, 2, 3}, {0, 3, 2}}};
}

TEST(SurfaceMesh, AClosedMeshNeedsNoRepair) {
  MeshRepairReport report;
  const SurfaceMesh mesh = SurfaceMesh::build(tetrahedron(), &report);
  EXPECT_TRUE(report.empty()) << report.summary();
  EXPECT_EQ(report.boundaryEdges, 0u);
  EXPECT_EQ(report.components, 1u);
  for (std::uint32_t f = 0; f < mesh.faceCount(); ++f)
    for (int e = 0; e < 3; ++e) {
      const std::int32_t g = mesh.neighbor(f, e);
      ASSERT_NE(g, kNoFace);
      // Adjacency is symmetric.
      EXPECT_EQ(mesh.neighbor(static_cast<std::uint32_t>(g), mesh.neighborEdge(f, e)),
                static_cast<std::int32_t>(f));
    }
  // Outward normals: the face at z = 0 points down.
  EXPECT_LT(mesh.faceNormals()[0].z, -0.99f);
  EXPECT_NEAR(mesh.totalArea(), 1.5f + std::sqrt(3.0f) / 2, 1e-5f);
}

TEST(SurfaceMesh, RepairsAreCountedAndApplied) {
  TriangleMesh m = tetrahedron();
  m.positions.push_back({1, 0, 0});                 // 4: a copy of vertex 1 (as STL files have)
  m.triangles[2] = {4, 2, 3};                       // uses the copy: welded
  m.triangles.push_back({0, 0, 1});                 // repeated corner: degenerate
  m.triangles.push_back({2, 1, 0});                 // the first face again, reversed: duplicate
  std::swap(m.triangles[1][1], m.triangles[1][2]);  // one face inside out: flipped back
  m.positions.push_back({100, 100, 100});           // 5: used by no face
  MeshRepairReport report;
  const SurfaceMesh mesh = SurfaceMesh::build(m, &report);
  EXPECT_EQ(report.weldedVertices, 1u);
  EXPECT_EQ(report.degenerateFaces, 1u);
  EXPECT_EQ(report.duplicateFaces, 1u);
  EXPECT_EQ(report.flippedFaces, 1u);
  EXPECT_EQ(report.unusedVertices, 1u);
  EXPECT_EQ(report.boundaryEdges, 0u);
  EXPECT_EQ(mesh.faceCount(), 4u);
  // The stray vertex does not enlarge the bounds (it would speed particles up and shrink the
  // framing).
  EXPECT_EQ(mesh.boundsMax(), (Vec3f{1, 1, 1}));
  EXPECT_NE(report.summary().find("1 faces re-oriented"), std::string::npos) << report.summary();
}

TEST(SurfaceMesh, NonManifoldEdgesBecomeBoundaries) {
  // Three triangles sharing the edge 0-1.
  const TriangleMesh m{{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}},
                       {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}}};
  MeshRepairReport report;
  const SurfaceMesh mesh = SurfaceMesh::build(m, &report);
  EXPECT_EQ(report.nonManifoldEdges, 1u);
  for (std::uint32_t f = 0; f < 3; ++f) EXPECT_EQ(mesh.neighbor(f, 0), kNoFace);
}

TEST(SurfaceMesh, UnusableMeshesAreInputErrors) {
  TriangleMesh nan = tetrahedron();
  nan.positions[2].y = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(SurfaceMesh::build(nan), InputError);
  TriangleMesh flat{{{0, 0, 0}, {1, 0, 0}, {2, 0, 0}}, {{0, 1, 2}}};
  EXPECT_THROW(SurfaceMesh::build(flat), InputError);
  TriangleMesh badIndex = tetrahedron();
  badIndex.triangles[0][0] = 9;
  EXPECT_THROW(SurfaceMesh::build(badIndex), InputError);
  EXPECT_THROW(SurfaceMesh::build(TriangleMesh{}), InputError);
}

}  // namespace
}  // namespace kinvis
