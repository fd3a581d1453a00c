// `kinvis render STORE` end to end through the real binary (issue 4): CGAL's skull_2.9.inr
// through preprocess and render, to a movie and to frames that match golden images (the
// isosurface and the volume-rendered context); a store with a flipped byte in one brick
// renders to the end with that brick reported once; the --stats lines; bad stores.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "base/error.h"
#include "formats/png_image.h"
#include "formats/store.h"
#include "tests/support/golden.h"
#include "tests/support/store_damage.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

namespace fs = std::filesystem;
using testing::kinvisExecutable;
using testing::runCommand;
using testing::ScratchDir;
using testing::scratchName;
using testing::shellQuote;

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

std::vector<nlohmann::json> jsonLines(const std::string& path) {
  std::vector<nlohmann::json> lines;
  std::istringstream in(testing::readFile(path));
  for (std::string line; std::getline(in, line);) lines.push_back(nlohmann::json::parse(line));
  return lines;
}

// The skull as its file name says: the isosurface at 2.9, made opaque by a transfer function
// that peaks there.
std::string preprocessSkull(const ScratchDir& dir) {
  const std::string image = testing::cgalDataFile("images/skull_2.9.inr");
  if (image.empty()) return {};
  const std::string tf = dir.file("skull.tf");
  std::ofstream(tf) << "# opaque around the skull's isosurface 2.9\n2.0 0\n2.9 1\n4.0 0\n";
  const std::string store = dir.file("skull.kvs");
  const auto result = runCommand(kinvisExecutable() + " preprocess " + shellQuote(image) + " -o " +
                                 shellQuote(store) + " --tf " + shellQuote(tf) + " -q 2>&1");
  EXPECT_EQ(result.exitCode, 0) << result.output;
  return store;
}

std::string renderStore(const std::string& store, const std::string& arguments) {
  return kinvisExecutable() + " render " + shellQuote(store) +
         " --plain --size 160x120 --particles 3000 --frames 6 --output-warmup 0.5 --camera 0,10 "
         "--reproducible " +
         arguments + " 2>&1";
}

TEST(VolumeRender, CgalSkullGoesThroughPreprocessAndRenderToAMovieAndGoldenFrames) {
  ScratchDir dir(scratchName("volume-render"));
  const std::string store = preprocessSkull(dir);
  if (store.empty()) GTEST_SKIP() << "CGAL sample data not installed (libcgal-demo)";
  const std::string isosurface =
      "--context-mode isosurface --context-iso-auto off --context-iso-value 2.9 ";

  const auto movie =
      runCommand(renderStore(store, isosurface + "-o " + shellQuote(dir.file("skull.mp4"))));
  ASSERT_EQ(movie.exitCode, 0) << movie.output;
  EXPECT_GT(fs::file_size(dir.file("skull.mp4")), 1000u);

  const auto frames =
      runCommand(renderStore(store, isosurface + "--stats " + shellQuote(dir.file("stats.jsonl")) +
                                        " -o " + shellQuote(dir.file("iso"))));
  ASSERT_EQ(frames.exitCode, 0) << frames.output;
  EXPECT_NE(frames.output.find("isosurface 2.9 of level 0"), std::string::npos) << frames.output;
  EXPECT_TRUE(
      testing::matchesGolden(readPng(dir.file("iso/frame_00005.png")), "skull-isosurface",
                             {.channel = 24, .fractionMatching = 0.98, .meanAbsolute = 2.0}));
  // Every particle sampled the fine level in every frame, few strayed into transparent places
  // (they are reborn), and after the first frame (which counts the start-up loads) the cache
  // served every lookup.
  const std::vector<nlohmann::json> stats = jsonLines(dir.file("stats.jsonl"));
  ASSERT_EQ(stats.size(), 6u);
  for (std::size_t frame = 0; frame < stats.size(); ++frame) {
    const nlohmann::json& line = stats[frame];
    EXPECT_EQ(line["frame"], frame);
    EXPECT_EQ(line["fine_samples"], 3000) << line.dump();
    EXPECT_LT(line["lost_particles"].get<int>(), 60) << line.dump();
    EXPECT_EQ(line["failed_bricks"], 0) << line.dump();
    // What the view sees, per level: the skull fills the frame, so most of the particles, all
    // at the level the view wants (level 0 fits the budget); every particle sampled a level.
    const auto sum = [](const nlohmann::json& counts) {
      std::int64_t total = 0;
      for (const auto& count : counts) total += count.get<std::int64_t>();
      return total;
    };
    EXPECT_EQ(sum(line["level_samples"]), 3000) << line.dump();
    const auto visible = line["visible_particles"].get<std::int64_t>();
    EXPECT_GT(visible, 1500) << line.dump();
    EXPECT_LE(visible, 3000) << line.dump();
    EXPECT_EQ(sum(line["visible_level_samples"]), visible) << line.dump();
    EXPECT_EQ(line["visible_level_samples"][0], visible) << line.dump();
    EXPECT_EQ(line["visible_wanted_samples"], visible) << line.dump();
    EXPECT_LE(line["lost_births"].get<int>(), 2) << line.dump();  // of 3000: rebirth finds places
    if (frame > 0) {
      EXPECT_EQ(line["hit_rate"], 1.0) << line.dump();
    }
  }

  const auto volume =
      runCommand(renderStore(store, "--context-mode volume -o " + shellQuote(dir.file("dvr"))));
  ASSERT_EQ(volume.exitCode, 0) << volume.output;
  EXPECT_TRUE(
      testing::matchesGolden(readPng(dir.file("dvr/frame_00005.png")), "skull-volume",
                             {.channel = 24, .fractionMatching = 0.98, .meanAbsolute = 2.0}));
}

