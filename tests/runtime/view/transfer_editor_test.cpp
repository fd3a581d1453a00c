#include "runtime/view/transfer_editor.h"

#include <gtest/gtest.h>
#include <imgui.h>

#include <string>
#include <vector>

#include "base/error.h"
#include "runtime/render/particle_color.h"
#include "tests/support/imgui_headless.h"

namespace kinvis {
namespace {

TEST(TransferColormap, SpansTheOpacityPointsWithTheMapsEnds) {
  TransferFunction f;
  f.opacity = {{10, 0}, {30, 1}};
  const TransferFunction viridis = withColormap(f, "viridis", 0, 100);
  ASSERT_EQ(viridis.color.size(), 33u);
  EXPECT_EQ(viridis.color.front().value, 10);
  EXPECT_EQ(viridis.color.back().value, 30);
  const Vec3f first = colormap(Colormap::kViridis, 0), last = colormap(Colormap::kViridis, 1);
  EXPECT_FLOAT_EQ(float(viridis.color.front().rgb[0]), first.x);
  EXPECT_FLOAT_EQ(float(viridis.color.back().rgb[2]), last.z);
  EXPECT_EQ(viridis.opacity.size(), 2u);  // the opacity is left alone
  const TransferFunction gray = withColormap(f, "grayscale", 0, 100);
  EXPECT_EQ(gray.colorAt(20)[0], 0.5);
  EXPECT_EQ(gray.colorAt(20)[1], 0.5);
  // One point spans no values: the data's range instead.
  f.opacity = {{10, 1}};
  const TransferFunction flat = withColormap(f, "cool-warm", 0, 100);
  EXPECT_EQ(flat.color.back().value, 100);
  EXPECT_THROW(withColormap(f, "jet", 0, 1), UsageError);
}

TEST(TransferPoints, ParsedFromValueColonOpacity) {
  const std::vector<std::string> words{"-100:0", "50:1", "2e2:0.5"};
  const auto points = parseOpacityPoints(words, "here");
  ASSERT_EQ(points.size(), 3u);
  EXPECT_EQ(points[0].value, -100);
  EXPECT_EQ(points[2].value, 200);
  EXPECT_EQ(points[2].opacity, 0.5);
  for (const std::vector<std::string>& bad :
       {std::vector<std::string>{"5"}, {"5:x"}, {"5:1.5"}, {"5:1", "4:0"}, {"nan:1"}, {}}) {
    try {
      parseOpacityPoints(bad, "script.txt:3");
      ADD_FAILURE() << (bad.empty() ? "(none)" : bad.back());
    } catch (const InputError& error) {
      EXPECT_NE(std::string(error.what()).find("script.txt:3"), std::string::npos);
    }
  }
}

// The editor in Dear ImGui without a window or GL, frame by frame with the mouse as given.
class EditorFrames {
 public:
  // One frame with the mouse at the point of (value, opacity) of the editor's area; returns
  // whether the function changed.
  bool frame(TransferFunction& f, double value, double opacity, bool left, bool right = false) {
    ImGuiIO& io = ImGui::GetIO();
    const ImVec2 padding = ImGui::GetStyle().WindowPadding;
    io.MousePos = ImVec2(padding.x + static_cast<float>(value / 100) * (kWidth - 2 * padding.x),
                         padding.y + static_cast<float>(1 - opacity) * 120);
    io.MouseDown[0] = left;
    io.MouseDown[1] = right;
    ImGui::NewFrame();
    ImGui::SetNextWindowPos(ImVec2(0, 0));
    ImGui::SetNextWindowSize(ImVec2(kWidth, 400));
    ImGui::Begin("editor", nullptr, ImGuiWindowFlags_NoDecoration | ImGuiWindowFlags_NoMove);
    const bool changed = editor.draw(f, counts, 0, 100, 1);
    ImGui::End();
    ImGui::Render();
    return changed;
  }

  static constexpr float kWidth = 500;
  testing::HeadlessImGui context{ImVec2(800, 600)};
  TransferEditor editor;
  std::vector<std::uint64_t> counts = std::vector<std::uint64_t>(50, 10);
};

TEST(TransferEditor, AClickAddsAPointADragMovesItARightClickRemovesIt) {
  TransferFunction f;
  f.opacity = {{20, 0}, {80, 1}};
  EditorFrames frames;
  // Nothing changes without the user.
  EXPECT_FALSE(frames.frame(f, 50, 0.5, false));
  EXPECT_FALSE(frames.frame(f, 50, 0.5, false));
  // A click on empty space: a point there, between the two by value.
  EXPECT_TRUE(frames.frame(f, 50, 0.25, true));
  EXPECT_TRUE(frames.editor.dragging());
  frames.frame(f, 50, 0.25, false);
  EXPECT_FALSE(frames.editor.dragging());
  ASSERT_EQ(f.opacity.size(), 3u);
  EXPECT_NEAR(f.opacity[1].value, 50, 0.5);
  EXPECT_NEAR(f.opacity[1].opacity, 0.25, 0.01);
  // The last point dragged to (90, 0.5).
  frames.frame(f, 80, 1, true);
  EXPECT_TRUE(frames.editor.dragging());
  EXPECT_TRUE(frames.frame(f, 90, 0.5, true));
  frames.frame(f, 90, 0.5, false);
  ASSERT_EQ(f.opacity.size(), 3u);
  EXPECT_NEAR(f.opacity[2].value, 90, 0.5);
  EXPECT_NEAR(f.opacity[2].opacity, 0.5, 0.01);
  // The middle one cannot pass its neighbour: the points stay in order.
  frames.frame(f, 50, 0.25, true);
  frames.frame(f, 99, 0.25, true);
  frames.frame(f, 99, 0.25, false);
  EXPECT_LE(f.opacity[1].value, f.opacity[2].value);
  EXPECT_NEAR(f.opacity[1].value, f.opacity[2].value, 0.5);
  // A right click on the first removes it; two points always stay.
  // (A little above the point: the area's bottom edge is outside it.)
  frames.frame(f, 20, 0.02, false);
  EXPECT_TRUE(frames.frame(f, 20, 0.02, false, true));
  frames.frame(f, 20, 0.02, false, false);
  EXPECT_EQ(f.opacity.size(), 2u);
  const double firstValue = f.opacity[0].value;
  frames.frame(f, firstValue, f.opacity[0].opacity - 0.02, false, false);
  EXPECT_FALSE(frames.frame(f, firstValue, f.opacity[0].opacity - 0.02, false, true));
  EXPECT_EQ(f.opacity.size(), 2u);
}

}  // namespace
}  // namespace kinvis
