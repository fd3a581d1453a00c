#include "base/isolated_worker.h"

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <condition_variable>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "base/error.h"
#include "base/interrupt.h"

namespace kinvis {
namespace {

const IsolationSubject kSubject{"TestLib", "/data/scan.bin", "check the file"};
constexpr std::uint64_t kAny = std::uint64_t{1} << 32;

bool mentions(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// Runs call() and returns the InputError it throws (failing the test when it throws nothing).
InputError callFails(IsolatedWorker& worker, std::string_view request, double seconds = 30) {
  try {
    worker.call(request, seconds, kAny);
  } catch (const InputError& error) {
    return error;
  }
  ADD_FAILURE() << "call did not throw an InputError";
  return InputError("none");
}

TEST(IsolatedWorker, AnswersFromAChildThatKeepsItsOwnState) {
  int calls = 0;  // the child's copy counts; the parent's stays 0
  IsolatedWorker worker(kSubject, [&calls](std::string_view request) {
    ++calls;
    return std::string(request) + ":" + std::to_string(calls) + ":" + std::to_string(::getpid());
  });
  const std::string first = worker.call("a", 10, kAny), second = worker.call("bc", 10, kAny);
  EXPECT_EQ(first.substr(0, 4), "a:1:");
  EXPECT_EQ(second.substr(0, 5), "bc:2:");
  EXPECT_NE(first.substr(4), std::to_string(::getpid())) << "serve ran in this process";
  EXPECT_EQ(first.substr(4), second.substr(5)) << "one child serves every call";
  EXPECT_EQ(calls, 0);
}

TEST(IsolatedWorker, CarriesLargeAnswersIntact) {
  IsolatedWorker worker(kSubject, [](std::string_view request) {
    std::string answer(std::stoul(std::string(request)), '\0');
    for (std::size_t i = 0; i < answer.size(); ++i)
      answer[i] = static_cast<char>(i * 2654435761u >> 24);
    return answer;
  });
  for (const std::size_t size : {std::size_t{0}, std::size_t{1}, std::size_t{24} << 20}) {
    const std::string answer = worker.call(std::to_string(size), 30, kAny);
    ASSERT_EQ(answer.size(), size);
    std::size_t wrong = 0;
    for (std::size_t i = 0; i < size; ++i)
      wrong += answer[i] != static_cast<char>(i * 2654435761u >> 24);
    EXPECT_EQ(wrong, 0u);
  }
}

// Two channels: two calls are served at once, by two threads of the one child. Each call waits
// in the child for the other to arrive, so served in turn they would both answer "alone".
TEST(IsolatedWorker, ServesAsManyCallsAtOnceAsItHasChannels) {
  struct Meeting {
    std::mutex mutex;
    std::condition_variable arrived;
    int count = 0;
  };
  auto meeting = std::make_shared<Meeting>();
  IsolatedWorker worker(
      kSubject,
      [meeting](std::string_view) {
        std::unique_lock lock(meeting->mutex);
        ++meeting->count;
        meeting->arrived.notify_all();
        const bool met = meeting->arrived.wait_for(lock, std::chrono::seconds(5),
                                                   [&] { return meeting->count >= 2; });
        return std::string(met ? "together" : "alone") + ":" + std::to_string(::getpid());
      },
      2);
  std::string first, second;
  std::thread other([&] { first = worker.call("a", 30, kAny); });
  second = worker.call("b", 30, kAny);
  other.join();
  EXPECT_EQ(first.substr(0, 9), "together:");
  EXPECT_EQ(second.substr(0, 9), "together:");
  EXPECT_EQ(first.substr(9), second.substr(9)) << "one child serves both channels";
}

TEST(IsolatedWorker, AChildThatDiesFailsTheCallsOnEveryChannel) {
  // The crash waits in the child until both sleepers are there, so they are surely in flight.
  struct Waiting {
    std::mutex mutex;
    std::condition_variable changed;
    int sleepers = 0;
  };
  auto waiting = std::make_shared<Waiting>();
  IsolatedWorker worker(
      kSubject,
      [waiting](std::string_view request) -> std::string {
        std::unique_lock lock(waiting->mutex);
        if (request == "crash") {
          waiting->changed.wait(lock, [&] { return waiting->sleepers == 2; });
          std::raise(SIGSEGV);
        }
        ++waiting->sleepers;
        waiting->changed.notify_all();
        lock.unlock();
        for (;;) ::pause();
      },
      3);
  std::vector<std::thread> sleepers;
  std::vector<std::string> problems(2);
  for (std::size_t i = 0; i < problems.size(); ++i)
    sleepers.emplace_back([&, i] { problems[i] = callFails(worker, "sleep").problem(); });
  const std::string crashed = callFails(worker, "crash").problem();
  for (std::thread& thread : sleepers) thread.join();
  EXPECT_TRUE(mentions(crashed, "TestLib")) << crashed;
  for (const std::string& problem : problems) EXPECT_EQ(problem, crashed);
  EXPECT_EQ(callFails(worker, "sleep").problem(), crashed);
}

TEST(IsolatedWorker, HandsBackTheErrorServeThrewWithItsTypeAndText) {
  IsolatedWorker worker(kSubject, [](std::string_view request) -> std::string {
    if (request == "input") throw InputError("bad header", "/x.vdb:density", "write it again");
    if (request == "resource") throw ResourceError("too big", "/y", "raise {memory_limit}");
    throw std::runtime_error("surprise");
  });
  try {
    worker.call("input", 10, kAny);
    FAIL() << "no InputError";
  } catch (const InputError& error) {
    EXPECT_EQ(error.problem(), "bad header");
    EXPECT_EQ(error.where(), "/x.vdb:density");
    EXPECT_EQ(error.hint(), "write it again");
  }
  try {
    worker.call("resource", 10, kAny);
    FAIL() << "no ResourceError";
  } catch (const ResourceError& error) {
    EXPECT_EQ(error.code(), ExitCode::kResources);
    EXPECT_EQ(error.hint(), "raise {memory_limit}");
  }
  try {
    worker.call("other", 10, kAny);
    FAIL() << "no Error";
  } catch (const Error& error) {
    EXPECT_EQ(error.code(), ExitCode::kInternal);
    EXPECT_TRUE(mentions(error.problem(), "surprise")) << error.problem();
  }
  // An error is an answer: the same child goes on serving.
  EXPECT_THROW(worker.call("input", 10, kAny), InputError);
}

// What a library does on a hostile file: a wild pointer, an abort, a loop, a huge allocation.
// Each becomes one InputError naming the library and the file; this process goes on.
TEST(IsolatedWorker, ACrashInTheChildIsAnInputErrorNamingTheLibraryAndFile) {
  for (const int signal : {SIGSEGV, SIGABRT, SIGBUS}) {
    IsolatedWorker worker(kSubject, [signal](std::string_view) -> std::string {
      std::raise(signal);
      return "survived";
    });
    const InputError error = callFails(worker, "go");
    EXPECT_EQ(error.where(), "/data/scan.bin");
    EXPECT_EQ(error.hint(), "check the file");
    EXPECT_TRUE(mentions(error.problem(), "TestLib")) << error.problem();
    EXPECT_TRUE(mentions(error.problem(), "damaged")) << error.problem();
    // Under a sanitizer its own handler reports SIGSEGV and SIGBUS and exits with a status.
    EXPECT_TRUE(mentions(error.problem(), "crashed") || mentions(error.problem(), "exit status"))
        << error.problem();
    // The child is gone; later calls say the same at once.
    EXPECT_EQ(callFails(worker, "again").problem(), error.problem());
  }
  IsolatedWorker next(kSubject, [](std::string_view) { return std::string("fine"); });
  EXPECT_EQ(next.call("", 10, kAny), "fine");
}

TEST(IsolatedWorker, AChildPastItsDeadlineIsStoppedAndNamed) {
  IsolatedWorker worker(kSubject, [](std::string_view) -> std::string {
    for (;;) ::pause();
  });
  const auto start = std::chrono::steady_clock::now();
  const InputError error = callFails(worker, "loop", 0.5);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_GE(seconds, 0.45);
  EXPECT_LT(seconds, 5.0);
  EXPECT_TRUE(mentions(error.problem(), "TestLib did not finish within 0.5 s")) << error.problem();
}

// A library that corrupts the child's memory may make it send anything; a frame claiming a
// petabyte must not make this process allocate it.
TEST(IsolatedWorker, AnAnswerThatMakesNoSenseStopsTheChild) {
  IsolatedWorker worker(kSubject, [](std::string_view) -> std::string {
    char frame[9] = {'A'};
    const std::uint64_t length = std::uint64_t{1} << 50;
    std::memcpy(frame + 1, &length, sizeof length);
    for (int fd = 3; fd < 256; ++fd) ::send(fd, frame, sizeof frame, MSG_NOSIGNAL | MSG_DONTWAIT);
    for (;;) ::pause();
  });
  const InputError error = callFails(worker, "", 20);
  EXPECT_TRUE(mentions(error.problem(), "TestLib sent back an answer that makes no sense"))
      << error.problem();
  // An answer longer than the caller can use is refused the same way.
  IsolatedWorker verbose(kSubject, [](std::string_view) { return std::string(100, 'x'); });
  EXPECT_EQ(verbose.call("", 10, 100).size(), 100u);
  try {
    verbose.call("", 10, 99);
    FAIL() << "a 100-byte answer passed a 99-byte bound";
  } catch (const InputError& tooLong) {
    EXPECT_TRUE(mentions(tooLong.problem(), "makes no sense")) << tooLong.problem();
  }
}

TEST(IsolatedWorker, ItsInterrupterStopsAWaitAndTheChild) {
  CancelFlag cancel;
  IsolationSubject subject = kSubject;
  subject.interrupter = &cancel;
  IsolatedWorker worker(subject, [](std::string_view) -> std::string {
    for (;;) ::pause();
  });
  std::thread button([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    cancel.cancel();
  });
  const auto start = std::chrono::steady_clock::now();
  EXPECT_THROW(worker.call("", 60, kAny), CancelledError);
  button.join();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 5.0);
  EXPECT_THROW(worker.call("", 60, kAny), CancelledError);
}

TEST(IsolatedWorker, AnAllocationPastTheMachineIsAnInputError) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "under a sanitizer the child has no address-space limit, and twice the "
                  "machine's memory would be filled";
#endif
  IsolatedWorker worker(kSubject, [](std::string_view) -> std::string {
    const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
    std::vector<char> huge(static_cast<std::size_t>(pages) * static_cast<std::size_t>(page) * 2);
    return std::to_string(huge.size());
  });
  const InputError error = callFails(worker, "");
  EXPECT_TRUE(mentions(error.problem(), "TestLib")) << error.problem();
}

TEST(IsolatedWorker, AnInterruptThatEndsTheChildCancels) {
  IsolatedWorker worker(kSubject, [](std::string_view) -> std::string {
    std::raise(SIGINT);  // as Ctrl-C reaches the whole foreground process group
    return "survived";
  });
  EXPECT_THROW(worker.call("", 10, kAny), CancelledError);
  EXPECT_THROW(worker.call("", 10, kAny), CancelledError);
}

bool processGone(pid_t pid) {
  if (::kill(pid, 0) != 0) return true;
  // An orphan that nobody reaps yet stays a zombie: dead all the same.
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string field;
  for (int i = 0; i < 3 && stat >> field; ++i) {
  }
  return field == "Z" || field == "X";
}

TEST(IsolatedWorker, TheChildDiesWithItsParent) {
  int report[2];
  ASSERT_EQ(::pipe(report), 0);
  const pid_t parent = ::fork();
  ASSERT_GE(parent, 0);
  if (parent == 0) {
    try {  // nothing may return into the test framework from this copy of the test process
      IsolatedWorker worker(kSubject, [](std::string_view) { return std::to_string(::getpid()); });
      const std::string pid = worker.call("", 10, kAny);
      if (::write(report[1], pid.data(), pid.size()) != static_cast<ssize_t>(pid.size()))
        ::_exit(2);
      ::close(report[1]);
      for (;;) ::pause();
    } catch (...) {
      ::_exit(2);
    }
  }
  ::close(report[1]);
  char text[32] = {};
  ASSERT_GT(::read(report[0], text, sizeof text - 1), 0);
  ::close(report[0]);
  const pid_t worker = static_cast<pid_t>(std::atoi(text));
  ASSERT_GT(worker, 0);
  EXPECT_FALSE(processGone(worker));
  ::kill(parent, SIGKILL);
  int status = 0;
  ::waitpid(parent, &status, 0);
  bool gone = false;
  for (int i = 0; i < 200 && !gone; ++i) {
    gone = processGone(worker);
    if (!gone) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(gone) << "the reader process outlived the process it served";
}

TEST(IsolatedWorker, TheDeadlineGrowsWithTheFile) {
  if (std::getenv("KINVIS_READER_SECONDS") == nullptr) {
    EXPECT_DOUBLE_EQ(isolationDeadlineSeconds(0), 60.0);
  }
  EXPECT_DOUBLE_EQ(isolationDeadlineSeconds(std::uint64_t{8} << 30) - isolationDeadlineSeconds(0),
                   1024.0);
}

}  // namespace
}  // namespace kinvis
