// Golden-image comparison for the tests that render (GL tests and end-to-end renders).
//
// Golden images live in tests/data/golden/<name>.png. A mismatch writes
// <build>/golden-failures/<name>.actual.png and <name>.diff.png (|difference| x 8). To accept
// new images after an intended change, run scripts/accept-goldens.sh (it runs the golden tests
// with KINVIS_UPDATE_GOLDENS=1, which makes each write its image instead of comparing), look at
// them, and commit them.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "formats/image.h"
#include "formats/png_image.h"

namespace kinvis::testing {

struct GoldenTolerance {
  int channel = 8;                  // a pixel matches when every channel is within this ...
  double fractionMatching = 0.995;  // ... and at least this share of pixels match
  double meanAbsolute = 1.0;        // mean |difference| over all channels, in 0..255 units
};

inline ::testing::AssertionResult matchesGolden(const Image& actual, const std::string& name,
                                                const GoldenTolerance& tolerance = {}) {
  namespace fs = std::filesystem;
  const fs::path golden = fs::path(KINVIS_SOURCE_DIR) / "tests/data/golden" / (name + ".png");
  const char* update = std::getenv("KINVIS_UPDATE_GOLDENS");
  if (update && std::string(update) == "1") {
    writePng(golden, actual);
    std::printf("updated %s\n", golden.string().c_str());
    return ::testing::AssertionSuccess();
  }
  const fs::path failures = fs::path(KINVIS_BINARY_DIR) / "golden-failures";
  fs::create_directories(failures);
  const fs::path actualPath = failures / (name + ".actual.png");
  if (!fs::exists(golden)) {
    writePng(actualPath, actual);
    return ::testing::AssertionFailure() << "no golden image " << golden << "; this render is "
                                         << actualPath << " (scripts/accept-goldens.sh)";
  }
  const Image expected = readPng(golden);
  if (expected.width != actual.width || expected.height != actual.height) {
    writePng(actualPath, actual);
    return ::testing::AssertionFailure()
           << "size " << actual.width << "x" << actual.height << " vs golden " << expected.width
           << "x" << expected.height;
  }
  Image diff(actual.width, actual.height);
  std::size_t matching = 0;
  double sumAbsolute = 0;
  int worst = 0;
  const std::size_t pixels =
      static_cast<std::size_t>(actual.width) * static_cast<std::size_t>(actual.height);
  for (std::size_t p = 0; p < pixels; ++p) {
    int pixelWorst = 0;
    for (std::size_t c = 0; c < 4; ++c) {
      const int d = std::abs(static_cast<int>(actual.rgba[p * 4 + c]) -
                             static_cast<int>(expected.rgba[p * 4 + c]));
      pixelWorst = std::max(pixelWorst, d);
      sumAbsolute += d;
      diff.rgba[p * 4 + c] = c == 3 ? 255 : static_cast<std::uint8_t>(std::min(255, d * 8));
    }
    worst = std::max(worst, pixelWorst);
    if (pixelWorst <= tolerance.channel) ++matching;
  }
  const double fraction = static_cast<double>(matching) / static_cast<double>(pixels);
  const double mean = sumAbsolute / static_cast<double>(pixels * 4);
  if (fraction >= tolerance.fractionMatching && mean <= tolerance.meanAbsolute) {
    std::error_code ignored;  // drop what an earlier failing run left
    fs::remove(actualPath, ignored);
    fs::remove(failures / (name + ".diff.png"), ignored);
    return ::testing::AssertionSuccess();
  }
  writePng(actualPath, actual);
  writePng(failures / (name + ".diff.png"), diff);
  return ::testing::AssertionFailure()
         << name << ": " << fraction * 100 << "% of pixels within " << tolerance.channel
         << " (need " << tolerance.fractionMatching * 100 << "%), mean |diff| " << mean
         << " (limit " << tolerance.meanAbsolute << "), worst " << worst << "; see " << actualPath
         << " and the .diff.png beside it";
}

}  // namespace kinvis::testing
