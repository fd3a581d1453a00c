#include "base/interrupt.h"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace kinvis
