// Issue 17: `mpirun -n N kinvis preprocess` splits level 0 between processes, each writing a
// partition file, and rank 0 writes the store (format version 3) that lists them. Real mpirun
// runs (Open MPI, oversubscribed on this machine's cores): the partitioned store holds the very
// bricks of a one-process run, at every level and in every field; `info --verify`, the runtime
// and h5py read it; a rank killed or failing part-way ends the job with a clear line, and
// `--resume` finishes it into the same store; its partition files are checked when it opens.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "base/error.h"
#include "formats/store.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

namespace fs = std::filesystem;
using testing::kinvisExecutable;
using testing::runCommand;
using testing::shellQuote;

#ifdef KINVIS_MPIEXEC
constexpr const char* kMpiexec = KINVIS_MPIEXEC;
#else
constexpr const char* kMpiexec = "";
#endif

// 96 x 64 x 96 voxels in bricks of 16 make 7 x 5 x 7 bricks: 35 brick rows, which split
// unevenly between 2 and 3 ranks.
constexpr const char* kSize = "96x64x96";
constexpr const char* kRawArguments = " --dims 96 64 96 --type u16 --brick-size 16";
constexpr int kStride = 15;

// `kinvis preprocess` under mpirun with `ranks` processes (as root, which Open MPI refuses
// unless told; oversubscribed, since this machine has fewer cores than some runs' ranks).
std::string mpirunLine(int ranks, const std::string& arguments) {
  return std::string("OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 ") + kMpiexec +
         " -n " + std::to_string(ranks) + " --oversubscribe " + kinvisExecutable() +
         " preprocess " + arguments + " 2>&1";
}

// Every index row (its chunks' sizes and CRC-32s included) and empty run of every level, the
// recorded range and settings, and every stored brick decoded: the same in both stores.
void expectSameStore(const std::string& expectedPath, const std::string& actualPath) {
  const auto expected = store::StoreReader::open(expectedPath);
  const auto actual = store::StoreReader::open(actualPath);
  const store::StoreMetadata& a = expected->metadata();
  const store::StoreMetadata& b = actual->metadata();
  EXPECT_EQ(b.formatVersion, store::kPartitionedFormatVersion);
  EXPECT_EQ(a.valueMin, b.valueMin);
  EXPECT_EQ(a.valueMax, b.valueMax);
  EXPECT_EQ(a.parameters, b.parameters);
  EXPECT_EQ(a.transferFunction, b.transferFunction);
  ASSERT_EQ(a.levels.size(), b.levels.size());
  for (int level = 0; level < static_cast<int>(a.levels.size()); ++level) {
    SCOPED_TRACE("level " + std::to_string(level));
    const auto rows = expected->readIndex(level, 0, expected->indexRows(level));
    const auto other = actual->readIndex(level, 0, actual->indexRows(level));
    ASSERT_EQ(rows.size(), other.size());
    store::BrickFields fieldsA, fieldsB;
    for (std::size_t r = 0; r < rows.size(); ++r) {
      EXPECT_EQ(rows[r].key, other[r].key);
      EXPECT_EQ(rows[r].bytes, other[r].bytes) << "brick " << rows[r].key;
      EXPECT_EQ(rows[r].crc32, other[r].crc32) << "brick " << rows[r].key;
      EXPECT_EQ(rows[r].scalarMin, other[r].scalarMin);
      EXPECT_EQ(rows[r].gradientScale, other[r].gradientScale);
      ASSERT_EQ(expected->readBrick(level, rows[r], fieldsA), store::ChunkStatus::kOk);
      ASSERT_EQ(actual->readBrick(level, other[r], fieldsB), store::ChunkStatus::kOk)
          << "brick " << rows[r].key;
      EXPECT_TRUE(fieldsA == fieldsB) << "the decoded fields of brick " << rows[r].key;
    }
    const auto runs = expected->readEmptyRuns(level), otherRuns = actual->readEmptyRuns(level);
    ASSERT_EQ(runs.size(), otherRuns.size());
    for (std::size_t r = 0; r < runs.size(); ++r) {
      EXPECT_EQ(runs[r].firstKey, otherRuns[r].firstKey);
      EXPECT_EQ(runs[r].count, otherRuns[r].count);
    }
  }
  const auto verified = runCommand(kinvisExecutable() + " info --verify " + shellQuote(actualPath));
  EXPECT_EQ(verified.exitCode, 0) << verified.output;
  EXPECT_NE(verified.output.find("verify       ok"), std::string::npos) << verified.output;
}

