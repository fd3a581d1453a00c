// Frame sinks: movies checked with ffprobe (frame count, padded size), frame folders read back,
// and the error contract: existing outputs, unknown extensions, a missing or failing ffmpeg,
// and cancelled outputs that leave nothing behind.
#include "formats/movie_writer.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "base/error.h"
#include "formats/png_image.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

namespace fs = std::filesystem;
using testing::messageOf;
using testing::ScratchDir;
using testing::scratchName;

::testing::AssertionResult contains(const std::string& text, const std::string& part) {
  if (text.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "\"" << text << "\" lacks \"" << part << "\"";
}

// A square moving across a gradient, different in every frame so the encoder cannot merge them.
Image frame(int width, int height, int index) {
  Image image(width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const bool square = std::abs(x - 10 - index * 5) < 8 && std::abs(y - height / 2) < 8;
      image.setPixel(x, y,
                     {static_cast<std::uint8_t>(square ? 250 : x),
                      static_cast<std::uint8_t>(square ? 40 : y), 90, 255});
    }
  return image;
}

std::vector<std::string> entries(const fs::path& folder) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(folder))
    names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// "width,height,frames" of the first video stream, as ffprobe counts them by decoding.
std::string probe(const fs::path& movie) {
  const testing::CommandResult result = testing::runCommand(
      "ffprobe -v error -count_frames -select_streams v:0 "
      "-show_entries stream=width,height,nb_read_frames -of csv=p=0 " +
      testing::shellQuote(movie.string()));
  EXPECT_EQ(result.exitCode, 0) << result.output;
  std::string text = result.output;
  while (!text.empty() && (text.back() == '\n' || text.back() == ',')) text.pop_back();
  return text;
}

// Sets an environment variable for the life of the object.
class ScopedEnvironment {
 public:
  ScopedEnvironment(const char* name, const std::string& value) : name_(name) {
    if (const char* old = std::getenv(name)) previous_ = old;
    ::setenv(name, value.c_str(), 1);
  }
  ~ScopedEnvironment() {
    if (previous_)
      ::setenv(name_, previous_->c_str(), 1);
    else
      ::unsetenv(name_);
  }
  ScopedEnvironment(const ScopedEnvironment&) = delete;
  ScopedEnvironment& operator=(const ScopedEnvironment&) = delete;

 private:
  const char* name_;
  std::optional<std::string> previous_;
};

struct MovieCase {
  const char* name;
  const char* extension;
  int width, height;
  const char* expected;  // ffprobe's "width,height,frames"
};

void PrintTo(const MovieCase& c, std::ostream* out) {
  *out << c.name;
}

class MovieSinkEncodes : public ::testing::TestWithParam<MovieCase> {};

TEST_P(MovieSinkEncodes, TwelveFramesAtThePaddedSize) {
  const MovieCase& c = GetParam();
  ScratchDir dir(scratchName("movie"));
  const fs::path path = dir.path() / (std::string("clip") + c.extension);
  auto sink = openFrameSink(path, 12.0, false);
  for (int i = 0; i < 12; ++i) sink->write(frame(c.width, c.height, i));
  EXPECT_EQ(sink->framesWritten(), 12u);
  // Nothing under the final name until finish().
  EXPECT_FALSE(fs::exists(path));
  sink->finish();
  EXPECT_EQ(probe(path), c.expected);
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{path.filename().string()});
}

INSTANTIATE_TEST_SUITE_P(
    Sizes, MovieSinkEncodes,
    ::testing::Values(MovieCase{"Mp4OddSize", ".mp4", 161, 121, "162,122,12"},
                      MovieCase{"WebmOddSize", ".webm", 161, 121, "162,122,12"},
                      MovieCase{"Mp4EvenSize", ".mp4", 160, 120, "160,120,12"},
                      MovieCase{"UpperCaseExtension", ".MP4", 64, 48, "64,48,12"}),
    testing::NameOfCase());

