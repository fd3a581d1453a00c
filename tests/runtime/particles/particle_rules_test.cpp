// The volume rules on analytic fields: the gradient constraint removes the gradient's share of
// the velocity in proportion to its strength, and the surface pull is a Newton step to the
// isosurface.
#include "runtime/particles/particle_rules.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "base/random.h"

namespace kinvis {
namespace {

TEST(GradientConstraint, RemovesTheGradientsShareInProportionToItsStrength) {
  const float strong = 2.0f;
  CounterRandom random(4, 0, 0);
  auto randomVector = [&] {
    return Vec3f{random.uniform(-1, 1), random.uniform(-1, 1), random.uniform(-1, 1)};
  };
  // Gradients of magnitude 4 (strong), 1 (half as strong) and 0 (no surface), in random
  // directions.
  for (const float magnitude : {4.0f, 1.0f, 0.0f}) {
    std::vector<Vec3f> velocity, gradient;
    for (int i = 0; i < 200; ++i) {
      velocity.push_back(randomVector());
      const Vec3f d = randomVector();
      gradient.push_back(length(d) > 0 ? d * (magnitude / length(d)) : Vec3f{});
    }
    const std::vector<Vec3f> before = velocity;
    applyGradientConstraint(velocity, gradient, strong);
    const float kept = 1 - std::min(magnitude / strong, 1.0f);  // share of the normal part left
    for (int i = 0; i < 200; ++i) {
      if (magnitude == 0) {
        EXPECT_EQ(velocity[static_cast<std::size_t>(i)], before[static_cast<std::size_t>(i)]);
        continue;
      }
      const Vec3f n = normalize(gradient[static_cast<std::size_t>(i)]);
      const Vec3f v0 = before[static_cast<std::size_t>(i)],
                  v1 = velocity[static_cast<std::size_t>(i)];
      EXPECT_NEAR(dot(v1, n), kept * dot(v0, n), 1e-5f) << "magnitude " << magnitude;
      // The tangential part is untouched.
      const Vec3f t0 = v0 - n * dot(v0, n), t1 = v1 - n * dot(v1, n);
      EXPECT_NEAR(length(t1 - t0), 0, 1e-5f);
    }
  }
}

TEST(SurfacePull, IsANewtonStepToTheIsosurface) {
  // s(p) = 3 x - 2 y + z on a linear field: one full step from p lands on s = target.
  const Vec3f g{3, -2, 1};
  const Vec3f p{0.4f, -0.7f, 1.3f};
  const float s = dot(g, p), target = 0.5f;
  const Vec3f full = surfacePull(s, g, target, 1.0f, 1e-6f);
  EXPECT_NEAR(dot(g, p + full), target, 1e-5f);
  // Along the gradient only, and a tenth of the way with strength 0.1.
  EXPECT_NEAR(length(cross(full, g)), 0, 1e-5f);
  const Vec3f tenth = surfacePull(s, g, target, 0.1f, 1e-6f);
  EXPECT_NEAR(dot(g, p + tenth) - s, 0.1f * (target - s), 1e-5f);
  // No pull on the surface, nor where the gradient is too weak to say where it is.
  EXPECT_EQ(surfacePull(target, g, target, 1.0f, 1e-6f), (Vec3f{0, 0, 0}));
  EXPECT_EQ(surfacePull(s, Vec3f{1e-4f, 0, 0}, target, 1.0f, 1e-3f), (Vec3f{0, 0, 0}));
  EXPECT_EQ(surfacePull(s, Vec3f{0, 0, 0}, target, 1.0f, 0.0f), (Vec3f{0, 0, 0}));
}

}  // namespace
}  // namespace kinvis
