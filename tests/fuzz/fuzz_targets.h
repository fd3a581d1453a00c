// The fuzz targets (issue 13): each hands one byte sequence to one of kinvis's readers, as a
// file, and lets through only what a bad input may cause: an InputError or a ResourceError.
// Anything else (another exception, a crash, a sanitizer report, a hang) is a finding.
//
// The same targets serve three callers: libFuzzer (tests/fuzz/fuzz_main.cpp, the `fuzz`
// preset), the replay of the corpus and of every input a campaign found (kinvis_fuzz_replay, in
// the normal test suite), and the seed writer that makes tests/fuzz/corpus/ (fuzz_seeds_test.cpp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace kinvis::fuzz {

enum class Outcome { kAccepted, kRejected };

struct Target {
  std::string_view name;         // the corpus folder's name
  std::string_view description;  // for --help and the README
  Outcome (*run)(const std::uint8_t* data, std::size_t size);
};

// Every target, in a fixed order.
const std::vector<Target>& targets();
// The target called `name`, or nullptr.
const Target* findTarget(std::string_view name);

// Before the first input: quiet the libraries' own error printing, and have them read in this
// process (KINVIS_ISOLATION=off, base/isolated_worker.h), so their crashes reach the fuzzer.
void initialize();

}  // namespace kinvis::fuzz
