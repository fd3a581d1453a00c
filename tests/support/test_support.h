// Helpers shared by the test binaries: scratch folders, CGAL's sample data, running kinvis.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "base/vec.h"

namespace kinvis::testing {

// A fresh empty folder under the build tree, removed when the object goes away.
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& name);
  ~ScratchDir();
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

// A ScratchDir name for the running test, "<prefix>-<test name>", so each test writes in its own
// folder; the '/' of a parameterized test's name becomes '_', keeping the name one folder.
std::string scratchName(const std::string& prefix);

// Names each test of an INSTANTIATE_TEST_SUITE_P after the `name` of its case, instead of a
// number: INSTANTIATE_TEST_SUITE_P(Prefix, Suite, ::testing::ValuesIn(kCases), NameOfCase()).
struct NameOfCase {
  template <typename TestParamInfo>
  std::string operator()(const TestParamInfo& info) const {
    return std::string(info.param.name);
  }
};

// Path of a file in CGAL's sample data (Debian libcgal-demo), e.g. "images/skull_2.9.inr".
// Empty when the data is not installed.
std::string cgalDataFile(const std::string& relative);

// The kinvis executable in the build tree.
std::string kinvisExecutable();

struct CommandResult {
  int exitCode = -1;
  std::string output;  // stdout and stderr together
};
// Runs a shell command line and captures its output and exit code.
CommandResult runCommand(const std::string& commandLine);

// `text` in single quotes for a shell command line.
std::string shellQuote(const std::string& text);
// The lines of a command's output that start with "kinvis:": the one-line error messages.
std::vector<std::string> kinvisMessageLines(const std::string& output);

// The message of the ErrorType that `action` throws; a test failure (and "") when it throws none.
template <typename ErrorType>
std::string messageOf(const std::function<void()>& action) {
  try {
    action();
  } catch (const ErrorType& error) {
    return error.what();
  }
  ADD_FAILURE() << "no error thrown";
  return {};
}

void writeFile(const std::string& path, const std::string& bytes);
std::string readFile(const std::string& path);

// `count` points uniformly at random on the unit sphere, from `seed` (as particles on a
// surface, for neighbour-search tests).
std::vector<Vec3f> pointsOnUnitSphere(std::size_t count, std::uint64_t seed);

}  // namespace kinvis::testing