class Partitioned : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (std::string(kMpiexec).empty()) return;
    dir_ = std::make_unique<testing::ScratchDir>("partitioned");
    raw_ = dir_->file("blobs.raw");
    const auto generated = runCommand(kinvisExecutable() + " generate --shape blobs --size " +
                                      kSize + " --type u16 -q -o " + shellQuote(raw_));
    ASSERT_EQ(generated.exitCode, 0) << generated.output;
    serial_ = dir_->file("serial.kvs");
    const auto serial =
        runCommand(kinvisExecutable() + " preprocess " + input() + " -q -o " + shellQuote(serial_));
    ASSERT_EQ(serial.exitCode, 0) << serial.output;
  }
  static void TearDownTestSuite() { dir_.reset(); }
  void SetUp() override {
    // The build found MPI (scripts/packages.txt installs Open MPI), so this runs everywhere
    // kinvis is set up; a build without it has no partitioned runs to test.
    if (std::string(kMpiexec).empty()) GTEST_SKIP() << "kinvis was built without MPI";
    ASSERT_TRUE(fs::exists(serial_)) << "the one-process reference run failed";
  }
  static std::string input() { return shellQuote(raw_) + kRawArguments; }

  static std::unique_ptr<testing::ScratchDir> dir_;
  static std::string raw_, serial_;
};
std::unique_ptr<testing::ScratchDir> Partitioned::dir_;
std::string Partitioned::raw_, Partitioned::serial_;

TEST_F(Partitioned, TwoRanksWriteTheBricksOfOneProcess) {
  const std::string store = dir_->file("two.kvs");
  const auto run = runCommand(mpirunLine(2, input() + " -q -o " + shellQuote(store)));
  ASSERT_EQ(run.exitCode, 0) << run.output;
  EXPECT_TRUE(fs::exists(store + ".part-0"));
  EXPECT_TRUE(fs::exists(store + ".part-1"));
  EXPECT_FALSE(fs::exists(store + ".partial"));
  EXPECT_FALSE(fs::exists(store + ".part-1.partial"));
  EXPECT_FALSE(fs::exists(store + ".partial.level1.f32")) << "the scratch file was left behind";
  expectSameStore(serial_, store);
  const auto reader = store::StoreReader::open(store);
  ASSERT_EQ(reader->metadata().partitions.size(), 2u);
  // Rows [0, 17) and [17, 35) of 7 bricks each.
  EXPECT_EQ(reader->metadata().partitions[0].endKey, 17u * 7u);
  EXPECT_EQ(reader->metadata().partitions[1].firstKey, 17u * 7u);
  EXPECT_EQ(reader->metadata().partitions[1].endKey, 35u * 7u);
}

