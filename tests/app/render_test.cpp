// `kinvis render` end to end through the real binary: headless EGL on llvmpipe, frames and
// movies, reproducibility from --seed and from the preset file written beside the output, and
// the one-line contract for bad input.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <optional>

#include <filesystem>
#include <ostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "base/error.h"
#include "formats/png_image.h"
#include "tests/support/child_process.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

namespace fs = std::filesystem;
using testing::kinvisExecutable;
using testing::runCommand;
using testing::ScratchDir;
using testing::scratchName;
using testing::shellQuote;

// A small, quick render: 96x64, 400 particles, little warm-up.
std::string render(const std::string& arguments) {
  return kinvisExecutable() + " render --plain --size 96x64 --particles 400 --output-warmup 0.2 " +
         arguments + " 2>&1";
}

std::vector<std::string> framesIn(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) names.push_back(entry.path().filename());
  std::sort(names.begin(), names.end());
  return names;
}

TEST(Render, DefaultDatasetToAFolderOfFramesWithItsPreset) {
  ScratchDir dir(scratchName("render"));
  const auto result = runCommand(render("--frames 3 -o " + shellQuote(dir.file("frames"))));
  ASSERT_EQ(result.exitCode, 0) << result.output;
  EXPECT_EQ(framesIn(dir.file("frames")),
            (std::vector<std::string>{"frame_00000.png", "frame_00001.png", "frame_00002.png"}));
  const Image frame = readPng(dir.file("frames/frame_00002.png"));
  EXPECT_EQ(frame.width, 96);
  EXPECT_EQ(frame.height, 64);
  EXPECT_TRUE(fs::exists(dir.file("frames.preset.json")));
  // Not a blank image: the ball and its particles cover part of the frame.
  std::size_t differing = 0;
  for (std::size_t i = 0; i < frame.rgba.size(); i += 4)
    if (frame.rgba[i] != frame.rgba[0] || frame.rgba[i + 1] != frame.rgba[1]) ++differing;
  EXPECT_GT(differing, frame.rgba.size() / 4 / 10);
}

// Issue 12: views along the axes by name, recorded in the preset as the angles they stand for.
TEST(Render, NamedViewsAreTheirAnglesAndTheUpAxisIsASetting) {
  ScratchDir dir(scratchName("render"));
  const auto result = runCommand(
      render("--frames 1 --camera top --camera-up +z -o " + shellQuote(dir.file("top.png"))));
  ASSERT_EQ(result.exitCode, 0) << result.output;
  const nlohmann::json preset =
      nlohmann::json::parse(testing::readFile(dir.file("top.preset.json")));
  EXPECT_EQ(preset["camera"]["azimuth"], 0.0) << preset.dump();
  EXPECT_EQ(preset["camera"]["elevation"], 89.0) << preset.dump();
  EXPECT_EQ(preset["camera"]["up"], "+z") << preset.dump();
}

TEST(Render, TheSameSeedGivesTheSameFramesAndThePresetReproducesThem) {
  ScratchDir dir(scratchName("render"));
  const std::string common = "--frames 2 --preset flock --particles-shape comets ";
  ASSERT_EQ(runCommand(render(common + "--seed 5 -o " + shellQuote(dir.file("a")))).exitCode, 0);
  ASSERT_EQ(runCommand(render(common + "--seed 5 -o " + shellQuote(dir.file("b")))).exitCode, 0);
  ASSERT_EQ(runCommand(render(common + "--seed 6 -o " + shellQuote(dir.file("c")))).exitCode, 0);
  // The written preset alone (no other flags) reproduces run a.
  const auto again = runCommand(kinvisExecutable() + " render --plain --preset " +
                                shellQuote(dir.file("a.preset.json")) + " -o " +
                                shellQuote(dir.file("d")) + " 2>&1");
  ASSERT_EQ(again.exitCode, 0) << again.output;
  const std::string a = testing::readFile(dir.file("a/frame_00001.png"));
  EXPECT_EQ(a, testing::readFile(dir.file("b/frame_00001.png")));
  EXPECT_NE(a, testing::readFile(dir.file("c/frame_00001.png")));
  EXPECT_EQ(a, testing::readFile(dir.file("d/frame_00001.png")));
}

