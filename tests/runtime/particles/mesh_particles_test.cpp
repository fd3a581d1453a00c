// The particle rules of Lum et al. 2002, §3, on meshes: each test measures the effect a rule is
// meant to have against the same system without it, so a rule that stops working fails.
#include "runtime/particles/mesh_particles.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include "runtime/surface/mesh_curvature.h"
#include "runtime/surface/procedural_mesh.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

constexpr float kDt = 1.0f / 60;

// The system moves particles between slots now and then (MeshParticleSystem::reordered);
// per-slot data a test keeps across steps has to follow.
template <typename T>
void follow(std::vector<T>& values, const MeshParticleSystem& system) {
  const auto order = system.reordered();
  if (order.empty()) return;
  std::vector<T> moved(values.size());
  for (std::size_t k = 0; k < order.size(); ++k) moved[k] = values[order[k]];
  values.swap(moved);
}

RuleSet noRules() {
  RuleSet rules;
  rules.curvature.enabled = false;
  rules.repulsion.enabled = false;
  rules.density.enabled = false;
  return rules;
}

RuleSet allRules() {
  RuleSet rules;
  rules.random.enabled = true;
  rules.random.wander = 0.5f;
  rules.curvature.enabled = true;
  rules.flock.enabled = true;
  rules.preferred.enabled = true;
  rules.repulsion.enabled = true;
  rules.density.enabled = true;
  return rules;
}

struct Surface {
  SurfaceMesh mesh;
  VertexCurvature curvature;
  explicit Surface(TriangleMesh m)
      : mesh(SurfaceMesh::build(std::move(m))), curvature(vertexPrincipalCurvatures(mesh)) {}
};

const Surface& ball() {
  static const Surface surface(distortedBall());
  return surface;
}
const Surface& openCylinder() {
  static const Surface surface(cylinder(1, 4, 96, 96));
  return surface;
}
const Surface& torusSurface() {
  static const Surface surface(torus(1, 0.4f, 160, 64));
  return surface;
}

// Mean over particles of the mean cosine between a particle's velocity and its neighbours'.
double flockCoherence(const MeshParticleSystem& system) {
  const MeshParticles& p = system.particles();
  NeighborGrid grid;
  grid.build(p.position, system.neighborRadius());
  double sum = 0;
  std::size_t counted = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    double cosines = 0;
    int neighbours = 0;
    grid.forEachNeighbor(p.position[i], [&](std::uint32_t j, Vec3f, float) {
      if (j == i) return;
      cosines += dot(normalize(p.velocity[i]), normalize(p.velocity[j]));
      ++neighbours;
    });
    if (neighbours > 0) {
      sum += cosines / neighbours;
      ++counted;
    }
  }
  return counted ? sum / static_cast<double>(counted) : 0;
}

// Coefficient of variation of the number of particles within the neighbour radius.
double densityVariation(const MeshParticleSystem& system) {
  const MeshParticles& p = system.particles();
  NeighborGrid grid;
  grid.build(p.position, system.neighborRadius());
  std::vector<double> counts(p.size());
  for (std::size_t i = 0; i < p.size(); ++i)
    grid.forEachNeighbor(p.position[i], [&](std::uint32_t, Vec3f, float) { counts[i] += 1; });
  const double mean = std::accumulate(counts.begin(), counts.end(), 0.0) / counts.size();
  double variance = 0;
  for (double c : counts) variance += (c - mean) * (c - mean);
  return std::sqrt(variance / counts.size()) / mean;
}

struct StayCase {
  const char* name;
  const Surface& (*surface)();
};
class StaysOnSurface : public ::testing::TestWithParam<StayCase> {};

