#include "base/interrupt.h"

#include <atomic>
#include <csignal>

#include "base/error.h"

namespace kinvis {
namespace {
std::atomic<bool> interruptFlag{false};
extern "C" void onSignal(int) {
  interruptFlag.store(true, std::memory_order_relaxed);
}
}  // namespace

void installInterruptHandlers() {
  struct sigaction action = {};
  action.sa_handler = onSignal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

bool interruptRequested() {
  return interruptFlag.load(std::memory_order_relaxed);
}
void requestInterrupt() {
  interruptFlag.store(true);
}
void clearInterrupt() {
  interruptFlag.store(false);
}

void throwIfInterrupted(const std::string& where) {
  if (interruptRequested()) throw CancelledError(where);
}

}  // namespace kinvis
