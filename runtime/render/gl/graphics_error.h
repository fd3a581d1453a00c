// The error the OpenGL layer throws when the machine cannot render: no EGL display, no driver
// for an OpenGL core context, an incomplete framebuffer, out of GPU memory, a shader the driver
// rejects. It carries kResources: the job is fine, this machine lacks what it needs.
#pragma once

#include <string>

#include "base/error.h"

namespace kinvis {

struct GraphicsError : Error {
  explicit GraphicsError(std::string what, std::string where = {}, std::string hint = {})
      : Error(ExitCode::kResources, std::move(what), std::move(where), std::move(hint)) {}
};

// A shader that does not compile or link. what() holds the first error as
// "shaders/<file>:<line>:<column>: error: ..."; log() holds every line, annotated the same way.
struct ShaderCompileError : GraphicsError {
  ShaderCompileError(std::string what, std::string log)
      : GraphicsError(std::move(what)), log_(std::move(log)) {}
  const std::string& log() const { return log_; }

 private:
  std::string log_;
};

}  // namespace kinvis
