#include "formats/file_fingerprint.h"

#include <gtest/gtest.h>

#include <string>

#include "base/error.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

TEST(FileFingerprint, ChangesWithTheContentAtEitherEndAndWithTheSize) {
  testing::ScratchDir dir(testing::scratchName("fingerprint"));
  const std::string path = dir.file("data.bin");
  // Larger than both 4 MiB parts together, so the middle is not read.
  std::string bytes(9 << 20, 'x');
  testing::writeFile(path, bytes);
  const std::string original = fileFingerprint(path);
  EXPECT_EQ(original.rfind(std::to_string(bytes.size()) + ":", 0), 0u) << original;
  EXPECT_EQ(fileFingerprint(path), original);
  for (std::size_t at : {std::size_t{0}, bytes.size() - 1}) {
    std::string changed = bytes;
    changed[at] = 'y';
    testing::writeFile(path, changed);
    EXPECT_NE(fileFingerprint(path), original) << "a byte at " << at;
  }
  testing::writeFile(path, bytes + "x");
  EXPECT_NE(fileFingerprint(path), original);
  testing::writeFile(path, "small");
  EXPECT_EQ(fileFingerprint(path).rfind("5:", 0), 0u);
  EXPECT_THROW(fileFingerprint(dir.file("missing")), InputError);
}

}  // namespace
}  // namespace kinvis
