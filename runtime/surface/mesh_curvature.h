// Per-vertex principal curvatures and directions of a triangle mesh, for the particle rules of
// Lum et al. 2002, §3.2 (particles follow the first principal curvature direction) and the
// curvature-scaled colour and density rules.
//
// Estimator: Rusinkiewicz 2004, "Estimating curvatures and their derivatives on triangle
// meshes". Each face gets a second fundamental form II from the differences of its corners'
// normals along its three edges (II·e = Δn, least squares: 6 equations, 3 unknowns). Each
// face's II is rotated into the tangent frame of each of its corners and averaged with the
// corner's mixed Voronoi area (Meyer et al. 2003, "Discrete differential-geometry operators for
// triangulated 2-manifolds": A_mixed, which handles obtuse triangles). The per-vertex tensors can
// then be smoothed over the 1-ring, and each 2×2 tensor is diagonalised in closed form.
//
// Conventions, the same as the volume store's (formats/STORE.md, "Curvature"):
//  * Sign: curvature is positive where the surface bends away from its outward normal, i.e.
//    II = dn/ds with the outward normal, so a sphere of radius r has k1 = k2 = +1/r, convex
//    regions are positive and the inside of a torus's hole is negative along the major circle.
//  * Order: "first" is the curvature of larger magnitude, |k1| ≥ |k2| (on a tie the larger
//    value), and direction1 is its unit tangent direction, direction2 = normal × direction1.
//  * Directions are line fields: d and −d mean the same, and the sign returned is arbitrary.
//    Where k1 ≈ k2 (umbilics, e.g. a sphere), |k1| ≈ |k2| (k1 ≈ −k2, the middle of a saddle)
//    or the surface is flat, the direction is still returned but means nothing; `anisotropy`
//    says how far to trust it.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "base/interrupt.h"
#include "base/vec.h"
#include "runtime/surface/surface_mesh.h"

namespace kinvis {

struct CurvatureOptions {
  // Passes of 1-ring smoothing of the curvature tensor (not of the direction vectors, whose
  // sign is arbitrary). Each pass replaces a vertex's tensor by the mean of itself and the
  // area-weighted mean of its neighbours' tensors, each rotated into its tangent frame.
  // Default 1: on an irregular or noisy mesh one pass roughly halves the scatter of the
  // directions the particles follow, while on the smooth analytic surfaces its bias stays well
  // below the estimator's own error (tests/runtime/mesh_curvature_test.cpp measures both).
  int smoothingIterations = 1;
  // Curvature below flatTolerance / meanEdgeLength counts as flat: it is the eps in the
  // anisotropy below, so that noise on a plane gives anisotropy near 0, not anything in [0, 1].
  float flatTolerance = 1e-3f;
  // Run over faces and vertices with TBB; off gives the same result on the calling thread.
  bool threaded = true;
  // Asked between the passes; null: the estimate is never cancelled.
  const Interrupter* interrupter = nullptr;
};

struct VertexCurvature {
  std::vector<float> k1, k2;                  // principal curvatures, 1/length, |k1| ≥ |k2|
  std::vector<Vec3f> direction1, direction2;  // unit tangents of k1 and k2
  // (|k1| − |k2|) / (|k1| + |k2| + eps), in [0, 1]: 0 where direction1 is undefined (umbilic,
  // flat, or k1 = −k2), near 1 where one curvature dominates (a cylinder). The particle rule
  // scales how strongly it follows direction1 by this.
  std::vector<float> anisotropy;
  std::size_t size() const { return k1.size(); }
};

// One vertex per mesh vertex. Vertices no face uses get k1 = k2 = 0, anisotropy 0 and an
// arbitrary tangent frame. Boundary vertices see only one side and are less accurate. Polls
// the interrupt flag between stages (throws CancelledError).
VertexCurvature vertexPrincipalCurvatures(const SurfaceMesh& mesh,
                                          const CurvatureOptions& options = {});

// The curvature at a point of a face, for a particle there.
struct FaceCurvatureSample {
  // The corners' values blended linearly. Where the corners disagree on which curvature is
  // the larger in magnitude (k1 ≈ −k2, a saddle's middle) the blend mixes the two; anisotropy
  // is low there, which is what the particle rule looks at.
  float k1 = 0, k2 = 0;
  float anisotropy = 0;
  // A unit vector in the face plane: the corners' direction1 blended as a line field, so
  // flipping any corner's sign changes nothing. The sign of the result is fixed by the face
  // instead: dot(direction1, corner 1 − corner 0) ≥ 0. direction2 = faceNormal × direction1.
  Vec3f direction1, direction2;
};

// barycentric: weights of the face's corners 0, 1, 2 (non-negative, summing to 1).
FaceCurvatureSample sampleCurvature(const SurfaceMesh& mesh, const VertexCurvature& curvature,
                                    std::uint32_t face, Vec3f barycentric);

}  // namespace kinvis
