#include "runtime/view/viewer_script.h"

#include <gtest/gtest.h>

#include "base/error.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

TEST(ViewerScript, ReadsEveryAction) {
  const auto actions = parseViewerScript(
      "# a demo\n"
      "set flock.enabled on   # flocking\n"
      "budget 3000\n"
      "orbit 30 10\n"
      "zoom 1.5 100 200\n"
      "view top\n"
      "view 2\n"
      "wait 12\n"
      "step\n"
      "screenshot out.png 3840x2160\n"
      "save-preset p.json\n"
      "\n"
      "quit\n",
      "demo.txt");
  ASSERT_EQ(actions.size(), 11u);
  EXPECT_EQ(actions[0].kind, ScriptAction::kSet);
  EXPECT_EQ(actions[0].words, (std::vector<std::string>{"flock.enabled", "on"}));
  EXPECT_EQ(actions[0].line, 2);
  EXPECT_EQ(actions[1].numbers, std::vector<float>{3000});
  EXPECT_EQ(actions[2].numbers, (std::vector<float>{30, 10}));
  EXPECT_EQ(actions[3].numbers, (std::vector<float>{1.5f, 100, 200}));
  EXPECT_EQ(actions[4].numbers, std::vector<float>{5});
  EXPECT_EQ(actions[5].numbers, std::vector<float>{2});
  EXPECT_EQ(actions[7].numbers, std::vector<float>{1});  // step defaults to one
  EXPECT_EQ(actions[8].width, 3840);
  EXPECT_EQ(actions[8].height, 2160);
  EXPECT_EQ(actions[10].kind, ScriptAction::kQuit);
  EXPECT_EQ(actions[10].line, 13);
}

TEST(ViewerScript, TransferFunctionActionsCarryTheirPoints) {
  const auto actions =
      parseViewerScript("tf -100:0 50:1\ncolormap grayscale\ntf-file skin.json\n", "demo.txt");
  ASSERT_EQ(actions.size(), 3u);
  EXPECT_EQ(actions[0].kind, ScriptAction::kTransfer);
  ASSERT_EQ(actions[0].opacity.size(), 2u);
  EXPECT_EQ(actions[0].opacity[0].value, -100);
  EXPECT_EQ(actions[0].opacity[1].opacity, 1);
  EXPECT_EQ(actions[1].kind, ScriptAction::kColormap);
  EXPECT_EQ(actions[2].kind, ScriptAction::kTransferFile);
  EXPECT_EQ(actions[2].words[0], "skin.json");
}

TEST(ViewerScript, EachMistakeNamesTheFileAndLine) {
  struct Case {
    const char* text;
    const char* expected;
  };
  const Case cases[] = {
      {"wait 3\nspin 30\n", "demo.txt:2: unknown action 'spin'"},
      {"orbit\n", "demo.txt:1: orbit takes 1 to 2 arguments, not 0"},
      {"wait ten\n", "demo.txt:1: wait: 'ten' is not a number"},
      {"wait 0\n", "demo.txt:1: wait: 0 must be above 0"},
      {"zoom nan\n", "is not a number"},
      {"zoom 2 10\n", "zoom takes FACTOR or FACTOR X Y"},
      {"screenshot a.png 10x10\n", "is not WxH"},
      {"view sideways\n", "'sideways' is not a view"},
      {"set output.seed\n", "set takes 2 arguments, not 1"},
      {"tf 5\n", "demo.txt:1: '5' is not VALUE:OPACITY"},
      {"tf 5:0 4:1\n", "the values are not in increasing order"},
      {"tf 5:2\n", "the opacity is not within 0 to 1"},
      {"colormap jet\n", "demo.txt:1: colormap: no colormap 'jet'"},
      {"tf-file\n", "tf-file takes 1 argument, not 0"},
  };
  for (const Case& c : cases) {
    const std::string message =
        testing::messageOf<InputError>([&] { parseViewerScript(c.text, "demo.txt"); });
    EXPECT_NE(message.find(c.expected), std::string::npos) << c.text << " -> " << message;
  }
}

}  // namespace
}  // namespace kinvis
