// The headless context opens without a display and says what it runs on.
#include "runtime/gl/headless_context.h"

#include <gtest/gtest.h>

#include "tests/runtime/gl/gl_test_support.h"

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
  HeadlessContext third;
  EXPECT_FALSE(third.info().version.empty());
}

}  // namespace
}  // namespace kinvis
