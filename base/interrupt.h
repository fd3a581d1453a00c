// Cooperative cancellation. The signal handler only sets a flag; long operations poll it
// between units of work (a tile, a slab) and unwind with CancelledError, so files are closed
// and temporaries are left in a resumable state.
#pragma once

#include <string>

namespace kinvis {

// Routes SIGINT and SIGTERM to the flag. Safe to call more than once.
void installInterruptHandlers();
bool interruptRequested();
void requestInterrupt();
void clearInterrupt();
// Throws CancelledError naming `where` when an interrupt was requested.
void throwIfInterrupted(const std::string& where = {});

}  // namespace kinvis