// The spec's Python example (h5py alone) finds a brick in the second partition and reads it as
// it reads the one-process store's.
TEST_F(Partitioned, H5pyReadsABrickFromAPartition) {
  const std::string store = dir_->file("python.kvs");
  const auto run = runCommand(mpirunLine(2, input() + " -q -o " + shellQuote(store)));
  ASSERT_EQ(run.exitCode, 0) << run.output;
  const auto reader = store::StoreReader::open(store);
  const auto rows = reader->readIndex(0, 0, reader->indexRows(0));
  ASSERT_FALSE(rows.empty());
  const store::BrickRecord& last = rows.back();  // in partition 1
  ASSERT_GE(last.key, reader->metadata().partitions[1].firstKey);
  const Index3 brick = store::brickFromKey(last.key, reader->metadata().levels[0].bricks);
  const std::string position = std::to_string(brick.x * kStride + 7) + " " +
                               std::to_string(brick.y * kStride + 7) + " " +
                               std::to_string(brick.z * kStride + 7);
  const std::string script = std::string(KINVIS_SOURCE_DIR) + "/tests/formats/store_example.py";
  const auto partitioned =
      runCommand("/usr/bin/python3 " + script + " " + shellQuote(store) + " " + position + " 2>&1");
  const auto serial = runCommand("/usr/bin/python3 " + script + " " + shellQuote(serial_) + " " +
                                 position + " 2>&1");
  ASSERT_EQ(partitioned.exitCode, 0) << partitioned.output;
  ASSERT_EQ(serial.exitCode, 0) << serial.output;
  EXPECT_NE(partitioned.output.find("CRC-32 of all five chunks ok"), std::string::npos)
      << partitioned.output;
  EXPECT_EQ(partitioned.output, serial.output);
}

// Three ranks take 11, 12 and 12 rows; with --tf and no --range the recorded range is the one
// every rank's voxels showed together.
TEST_F(Partitioned, ThreeRanksUnevenlySplitWithATransferFunction) {
  const std::string tf = dir_->file("tf.json");
  testing::writeFile(tf, R"([{"Name": "blobs", "Points": [20000, 0, 0.5, 0, 32000, 1, 0.5, 0]}])");
  const std::string serial = dir_->file("serial-tf.kvs");
  const auto one = runCommand(kinvisExecutable() + " preprocess " + input() + " --tf " +
                              shellQuote(tf) + " -q -o " + shellQuote(serial));
  ASSERT_EQ(one.exitCode, 0) << one.output;
  const std::string store = dir_->file("three.kvs");
  const auto run = runCommand(
      mpirunLine(3, input() + " --tf " + shellQuote(tf) + " -q -o " + shellQuote(store)));
  ASSERT_EQ(run.exitCode, 0) << run.output;
  expectSameStore(serial, store);
  EXPECT_EQ(store::StoreReader::open(store)->metadata().partitions.size(), 3u);
}

// A rank killed (SIGKILL) after committing some tiles: mpirun ends the job saying which rank
// died, no store appears, and --resume completes the same store.
TEST_F(Partitioned, AKilledRankEndsTheJobAndResumeCompletesIt) {
  const std::string store = dir_->file("killed.kvs");
  const auto killed = runCommand(
      mpirunLine(2, input() + " -q -o " + shellQuote(store) +
                        " --stop-after-tiles 6 --stop-rank 1 --stop-by-kill --memory-limit 24M"));
  EXPECT_NE(killed.exitCode, 0) << killed.output;
  EXPECT_NE(killed.output.find("rank 1"), std::string::npos) << killed.output;
  EXPECT_NE(killed.output.find("signal 9"), std::string::npos) << killed.output;
  EXPECT_FALSE(fs::exists(store)) << "a store appeared from a job that failed";
  EXPECT_TRUE(fs::exists(store + ".part-1.partial"));
  const auto resumed = runCommand(
      mpirunLine(2, input() + " --json --resume --memory-limit 24M -o " + shellQuote(store)));
  ASSERT_EQ(resumed.exitCode, 0) << resumed.output;
  const auto line = resumed.output.find("\"event\":\"done\"");
  ASSERT_NE(line, std::string::npos) << resumed.output;
  const std::size_t begin = resumed.output.rfind('\n', line) + 1;
  const auto done =
      nlohmann::json::parse(resumed.output.substr(begin, resumed.output.find('\n', line) - begin));
  EXPECT_GE(done.at("tiles_resumed").get<int>(), 6) << "the resume started over";
  EXPECT_EQ(done.at("processes").get<int>(), 2);
  expectSameStore(serial_, store);
}

