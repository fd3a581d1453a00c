#include "base/isolated_worker.h"

#include <poll.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>
#include <thread>
#include <vector>

#include "base/check.h"
#include "base/error.h"
#include "base/interrupt.h"
#include "base/wire_bytes.h"

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define KINVIS_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || \
    __has_feature(memory_sanitizer)
#define KINVIS_SANITIZED 1
#endif
#endif

namespace kinvis {
namespace {

using Clock = std::chrono::steady_clock;

// A frame is a tag byte, a 64-bit length and that many bytes. The parent's requests are tagged
// 'Q'; the child answers 'A' (the answer), 'E' (an Error: code and three texts), 'M' (out of
// memory) or 'X' (any other exception: its what()).
struct FrameHeader {
  char tag;
  std::uint64_t length;
};
constexpr std::size_t kHeaderBytes = 1 + sizeof(std::uint64_t);

bool sendAll(int fd, const char* data, std::size_t size) {
  while (size > 0) {
    const ssize_t sent = ::send(fd, data, size, MSG_NOSIGNAL);
    if (sent < 0 && errno == EINTR) continue;
    if (sent <= 0) return false;
    data += sent;
    size -= static_cast<std::size_t>(sent);
  }
  return true;
}

bool sendFrame(int fd, char tag, std::string_view payload) {
  char header[kHeaderBytes];
  header[0] = tag;
  const std::uint64_t length = payload.size();
  std::memcpy(header + 1, &length, sizeof length);
  return sendAll(fd, header, sizeof header) && sendAll(fd, payload.data(), payload.size());
}

enum class Received { kAll, kClosed, kLate, kMalformed, kInterrupted };

// Reads exactly `size` bytes, waiting at most until `deadline` (none when it is max()) and
// giving up when `interrupter` says so (checked at least once a second).
Received receiveAll(int fd, char* data, std::size_t size, Clock::time_point deadline,
                    const Interrupter* interrupter) {
  while (size > 0) {
    if (deadline != Clock::time_point::max()) {
      if (interrupter && interrupter->interrupted()) return Received::kInterrupted;
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
      pollfd ready{fd, POLLIN, 0};
      // Past the deadline, one last look: an answer may be waiting after a stop (Ctrl-Z).
      const int polled = ::poll(&ready, 1, static_cast<int>(std::clamp<long long>(left, 0, 1000)));
      if (polled < 0 && errno == EINTR) continue;
      if (polled < 0) return Received::kClosed;
      if (polled == 0) {
        if (left <= 0) return Received::kLate;
        continue;
      }
    }
    const ssize_t got = ::recv(fd, data, size, 0);
    if (got < 0 && (errno == EINTR || errno == EAGAIN)) continue;
    if (got <= 0) return Received::kClosed;
    data += got;
    size -= static_cast<std::size_t>(got);
  }
  return Received::kAll;
}

// Errors are a few lines of text: a larger one is not an error the child meant to send.
constexpr std::uint64_t kMaxErrorBytes = 1 << 20;

// Receives one frame. In the parent (`answer` true) a tag the child never sends, or a length
// past `maxLength`, is malformed: a library that corrupted the child's memory may make it send
// anything, and its length must not become an allocation here.
Received receiveFrame(int fd, FrameHeader& header, std::string& payload, Clock::time_point deadline,
                      bool answer, std::uint64_t maxLength, const Interrupter* interrupter) {
  char bytes[kHeaderBytes];
  if (const Received got = receiveAll(fd, bytes, sizeof bytes, deadline, interrupter);
      got != Received::kAll)
    return got;
  header.tag = bytes[0];
  std::memcpy(&header.length, bytes + 1, sizeof header.length);
  if (answer) {
    if (std::string_view("AEMX").find(header.tag) == std::string_view::npos)
      return Received::kMalformed;
    if (header.length > (header.tag == 'A' ? maxLength : kMaxErrorBytes))
      return Received::kMalformed;
  }
  try {
    payload.resize(header.length);
  } catch (const std::exception&) {
    return Received::kMalformed;
  }
  return receiveAll(fd, payload.data(), payload.size(), deadline, interrupter);
}

std::string encodeError(const Error& error) {
  return WireWriter()
      .put(static_cast<std::int32_t>(error.code()))
      .text(error.problem())
      .text(error.where())
      .text(error.hint())
      .take();
}

// Throws the Error an 'E' frame describes; returns only when the frame is malformed.
void throwDecodedError(std::string_view bytes) {
  WireReader in(bytes);
  const auto code = in.get<std::int32_t>();
  std::string problem = in.text(), where = in.text(), hint = in.text();
  if (!in.done()) return;
  // The same type as was thrown, so callers that catch InputError still do.
  switch (static_cast<ExitCode>(code)) {
    case ExitCode::kBadInput:
      throw InputError(std::move(problem), std::move(where), std::move(hint));
    case ExitCode::kOutput:
      throw OutputError(std::move(problem), std::move(where), std::move(hint));
    case ExitCode::kResources:
      throw ResourceError(std::move(problem), std::move(where), std::move(hint));
    case ExitCode::kUsage:
      throw UsageError(std::move(problem), std::move(hint));
    case ExitCode::kCancelled:
      throw CancelledError(std::move(where), std::move(hint));
    case ExitCode::kInternal:
      throw Error(ExitCode::kInternal, std::move(problem), std::move(where), std::move(hint));
    default:
      return;
  }
}

// The child's address-space limit: what it maps already (a fork maps what its parent did) and
// the machine's physical memory on top, so a size field asking for terabytes fails as
// std::bad_alloc at once instead of driving the machine into swap.
void limitChildMemory() {
#ifndef KINVIS_SANITIZED
  const long page = ::sysconf(_SC_PAGESIZE), physical = ::sysconf(_SC_PHYS_PAGES);
  std::uint64_t mapped = 0;
  if (std::FILE* statm = std::fopen("/proc/self/statm", "r")) {
    unsigned long long pages = 0;
    if (std::fscanf(statm, "%llu", &pages) == 1) mapped = pages;
    std::fclose(statm);
  }
  if (page > 0 && physical > 0) {
    const rlim_t bytes = static_cast<rlim_t>((mapped + static_cast<std::uint64_t>(physical)) *
                                             static_cast<std::uint64_t>(page));
    const rlimit limit{bytes, bytes};
    ::setrlimit(RLIMIT_AS, &limit);
  }
#endif
}

// Answers requests on one channel until the parent closes it; then the whole child ends.
[[noreturn]] void serveChannel(int fd, const IsolatedWorker::Serve& serve) {
  FrameHeader header{};
  std::string request;
  for (;;) {
    if (receiveFrame(fd, header, request, Clock::time_point::max(), false, 0, nullptr) !=
        Received::kAll)
      ::_exit(0);
    char tag = 'A';
    std::string answer;
    try {
      answer = serve(request);
    } catch (const Error& error) {
      tag = 'E';
      answer = encodeError(error);
    } catch (const std::bad_alloc&) {
      tag = 'M';
      answer.clear();
    } catch (const std::exception& error) {
      tag = 'X';
      answer = error.what();
    } catch (...) {
      tag = 'X';
      answer = "an exception of unknown type";
    }
    if (!sendFrame(fd, tag, answer)) ::_exit(0);
  }
}

[[noreturn]] void serveInChild(const std::vector<int>& channels, pid_t parent,
                               const IsolatedWorker::Serve& serve) {
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() != parent) ::_exit(0);  // the parent died before prctl took effect
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  const rlimit noCore{0, 0};
  ::setrlimit(RLIMIT_CORE, &noCore);
  limitChildMemory();
  // The child keeps only its channels and the standard streams: an inherited descriptor, such as
  // the child end of a worker another thread is creating, or the pipe to an ffmpeg, would keep
  // that other end from seeing it close.
  std::vector<int> keep = channels;
  std::sort(keep.begin(), keep.end());
  unsigned next = 3;
  for (const int fd : keep) {
    if (static_cast<unsigned>(fd) > next) ::close_range(next, static_cast<unsigned>(fd) - 1, 0);
    next = static_cast<unsigned>(fd) + 1;
  }
  ::close_range(next, ~0U, 0);
  // A fork has one thread; the child starts its own for the other channels.
  for (std::size_t i = 1; i < channels.size(); ++i)
    std::thread([fd = channels[i], &serve] { serveChannel(fd, serve); }).detach();
  serveChannel(channels[0], serve);
}

std::string signalName(int signal) {
  const char* abbreviation = ::sigabbrev_np(signal);
  const char* description = ::strsignal(signal);
  std::string name =
      abbreviation ? std::string("SIG") + abbreviation : "signal " + std::to_string(signal);
  if (description) name += std::string(", ") + description;
  return name;
}

}  // namespace