// Issue 16: a mesh's frames with the next step running while one is drawn equal those of a
// render that steps only after drawing, byte for byte (comets: their tails are copied too).
TEST(Render, OverlappingTheStepWithTheDrawGivesTheSameFrames) {
  ScratchDir dir(scratchName("render"));
  const std::string common = "--frames 4 --preset flock --particles-shape comets --seed 2 ";
  ASSERT_EQ(runCommand(render(common + "-o " + shellQuote(dir.file("a")))).exitCode, 0);
  ASSERT_EQ(runCommand(render(common + "--no-overlap -o " + shellQuote(dir.file("b")))).exitCode,
            0);
  for (int frame = 0; frame < 4; ++frame) {
    const std::string name = "/frame_0000" + std::to_string(frame) + ".png";
    EXPECT_EQ(testing::readFile(dir.file("a") + name), testing::readFile(dir.file("b") + name))
        << name;
  }
}

// Issue 15: --camera-path moves the camera along its keyframes (here a zoom to a tenth of the
// framed distance), the preset written beside the output records the path, so the preset alone
// renders the same frames, and a bad path file is one line naming it.
TEST(Render, ACameraPathMovesTheCameraAndThePresetRecordsIt) {
  ScratchDir dir(scratchName("render"));
  const std::string path = dir.file("path.json");
  testing::writeFile(path, R"({"interpolation": "linear", "keyframes": [
      {"frame": 0}, {"frame": 2, "distance": 0.4, "target": [0, 0, 0]}]})");
  const std::string common = "--frames 3 --seed 3 ";
  const auto moved = runCommand(
      render(common + "--camera-path " + shellQuote(path) + " -o " + shellQuote(dir.file("a"))));
  ASSERT_EQ(moved.exitCode, 0) << moved.output;
  ASSERT_EQ(runCommand(render(common + "-o " + shellQuote(dir.file("b")))).exitCode, 0);
  const std::string zoomed = testing::readFile(dir.file("a/frame_00002.png"));
  EXPECT_NE(zoomed, testing::readFile(dir.file("b/frame_00002.png")));
  const nlohmann::json preset = nlohmann::json::parse(testing::readFile(dir.file("a.preset.json")));
  ASSERT_TRUE(preset["kinvis"].contains("camera_path")) << preset.dump();
  EXPECT_EQ(preset["kinvis"]["camera_path"]["keyframes"].size(), 2u);
  // (Quiet: under LeakSanitizer this run's exit check crashed in the sanitizer's own thread
  // tracer when it printed its progress, from this test only; see the session note.)
  const auto again = runCommand(kinvisExecutable() + " render -q --preset " +
                                shellQuote(dir.file("a.preset.json")) + " -o " +
                                shellQuote(dir.file("c")) + " 2>&1");
  ASSERT_EQ(again.exitCode, 0) << again.output;
  EXPECT_EQ(zoomed, testing::readFile(dir.file("c/frame_00002.png")));

  testing::writeFile(path, R"({"keyframes": [{"frame": 3}, {"frame": 1}]})");
  const auto bad = runCommand(
      render(common + "--camera-path " + shellQuote(path) + " -o " + shellQuote(dir.file("d"))));
  EXPECT_NE(bad.exitCode, 0);
  EXPECT_NE(bad.output.find(path), std::string::npos) << bad.output;
  EXPECT_NE(bad.output.find("frames must increase"), std::string::npos) << bad.output;
  EXPECT_FALSE(fs::exists(dir.file("d")));
}