// Issue 12: render --tf sees the store through another transfer function, says what the store
// did not keep, records the function in the preset, and --preset alone renders it again.
TEST(VolumeRender, ATransferFunctionGivenToRenderIsUsedRecordedAndReproduced) {
  ScratchDir dir(scratchName("volume-render"));
  const std::string store = preprocessSkull(dir);
  if (store.empty()) GTEST_SKIP() << "CGAL sample data not installed (libcgal-demo)";
  const std::string tf = dir.file("outer.tf");
  // Lower values than the store's (2.0 .. 4.0): an offset surface outside the skull, partly in
  // bricks the store did not keep.
  std::ofstream(tf) << "0.5 0\n1.2 1\n1.9 0\n";
  const auto first =
      runCommand(renderStore(store, "--context-mode isosurface --tf " + shellQuote(tf) + " -o " +
                                        shellQuote(dir.file("a"))));
  ASSERT_EQ(first.exitCode, 0) << first.output;
  EXPECT_NE(first.output.find("that its own made transparent, so they were not stored"),
            std::string::npos)
      << first.output;
  const nlohmann::json preset = nlohmann::json::parse(testing::readFile(dir.file("a.preset.json")));
  ASSERT_TRUE(preset["kinvis"].contains("transfer_function")) << preset.dump();
  EXPECT_EQ(preset["kinvis"]["transfer_function"]["opacity"].size(), 3u);
  // The isosurface at the median birth value lies inside the new function's opaque range.
  const auto iso = first.output.find("isosurface ");
  ASSERT_NE(iso, std::string::npos);
  const double value = std::stod(first.output.substr(iso + 11));
  EXPECT_GT(value, 0.5);
  EXPECT_LT(value, 1.9);

  const auto again =
      runCommand(kinvisExecutable() + " render --preset " + shellQuote(dir.file("a.preset.json")) +
                 " --reproducible -o " + shellQuote(dir.file("b")) + " 2>&1");
  ASSERT_EQ(again.exitCode, 0) << again.output;
  EXPECT_EQ(testing::readFile(dir.file("a/frame_00005.png")),
            testing::readFile(dir.file("b/frame_00005.png")));

  const auto mesh = runCommand(kinvisExecutable() + " render --tf " + shellQuote(tf) + " -o " +
                               shellQuote(dir.file("m.png")) + " 2>&1");
  EXPECT_EQ(mesh.exitCode, static_cast<int>(ExitCode::kUsage)) << mesh.output;
  EXPECT_NE(mesh.output.find("--tf: only a store has a scalar to map"), std::string::npos)
      << mesh.output;
}