// A rank that fails (here: stops, as on Ctrl-C) says so in one line naming itself and ends the
// whole job with its exit code; the others do not wait for it.
TEST_F(Partitioned, AFailingRankSaysWhyAndEndsTheJob) {
  const std::string store = dir_->file("failed.kvs");
  const auto failed = runCommand(mpirunLine(
      2, input() + " -q -o " + shellQuote(store) + " --stop-after-tiles 2 --stop-rank 1"));
  EXPECT_EQ(failed.exitCode, static_cast<int>(ExitCode::kCancelled)) << failed.output;
  EXPECT_NE(failed.output.find("kinvis (rank 1 of 2): "), std::string::npos) << failed.output;
  EXPECT_FALSE(fs::exists(store));
  const auto resumed = runCommand(mpirunLine(2, input() + " -q --resume -o " + shellQuote(store)));
  ASSERT_EQ(resumed.exitCode, 0) << resumed.output;
  expectSameStore(serial_, store);
}

// --resume continues only a run split the same way: the partitions of a 3-rank run hold other
// key ranges than 2 ranks would take, so 2 ranks refuse them, and 3 finish the job.
TEST_F(Partitioned, ResumeWithAnotherNumberOfRanksIsRefused) {
  const std::string store = dir_->file("renumbered.kvs");
  const auto stopped = runCommand(mpirunLine(
      3, input() + " -q -o " + shellQuote(store) + " --stop-after-tiles 2 --stop-rank 1"));
  ASSERT_EQ(stopped.exitCode, static_cast<int>(ExitCode::kCancelled)) << stopped.output;
  const auto two = runCommand(mpirunLine(2, input() + " -q --resume -o " + shellQuote(store)));
  EXPECT_EQ(two.exitCode, static_cast<int>(ExitCode::kBadInput)) << two.output;
  EXPECT_NE(two.output.find("made with other settings"), std::string::npos) << two.output;
  EXPECT_FALSE(fs::exists(store));
  const auto three = runCommand(mpirunLine(3, input() + " -q --resume -o " + shellQuote(store)));
  ASSERT_EQ(three.exitCode, 0) << three.output;
  expectSameStore(serial_, store);
}

// Stopped after the partitions were moved into place and before the store was: --resume takes
// them back and finishes (the store's partial file is complete; its partitions' checksums are
// recorded).
TEST_F(Partitioned, ResumeAfterThePartitionsWereMovedIntoPlace) {
  const std::string store = dir_->file("moved.kvs");
  ASSERT_EQ(runCommand(mpirunLine(2, input() + " -q -o " + shellQuote(store))).exitCode, 0);
  fs::rename(store, store + ".partial");
  const auto resumed = runCommand(mpirunLine(2, input() + " -q --resume -o " + shellQuote(store)));
  ASSERT_EQ(resumed.exitCode, 0) << resumed.output;
  EXPECT_FALSE(fs::exists(store + ".part-0.partial"));
  expectSameStore(serial_, store);
}