TEST(MovieSink, PaddingRepeatsTheLastColumnAndRow) {
  ScratchDir dir(scratchName("movie"));
  const fs::path movie = dir.path() / "pad.mp4";
  Image white(33, 17);
  std::fill(white.rgba.begin(), white.rgba.end(), 255);
  auto sink = openFrameSink(movie, 10.0, false);
  sink->write(white);
  sink->finish();
  // Decode the first frame back to PNG: a black pad would show in the last row and column.
  const fs::path png = dir.path() / "decoded.png";
  const testing::CommandResult result =
      testing::runCommand("ffmpeg -v error -i " + testing::shellQuote(movie.string()) +
                          " -frames:v 1 " + testing::shellQuote(png.string()));
  ASSERT_EQ(result.exitCode, 0) << result.output;
  const Image decoded = readPng(png);
  ASSERT_EQ(decoded.width, 34);
  ASSERT_EQ(decoded.height, 18);
  EXPECT_GT(decoded.pixel(33, 17)[0], 230);
  EXPECT_GT(decoded.pixel(33, 0)[1], 230);
  EXPECT_GT(decoded.pixel(0, 17)[2], 230);
}

TEST(MovieSink, RefusesAnExistingFileUnlessOverwrite) {
  ScratchDir dir(scratchName("movie"));
  const fs::path path = dir.path() / "clip.mp4";
  testing::writeFile(path.string(), "old");
  const std::string message = messageOf<OutputError>([&] { openFrameSink(path, 10.0, false); });
  EXPECT_TRUE(contains(message, "already exists"));
  EXPECT_TRUE(contains(message, path.string()));
  EXPECT_EQ(testing::readFile(path.string()), "old");

  auto sink = openFrameSink(path, 10.0, true);
  for (int i = 0; i < 3; ++i) sink->write(frame(64, 48, i));
  sink->finish();
  EXPECT_EQ(probe(path), "64,48,3");
}

TEST(MovieSink, UnknownExtensionIsAnOutputErrorListingTheChoices) {
  ScratchDir dir(scratchName("movie"));
  const std::string message =
      messageOf<OutputError>([&] { openFrameSink(dir.path() / "clip.avi", 10.0, false); });
  EXPECT_TRUE(contains(message, "\".avi\""));
  EXPECT_TRUE(contains(message, ".mp4"));
  EXPECT_TRUE(contains(message, ".webm"));
}

TEST(MovieSink, FfmpegMissingFromPathIsAnOutputErrorWithAnInstallHint) {
  ScratchDir dir(scratchName("movie"));
  fs::create_directory(dir.path() / "empty-bin");
  const ScopedEnvironment path("PATH", (dir.path() / "empty-bin").string());
  try {
    openFrameSink(dir.path() / "clip.mp4", 10.0, false);
    FAIL() << "no error thrown";
  } catch (const OutputError& error) {
    EXPECT_TRUE(contains(error.what(), "ffmpeg was not found on PATH"));
    EXPECT_TRUE(contains(error.hint(), "install ffmpeg"));
    EXPECT_EQ(error.code(), ExitCode::kOutput);
  }
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"empty-bin"});
}

TEST(MovieSink, FfmpegAtAMissingPathIsAnOutputErrorNamingIt) {
  ScratchDir dir(scratchName("movie"));
  FrameSinkOptions options;
  options.ffmpeg = (dir.path() / "no-such-ffmpeg").string();
  const std::string message =
      messageOf<OutputError>([&] { openFrameSink(dir.path() / "clip.webm", options); });
  EXPECT_TRUE(contains(message, "no ffmpeg program at " + options.ffmpeg));
}

TEST(MovieSink, FailingFfmpegQuotesItsLastLineAndLeavesNothing) {
  ScratchDir dir(scratchName("movie"));
  // Stands in for an ffmpeg that rejects its job: reads nothing, complains, exits 3.
  const std::string fake = dir.file("fake-ffmpeg");
  testing::writeFile(fake,
                     "#!/bin/sh\necho 'first complaint' >&2\necho 'Unknown encoder libx264' >&2\n"
                     "exit 3\n");
  ::chmod(fake.c_str(), 0755);
  FrameSinkOptions options;
  options.ffmpeg = fake;
  const fs::path path = dir.path() / "clip.mp4";
  auto sink = openFrameSink(path, options);
  const std::string message = messageOf<OutputError>([&] {
    // Big frames fill the socket buffer, so either a write or finish() meets the dead ffmpeg.
    for (int i = 0; i < 8; ++i) sink->write(frame(640, 480, i));
    sink->finish();
  });
  EXPECT_TRUE(contains(message, "ffmpeg failed (exit status 3): Unknown encoder libx264"));
  EXPECT_TRUE(contains(message, path.string()));
  // The dead encoder is not started again for the rest of the movie.
  EXPECT_THROW(sink->write(frame(640, 480, 9)), OutputError);
  sink.reset();
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"fake-ffmpeg"});
}

