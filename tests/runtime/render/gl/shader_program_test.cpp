// Shaders: every embedded file is there and compiles, and a broken one is reported with the
// file name and the line of the error (STYLE.md practice 7).
#include "runtime/render/gl/shader_program.h"

#include <gtest/gtest.h>

#include <string>

#include "runtime/render/gl/graphics_error.h"
#include "runtime/render/gl/shader_sources.h"
#include "tests/runtime/render/gl/gl_test_support.h"

namespace kinvis {
namespace {

::testing::AssertionResult contains(const std::string& text, const std::string& part) {
  if (text.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "\"" << text << "\" lacks \"" << part << "\"";
}

struct LogCase {
  const char* name;
  const char* log;
  const char* expected;
};

void PrintTo(const LogCase& c, std::ostream* out) {
  *out << c.name;
}

class AnnotateShaderLog : public ::testing::TestWithParam<LogCase> {};

TEST_P(AnnotateShaderLog, NamesTheFileAndLine) {
  EXPECT_EQ(annotateShaderLog("shaders/x.frag.glsl", GetParam().log), GetParam().expected);
}

INSTANTIATE_TEST_SUITE_P(
    Drivers, AnnotateShaderLog,
    ::testing::Values(LogCase{"Mesa", "0:12(3): error: `foo' undeclared\n",
                              "shaders/x.frag.glsl:12:3: error: `foo' undeclared\n"},
                      LogCase{"Nvidia", "0(7) : error C1008: undefined variable \"foo\"\n",
                              "shaders/x.frag.glsl:7: error C1008: undefined variable \"foo\"\n"},
                      LogCase{"Generic", "ERROR: 0:4: 'foo' : undeclared identifier\n",
                              "shaders/x.frag.glsl:4: error: 'foo' : undeclared identifier\n"},
                      LogCase{"Unplaced", "link failed\n\n", "shaders/x.frag.glsl: link failed\n"}),
    testing::NameOfCase());

TEST(ShaderSources, EveryStageOfEveryProgramIsEmbedded) {
  for (const char* name : {"surface.vert.glsl", "surface.frag.glsl", "particle.vert.glsl",
                           "particle.frag.glsl", "tail.vert.glsl", "tail.frag.glsl"}) {
    EXPECT_TRUE(shaderSource(name).starts_with("#version")) << name;
  }
  EXPECT_TRUE(shaderSource("no-such.frag.glsl").empty());
  EXPECT_GE(shaderNames().size(), 6u);
}

using ShaderProgramTest = testing::GlTest;

TEST_F(ShaderProgramTest, EmbeddedProgramsCompileAndLink) {
  for (const auto& [vertex, fragment] : {std::pair{"surface.vert.glsl", "surface.frag.glsl"},
                                         std::pair{"particle.vert.glsl", "particle.frag.glsl"},
                                         std::pair{"tail.vert.glsl", "tail.frag.glsl"}}) {
    const ShaderProgram program(vertex, fragment);
    EXPECT_NE(program.id(), 0u) << vertex;
  }
}

TEST_F(ShaderProgramTest, ACompileErrorNamesTheFileAndLine) {
  const char* broken =
      "#version 330 core\n"
      "out vec4 color;\n"
      "void main() {\n"
      "  color = undeclaredThing;\n"
      "}\n";
  try {
    ShaderProgram program("surface.vert.glsl", shaderSource("surface.vert.glsl"),
                          "broken.frag.glsl", broken);
    FAIL() << "a broken shader compiled";
  } catch (const ShaderCompileError& error) {
    EXPECT_TRUE(contains(error.what(), "shaders/broken.frag.glsl:4"));
    EXPECT_TRUE(contains(error.what(), "undeclaredThing"));
    EXPECT_TRUE(contains(error.log(), "shaders/broken.frag.glsl:4"));
    EXPECT_EQ(error.code(), ExitCode::kResources);
  }
}

}  // namespace
}  // namespace kinvis