double isolationDeadlineSeconds(std::uint64_t bytes) {
  static const double base = [] {
    const char* setting = std::getenv("KINVIS_READER_SECONDS");
    if (setting == nullptr) return 60.0;
    char* end = nullptr;
    const double seconds = std::strtod(setting, &end);
    // At most a day: beyond, the deadline's clock arithmetic would overflow.
    return end != setting && *end == '\0' && std::isfinite(seconds) && seconds > 0
               ? std::min(seconds, 86400.0)
               : 60.0;
  }();
  return base + static_cast<double>(bytes) / static_cast<double>(8u << 20);
}

bool IsolatedWorker::enabled() {
  static const bool on = [] {
    const char* setting = std::getenv("KINVIS_ISOLATION");
    return !(setting && std::string_view(setting) == "off");
  }();
  return on;
}

IsolatedWorker::IsolatedWorker(IsolationSubject subject, Serve serve, int channels)
    : subject_(std::move(subject)), serve_(std::move(serve)) {
  KINVIS_CHECK(channels >= 1);
  if (!enabled()) return;
  std::vector<int> parentEnds, childEnds;
  auto closeAll = [&] {
    for (const int fd : parentEnds) ::close(fd);
    for (const int fd : childEnds) ::close(fd);
  };
  for (int i = 0; i < channels; ++i) {
    int sockets[2];
    if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sockets) != 0) {
      const int error = errno;
      closeAll();
      throw ResourceError("cannot open a socket to a reader process: " + systemErrorText(error),
                          subject_.where);
    }
    parentEnds.push_back(sockets[0]);
    childEnds.push_back(sockets[1]);
  }
  const pid_t parent = ::getpid();
  std::fflush(nullptr);  // nothing buffered is written twice
  const pid_t child = ::fork();
  if (child < 0) {
    const int error = errno;
    closeAll();
    throw ResourceError("cannot start a process to read the file: " + systemErrorText(error),
                        subject_.where);
  }
  if (child == 0) {
    for (const int fd : parentEnds) ::close(fd);
    serveInChild(childEnds, parent, serve_);
  }
  for (const int fd : childEnds) ::close(fd);
  child_ = child;
  sockets_ = parentEnds;
  idle_ = parentEnds;
}

