// `kinvis view` end to end through the real binary, in a window on Xvfb (Mesa llvmpipe through
// GLX), driven by --script: its pictures (goldens), presets `render` reproduces, the budget,
// a rule's effect on the motion, a store, and the one-line contract without a display.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "formats/png_image.h"
#include "tests/support/golden.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

namespace fs = std::filesystem;
using testing::kinvisExecutable;
using testing::runCommand;
using testing::ScratchDir;
using testing::scratchName;
using testing::shellQuote;

// The viewer in a 640x360 window on a fresh virtual display, running `script` from `dir`.
testing::CommandResult view(const ScratchDir& dir, const std::string& script,
                            const std::string& arguments = "") {
  const std::string path = dir.file("script.txt");
  std::ofstream(path) << script;
  // Under AddressSanitizer (scripts/sanitize.sh) the window's libraries (Xlib, GLX, Mesa)
  // leak 112 bytes in two callocs at exit, through frames the fast unwinder cannot walk, so no
  // suppression can name them: leak checking is off for the viewer's process alone (its
  // memory errors are still caught; render's tests check kinvis's own leaks).
  return runCommand("cd " + shellQuote(dir.path().string()) +
                    " && ASAN_OPTIONS=\"${ASAN_OPTIONS:-}:detect_leaks=0\" xvfb-run -a -s "
                    "'-screen 0 1280x1024x24' " +
                    kinvisExecutable() +
                    " view --plain --size 640x360 --output-warmup 0.2 --script script.txt " +
                    arguments + " 2>&1");
}

// `kinvis preprocess --generate SHAPE_AND_OPTIONS -o store`.
::testing::AssertionResult generateStore(const std::string& shapeAndOptions,
                                         const std::string& store) {
  const auto made = runCommand(kinvisExecutable() + " preprocess --generate " + shapeAndOptions +
                               " -o " + shellQuote(store) + " -q 2>&1");
  if (made.exitCode == 0) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << made.output;
}

nlohmann::json readJson(const std::string& path) {
  return nlohmann::json::parse(testing::readFile(path));
}

// Pixels that are not the background: the surface and its particles.
double coveredShare(const Image& image) {
  std::size_t covered = 0;
  for (std::size_t i = 0; i < image.rgba.size(); i += 4)
    if (std::abs(image.rgba[i] - image.rgba[0]) + std::abs(image.rgba[i + 1] - image.rgba[1]) > 12)
      ++covered;
  return static_cast<double>(covered) / static_cast<double>(image.rgba.size() / 4);
}

// Particle-coloured pixels (the default colour is an orange: red well above blue).
std::size_t orangePixels(const Image& image) {
  std::size_t count = 0;
  for (std::size_t i = 0; i < image.rgba.size(); i += 4)
    if (image.rgba[i] > image.rgba[i + 2] + 60) ++count;
  return count;
}

TEST(View, WithoutADisplayOneLineAndExitFour) {
  const auto result =
      runCommand("env -u DISPLAY -u WAYLAND_DISPLAY " + kinvisExecutable() + " view --plain 2>&1");
  EXPECT_EQ(result.exitCode, 4) << result.output;
  const auto lines = testing::kinvisMessageLines(result.output);
  ASSERT_EQ(lines.size(), 1u) << result.output;
  EXPECT_EQ(lines[0].rfind("kinvis: no display: kinvis view needs a window; kinvis render works "
                           "headless",
                           0),
            0u)
      << lines[0];
}

