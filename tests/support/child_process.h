// A child process for end-to-end tests that must watch, signal or measure the program they run:
// fork/exec with stdout and stderr on one pipe, line reads with a deadline, and wait4 for the
// exit status and peak memory. (runCommand in test_support.h is enough when a test only needs
// the exit code and the output.)
#pragma once

#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace kinvis::testing {

struct ChildExit {
  int exitCode = -1;  // when it exited
  int signal = 0;     // when a signal ended it
  // ru_maxrss from wait4. Linux carries the forked test process's own high-water mark over
  // exec, so this is max(test process, child); tests compare it against a baseline measured
  // the same way.
  std::int64_t peakRssBytes = 0;
};

class ChildProcess {
 public:
  // Starts argv[0] (a path, not searched on PATH) with the given arguments.
  explicit ChildProcess(const std::vector<std::string>& argv);
  // Kills (SIGKILL) and reaps the child if it is still running.
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  // The next line of output (without its newline), waiting until `deadline`; nullopt when the
  // output ends or the deadline passes first.
  std::optional<std::string> readLine(std::chrono::steady_clock::time_point deadline);
  void sendSignal(int signal);
  // Reads the rest of the output, then reaps the child.
  ChildExit wait();
  // Everything the child wrote that has been read so far.
  const std::string& output() const { return output_; }

 private:
  // Reads what is available, waiting until `deadline`; false at the end of the output.
  bool readMore(std::chrono::steady_clock::time_point deadline);

  pid_t pid_ = -1;
  int outputFd_ = -1;
  bool reaped_ = false;
  std::string output_;
  std::size_t lineStart_ = 0;  // where the next unread line begins in output_
};

}  // namespace kinvis::testing
