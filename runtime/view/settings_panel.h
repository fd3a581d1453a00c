// The viewer's settings panel, generated from the one settings description (visitSettings,
// runtime/render/render_settings.h): every setting `kinvis render` has, under its group's
// header in the order of `render --help`, with its key, help text, unit, range and default in a
// tooltip. Nothing is listed here a second time. Needs a current Dear ImGui frame (no GL).
#pragma once

#include <string>
#include <vector>

#include "runtime/render/render_settings.h"

namespace kinvis {

struct SettingsPanelOptions {
  bool expandAll = false;  // open every group (tests); otherwise Motion opens first
  // Filled with the key of each setting drawn, in order, when not null.
  std::vector<std::string>* drawn = nullptr;
};

// Draws the widgets of every setting into the current ImGui window; returns the keys the user
// changed in this frame (their values already in `settings`).
std::vector<std::string> drawSettingsPanel(RenderSettings& settings,
                                           const SettingsPanelOptions& options = {});

}  // namespace kinvis