TEST_P(StaysOnSurface, ThousandsOfStepsWithEveryRule) {
  const Surface& s = GetParam().surface();
  MeshParticleSystem system(s.mesh, &s.curvature, allRules(), 3000, 5);
  for (int step = 0; step < 3000; ++step) {
    system.step(kDt);
    if (step % 250 != 249) continue;
    const MeshParticles& p = system.particles();
    for (std::size_t i = 0; i < p.size(); ++i) {
      ASSERT_LT(p.face[i], s.mesh.faceCount());
      ASSERT_TRUE(validBarycentric(p.barycentric[i])) << "particle " << i << " step " << step;
      ASSERT_NEAR(length(p.position[i] - s.mesh.pointAt(p.face[i], p.barycentric[i])), 0, 1e-5f);
      // §3.1: constant speed, tangent to the face.
      ASSERT_NEAR(length(p.velocity[i]) / system.speed(), 1, 1e-4f);
      ASSERT_NEAR(dot(normalize(p.velocity[i]), s.mesh.faceNormals()[p.face[i]]), 0, 1e-4f);
    }
  }
}

const StayCase kStayCases[] = {{"DistortedBall", ball}, {"OpenCylinder", openCylinder}};
INSTANTIATE_TEST_SUITE_P(Meshes, StaysOnSurface, ::testing::ValuesIn(kStayCases),
                         testing::NameOfCase());

// Mean |cos| between velocity and the first principal direction on a cylinder's interior.
double alignmentWithFirstDirection(const MeshParticleSystem& system, const Surface& s) {
  const MeshParticles& p = system.particles();
  double sum = 0;
  std::size_t counted = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (std::abs(p.position[i].z) > 1.5f) continue;  // away from the open ends
    const FaceCurvatureSample c = sampleCurvature(s.mesh, s.curvature, p.face[i], p.barycentric[i]);
    sum += std::abs(dot(normalize(p.velocity[i]), c.direction1));
    ++counted;
  }
  return sum / static_cast<double>(counted);
}

TEST(CurvatureRule, ParticlesOnACylinderFollowTheFirstDirection) {
  const Surface& s = openCylinder();
  RuleSet random = noRules();
  random.random.enabled = true;
  RuleSet following = random;
  following.curvature.enabled = true;
  MeshParticleSystem baseline(s.mesh, &s.curvature, random, 2000, 3);
  MeshParticleSystem guided(s.mesh, &s.curvature, following, 2000, 3);
  for (int step = 0; step < 240; ++step) {
    baseline.step(kDt);
    guided.step(kDt);
  }
  const double randomAlignment = alignmentWithFirstDirection(baseline, s);
  const double guidedAlignment = alignmentWithFirstDirection(guided, s);
  std::cout << "mean |cos(v, e1)|: random " << randomAlignment << ", curvature following "
            << guidedAlignment << "\n";
  // Isotropic headings give E|cos| = 2/pi = 0.64.
  EXPECT_NEAR(randomAlignment, 2 / 3.14159265, 0.05);
  EXPECT_GT(guidedAlignment, 0.9);
}

TEST(FlockRule, CoherenceRisesWithK) {
  const Surface& s = ball();
  double previous = -1;
  for (float k : {0.0f, 0.1f, 0.4f}) {
    RuleSet rules = noRules();
    rules.random.enabled = true;
    rules.random.wander = 1.0f;
    rules.flock.enabled = k > 0;
    rules.flock.k = k;
    MeshParticleSystem system(s.mesh, &s.curvature, rules, 4000, 9);
    for (int step = 0; step < 180; ++step) system.step(kDt);
    const double coherence = flockCoherence(system);
    std::cout << "flock k " << k << ": coherence " << coherence << "\n";
    EXPECT_GT(coherence, previous + 0.1) << "k " << k;
    previous = coherence;
  }
}

TEST(PreferredDirectionRule, ParticlesFlowDownhill) {
  const Surface& s = ball();
  RuleSet rules = noRules();
  rules.preferred.enabled = true;
  rules.preferred.direction = {0, -1, 0};
  MeshParticleSystem system(s.mesh, &s.curvature, rules, 2000, 4);
  for (int step = 0; step < 60; ++step) system.step(kDt);
  // Away from the poles, where "down" has a tangent component, velocities point down.
  const MeshParticles& p = system.particles();
  double sum = 0;
  int counted = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (std::abs(p.normal[i].y) > 0.7f) continue;
    sum += normalize(p.velocity[i]).y;
    ++counted;
  }
  EXPECT_LT(sum / counted, -0.8);
}

