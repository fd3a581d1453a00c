// The per-face curvature table particles sample every step: it agrees with sampleCurvature,
// and its batch sampler gives the single sampler's results to the bit.
#include "runtime/surface/face_curvature_table.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <numbers>
#include <vector>

#include "runtime/surface/mesh_curvature.h"
#include "runtime/surface/procedural_mesh.h"
#include "runtime/surface/surface_mesh.h"

namespace kinvis {
namespace {

TEST(FaceCurvatureTable, AgreesWithSampleCurvature) {
  const SurfaceMesh mesh = SurfaceMesh::build(distortedBall());
  const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
  const FaceCurvatureTable table(mesh, curvature);
  int checked = 0;
  for (std::uint32_t face = 0; face < mesh.faceCount(); face += 7) {
    for (const Vec3f b : {Vec3f{1.0f / 3, 1.0f / 3, 1.0f / 3}, Vec3f{0.7f, 0.2f, 0.1f},
                          Vec3f{0.05f, 0.05f, 0.9f}}) {
      const FaceCurvatureSample reference = sampleCurvature(mesh, curvature, face, b);
      const FaceCurvatureTable::Sample fast = table.sample(face, b);
      ASSERT_NEAR(std::abs(dot(reference.direction1, fast.direction1)), 1, 1e-4f) << face;
      ASSERT_NEAR(fast.anisotropy, reference.anisotropy, 1e-5f);
      ASSERT_NEAR(fast.absK1, std::abs(reference.k1), 1e-4f * (1 + std::abs(reference.k1)));
      ++checked;
    }
  }
  EXPECT_GT(checked, 6000);
}

bool sameBits(float a, float b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}

// Every face of the distorted ball at points all over it, and a face whose corners' directions
// (0°, 60° and 120° in the face: doubled, they are a third of a turn apart) cancel out at
// the centroid, where sample() falls back to the nearest corner.
TEST(FaceCurvatureTable, SampleEachGivesSamplesResultsToTheBit) {
  const SurfaceMesh ball = SurfaceMesh::build(distortedBall());
  const VertexCurvature ballCurvature = vertexPrincipalCurvatures(ball);

  TriangleMesh triangle{{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}}};
  const SurfaceMesh single = SurfaceMesh::build(triangle);
  VertexCurvature cancelling;
  for (int c = 0; c < 3; ++c) {
    const float angle = static_cast<float>(c) * std::numbers::pi_v<float> / 3;
    cancelling.k1.push_back(1.0f + static_cast<float>(c));
    cancelling.k2.push_back(0);
    cancelling.direction1.push_back({std::cos(angle), std::sin(angle), 0});
    cancelling.direction2.push_back({-std::sin(angle), std::cos(angle), 0});
    cancelling.anisotropy.push_back(0.5f);
  }

  struct Case {
    const SurfaceMesh* mesh;
    const VertexCurvature* curvature;
  };
  for (const Case& c : {Case{&ball, &ballCurvature}, Case{&single, &cancelling}}) {
    const FaceCurvatureTable table(*c.mesh, *c.curvature);
    std::vector<std::uint32_t> faces;
    std::vector<Vec3f> barycentric;
    for (std::uint32_t face = 0; face < c.mesh->faceCount(); ++face) {
      for (const Vec3f b : {Vec3f{1.0f / 3, 1.0f / 3, 1.0f / 3}, Vec3f{0.7f, 0.2f, 0.1f},
                            Vec3f{0.05f, 0.05f, 0.9f}, Vec3f{1, 0, 0}}) {
        faces.push_back(face);
        barycentric.push_back(b);
      }
    }
    const std::size_t n = faces.size();
    std::vector<Vec3f> direction(n);
    std::vector<float> anisotropy(n), absK1(n), scratch(n * FaceCurvatureTable::kScratchPerSample);
    table.sampleEach(faces, barycentric, direction, anisotropy, absK1, scratch);
    for (std::size_t i = 0; i < n; ++i) {
      const FaceCurvatureTable::Sample one = table.sample(faces[i], barycentric[i]);
      for (int a = 0; a < 3; ++a)
        ASSERT_TRUE(sameBits(direction[i][a], one.direction1[a]))
            << "sample " << i << " axis " << a;
      ASSERT_TRUE(sameBits(anisotropy[i], one.anisotropy)) << "sample " << i;
      ASSERT_TRUE(sameBits(absK1[i], one.absK1)) << "sample " << i;
    }
    // At the single triangle's centroid the blend cancels out and both samplers take the
    // fallback, the heaviest corner's direction: corner 0's, along x (the blend's rounding
    // noise would point anywhere).
    if (c.mesh == &single) {
      EXPECT_NEAR(std::abs(direction[0].x), 1, 1e-6f);
    }
  }
}

}  // namespace
}  // namespace kinvis
