#include "base/interrupt.h"

#include <csignal>

#include "base/error.h"

namespace kinvis {
namespace {

std::atomic<bool> interruptFlag{false};
extern "C" void onSignal(int) {
  interruptFlag.store(true, std::memory_order_relaxed);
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
