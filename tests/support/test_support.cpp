#include "tests/support/test_support.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include "base/random.h"

namespace kinvis::testing {

ScratchDir::ScratchDir(const std::string& name) {
  path_ = std::filesystem::path(KINVIS_BINARY_DIR) / "test-scratch" /
          (name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(path_);
  std::filesystem::create_directories(path_);
}

ScratchDir::~ScratchDir() {
  std::error_code ignored;
  std::filesystem::remove_all(path_, ignored);
}

std::string scratchName(const std::string& prefix) {
  std::string name = prefix + "-" + ::testing::UnitTest::GetInstance()->current_test_info()->name();
  std::replace(name.begin(), name.end(), '/', '_');
  return name;
}

std::string cgalDataFile(const std::string& relative) {
  const auto path = std::filesystem::path(KINVIS_TEST_DATA_DIR) / relative;
  return std::filesystem::exists(path) ? path.string() : std::string();
}

std::string kinvisExecutable() {
  return std::string(KINVIS_BINARY_DIR) + "/app/kinvis";
}

CommandResult runCommand(const std::string& commandLine) {
  CommandResult result;
  const std::string full = commandLine + " 2>&1";
  FILE* pipe = ::popen(full.c_str(), "r");
  if (!pipe) throw std::runtime_error("popen failed for: " + commandLine);
  std::array<char, 4096> buffer;
  std::size_t got;
  while ((got = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0)
    result.output.append(buffer.data(), got);
  const int status = ::pclose(pipe);
  result.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return result;
}

std::string shellQuote(const std::string& text) {
  std::string quoted = "'";
  for (char c : text) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return quoted + "'";
}

std::vector<std::string> kinvisMessageLines(const std::string& output) {
  std::vector<std::string> lines;
  std::istringstream in(output);
  for (std::string line; std::getline(in, line);)
    if (line.starts_with("kinvis:")) lines.push_back(line);
  return lines;
}

void writeFile(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) throw std::runtime_error("cannot write " + path);
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream content;
  content << in.rdbuf();
  return content.str();
}

std::vector<Vec3f> pointsOnUnitSphere(std::size_t count, std::uint64_t seed) {
  CounterRandom random(seed, count, 0);
  std::vector<Vec3f> points(count);
  for (Vec3f& p : points) {
    const float z = random.uniform(-1, 1), angle = random.uniform(0, 2 * std::numbers::pi_v<float>);
    const float r = std::sqrt(std::max(0.0f, 1 - z * z));
    p = {r * std::cos(angle), r * std::sin(angle), z};
  }
  return points;
}

}  // namespace kinvis::testing
