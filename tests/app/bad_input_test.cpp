// Bad inputs, bad outputs and bad options, run through the real `kinvis` binary. The contract
// (STYLE.md practice 5, base/error.h): the documented exit code, exactly one "kinvis: ..." line
// that names the file and the problem, no crash, and nothing left behind in the output folder.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

#include "base/error.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

namespace fs = std::filesystem;
using testing::kinvisExecutable;
using testing::ScratchDir;
using testing::writeFile;

// Every case gets a scratch folder with in/ (inputs) and out/ (outputs).
void writeZeros(const fs::path& dir) {
  writeFile((dir / "in/a.raw").string(), std::string(1000, '\0'));
}

std::string floatBytes(const std::vector<float>& values) {
  std::string bytes(values.size() * sizeof(float), '\0');
  std::memcpy(bytes.data(), values.data(), bytes.size());
  return bytes;
}

// 10^3 floats, all 0.5 except one: voxel (7, 3, 5), (9, 9, 9) or (3, 0, 0).
void writeWithNan(const fs::path& dir) {
  std::vector<float> values(1000, 0.5f);
  values[(5 * 10 + 3) * 10 + 7] = std::numeric_limits<float>::quiet_NaN();
  writeFile((dir / "in/nan.raw").string(), floatBytes(values));
}
void writeWithInf(const fs::path& dir) {
  std::vector<float> values(1000, 0.5f);
  values[999] = std::numeric_limits<float>::infinity();
  writeFile((dir / "in/inf.raw").string(), floatBytes(values));
}
void writeWithNegativeInf(const fs::path& dir) {
  std::vector<float> values(1000, 0.5f);
  values[3] = -std::numeric_limits<float>::infinity();
  writeFile((dir / "in/ninf.raw").string(), floatBytes(values));
}
// 40^3 floats with a NaN at (38, 37, 36), far from the first tile, for a run that skips the
// value scan (--tf) and so meets the NaN while bricking level 0, with a partial store open.
void writeLateNan(const fs::path& dir) {
  std::vector<float> values(40 * 40 * 40);
  for (std::size_t i = 0; i < values.size(); ++i) values[i] = float(i % 97) / 97.0f;
  values[(36 * 40 + 37) * 40 + 38] = std::numeric_limits<float>::quiet_NaN();
  writeFile((dir / "in/late_nan.raw").string(), floatBytes(values));
  writeFile((dir / "in/late_nan.tf").string(), "0.5 0\n1 1\n");
}

// A 10^3 float NRRD with attached data, cut 1000 bytes short.
void writeTruncatedNrrd(const fs::path& dir) {
  const std::string header =
      "NRRD0004\ntype: float\ndimension: 3\nsizes: 10 10 10\nencoding: raw\nendian: little\n\n";
  writeFile((dir / "in/t.nrrd").string(), header + std::string(3000, '\0'));
}

// An INRIMAGE-4 header for 16^3 floats: 256 bytes, padded with newlines before "##}".
std::string inrHeader() {
  std::string header =
      "#INRIMAGE-4#{\nXDIM=16\nYDIM=16\nZDIM=16\nVDIM=1\nTYPE=float\nPIXSIZE=32 bits\nCPU=decm\n";
  header.resize(256 - 4, '\n');
  return header + "##}\n";
}
constexpr std::size_t kInrDataBytes = 16 * 16 * 16 * 4;

void writeTruncatedInr(const fs::path& dir) {
  writeFile((dir / "in/t.inr").string(), inrHeader() + std::string(kInrDataBytes / 2, '\0'));
}
void writeInrWithoutEndMarker(const fs::path& dir) {
  writeFile((dir / "in/h.inr").string(), inrHeader().substr(0, 200));
}
// A complete gzip stream whose content, an INR file, lacks half its voxels.
void writeTruncatedGzipInr(const fs::path& dir) {
  const std::string content = inrHeader() + std::string(kInrDataBytes / 2, '\0');
  const std::string path = (dir / "in/t.inr.gz").string();
  gzFile file = gzopen(path.c_str(), "wb");
  ASSERT_NE(file, nullptr) << path;
  ASSERT_EQ(gzwrite(file, content.data(), static_cast<unsigned>(content.size())),
            static_cast<int>(content.size()));
  ASSERT_EQ(gzclose(file), Z_OK);
}
void writeUnknownFormat(const fs::path& dir) {
  writeFile((dir / "in/volume.xyz").string(), std::string(1000, '\0'));
}
void writeNothing(const fs::path&) {}
void makeFolderOutput(const fs::path& dir) {
  writeZeros(dir);
  fs::create_directories(dir / "in/folder");
}

