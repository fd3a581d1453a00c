// The headless context opens without a display and says what it runs on.
#include "runtime/render/gl/headless_context.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>

#include "runtime/render/gl/graphics_error.h"
#include "runtime/render/gl/renderer.h"
#include "tests/runtime/render/gl/gl_test_support.h"

namespace kinvis {
namespace {

using HeadlessContextTest = testing::GlTest;

TEST_F(HeadlessContextTest, ReportsACoreContextOfAtLeast33) {
  const GraphicsInfo& info = context().info();
  EXPECT_FALSE(info.renderer.empty());
  EXPECT_FALSE(info.version.empty());
  EXPECT_FALSE(info.glslVersion.empty());
  EXPECT_GE(info.majorVersion * 10 + info.minorVersion, 33) << info.summary();
  EXPECT_NE(info.summary().find(info.renderer), std::string::npos);
  RecordProperty("gl", info.summary());
  std::printf("OpenGL: %s (EGL %s)\n", info.summary().c_str(), info.eglPlatform.c_str());
}

TEST_F(HeadlessContextTest, ASecondContextCanComeAndGo) {
  {
    HeadlessContext second;
    EXPECT_EQ(second.info().renderer, context().info().renderer);
  }
  // The first context's display survived the second's teardown.
  {
    HeadlessContext third;
    EXPECT_FALSE(third.info().version.empty());
  }
  // ... and renders again once current.
  context().makeCurrent();
  Renderer renderer(8, 8);
  FrameScene scene;
  scene.background = {1, 0, 0};
  EXPECT_EQ(renderer.render(scene).pixel(4, 4), (std::array<std::uint8_t, 4>{255, 0, 0, 255}));
}

// Runs in a freshly started copy of the test binary ("threadsafe" death tests re-execute it),
// whose EGL then starts with no vendor library to find: as on a machine without Mesa.
TEST(HeadlessContextWithoutDriver, IsAGraphicsErrorWithAnInstallHint) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  ::setenv("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent/kinvis-no-vendor.json", 1);
  EXPECT_EXIT(
      {
        try {
          HeadlessContext context;
          std::fprintf(stderr, "opened %s\n", context.info().summary().c_str());
          std::exit(1);
        } catch (const GraphicsError& error) {
          std::fprintf(stderr, "%s\n", error.what());
          std::exit(error.code() == ExitCode::kResources ? 0 : 2);
        }
      },
      ::testing::ExitedWithCode(0),
      "cannot open a headless OpenGL context: .*apt-get install libegl-mesa0 libgl1-mesa-dri");
  ::unsetenv("__EGL_VENDOR_LIBRARY_FILENAMES");
}

}  // namespace
}  // namespace kinvis