TEST(View, BallScriptShowsParticlesAndRenderReproducesItsPreset) {
  ScratchDir dir(scratchName("view"));
  const auto result =
      view(dir, testing::readFile(std::string(KINVIS_SOURCE_DIR) + "/tests/data/view/ball.script"));
  ASSERT_EQ(result.exitCode, 0) << result.output;
  const Image shot = readPng(dir.file("shot.png"));
  ASSERT_EQ(shot.width, 640);
  ASSERT_EQ(shot.height, 360);
  EXPECT_GT(coveredShare(shot), 0.2);
  EXPECT_GT(orangePixels(shot), 500u);
  EXPECT_TRUE(testing::matchesGolden(shot, "view_ball"));
  // Offscreen at another size: the same picture, larger.
  const Image big = readPng(dir.file("big.png"));
  EXPECT_EQ(big.width, 1280);
  EXPECT_NEAR(coveredShare(big), coveredShare(shot), 0.02);

  // The window shows the panel over the picture.
  const Image window = readPng(dir.file("window.png"));
  ASSERT_EQ(window.width, 640);
  std::size_t differing = 0;
  for (std::size_t i = 0; i < window.rgba.size(); ++i)
    if (std::abs(window.rgba[i] - shot.rgba[i]) > 24) ++differing;
  EXPECT_GT(differing, window.rgba.size() / 50);

  // `render --preset` gives the viewer's frame: frame 5 after the seed, the same camera.
  const auto render = runCommand(kinvisExecutable() + " render --plain --preset " +
                                 shellQuote(dir.file("ball.json")) + " --frames 6 -o " +
                                 shellQuote(dir.file("frames")) + " 2>&1");
  ASSERT_EQ(render.exitCode, 0) << render.output;
  const Image rendered = readPng(dir.file("frames/frame_00005.png"));
  const Image before = readPng(dir.file("frames/frame_00004.png"));
  EXPECT_EQ(rendered.rgba, shot.rgba);
  EXPECT_NE(before.rgba, shot.rgba);  // the particles moved: the match is frame 5's alone

  const nlohmann::json report = readJson(dir.file("report.json"));
  EXPECT_EQ(report["frame"], 6);
  EXPECT_EQ(report["window"], nlohmann::json::array({640, 360}));
}

TEST(View, TheBudgetReachesTheNewCountAndFlockingAlignsTheMotion) {
  ScratchDir dir(scratchName("view"));
  const auto result = view(dir,
                           "budget 1500\n"
                           "wait 40\n"
                           "report small.json\n"
                           "budget 4000\n"
                           "wait 3\n"
                           "report growing.json\n"
                           "wait 60\n"
                           "report alone.json\n"
                           "set flock.enabled on\n"
                           "wait 60\n"
                           "report flock.json\n"
                           "quit\n");
  ASSERT_EQ(result.exitCode, 0) << result.output;
  EXPECT_EQ(readJson(dir.file("small.json"))["particles"], 1500);
  // On the way: born gradually, not all at once.
  const int growing = readJson(dir.file("growing.json"))["particles"];
  EXPECT_GT(growing, 1500);
  EXPECT_LT(growing, 4000);
  const nlohmann::json alone = readJson(dir.file("alone.json"));
  const nlohmann::json flock = readJson(dir.file("flock.json"));
  EXPECT_EQ(alone["particles"], 4000);
  EXPECT_EQ(flock["particles"], 4000);
  EXPECT_GT(flock["coherence"].get<double>(), alone["coherence"].get<double>() + 0.1)
      << alone << flock;
}

TEST(View, AStoreStreamsItsParticlesOverTheTorus) {
  ScratchDir dir(scratchName("view"));
  const std::string store = dir.file("torus.kvs");
  ASSERT_TRUE(generateStore("torus --dims 48 40 32 --type u8", store));
  const auto result = view(dir,
                           "wait 4\n"
                           "screenshot torus.png\n"
                           "screenshot half.png 320x180\n"
                           "report report.json\n"
                           "quit\n",
                           shellQuote(store) + " --reproducible --particles 3000");
  ASSERT_EQ(result.exitCode, 0) << result.output;
  const Image shot = readPng(dir.file("torus.png"));
  EXPECT_GT(coveredShare(shot), 0.05);
  EXPECT_TRUE(testing::matchesGolden(shot, "view_torus"));
  // Another size is drawn by a renderer of its own, which the context (its host copies dropped
  // once the window's renderer had it, issue 15) is made again for: the same picture, smaller.
  const Image half = readPng(dir.file("half.png"));
  ASSERT_EQ(half.width, 320);
  EXPECT_NEAR(coveredShare(half), coveredShare(shot), 0.03);
  const nlohmann::json report = readJson(dir.file("report.json"));
  EXPECT_EQ(report["particles"], 3000);
  EXPECT_GT(report["cache"]["loads"].get<int>(), 0);
}

