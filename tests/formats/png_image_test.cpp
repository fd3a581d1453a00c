// PNG round trips, atomic replacement, and the InputError/OutputError contract for missing,
// foreign, truncated and damaged files.
#include "formats/png_image.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <string>

#include "base/error.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

using testing::messageOf;
using testing::ScratchDir;
using testing::scratchName;

::testing::AssertionResult contains(const std::string& text, const std::string& part) {
  if (text.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "\"" << text << "\" lacks \"" << part << "\"";
}

// Every byte distinct enough that a swapped channel, row or alpha shows.
Image gradient(int width, int height) {
  Image image(width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      image.setPixel(
          x, y,
          {static_cast<std::uint8_t>(x * 37), static_cast<std::uint8_t>(y * 53),
           static_cast<std::uint8_t>((x + y) * 11), static_cast<std::uint8_t>(255 - x * 3)});
  return image;
}

std::size_t entryCount(const std::filesystem::path& folder) {
  std::size_t count = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(folder)) ++count;
  return count;
}

TEST(PngImage, RoundTripsEveryByteIncludingAlpha) {
  ScratchDir dir(scratchName("png"));
  const Image image = gradient(7, 5);
  writePng(dir.path() / "a.png", image);
  const Image back = readPng(dir.path() / "a.png");
  EXPECT_EQ(back.width, 7);
  EXPECT_EQ(back.height, 5);
  EXPECT_EQ(back.rgba, image.rgba);
  // The temporary was renamed, not left beside the file.
  EXPECT_EQ(entryCount(dir.path()), 1u);
}

TEST(PngImage, ReplacesAnExistingFile) {
  ScratchDir dir(scratchName("png"));
  writePng(dir.path() / "a.png", gradient(3, 3));
  writePng(dir.path() / "a.png", gradient(4, 2));
  EXPECT_EQ(readPng(dir.path() / "a.png").width, 4);
  EXPECT_EQ(entryCount(dir.path()), 1u);
}

TEST(PngImage, MissingFileIsAnInputErrorNamingIt) {
  ScratchDir dir(scratchName("png"));
  const auto path = dir.path() / "absent.png";
  const std::string message = messageOf<InputError>([&] { readPng(path); });
  EXPECT_TRUE(contains(message, path.string()));
  EXPECT_TRUE(contains(message, "no such file"));
}

TEST(PngImage, ForeignFileIsAnInputError) {
  ScratchDir dir(scratchName("png"));
  testing::writeFile(dir.file("text.png"), "this is not a picture at all\n");
  const std::string message = messageOf<InputError>([&] { readPng(dir.file("text.png")); });
  EXPECT_TRUE(contains(message, "not a PNG"));
  EXPECT_TRUE(contains(message, "text.png"));
}

TEST(PngImage, TruncatedFileIsAnInputError) {
  ScratchDir dir(scratchName("png"));
  writePng(dir.path() / "whole.png", gradient(64, 64));
  const std::string bytes = testing::readFile(dir.file("whole.png"));
  // Cut inside the image data: the header still reads, the pixels do not.
  testing::writeFile(dir.file("cut.png"), bytes.substr(0, bytes.size() / 2));
  const std::string message = messageOf<InputError>([&] { readPng(dir.file("cut.png")); });
  EXPECT_TRUE(contains(message, "cut.png"));
  EXPECT_TRUE(contains(message, "PNG"));
  // Cut inside the header.
  testing::writeFile(dir.file("stub.png"), bytes.substr(0, 20));
  EXPECT_THROW(readPng(dir.file("stub.png")), InputError);
}

TEST(PngImage, DamagedImageDataIsAnInputError) {
  ScratchDir dir(scratchName("png"));
  writePng(dir.path() / "whole.png", gradient(64, 64));
  std::string bytes = testing::readFile(dir.file("whole.png"));
  // Overwrite the middle of the compressed data; the chunk CRC no longer matches.
  for (std::size_t i = bytes.size() / 2; i < bytes.size() / 2 + 16; ++i) bytes[i] ^= 0x5a;
  testing::writeFile(dir.file("bad.png"), bytes);
  EXPECT_THROW(readPng(dir.file("bad.png")), InputError);
}

TEST(PngImage, UnwritableFolderIsAnOutputErrorAndLeavesNothing) {
  ScratchDir dir(scratchName("png"));
  const auto path = dir.path() / "missing-folder" / "a.png";
  const std::string message = messageOf<OutputError>([&] { writePng(path, gradient(2, 2)); });
  EXPECT_TRUE(contains(message, "missing-folder"));
  EXPECT_TRUE(contains(message, "cannot create"));
  EXPECT_EQ(entryCount(dir.path()), 0u);
}

}  // namespace
}  // namespace kinvis
