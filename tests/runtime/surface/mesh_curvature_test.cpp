// vertexPrincipalCurvatures against surfaces with known curvature (STYLE.md practice 9):
// spheres, an open cylinder, a saddle height field (Monge-patch formulas) and a torus, with the
// median and 90th-percentile errors printed and bounded; sampleCurvature's line-field blend.
#include "runtime/surface/mesh_curvature.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <iomanip>
#include <iostream>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "runtime/surface/procedural_mesh.h"
#include "runtime/surface/surface_mesh.h"

namespace kinvis {
namespace {

constexpr double kPi = std::numbers::pi;

// The q-quantile (0 ≤ q ≤ 1) of a non-empty sample, nearest rank.
double quantile(std::vector<double> values, double q) {
  EXPECT_FALSE(values.empty());
  if (values.empty()) return 0;
  const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(values.size())));
  const std::size_t index = std::clamp<std::size_t>(rank, 1, values.size()) - 1;
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(index),
                   values.end());
  return values[index];
}

// Angle in degrees between two lines (d and −d are the same line), after projecting the
// expected direction into the plane normal to `normal`.
double lineAngleDegrees(Vec3f estimated, Vec3f expected, Vec3f normal) {
  const Vec3f projected = normalize(expected - normal * dot(expected, normal));
  const Vec3f unit = normalize(estimated);
  // atan2 of sine and cosine: acos alone loses small angles to float rounding (0.03° at 1).
  return std::atan2(static_cast<double>(length(cross(unit, projected))),
                    std::abs(static_cast<double>(dot(unit, projected)))) *
         180 / kPi;
}

// What one case measures: per-vertex errors of the larger and smaller curvature (relative to a
// curvature scale of the case) and of the first direction, over the vertices the case checks.
struct Errors {
  std::vector<double> k1, k2, direction;
};

struct Bounds {
  double k1Median, k1P90, k2Median, k2P90, directionMedian, directionP90;
};

void report(const char* name, const Errors& e) {
  auto line = [](const char* what, const std::vector<double>& v, const char* unit) {
    if (v.empty()) return;
    std::cout << "  " << what << " median " << quantile(v, 0.5) << unit << ", p90 "
              << quantile(v, 0.9) << unit << ", max " << quantile(v, 1.0) << unit << '\n';
  };
  std::cout << std::setprecision(3) << "[curvature] " << name << " (" << e.k1.size()
            << " vertices)\n";
  line("k1 rel. error", e.k1, "");
  line("k2 rel. error", e.k2, "");
  line("direction1 error", e.direction, "°");
}

void expectWithin(const Errors& e, const Bounds& b) {
  EXPECT_LT(quantile(e.k1, 0.5), b.k1Median);
  EXPECT_LT(quantile(e.k1, 0.9), b.k1P90);
  EXPECT_LT(quantile(e.k2, 0.5), b.k2Median);
  EXPECT_LT(quantile(e.k2, 0.9), b.k2P90);
  if (!e.direction.empty()) {
    EXPECT_LT(quantile(e.direction, 0.5), b.directionMedian);
    EXPECT_LT(quantile(e.direction, 0.9), b.directionP90);
  }
}

// --- Spheres: k1 = k2 = 1/r everywhere, direction undefined (anisotropy ~ 0). ---------------

struct SphereCase {
  const char* name;
  float radius;
  int frequency;
  Bounds bounds;
};
// Measured (1 smoothing pass), k1 / k2 relative error median, p90: r=1 f=32 0.07 %, 0.39 % /
// 0.07 %, 0.08 %; r=250 f=20 0.20 %, 0.91 % / 0.17 %, 0.21 %; r=0.003 f=48 0.03 %, 0.30 % /
// 0.03 %, 0.05 %. The radii span five decades: nothing may depend on the scale.
const SphereCase kSphereCases[] = {
    {"sphere r=1 f=32", 1.0f, 32, {0.0015, 0.008, 0.0015, 0.002, 0, 0}},
    {"sphere r=250 f=20", 250.0f, 20, {0.004, 0.015, 0.004, 0.004, 0, 0}},
    {"sphere r=0.003 f=48", 0.003f, 48, {0.001, 0.006, 0.001, 0.001, 0, 0}},
};

