#include "runtime/render/store_scene.h"

#include <gtest/gtest.h>

#include <string>

#include "base/error.h"
#include "tests/support/ball_store.h"

namespace kinvis {
namespace {

class StoreSceneTest : public testing::BallStoreSuite {
 protected:
  static RenderSettings settings(VolumeContext::Mode mode) {
    RenderSettings s;
    s.output.particles = 2000;
    s.context.mode = mode;
    return s;
  }
};

TEST_F(StoreSceneTest, TheIsosurfaceContextIsTheBallAtTheParticlesMedianScalar) {
  StoreScene scene(storePath(), settings(VolumeContext::kIsosurface),
                   VolumeParticleSystem::Io::kSync);
  ASSERT_TRUE(scene.isosurface().has_value());
  EXPECT_FALSE(scene.volume().has_value());
  EXPECT_GT(scene.isosurface()->mesh.triangles.size(), 1000u);
  EXPECT_EQ(scene.isosurface()->normals.size(), scene.isosurface()->mesh.positions.size());
  EXPECT_EQ(scene.contextDescription().rfind("isosurface ", 0), 0u) << scene.contextDescription();
  EXPECT_TRUE(scene.contextFailures().empty());
  EXPECT_EQ(scene.system().particles().size(), 2000u);
  // The animation runs over the scene's own system.
  scene.animation().advanceFrame();
  EXPECT_EQ(scene.animation().scene().particles.positions.size(), 2000u);
}

TEST_F(StoreSceneTest, TheVolumeContextIsTheFinestLevelThatFitsItsBudget) {
  StoreScene scene(storePath(), settings(VolumeContext::kVolumeRendering),
                   VolumeParticleSystem::Io::kSync);
  ASSERT_TRUE(scene.volume().has_value());
  EXPECT_FALSE(scene.isosurface().has_value());
  const store::LevelGeometry& fine = scene.metadata().levels[0];
  EXPECT_EQ(scene.volume()->dims.x, fine.dims.x);
  EXPECT_EQ(scene.volume()->voxels.size(),
            static_cast<std::size_t>(fine.dims.x * fine.dims.y * fine.dims.z));
  EXPECT_EQ(scene.contextDescription(), "volume rendering of level 0");
}

TEST_F(StoreSceneTest, WithoutAContextThereIsNeitherAndTheCacheKeepsItsBudget) {
  RenderSettings s = settings(VolumeContext::kNone);
  s.cache.budget.bytes = std::uint64_t{64} << 20;
  StoreScene scene(storePath(), s, VolumeParticleSystem::Io::kSync);
  EXPECT_FALSE(scene.volume().has_value());
  EXPECT_FALSE(scene.isosurface().has_value());
  EXPECT_EQ(scene.contextDescription(), "no context");
  EXPECT_EQ(scene.cache().budgetBytes(), std::uint64_t{64} << 20);
}

TEST_F(StoreSceneTest, ACancelledJobStopsBeforeTheContext) {
  CancelFlag cancel;
  cancel.cancel();
  EXPECT_THROW(StoreScene(storePath(), settings(VolumeContext::kIsosurface),
                          VolumeParticleSystem::Io::kSync, &cancel),
               CancelledError);
}

TEST(StoreScene, AFileThatIsNoStoreIsAnInputError) {
  EXPECT_THROW(StoreScene("/etc/hostname", RenderSettings{}, VolumeParticleSystem::Io::kSync),
               InputError);
}

}  // namespace
}  // namespace kinvis