IsolatedWorker::~IsolatedWorker() {
  std::lock_guard lock(mutex_);
  if (child_ > 0) ::kill(child_, SIGKILL);
  reapLocked();
  for (const int fd : sockets_) ::close(fd);
}

void IsolatedWorker::reapLocked() {
  if (child_ <= 0) return;
  // A child whose socket failed may still be running: give it two seconds, then kill it.
  status_ = -1;
  for (int tries = 0;; ++tries) {
    const pid_t reaped = ::waitpid(child_, &status_, tries < 200 ? WNOHANG : 0);
    if (reaped == child_ || (reaped < 0 && errno != EINTR)) break;
    if (reaped < 0) continue;
    if (tries == 199) ::kill(child_, SIGKILL);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  child_ = -1;
}

void IsolatedWorker::answerMakesNoSense() {
  died(static_cast<int>(Received::kMalformed), 0);
}

[[noreturn]] void IsolatedWorker::throwDeath() const {
  if (cancelled_) throw CancelledError(subject_.where);
  throw InputError(death_, subject_.where, subject_.hint);
}

// Called once the child is gone or must go: records why (the first caller decides), then throws.
[[noreturn]] void IsolatedWorker::died(int received, double seconds) {
  std::lock_guard lock(mutex_);
  if (death_.empty() && !cancelled_) {
    const auto how = static_cast<Received>(received);
    if (how == Received::kInterrupted) {
      if (child_ > 0) ::kill(child_, SIGKILL);
      reapLocked();
      cancelled_ = true;
    } else if (how == Received::kLate || how == Received::kMalformed) {
      if (child_ > 0) ::kill(child_, SIGKILL);
      reapLocked();
      char limit[32];
      std::snprintf(limit, sizeof limit, seconds < 10 ? "%.1f" : "%.0f", seconds);
      death_ = how == Received::kLate
                   ? subject_.library + " did not finish within " + limit +
                         " s, so it was stopped: the file is damaged (its structure loops, or "
                         "asks for endless work) or cannot be read at a usable speed"
                   : subject_.library +
                         " sent back an answer that makes no sense, so it was stopped: the "
                         "file is damaged (it corrupted the reader's memory)";
    } else {
      reapLocked();  // the child closed its sockets: it is dying or dead
      const int status = status_;
      if (status == -1) {
        death_ = subject_.library +
                 " ended in a way kinvis cannot tell (its process could not "
                 "be waited for): is the file damaged?";
      } else if (WIFSIGNALED(status)) {
        const int signal = WTERMSIG(status);
        if (signal == SIGINT || signal == SIGTERM)
          cancelled_ = true;
        else if (signal == SIGKILL)
          death_ = subject_.library +
                   " was killed (SIGKILL) reading the file, perhaps for using more memory than "
                   "the machine has: is the file damaged?";
        else
          death_ = subject_.library + " crashed reading the file (" + signalName(signal) +
                   "): the file is damaged, or is not what its name says";
      } else {
        death_ = subject_.library + " stopped reading the file with exit status " +
                 std::to_string(WIFEXITED(status) ? WEXITSTATUS(status) : -1) +
                 " (a crash caught by a sanitizer?): the file is damaged, or is not what its "
                 "name says";
      }
    }
  }
  throwDeath();
}

std::string IsolatedWorker::call(std::string_view request, double seconds,
                                 std::uint64_t maxAnswerBytes) {
  if (!enabled()) return serve_(request);
  int channel = -1;
  {
    std::unique_lock lock(mutex_);
    idleChanged_.wait(lock, [&] { return !idle_.empty() || !death_.empty() || cancelled_; });
    if (!death_.empty() || cancelled_) throwDeath();
    channel = idle_.back();
    idle_.pop_back();
  }
  struct GiveBack {
    IsolatedWorker& worker;
    int channel;
    ~GiveBack() {
      {
        std::lock_guard lock(worker.mutex_);
        worker.idle_.push_back(channel);
      }
      worker.idleChanged_.notify_all();  // also wakes waiters to a death
    }
  } giveBack{*this, channel};
  const Clock::time_point deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                        std::chrono::duration<double>(seconds));
  FrameHeader header{};
  std::string answer;
  Received got = Received::kClosed;
  const Interrupter* interrupter =
      subject_.interrupter ? subject_.interrupter : &signalInterrupter();
  if (sendFrame(channel, 'Q', request))
    got = receiveFrame(channel, header, answer, deadline, true, maxAnswerBytes, interrupter);
  if (got != Received::kAll) died(static_cast<int>(got), seconds);
  switch (header.tag) {
    case 'A':
      return answer;
    case 'E':
      throwDecodedError(answer);
      answerMakesNoSense();
    case 'M':
      throw InputError(subject_.library +
                           " ran out of memory reading the file: a size stored in it asks "
                           "for more than this machine has (is the file damaged?)",
                       subject_.where, subject_.hint);
    default:
      throw Error(ExitCode::kInternal, subject_.library + " failed: " + answer, subject_.where);
  }
}

}  // namespace kinvis