TEST(MeshCurvature, SphereHasCurvatureOneOverRadiusEverywhere) {
  for (const SphereCase& c : kSphereCases) {
    SCOPED_TRACE(c.name);
    const SurfaceMesh mesh = SurfaceMesh::build(geodesicSphere(c.radius, c.frequency));
    const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
    ASSERT_EQ(curvature.size(), mesh.vertexCount());
    Errors e;
    std::vector<double> anisotropy;
    for (std::size_t v = 0; v < mesh.vertexCount(); ++v) {
      EXPECT_GE(std::abs(curvature.k1[v]), std::abs(curvature.k2[v]));
      e.k1.push_back(std::abs(curvature.k1[v] * c.radius - 1));
      e.k2.push_back(std::abs(curvature.k2[v] * c.radius - 1));
      anisotropy.push_back(curvature.anisotropy[v]);
    }
    report(c.name, e);
    expectWithin(e, c.bounds);
    // An umbilic surface: the direction must be flagged as meaningless.
    EXPECT_LT(quantile(anisotropy, 1.0), 0.05);
  }
}

// --- Cylinder: k1 = 1/r across the axis, k2 = 0 along it. -----------------------------------

// Irregular sampling, as in scanned meshes: each vertex moved along the surface by up to
// `jitter` of a cell in each parameter direction (0.25 keeps every face the right way round).
// Raw mt19937 output only, which the standard fixes, so the meshes are the same everywhere.
struct Jitter {
  std::mt19937 rng;
  double amount;
  double operator()(double cell) {
    return amount == 0 ? 0 : (static_cast<double>(rng()) / 4294967296.0 * 2 - 1) * amount * cell;
  }
};

TriangleMesh jitteredCylinder(float radius, float height, int around, int along, double jitter) {
  TriangleMesh mesh = cylinder(radius, height, around, along);
  Jitter offset{std::mt19937(5), jitter};
  for (Vec3f& p : mesh.positions) {
    const double angle = std::atan2(p.y, p.x) + offset(2 * kPi / around);
    // The end rings stay at the ends, so that the cylinder keeps its height.
    const double dz = std::abs(p.z) < height / 2 * 0.999f ? offset(height / along) : 0;
    p = {static_cast<float>(radius * std::cos(angle)), static_cast<float>(radius * std::sin(angle)),
         static_cast<float>(p.z + dz)};
  }
  return mesh;
}

struct CylinderCase {
  const char* name;
  float radius, height;
  int around, along;
  double jitter;
  Bounds bounds;
};
// Measured (1 smoothing pass): regular grids are exact to float rounding (errors ~1e-6, the
// rotational symmetry makes every vertex normal exact); jittered r=1 64x40: k1 median 1.2 %,
// p90 2.9 %, k2 median 0.6 %, p90 2.0 % (of 1/r), direction median 0.32°, p90 0.9°.
const CylinderCase kCylinderCases[] = {
    {"cylinder r=1 64x40", 1.0f, 4.0f, 64, 40, 0, {1e-4, 1e-4, 1e-4, 1e-4, 0.01, 0.01}},
    {"cylinder r=0.2 48x80 (long thin cells)",
     0.2f,
     3.0f,
     48,
     80,
     0,
     {1e-4, 1e-4, 1e-4, 1e-4, 0.01, 0.01}},
    {"jittered cylinder r=1 64x40", 1.0f, 4.0f, 64, 40, 0.25, {0.02, 0.05, 0.012, 0.04, 0.6, 1.8}},
};

