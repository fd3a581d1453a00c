// A real `kinvis preprocess` process interrupted part-way, by SIGKILL (a crash, the OOM killer,
// a power cut) and by SIGINT (Ctrl-C): no store appears under the final name, and `--resume`
// finishes the job into a store whose every brick record equals an uninterrupted run's.
#include <gtest/gtest.h>
#include <signal.h>

#include <array>
#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "formats/store.h"
#include "tests/support/child_process.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

namespace fs = std::filesystem;
using testing::ChildExit;
using testing::ChildProcess;
using testing::kinvisExecutable;
using testing::runCommand;
using testing::shellQuote;

// Big enough that level 0 outlasts one commit interval (1.7 s on the 2-core development
// machine), small enough for a quick test.
constexpr const char* kSize = "384x384x256";
const std::vector<std::string> kRawArguments = {"--dims", "384", "384", "256", "--type", "u16"};
// The writer commits at most once a second (kCommitInterval in preprocess/preprocess.cpp) and at
// the end of every level; a killed run keeps only what was committed.
constexpr double kCommitIntervalSeconds = 1.0;

// Waits are for output, never fixed sleeps; this only bounds a hung child.
constexpr auto kPatience = std::chrono::seconds(300);

std::string joined(const std::vector<std::string>& words) {
  std::string line;
  for (const std::string& word : words) line += (line.empty() ? "" : " ") + shellQuote(word);
  return line;
}

// The JSON events of a --json run's output; other lines ("kinvis: ...") are skipped.
std::vector<nlohmann::json> jsonEvents(const std::string& output) {
  std::vector<nlohmann::json> events;
  std::size_t begin = 0;
  while (begin < output.size()) {
    std::size_t end = output.find('\n', begin);
    if (end == std::string::npos) end = output.size();
    const nlohmann::json event =
        nlohmann::json::parse(output.substr(begin, end - begin), nullptr, false);
    if (event.is_object() && event.contains("event")) events.push_back(event);
    begin = end + 1;
  }
  return events;
}

std::optional<nlohmann::json> doneEvent(const std::string& output) {
  for (const nlohmann::json& event : jsonEvents(output))
    if (event.at("event") == "done") return event;
  return std::nullopt;
}

// Every stored brick's key and checksums, and the empty runs, level by level.
struct StoreRecords {
  std::vector<std::vector<std::pair<std::uint64_t, std::array<std::uint32_t, store::kFieldCount>>>>
      bricks;
  std::vector<std::vector<std::pair<std::uint64_t, std::uint64_t>>> emptyRuns;
};

StoreRecords recordsOf(const std::string& path) {
  StoreRecords records;
  const auto reader = store::StoreReader::open(path);
  for (std::size_t level = 0; level < reader->metadata().levels.size(); ++level) {
    const int l = static_cast<int>(level);
    records.bricks.emplace_back();
    for (const store::BrickRecord& record : reader->readIndex(l, 0, reader->indexRows(l)))
      records.bricks.back().emplace_back(record.key, record.crc32);
    records.emptyRuns.emplace_back();
    for (const store::EmptyRun& run : reader->readEmptyRuns(l))
      records.emptyRuns.back().emplace_back(run.firstKey, run.count);
  }
  return records;
}

// Empty runs may be split differently by where a run stopped; compare the empty keys they cover.
std::vector<std::uint64_t> emptyKeys(
    const std::vector<std::pair<std::uint64_t, std::uint64_t>>& runs) {
  std::vector<std::uint64_t> keys;
  for (const auto& [first, count] : runs)
    for (std::uint64_t key = first; key < first + count; ++key) keys.push_back(key);
  return keys;
}