TEST(MovieSink, AbandonedMovieLeavesNothing) {
  ScratchDir dir(scratchName("movie"));
  {
    auto sink = openFrameSink(dir.path() / "clip.mp4", 10.0, false);
    for (int i = 0; i < 4; ++i) sink->write(frame(64, 48, i));
  }
  EXPECT_TRUE(entries(dir.path()).empty());
}

TEST(MovieSink, FinishWithoutFramesIsAnOutputError) {
  ScratchDir dir(scratchName("movie"));
  auto sink = openFrameSink(dir.path() / "clip.mp4", 10.0, false);
  EXPECT_THROW(sink->finish(), OutputError);
  sink.reset();
  EXPECT_TRUE(entries(dir.path()).empty());
}

TEST(FrameFolderSink, WritesNumberedPngsThatReadBack) {
  ScratchDir dir(scratchName("frames"));
  const fs::path folder = dir.path() / "frames";
  auto sink = openFrameSink(folder, 24.0, false);
  std::vector<Image> written;
  for (int i = 0; i < 3; ++i) {
    written.push_back(frame(41, 23, i));
    sink->write(written.back());
  }
  EXPECT_FALSE(fs::exists(folder));  // assembled under a temporary name
  sink->finish();
  EXPECT_EQ(entries(folder),
            (std::vector<std::string>{"frame_00000.png", "frame_00001.png", "frame_00002.png"}));
  for (int i = 0; i < 3; ++i)
    EXPECT_EQ(readPng(folder / frameFileName(static_cast<std::size_t>(i))).rgba,
              written[static_cast<std::size_t>(i)].rgba);
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"frames"});
}

TEST(FrameFolderSink, RefusesAFolderOfFramesUnlessOverwriteThenDropsStaleFrames) {
  ScratchDir dir(scratchName("frames"));
  const fs::path folder = dir.path() / "frames";
  {
    auto sink = openFrameSink(folder, 24.0, false);
    for (int i = 0; i < 5; ++i) sink->write(frame(16, 16, i));
    sink->finish();
  }
  const std::string message = messageOf<OutputError>([&] { openFrameSink(folder, 24.0, false); });
  EXPECT_TRUE(contains(message, "already holds files"));
  EXPECT_TRUE(contains(message, "`force`"));  // the option; kinvis spells it --force
  EXPECT_EQ(entries(folder).size(), 5u);

  auto sink = openFrameSink(folder, 24.0, true);
  for (int i = 0; i < 2; ++i) sink->write(frame(16, 16, i));
  sink->finish();
  EXPECT_EQ(entries(folder), (std::vector<std::string>{"frame_00000.png", "frame_00001.png"}));
}

TEST(FrameFolderSink, NeverReplacesAFolderHoldingOtherFiles) {
  ScratchDir dir(scratchName("frames"));
  const fs::path folder = dir.path() / "photos";
  fs::create_directory(folder);
  testing::writeFile((folder / "holiday.jpg").string(), "precious");
  const std::string message = messageOf<OutputError>([&] { openFrameSink(folder, 24.0, true); });
  EXPECT_TRUE(contains(message, "other than frame_*.png"));
  EXPECT_EQ(entries(folder), std::vector<std::string>{"holiday.jpg"});
}

TEST(FrameFolderSink, AnEmptyExistingFolderIsUsedAndAnAbandonedOneIsRemoved) {
  ScratchDir dir(scratchName("frames"));
  const fs::path folder = dir.path() / "out.v2";  // an existing folder may have a dot
  fs::create_directory(folder);
  {
    auto sink = openFrameSink(folder, 24.0, false);
    sink->write(frame(8, 8, 0));
  }
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"out.v2"});
  EXPECT_TRUE(entries(folder).empty());
  auto sink = openFrameSink(folder, 24.0, false);
  sink->write(frame(8, 8, 0));
  sink->finish();
  EXPECT_EQ(entries(folder), std::vector<std::string>{"frame_00000.png"});
}

