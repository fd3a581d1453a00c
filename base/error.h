// Typed errors for bad user input, bad files and unusable outputs (STYLE.md practice 5).
// Library code throws these; only app/main.cpp turns them into one line on stderr and an
// exit code. Broken invariants use KINVIS_CHECK (base/check.h) instead.
#pragma once

#include <stdexcept>
#include <string>

namespace kinvis {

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
class Error : public std::runtime_error {
 public:
  Error(ExitCode code, std::string what, std::string where = {}, std::string hint = {});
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
