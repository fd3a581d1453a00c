#include "runtime/surface/procedural_mesh.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

#include "base/check.h"

namespace kinvis {
namespace {

using Triangle = std::array<std::uint32_t, 3>;

std::uint32_t indexOf(std::size_t i) {
  return static_cast<std::uint32_t>(i);
}

// Vertex (i, j) of a grid that is `columns` wide and wraps around in i when wrapI is set (and
// in j when wrapJ is set), so the seam shares its vertices instead of repeating them.
struct GridIndexer {
  int columns, rows;
  bool wrapI, wrapJ;
  std::uint32_t operator()(int i, int j) const {
    if (wrapI) i %= columns;
    if (wrapJ) j %= rows;
    return indexOf(static_cast<std::size_t>(j) * static_cast<std::size_t>(columns) +
                   static_cast<std::size_t>(i));
  }
};

// Two triangles per cell, counter-clockwise when the i direction crossed with the j direction
// points outwards. cellsI × cellsJ cells.
void addGridTriangles(const GridIndexer& at, int cellsI, int cellsJ,
                      std::vector<Triangle>& triangles) {
  triangles.reserve(triangles.size() +
                    2 * static_cast<std::size_t>(cellsI) * static_cast<std::size_t>(cellsJ));
  for (int j = 0; j < cellsJ; ++j)
    for (int i = 0; i < cellsI; ++i) {
      triangles.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
      triangles.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
    }
}

// The regular icosahedron (vertices (0, ±1, ±φ) and their cyclic permutations), faces
// counter-clockwise seen from outside.
constexpr double kGolden = 1.6180339887498949;
constexpr std::array<std::array<double, 3>, 12> kIcosahedronVertices = {{
    {-1, kGolden, 0},
    {1, kGolden, 0},
    {-1, -kGolden, 0},
    {1, -kGolden, 0},
    {0, -1, kGolden},
    {0, 1, kGolden},
    {0, -1, -kGolden},
    {0, 1, -kGolden},
    {kGolden, 0, -1},
    {kGolden, 0, 1},
    {-kGolden, 0, -1},
    {-kGolden, 0, 1},
}};
constexpr std::array<std::array<int, 3>, 20> kIcosahedronFaces = {{
    {0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
    {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
    {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1},
}};

Vec3d icosahedronVertex(int v) {
  const auto& p = kIcosahedronVertices[static_cast<std::size_t>(v)];
  return {p[0], p[1], p[2]};
}

Vec3f onSphere(Vec3d p, float radius) {
  const Vec3d q = normalize(p) * static_cast<double>(radius);
  return {static_cast<float>(q.x), static_cast<float>(q.y), static_cast<float>(q.z)};
}

}  // namespace

TriangleMesh geodesicSphere(float radius, int frequency) {
  KINVIS_CHECK(radius > 0 && std::isfinite(radius));
  KINVIS_CHECK_LE(1, frequency);
  // 20 f² faces must fit the uint32 corner indices with room to spare.
  KINVIS_CHECK_LE(frequency, 4096);
  const int f = frequency;
  TriangleMesh mesh;
  mesh.positions.reserve(10 * static_cast<std::size_t>(f) * static_cast<std::size_t>(f) + 2);
  for (int v = 0; v < 12; ++v) mesh.positions.push_back(onSphere(icosahedronVertex(v), radius));

  // Points inside an icosahedron edge belong to both faces that share it: make them once per
  // edge, ordered from the lower-numbered corner, so neighbouring faces use the same vertices
  // (bit-identical positions, no welding).
  std::array<std::array<std::int64_t, 12>, 12> edgeStart;
  for (auto& row : edgeStart) row.fill(-1);
  for (const auto& face : kIcosahedronFaces)
    for (int c = 0; c < 3; ++c) {
      const int a = std::min(face[c], face[(c + 1) % 3]);
      const int b = std::max(face[c], face[(c + 1) % 3]);
      if (edgeStart[a][b] >= 0) continue;
      edgeStart[a][b] = static_cast<std::int64_t>(mesh.positions.size());
      for (int s = 1; s < f; ++s) {
        const double t = static_cast<double>(s) / f;
        mesh.positions.push_back(
            onSphere(icosahedronVertex(a) * (1 - t) + icosahedronVertex(b) * t, radius));
      }
    }
  // The vertex s steps of f from corner `from` towards corner `to`.
  auto edgeVertex = [&](int from, int to, int s) -> std::uint32_t {
    if (s == 0) return indexOf(static_cast<std::size_t>(from));
    if (s == f) return indexOf(static_cast<std::size_t>(to));
    if (from < to) return indexOf(static_cast<std::size_t>(edgeStart[from][to] + s - 1));
    return indexOf(static_cast<std::size_t>(edgeStart[to][from] + (f - s) - 1));
  };

  mesh.triangles.reserve(20 * static_cast<std::size_t>(f) * static_cast<std::size_t>(f));
  std::vector<std::uint32_t> lattice;
  for (const auto& face : kIcosahedronFaces) {
    const int a = face[0], b = face[1], c = face[2];
    // Lattice point (i, j) is A + (B − A)·i/f + (C − A)·j/f, for i, j ≥ 0 and i + j ≤ f.
    lattice.assign(static_cast<std::size_t>((f + 1) * (f + 1)), 0);
    auto at = [&](int i, int j) -> std::uint32_t& {
      return lattice[static_cast<std::size_t>(j * (f + 1) + i)];
    };
    for (int j = 0; j <= f; ++j)
      for (int i = 0; i + j <= f; ++i) {
        if (j == 0)
          at(i, j) = edgeVertex(a, b, i);
        else if (i == 0)
          at(i, j) = edgeVertex(a, c, j);
        else if (i + j == f)
          at(i, j) = edgeVertex(b, c, j);
        else {
          at(i, j) = indexOf(mesh.positions.size());
          const Vec3d p = (icosahedronVertex(a) * static_cast<double>(f - i - j) +
                           icosahedronVertex(b) * static_cast<double>(i) +
                           icosahedronVertex(c) * static_cast<double>(j));
          mesh.positions.push_back(onSphere(p, radius));
        }
      }
    // Both triangle kinds keep the orientation of (A, B, C).
    for (int j = 0; j < f; ++j)
      for (int i = 0; i + j < f; ++i) {
        mesh.triangles.push_back({at(i, j), at(i + 1, j), at(i, j + 1)});
        if (i + j + 1 < f) mesh.triangles.push_back({at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)});
      }
  }
  return mesh;
}

TriangleMesh cylinder(float radius, float height, int segmentsAround, int segmentsAlong) {
  KINVIS_CHECK(radius > 0 && std::isfinite(radius));
  KINVIS_CHECK(height > 0 && std::isfinite(height));
  KINVIS_CHECK_LE(3, segmentsAround);
  KINVIS_CHECK_LE(1, segmentsAlong);
  TriangleMesh mesh;
  mesh.positions.reserve(static_cast<std::size_t>(segmentsAround) *
                         static_cast<std::size_t>(segmentsAlong + 1));
  for (int j = 0; j <= segmentsAlong; ++j) {
    const double z = height * (static_cast<double>(j) / segmentsAlong - 0.5);
    for (int i = 0; i < segmentsAround; ++i) {
      const double angle = 2 * std::numbers::pi * i / segmentsAround;
      mesh.positions.push_back({static_cast<float>(radius * std::cos(angle)),
                                static_cast<float>(radius * std::sin(angle)),
                                static_cast<float>(z)});
    }
  }
  // Around (i) × along (j) = (−sin, cos, 0) × (0, 0, 1) = outward.
  addGridTriangles({segmentsAround, segmentsAlong + 1, true, false}, segmentsAround, segmentsAlong,
                   mesh.triangles);
  return mesh;
}

TriangleMesh torus(float majorRadius, float minorRadius, int segmentsMajor, int segmentsMinor) {
  KINVIS_CHECK(minorRadius > 0 && std::isfinite(majorRadius));
  KINVIS_CHECK_LT(minorRadius, majorRadius);
  KINVIS_CHECK_LE(3, segmentsMajor);
  KINVIS_CHECK_LE(3, segmentsMinor);
  TriangleMesh mesh;
  mesh.positions.reserve(static_cast<std::size_t>(segmentsMajor) *
                         static_cast<std::size_t>(segmentsMinor));
  for (int j = 0; j < segmentsMinor; ++j) {
    const double theta = 2 * std::numbers::pi * j / segmentsMinor;
    const double ring = majorRadius + minorRadius * std::cos(theta);
    for (int i = 0; i < segmentsMajor; ++i) {
      const double phi = 2 * std::numbers::pi * i / segmentsMajor;
      mesh.positions.push_back({static_cast<float>(ring * std::cos(phi)),
                                static_cast<float>(ring * std::sin(phi)),
                                static_cast<float>(minorRadius * std::sin(theta))});
    }
  }
  // ∂p/∂φ × ∂p/∂θ ∝ (cos θ cos φ, cos θ sin φ, sin θ), the outward normal.
  addGridTriangles({segmentsMajor, segmentsMinor, true, true}, segmentsMajor, segmentsMinor,
                   mesh.triangles);
  return mesh;
}

TriangleMesh heightField(const std::function<float(float x, float y)>& height,
                         const HeightFieldGrid& grid) {
  KINVIS_CHECK(static_cast<bool>(height));
  KINVIS_CHECK(std::isfinite(grid.minX) && std::isfinite(grid.maxX) && grid.minX < grid.maxX);
  KINVIS_CHECK(std::isfinite(grid.minY) && std::isfinite(grid.maxY) && grid.minY < grid.maxY);
  KINVIS_CHECK_LE(1, grid.cellsX);
  KINVIS_CHECK_LE(1, grid.cellsY);
  TriangleMesh mesh;
  mesh.positions.reserve(static_cast<std::size_t>(grid.cellsX + 1) *
                         static_cast<std::size_t>(grid.cellsY + 1));
  for (int j = 0; j <= grid.cellsY; ++j) {
    const double ty = static_cast<double>(j) / grid.cellsY;
    const auto y = static_cast<float>(grid.minY + (grid.maxY - grid.minY) * ty);
    for (int i = 0; i <= grid.cellsX; ++i) {
      const double tx = static_cast<double>(i) / grid.cellsX;
      const auto x = static_cast<float>(grid.minX + (grid.maxX - grid.minX) * tx);
      const float z = height(x, y);
      KINVIS_CHECK(std::isfinite(z));
      mesh.positions.push_back({x, y, z});
    }
  }
  // x × y = +z.
  addGridTriangles({grid.cellsX + 1, grid.cellsY + 1, false, false}, grid.cellsX, grid.cellsY,
                   mesh.triangles);
  return mesh;
}

TriangleMesh saddle(float curvature, float halfExtent, int cells) {
  KINVIS_CHECK(std::isfinite(curvature));
  KINVIS_CHECK(halfExtent > 0 && std::isfinite(halfExtent));
  return heightField([curvature](float x, float y) { return curvature * (x * x - y * y) / 2; },
                     {-halfExtent, halfExtent, -halfExtent, halfExtent, cells, cells});
}

TriangleMesh distortedBall() {
  TriangleMesh mesh = geodesicSphere(1, 28);
  for (Vec3f& p : mesh.positions) {
    const double x = p.x, y = p.y, z = p.z;  // unit length: the sphere has radius 1
    const double r = 1 + 0.20 * (3 * z * z - 1) / 2 + 0.25 * (x * x * x - 3 * x * y * y) +
                     0.15 * (x * x * x * x + y * y * y * y + z * z * z * z - 0.6);
    p = Vec3f{static_cast<float>(x * r), static_cast<float>(y * r), static_cast<float>(z * r)};
  }
  return mesh;
}

}  // namespace kinvis