TEST(MeshCurvature, CylinderBendsAcrossTheAxisOnly) {
  for (const CylinderCase& c : kCylinderCases) {
    SCOPED_TRACE(c.name);
    const SurfaceMesh mesh =
        SurfaceMesh::build(jitteredCylinder(c.radius, c.height, c.around, c.along, c.jitter));
    const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
    Errors e;
    std::vector<double> anisotropy;
    // The open ends see one side only, and smoothing spreads that one more ring: skip 3 rings.
    const float margin = 3.5f * c.height / static_cast<float>(c.along);
    for (std::size_t v = 0; v < mesh.vertexCount(); ++v) {
      const Vec3f p = mesh.positions()[v];
      if (std::abs(p.z) > c.height / 2 - margin) continue;
      e.k1.push_back(std::abs(curvature.k1[v] * c.radius - 1));
      e.k2.push_back(std::abs(curvature.k2[v] * c.radius));
      const Vec3f around{-p.y, p.x, 0};
      e.direction.push_back(
          lineAngleDegrees(curvature.direction1[v], around, mesh.vertexNormals()[v]));
      anisotropy.push_back(curvature.anisotropy[v]);
    }
    report(c.name, e);
    expectWithin(e, c.bounds);
    EXPECT_GT(quantile(anisotropy, 0.1), 0.9);
  }
}

// --- Monge patch z = f(x, y): with p = fx, q = fy, r = fxx, s = fxy, t = fyy and W = 1 + p² +
// q², the upward normal's Gaussian curvature is K = (rt − s²)/W² and mean curvature
// H = ((1 + q²) r − 2pqs + (1 + p²) t) / (2 W^{3/2}); kinvis's sign (positive bending away
// from the normal) negates H, so the principal curvatures are −H ± sqrt(H² − K). The
// direction of one is the eigenvector of the shape operator −I⁻¹ II (I = [[1 + p², pq],
// [pq, 1 + q²]], II = [[r, s], [s, t]] / sqrt(W)) in (dx, dy), carried to 3-D as
// (dx, dy, p dx + q dy).

struct MongeCurvature {
  double kMax, kMin;
  Vec3f directionMax;
};

MongeCurvature mongeCurvature(double p, double q, double r, double s, double t) {
  const double w = 1 + p * p + q * q;
  const double gauss = (r * t - s * s) / (w * w);
  const double mean = -((1 + q * q) * r - 2 * p * q * s + (1 + p * p) * t) / (2 * std::pow(w, 1.5));
  const double root = std::sqrt(std::max(0.0, mean * mean - gauss));
  MongeCurvature m{mean + root, mean - root, {}};
  // Shape operator S = −I⁻¹ II; (S − kMax) x = 0.
  const double e = 1 + p * p, f = p * q, g = 1 + q * q, det = e * g - f * f;
  const double sq = std::sqrt(w);
  const double s00 = -(g * r - f * s) / (det * sq), s01 = -(g * s - f * t) / (det * sq);
  const double s10 = -(e * s - f * r) / (det * sq), s11 = -(e * t - f * s) / (det * sq);
  double dx = s01, dy = m.kMax - s00;
  if (std::hypot(m.kMax - s11, s10) > std::hypot(dx, dy)) {
    dx = m.kMax - s11;
    dy = s10;
  }
  m.directionMax = normalize(
      Vec3f{static_cast<float>(dx), static_cast<float>(dy), static_cast<float>(p * dx + q * dy)});
  return m;
}

struct HeightFieldCase {
  const char* name;
  TriangleMesh (*make)();
  // Derivatives p, q, r, s, t of the height at (x, y).
  void (*derivatives)(double x, double y, double out[5]);
  double curvatureScale;  // errors are relative to this
  double interiorHalfExtent;
  Bounds bounds;
};
// Measured (1 smoothing pass), errors relative to curvatureScale, median / p90: saddle 0.03 %
// / 0.07 % for both, direction 0.00° / 0.01°; bump 0.04 % / 0.33 % and 0.13 % / 0.35 %,
// direction 0.03° / 0.07°.
const HeightFieldCase kHeightFieldCases[] = {
    {"saddle z=(x²-y²)/2 on [-1,1]² 80x80",
     [] { return saddle(1, 1, 80); },
     [](double x, double y, double out[5]) {
       out[0] = x, out[1] = -y, out[2] = 1, out[3] = 0, out[4] = -1;
     },
     1.0,
     0.9,
     {0.001, 0.002, 0.001, 0.002, 0.05, 0.1}},
    {"bump z=0.3 exp(-2(x²+y²)) 96x96",
     [] {
       return heightField([](float x, float y) { return 0.3f * std::exp(-2 * (x * x + y * y)); },
                          {-1.5f, 1.5f, -1.5f, 1.5f, 96, 96});
     },
     [](double x, double y, double out[5]) {
       const double h = 0.3 * std::exp(-2 * (x * x + y * y));
       out[0] = -4 * x * h, out[1] = -4 * y * h;
       out[2] = (16 * x * x - 4) * h, out[3] = 16 * x * y * h, out[4] = (16 * y * y - 4) * h;
     },
     1.2,
     1.3,
     {0.001, 0.007, 0.003, 0.007, 0.1, 0.2}},
};

