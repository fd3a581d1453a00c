// The surface walk: straight lines on flat meshes, geodesics on curved ones, reflection at open
// boundaries, and carried vectors staying tangent.
#include "runtime/surface/surface_walk.h"

#include <cmath>
#include <numbers>
#include <vector>

#include <gtest/gtest.h>

#include "base/random.h"
#include "runtime/surface/procedural_mesh.h"

namespace kinvis {
namespace {

SurfaceMesh flatSquare(int cells) {
  HeightFieldGrid grid;
  grid.cellsX = grid.cellsY = cells;
  return SurfaceMesh::build(heightField([](float, float) { return 0.0f; }, grid));
}

// Finds the face holding a point of a flat mesh in the z = 0 plane.
SurfacePoint locate(const SurfaceMesh& mesh, Vec3f p) {
  for (std::uint32_t f = 0; f < mesh.faceCount(); ++f) {
    const Vec3f a = mesh.corner(f, 0), b = mesh.corner(f, 1), c = mesh.corner(f, 2);
    const float area = cross(b - a, c - a).z;
    const Vec3f bary{cross(b - p, c - p).z / area, cross(c - p, a - p).z / area,
                     cross(a - p, b - p).z / area};
    if (bary.x >= 0 && bary.y >= 0 && bary.z >= 0) return {f, bary};
  }
  ADD_FAILURE() << "point " << p << " is not on the mesh";
  return {};
}

TEST(SurfaceWalk, StraightLineAcrossManyFacesOfAPlane) {
  const SurfaceMesh mesh = flatSquare(40);
  const SurfaceWalker walker(mesh);
  const Vec3f start{-0.83f, -0.61f, 0};
  SurfacePoint point = locate(mesh, start);
  const Vec3f step = normalize(Vec3f{1, 0.7f, 0}) * 1.5f;
  Vec3f carried[1] = {Vec3f{0.3f, -0.2f, 0}};
  EXPECT_FLOAT_EQ(walker.walk(point, step, carried), length(step));
  const Vec3f end = mesh.pointAt(point.face, point.barycentric);
  EXPECT_NEAR(length(end - (start + step)), 0, 1e-5f) << end;
  EXPECT_TRUE(validBarycentric(point.barycentric));
  // On a plane, unfolding across edges changes nothing.
  EXPECT_NEAR(length(carried[0] - Vec3f{0.3f, -0.2f, 0}), 0, 1e-5f);
}

TEST(SurfaceWalk, ReflectsAtAnOpenBoundary) {
  const SurfaceMesh mesh = flatSquare(8);
  const SurfaceWalker walker(mesh);
  SurfacePoint point = locate(mesh, {0.5f, 0.1f, 0});
  Vec3f carried[1] = {Vec3f{1, 0, 0}};
  // 0.5 to the edge at x = 1, then 0.3 back.
  walker.walk(point, {0.8f, 0, 0}, carried);
  const Vec3f end = mesh.pointAt(point.face, point.barycentric);
  EXPECT_NEAR(end.x, 0.7f, 1e-4f);
  EXPECT_NEAR(end.y, 0.1f, 1e-4f);
  EXPECT_NEAR(carried[0].x, -1, 1e-5f);
}

TEST(SurfaceWalk, GeodesicAroundACylinderReturnsToItsStart) {
  // Walking perpendicular to the axis of a cylinder follows a circle (a geodesic) and comes back
  // after one perimeter of the polygonal cross-section.
  const int around = 48;
  const float radius = 1;
  const SurfaceMesh mesh = SurfaceMesh::build(cylinder(radius, 2, around, 8));
  const SurfaceWalker walker(mesh);
  SurfacePoint point{0, {0.4f, 0.3f, 0.3f}};
  const Vec3f start = mesh.pointAt(point.face, point.barycentric);
  const Vec3f axis{0, 0, 1};
  const Vec3f heading = normalize(cross(axis, mesh.faceNormals()[point.face]));
  const float perimeter = 2 * around * radius * std::sin(std::numbers::pi_v<float> / around);
  // Many small steps, as the simulation takes them.
  Vec3f direction = heading;
  const int steps = 500;
  for (int s = 0; s < steps; ++s) {
    Vec3f carried[1] = {direction};
    walker.walk(point, direction * (perimeter / steps), carried);
    direction = normalize(carried[0]);
    ASSERT_TRUE(validBarycentric(point.barycentric));
    ASSERT_NEAR(dot(direction, mesh.faceNormals()[point.face]), 0, 1e-5f);
  }
  const Vec3f end = mesh.pointAt(point.face, point.barycentric);
  EXPECT_NEAR(length(end - start), 0, 2e-3f) << start << " -> " << end;
}

TEST(SurfaceWalk, ThousandsOfRandomStepsStayValidOnAClosedMesh) {
  const SurfaceMesh mesh = SurfaceMesh::build(distortedBall());
  const SurfaceWalker walker(mesh);
  CounterRandom random(7, 0, 0);
  SurfacePoint point{123, {0.2f, 0.5f, 0.3f}};
  for (int s = 0; s < 20000; ++s) {
    const Vec3f d{random.uniform(-1, 1), random.uniform(-1, 1), random.uniform(-1, 1)};
    walker.walk(point, d * (0.5f * mesh.meanEdgeLength()));
    ASSERT_LT(point.face, mesh.faceCount());
    ASSERT_TRUE(validBarycentric(point.barycentric)) << point.barycentric;
  }
}

// The batch walk gives walk()'s results to the bit: short moves that stay in their face (its
// branch-free path), long ones that cross edges (handed to walk()), and zero moves.
TEST(SurfaceWalk, WalkEachEqualsWalkingEachPoint) {
  const SurfaceMesh mesh = SurfaceMesh::build(distortedBall());
  const SurfaceWalker walker(mesh);
  CounterRandom random(9, 0, 0);
  const std::size_t count = 5000;
  std::vector<std::uint32_t> face(count);
  std::vector<Vec3f> barycentric(count), displacement(count), carried(count);
  for (std::size_t i = 0; i < count; ++i) {
    face[i] = static_cast<std::uint32_t>(random.next() % mesh.faceCount());
    float u = random.uniform(), v = random.uniform();
    if (u + v > 1) {
      u = 1 - u;
      v = 1 - v;
    }
    barycentric[i] = {1 - u - v, u, v};
    const float size = i % 10 == 0 ? 0.0f : (i % 3 == 0 ? 2.0f : 0.05f) * mesh.meanEdgeLength();
    displacement[i] =
        Vec3f{random.uniform(-1, 1), random.uniform(-1, 1), random.uniform(-1, 1)} * size;
    carried[i] = {random.uniform(-1, 1), random.uniform(-1, 1), random.uniform(-1, 1)};
  }
  std::vector<std::uint32_t> expectedFace(face);
  std::vector<Vec3f> expectedBarycentric(barycentric), expectedCarried(carried);
  for (std::size_t i = 0; i < count; ++i) {
    SurfacePoint point{expectedFace[i], expectedBarycentric[i]};
    walker.walk(point, displacement[i], std::span<Vec3f>(&expectedCarried[i], 1));
    expectedFace[i] = point.face;
    expectedBarycentric[i] = point.barycentric;
  }
  SurfaceWalker::BatchScratch scratch;
  walker.walkEach(face, barycentric, displacement, carried, scratch);
  std::size_t crossed = 0;
  for (std::size_t i = 0; i < count; ++i) {
    crossed += face[i] != expectedFace[i] || scratch.pending[i];
    ASSERT_EQ(face[i], expectedFace[i]) << "point " << i;
    ASSERT_EQ(barycentric[i], expectedBarycentric[i]) << "point " << i;
    ASSERT_EQ(carried[i], expectedCarried[i]) << "point " << i;
  }
  EXPECT_GT(crossed, count / 10);          // the walk() path ran
  EXPECT_LT(crossed, count - count / 10);  // and so did the branch-free one
}

}  // namespace
}  // namespace kinvis
