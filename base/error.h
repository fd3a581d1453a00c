// Typed errors for bad user input, bad files and unusable outputs (STYLE.md practice 5).
// Library code throws these; only app/main.cpp turns them into one line on stderr and an
// exit code. Broken invariants use KINVIS_CHECK (base/check.h) instead.
#pragma once

#include <functional>
#include <stdexcept>
#include <string>
#include <string_view>

namespace kinvis {

// Library messages name the options of a job as {name} ("pass {force} to replace it",
// "raise {cache.budget}"): the library knows the option, not how a program spells it. A
// program says how (`kinvis` writes --force and --cache-budget); without one, an option reads
// `force`.
using OptionSpelling = std::function<std::string(std::string_view option)>;
std::string spellOptions(std::string_view text, const OptionSpelling& spell = {});

// Process exit codes, documented in README.md ("Exit codes"). Tests assert them.
enum class ExitCode : int {
  kOk = 0,
  kInternal = 1,   // a bug: an invariant check failed or an unexpected exception escaped
  kUsage = 2,      // bad command line
  kBadInput = 3,   // the input file is missing, unreadable, malformed, truncated or holds NaN/Inf
  kOutput = 4,     // the output exists (without --force) or cannot be written
  kResources = 5,  // the job cannot fit the given memory limit, or the disk is full
  kCancelled = 130,
};

// what: the problem; where: the file (and offset, brick, ...) it concerns; hint: what to do.
// what() is the line with options spelled `name`; message() spells them a program's way.
class Error : public std::runtime_error {
 public:
  Error(ExitCode code, std::string what, std::string where = {}, std::string hint = {});
  std::string message(const OptionSpelling& spell) const;
  ExitCode code() const { return code_; }
  const std::string& problem() const { return problem_; }
  const std::string& where() const { return where_; }
  const std::string& hint() const { return hint_; }

 private:
  ExitCode code_;
  std::string problem_, where_, hint_;
};

struct InputError : Error {
  InputError(std::string what, std::string where = {}, std::string hint = {})
      : Error(ExitCode::kBadInput, std::move(what), std::move(where), std::move(hint)) {}
};
struct OutputError : Error {
  OutputError(std::string what, std::string where = {}, std::string hint = {})
      : Error(ExitCode::kOutput, std::move(what), std::move(where), std::move(hint)) {}
};
struct ResourceError : Error {
  ResourceError(std::string what, std::string where = {}, std::string hint = {})
      : Error(ExitCode::kResources, std::move(what), std::move(where), std::move(hint)) {}
};
struct UsageError : Error {
  UsageError(std::string what, std::string hint = {})
      : Error(ExitCode::kUsage, std::move(what), {}, std::move(hint)) {}
};
struct CancelledError : Error {
  explicit CancelledError(std::string where = {}, std::string hint = {})
      : Error(ExitCode::kCancelled, "cancelled", std::move(where), std::move(hint)) {}
};

// errno as text, for messages about system calls.
std::string systemErrorText(int errnum);

}  // namespace kinvis