TEST(MeshCurvature, HeightFieldsMatchTheMongePatchFormulas) {
  for (const HeightFieldCase& c : kHeightFieldCases) {
    SCOPED_TRACE(c.name);
    const SurfaceMesh mesh = SurfaceMesh::build(c.make());
    const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
    Errors e;
    for (std::size_t v = 0; v < mesh.vertexCount(); ++v) {
      const Vec3f p = mesh.positions()[v];
      if (std::max(std::abs(p.x), std::abs(p.y)) > c.interiorHalfExtent) continue;
      double d[5];
      c.derivatives(p.x, p.y, d);
      const MongeCurvature expected = mongeCurvature(d[0], d[1], d[2], d[3], d[4]);
      const double k1 = curvature.k1[v], k2 = curvature.k2[v];
      // Compare by value, not by |k| order: k1 ≈ −k2 on the saddle, where the order flips.
      e.k1.push_back(std::abs(std::max(k1, k2) - expected.kMax) / c.curvatureScale);
      e.k2.push_back(std::abs(std::min(k1, k2) - expected.kMin) / c.curvatureScale);
      // The direction of the larger value is defined wherever kMax > kMin.
      if (expected.kMax - expected.kMin > 0.2 * c.curvatureScale) {
        const Vec3f estimated = k1 >= k2 ? curvature.direction1[v] : curvature.direction2[v];
        e.direction.push_back(
            lineAngleDegrees(estimated, expected.directionMax, mesh.vertexNormals()[v]));
      }
    }
    report(c.name, e);
    expectWithin(e, c.bounds);
  }
}

TEST(MeshCurvature, SaddleOriginHasCurvaturesPlusAndMinusOne) {
  const SurfaceMesh mesh = SurfaceMesh::build(saddle(1, 1, 64));
  const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
  std::size_t origin = 0;
  for (std::size_t v = 0; v < mesh.vertexCount(); ++v)
    if (length(mesh.positions()[v]) < length(mesh.positions()[origin])) origin = v;
  ASSERT_LT(length(mesh.positions()[origin]), 1e-6f);
  const float k1 = curvature.k1[origin], k2 = curvature.k2[origin];
  std::cout << "[curvature] saddle origin: k1 " << k1 << ", k2 " << k2 << '\n';
  EXPECT_NEAR(std::max(k1, k2), 1.0f, 0.01f);
  EXPECT_NEAR(std::min(k1, k2), -1.0f, 0.01f);
  // k1 = −k2: the |k| order, and so direction1, is undefined here.
  EXPECT_LT(curvature.anisotropy[origin], 0.01f);
  // +1 bends along y (z falls off away from the upward normal), −1 along x.
  const Vec3f positiveDirection =
      k1 >= k2 ? curvature.direction1[origin] : curvature.direction2[origin];
  EXPECT_LT(lineAngleDegrees(positiveDirection, {0, 1, 0}, {0, 0, 1}), 1.0);
}

// --- Torus: k1 = 1/r round the tube (θ direction), k2 = cos θ / (R + r cos θ) round the axis.

struct TorusPoint {
  double theta, phi;
};
TorusPoint torusAngles(Vec3f p, double major) {
  const double ring = std::hypot(p.x, p.y);
  return {std::atan2(p.z, ring - major), std::atan2(p.y, p.x)};
}

