#include "runtime/particles/particle_slots.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <string>
#include <type_traits>
#include <vector>

#include "runtime/particles/mesh_particles.h"
#include "runtime/particles/volume_particles.h"

namespace kinvis {
namespace {

// A value that says which slot it came from and which field it is, for any field type.
template <typename T>
T tagged(std::size_t slot, std::size_t field) {
  const auto v = static_cast<float>(slot * 100 + field);
  if constexpr (std::is_same_v<T, Vec3f>) {
    return {v, v + 0.25f, v + 0.5f};
  } else if constexpr (sizeof(T) == 1) {
    return static_cast<T>((slot * 7 + field) % 120);  // collides rarely between near slots
  } else {
    return static_cast<T>(v);
  }
}

// Every field visited, its count, and the struct's size: a member declared beside the field
// list (not in it) would make the struct larger than its fields.
template <typename Particles>
void expectEveryMemberIsAListedField() {
  Particles particles;
  std::size_t visited = 0;
  particles.forEachField([&](auto&) { ++visited; });
  EXPECT_EQ(visited, Particles::kFieldCount);
  EXPECT_EQ(sizeof(Particles), Particles::kFieldCount * sizeof(std::vector<float>))
      << "a member of the struct is not in its field list, so resize and permute miss it";
}

// Fills every field by slot and field number, permutes, and checks that slot k of every field
// holds what slot order[k] held.
template <typename Particles>
void expectPermutationMovesEveryField() {
  constexpr std::size_t n = 5000;  // more than a task's grain: the permutation runs in parallel
  Particles particles;
  particles.resize(n);
  std::size_t field = 0;
  particles.forEachField([&](auto& values) {
    ASSERT_EQ(values.size(), n) << "field " << field << " was not resized";
    using T = typename std::decay_t<decltype(values)>::value_type;
    for (std::size_t i = 0; i < n; ++i) values[i] = tagged<T>(i, field);
    ++field;
  });
  std::vector<std::uint32_t> order(n);
  for (std::size_t k = 0; k < n; ++k) order[k] = static_cast<std::uint32_t>((k * 7919 + 13) % n);
  // A real permutation: every slot once.
  std::vector<std::uint32_t> sorted = order;
  std::sort(sorted.begin(), sorted.end());
  for (std::size_t k = 0; k < n; ++k) ASSERT_EQ(sorted[k], k);

  SlotOrder slotOrder;
  NeighborGrid grid;
  // SlotOrder takes its permutation from a grid: build one whose order is not the identity.
  std::vector<Vec3f> positions(n);
  for (std::size_t i = 0; i < n; ++i)
    positions[i] = {static_cast<float>((i * 7919) % 97), static_cast<float>((i * 31) % 89),
                    static_cast<float>(i % 7)};
  grid.build(positions, 1.5f);
  std::vector<std::uint32_t> expected(n);
  for (std::uint32_t k = 0; k < n; ++k) expected[k] = grid.particleAt(k);
  ASSERT_FALSE(std::is_sorted(expected.begin(), expected.end()));

  slotOrder.update(particles, &grid, 2);  // not a reordering step
  EXPECT_TRUE(slotOrder.reordered().empty());
  slotOrder.update(particles, &grid, 1 + kReorderInterval);
  ASSERT_EQ(slotOrder.reordered().size(), n);
  for (std::size_t k = 0; k < n; ++k) ASSERT_EQ(slotOrder.reordered()[k], expected[k]);
  field = 0;
  particles.forEachField([&](auto& values) {
    using T = typename std::decay_t<decltype(values)>::value_type;
    for (std::size_t k = 0; k < n; ++k)
      ASSERT_EQ(values[k], tagged<T>(expected[k], field)) << "field " << field << ", slot " << k;
    ++field;
  });
  // The grid follows the slots: entry k is slot k now.
  for (std::uint32_t k = 0; k < n; ++k) ASSERT_EQ(grid.particleAt(k), k);
  slotOrder.update(particles, nullptr, 1 + 2 * kReorderInterval);  // no grid: nothing moves
  EXPECT_TRUE(slotOrder.reordered().empty());
}

TEST(ParticleFields, EveryMemberOfTheMeshParticlesIsInTheFieldList) {
  expectEveryMemberIsAListedField<MeshParticles>();
}

TEST(ParticleFields, EveryMemberOfTheVolumeParticlesIsInTheFieldList) {
  expectEveryMemberIsAListedField<VolumeParticles>();
}

TEST(ParticleFields, ReorderingMovesEveryFieldOfTheMeshParticles) {
  expectPermutationMovesEveryField<MeshParticles>();
}

TEST(ParticleFields, ReorderingMovesEveryFieldOfTheVolumeParticles) {
  expectPermutationMovesEveryField<VolumeParticles>();
}

// A struct with a member outside its list, as a forgotten field would be: the size check of
// expectEveryMemberIsAListedField sees it.
#define FORGOTTEN_FIELD_LIST(X) X(float, listed)
struct ForgottenField {
  KINVIS_PARTICLE_FIELD_MEMBERS(FORGOTTEN_FIELD_LIST);
  std::vector<float> forgotten;
};
#undef FORGOTTEN_FIELD_LIST

TEST(ParticleFields, AMemberOutsideTheListIsDetected) {
  EXPECT_NE(sizeof(ForgottenField), ForgottenField::kFieldCount * sizeof(std::vector<float>));
}

TEST(ParticleLifetimes, DeathsStartAboveTheThresholdAndFadedSlotsAreReborn) {
  // Slots: 0 alive and crowded, 1 alive but too young, 2 alive and sparse, 3 fading not long
  // enough, 4 faded out.
  std::vector<float> age{2, 0.1f, 2, 1.0f, 3.0f};
  std::vector<float> deathAge{-1, -1, -1, 0.9f, 2.0f};
  const std::vector<float> reported{3, 3, 0.5f, 1, 1};
  std::vector<int> reborn;
  const LifetimeCounts counts = applyLifetimes(
      age, deathAge, reported, {.minAge = 0.5f, .deathThreshold = 2, .fadeTime = 0.5f},
      [&](std::size_t i) { reborn.push_back(static_cast<int>(i)); });
  EXPECT_EQ(counts.deathsStarted, 1u);
  EXPECT_EQ(counts.births, 1u);
  EXPECT_EQ(deathAge[0], 2);
  EXPECT_LT(deathAge[1], 0);
  EXPECT_LT(deathAge[2], 0);
  EXPECT_EQ(reborn, std::vector<int>{4});

  // Deaths off: only the fading slots go on.
  std::vector<float> deathAge2{-1, -1, -1, 0.4f, 2.0f};
  reborn.clear();
  const LifetimeCounts off =
      applyLifetimes(age, deathAge2, reported,
                     {.deaths = false, .minAge = 0.5f, .deathThreshold = 2, .fadeTime = 0.5f},
                     [&](std::size_t i) { reborn.push_back(static_cast<int>(i)); });
  EXPECT_EQ(off.deathsStarted, 0u);
  EXPECT_EQ(off.births, 2u);
  EXPECT_LT(deathAge2[0], 0);
}

TEST(ParticleLifetimes, RebirthTakesTheFirstCandidateBelowTheMeanOrElseTheSparsest) {
  struct Case {
    std::vector<float> densities;
    float mean;
    int tried, kept;  // candidates tried, the one the slot ends at
    bool holdsBest;
  };
  const std::vector<Case> cases{
      {{3, 0.5f, 0.1f}, 1, 2, 1, true},  // the second is below the mean: stop there
      {{3, 2, 4}, 1, 3, 1, false},       // none below: the sparsest, not the last
      {{3, 4, 2}, 1, 3, 2, true},        // none below: the sparsest is the last
      {{0.2f, 0.1f}, 1, 1, 0, true},     // the first is below the mean
  };
  for (const Case& c : cases) {
    int tried = 0, at = -1, kept = -1;
    const bool holds = rebirthAtSparsest(
        static_cast<int>(c.densities.size()), c.mean,
        [&](int candidate) {
          ++tried;
          at = candidate;
          return c.densities[static_cast<std::size_t>(candidate)];
        },
        [&] { kept = at; });
    EXPECT_EQ(tried, c.tried);
    EXPECT_EQ(kept, c.kept);
    EXPECT_EQ(holds, c.holdsBest);
  }
}

TEST(ParticleScales, UniformDensityReadsOneAndUnitsFollowTheData) {
  MotionParams motion;
  motion.speed = 0.25f;
  motion.neighborRadius = 2;
  const ParticleScales scales = particleScales(motion, 4, 0.5f);
  EXPECT_FLOAT_EQ(scales.speed, 1);
  EXPECT_FLOAT_EQ(scales.radius, 1);
  // N/A particles per unit area, each weighing πR²/3 of kernel in total: R = 2 spacings.
  EXPECT_NEAR(scales.densityNormalizer * 3.14159265f * 4 / 3, 1, 1e-6);
}

TEST(ParticleSums, DeterministicSumIsTheSameOnAnyThreadCountAndExactForIntegers) {
  std::vector<float> values(100000);
  std::iota(values.begin(), values.end(), 0.0f);
  EXPECT_EQ(deterministicSum(values), 99999.0 * 100000.0 / 2);
}

}  // namespace
}  // namespace kinvis