// Issue 16: the next frame's step runs while a frame is drawn and written, the renderer drawing
// a snapshot of the particles; every frame is the same, byte for byte, as a render that steps
// only after drawing (with the volume rendered context and trails, whose tails are copied too).
TEST(VolumeRender, OverlappingTheStepWithTheDrawGivesTheSameFrames) {
  ScratchDir dir(scratchName("overlap"));
  const std::string store = preprocessSkull(dir);
  if (store.empty()) GTEST_SKIP() << "CGAL sample data not installed (libcgal-demo)";
  const std::string look = "--context-mode volume --particles-shape trails --output-tail-frames 4";
  const auto overlapped = runCommand(renderStore(store, look + " -o " + shellQuote(dir.file("a"))));
  ASSERT_EQ(overlapped.exitCode, 0) << overlapped.output;
  const auto serial =
      runCommand(renderStore(store, look + " --no-overlap -o " + shellQuote(dir.file("b"))));
  ASSERT_EQ(serial.exitCode, 0) << serial.output;
  int frames = 0;
  for (const auto& entry : fs::directory_iterator(dir.file("a"))) {
    const std::string name = entry.path().filename().string();
    EXPECT_EQ(testing::readFile(entry.path().string()), testing::readFile(dir.file("b/" + name)))
        << name;
    ++frames;
  }
  EXPECT_EQ(frames, 6);
}

// Issue 15, the context follows the view: close to a generated torus's surface, with a context
// budget (16 MiB, all the context holds counted) that holds level 1 whole but not level 0, the
// middle of the picture shows what level 0 would (a window of level 0 around where the view
// looks, and of level 1 with volume rendering, whose texels and shading normals leave level 2
// whole): within a few levels
// of a render with room for level 0 whole, where level 1 whole is several times further off.
// Both modes; the particles are too small to show.
TEST(VolumeRender, TheContextShowsLevelZeroWhereTheViewLooksWithinItsBudget) {
  ScratchDir dir(scratchName("context-windows"));
  const std::string store = dir.file("torus.kvs");
  const auto made = runCommand(kinvisExecutable() +
                               " preprocess --generate torus --dims 160 160 128 --type f32 -o " +
                               shellQuote(store) + " -q 2>&1");
  ASSERT_EQ(made.exitCode, 0) << made.output;
  // The outer equator, from 80 units off.
  const std::string view =
      " --frames 1 --size 160x120 --particles 2000 --particles-pixel-size 0.01 --reproducible "
      "--camera-target 79.5,26,63.5 --camera-distance 80 --camera-azimuth 10 --camera-elevation "
      "15 ";
  // Mean difference over the middle fifth of the picture, each way.
  auto middleDifference = [](const Image& a, const Image& b) {
    double sum = 0;
    int n = 0;
    for (int y = a.height * 2 / 5; y < a.height * 3 / 5; ++y)
      for (int x = a.width * 2 / 5; x < a.width * 3 / 5; ++x, ++n)
        for (int c = 0; c < 3; ++c) sum += std::abs(a.pixel(x, y)[c] - b.pixel(x, y)[c]);
    return sum / (3.0 * n);
  };
  for (const char* mode : {"volume", "isosurface"}) {
    SCOPED_TRACE(mode);
    auto render = [&](const std::string& name, const std::string& options) {
      const std::string png = dir.file(std::string(mode) + "-" + name + ".png");
      const auto result =
          runCommand(kinvisExecutable() + " render " + shellQuote(store) + " -o " +
                     shellQuote(png) + view + "--context-mode " + mode + " " + options + " 2>&1");
      EXPECT_EQ(result.exitCode, 0) << result.output;
      return std::pair{readPng(png), result.output};
    };
    const auto [fine, fineText] = render("fine", "--context-budget 128");
    const auto [windows, windowsText] = render("windows", "--context-budget 16");
    const auto [coarse, coarseText] = render("coarse", "--context-budget 16 --lod-pixel-error 0");
    EXPECT_NE(fineText.find("of level 0"), std::string::npos) << fineText;
    EXPECT_EQ(fineText.find("windows of"), std::string::npos) << fineText;
    EXPECT_NE(windowsText.find(", windows of level 0"), std::string::npos) << windowsText;
    EXPECT_NE(coarseText.find("of level 1"), std::string::npos) << coarseText;
    const double windowed = middleDifference(windows, fine), alone = middleDifference(coarse, fine);
    EXPECT_LT(windowed, 4) << "level 1 alone: " << alone;
    EXPECT_GT(alone, 3 * windowed) << "windows: " << windowed;
  }
}

