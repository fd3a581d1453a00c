#include "runtime/surface/face_curvature_table.h"

#include <algorithm>
#include <cmath>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "base/check.h"
#include "base/target_clones.h"

namespace kinvis {
namespace {

// The arrays sampleEach keeps per sample, in its scratch.
struct BlendArrays {
  float *cos2, *sin2, *fallback;
  BlendArrays(std::span<float> scratch, std::size_t n)
      : cos2(scratch.data()), sin2(cos2 + n), fallback(sin2 + n) {}
};

// The vectorised part of FaceCurvatureTable::sample: from the blended doubled angle to the
// half angle's cosine and sine, which replace it in place; exactly sample()'s operations, lane
// by lane (no FMA, selects for its branch). Lanes whose corners cancel out are marked for
// sample()'s fallback. (Writing the Vec3f directions here too keeps GCC from vectorising.)
KINVIS_CLONE_FOR_AVX512 void halfAngles(std::size_t n, float* __restrict cos2s,
                                        float* __restrict sin2s, float* __restrict fallback) {
  for (std::size_t i = 0; i < n; ++i) {
    const float cos2 = cos2s[i], sin2 = sin2s[i];
    const float magnitude = std::sqrt(cos2 * cos2 + sin2 * sin2);
    const bool usable = magnitude > 1e-6f;
    const float c = cos2 / (usable ? magnitude : 1.0f);
    cos2s[i] = std::sqrt(std::max(0.0f, 0.5f * (1 + c)));
    sin2s[i] = std::copysign(std::sqrt(std::max(0.0f, 0.5f * (1 - c))), sin2);
    fallback[i] = usable ? 0.0f : 1.0f;
  }
}

}  // namespace

FaceCurvatureTable::FaceCurvatureTable(const SurfaceMesh& mesh, const VertexCurvature& curvature) {
  KINVIS_CHECK_EQ(curvature.size(), mesh.vertexCount());
  faces_.resize(mesh.faceCount());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, mesh.faceCount(), 4096),
                    [&](const auto& range) {
                      for (std::size_t f = range.begin(); f < range.end(); ++f) {
                        const auto face = static_cast<std::uint32_t>(f);
                        Face& out = faces_[f];
                        const Vec3f normal = mesh.faceNormals()[face];
                        out.u = normalize(mesh.corner(face, 1) - mesh.corner(face, 0));
                        out.v = cross(normal, out.u);
                        const auto& t = mesh.triangles()[face];
                        for (int c = 0; c < 3; ++c) {
                          const Vec3f d = curvature.direction1[t[c]];
                          const float du = dot(d, out.u), dv = dot(d, out.v);
                          const float squared = du * du + dv * dv;
                          out.cos2[c] = squared > 0 ? (du * du - dv * dv) / squared : 0;
                          out.sin2[c] = squared > 0 ? 2 * du * dv / squared : 0;
                          out.anisotropy[c] = curvature.anisotropy[t[c]];
                          out.k1[c] = curvature.k1[t[c]];
                        }
                      }
                    });
}

void FaceCurvatureTable::sampleEach(std::span<const std::uint32_t> face,
                                    std::span<const Vec3f> barycentric, std::span<Vec3f> direction1,
                                    std::span<float> anisotropy, std::span<float> absK1,
                                    std::span<float> scratch) const {
  const std::size_t n = face.size();
  KINVIS_CHECK(barycentric.size() == n && direction1.size() == n && anisotropy.size() == n &&
               absK1.size() == n && scratch.size() >= n * kScratchPerSample);
  const BlendArrays blend(scratch, n);
  // The corners' values, blended: loads by face index, one sample at a time.
  for (std::size_t i = 0; i < n; ++i) {
    const Face& f = faces_[face[i]];
    const Vec3f b = loadComponents(barycentric[i]);
    float cos2 = 0, sin2 = 0, k1 = 0, aniso = 0;
    for (int c = 0; c < 3; ++c) {
      const float w = b[c];
      cos2 += w * f.cos2[c];
      sin2 += w * f.sin2[c];
      aniso += w * f.anisotropy[c];
      k1 += w * f.k1[c];
    }
    blend.cos2[i] = cos2;
    blend.sin2[i] = sin2;
    anisotropy[i] = aniso;
    absK1[i] = std::abs(k1);
  }
  halfAngles(n, blend.cos2, blend.sin2, blend.fallback);
  // u and v are orthonormal and ca² + sa² = 1: the blend is a unit vector already.
  for (std::size_t i = 0; i < n; ++i) {
    const Face& f = faces_[face[i]];
    storeComponents(direction1[i], blend.fallback[i] != 0
                                       ? sample(face[i], barycentric[i]).direction1
                                       : f.u * blend.cos2[i] + f.v * blend.sin2[i]);
  }
}

}  // namespace kinvis
