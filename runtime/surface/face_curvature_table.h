// The curvature a particle samples on a face, read from a per-face table built once from the
// vertex curvatures: what every particle needs every step, so it is kept small and fast.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "base/vec.h"
#include "runtime/surface/mesh_curvature.h"
#include "runtime/surface/surface_mesh.h"

namespace kinvis {

// sampleCurvature's result for many samples a step (every particle): the corners' doubled-angle
// directions in each face's basis are computed once, so a sample is a few multiply-adds and
// two square roots. 72 bytes a face. Agrees with sampleCurvature to rounding (float here).
class FaceCurvatureTable {
 public:
  FaceCurvatureTable() = default;
  FaceCurvatureTable(const SurfaceMesh& mesh, const VertexCurvature& curvature);

  struct Sample {
    Vec3f direction1;      // unit, in the face plane
    float anisotropy = 0;  // blended linearly
    float absK1 = 0;       // |k1 blended linearly|
  };
  Sample sample(std::uint32_t face, Vec3f barycentric) const;
  bool empty() const { return faces_.empty(); }

  // sample(face[i], barycentric[i]) for each i, the same to the bit, into the three outputs:
  // the corners' values are read one sample at a time, the rest (square roots, a division)
  // runs vectorised over the batch. `scratch`: kScratchPerSample floats a sample.
  static constexpr std::size_t kScratchPerSample = 3;
  void sampleEach(std::span<const std::uint32_t> face, std::span<const Vec3f> barycentric,
                  std::span<Vec3f> direction1, std::span<float> anisotropy, std::span<float> absK1,
                  std::span<float> scratch) const;

 private:
  struct Face {
    Vec3f u, v;  // the face's basis, as sampleCurvature's
    float cos2[3], sin2[3], anisotropy[3], k1[3];
  };
  std::vector<Face> faces_;
};

// Inline: it runs for single particles (births) too.
inline FaceCurvatureTable::Sample FaceCurvatureTable::sample(std::uint32_t face, Vec3f b) const {
  const Face& f = faces_[face];
  Sample s;
  float cos2 = 0, sin2 = 0, k1 = 0;
  for (int c = 0; c < 3; ++c) {
    const float w = b[c];
    cos2 += w * f.cos2[c];
    sin2 += w * f.sin2[c];
    s.anisotropy += w * f.anisotropy[c];
    k1 += w * f.k1[c];
  }
  s.absK1 = std::abs(k1);
  float magnitude = std::sqrt(cos2 * cos2 + sin2 * sin2);
  if (!(magnitude > 1e-6f)) {
    // The corners cancel out: the nearest corner's direction, as sampleCurvature does.
    int heaviest = 0;
    for (int c = 1; c < 3; ++c)
      if (b[c] > b[heaviest]) heaviest = c;
    cos2 = f.cos2[heaviest];
    sin2 = f.sin2[heaviest];
    magnitude = std::sqrt(cos2 * cos2 + sin2 * sin2);
    if (!(magnitude > 0)) {
      s.direction1 = f.u;
      return s;
    }
  }
  // Half the doubled angle, as in sampleCurvature.
  const float c = cos2 / magnitude;
  const float ca = std::sqrt(std::max(0.0f, 0.5f * (1 + c)));
  const float sa = std::copysign(std::sqrt(std::max(0.0f, 0.5f * (1 - c))), sin2);
  // u and v are orthonormal and ca² + sa² = 1: the blend is a unit vector already.
  s.direction1 = f.u * ca + f.v * sa;
  return s;
}

}  // namespace kinvis