TEST(VolumeRender, AFlippedByteInOneBrickIsReportedOnceAndTheRenderCompletes) {
  ScratchDir dir(scratchName("volume-render"));
  const std::string store = preprocessSkull(dir);
  if (store.empty()) GTEST_SKIP() << "CGAL sample data not installed (libcgal-demo)";
  // The most opaque brick of the fine level, where particles surely go.
  store::BrickRecord victim;
  Index3 brick;
  int brickSize = 0;
  {
    const auto reader = store::StoreReader::open(store);
    const auto records = reader->readIndex(0, 0, reader->indexRows(0));
    ASSERT_FALSE(records.empty());
    victim = *std::max_element(records.begin(), records.end(), [](const auto& a, const auto& b) {
      return a.opacityMax < b.opacityMax;
    });
    brick = store::brickFromKey(victim.key, reader->metadata().levels[0].bricks);
    brickSize = reader->metadata().brickSize;
  }
  const testing::ChunkPlace place =
      testing::chunkPlace(store, 0, store::Field::kScalar, brick, brickSize);
  ASSERT_NE(place.address, HADDR_UNDEF);
  testing::flipByte(store, place.address + place.size / 2);

  const auto result =
      runCommand(renderStore(store, "--stats " + shellQuote(dir.file("stats.jsonl")) + " -o " +
                                        shellQuote(dir.file("frames"))));
  ASSERT_EQ(result.exitCode, 0) << result.output;
  const std::string report = "level 0 brick (" + std::to_string(brick.x) + ", " +
                             std::to_string(brick.y) + ", " + std::to_string(brick.z) +
                             "): checksum mismatch";
  EXPECT_EQ(count(result.output, report), 1u) << result.output;
  EXPECT_EQ(count(result.output, "checksum mismatch"), 1u) << result.output;
  EXPECT_TRUE(fs::exists(dir.file("frames/frame_00005.png")));
  std::uint64_t failed = 0, coarser = 0;
  for (const nlohmann::json& line : jsonLines(dir.file("stats.jsonl"))) {
    failed += line["failed_bricks"].get<std::uint64_t>();
    coarser += line["coarser_samples"].get<std::uint64_t>();
  }
  EXPECT_EQ(failed, 1u);
  EXPECT_GT(coarser, 0u) << "particles in the bad brick fall back to the coarser level";
  EXPECT_EQ(jsonLines(dir.file("stats.jsonl")).back()["failed_bricks_total"], 1);
  EXPECT_NE(result.output.find("warning: 1 damaged brick of " + store + " was skipped"),
            std::string::npos)
      << result.output;
  // Issue 13: -q hid the report; the summary warning stays.
  const auto quiet = runCommand(renderStore(store, "-q -o " + shellQuote(dir.file("quiet"))));
  ASSERT_EQ(quiet.exitCode, 0) << quiet.output;
  EXPECT_NE(quiet.output.find("warning: 1 damaged brick of " + store + " was skipped"),
            std::string::npos)
      << quiet.output;
}

TEST(VolumeRender, ABrokenStoreIsOneLineAndExitCodeThree) {
  ScratchDir dir(scratchName("volume-render"));
  // HDF5's signature and nothing after it.
  const std::string path = dir.file("truncated.kvs");
  std::ofstream(path, std::ios::binary)
      << std::string("\x89HDF\r\n\x1a\n", 8) << std::string(40, '\0');
  const auto result = runCommand(kinvisExecutable() + " render " + shellQuote(path) + " -o " +
                                 shellQuote(dir.file("out")) + " --plain 2>&1");
  EXPECT_EQ(result.exitCode, 3) << result.output;
  EXPECT_EQ(count(result.output, "\n"), 1u) << result.output;
  EXPECT_NE(result.output.find("truncated.kvs"), std::string::npos) << result.output;

  const auto stats =
      runCommand(kinvisExecutable() + " render --stats " + shellQuote(dir.file("s")) + " -o " +
                 shellQuote(dir.file("out2")) + " --plain 2>&1");
  EXPECT_EQ(stats.exitCode, 2) << stats.output;
}

}  // namespace
}  // namespace kinvis

