#include "formats/tiff_volume.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

// The stacks themselves are written by tifffile and tiffcp and compared with the same voxels
// as raw in tests/formats/tiff_matches_tifffile.py; here, what needs no TIFF writer.
namespace kinvis {
namespace {

using testing::ScratchDir;
using testing::scratchName;
using testing::throwsInputError;
using testing::writeFile;

TEST(TiffSliceFiles, ListsAFoldersSlicesInTheirNamesNaturalOrder) {
  ScratchDir scratch(scratchName("tiff"));
  for (const char* name :
       {"z10.tif", "z2.tif", "z1.TIF", "z02b.tiff", "z002.tif", "notes.txt", ".z3.tif", "a.tif"})
    writeFile(scratch.file(name), "x");
  std::filesystem::create_directory(scratch.file("z4.tif"));  // a folder, not a slice
  std::vector<std::string> names;
  for (const std::string& file : tiffSliceFiles(scratch.path().string()))
    names.push_back(std::filesystem::path(file).filename().string());
  // Digits by value (z1 < z002 = z2 by value, then by text; z02b after z2's run), letters as
  // characters; hidden files, other types and folders left out.
  EXPECT_EQ(names, (std::vector<std::string>{"a.tif", "z1.TIF", "z002.tif", "z2.tif", "z02b.tiff",
                                             "z10.tif"}));
  EXPECT_TRUE(tiffSliceFiles(scratch.file("notes.txt")).empty());
}

TEST(TiffVolume, RefusesWhatIsNotATiffStack) {
  ScratchDir scratch(scratchName("tiff"));
  writeFile(scratch.file("random.tif"), testing::randomBytes(4096, 11));
  EXPECT_TRUE(
      throwsInputError([&] { openTiffVolume(scratch.file("random.tif"), scratch.path().string()); },
                       {"random.tif", "not a TIFF file libtiff can read"}));
  writeFile(scratch.file("empty.tif"), "");
  EXPECT_TRUE(
      throwsInputError([&] { openTiffVolume(scratch.file("empty.tif"), scratch.path().string()); },
                       {"empty.tif", "not a TIFF file"}));
  std::filesystem::create_directory(scratch.file("none"));
  EXPECT_TRUE(
      throwsInputError([&] { openTiffVolume(scratch.file("none"), scratch.path().string()); },
                       {"none", "holds no .tif or .tiff slices"}));
  std::filesystem::create_directory(scratch.file("bad"));
  writeFile(scratch.file("bad/s1.tif"), std::string("II*\0", 4) + testing::randomBytes(200, 12));
  EXPECT_TRUE(throwsInputError(
      [&] { openTiffVolume(scratch.file("bad"), scratch.path().string()); }, {"s1.tif"}));
}

}  // namespace
}  // namespace kinvis
