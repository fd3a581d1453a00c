// A linked vertex + fragment program built from the embedded shaders/ files, with compile
// errors that name the file and line. Internal to runtime/gl/ (the handle is a GLuint).
#pragma once

#include <string>
#include <string_view>

namespace kinvis {

// Rewrites a driver's compile log so each line names `fileName` ("shaders/surface.frag.glsl"):
// Mesa's "0:12(3): error: x" becomes "shaders/surface.frag.glsl:12:3: error: x", and the
// "0(12) : error" and "ERROR: 0:12:" forms of other drivers become "<file>:12: error".
std::string annotateShaderLog(std::string_view fileName, std::string_view log);

class ShaderProgram {
 public:
  // Compiles shaders/<vertexName> and shaders/<fragmentName> from the embedded sources.
  // Throws ShaderCompileError (graphics_error.h) when either fails to compile or link.
  ShaderProgram(std::string_view vertexName, std::string_view fragmentName);
  // The same from given text (tests use this to feed broken shaders).
  ShaderProgram(std::string_view vertexName, std::string_view vertexSource,
                std::string_view fragmentName, std::string_view fragmentSource);
  ~ShaderProgram();
  ShaderProgram(const ShaderProgram&) = delete;
  ShaderProgram& operator=(const ShaderProgram&) = delete;

  unsigned int id() const { return program_; }
  // glGetUniformLocation; -1 for a uniform the driver optimised away (setting it is a no-op).
  int uniform(const char* name) const;

 private:
  unsigned int program_ = 0;
};

}  // namespace kinvis