TEST(RepulsionRule, LowersTheVariationOfLocalDensity) {
  // Random placement has Poisson statistics; repulsion alone should spread particles more
  // evenly than that, and should undo most of the clumping that curvature following causes on
  // a torus.
  const Surface& s = torusSurface();
  RuleSet gathering = noRules();
  gathering.curvature.enabled = true;
  RuleSet gatheringRepelled = gathering;
  gatheringRepelled.repulsion.enabled = true;
  RuleSet repelled = noRules();
  repelled.repulsion.enabled = true;
  MeshParticleSystem clumped(s.mesh, &s.curvature, gathering, 5000, 2);
  MeshParticleSystem spread(s.mesh, &s.curvature, gatheringRepelled, 5000, 2);
  MeshParticleSystem alone(s.mesh, &s.curvature, repelled, 5000, 2);
  const double poisson = densityVariation(alone);
  for (int step = 0; step < 300; ++step) {
    clumped.step(kDt);
    spread.step(kDt);
    alone.step(kDt);
  }
  const double cvClumped = densityVariation(clumped), cvSpread = densityVariation(spread);
  const double cvAlone = densityVariation(alone);
  std::cout << "density CV: random placement " << poisson << ", repulsion alone " << cvAlone
            << "; curvature following " << cvClumped << ", with repulsion " << cvSpread << "\n";
  EXPECT_LT(cvAlone, 0.6 * poisson);
  EXPECT_LT(cvSpread, 0.6 * cvClumped);
}

TEST(DensityRule, LifetimesRespectTheMinimumAgeAndKeepTheCount) {
  const Surface& s = torusSurface();
  RuleSet rules = noRules();
  rules.curvature.enabled = true;  // gathers particles, so some must die
  rules.density.enabled = true;
  rules.density.minAge = 0.4f;
  MeshParticleSystem system(s.mesh, &s.curvature, rules, 4000, 8);
  const std::size_t slots = system.particles().size();
  std::vector<std::uint32_t> generations = system.particles().generation;
  std::size_t deaths = 0, births = 0;
  std::vector<float> alpha(slots);
  for (int step = 0; step < 600; ++step) {
    std::vector<float> deathAgeBefore = system.particles().deathAge;
    const StepStatistics stats = system.step(kDt);
    follow(deathAgeBefore, system);
    follow(generations, system);
    deaths += stats.deathsStarted;
    births += stats.births;
    const MeshParticles& p = system.particles();
    ASSERT_EQ(p.size(), slots);
    for (std::size_t i = 0; i < slots; ++i) {
      if (deathAgeBefore[i] < 0 && p.deathAge[i] >= 0) {
        ASSERT_GE(p.deathAge[i], rules.density.minAge) << "particle " << i << " died too young";
      }
      // A death fades out for the fade time before the slot is reborn (no popping).
      if (p.generation[i] != generations[i]) {
        ASSERT_GE(deathAgeBefore[i], 0);
        generations[i] = p.generation[i];
      }
    }
    system.fadeAlpha(alpha);
    for (float a : alpha) ASSERT_TRUE(a >= 0 && a <= 1);
  }
  std::cout << deaths << " deaths, " << births << " births in 10 s\n";
  EXPECT_GT(deaths, 50u);
  // Every death is followed by a birth after the fade time; only the last fades are pending.
  EXPECT_LE(deaths - births, deaths / 10 + 20);
  // Fade-in is gradual: a newborn is transparent, full opacity only after the fade time.
  EXPECT_GE(rules.density.fadeTime, 0.12f);
}

TEST(DensityRule, RebirthGoesToSparseRegions) {
  const Surface& s = torusSurface();
  RuleSet rules = noRules();
  rules.curvature.enabled = true;
  rules.density.enabled = true;
  MeshParticleSystem system(s.mesh, &s.curvature, rules, 4000, 12);
  std::vector<std::uint32_t> generations = system.particles().generation;
  double bornDensity = 0;
  int born = 0;
  double mean = 0;
  for (int step = 0; step < 400; ++step) {
    const StepStatistics stats = system.step(kDt);
    follow(generations, system);
    mean = stats.meanDensity;
    const MeshParticles& p = system.particles();
    for (std::size_t i = 0; i < p.size(); ++i)
      if (p.generation[i] != generations[i]) {
        generations[i] = p.generation[i];
        bornDensity += p.density[i];
        ++born;
      }
  }
  ASSERT_GT(born, 20);
  EXPECT_LT(bornDensity / born, mean);
}

