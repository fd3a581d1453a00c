// An OpenGL context without a window or display server: EGL on Mesa's surfaceless platform
// (software llvmpipe in CI, a GPU driver where there is one). There is no default framebuffer;
// the renderer draws into its own framebuffer objects. Batch rendering and every GL test use
// this.
#pragma once

#include <memory>
#include <string>

namespace kinvis {

// What the driver says it is; benchmarks record it next to their timings.
struct GraphicsInfo {
  std::string vendor;       // GL_VENDOR
  std::string renderer;     // GL_RENDERER, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)"
  std::string version;      // GL_VERSION, e.g. "4.5 (Core Profile) Mesa 22.3.6"
  std::string glslVersion;  // GL_SHADING_LANGUAGE_VERSION
  std::string eglPlatform;  // "surfaceless" or "default display"
  int majorVersion = 0, minorVersion = 0;
  std::string summary() const;  // "llvmpipe (...), OpenGL 4.5 (Core Profile) Mesa 22.3.6"
};

class HeadlessContext {
 public:
  // Opens an OpenGL 4.5 core context (3.3 core if that is all there is) and makes it current on
  // the calling thread. Throws GraphicsError (graphics_error.h) with a one-line reason and an
  // install hint when EGL or a GL driver is missing.
  HeadlessContext();
  ~HeadlessContext();
  HeadlessContext(const HeadlessContext&) = delete;
  HeadlessContext& operator=(const HeadlessContext&) = delete;

  // GL calls go to the context current on the calling thread: the newest one made, unless
  // this is called. Needed after opening a second context, or on another thread.
  void makeCurrent();
  const GraphicsInfo& info() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace kinvis
