// Moving a point over a triangle mesh without ever leaving it (Lum et al. 2002, §3.1 for
// meshes: "constraining the particles to lie on the mesh"). A point is a face and barycentric
// coordinates; a move follows a straight line in the face's plane and, where it reaches an
// edge, continues into the neighbouring face with its direction unfolded about the shared
// edge (a hinge rotation, the discrete geodesic continuation). At an open boundary the
// direction is reflected, so particles stay on open meshes too.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "base/vec.h"
#include "runtime/surface/surface_mesh.h"

namespace kinvis {

struct SurfacePoint {
  std::uint32_t face = 0;
  Vec3f barycentric{1.0f / 3, 1.0f / 3, 1.0f / 3};
};

class SurfaceWalker {
 public:
  explicit SurfaceWalker(const SurfaceMesh& mesh);

  const SurfaceMesh& mesh() const { return *mesh_; }

  // Moves `point` by `displacement` (projected into the face's plane first), crossing edges as
  // needed. Each vector in `carried` (the particle's velocity, say) is unfolded with the path,
  // so it stays tangent to the face the point ends on. Returns the distance actually walked,
  // which is shorter only when the path needed more than kMaxCrossings edge crossings.
  float walk(SurfacePoint& point, Vec3f displacement, std::span<Vec3f> carried = {}) const;

  // walkEach's scratch, which the caller keeps from one batch to the next.
  struct BatchScratch {
    std::vector<Vec3f> normal, gradient0, gradient1, gradient2;  // each point's face's
    std::vector<std::uint8_t> pending;
  };
  // walk() for a batch of points, each carrying one vector: the same results as
  // walk({face[i], barycentric[i]}, displacement[i], {&carried[i], 1}) for each i. Moves that
  // end in their own face (most: a step is a fraction of a face) go through a branch-free
  // loop that vectorises, the rest through walk().
  void walkEach(std::span<std::uint32_t> face, std::span<Vec3f> barycentric,
                std::span<const Vec3f> displacement, std::span<Vec3f> carried,
                BatchScratch& scratch) const;

  // Removes the component of v along the face normal.
  Vec3f projectToFace(std::uint32_t face, Vec3f v) const {
    const Vec3f n = mesh_->faceNormals()[face];
    return v - n * dot(n, v);
  }

  static constexpr int kMaxCrossings = 256;

 private:
  const SurfaceMesh* mesh_;
  // Gradients of the three barycentric coordinates over each face: a displacement d changes
  // barycentric i by dot(gradients_[3f + i], d).
  std::vector<Vec3f> gradients_;
};

// True when the barycentric coordinates are a valid point of a face: each in [-tolerance, 1 +
// tolerance] and summing to 1 within tolerance.
bool validBarycentric(Vec3f b, float tolerance = 1e-4f);

}  // namespace kinvis