// The transfer-function editor's actions on a CT-like head: the store's own function shows the
// bone; one opaque on soft tissue (-100 to 150 HU) in grayscale moves the particles there and
// recolours the volume, and the preset the viewer saves carries the function, so `render
// --preset` gives the viewer's frame after the particles were seeded again on it.
TEST(View, ATransferFunctionSetInTheViewerIsKeptInItsPresetAndRenderReproducesIt) {
  ScratchDir dir(scratchName("view"));
  const std::string store = dir.file("head.kvs");
  // A ParaView preset file of two, opaque above 300 HU: the editor's "Load function".
  testing::writeFile(dir.file("bone.json"),
                     R"([{"Name": "Air", "RGBPoints": [-1000, 0, 0, 0, 0, 1, 1, 1]},
                         {"Name": "Bone", "Points": [300, 0, 0.5, 0, 600, 1, 0.5, 0],
                          "RGBPoints": [300, 1, 0.9, 0.8, 600, 1, 1, 1]}])");
  ASSERT_TRUE(generateStore("head --dims 64 64 56 --type i16", store));
  const auto result = view(dir,
                           "wait 2\n"
                           "screenshot bone.png\n"
                           "tf -100:0 -50:1 100:1 150:0\n"
                           "colormap grayscale\n"
                           "reset\n"
                           "wait 5\n"
                           "screenshot tissue.png\n"
                           "save-preset tissue.json\n"
                           "tf-file bone.json:Bone\n"
                           "save-preset bone-preset.json\n"
                           "quit\n",
                           shellQuote(store) + " --reproducible --particles 2000");
  ASSERT_EQ(result.exitCode, 0) << result.output;
  const nlohmann::json preset = readJson(dir.file("tissue.json"));
  const nlohmann::json& transfer = preset["kinvis"]["transfer_function"];
  EXPECT_EQ(transfer["name"], "grayscale");
  ASSERT_EQ(transfer["opacity"].size(), 4u);
  EXPECT_EQ(transfer["opacity"][1], nlohmann::json::array({-50.0, 1.0}));
  // Grey where the bone was warm: the volume took the new colours.
  auto warmth = [](const Image& image) {
    double warm = 0;
    for (std::size_t i = 0; i < image.rgba.size(); i += 4)
      warm += std::max(0, image.rgba[i] - image.rgba[i + 2]);
    return warm;
  };
  const Image bone = readPng(dir.file("bone.png")), tissue = readPng(dir.file("tissue.png"));
  EXPECT_GT(coveredShare(tissue), 0.05);
  EXPECT_LT(warmth(tissue), 0.5 * warmth(bone));

  const auto render = runCommand(kinvisExecutable() + " render --plain --reproducible --preset " +
                                 shellQuote(dir.file("tissue.json")) + " --frames 6 -o " +
                                 shellQuote(dir.file("frames")) + " 2>&1");
  ASSERT_EQ(render.exitCode, 0) << render.output;
  EXPECT_EQ(readPng(dir.file("frames/frame_00005.png")).rgba, tissue.rgba);

  const nlohmann::json bonePreset = readJson(dir.file("bone-preset.json"));
  EXPECT_EQ(bonePreset["kinvis"]["transfer_function"]["name"], "Bone");
  EXPECT_EQ(bonePreset["kinvis"]["transfer_function"]["opacity"][0],
            nlohmann::json::array({300.0, 0.0}));
}

// The frame size in the panel (or a script, or a preset) is the window's: setting it resizes the
// window, and the picture follows.
TEST(View, SettingTheFrameSizeResizesTheWindow) {
  ScratchDir dir(scratchName("view"));
  const auto result = view(dir,
                           "set output.width 800\n"
                           "set output.height 450\n"
                           "wait 3\n"
                           "screenshot shot.png\n"
                           "report report.json\n"
                           "quit\n");
  ASSERT_EQ(result.exitCode, 0) << result.output;
  const Image shot = readPng(dir.file("shot.png"));
  EXPECT_EQ(shot.width, 800);
  EXPECT_EQ(shot.height, 450);
  EXPECT_EQ(readJson(dir.file("report.json"))["window"], nlohmann::json::array({800, 450}));
  EXPECT_GT(coveredShare(shot), 0.1);
}

TEST(View, ScriptMistakesAndExistingFilesAreOneLine) {
  ScratchDir dir(scratchName("view"));
  auto result = view(dir, "wait 1\nspin 30\n");
  EXPECT_EQ(result.exitCode, 3) << result.output;
  EXPECT_NE(result.output.find("script.txt:2: unknown action 'spin'"), std::string::npos)
      << result.output;

  testing::writeFile(dir.file("taken.png"), "a user's file");
  result = view(dir, "screenshot taken.png\nquit\n");
  EXPECT_EQ(result.exitCode, 4) << result.output;
  EXPECT_NE(result.output.find("the screenshot already exists"), std::string::npos)
      << result.output;
  EXPECT_EQ(testing::readFile(dir.file("taken.png")), "a user's file");

  result = view(dir, "set flock.k 7\n");
  EXPECT_EQ(result.exitCode, 2) << result.output;
  EXPECT_NE(result.output.find("flock.k"), std::string::npos) << result.output;
}

}  // namespace
}  // namespace kinvis
