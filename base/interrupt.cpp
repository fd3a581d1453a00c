#include "base/interrupt.h"

#include <csignal>

#include "base/error.h"

namespace kinvis {
namespace {

std::atomic<bool> interruptFlag{false};
// The first SIGINT or SIGTERM asks the job to stop at its next unit of work; a second one ends
// the process at once, as the signal's default would, for a job stuck where it cannot ask
// (inside a library call). Only async-signal-safe calls here.
extern "C" void onSignal(int signal) {
  if (interruptFlag.exchange(true, std::memory_order_relaxed)) {
    std::signal(signal, SIG_DFL);
    std::raise(signal);
  }
}

class SignalInterrupter final : public Interrupter {
 public:
  bool interrupted() const override { return interruptFlag.load(std::memory_order_relaxed); }
};

}  // namespace

void Interrupter::throwIfInterrupted(const std::string& where) const {
  if (interrupted()) throw CancelledError(where);
}

const Interrupter& signalInterrupter() {
  static const SignalInterrupter interrupter;
  return interrupter;
}

void installInterruptHandlers() {
  struct sigaction action = {};
  action.sa_handler = onSignal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

void requestInterrupt() {
  interruptFlag.store(true);
}
void clearInterrupt() {
  interruptFlag.store(false);
}

}  // namespace kinvis