class Resume : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<testing::ScratchDir>("resume");
    raw_ = dir_->file("blobs.raw");
    const auto generated = runCommand(kinvisExecutable() + " generate --shape blobs --size " +
                                      kSize + " --type u16 -q -o " + shellQuote(raw_));
    ASSERT_EQ(generated.exitCode, 0) << generated.output;
    reference_ = dir_->file("reference.kvs");
    const auto started = std::chrono::steady_clock::now();
    const auto reference = runCommand(preprocessLine(reference_, {"-q"}));
    referenceSeconds_ =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    ASSERT_EQ(reference.exitCode, 0) << reference.output;
  }
  static void TearDownTestSuite() { dir_.reset(); }
  void SetUp() override {
    ASSERT_TRUE(fs::exists(reference_)) << "the uninterrupted reference run failed";
  }

  static std::vector<std::string> preprocessArguments(const std::string& output,
                                                      const std::vector<std::string>& extra) {
    std::vector<std::string> arguments = {kinvisExecutable(), "preprocess", raw_};
    arguments.insert(arguments.end(), kRawArguments.begin(), kRawArguments.end());
    arguments.insert(arguments.end(), {"-o", output});
    arguments.insert(arguments.end(), extra.begin(), extra.end());
    return arguments;
  }
  static std::string preprocessLine(const std::string& output,
                                    const std::vector<std::string>& extra) {
    return joined(preprocessArguments(output, extra));
  }

  enum class When {
    kFirstProgress,  // at the first progress in level 0: a tile is done, maybe not committed
    kAfterACommit,   // once something is surely committed (see below)
  };

  // Runs `kinvis preprocess --json` into `store`, sends `signal` at `when`, and returns how the
  // process ended.
  static ChildExit interrupt(const std::string& store, int signal, When when) {
    ChildProcess child(preprocessArguments(store, {"--json"}));
    const auto deadline = std::chrono::steady_clock::now() + kPatience;
    bool signalled = false, levelZeroDone = false;
    while (const auto line = child.readLine(deadline)) {
      const nlohmann::json event = nlohmann::json::parse(*line, nullptr, false);
      if (!event.is_object()) continue;
      const std::string kind = event.value("event", ""), stage = event.value("stage", "");
      const bool inLevelZero = kind == "progress" && stage == "level 0";
      bool now = false;
      if (when == When::kFirstProgress) {
        now = inLevelZero && event.value("done", 0.0) > 0;
      } else {
        // Progress comes after the tile's commit check, so level 0 progress later than one
        // commit interval into the level follows a commit. Where level 0 is quicker than that,
        // its end is committed: stop in a later level instead.
        now = (inLevelZero && event.value("elapsed_s", 0.0) > kCommitIntervalSeconds) ||
              (levelZeroDone && kind == "progress");
        if (now) stoppedIn_ = stage;
      }
      if (kind == "stage_done" && stage == "level 0") levelZeroDone = true;
      if (now) {
        child.sendSignal(signal);
        signalled = true;
        break;
      }
    }
    const ChildExit exit = child.wait();
    EXPECT_TRUE(signalled) << "the output ended before the moment to interrupt:\n"
                           << child.output();
    lastOutput_ = child.output();
    return exit;
  }

  // Resumes into `store` and checks the finished store against the uninterrupted one.
  // `mustKeepTiles`: the interrupted run surely committed tiles, so the resumed one keeps some.
  static void resumeAndCompare(const std::string& store, bool mustKeepTiles = true) {
    const auto resumed = runCommand(preprocessLine(store, {"--resume", "--json"}));
    ASSERT_EQ(resumed.exitCode, 0) << resumed.output;
    lastOutput_ = resumed.output;
    const auto done = doneEvent(resumed.output);
    ASSERT_TRUE(done) << "no \"done\" event:\n" << resumed.output;
    RecordProperty("tiles_resumed", std::to_string(done->at("tiles_resumed").get<std::int64_t>()));
    if (mustKeepTiles) {
      EXPECT_GT(done->at("tiles_resumed").get<std::int64_t>(), 0)
          << "the resumed run started over instead of keeping the committed tiles";
    }
    EXPECT_FALSE(fs::exists(store + ".partial")) << "the partial store was not moved into place";
    EXPECT_FALSE(fs::exists(store + ".partial.old")) << "the salvaged store was left behind";
    expectSameAsReference(store);
  }

  // `store` verifies and holds the uninterrupted run's bricks, key for key and crc for crc.
  static void expectSameAsReference(const std::string& store) {
    const auto verified = runCommand(kinvisExecutable() + " info --verify " + shellQuote(store));
    EXPECT_EQ(verified.exitCode, 0) << verified.output;

    const StoreRecords expected = recordsOf(reference_);
    const StoreRecords actual = recordsOf(store);
    ASSERT_EQ(actual.bricks.size(), expected.bricks.size()) << "level count";
    for (std::size_t level = 0; level < expected.bricks.size(); ++level) {
      SCOPED_TRACE("level " + std::to_string(level));
      ASSERT_EQ(actual.bricks[level].size(), expected.bricks[level].size()) << "stored bricks";
      for (std::size_t row = 0; row < expected.bricks[level].size(); ++row) {
        EXPECT_EQ(actual.bricks[level][row].first, expected.bricks[level][row].first)
            << "key of index row " << row;
        EXPECT_EQ(actual.bricks[level][row].second, expected.bricks[level][row].second)
            << "crc32 of brick " << expected.bricks[level][row].first;
      }
      EXPECT_EQ(emptyKeys(actual.emptyRuns[level]), emptyKeys(expected.emptyRuns[level]));
    }
  }

  // Starts `kinvis preprocess` into `store` (with `extra`) and kills it with SIGKILL after
  // `seconds`; true when it was still running then.
  static bool killAfter(const std::string& store, const std::vector<std::string>& extra,
                        double seconds) {
    ChildProcess child(preprocessArguments(store, extra));
    const auto when = std::chrono::steady_clock::now() +
                      std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                          std::chrono::duration<double>(seconds));
    // Read the output up to the moment (a child blocked on a full pipe would not run).
    while (std::chrono::steady_clock::now() < when && child.readLine(when)) {
    }
    const bool running = ::kill(child.pid(), 0) == 0;
    child.sendSignal(SIGKILL);
    const ChildExit exit = child.wait();
    return running && exit.signal == SIGKILL;
  }

  static std::unique_ptr<testing::ScratchDir> dir_;
  static std::string raw_, reference_, lastOutput_, stoppedIn_;
  static double referenceSeconds_;
};
std::unique_ptr<testing::ScratchDir> Resume::dir_;
std::string Resume::raw_, Resume::reference_, Resume::lastOutput_, Resume::stoppedIn_;
double Resume::referenceSeconds_ = 0;

