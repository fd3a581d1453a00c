// The generated surfaces: counts from their construction, closed or open as documented, shared
// vertices and consistent outward faces (SurfaceMesh::build finds nothing to repair or flip),
// and the geometry they claim (radius, area, height).
#include "runtime/surface/procedural_mesh.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>

#include "runtime/surface/surface_mesh.h"

namespace kinvis {
namespace {

constexpr double kPi = std::numbers::pi;

struct GeneratorCase {
  const char* name;
  std::function<TriangleMesh()> make;
  std::size_t vertices, faces, boundaryEdges;
  // Where the outward normal of face f with centroid c must point: dot(normal, outward(c)) > 0.
  std::function<Vec3f(Vec3f centroid)> outward;
  double area;           // the smooth surface's area (0: not known) ...
  double areaTolerance;  // ... which the mesh's (inscribed) area approaches from below
};

Vec3f radial(Vec3f c) {
  return c;
}
Vec3f radialXY(Vec3f c) {
  return {c.x, c.y, 0};
}
Vec3f upwards(Vec3f) {
  return {0, 0, 1};
}
Vec3f torusOutward(Vec3f c) {
  const float ring = std::hypot(c.x, c.y);
  return {c.x - c.x / ring * 1.0f, c.y - c.y / ring * 1.0f, c.z};  // major radius 1
}

// ∫∫ sqrt(1 + x² + y²) over [-1, 1]², the area of z = (x² − y²)/2 there, by a midpoint sum.
double saddleArea() {
  const int n = 1000;
  double sum = 0;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const double x = -1 + (i + 0.5) * 2 / n, y = -1 + (j + 0.5) * 2 / n;
      sum += std::sqrt(1 + x * x + y * y);
    }
  return sum * (2.0 / n) * (2.0 / n);
}

const GeneratorCase kGeneratorCases[] = {
    {"icosahedron", [] { return geodesicSphere(1, 1); }, 12, 20, 0, radial, 4 * kPi, 0.40},
    {"geodesic sphere f=7 r=2", [] { return geodesicSphere(2, 7); }, 492, 980, 0, radial, 16 * kPi,
     0.02},
    {"geodesic sphere f=32", [] { return geodesicSphere(1, 32); }, 10242, 20480, 0, radial, 4 * kPi,
     0.002},
    {"cylinder", [] { return cylinder(0.5f, 3, 40, 12); }, 40 * 13, 2 * 40 * 12, 2 * 40, radialXY,
     2 * kPi * 0.5 * 3, 0.005},
    {"torus", [] { return torus(1, 0.25f, 48, 24); }, 48 * 24, 2 * 48 * 24, 0, torusOutward,
     4 * kPi* kPi * 0.25, 0.005},
    {"height field",
     [] {
       return heightField([](float, float) { return 0.5f; }, {-1, 3, 0, 1, 8, 5});
     },
     9 * 6, 2 * 8 * 5, 2 * (8 + 5), upwards, 4.0, 1e-6},
    {"saddle", [] { return saddle(1, 1, 10); }, 11 * 11, 2 * 100, 40, upwards, saddleArea(), 0.002},
    {"distorted ball", [] { return distortedBall(); }, 10 * 28 * 28 + 2, 20 * 28 * 28, 0, radial, 0,
     0},
};

TEST(ProceduralMesh, CountsOrientationAndArea) {
  for (const GeneratorCase& c : kGeneratorCases) {
    SCOPED_TRACE(c.name);
    const TriangleMesh mesh = c.make();
    EXPECT_EQ(mesh.positions.size(), c.vertices);
    EXPECT_EQ(mesh.triangles.size(), c.faces);
    MeshRepairReport report;
    const SurfaceMesh surface = SurfaceMesh::build(mesh, &report);
    // Shared vertices, no degenerate faces and one consistent orientation: nothing to repair.
    EXPECT_TRUE(report.empty()) << report.summary();
    EXPECT_EQ(report.unusedVertices, 0u);
    EXPECT_EQ(report.boundaryEdges, c.boundaryEdges);
    EXPECT_EQ(report.components, 1u);
    EXPECT_EQ(surface.faceCount(), c.faces);
    for (std::uint32_t f = 0; f < surface.faceCount(); ++f) {
      const Vec3f centroid = surface.pointAt(f, {1.0f / 3, 1.0f / 3, 1.0f / 3});
      // The generator's own faces, not re-oriented copies, must point outwards.
      const auto& t = mesh.triangles[f];
      const Vec3f normal = cross(mesh.positions[t[1]] - mesh.positions[t[0]],
                                 mesh.positions[t[2]] - mesh.positions[t[0]]);
      ASSERT_GT(dot(normal, c.outward(centroid)), 0) << "face " << f << " at " << centroid;
    }
    if (c.area > 0) {
      EXPECT_LE(surface.totalArea(), c.area * (1 + 1e-6));
      EXPECT_GE(surface.totalArea(), c.area * (1 - c.areaTolerance));
    }
  }
}

TEST(ProceduralMesh, GeodesicSphereVerticesLieOnTheSphere) {
  for (const float radius : {0.01f, 1.0f, 300.0f}) {
    const TriangleMesh mesh = geodesicSphere(radius, 9);
    for (const Vec3f& p : mesh.positions) ASSERT_NEAR(length(p) / radius, 1.0f, 1e-6f);
  }
}

TEST(ProceduralMesh, CylinderAndTorusVerticesLieOnTheirSurfaces) {
  const TriangleMesh tube = cylinder(2, 5, 17, 6);
  for (const Vec3f& p : tube.positions) {
    ASSERT_NEAR(std::hypot(p.x, p.y), 2.0f, 1e-6f);
    ASSERT_LE(std::abs(p.z), 2.5f * (1 + 1e-6f));
  }
  EXPECT_EQ(std::ranges::count_if(tube.positions, [](Vec3f p) { return p.z == -2.5f; }), 17);
  const TriangleMesh ring = torus(3, 1, 30, 20);
  for (const Vec3f& p : ring.positions)
    ASSERT_NEAR(std::hypot(std::hypot(p.x, p.y) - 3.0f, p.z), 1.0f, 1e-5f);
}

TEST(ProceduralMesh, HeightFieldSamplesTheFunctionOnTheGrid) {
  const TriangleMesh mesh =
      heightField([](float x, float y) { return x * y + 1; }, {0, 2, -1, 1, 4, 2});
  ASSERT_EQ(mesh.positions.size(), 15u);
  for (const Vec3f& p : mesh.positions) EXPECT_FLOAT_EQ(p.z, p.x * p.y + 1);
  EXPECT_EQ(mesh.positions.front(), (Vec3f{0, -1, 1}));
  EXPECT_EQ(mesh.positions.back(), (Vec3f{2, 1, 3}));
  const TriangleMesh bowl = saddle(3, 2, 4);
  for (const Vec3f& p : bowl.positions) EXPECT_FLOAT_EQ(p.z, 3 * (p.x * p.x - p.y * p.y) / 2);
}

TEST(ProceduralMesh, DistortedBallIsAStarShapedBumpySphere) {
  const TriangleMesh mesh = distortedBall();
  float smallest = 10, largest = 0;
  for (const Vec3f& p : mesh.positions) {
    smallest = std::min(smallest, length(p));
    largest = std::max(largest, length(p));
  }
  // The documented range, and far enough from 1 that it is not a sphere.
  EXPECT_GE(smallest, 0.5f);
  EXPECT_LE(largest, 1.5f);
  EXPECT_LT(smallest, 0.75f);
  EXPECT_GT(largest, 1.2f);
  // Deterministic: the same call gives the same bits.
  const TriangleMesh again = distortedBall();
  EXPECT_TRUE(std::ranges::equal(mesh.positions, again.positions));
  EXPECT_EQ(mesh.triangles, again.triangles);
}

struct BadArgumentCase {
  const char* name;
  std::function<void()> call;
  const char* message;
};
const BadArgumentCase kBadArgumentCases[] = {
    {"sphere frequency 0", [] { geodesicSphere(1, 0); }, "1 <= frequency"},
    {"sphere radius 0", [] { geodesicSphere(0, 4); }, "radius > 0"},
    {"cylinder 2 around", [] { cylinder(1, 1, 2, 4); }, "3 <= segmentsAround"},
    {"cylinder no height", [] { cylinder(1, 0, 8, 4); }, "height > 0"},
    {"self-intersecting torus", [] { torus(1, 1, 8, 8); }, "minorRadius < majorRadius"},
    {"empty height field",
     [] {
       heightField([](float, float) { return 0.0f; }, {1, 1, 0, 1, 4, 4});
     },
     "grid.minX < grid.maxX"},
    {"NaN height", [] { heightField([](float, float) { return std::nanf(""); }, {}); },
     "isfinite\\(z\\)"},
};

TEST(ProceduralMeshDeathTest, BadArgumentsFailAChecksNamingTheArgument) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  for (const BadArgumentCase& c : kBadArgumentCases) {
    SCOPED_TRACE(c.name);
    EXPECT_DEATH(c.call(), c.message);
  }
}

}  // namespace
}  // namespace kinvis