TriangleMesh jitteredTorus(float major, float minor, int segmentsMajor, int segmentsMinor,
                           double jitter) {
  TriangleMesh mesh = torus(major, minor, segmentsMajor, segmentsMinor);
  if (jitter == 0) return mesh;
  Jitter offset{std::mt19937(7), jitter};
  for (Vec3f& p : mesh.positions) {
    auto [theta, phi] = torusAngles(p, major);
    theta += offset(2 * kPi / segmentsMinor);
    phi += offset(2 * kPi / segmentsMajor);
    const double ring = major + minor * std::cos(theta);
    p = {static_cast<float>(ring * std::cos(phi)), static_cast<float>(ring * std::sin(phi)),
         static_cast<float>(minor * std::sin(theta))};
  }
  return mesh;
}

// k1 relative to 1/r, k2's error relative to 1/r too (k2 passes through 0 at the top and
// bottom of the tube, where a relative error would mean nothing).
Errors torusErrors(const SurfaceMesh& mesh, const VertexCurvature& curvature, double major,
                   double minor) {
  Errors e;
  for (std::size_t v = 0; v < mesh.vertexCount(); ++v) {
    const auto [theta, phi] = torusAngles(mesh.positions()[v], major);
    const double kMajor = std::cos(theta) / (major + minor * std::cos(theta));
    e.k1.push_back(std::abs(curvature.k1[v] * minor - 1));
    e.k2.push_back(std::abs(curvature.k2[v] - kMajor) * minor);
    const Vec3f aroundTube{static_cast<float>(-std::sin(theta) * std::cos(phi)),
                           static_cast<float>(-std::sin(theta) * std::sin(phi)),
                           static_cast<float>(std::cos(theta))};
    e.direction.push_back(
        lineAngleDegrees(curvature.direction1[v], aroundTube, mesh.vertexNormals()[v]));
  }
  return e;
}

struct TorusCase {
  const char* name;
  float major, minor;
  int segmentsMajor, segmentsMinor;
  double jitter;
  Bounds bounds;
};
// Measured (1 smoothing pass): R=1 r=0.4 128x64: k1 median 0.09 %, p90 0.13 %, k2 median
// 0.18 %, p90 0.33 %, direction median 0.02°, p90 0.04°; R=3 r=1 96x48: 0.15 / 0.24 %, 0.31 /
// 0.43 %, 0.04° / 0.07°; jittered R=1 r=0.4 96x48: 1.4 / 3.4 %, 0.9 / 2.8 %, 0.44° / 1.1°.
const TorusCase kTorusCases[] = {
    {"torus R=1 r=0.4 128x64", 1.0f, 0.4f, 128, 64, 0, {0.002, 0.003, 0.004, 0.007, 0.05, 0.1}},
    {"torus R=3 r=1 96x48", 3.0f, 1.0f, 96, 48, 0, {0.003, 0.005, 0.006, 0.009, 0.1, 0.15}},
    {"jittered torus R=1 r=0.4 96x48",
     1.0f,
     0.4f,
     96,
     48,
     0.25,
     {0.02, 0.05, 0.015, 0.04, 0.8, 2.0}},
};

TEST(MeshCurvature, TorusMatchesItsAnalyticCurvatures) {
  for (const TorusCase& c : kTorusCases) {
    SCOPED_TRACE(c.name);
    const SurfaceMesh mesh = SurfaceMesh::build(
        jitteredTorus(c.major, c.minor, c.segmentsMajor, c.segmentsMinor, c.jitter));
    const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
    const Errors e = torusErrors(mesh, curvature, c.major, c.minor);
    report(c.name, e);
    expectWithin(e, c.bounds);
    // The hole is saddle-shaped: k2 reaches -1/(R - r) on the inner equator.
    const auto [minK2, maxK2] = std::ranges::minmax(curvature.k2);
    EXPECT_LT(minK2, -0.9f / (c.major - c.minor));
    EXPECT_GT(maxK2, 0.9f / (c.major + c.minor));
  }
}

// The estimator is second-order accurate on regular grids: halving the cell size should cut
// the error about four times.
TEST(MeshCurvature, TorusErrorShrinksWithTheCellSize) {
  double previous = 0;
  for (const int segments : {32, 64, 128}) {
    const SurfaceMesh mesh = SurfaceMesh::build(torus(1, 0.4f, 2 * segments, segments));
    const Errors e = torusErrors(mesh, vertexPrincipalCurvatures(mesh), 1, 0.4);
    const double p90 = std::max(quantile(e.k1, 0.9), quantile(e.k2, 0.9));
    std::cout << "[curvature] torus " << 2 * segments << "x" << segments << ": p90 error " << p90
              << '\n';
    if (previous > 0) {
      EXPECT_LT(p90, 0.35 * previous);
    }
    previous = p90;
  }
}

