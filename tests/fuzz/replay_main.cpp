// kinvis_fuzz_replay TARGET PATH...: every file under each PATH (a file or a folder) through the
// target, in name order, as libFuzzer would run it. The normal test suite replays the seed
// corpus and every regression input this way (tests/fuzz/CMakeLists.txt), so an input that
// once crashed stays fixed. Exit 0 when every input was accepted or rejected cleanly; a
// finding aborts, as under libFuzzer.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "tests/fuzz/fuzz_targets.h"

namespace fs = std::filesystem;

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: kinvis_fuzz_replay TARGET PATH...\ntargets:");
    for (const auto& target : kinvis::fuzz::targets())
      std::fprintf(stderr, " %.*s", static_cast<int>(target.name.size()), target.name.data());
    std::fprintf(stderr, "\n");
    return 2;
  }
  const kinvis::fuzz::Target* target = kinvis::fuzz::findTarget(argv[1]);
  if (target == nullptr) {
    std::fprintf(stderr, "kinvis_fuzz_replay: no target called %s\n", argv[1]);
    return 2;
  }
  kinvis::fuzz::initialize();
  std::vector<fs::path> inputs;
  for (int i = 2; i < argc; ++i) {
    const fs::path path(argv[i]);
    if (fs::is_directory(path)) {
      for (const auto& entry : fs::recursive_directory_iterator(path))
        if (entry.is_regular_file()) inputs.push_back(entry.path());
    } else if (fs::is_regular_file(path)) {
      inputs.push_back(path);
    } else if (!fs::exists(path)) {
      continue;  // no regressions found yet
    }
  }
  std::sort(inputs.begin(), inputs.end());
  if (inputs.empty()) {
    std::fprintf(stderr, "kinvis_fuzz_replay: no inputs under the given paths\n");
    return 2;
  }
  int accepted = 0;
  for (const fs::path& input : inputs) {
    std::ifstream in(input, std::ios::binary);
    const std::vector<char> bytes{std::istreambuf_iterator<char>(in),
                                  std::istreambuf_iterator<char>()};
    std::fprintf(stderr, "%s\n", input.c_str());
    const auto* data = reinterpret_cast<const std::uint8_t*>(bytes.data());
    if (target->run(data, bytes.size()) == kinvis::fuzz::Outcome::kAccepted) ++accepted;
  }
  std::printf("%s: replayed %zu inputs (%d accepted, %zu rejected cleanly)\n", argv[1],
              inputs.size(), accepted, inputs.size() - static_cast<std::size_t>(accepted));
  return 0;
}