TEST_F(Resume, AfterSigkillNoStoreExistsAndResumeEqualsAnUninterruptedRun) {
  const std::string store = dir_->file("killed.kvs");
  const ChildExit exit = interrupt(store, SIGKILL, When::kAfterACommit);
  ASSERT_EQ(exit.signal, SIGKILL) << "exit code " << exit.exitCode
                                  << ": it finished before the kill; use a larger volume\n"
                                  << lastOutput_;
  RecordProperty("killed_in", stoppedIn_);

  EXPECT_FALSE(fs::exists(store)) << "a killed run left a file under the final name";
  EXPECT_TRUE(fs::exists(store + ".partial")) << "nothing was kept to resume from";
  const auto info = runCommand(kinvisExecutable() + " info " + shellQuote(store));
  EXPECT_EQ(info.exitCode, 3) << info.output;
  EXPECT_EQ(testing::kinvisMessageLines(info.output).size(), 1u) << info.output;

  resumeAndCompare(store);
}

TEST_F(Resume, SigintExits130WithOneLineKeepsThePartialStoreAndResumes) {
  const std::string store = dir_->file("interrupted.kvs");
  // As early as possible: a clean stop commits what it has written.
  const ChildExit exit = interrupt(store, SIGINT, When::kFirstProgress);
  EXPECT_EQ(exit.signal, 0) << "SIGINT should be handled, not fatal";
  EXPECT_EQ(exit.exitCode, 130) << lastOutput_;
  const std::vector<std::string> messages = testing::kinvisMessageLines(lastOutput_);
  ASSERT_EQ(messages.size(), 1u) << lastOutput_;
  // The one line names the store and says how to continue.
  EXPECT_NE(messages[0].find("cancelled"), std::string::npos) << messages[0];
  EXPECT_NE(messages[0].find(store), std::string::npos) << messages[0];
  EXPECT_NE(messages[0].find("--resume"), std::string::npos) << messages[0];
  // The stage that was running when the signal came must not be reported complete.
  std::string running;
  for (const nlohmann::json& event : jsonEvents(lastOutput_)) {
    if (event.at("event") == "progress") running = event.value("stage", "");
    if (event.at("event") == "stage_done" && event.value("stage", "") == running) running.clear();
  }
  EXPECT_FALSE(running.empty()) << "the interrupted stage was reported complete:\n" << lastOutput_;
  EXPECT_FALSE(doneEvent(lastOutput_)) << "an interrupted run reported \"done\"";

  EXPECT_FALSE(fs::exists(store)) << "an interrupted run left a file under the final name";
  ASSERT_TRUE(fs::exists(store + ".partial")) << "the partial store was not kept";

  resumeAndCompare(store);
}

