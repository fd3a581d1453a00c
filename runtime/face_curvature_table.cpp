#include "runtime/face_curvature_table.h"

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
  float *cos2, *sin2, *ux, *uy, *uz, *vx, *vy, *vz, *fallback;
  BlendArrays(std::span<float> scratch, std::size_t n) {
    float* at = scratch.data();
    for (float** array : {&cos2, &sin2, &ux, &uy, &uz, &vx, &vy, &vz, &fallback}) {
      *array = at;
      at += n;
    }
  }
};

// The vectorised part of FaceCurvatureTable::sample, from the blended doubled angle on:
// exactly its operations, lane by lane (no FMA, selects for its branch). Lanes whose corners
// cancel out are marked for sample()'s fallback.
KINVIS_CLONE_FOR_AVX512 void finishBlends(std::size_t n, const BlendArrays& a, Vec3f* direction1) {
  for (std::size_t i = 0; i < n; ++i) {
    const float cos2 = a.cos2[i], sin2 = a.sin2[i];
    const float magnitude = std::sqrt(cos2 * cos2 + sin2 * sin2);
    const bool usable = magnitude > 1e-6f;
    const float c = cos2 / (usable ? magnitude : 1.0f);
    const float ca = std::sqrt(std::max(0.0f, 0.5f * (1 + c)));
    const float sa = std::copysign(std::sqrt(std::max(0.0f, 0.5f * (1 - c))), sin2);
    const Vec3f u{a.ux[i], a.uy[i], a.uz[i]}, v{a.vx[i], a.vy[i], a.vz[i]};
    storeComponents(direction1[i], u * ca + v * sa);
    a.fallback[i] = usable ? 0.0f : 1.0f;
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
                                    std::span<const Vec3f> barycentric,
                                    std::span<Vec3f> direction1, std::span<float> anisotropy,
                                    std::span<float> absK1, std::span<float> scratch) const {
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
    blend.ux[i] = f.u.x;
    blend.uy[i] = f.u.y;
    blend.uz[i] = f.u.z;
    blend.vx[i] = f.v.x;
    blend.vy[i] = f.v.y;
    blend.vz[i] = f.v.z;
    anisotropy[i] = aniso;
    absK1[i] = std::abs(k1);
  }
  finishBlends(n, blend, direction1.data());
  for (std::size_t i = 0; i < n; ++i)
    if (blend.fallback[i] != 0) direction1[i] = sample(face[i], barycentric[i]).direction1;
}

}  // namespace kinvis