// Issue 12: the README's own `-o frames/` (a trailing slash), into a missing folder, an empty
// one, and over earlier frames with overwrite.
TEST(FrameFolderSink, ATrailingSlashNamesTheFolder) {
  ScratchDir dir(scratchName("frames"));
  {
    auto sink = openFrameSink(dir.path().string() + "/frames/", 24.0, false);
    sink->write(frame(8, 8, 0));
    sink->finish();
  }
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"frames"});
  EXPECT_EQ(entries(dir.path() / "frames"), std::vector<std::string>{"frame_00000.png"});
  fs::create_directory(dir.path() / "empty");
  auto sink = openFrameSink(dir.path().string() + "/empty/", 24.0, false);
  sink->write(frame(8, 8, 0));
  sink->finish();
  EXPECT_EQ(entries(dir.path() / "empty"), std::vector<std::string>{"frame_00000.png"});
}

TEST(FrameFolderSink, OverwriteKeepsTheOldFramesUntilTheNewOnesAreComplete) {
  ScratchDir dir(scratchName("frames"));
  const fs::path folder = dir.path() / "frames";
  {
    auto sink = openFrameSink(folder, 24.0, false);
    for (int i = 0; i < 3; ++i) sink->write(frame(16, 16, i));
    sink->finish();
  }
  const std::string before = testing::readFile((folder / "frame_00002.png").string());
  {
    // A render that fails (or is cancelled) part-way through its replacement.
    auto sink = openFrameSink(dir.path().string() + "/frames/", 24.0, true);
    sink->write(frame(16, 16, 7));
    EXPECT_EQ(entries(folder).size(), 3u) << "old frames removed before the new ones are done";
  }
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"frames"});
  EXPECT_EQ(entries(folder).size(), 3u);
  EXPECT_EQ(testing::readFile((folder / "frame_00002.png").string()), before);
  // Completed, the new frames replace the old, and nothing else is left beside them.
  auto sink = openFrameSink(folder, 24.0, true);
  sink->write(frame(16, 16, 7));
  sink->finish();
  EXPECT_EQ(entries(folder), std::vector<std::string>{"frame_00000.png"});
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"frames"});
}

TEST(FrameFolderSink, AFolderThatGainsOtherFilesMeanwhileIsLeftAlone) {
  ScratchDir dir(scratchName("frames"));
  const fs::path folder = dir.path() / "frames";
  {
    auto sink = openFrameSink(folder, 24.0, false);
    sink->write(frame(8, 8, 0));
    sink->finish();
  }
  auto sink = openFrameSink(folder, 24.0, true);
  sink->write(frame(8, 8, 1));
  testing::writeFile((folder / "notes.txt").string(), "written during the render");
  EXPECT_THROW(sink->finish(), OutputError);
  sink.reset();
  EXPECT_EQ(entries(folder), (std::vector<std::string>{"frame_00000.png", "notes.txt"}));
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"frames"});
}

TEST(MovieSink, AMovieThatCannotBeCreatedFailsBeforeAnyFrame) {
  // /proc takes no new files, even from root: the failure comes when the sink opens.
  const std::string message =
      messageOf<OutputError>([&] { openFrameSink("/proc/kinvis-test.mp4", 24.0, false); });
  EXPECT_TRUE(contains(message, "cannot create"));
}

// Issue 12: -o still.png writes one image, the last frame, as a PNG file.
TEST(ImageSink, WritesTheLastFrameAsOnePng) {
  ScratchDir dir(scratchName("image"));
  const fs::path still = dir.path() / "still.png";
  {
    auto abandoned = openFrameSink(still, 24.0, false);
    abandoned->write(frame(16, 12, 0));
  }
  EXPECT_TRUE(entries(dir.path()).empty()) << "an abandoned image left a file";
  auto sink = openFrameSink(still, 24.0, false);
  for (int i = 0; i < 3; ++i) sink->write(frame(16, 12, i));
  EXPECT_FALSE(fs::exists(still)) << "written before it was complete";
  sink->finish();
  const Image read = readPng(still);
  const Image last = frame(16, 12, 2);
  EXPECT_EQ(read.width, 16);
  EXPECT_EQ(read.rgba, last.rgba);
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"still.png"});
  EXPECT_THROW(openFrameSink(still, 24.0, false), OutputError);  // exists, no overwrite
  EXPECT_THROW(openFrameSink(dir.path() / "missing" / "a.png", 24.0, false), OutputError);
}

TEST(FrameSink, MissingParentFolderAndBadRateAreReported) {
  ScratchDir dir(scratchName("frames"));
  EXPECT_THROW(openFrameSink(dir.path() / "no" / "clip.mp4", 10.0, false), OutputError);
  EXPECT_THROW(openFrameSink(dir.path() / "frames", 0.0, false), UsageError);
}

}  // namespace
}  // namespace kinvis
