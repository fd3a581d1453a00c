#include "base/interrupt.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <thread>

#include "base/error.h"
#include "base/progress.h"

namespace kinvis {
namespace {

TEST(Interrupter, OneJobsFlagCancelsThatJobAlone) {
  CancelFlag first, second;
  Progress a(ProgressStyle::kQuiet, stderr, &first), b(ProgressStyle::kQuiet, stderr, &second);
  EXPECT_FALSE(a.cancelled());
  std::thread button([&] { first.cancel(); });
  button.join();
  EXPECT_TRUE(a.cancelled());
  EXPECT_FALSE(b.cancelled());
  EXPECT_NO_THROW(b.throwIfCancelled("b"));
  try {
    a.throwIfCancelled("job a");
    FAIL() << "no CancelledError";
  } catch (const CancelledError& error) {
    EXPECT_EQ(error.where(), "job a");
    EXPECT_EQ(error.code(), ExitCode::kCancelled);
  }
  EXPECT_FALSE(signalInterrupter().interrupted()) << "a job's flag reached the process's";
}

TEST(Interrupter, TheProcessInterruptReachesJobsHandedIt) {
  Progress commandLine(ProgressStyle::kQuiet, stderr, &signalInterrupter());
  Progress window(ProgressStyle::kQuiet, stderr, nullptr);  // never cancelled
  EXPECT_FALSE(commandLine.cancelled());
  requestInterrupt();
  EXPECT_TRUE(commandLine.cancelled());
  EXPECT_FALSE(window.cancelled());
  EXPECT_NO_THROW(window.throwIfCancelled());
  EXPECT_THROW(commandLine.throwIfCancelled(), CancelledError);
  clearInterrupt();
  EXPECT_FALSE(commandLine.cancelled());
}

// A job stuck inside a library call never asks its interrupter; the second signal ends it.
TEST(Interrupter, ASecondSignalEndsAProcessThatDoesNotAsk) {
  for (const int signal : {SIGINT, SIGTERM}) {
    int ready[2];
    ASSERT_EQ(::pipe(ready), 0);
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      installInterruptHandlers();
      const char byte = 1;
      if (::write(ready[1], &byte, 1) != 1) ::_exit(2);
      for (;;) ::pause();  // never checks the flag
    }
    char byte = 0;
    ASSERT_EQ(::read(ready[0], &byte, 1), 1);
    ::close(ready[0]);
    ::close(ready[1]);
    ASSERT_EQ(::kill(child, signal), 0);
    // The first only sets the flag: the child is still there a moment later.
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    int status = 0;
    EXPECT_EQ(::waitpid(child, &status, WNOHANG), 0) << "the first signal ended the process";
    ASSERT_EQ(::kill(child, signal), 0);
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == signal) << status;
  }
}

}  // namespace
}  // namespace kinvis
