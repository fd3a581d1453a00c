#include "runtime/view/settings_panel.h"

#include <gtest/gtest.h>
#include <imgui.h>

#include <string>
#include <vector>

#include "tests/support/imgui_headless.h"

namespace kinvis {
namespace {

// One frame of Dear ImGui without a window or GL, a tall window open in it.
class ImGuiFrame {
 public:
  ImGuiFrame() {
    ImGui::NewFrame();
    ImGui::SetNextWindowSize(ImVec2(600, 3800));
    ImGui::Begin("panel");
  }
  ~ImGuiFrame() {
    ImGui::End();
    ImGui::Render();
  }

 private:
  testing::HeadlessImGui context_{ImVec2(1280, 4000)};
};

TEST(SettingsPanel, ListsEverySettingOfTheTableInItsOrder) {
  std::vector<std::string> drawn;
  RenderSettings settings;
  {
    ImGuiFrame frame;
    drawSettingsPanel(settings, {.expandAll = true, .drawn = &drawn});
  }
  std::vector<std::string> expected;
  for (const Setting& setting : settingsTable()) expected.emplace_back(setting.info.key);
  EXPECT_EQ(drawn, expected);
  EXPECT_GT(drawn.size(), 80u);
}

TEST(SettingsPanel, ClosedGroupsDrawOnlyTheOpenOne) {
  // By default only Motion opens: the panel fits a window, and still every key is reachable.
  std::vector<std::string> drawn;
  RenderSettings settings;
  {
    ImGuiFrame frame;
    drawSettingsPanel(settings, {.drawn = &drawn});
  }
  ASSERT_FALSE(drawn.empty());
  for (const std::string& key : drawn)
    EXPECT_EQ(findSetting(key)->group, SettingGroup::kMotion) << key;
  EXPECT_LT(drawn.size(), settingsTable().size());
}

TEST(SettingsPanel, NothingChangesWithoutTheUser) {
  RenderSettings settings;
  std::vector<std::string> changed;
  {
    ImGuiFrame frame;
    changed = drawSettingsPanel(settings, {.expandAll = true});
  }
  EXPECT_TRUE(changed.empty());
  EXPECT_TRUE(changedSettings(RenderSettings{}, settings).empty());
}

}  // namespace
}  // namespace kinvis
