#include "runtime/view/window_context.h"

#include <epoxy/gl.h>
// GLFW after epoxy, and told not to include a GL header of its own.
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>
#include <imgui.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <mutex>
#include <utility>

#include "runtime/render/gl/graphics_error.h"

namespace kinvis {
namespace {

// GLFW reports errors through one process-wide callback; the last one explains a failure.
std::mutex errorMutex;
std::string lastGlfwError;
void recordGlfwError(int, const char* description) {
  std::lock_guard lock(errorMutex);
  lastGlfwError = description ? description : "unknown GLFW error";
}
std::string takeGlfwError() {
  std::lock_guard lock(errorMutex);
  return std::exchange(lastGlfwError, {});
}

// What the callbacks collect between two frames (the window's user pointer).
struct InputQueue {
  std::vector<ViewKey> keys;
  double scroll = 0;
};
InputQueue& queueOf(GLFWwindow* window) {
  return *static_cast<InputQueue*>(glfwGetWindowUserPointer(window));
}

}  // namespace

struct WindowContext::State {
  GLFWwindow* window = nullptr;
  bool imguiContext = false, imguiGlfw = false, imguiGl = false;
  WindowInput input;
  double lastX = 0, lastY = 0, pressX = 0, pressY = 0;
  bool hadCursor = false;
  InputQueue queue;
  bool clickPending = false;
};

namespace {

void onKey(GLFWwindow* window, int key, int, int action, int mods) {
  if (action != GLFW_PRESS && action != GLFW_REPEAT) return;
  if (mods & (GLFW_MOD_CONTROL | GLFW_MOD_ALT | GLFW_MOD_SUPER)) return;
  static constexpr std::pair<int, ViewKey> kKeys[] = {
      {GLFW_KEY_F, ViewKey::kF},         {GLFW_KEY_R, ViewKey::kR},
      {GLFW_KEY_H, ViewKey::kH},         {GLFW_KEY_F1, ViewKey::kF1},
      {GLFW_KEY_1, ViewKey::k1},         {GLFW_KEY_2, ViewKey::k2},
      {GLFW_KEY_3, ViewKey::k3},         {GLFW_KEY_4, ViewKey::k4},
      {GLFW_KEY_5, ViewKey::k5},         {GLFW_KEY_6, ViewKey::k6},
      {GLFW_KEY_SPACE, ViewKey::kSpace}, {GLFW_KEY_PERIOD, ViewKey::kPeriod},
      {GLFW_KEY_P, ViewKey::kP},         {GLFW_KEY_ESCAPE, ViewKey::kEscape},
      {GLFW_KEY_Z, ViewKey::kZ}};
  for (const auto& [code, name] : kKeys)
    if (code == key) queueOf(window).keys.push_back(name);
}

void onScroll(GLFWwindow* window, double, double y) {
  queueOf(window).scroll += y;
}

}  // namespace

WindowContext::WindowContext(const std::string& title, int width, int height, bool visible)
    : state_(std::make_unique<State>()) {
  glfwSetErrorCallback(recordGlfwError);
  if (!glfwInit()) throw NoDisplayError(takeGlfwError());
  glfwWindowHint(GLFW_VISIBLE, visible ? GLFW_TRUE : GLFW_FALSE);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  glfwWindowHint(GLFW_SAMPLES, 0);  // the renderer multisamples its own target
  for (const auto& [major, minor] : {std::pair{4, 5}, std::pair{3, 3}}) {
    glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, major);
    glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, minor);
    state_->window = glfwCreateWindow(width, height, title.c_str(), nullptr, nullptr);
    if (state_->window) break;
  }
  if (!state_->window) {
    const std::string why = takeGlfwError();
    glfwTerminate();
    throw GraphicsError("the display gives no OpenGL 3.3 core context", {}, why);
  }
  glfwMakeContextCurrent(state_->window);
  glfwSwapInterval(0);  // the frame time is the work's, not the monitor's
  glfwSetWindowUserPointer(state_->window, &state_->queue);
  // Ours first: ImGui's backend chains to callbacks already installed.
  glfwSetKeyCallback(state_->window, onKey);
  glfwSetScrollCallback(state_->window, onScroll);

  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  state_->imguiContext = true;
  ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini written into the user's folder
  ImGui::StyleColorsDark();
  state_->imguiGlfw = ImGui_ImplGlfw_InitForOpenGL(state_->window, true);
  state_->imguiGl = ImGui_ImplOpenGL3_Init("#version 330");
  if (!state_->imguiGlfw || !state_->imguiGl) {
    this->~WindowContext();
    throw GraphicsError("Dear ImGui cannot draw into the window's OpenGL context");
  }
}