// Why CurvatureOptions::smoothingIterations defaults to 1: on irregular sampling one pass cuts
// the curvature and direction scatter by a third or more, while on the regular analytic meshes
// (which the tests above run with the default) it costs little: measured, one pass took the
// torus 128x64 k2 p90 error from 0.16 % to 0.33 % and the saddle's from 0.04 % to 0.07 %, and
// improved the spheres slightly. A second pass helps the irregular mesh less than the first.
TEST(MeshCurvature, OneSmoothingPassReducesScatterOnAnIrregularMesh) {
  const SurfaceMesh mesh = SurfaceMesh::build(jitteredTorus(1, 0.4f, 96, 48, 0.25));
  Errors byPasses[3];
  for (int passes = 0; passes < 3; ++passes) {
    CurvatureOptions options;
    options.smoothingIterations = passes;
    byPasses[passes] = torusErrors(mesh, vertexPrincipalCurvatures(mesh, options), 1, 0.4);
    const std::string name = "jittered torus, " + std::to_string(passes) + " smoothing passes";
    report(name.c_str(), byPasses[passes]);
  }
  for (auto member : {&Errors::k1, &Errors::k2, &Errors::direction}) {
    EXPECT_LT(quantile(byPasses[1].*member, 0.9), 0.7 * quantile(byPasses[0].*member, 0.9));
    EXPECT_LT(quantile(byPasses[2].*member, 0.9), quantile(byPasses[1].*member, 0.9));
  }
}

TEST(MeshCurvature, ThreadedAndSerialAgree) {
  const SurfaceMesh mesh = SurfaceMesh::build(distortedBall());
  CurvatureOptions serial;
  serial.threaded = false;
  const VertexCurvature a = vertexPrincipalCurvatures(mesh);
  const VertexCurvature b = vertexPrincipalCurvatures(mesh, serial);
  // Each vertex is computed by one task from the same inputs, so the results are identical.
  EXPECT_EQ(a.k1, b.k1);
  EXPECT_EQ(a.k2, b.k2);
  EXPECT_TRUE(std::ranges::equal(a.direction1, b.direction1));
}

// --- The default dataset. -------------------------------------------------------------------

TEST(MeshCurvature, DistortedBallIsClosedAndBothConvexAndConcave) {
  MeshRepairReport repairs;
  const SurfaceMesh mesh = SurfaceMesh::build(distortedBall(), &repairs);
  EXPECT_TRUE(repairs.empty()) << repairs.summary();
  EXPECT_EQ(repairs.boundaryEdges, 0u);
  EXPECT_EQ(repairs.components, 1u);
  EXPECT_EQ(mesh.faceCount(), 15680u);
  const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
  std::size_t concave = 0, saddles = 0;
  for (std::size_t v = 0; v < mesh.vertexCount(); ++v) {
    ASSERT_TRUE(std::isfinite(curvature.k1[v]) && std::isfinite(curvature.k2[v]));
    ASSERT_NEAR(length(curvature.direction1[v]), 1.0f, 1e-5f);
    ASSERT_LT(std::abs(dot(curvature.direction1[v], mesh.vertexNormals()[v])), 1e-5f);
    ASSERT_LT(std::abs(dot(curvature.direction1[v], curvature.direction2[v])), 1e-5f);
    if (curvature.k1[v] < 0) ++concave;
    if (curvature.k1[v] * curvature.k2[v] < 0) ++saddles;
  }
  const double n = static_cast<double>(mesh.vertexCount());
  std::cout << "[curvature] distorted ball: " << 100 * concave / n << " % of vertices with k1 < 0, "
            << 100 * saddles / n << " % saddle-shaped, k1 in ["
            << *std::ranges::min_element(curvature.k1) << ", "
            << *std::ranges::max_element(curvature.k1) << "]\n";
  // Regions, not a few noisy vertices, of each kind.
  EXPECT_GT(concave, mesh.vertexCount() / 50);
  EXPECT_LT(concave, mesh.vertexCount() / 2);
  EXPECT_GT(saddles, mesh.vertexCount() / 20);
}