// Issue 12: "--preset a.preset.json reproduces a's run exactly", the input included.
TEST(Render, TheWrittenPresetRecordsItsInputAndWarnsWhenItChanged) {
  const std::string cow = testing::cgalDataFile("meshes/cow.off");
  if (cow.empty()) GTEST_SKIP() << "CGAL sample data not installed";
  ScratchDir dir(scratchName("render"));
  const std::string mesh = dir.file("cow.off");
  testing::writeFile(mesh, testing::readFile(cow));
  ASSERT_EQ(
      runCommand(render(shellQuote(mesh) + " --frames 2 -o " + shellQuote(dir.file("a")))).exitCode,
      0);
  const auto again = runCommand(kinvisExecutable() + " render --plain --preset " +
                                shellQuote(dir.file("a.preset.json")) + " -o " +
                                shellQuote(dir.file("b")) + " 2>&1");
  ASSERT_EQ(again.exitCode, 0) << again.output;
  EXPECT_EQ(again.output.find("warning"), std::string::npos) << again.output;
  EXPECT_EQ(testing::readFile(dir.file("a/frame_00001.png")),
            testing::readFile(dir.file("b/frame_00001.png")));

  testing::writeFile(mesh, testing::readFile(cow) + "\n");
  const auto changed = runCommand(kinvisExecutable() + " render --plain --preset " +
                                  shellQuote(dir.file("a.preset.json")) + " -o " +
                                  shellQuote(dir.file("c")) + " 2>&1");
  ASSERT_EQ(changed.exitCode, 0) << changed.output;
  EXPECT_NE(changed.output.find("warning: " + mesh + " changed since"), std::string::npos)
      << changed.output;

  fs::remove(mesh);
  const auto gone = runCommand(kinvisExecutable() + " render --plain --preset " +
                               shellQuote(dir.file("a.preset.json")) + " -o " +
                               shellQuote(dir.file("d")) + " 2>&1");
  EXPECT_EQ(gone.exitCode, 3) << gone.output;
  EXPECT_NE(gone.output.find("the input this preset was rendered from is gone"), std::string::npos)
      << gone.output;
  EXPECT_FALSE(fs::exists(dir.file("d")));
}

TEST(Render, MovieWithAnOddSizeHasEveryFrame) {
  ScratchDir dir(scratchName("render"));
  const std::string movie = dir.file("ball.mp4");
  const auto result = runCommand(kinvisExecutable() +
                                 " render --plain --size 161x121 --particles 300 --frames 12 "
                                 "--turntable -o " +
                                 shellQuote(movie) + " 2>&1");
  ASSERT_EQ(result.exitCode, 0) << result.output;
  const auto probe = runCommand(
      "ffprobe -v error -count_frames -select_streams v:0 -show_entries "
      "stream=nb_read_frames,width,height -of csv=p=0 " +
      shellQuote(movie));
  ASSERT_EQ(probe.exitCode, 0) << probe.output;
  EXPECT_EQ(probe.output, "162,122,12\n");
  EXPECT_TRUE(fs::exists(dir.file("ball.preset.json")));
}

TEST(Render, RealMeshFromCgal) {
  const std::string bunny = testing::cgalDataFile("meshes/bunny00.off");
  if (bunny.empty()) GTEST_SKIP() << "CGAL sample data not installed";
  ScratchDir dir(scratchName("render"));
  const auto result =
      runCommand(render(shellQuote(bunny) + " --frames 2 -o " + shellQuote(dir.file("bunny"))));
  ASSERT_EQ(result.exitCode, 0) << result.output;
  EXPECT_EQ(framesIn(dir.file("bunny")).size(), 2u);
}

TEST(Render, CtrlCStopsCleanlyAndLeavesNoOutput) {
  ScratchDir dir(scratchName("render"));
  const std::string movie = dir.file("long.mp4");
  testing::ChildProcess child({kinvisExecutable(), "render", "--plain", "--size", "96x64",
                               "--particles", "300", "--frames", "100000", "-o", movie});
  // Wait for the first progress line, so the render loop is running.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  std::optional<std::string> line;
  while ((line = child.readLine(deadline)) && line->find("render:") == std::string::npos) {
  }
  ASSERT_TRUE(line) << "no progress line";
  child.sendSignal(SIGINT);
  const testing::ChildExit exit = child.wait();
  EXPECT_EQ(exit.signal, 0);
  EXPECT_EQ(exit.exitCode, 130);
  // Neither the movie, its temporary, nor the preset file is left behind.
  EXPECT_TRUE(fs::is_empty(dir.path())) << fs::directory_iterator(dir.path())->path();
}

struct BadRender {
  const char* name;
  const char* setup;      // shell commands run in the scratch folder first
  const char* arguments;  // after `kinvis render`, in the scratch folder
  ExitCode code;
  const char* message;
};
std::ostream& operator<<(std::ostream& out, const BadRender& c) {
  return out << c.name;
}
class BadRenders : public ::testing::TestWithParam<BadRender> {};