WindowContext::~WindowContext() {
  if (!state_) return;
  if (state_->imguiGl) ImGui_ImplOpenGL3_Shutdown();
  if (state_->imguiGlfw) ImGui_ImplGlfw_Shutdown();
  if (state_->imguiContext) ImGui::DestroyContext();
  state_->imguiGl = state_->imguiGlfw = state_->imguiContext = false;
  if (state_->window) glfwDestroyWindow(state_->window);
  state_->window = nullptr;
  glfwTerminate();
}

const WindowInput& WindowContext::beginFrame() {
  State& s = *state_;
  glfwPollEvents();
  WindowInput& in = s.input;
  double x = 0, y = 0;
  glfwGetCursorPos(s.window, &x, &y);
  in.dragX = s.hadCursor ? x - s.lastX : 0;
  in.dragY = s.hadCursor ? y - s.lastY : 0;
  s.hadCursor = true;
  s.lastX = x;
  s.lastY = y;
  in.mouseX = x;
  in.mouseY = y;
  const bool left = glfwGetMouseButton(s.window, GLFW_MOUSE_BUTTON_LEFT) == GLFW_PRESS;
  in.leftClicked = false;
  if (left && !in.left) {
    s.pressX = x;
    s.pressY = y;
    s.clickPending = true;
  }
  if (left && std::hypot(x - s.pressX, y - s.pressY) > 3) s.clickPending = false;
  if (!left && in.left && s.clickPending) in.leftClicked = true;
  if (!left) s.clickPending = false;
  in.left = left;
  in.right = glfwGetMouseButton(s.window, GLFW_MOUSE_BUTTON_RIGHT) == GLFW_PRESS;
  in.middle = glfwGetMouseButton(s.window, GLFW_MOUSE_BUTTON_MIDDLE) == GLFW_PRESS;
  in.scroll = std::exchange(s.queue.scroll, 0.0);
  in.keys = std::exchange(s.queue.keys, {});
  ImGui_ImplOpenGL3_NewFrame();
  ImGui_ImplGlfw_NewFrame();
  ImGui::NewFrame();
  const ImGuiIO& io = ImGui::GetIO();
  in.panelWantsMouse = io.WantCaptureMouse;
  in.panelWantsKeyboard = io.WantCaptureKeyboard;
  return in;
}

void WindowContext::endFrame(Image* capture) {
  ImGui::Render();
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  const int width = framebufferWidth(), height = framebufferHeight();
  glViewport(0, 0, width, height);
  ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());
  if (capture && width > 0 && height > 0) {
    std::vector<std::uint8_t> rows(static_cast<std::size_t>(width) * height * 4);
    glReadBuffer(GL_BACK);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, width, height, GL_RGBA, GL_UNSIGNED_BYTE, rows.data());
    *capture = Image(width, height);
    const std::size_t rowBytes = static_cast<std::size_t>(width) * 4;
    for (int y = 0; y < height; ++y)
      std::memcpy(capture->rgba.data() + static_cast<std::size_t>(y) * rowBytes,
                  rows.data() + static_cast<std::size_t>(height - 1 - y) * rowBytes, rowBytes);
    for (std::size_t i = 3; i < capture->rgba.size(); i += 4) capture->rgba[i] = 255;
  }
  glfwSwapBuffers(state_->window);
}

void WindowContext::clear(const std::array<float, 3>& color) {
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  glViewport(0, 0, framebufferWidth(), framebufferHeight());
  glClearColor(color[0], color[1], color[2], 1);
  glClear(GL_COLOR_BUFFER_BIT);
}

bool WindowContext::shouldClose() const {
  return glfwWindowShouldClose(state_->window);
}
void WindowContext::requestClose() {
  glfwSetWindowShouldClose(state_->window, GLFW_TRUE);
}
void WindowContext::resize(int width, int height) {
  glfwSetWindowSize(state_->window, std::max(width, 1), std::max(height, 1));
}

void WindowContext::setTitle(const std::string& title) {
  glfwSetWindowTitle(state_->window, title.c_str());
}

int WindowContext::framebufferWidth() const {
  int w = 0, h = 0;
  glfwGetFramebufferSize(state_->window, &w, &h);
  return w;
}
int WindowContext::framebufferHeight() const {
  int w = 0, h = 0;
  glfwGetFramebufferSize(state_->window, &w, &h);
  return h;
}
double WindowContext::pixelScale() const {
  int fw = 0, fh = 0, ww = 0, wh = 0;
  glfwGetFramebufferSize(state_->window, &fw, &fh);
  glfwGetWindowSize(state_->window, &ww, &wh);
  return ww > 0 ? static_cast<double>(fw) / ww : 1.0;
}
std::string WindowContext::rendererName() const {
  const auto* name = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
  return name ? name : "";
}

}  // namespace kinvis