namespace kinvis {
namespace {

// A procedural torus of 48×40×32 u8 voxels bricked into `store` as it is computed (no raw file
// is written).
void generateSmallTorus(const std::string& store) {
  const auto made = testing::runCommand(
      testing::kinvisExecutable() + " preprocess --generate torus --dims 48 40 32 --type u8 -o " +
      testing::shellQuote(store) + " -q 2>&1");
  ASSERT_EQ(made.exitCode, 0) << made.output;
}

TEST(VolumeBench, AGeneratedStoreIsBenchmarkedWithItsFiguresInOneJsonObject) {
  testing::ScratchDir dir(testing::scratchName("volume-bench"));
  const std::string store = dir.file("torus.kvs");
  ASSERT_NO_FATAL_FAILURE(generateSmallTorus(store));
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1)
      << "only the store";
  {
    const auto reader = store::StoreReader::open(store);
    const Index3 dims = reader->metadata().levels[0].dims;
    EXPECT_EQ(dims, (Index3{48, 40, 32}));
  }
  const auto result =
      testing::runCommand(testing::kinvisExecutable() + " bench " + testing::shellQuote(store) +
                          " --particles 500 --frames 4 --warmup-frames 2 "
                          "--size 64x48 --cache-budget 64M --json -q");
  ASSERT_EQ(result.exitCode, 0) << result.output;
  const nlohmann::json figures = nlohmann::json::parse(result.output);
  EXPECT_EQ(figures["particles"], 500);
  EXPECT_EQ(figures["frames"], 4);
  EXPECT_EQ(figures["dims"], nlohmann::json::array({48, 40, 32}));
  EXPECT_EQ(figures["raw_bytes"], 48.0 * 40 * 32);
  EXPECT_EQ(figures["cache_budget_bytes"], 64u << 20);
  EXPECT_GT(figures["frame_ms_median"].get<double>(), 0);
  EXPECT_LE(figures["frame_ms_p10"].get<double>(), figures["frame_ms_p90"].get<double>());
  EXPECT_GE(figures["hit_rate"].get<double>(), 0.99) << "a tiny store is resident after warm-up";
  EXPECT_LE(figures["peak_resident_bytes"].get<double>(),
            figures["cache_budget_bytes"].get<double>());
  EXPECT_GT(figures["peak_rss_bytes"].get<double>(), figures["peak_resident_bytes"].get<double>());