TEST_P(BadRenders, OneLineAndTheExitCode) {
  const BadRender& c = GetParam();
  ScratchDir dir(scratchName("render"));
  const std::string cd = "cd " + shellQuote(dir.path().string()) + " && ";
  if (*c.setup) {
    ASSERT_EQ(runCommand(cd + c.setup).exitCode, 0);
  }
  const auto result = runCommand(cd + render(std::string("--frames 1 ") + c.arguments));
  EXPECT_EQ(result.exitCode, static_cast<int>(c.code)) << result.output;
  const auto lines = testing::kinvisMessageLines(result.output);
  ASSERT_EQ(lines.size(), 1u) << result.output;
  EXPECT_NE(lines[0].find(c.message), std::string::npos) << lines[0];
}

const BadRender kBadRenders[] = {
    {"MissingMesh", "", "nope.off -o out", ExitCode::kBadInput, "nope.off"},
    {"EmptyMesh", ": > empty.obj", "empty.obj -o out", ExitCode::kBadInput, "empty.obj"},
    {"NanVertex", "printf 'OFF\\n3 1 0\\n0 0 0\\nnan 0 0\\n0 1 0\\n3 0 1 2\\n' > nan.off",
     "nan.off -o out", ExitCode::kBadInput, "nan.off"},
    {"DegenerateMesh", "printf 'v 0 0 0\\nv 1 0 0\\nv 2 0 0\\nf 1 2 3\\n' > line.obj",
     "line.obj -o out", ExitCode::kBadInput, "line.obj: the mesh has no usable triangle"},
    {"UnknownPreset", "", "--preset glitter -o out", ExitCode::kUsage, "glitter"},
    // Issue 12: CLI11's errors as one line with the nearest option; volumes and missing files.
    {"MisspelledOption", "", "--partcles 100 -o out", ExitCode::kUsage,
     "not expected: --partcles (did you mean --particles?)"},
    {"NoOutput", "", "", ExitCode::kUsage, "--output is required"},
    {"VolumeGivenToRender",
     "printf 'NRRD0004\\ntype: uint8\\ndimension: 3\\nsizes: 4 4 4\\nencoding: raw\\n\\n' > "
     "ct.nrrd "
     "&& head -c 64 /dev/zero >> ct.nrrd",
     "ct.nrrd -o out", ExitCode::kBadInput,
     "preprocess it into a store first, e.g. kinvis preprocess ct.nrrd -o ct.kvs"},
    {"MissingStore", "", "nothere.kvs -o out", ExitCode::kBadInput, "nothere.kvs: no such file"},
    {"BadPresetFile", "echo '{\"flock\": {\"kk\": 1}}' > p.json", "--preset p.json -o out",
     ExitCode::kUsage, "flock.kk"},
    {"OutOfRange", "", "--density-min-age 0.01 -o out", ExitCode::kUsage, "density.min_age"},
    {"BadSize", "", "--size 12by9 -o out", ExitCode::kUsage, "--size"},
    {"BadCamera", "", "--camera 10,20,1,4 -o out", ExitCode::kUsage, "--camera"},
    {"AbsurdSize", "", "--size 16384x16384 --particles 50000000 --particles-shape trails -o out",
     ExitCode::kResources, "memory"},
    {"NanSetting", "", "--curvature-s nan -o out", ExitCode::kUsage, "curvature.s"},
    {"ExistingOutput", "mkdir out && touch out/frame_00000.png", "-o out", ExitCode::kOutput,
     "out"},
    // A folder that cannot be made: its parent is a file (chmod does not stop root).
    {"UnwritableOutput", "touch afile", "-o afile/movie.mp4", ExitCode::kOutput, "afile"},
};
INSTANTIATE_TEST_SUITE_P(Cases, BadRenders, ::testing::ValuesIn(kBadRenders),
                         testing::NameOfCase());

TEST(Commands, AnUnknownSubcommandIsOneLineWithTheNearestAndTheList) {
  const auto result = runCommand(kinvisExecutable() + " rendr -o x 2>&1");
  EXPECT_EQ(result.exitCode, static_cast<int>(ExitCode::kUsage)) << result.output;
  const auto lines = testing::kinvisMessageLines(result.output);
  ASSERT_EQ(lines.size(), 1u) << result.output;
  EXPECT_NE(lines[0].find("'rendr' is not a subcommand (did you mean render?"), std::string::npos)
      << lines[0];
  EXPECT_NE(lines[0].find("preprocess, info, generate, render, bench"), std::string::npos)
      << lines[0];
  EXPECT_EQ(result.output.find('\n'), result.output.size() - 1) << "more than one line";
}

}  // namespace
}  // namespace kinvis