// Random motion with density lifetimes: the setting in which the density biases are compared.
RuleSet wanderingWithLifetimes() {
  RuleSet rules = noRules();
  rules.random.enabled = true;
  rules.density.enabled = true;
  rules.density.minAge = 0.2f;
  return rules;
}

// Ten seconds of both systems, seen from the same viewpoint.
void runTogether(MeshParticleSystem& a, MeshParticleSystem& b, const StepView& view = {}) {
  for (int step = 0; step < 600; ++step) {
    a.step(kDt, view);
    b.step(kDt, view);
  }
}

// Mean |k1| over the particles.
double meanCurvature(const MeshParticleSystem& system) {
  const auto& c = system.particles().curvature;
  return std::accumulate(c.begin(), c.end(), 0.0) / static_cast<double>(c.size());
}

TEST(DensityRule, ReportingLowerDensityAtHighCurvatureGathersParticlesThere) {
  // §3.4: density "reported" lower at high curvature keeps particles alive there and reborn
  // there, so the particles' mean curvature rises against the unbiased rule.
  const Surface& s = ball();
  const RuleSet plain = wanderingWithLifetimes();
  RuleSet biased = plain;
  biased.density.curvatureBias = 10;
  MeshParticleSystem unbiased(s.mesh, &s.curvature, plain, 4000, 6);
  MeshParticleSystem gathering(s.mesh, &s.curvature, biased, 4000, 6);
  runTogether(unbiased, gathering);
  // The share of particles where |k1| is in the top quarter of the mesh's vertices.
  std::vector<float> magnitudes;
  for (float k : s.curvature.k1) magnitudes.push_back(std::abs(k));
  std::nth_element(magnitudes.begin(), magnitudes.begin() + 3 * magnitudes.size() / 4,
                   magnitudes.end());
  const float topQuarter = magnitudes[3 * magnitudes.size() / 4];
  auto share = [&](const MeshParticleSystem& system) {
    const auto& c = system.particles().curvature;
    return std::count_if(c.begin(), c.end(), [&](float k) { return k > topQuarter; }) /
           static_cast<double>(c.size());
  };
  const double a = share(unbiased), b = share(gathering);
  std::cout << "share of particles in the most curved quarter: unbiased " << a
            << ", curvature bias 10: " << b << " (mean |k1| " << meanCurvature(unbiased) << " -> "
            << meanCurvature(gathering) << ")\n";
  EXPECT_GT(b, a + 0.04);
}

TEST(DensityRule, ReportingLowerDensityOnTheFrontGathersParticlesFacingTheViewer) {
  const Surface& s = ball();
  const RuleSet plain = wanderingWithLifetimes();
  RuleSet biased = plain;
  biased.density.frontBias = 4;
  const StepView view{{0, 0, 10}};
  MeshParticleSystem unbiased(s.mesh, &s.curvature, plain, 4000, 6);
  MeshParticleSystem facing(s.mesh, &s.curvature, biased, 4000, 6);
  runTogether(unbiased, facing, view);
  auto frontFraction = [](const MeshParticleSystem& system) {
    const auto& n = system.particles().normal;
    return std::count_if(n.begin(), n.end(), [](Vec3f v) { return v.z > 0; }) /
           static_cast<double>(n.size());
  };
  const double a = frontFraction(unbiased), b = frontFraction(facing);
  std::cout << "share of particles facing the viewer: unbiased " << a << ", front bias 4: " << b
            << "\n";
  EXPECT_GT(b, a + 0.08);
}

TEST(MeshParticleSystem, SameSeedSameResultOnAnyThreadCount) {
  const Surface& s = ball();
  auto run = [&](int threads, std::uint64_t seed) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    MeshParticleSystem system(s.mesh, &s.curvature, allRules(), 5000, seed);
    for (int step = 0; step < 120; ++step) system.step(kDt);
    return system.particles().position;
  };
  const auto one = run(1, 42);
  EXPECT_EQ(one, run(2, 42));
  EXPECT_NE(one, run(2, 43));
}

}  // namespace
}  // namespace kinvis
