// Dear ImGui without a window or GL, for the viewer's widget tests: a context with a built
// font atlas, destroyed with the object. Frames are the test's own (NewFrame ... Render).
#pragma once

#include <imgui.h>

namespace kinvis::testing {

class HeadlessImGui {
 public:
  explicit HeadlessImGui(ImVec2 display) {
    ImGui::CreateContext();
    ImGuiIO& io = ImGui::GetIO();
    io.IniFilename = nullptr;
    io.DisplaySize = display;
    io.DeltaTime = 1.0f / 60;
    unsigned char* pixels = nullptr;
    int width = 0, height = 0;
    io.Fonts->GetTexDataAsRGBA32(&pixels, &width, &height);
  }
  ~HeadlessImGui() { ImGui::DestroyContext(); }
  HeadlessImGui(const HeadlessImGui&) = delete;
  HeadlessImGui& operator=(const HeadlessImGui&) = delete;
};

}  // namespace kinvis::testing
