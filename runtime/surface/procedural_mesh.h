// Analytic surfaces generated in code: known-answer cases for the curvature and particle tests,
// and the built-in default dataset (the "distorted ball" of Lum et al. 2002, §5). Every
// generator returns shared vertices (no welding needed) and counter-clockwise faces seen from
// the outward side, so SurfaceMesh::build reports no repairs.
#pragma once

#include <functional>

#include "formats/mesh.h"

namespace kinvis {

// An icosahedron with each face cut into frequency² triangles whose vertices are then pushed
// out to the sphere of `radius` about the origin: 20·frequency² triangles, 10·frequency² + 2
// vertices, closed. frequency 1 is the icosahedron itself.
TriangleMesh geodesicSphere(float radius, int frequency);

// The side of a cylinder about the z axis, z in [-height/2, height/2], without caps: its top
// and bottom rings are boundary edges. segmentsAround quads around, segmentsAlong along z,
// each quad split into two triangles (2·segmentsAround·segmentsAlong in all).
TriangleMesh cylinder(float radius, float height, int segmentsAround, int segmentsAlong);

// The ring torus about the z axis, p(φ, θ) = ((R + r cos θ) cos φ, (R + r cos θ) sin φ, r sin θ)
// with R = majorRadius > r = minorRadius > 0 (so it does not intersect itself); φ is cut into
// segmentsMajor steps, θ into segmentsMinor, θ = 0 on the outer equator.
TriangleMesh torus(float majorRadius, float minorRadius, int segmentsMajor, int segmentsMinor);

// The rectangle [minX, maxX] × [minY, maxY] of the xy plane, cut into cellsX × cellsY cells of
// two triangles each, lifted to z = height(x, y). "Outward" is the +z side.
struct HeightFieldGrid {
  float minX = -1, maxX = 1;
  float minY = -1, maxY = 1;
  int cellsX = 64, cellsY = 64;
};
TriangleMesh heightField(const std::function<float(float x, float y)>& height,
                         const HeightFieldGrid& grid);

// The saddle z = curvature·(x² − y²)/2 over [-halfExtent, halfExtent]², cells × cells cells.
// With the +z normal and the kinvis sign convention (runtime/mesh_curvature.h) its principal
// curvatures at the origin are +curvature (along y) and −curvature (along x).
TriangleMesh saddle(float curvature, float halfExtent, int cells);

// The default dataset when no file is given: the paper's "distorted ball" (15872 polygons
// there; its exact shape is not published). Here: geodesicSphere(1, 28), 15680 triangles, with
// each vertex's unit direction u = (x, y, z) moved to radius
//   r(u) = 1 + 0.20·(3z² − 1)/2          (l = 2: stretched along z)
//            + 0.25·(x³ − 3xy²)           (l = 3, m = 3: three lobes round the equator)
//            + 0.15·(x⁴ + y⁴ + z⁴ − 3/5)  (l = 4, cubic: bumps towards the six axes)
// These low-order terms are smooth and large enough that the surface has both convex and
// concave regions (so k1 takes both signs), and r stays within [0.5, 1.5]: a surface that is a
// radial graph over the sphere with r > 0 cannot intersect itself. Deterministic.
TriangleMesh distortedBall();

}  // namespace kinvis