struct BadInputCase {
  const char* name;
  void (*prepare)(const fs::path& dir);
  // After "kinvis"; {in} and {out} stand for the case's input and output folders.
  const char* arguments;
  ExitCode exitCode;
  // Substrings of the one "kinvis:" line, with {in} and {out} as in `arguments`.
  std::vector<const char*> messageParts;
  // A file (relative to the scratch folder) made before the run that must be unchanged after.
  const char* preExisting = nullptr;
  bool unwritableOutput = false;
};
void PrintTo(const BadInputCase& c, std::ostream* out) {
  *out << c.name;
}

const std::vector<BadInputCase> kCases = {
    {"UnknownFormat",
     writeUnknownFormat,
     "preprocess {in}/volume.xyz -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/volume.xyz", "unknown volume format"}},
    {"RawSmallerThanDims",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 11 --type u8 -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/a.raw", "truncated", "1000 bytes", "1100"}},
    {"RawSmallerThanType",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u16 -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/a.raw", "truncated", "1000 bytes", "2000"}},
    {"RawLargerThanDims",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 9 --type u8 -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/a.raw", "1000 bytes does not match", "900 bytes expected"}},
    {"DimensionProductOverflows",
     writeZeros,
     "preprocess {in}/a.raw --dims 4294967296 4294967296 4294967296 --type u8 -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/a.raw", "product of the dimensions overflows"}},
    {"ZeroDimension",
     writeZeros,
     "preprocess {in}/a.raw --dims 0 10 10 --type u8 -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/a.raw", "dimension 0 along axis x"}},
    {"NanVoxel",
     writeWithNan,
     "preprocess {in}/nan.raw --dims 10 10 10 --type f32 -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/nan.raw", "NaN voxel at (7, 3, 5)"}},
    {"InfVoxel",
     writeWithInf,
     "preprocess {in}/inf.raw --dims 10 10 10 --type f32 -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/inf.raw", "infinite voxel at (9, 9, 9)"}},
    {"NegativeInfVoxel",
     writeWithNegativeInf,
     "preprocess {in}/ninf.raw --dims 10 10 10 --type f32 -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/ninf.raw", "infinite voxel at (3, 0, 0)"}},
    {"NanVoxelMetWhileBricking",
     writeLateNan,
     "preprocess {in}/late_nan.raw --dims 40 40 40 --type f32 --tf {in}/late_nan.tf -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/late_nan.raw", "NaN voxel at (38, 37, 36)"}},
    // Issue 12: raw options given with a file that describes itself, and a type without dims.
    {"DimsWithAHeaderFile",
     writeTruncatedNrrd,
     "preprocess {in}/t.nrrd --dims 10 10 10 --type f32 -o {out}/v.kvs",
     ExitCode::kUsage,
     {"{in}/t.nrrd describes its own dimensions and type", "--dims", "raw input only"}},
    {"TypeWithoutDims",
     writeZeros,
     "preprocess {in}/a.raw --type i16 -o {out}/v.kvs",
     ExitCode::kUsage,
     {"raw input needs --dims X Y Z and --type"}},
    {"TruncatedNrrd",
     writeTruncatedNrrd,
     "preprocess {in}/t.nrrd -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/t.nrrd", "truncated"}},
    {"TruncatedInr",
     writeTruncatedInr,
     "preprocess {in}/t.inr -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/t.inr", "truncated"}},
    {"InrHeaderCutShort",
     writeInrWithoutEndMarker,
     "preprocess {in}/h.inr -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/h.inr", "without its \"##}\" end marker"}},
    {"TruncatedGzipInr",
     writeTruncatedGzipInr,
     "preprocess {in}/t.inr.gz -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/t.inr.gz", "truncated"}},
    {"MissingRawFile",
     writeNothing,
     "preprocess {in}/missing.raw --dims 10 10 10 --type u8 -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/missing.raw", "cannot open", "No such file"}},
    {"MissingNrrdFile",
     writeNothing,
     "preprocess {in}/missing.nrrd -o {out}/v.kvs",
     ExitCode::kBadInput,
     {"{in}/missing.nrrd", "no such file"}},
    {"OutputFolderMissing",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 -o {out}/missing/v.kvs",
     ExitCode::kOutput,
     {"{out}/missing/v.kvs", "the output folder does not exist"}},
    // Issue 12: a compressed input is spooled beside the output; a missing output folder is
    // named as such before the input is read, not blamed on the spool.
    {"GzipInputOutputFolderMissing",
     writeTruncatedGzipInr,
     "preprocess {in}/t.inr.gz -o {out}/missing/v.kvs",
     ExitCode::kOutput,
     {"{out}/missing/v.kvs", "the output folder does not exist"}},
    {"OutputFolderUnwritable",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 -o {out}/v.kvs",
     ExitCode::kOutput,
     {"{out}/v.kvs", "the output folder is not writable"},
     nullptr,
     true},
    {"OutputExistsWithoutForce",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 -o {out}/v.kvs",
     ExitCode::kOutput,
     {"{out}/v.kvs", "already exists", "--force"},
     "out/v.kvs"},
    // --force must not remove a folder that stands where the store should go.
    {"OutputIsAFolderEvenWithForce",
     makeFolderOutput,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 -o {in}/folder --force",
     ExitCode::kOutput,
     {"{in}/folder", "the output is a folder"},
     "in/folder/keep.txt"},
    {"MemoryLimitNotANumber",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 -o {out}/v.kvs --memory-limit lots",
     ExitCode::kUsage,
     {"not a byte size", "'lots'"}},
    {"MemoryLimitUnknownUnit",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 -o {out}/v.kvs --memory-limit 12Q",
     ExitCode::kUsage,
     {"unknown size unit", "'12Q'"}},
    {"MemoryLimitZero",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 -o {out}/v.kvs --memory-limit 0",
     ExitCode::kUsage,
     {"out of range", "'0'"}},
    {"MemoryLimitTooSmall",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 -o {out}/v.kvs --memory-limit 1K",
     ExitCode::kResources,
     {"{in}/a.raw", "--memory-limit", "too small", "allow at least"}},
    // Issue 13: an output that is the input, a --force over a file that is no store, an empty
    // output name: refused before any work, the file untouched.
    {"OutputIsTheInput",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 -o {in}/a.raw --force",
     ExitCode::kOutput,
     {"{in}/a.raw", "the output is the input file"},
     "in/a.raw"},
    {"ForceOverAFileThatIsNoStore",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 -o {out}/notes.txt --force",
     ExitCode::kOutput,
     {"{out}/notes.txt", "is not a kinvis store; --force replaces only a store"},
     "out/notes.txt"},
    {"EmptyOutputName",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 -o ''",
     ExitCode::kUsage,
     {"-o: the output name is empty"}},
    // Issue 13: a negative non-finite value is a value, refused by name, not an option.
    {"NegativeInfinityAfterAnOption",
     writeZeros,
     "preprocess {in}/a.raw --dims 10 10 10 --type u8 --origin nan -inf -inf -o {out}/v.kvs",
     ExitCode::kUsage,
     {"--origin: -inf is not a finite number"}},
    {"InfoOnANonStore",
     writeZeros,
     "info {in}/a.raw",
     ExitCode::kBadInput,
     {"{in}/a.raw", "not an HDF5 file"}},
    {"InfoOnAMissingStore",
     writeNothing,
     "info {out}/missing.kvs",
     ExitCode::kBadInput,
     {"{out}/missing.kvs", "no such file"}},
};

