// Cooperative cancellation of one job (STYLE.md: an interrupter passed to every long operation,
// as OpenVDB's tools take one). A long operation asks the Interrupter it was given between
// units of work (a tile, a slab, a frame, a brick) and unwinds with CancelledError, so files
// are closed and temporaries are left in a resumable state. Library code never reads a
// process-wide flag: a window cancels one job through that job's CancelFlag, and the command
// line hands its jobs signalInterrupter(), which SIGINT and SIGTERM set. A second SIGINT or
// SIGTERM ends the process at once (its temporaries are then removed by the next run).
#pragma once

#include <atomic>
#include <string>

namespace kinvis {

class Interrupter {
 public:
  virtual ~Interrupter() = default;
  virtual bool interrupted() const = 0;
  // Throws CancelledError naming `where` when interrupted.
  void throwIfInterrupted(const std::string& where = {}) const;
};

// One job's cancel button: cancel() from any thread.
class CancelFlag final : public Interrupter {
 public:
  void cancel() { cancelled_.store(true, std::memory_order_relaxed); }
  bool interrupted() const override { return cancelled_.load(std::memory_order_relaxed); }

 private:
  std::atomic<bool> cancelled_{false};
};

// Interrupted once SIGINT or SIGTERM arrived, after installInterruptHandlers() (safe to call
// more than once); requestInterrupt() does the same from code.
const Interrupter& signalInterrupter();
void installInterruptHandlers();
void requestInterrupt();
void clearInterrupt();

}  // namespace kinvis
