#include "base/atomic_file.h"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "base/error.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

namespace fs = std::filesystem;
using testing::ScratchDir;
using testing::scratchName;

std::size_t entryCount(const fs::path& folder) {
  std::size_t count = 0;
  for ([[maybe_unused]] const auto& entry : fs::directory_iterator(folder)) ++count;
  return count;
}

TEST(AtomicFile, TemporaryNamesSitBesideTheTargetWithTheExtensionLast) {
  const std::string pid = std::to_string(::getpid());
  EXPECT_EQ(temporaryPathFor("out/movie.mp4"), fs::path("out/movie.partial." + pid + ".mp4"));
  EXPECT_EQ(temporaryPathFor("stats.jsonl"), fs::path("stats.partial." + pid + ".jsonl"));
  EXPECT_EQ(temporaryPathFor("out/frames"), fs::path("out/frames.partial." + pid));
  EXPECT_EQ(temporaryPathFor("out/frames/"), fs::path("out/frames.partial." + pid));
}

TEST(AtomicFile, WritesTheWholeFileAndLeavesNoTemporary) {
  ScratchDir dir(scratchName("atomic"));
  const fs::path target = dir.path() / "a.json";
  writeFileAtomically(target, "{\"a\": 1}\n");
  EXPECT_EQ(testing::readFile(target.string()), "{\"a\": 1}\n");
  EXPECT_EQ(entryCount(dir.path()), 1u);
  // Replaces an existing file once the new one is complete.
  writeFileAtomically(target, "second");
  EXPECT_EQ(testing::readFile(target.string()), "second");
  EXPECT_EQ(entryCount(dir.path()), 1u);
}

TEST(AtomicFile, AnAbandonedWriteKeepsTheOldFileAndRemovesTheTemporary) {
  ScratchDir dir(scratchName("atomic"));
  const fs::path target = dir.path() / "kept.txt";
  writeFileAtomically(target, "old");
  {
    AtomicFile file(target);
    file.write(std::string("new, but never committed"));
    EXPECT_TRUE(fs::exists(temporaryPathFor(target)));
    EXPECT_EQ(testing::readFile(target.string()), "old");
  }
  EXPECT_EQ(testing::readFile(target.string()), "old");
  EXPECT_EQ(entryCount(dir.path()), 1u);
}

TEST(AtomicFile, AMissingFolderIsAnOutputErrorNamingIt) {
  ScratchDir dir(scratchName("atomic"));
  try {
    writeFileAtomically(dir.path() / "missing-folder" / "a.txt", "x");
    FAIL() << "no error";
  } catch (const OutputError& error) {
    EXPECT_NE(std::string(error.what()).find("missing-folder"), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("cannot create"), std::string::npos) << error.what();
  }
  EXPECT_EQ(entryCount(dir.path()), 0u);
}

TEST(AtomicFile, AFullDiskIsAnOutputErrorThatSaysSo) {
  // /dev/full fails every write with ENOSPC.
  const int fd = ::open("/dev/full", O_WRONLY | O_CLOEXEC);
  if (fd < 0) GTEST_SKIP() << "no /dev/full";
  try {
    writeAll(fd, "bytes", 5, "the-target");
    ::close(fd);
    FAIL() << "no error";
  } catch (const OutputError& error) {
    ::close(fd);
    EXPECT_EQ(error.where(), "the-target");
    EXPECT_EQ(error.hint(), "the disk is full");
  }
}

TEST(TemporaryOutput, AFolderWrittenUnderItsTemporaryNameMovesIntoPlaceOnCommit) {
  ScratchDir dir(scratchName("atomic"));
  const fs::path target = dir.path() / "frames";
  {
    TemporaryOutput output(target);
    fs::create_directory(output.temporary());
    writeFileAtomically(output.temporary() / "frame_00000.png", "png");
    EXPECT_FALSE(fs::exists(target));
    output.commit();
    EXPECT_TRUE(output.committed());
  }
  EXPECT_EQ(testing::readFile((target / "frame_00000.png").string()), "png");
  EXPECT_EQ(entryCount(dir.path()), 1u);
  {
    TemporaryOutput abandoned(dir.path() / "other");
    fs::create_directory(abandoned.temporary());
    writeFileAtomically(abandoned.temporary() / "frame_00000.png", "png");
  }
  EXPECT_EQ(entryCount(dir.path()), 1u) << "the abandoned folder was left behind";
}

// Issue 13: a render killed with kill -9 (or aborted) leaves frames.partial.PID/; the next
// output of that name removes it, but never a running process's.
TEST(TemporaryOutput, TemporariesOfProcessesThatAreGoneAreRemovedAndLiveOnesKept) {
  ScratchDir dir(scratchName("atomic"));
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) ::_exit(0);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);  // reaped: its PID names no process now
  const fs::path target = dir.path() / "frames";
  const fs::path dead = dir.path() / ("frames.partial." + std::to_string(child));
  const fs::path live = dir.path() / ("frames.partial." + std::to_string(::getppid()));
  const fs::path unrelated = dir.path() / "frames.partial.notes";
  for (const fs::path& folder : {dead, live, unrelated}) {
    fs::create_directory(folder);
    writeFileAtomically(folder / "frame_00000.png", "png");
  }
  { TemporaryOutput output(target); }
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists(live / "frame_00000.png"));
  EXPECT_TRUE(fs::exists(unrelated / "frame_00000.png"));
}

TEST(TemporaryOutput, AFileSomethingElseWroteIsSyncedAndRenamed) {
  ScratchDir dir(scratchName("atomic"));
  const fs::path target = dir.path() / "movie.mp4";
  TemporaryOutput output(target);
  testing::writeFile(output.temporary().string(), "movie bytes");
  output.commit();
  EXPECT_EQ(testing::readFile(target.string()), "movie bytes");
  EXPECT_FALSE(fs::exists(output.temporary()));
}

TEST(TemporaryOutput, ARenameThatFailsIsAnOutputErrorAndRemovesTheTemporary) {
  ScratchDir dir(scratchName("atomic"));
  // A folder cannot replace a non-empty folder.
  const fs::path target = dir.path() / "frames";
  fs::create_directory(target);
  testing::writeFile((target / "notes.txt").string(), "the user's");
  TemporaryOutput output(target);
  fs::create_directory(output.temporary());
  EXPECT_THROW(output.commit(), OutputError);
  EXPECT_FALSE(fs::exists(output.temporary()));
  EXPECT_EQ(testing::readFile((target / "notes.txt").string()), "the user's");
}

TEST(TemporaryOutput, ReplacingAFolderSwapsItWholeAndLeavesNothingBeside) {
  ScratchDir dir(scratchName("atomic"));
  const fs::path target = dir.path() / "frames";
  fs::create_directory(target);
  testing::writeFile((target / "old.png").string(), "old");
  {
    TemporaryOutput abandoned(target);
    fs::create_directory(abandoned.temporary());
    testing::writeFile((abandoned.temporary() / "new.png").string(), "new");
  }
  EXPECT_EQ(testing::readFile((target / "old.png").string()), "old");
  TemporaryOutput output(target);
  fs::create_directory(output.temporary());
  testing::writeFile((output.temporary() / "new.png").string(), "new");
  output.commitReplacingFolder();
  EXPECT_FALSE(fs::exists(target / "old.png"));
  EXPECT_EQ(testing::readFile((target / "new.png").string()), "new");
  EXPECT_EQ(entryCount(dir.path()), 1u) << "the old folder or the temporary was left beside";
}

}  // namespace
}  // namespace kinvis
