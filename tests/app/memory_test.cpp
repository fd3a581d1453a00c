// --memory-limit is a bound on the real process: `kinvis preprocess` of a 512^3 u16 volume
// (256 MiB of voxels) under --memory-limit 32M peaks, by the kernel's count (wait4's ru_maxrss),
// below 32 MiB plus the fixed cost of the program itself, and below the same run under 2G; and
// the limit changes how the work is cut, not the store it writes.
#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include "formats/store.h"
#include "tests/support/child_process.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

using testing::ChildExit;
using testing::ChildProcess;
using testing::kinvisExecutable;
using testing::runCommand;
using testing::shellQuote;

constexpr std::int64_t kMiB = std::int64_t(1) << 20;
// What `kinvis preprocess` costs whatever the job: code and libraries (OpenVDB, HDF5, TBB),
// TBB's worker stacks, HDF5's caches. Measured on the 2-core development machine (the kind CI
// runs on): `kinvis --version` peaks at 42 MiB, `kinvis preprocess` of a 16^3 volume at 46 MiB;
// the rest of the 64 MiB is headroom for the allocator's per-thread arenas. The test asserts
// that the 16^3 baseline stays below this, so the constant cannot silently become a loophole.
constexpr std::int64_t kFixedOverhead = 64 * kMiB;
constexpr std::int64_t kLimit = 32 * kMiB;

double mib(std::int64_t bytes) {
  return double(bytes) / double(kMiB);
}

// The test process's own resident size: a forked child starts with it, and Linux keeps that
// in ru_maxrss across exec, so it must stay below what is measured.
std::int64_t selfResidentBytes() {
  std::ifstream status("/proc/self/status");
  for (std::string line; std::getline(status, line);)
    if (line.starts_with("VmRSS:")) return std::stoll(line.substr(6)) * 1024;
  return 0;
}

// Runs kinvis with `arguments` to the end; fails the test unless it exits 0.
ChildExit runMeasured(const std::vector<std::string>& arguments) {
  std::vector<std::string> argv = {kinvisExecutable()};
  argv.insert(argv.end(), arguments.begin(), arguments.end());
  ChildProcess child(argv);
  const ChildExit exit = child.wait();
  EXPECT_EQ(exit.exitCode, 0) << child.output();
  EXPECT_EQ(exit.signal, 0) << child.output();
  return exit;
}

std::vector<std::pair<std::uint64_t, std::array<std::uint32_t, store::kFieldCount>>> bricksOf(
    const std::string& path) {
  std::vector<std::pair<std::uint64_t, std::array<std::uint32_t, store::kFieldCount>>> bricks;
  const auto reader = store::StoreReader::open(path);
  for (int level = 0; level < static_cast<int>(reader->metadata().levels.size()); ++level)
    for (const store::BrickRecord& record : reader->readIndex(level, 0, reader->indexRows(level)))
      bricks.emplace_back(record.key, record.crc32);
  return bricks;
}

TEST(MemoryLimit, BoundsThePeakResidentSizeOfAReal512CubedRun) {
#if defined(__SANITIZE_ADDRESS__)
  // Under ASan the measured kinvis carries shadow memory (an eighth of everything mapped),
  // redzones and a 256 MiB quarantine of freed blocks, so its resident size says nothing about
  // kinvis's own; the plain build checks the bound (scripts/sanitize.sh runs this suite).
  GTEST_SKIP() << "resident-size bound not meaningful under AddressSanitizer";
#endif
  const testing::ScratchDir dir("memory");
  const std::string tiny = dir.file("tiny.raw"), large = dir.file("large.raw");
  for (const auto& [path, size] : {std::pair{tiny, "16x16x16"}, std::pair{large, "512x512x512"}}) {
    const auto generated = runCommand(kinvisExecutable() + " generate --shape blobs --type u16 -q" +
                                      " --size " + size + " -o " + shellQuote(path));
    ASSERT_EQ(generated.exitCode, 0) << generated.output;
  }
  const std::int64_t self = selfResidentBytes();

  const ChildExit baseline = runMeasured({"preprocess", tiny, "--dims", "16", "16", "16", "--type",
                                          "u16", "-q", "-o", dir.file("tiny.kvs")});
  RecordProperty("baseline_peak_mib", std::to_string(mib(baseline.peakRssBytes)));
  ASSERT_LT(self, baseline.peakRssBytes)
      << "the test process (" << mib(self) << " MiB) is larger than what it measures";
  EXPECT_LT(baseline.peakRssBytes, kFixedOverhead)
      << "the fixed cost grew to " << mib(baseline.peakRssBytes) << " MiB; re-measure it";

  const std::vector<std::string> job = {"preprocess", large,    "--dims", "512", "512",
                                        "512",        "--type", "u16",    "-q"};
  auto withLimit = [&](const std::string& limit, const std::string& output) {
    std::vector<std::string> arguments = job;
    arguments.insert(arguments.end(), {"--memory-limit", limit, "-o", output});
    return arguments;
  };
  const std::string bounded = dir.file("bounded.kvs"), roomy = dir.file("roomy.kvs");
  const ChildExit limited = runMeasured(withLimit("32M", bounded));
  const ChildExit generous = runMeasured(withLimit("2G", roomy));
  RecordProperty("limited_peak_mib", std::to_string(mib(limited.peakRssBytes)));
  RecordProperty("generous_peak_mib", std::to_string(mib(generous.peakRssBytes)));

  EXPECT_LT(limited.peakRssBytes, kLimit + kFixedOverhead)
      << "--memory-limit 32M peaked at " << mib(limited.peakRssBytes) << " MiB (baseline "
      << mib(baseline.peakRssBytes) << " MiB)";
  EXPECT_LT(limited.peakRssBytes, generous.peakRssBytes)
      << "32M: " << mib(limited.peakRssBytes) << " MiB, 2G: " << mib(generous.peakRssBytes)
      << " MiB; the limit does not bound anything";

  // Smaller tiles, same bricks.
  EXPECT_EQ(bricksOf(bounded), bricksOf(roomy));
}

}  // namespace
}  // namespace kinvis