// Issue 13: killed within moments of starting, a run left a 48-byte partial store that HDF5
// cannot open, and every --resume then failed on it ("STORE.partial.old: cannot open the
// store") and left two files. Nothing in it was committed, so --resume starts over, saying so,
// whether the unreadable file is the partial store or a salvage copy a killed resume left.
TEST_F(Resume, AnUnreadablePartialStoreIsStartedOverSayingSo) {
  const std::string referenceBytes = testing::readFile(reference_);
  for (const char* leftover : {".partial", ".partial.old"}) {
    SCOPED_TRACE(leftover);
    const std::string store = dir_->file(std::string("early") + leftover + ".kvs");
    testing::writeFile(store + leftover, referenceBytes.substr(0, 48));
    resumeAndCompare(store, /*mustKeepTiles=*/false);
    EXPECT_NE(lastOutput_.find("partial store cannot be read"), std::string::npos) << lastOutput_;
    EXPECT_NE(lastOutput_.find("starting from the beginning"), std::string::npos) << lastOutput_;
  }
}

// Issue 13's fault injection: SIGKILL at moments spread over a whole run (from its first
// milliseconds to its last), and in half the rounds SIGKILL again during the --resume that
// salvages it; the --resume after that always finishes into a store equal to an
// uninterrupted run's, brick for brick. The moments are drawn from a fixed seed. Rounds 1 and
// 4 run under a memory limit that cuts tiles narrower than a brick row (commits then come only
// at the ends of rows, after the row's coarse voxels are written), and their resumes, under
// the default limit, keep those tiles.
TEST_F(Resume, SigkillAtRandomMomentsAlwaysResumesToTheUninterruptedStore) {
  std::mt19937 random(13);
  std::uniform_real_distribution<double> moment(0.0, 1.0);
  constexpr int kRounds = 6;
  std::string moments;
  for (int round = 0; round < kRounds; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    const std::string store = dir_->file("fault-" + std::to_string(round) + ".kvs");
    // Spread over the run: round r draws from the r-th sixth of it, so the first rounds
    // kill before anything is committed and the last ones near the end.
    const double first = (round + moment(random)) / kRounds * referenceSeconds_;
    moments += (moments.empty() ? "" : " ") + std::to_string(first);
    std::vector<std::string> extra = {"-q"};
    if (round % 3 == 1) extra.insert(extra.end(), {"--threads", "2", "--memory-limit", "24M"});
    const bool killed = killAfter(store, extra, first);
    if (round % 2 == 1 && killed && (fs::exists(store + ".partial"))) {
      const double second = moment(random) * referenceSeconds_ * 0.5;
      moments += "+" + std::to_string(second);
      killAfter(store, {"-q", "--resume"}, second);
    }
    if (!killed) {
      // It finished first: the store is complete, and --resume has nothing to do.
      ASSERT_TRUE(fs::exists(store));
      continue;
    }
    if (fs::exists(store)) {
      // The kill came after the finished store was renamed into place, while the process
      // ended (round 5 here, one run in four): what is under the final name is then the whole
      // store, never part of one.
      EXPECT_FALSE(fs::exists(store + ".partial")) << "the store is in place and partial too";
      expectSameAsReference(store);
      if (HasFailure()) break;
      continue;
    }
    resumeAndCompare(store, /*mustKeepTiles=*/false);
    if (HasFailure()) break;
  }
  RecordProperty("kill_moments_s", moments);
}

}  // namespace
}  // namespace kinvis