TEST_F(Partitioned, PartitionFilesAreCheckedWhenTheStoreOpens) {
  const std::string two = dir_->file("checked.kvs"), three = dir_->file("other.kvs");
  ASSERT_EQ(runCommand(mpirunLine(2, input() + " -q -o " + shellQuote(two))).exitCode, 0);
  ASSERT_EQ(runCommand(mpirunLine(3, input() + " -q -o " + shellQuote(three))).exitCode, 0);
  auto info = [](const std::string& path) {
    return runCommand(kinvisExecutable() + " info " + shellQuote(path) + " 2>&1");
  };
  // A partition alone is not a store.
  const auto alone = info(two + ".part-1");
  EXPECT_EQ(alone.exitCode, static_cast<int>(ExitCode::kBadInput));
  EXPECT_NE(alone.output.find("partition 1 of a partitioned store"), std::string::npos)
      << alone.output;
  // A missing partition is named.
  fs::rename(two + ".part-1", two + ".moved");
  const auto missing = info(two);
  EXPECT_EQ(missing.exitCode, static_cast<int>(ExitCode::kBadInput));
  EXPECT_NE(missing.output.find("partition 1 (checked.kvs.part-1)"), std::string::npos)
      << missing.output;
  EXPECT_EQ(testing::kinvisMessageLines(missing.output).size(), 1u) << missing.output;
  // Another run's partition 1 in its place: other keys and other bricks.
  fs::copy_file(three + ".part-1", two + ".part-1");
  const auto foreign = info(two);
  EXPECT_EQ(foreign.exitCode, static_cast<int>(ExitCode::kBadInput));
  EXPECT_NE(foreign.output.find("belongs to another store or another run"), std::string::npos)
      << foreign.output;
  fs::remove(two + ".part-1");
  fs::rename(two + ".moved", two + ".part-1");
  EXPECT_EQ(info(two).exitCode, 0);
}

// --force replaces a partitioned store with one of fewer partitions, or with an ordinary one,
// and removes the partitions no store lists any more (only those: another file of such a name
// stays).
TEST_F(Partitioned, ForceLeavesNoStalePartitions) {
  const std::string store = dir_->file("replaced.kvs");
  ASSERT_EQ(runCommand(mpirunLine(3, input() + " -q -o " + shellQuote(store))).exitCode, 0);
  ASSERT_TRUE(fs::exists(store + ".part-2"));
  ASSERT_EQ(runCommand(mpirunLine(2, input() + " -q --force -o " + shellQuote(store))).exitCode, 0);
  EXPECT_TRUE(fs::exists(store + ".part-1"));
  EXPECT_FALSE(fs::exists(store + ".part-2"));
  expectSameStore(serial_, store);
  // A store whose partition is lost (here: another file in its place) is still a store that
  // --force may replace.
  testing::writeFile(store + ".part-1", "not a partition");
  const auto serial = runCommand(kinvisExecutable() + " preprocess " + input() + " -q --force -o " +
                                 shellQuote(store));
  ASSERT_EQ(serial.exitCode, 0) << serial.output;
  EXPECT_FALSE(fs::exists(store + ".part-0"));
  EXPECT_EQ(testing::readFile(store + ".part-1"), "not a partition");
  EXPECT_EQ(store::StoreReader::open(store)->metadata().formatVersion, store::kFormatVersion);
}

TEST_F(Partitioned, MoreRanksThanBrickRowsOrStandardInputAreRefused) {
  const std::string small = dir_->file("small.raw");
  ASSERT_EQ(runCommand(kinvisExecutable() +
                       " generate --shape blobs --size 40x40x8 --type u8 -q "
                       "-o " +
                       shellQuote(small))
                .exitCode,
            0);
  // 3 x 3 x 1 bricks of 16: three brick rows.
  const auto many = runCommand(mpirunLine(4, shellQuote(small) +
                                                 " --dims 40 40 8 --type u8 --brick-size 16 -q "
                                                 "-o " +
                                                 shellQuote(dir_->file("small.kvs"))));
  EXPECT_EQ(many.exitCode, static_cast<int>(ExitCode::kUsage)) << many.output;
  EXPECT_NE(many.output.find("level 0 has 3 brick rows, fewer than the 4 processes"),
            std::string::npos)
      << many.output;
  EXPECT_FALSE(fs::exists(dir_->file("small.kvs.partial")));
  const auto piped = runCommand(
      "cat " + shellQuote(small) + " | " +
      mpirunLine(2, "- --dims 40 40 8 --type u8 -q -o " + shellQuote(dir_->file("piped.kvs"))));
  EXPECT_EQ(piped.exitCode, static_cast<int>(ExitCode::kUsage)) << piped.output;
  EXPECT_NE(piped.output.find("cannot share standard input"), std::string::npos) << piped.output;
}

}  // namespace
}  // namespace kinvis
