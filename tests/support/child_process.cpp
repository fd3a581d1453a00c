#include "tests/support/child_process.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace kinvis::testing {

ChildProcess::ChildProcess(const std::vector<std::string>& argv) {
  if (argv.empty()) throw std::invalid_argument("ChildProcess needs a program");
  // Built before fork: the child may only call async-signal-safe functions.
  std::vector<char*> args;
  for (const std::string& arg : argv) args.push_back(const_cast<char*>(arg.c_str()));
  args.push_back(nullptr);
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0)
    throw std::runtime_error(std::string("pipe2: ") + std::strerror(errno));
  pid_ = ::fork();
  if (pid_ < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    throw std::runtime_error(std::string("fork: ") + std::strerror(errno));
  }
  if (pid_ == 0) {
    ::dup2(fds[1], STDOUT_FILENO);
    ::dup2(fds[1], STDERR_FILENO);
    const int devNull = ::open("/dev/null", O_RDONLY);
    if (devNull >= 0) ::dup2(devNull, STDIN_FILENO);
    ::execv(args[0], args.data());
    constexpr char kFailed[] = "exec failed\n";
    [[maybe_unused]] const ssize_t ignored = ::write(STDERR_FILENO, kFailed, sizeof kFailed - 1);
    ::_exit(127);
  }
  ::close(fds[1]);
  outputFd_ = fds[0];
}

ChildProcess::~ChildProcess() {
  if (!reaped_ && pid_ > 0) {
    ::kill(pid_, SIGKILL);
    int status = 0;
    ::waitpid(pid_, &status, 0);
  }
  if (outputFd_ >= 0) ::close(outputFd_);
}

bool ChildProcess::readMore(std::chrono::steady_clock::time_point deadline) {
  if (outputFd_ < 0) return false;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return true;
    pollfd fd{outputFd_, POLLIN, 0};
    const int ready = ::poll(&fd, 1, static_cast<int>(std::min<std::int64_t>(left.count(), 1000)));
    if (ready < 0 && errno == EINTR) continue;
    if (ready < 0) throw std::runtime_error(std::string("poll: ") + std::strerror(errno));
    if (ready == 0) continue;
    std::array<char, 4096> buffer;
    const ssize_t got = ::read(outputFd_, buffer.data(), buffer.size());
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) {
      ::close(outputFd_);
      outputFd_ = -1;
      return false;
    }
    output_.append(buffer.data(), static_cast<std::size_t>(got));
    return true;
  }
}

std::optional<std::string> ChildProcess::readLine(std::chrono::steady_clock::time_point deadline) {
  for (;;) {
    const std::size_t newline = output_.find('\n', lineStart_);
    if (newline != std::string::npos) {
      std::string line = output_.substr(lineStart_, newline - lineStart_);
      lineStart_ = newline + 1;
      return line;
    }
    if (std::chrono::steady_clock::now() >= deadline || !readMore(deadline)) return std::nullopt;
  }
}

void ChildProcess::sendSignal(int signal) {
  if (!reaped_ && ::kill(pid_, signal) != 0)
    throw std::runtime_error(std::string("kill: ") + std::strerror(errno));
}

ChildExit ChildProcess::wait() {
  ChildExit exit;
  if (reaped_) throw std::logic_error("ChildProcess::wait called twice");
  while (readMore(std::chrono::steady_clock::time_point::max())) {
  }
  int status = 0;
  rusage usage{};
  while (::wait4(pid_, &status, 0, &usage) < 0) {
    if (errno != EINTR) throw std::runtime_error(std::string("wait4: ") + std::strerror(errno));
  }
  reaped_ = true;
  if (WIFEXITED(status)) exit.exitCode = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) exit.signal = WTERMSIG(status);
  exit.peakRssBytes = static_cast<std::int64_t>(usage.ru_maxrss) * 1024;  // Linux: KiB
  return exit;
}

}  // namespace kinvis::testing