std::string substitute(std::string text, const fs::path& dir) {
  for (const auto& [name, folder] : {std::pair{"{in}", "in"}, std::pair{"{out}", "out"}})
    for (std::size_t at; (at = text.find(name)) != std::string::npos;)
      text.replace(at, std::strlen(name), (dir / folder).string());
  return text;
}

// Files and folders under `dir`, relative to it.
std::vector<std::string> entriesUnder(const fs::path& dir) {
  std::vector<std::string> entries;
  for (const auto& entry : fs::recursive_directory_iterator(dir))
    entries.push_back(fs::relative(entry.path(), dir).string());
  return entries;
}

class BadInput : public ::testing::TestWithParam<BadInputCase> {};

TEST_P(BadInput, FailsWithItsExitCodeAndOneLineAndLeavesNothing) {
  const BadInputCase& c = GetParam();
  const ScratchDir scratch(std::string("bad-input-") + c.name);
  // Root writes through permission bits, so as root an unwritable-output case runs kinvis as
  // nobody, from a copy in a folder nobody can reach (the checkout may be in one it cannot).
  const bool asNobody = c.unwritableOutput && ::geteuid() == 0;
  std::string program = kinvisExecutable();
  fs::path dir = scratch.path();
  if (asNobody) {
    dir = fs::temp_directory_path() / ("kinvis-bad-input-" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    fs::permissions(dir, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec |
                             fs::perms::others_read | fs::perms::others_exec);
    fs::create_directories(dir / "bin");
    fs::copy_file(program, dir / "bin/kinvis");
    // Under ASan, nobody may not reach the checkout's LeakSanitizer suppressions, and ASan
    // stops on a file it cannot open: this one run goes without leak checking.
    program =
        "env LSAN_OPTIONS= ASAN_OPTIONS=detect_leaks=0 setpriv --reuid=65534 "
        "--regid=65534 --clear-groups " +
        (dir / "bin/kinvis").string();
  }
  struct RemoveAfter {
    fs::path path;
    ~RemoveAfter() {
      std::error_code ignored;
      if (!path.empty()) fs::remove_all(path, ignored);
    }
  } removeAfter{asNobody ? dir : fs::path()};
  fs::create_directories(dir / "in");
  fs::create_directories(dir / "out");
  c.prepare(dir);
  if (::testing::Test::HasFatalFailure()) return;

  const std::string preExistingContent = "not a kinvis store\n";
  if (c.preExisting) writeFile((dir / c.preExisting).string(), preExistingContent);
  if (c.unwritableOutput && !asNobody) {
    ASSERT_EQ(::chmod((dir / "out").c_str(), 0555), 0);
    const std::string probe = (dir / "out/probe").string();
    if (std::FILE* file = std::fopen(probe.c_str(), "w")) {
      std::fclose(file);
      fs::remove(probe);
      ::chmod((dir / "out").c_str(), 0755);
      GTEST_SKIP() << "permission bits do not stop this process from writing (it runs as root "
                      "or with CAP_DAC_OVERRIDE), so an unwritable folder cannot be made here";
    }
  }

  if (asNobody) {
    ASSERT_EQ(::chmod((dir / "out").c_str(), 0555), 0);
  }
  const std::string command = program + " " + substitute(c.arguments, dir);
  const testing::CommandResult result = testing::runCommand(command);
  if (c.unwritableOutput) ::chmod((dir / "out").c_str(), 0755);
  SCOPED_TRACE(command + "\n" + result.output);

  EXPECT_LT(result.exitCode, 128) << "killed by a signal";
  EXPECT_EQ(result.exitCode, static_cast<int>(c.exitCode));
  const std::vector<std::string> messages = testing::kinvisMessageLines(result.output);
  ASSERT_EQ(messages.size(), 1u) << "expected exactly one line starting with \"kinvis:\"";
  for (const char* part : c.messageParts)
    EXPECT_NE(messages[0].find(substitute(part, dir)), std::string::npos)
        << "the message lacks \"" << substitute(part, dir) << "\"";

  if (c.preExisting) {
    ASSERT_TRUE(fs::is_regular_file(dir / c.preExisting)) << c.preExisting << " was removed";
    EXPECT_EQ(testing::readFile((dir / c.preExisting).string()), preExistingContent)
        << c.preExisting << " was changed";
  }
  // Nothing is left behind: no store, no .partial, no spool or scratch file.
  for (const char* folder : {"in", "out"})
    for (const std::string& entry : entriesUnder(dir / folder)) {
      const std::string path = std::string(folder) + "/" + entry;
      if (c.preExisting && (path == c.preExisting || fs::path(c.preExisting).parent_path() == path))
        continue;
      EXPECT_EQ(entry.find(".partial"), std::string::npos) << path << " was left behind";
      EXPECT_FALSE(entry.ends_with(".kvs")) << path << " was left behind";
      if (std::string(folder) == "out") ADD_FAILURE() << path << " was left in the output folder";
    }
}

INSTANTIATE_TEST_SUITE_P(Cases, BadInput, ::testing::ValuesIn(kCases),
                         [](const auto& testCase) { return std::string(testCase.param.name); });

// Issue 13: as root, --force once replaced the device node /dev/full with a store. A special
// file is never replaced, by preprocess or by render.
// Issue 17: started as several processes by an MPI launcher or srun, preprocess refuses in every
// one of them before writing anything (each would write the same store).
TEST(BadInvocation, PreprocessUnderSeveralProcessesRefusesAndWritesNothing) {
  const ScratchDir scratch("bad-invocation-mpi");
  writeFile(scratch.file("a.raw"), std::string(1000, '\0'));
  for (const char* launcher : {"OMPI_COMM_WORLD_SIZE=2", "PMI_SIZE=3", "SLURM_STEP_NUM_TASKS=4"}) {
    SCOPED_TRACE(launcher);
    const auto run = testing::runCommand(
        std::string("env ") + launcher + " " + kinvisExecutable() + " preprocess " +
        scratch.file("a.raw") + " --dims 10 10 10 --type u8 -o " + scratch.file("a.kvs") + " 2>&1");
    EXPECT_EQ(run.exitCode, static_cast<int>(ExitCode::kUsage)) << run.output;
    EXPECT_NE(run.output.find("processes (mpirun or srun)"), std::string::npos) << run.output;
    EXPECT_EQ(std::count(run.output.begin(), run.output.end(), '\n'), 1) << run.output;
    EXPECT_FALSE(fs::exists(scratch.file("a.kvs")));
    EXPECT_FALSE(fs::exists(scratch.file("a.kvs.partial")));
  }
  // One process of one (a single-rank mpirun; a batch job's allocation of eight tasks, in
  // which the script runs once) preprocesses as usual.
  const auto single =
      testing::runCommand("env OMPI_COMM_WORLD_SIZE=1 SLURM_NTASKS=8 " + kinvisExecutable() +
                          " preprocess " + scratch.file("a.raw") +
                          " --dims 10 10 10 --type u8 -q -o " + scratch.file("a.kvs") + " 2>&1");
  EXPECT_EQ(single.exitCode, 0) << single.output;
}

TEST(BadOutput, ForceNeverReplacesADeviceNode) {
  if (!fs::exists("/dev/full")) GTEST_SKIP() << "no /dev/full here";
  const ScratchDir scratch("bad-output-device");
  writeFile(scratch.file("a.raw"), std::string(1000, '\0'));
  const auto preprocess =
      testing::runCommand(kinvisExecutable() + " preprocess " + scratch.file("a.raw") +
                          " --dims 10 10 10 --type u8 -o /dev/full --force 2>&1");
  EXPECT_EQ(preprocess.exitCode, static_cast<int>(ExitCode::kOutput)) << preprocess.output;
  EXPECT_NE(preprocess.output.find("/dev/full: is not a regular file"), std::string::npos)
      << preprocess.output;
  const auto render =
      testing::runCommand(kinvisExecutable() + " render --frames 1 -o /dev/full --force 2>&1");
  EXPECT_EQ(render.exitCode, static_cast<int>(ExitCode::kOutput)) << render.output;
  EXPECT_TRUE(fs::is_character_file("/dev/full"));
}

// Issue 13: files found by flipping bytes of the fuzz seeds that stall or crash the library
// reading them (tests/data/hostile/). kinvis reads them in a reader process: one line, exit 3,
// nothing left, within the reader's deadline (shortened here by KINVIS_READER_SECONDS).
struct HostileFile {
  const char* file;   // under tests/data/hostile/
  const char* input;  // the file as the command line names it ({} is its copy's path)
  std::vector<const char*> messageParts;
};

void PrintTo(const HostileFile& c, std::ostream* out) {
  *out << c.file;
}

class HostileInput : public ::testing::TestWithParam<HostileFile> {};

TEST_P(HostileInput, IsOneLineNamingTheLibraryAndLeavesNothing) {
  const HostileFile& c = GetParam();
  const ScratchDir scratch("hostile-input");
  const fs::path copy = scratch.path() / c.file;
  fs::copy_file(fs::path(KINVIS_SOURCE_DIR) / "tests/data/hostile" / c.file, copy);
  std::string input = c.input;
  input.replace(input.find("{}"), 2, copy.string());
  fs::create_directories(scratch.path() / "out");
  const auto start = std::chrono::steady_clock::now();
  const auto result =
      testing::runCommand("KINVIS_READER_SECONDS=2 " + kinvisExecutable() + " preprocess " + input +
                          " -o " + (scratch.path() / "out/s.kvs").string());
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  SCOPED_TRACE(result.output);
  EXPECT_EQ(result.exitCode, static_cast<int>(ExitCode::kBadInput));
  EXPECT_LT(seconds, 30.0);
  const std::vector<std::string> messages = testing::kinvisMessageLines(result.output);
  ASSERT_EQ(messages.size(), 1u);
  for (const char* part : c.messageParts)
    EXPECT_NE(messages[0].find(part), std::string::npos) << "the message lacks \"" << part << "\"";
  EXPECT_TRUE(entriesUnder(scratch.path() / "out").empty()) << "the output folder is not empty";
}

const HostileFile kHostileFiles[] = {
    {"vdb-byte-464-set-to-127-stalls-openvdb.vdb",
     "{}",
     {"vdb-byte-464", "OpenVDB did not finish within 2.0 s", "vdb_print"}},
};

INSTANTIATE_TEST_SUITE_P(Files, HostileInput, ::testing::ValuesIn(kHostileFiles),
                         [](const auto& testCase) {
                           std::string name = testCase.param.file;
                           name = name.substr(0, name.find('.'));
                           for (char& c : name)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return name;
                         });

}  // namespace
}  // namespace kinvis