// --- sampleCurvature. -----------------------------------------------------------------------

TEST(MeshCurvature, SampledDirectionIsAUnitTangentOfTheFaceAndIgnoresCornerSigns) {
  const SurfaceMesh mesh = SurfaceMesh::build(distortedBall());
  const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
  std::mt19937 rng(11);
  auto unit = [&] { return static_cast<float>(rng() >> 8) / 16777216.0f; };
  for (int trial = 0; trial < 2000; ++trial) {
    const auto face = static_cast<std::uint32_t>(rng() % mesh.faceCount());
    float b1 = unit(), b2 = unit();
    if (b1 + b2 > 1) b1 = 1 - b1, b2 = 1 - b2;
    const Vec3f barycentric{1 - b1 - b2, b1, b2};
    const FaceCurvatureSample s = sampleCurvature(mesh, curvature, face, barycentric);
    const Vec3f normal = mesh.faceNormals()[face];
    ASSERT_NEAR(length(s.direction1), 1.0f, 1e-5f);
    ASSERT_NEAR(length(s.direction2), 1.0f, 1e-5f);
    ASSERT_LT(std::abs(dot(s.direction1, normal)), 1e-5f);
    ASSERT_LT(std::abs(dot(s.direction1, s.direction2)), 1e-5f);
    const auto& t = mesh.triangles()[face];
    float k1 = 0;
    for (int c = 0; c < 3; ++c) k1 += barycentric[c] * curvature.k1[t[c]];
    ASSERT_FLOAT_EQ(s.k1, k1);
    // Flip one corner's direction: a line field does not notice.
    VertexCurvature flipped = curvature;
    const std::uint32_t corner = t[static_cast<std::size_t>(trial % 3)];
    flipped.direction1[corner] = -flipped.direction1[corner];
    const FaceCurvatureSample f = sampleCurvature(mesh, flipped, face, barycentric);
    ASSERT_EQ(f.direction1, s.direction1) << "face " << face << ", corner " << trial % 3;
    ASSERT_EQ(f.k1, s.k1);
  }
}

TEST(MeshCurvature, SampledDirectionAtACornerIsThatCornersDirection) {
  const SurfaceMesh mesh = SurfaceMesh::build(torus(1, 0.4f, 64, 32));
  const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
  for (std::uint32_t face = 0; face < mesh.faceCount(); face += 97)
    for (int c = 0; c < 3; ++c) {
      Vec3f barycentric{};
      barycentric[c] = 1;
      const FaceCurvatureSample s = sampleCurvature(mesh, curvature, face, barycentric);
      const std::uint32_t v = mesh.triangles()[face][c];
      EXPECT_EQ(s.k1, curvature.k1[v]);
      EXPECT_EQ(s.k2, curvature.k2[v]);
      EXPECT_LT(lineAngleDegrees(s.direction1, curvature.direction1[v], mesh.faceNormals()[face]),
                0.01);
    }
}

TEST(MeshCurvature, SampledDirectionOnACylinderGoesAroundTheAxis) {
  const SurfaceMesh mesh = SurfaceMesh::build(cylinder(1, 2, 48, 24));
  const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
  std::vector<double> errors;
  for (std::uint32_t face = 0; face < mesh.faceCount(); ++face) {
    const Vec3f centre = mesh.pointAt(face, {1.0f / 3, 1.0f / 3, 1.0f / 3});
    if (std::abs(centre.z) > 0.7f) continue;
    const FaceCurvatureSample s =
        sampleCurvature(mesh, curvature, face, {1.0f / 3, 1.0f / 3, 1.0f / 3});
    errors.push_back(
        lineAngleDegrees(s.direction1, {-centre.y, centre.x, 0}, mesh.faceNormals()[face]));
  }
  EXPECT_LT(quantile(errors, 1.0), 1.0);
}

}  // namespace
}  // namespace kinvis
