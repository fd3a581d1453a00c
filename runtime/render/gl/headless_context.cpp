#include "runtime/render/gl/headless_context.h"

// epoxy's EGL header rather than <EGL/egl.h>: the Khronos one clashes with epoxy's GL types.
#include <epoxy/egl.h>
#include <epoxy/gl.h>

#include <dlfcn.h>

#include <map>
#include <mutex>
#include <string_view>

#include "runtime/render/gl/graphics_error.h"

namespace kinvis {
namespace {

#if defined(__SANITIZE_ADDRESS__)
// Under AddressSanitizer only: Mesa unloads its driver at eglTerminate, after which LeakSanitizer
// can name none of the blocks llvmpipe left at exit (frames in an unmapped module show as
// libasan's own). Loading the driver once more, never to be unloaded, keeps its frames
// named, so tests/sanitizers/lsan.supp can silence swrast_dri.so's leaks and nothing else.
void keepMesaDriverLoaded() {
  static const bool loaded = [] {
    for (const char* driver : {"/usr/lib/x86_64-linux-gnu/dri/swrast_dri.so",
                               "/usr/lib/x86_64-linux-gnu/libEGL_mesa.so.0"})
      dlopen(driver, RTLD_NOW | RTLD_NODELETE | RTLD_GLOBAL);
    return true;
  }();
  (void)loaded;
}
#else
void keepMesaDriverLoaded() {}
#endif

constexpr const char* kInstallHint =
    "install Mesa's EGL and GL drivers: apt-get install libegl-mesa0 libgl1-mesa-dri";

std::string eglErrorName(EGLint error) {
  switch (error) {
    case EGL_SUCCESS:
      return "EGL_SUCCESS";
    case EGL_NOT_INITIALIZED:
      return "EGL_NOT_INITIALIZED";
    case EGL_BAD_ACCESS:
      return "EGL_BAD_ACCESS";
    case EGL_BAD_ALLOC:
      return "EGL_BAD_ALLOC";
    case EGL_BAD_ATTRIBUTE:
      return "EGL_BAD_ATTRIBUTE";
    case EGL_BAD_CONFIG:
      return "EGL_BAD_CONFIG";
    case EGL_BAD_CONTEXT:
      return "EGL_BAD_CONTEXT";
    case EGL_BAD_DISPLAY:
      return "EGL_BAD_DISPLAY";
    case EGL_BAD_MATCH:
      return "EGL_BAD_MATCH";
    case EGL_BAD_PARAMETER:
      return "EGL_BAD_PARAMETER";
    case EGL_BAD_SURFACE:
      return "EGL_BAD_SURFACE";
    default:
      return "EGL error " + std::to_string(error);
  }
}

[[noreturn]] void fail(const std::string& what) {
  throw GraphicsError(
      "cannot open a headless OpenGL context: " + what + " (" + eglErrorName(eglGetError()) + ")",
      {}, kInstallHint);
}

bool hasExtension(const char* list, std::string_view name) {
  if (!list) return false;
  std::string_view rest(list);
  while (!rest.empty()) {
    const std::size_t space = rest.find(' ');
    if (rest.substr(0, space) == name) return true;
    if (space == std::string_view::npos) break;
    rest.remove_prefix(space + 1);
  }
  return false;
}

// EGL hands out one display per platform and eglTerminate ends every context on it, so the
// display is terminated only when the last HeadlessContext using it goes.
std::mutex displayUsersMutex;
std::map<EGLDisplay, int> displayUsers;

void retainDisplay(EGLDisplay display) {
  const std::lock_guard lock(displayUsersMutex);
  ++displayUsers[display];
}

void releaseDisplay(EGLDisplay display) {
  const std::lock_guard lock(displayUsersMutex);
  if (--displayUsers[display] > 0) return;
  displayUsers.erase(display);
  eglTerminate(display);
}

std::string glString(GLenum name) {
  const GLubyte* text = glGetString(name);
  return text ? std::string(reinterpret_cast<const char*>(text)) : std::string();
}

}  // namespace

struct HeadlessContext::State {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  GraphicsInfo info;
};

std::string GraphicsInfo::summary() const {
  return renderer + ", OpenGL " + version;
}

HeadlessContext::HeadlessContext() : state_(std::make_unique<State>()) {
  State& s = *state_;
  keepMesaDriverLoaded();
  // Client extensions are queried without a display; EGL 1.4 libraries return null here.
  const char* clientExtensions = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  // Mesa's surfaceless platform needs neither X nor Wayland nor a GPU; a driver without it
  // (NVIDIA's, say) still gives a headless display as its default one.
  if (hasExtension(clientExtensions, "EGL_MESA_platform_surfaceless") &&
      hasExtension(clientExtensions, "EGL_EXT_platform_base")) {
    s.display =
        eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
    s.info.eglPlatform = "surfaceless";
    EGLint major = 0, minor = 0;
    if (s.display != EGL_NO_DISPLAY && !eglInitialize(s.display, &major, &minor))
      s.display = EGL_NO_DISPLAY;
  }
  if (s.display == EGL_NO_DISPLAY) {
    s.display = eglGetDisplay(EGL_DEFAULT_DISPLAY);
    s.info.eglPlatform = "default display";
    if (s.display == EGL_NO_DISPLAY) fail("no EGL display");
    EGLint major = 0, minor = 0;
    if (!eglInitialize(s.display, &major, &minor)) fail("eglInitialize failed");
  }
  retainDisplay(s.display);
  try {
    const char* displayExtensions = eglQueryString(s.display, EGL_EXTENSIONS);
    if (!hasExtension(displayExtensions, "EGL_KHR_surfaceless_context"))
      fail(
          "the EGL driver cannot make a context current without a surface "
          "(EGL_KHR_surfaceless_context)");
    if (!eglBindAPI(EGL_OPENGL_API)) fail("the EGL driver has no desktop OpenGL");

    EGLConfig config = nullptr;
    const bool noConfig = hasExtension(displayExtensions, "EGL_KHR_no_config_context");
    if (!noConfig) {
      const EGLint attributes[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
      EGLint count = 0;
      if (!eglChooseConfig(s.display, attributes, &config, 1, &count) || count == 0)
        fail("no EGL config renders OpenGL");
    }
    // 4.5 where the driver has it (llvmpipe does); 3.3 is all the shaders need.
    for (const auto& [major, minor] : {std::pair{4, 5}, std::pair{3, 3}}) {
      const EGLint attributes[] = {EGL_CONTEXT_MAJOR_VERSION,
                                   major,
                                   EGL_CONTEXT_MINOR_VERSION,
                                   minor,
                                   EGL_CONTEXT_OPENGL_PROFILE_MASK,
                                   EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                   EGL_NONE};
      s.context = eglCreateContext(s.display, noConfig ? EGL_NO_CONFIG_KHR : config, EGL_NO_CONTEXT,
                                   attributes);
      if (s.context != EGL_NO_CONTEXT) break;
    }
    if (s.context == EGL_NO_CONTEXT) fail("no OpenGL 3.3 core context");
    if (!eglMakeCurrent(s.display, EGL_NO_SURFACE, EGL_NO_SURFACE, s.context))
      fail("eglMakeCurrent failed");
  } catch (...) {
    if (s.context != EGL_NO_CONTEXT) eglDestroyContext(s.display, s.context);
    releaseDisplay(s.display);
    throw;
  }
  s.info.vendor = glString(GL_VENDOR);
  s.info.renderer = glString(GL_RENDERER);
  s.info.version = glString(GL_VERSION);
  s.info.glslVersion = glString(GL_SHADING_LANGUAGE_VERSION);
  glGetIntegerv(GL_MAJOR_VERSION, &s.info.majorVersion);
  glGetIntegerv(GL_MINOR_VERSION, &s.info.minorVersion);
}

HeadlessContext::~HeadlessContext() {
  // Release only our own context: another one current on this thread stays so.
  if (eglGetCurrentContext() == state_->context)
    eglMakeCurrent(state_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  eglDestroyContext(state_->display, state_->context);
  releaseDisplay(state_->display);
}

void HeadlessContext::makeCurrent() {
  if (!eglMakeCurrent(state_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, state_->context))
    throw GraphicsError("cannot make the OpenGL context current (" + eglErrorName(eglGetError()) +
                        ")");
}

const GraphicsInfo& HeadlessContext::info() const {
  return state_->info;
}

}  // namespace kinvis
