// A window with an OpenGL 4.5 core context (GLFW, GL through libepoxy: the renderer and shaders
// of runtime/render/gl/ draw into it unchanged) and Dear ImGui set up over it. Input arrives
// as a snapshot per frame, in kinvis's own terms, so nothing outside this file includes GLFW.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "base/error.h"
#include "formats/image.h"

namespace kinvis {

// There is no display to open a window on (no DISPLAY or WAYLAND_DISPLAY, or the server
// refuses): exit code 4 (an output that cannot be made).
struct NoDisplayError : Error {
  explicit NoDisplayError(std::string why)
      : Error(ExitCode::kOutput,
              "no display: kinvis view needs a window; kinvis render works headless", {},
              std::move(why)) {}
};

enum class ViewKey {
  kF,
  kR,
  kH,
  kF1,
  k1,
  k2,
  k3,
  k4,
  k5,
  k6,
  kSpace,
  kPeriod,
  kP,
  kEscape,
  kZ,
};

struct WindowInput {
  double mouseX = 0, mouseY = 0;  // window coordinates of the cursor, top-left origin
  double dragX = 0, dragY = 0;    // cursor movement since the last frame
  bool left = false, right = false, middle = false;  // buttons held
  bool leftClicked = false;                          // pressed and released without moving
  double scroll = 0;          // wheel steps since the last frame (up: positive)
  std::vector<ViewKey> keys;  // pressed since the last frame
  bool panelWantsMouse = false, panelWantsKeyboard = false;  // ImGui's
};

class WindowContext {
 public:
  // Opens the window (hidden when `visible` is false, for scripted runs) and makes its context
  // current. NoDisplayError without a display; GraphicsError when the display has no OpenGL
  // 3.3+ core.
  WindowContext(const std::string& title, int width, int height, bool visible = true);
  ~WindowContext();
  WindowContext(const WindowContext&) = delete;
  WindowContext& operator=(const WindowContext&) = delete;

  // Polls events and starts an ImGui frame; the input since the last call.
  const WindowInput& beginFrame();
  // Draws ImGui's frame over what was drawn and shows it; with `capture`, what the window shows
  // (the panel included) is read into it first.
  void endFrame(Image* capture = nullptr);
  // Clears the window to a colour (linear RGB), for frames that draw no scene.
  void clear(const std::array<float, 3>& color);
  bool shouldClose() const;
  void requestClose();
  void setTitle(const std::string& title);
  // Asks for a window of this size (output.width and output.height set in the panel, a script
  // or a preset); the framebuffer follows from the next frame.
  void resize(int width, int height);

  int framebufferWidth() const;
  int framebufferHeight() const;
  // Window coordinates to framebuffer pixels (they differ on high-DPI screens).
  double pixelScale() const;
  std::string rendererName() const;  // GL_RENDERER

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace kinvis