  const auto missing = testing::runCommand(testing::kinvisExecutable() + " bench " +
                                           testing::shellQuote(dir.file("none.kvs")) + " -q 2>&1");
  EXPECT_EQ(missing.exitCode, 3) << missing.output;
  const auto noInput = testing::runCommand(testing::kinvisExecutable() + " preprocess -o " +
                                           testing::shellQuote(dir.file("x.kvs")) + " 2>&1");
  EXPECT_EQ(noInput.exitCode, 2) << noInput.output;
}

// `kinvis bench STORE` on a tiny frame, its --json result: `particles` and 6 measured frames
// after 3, then `flags`.
nlohmann::json benchSmall(const std::string& store, int particles, const std::string& flags) {
  const auto result = testing::runCommand(
      testing::kinvisExecutable() + " bench " + testing::shellQuote(store) + " --particles " +
      std::to_string(particles) + " --frames 6 --warmup-frames 3 --size 64x48 --json -q" + flags);
  EXPECT_EQ(result.exitCode, 0) << result.output;
  return nlohmann::json::parse(result.output);
}

// The per-frame counts two runs of benchSmall must share, and that there is something to compare.
void expectTheSameFrames(const nlohmann::json& a, const nlohmann::json& b) {
  for (const char* key : {"births", "births_in_view", "off_view_deaths", "visible_particles"}) {
    EXPECT_EQ(a["per_frame"][key], b["per_frame"][key]) << key;
    EXPECT_EQ(a["per_frame"][key].size(), 6u) << key;
  }
  double births = 0;
  for (double n : a["per_frame"]["births"]) births += n;
  EXPECT_GT(births, 0) << "frames where nothing happens would compare nothing";
}

// Issue 16: with --overlap the next frame's step runs while a frame is drawn, from a snapshot
// of the particles, so the frames measured are the ones stepping and drawing in turn measure:
// the same births, deaths and particles in view, frame by frame (a tiny store is resident from
// the start, so the runs do not depend on when bricks arrive). A frame then counts its wall
// time, so the step and the draw may each take as long as the frame.
TEST(VolumeBench, OverlapMeasuresTheFramesSteppingAndDrawingInTurnMeasure) {
  testing::ScratchDir dir(testing::scratchName("volume-bench"));
  const std::string store = dir.file("torus.kvs");
  ASSERT_NO_FATAL_FAILURE(generateSmallTorus(store));
  const nlohmann::json inTurn = benchSmall(store, 2000, ""),
                       overlapped = benchSmall(store, 2000, " --overlap");
  EXPECT_EQ(inTurn["overlap"], false);
  EXPECT_EQ(overlapped["overlap"], true);
  expectTheSameFrames(inTurn, overlapped);
  const std::vector<double> frames = overlapped["per_frame"]["frame_ms"];
  for (double ms : frames) EXPECT_GT(ms, 0);
}

// Issue 16's figures at 1 and 2 threads: --threads N limits the run's parallel work (and
// llvmpipe's threads), the JSON says the limit, and the frames do not depend on it: the same
// births, deaths and particles in view, frame by frame, on one thread as on every core.
TEST(VolumeBench, ThreadsLimitTheRunAndChangeNoFrame) {
  testing::ScratchDir dir(testing::scratchName("volume-bench"));
  const std::string store = dir.file("torus.kvs");
  ASSERT_NO_FATAL_FAILURE(generateSmallTorus(store));
  const nlohmann::json one = benchSmall(store, 3000, " --threads 1"),
                       three = benchSmall(store, 3000, " --threads 3"),
                       all = benchSmall(store, 3000, "");
  EXPECT_EQ(one["threads"], 1);
  EXPECT_EQ(three["threads"], std::min(3u, std::max(1u, std::thread::hardware_concurrency())));
  EXPECT_GE(all["threads"].get<int>(), 1);
  expectTheSameFrames(all, one);
  expectTheSameFrames(all, three);
  for (const auto& [bad, why] :
       std::vector<std::pair<std::string, std::string>>{{"0", "must be 1 to 4096 threads, not 0"},
                                                        {"-2", "must be 1 to 4096 threads, not -2"},
                                                        {"many", "'many' is not a whole number"},
                                                        {"2x", "'2x' is not a whole number"}}) {
    const auto refused =
        testing::runCommand(testing::kinvisExecutable() + " bench " + testing::shellQuote(store) +
                            " --threads " + bad + " -q 2>&1");
    EXPECT_EQ(refused.exitCode, 2) << bad;
    EXPECT_NE(refused.output.find("--threads"), std::string::npos) << refused.output;
    EXPECT_NE(refused.output.find(why), std::string::npos) << refused.output;
    EXPECT_EQ(std::count(refused.output.begin(), refused.output.end(), '\n'), 1) << refused.output;
  }
}

// Issue 15's benchmark in small: --fly-in from the overview of a generated torus (which, at
// 64x36 pixels, wants levels 1 and 2) down to its surface seen at level 0. Per frame the figures
// come as arrays; the particles in view go from none at level 0 to most, nearly all sample the
// level the view wants or a finer one throughout, and the budget holds.
TEST(VolumeBench, AFlyInBringsTheViewToLevelZeroWithinTheBudget) {
  testing::ScratchDir dir(testing::scratchName("volume-bench"));
  const std::string store = dir.file("torus.kvs");
  const auto made =
      testing::runCommand(testing::kinvisExecutable() +
                          " preprocess --generate torus --dims 192 192 160 --type u8 -o " +
                          testing::shellQuote(store) + " -q 2>&1");
  ASSERT_EQ(made.exitCode, 0) << made.output;
  const std::string common = " bench " + testing::shellQuote(store) +
                             " --particles 3000 --frames 20 --warmup-frames 4 --size 64x36 "
                             "--cache-budget 64M --json -q";
  const auto result = testing::runCommand(testing::kinvisExecutable() + common + " --fly-in");
  ASSERT_EQ(result.exitCode, 0) << result.output;
  const nlohmann::json figures = nlohmann::json::parse(result.output);
  EXPECT_EQ(figures["camera"], "fly-in");
  const nlohmann::json& frames = figures["per_frame"];
  for (const char* key : {"frame_ms", "visible_particles", "visible_wanted_share",
                          "visible_level0_share", "bytes_read", "hit_rate", "resident_bytes"})
    EXPECT_EQ(frames[key].size(), 20u) << key;
  const std::vector<double> level0 = frames["visible_level0_share"];
  EXPECT_LT(level0.front(), 0.1);
  EXPECT_GT(level0.back(), 0.4);
  EXPECT_EQ(figures["visible_level0_share_last"].get<double>(), level0.back());
  double wanted = 0;
  for (double share : frames["visible_wanted_share"]) wanted += share / 20;
  EXPECT_GT(wanted, 0.9);
  for (double resident : frames["resident_bytes"])
    EXPECT_LE(resident, figures["cache_budget_bytes"].get<double>());
  // The overview alone stays where it was.
  const auto still = testing::runCommand(testing::kinvisExecutable() + common);
  ASSERT_EQ(still.exitCode, 0) << still.output;
  const nlohmann::json overview = nlohmann::json::parse(still.output);
  EXPECT_EQ(overview["camera"], "static");
  EXPECT_LT(overview["visible_level0_share_last"].get<double>(), 0.1);
  const auto both = testing::runCommand(testing::kinvisExecutable() + common +
                                        " --fly-in --camera-path x.json 2>&1");
  EXPECT_EQ(both.exitCode, 2) << both.output;
}

}  // namespace
}  // namespace kinvis
