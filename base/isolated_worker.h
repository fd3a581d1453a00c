// Work inside a library that trusts what a file says, done in a child process (issue 13).
//
// OpenVDB, HDF5 and assimp read foreign files that kinvis cannot check in full before handing
// them over, and on damaged bytes some of their readers overflow a buffer, follow a null
// pointer, allocate what a size field says or loop (tests/fuzz/README.md lists what the fuzz
// targets found). An IsolatedWorker forks a child that answers requests over a socket by
// calling `serve`. When the child crashes, is killed, or takes longer than a request's
// deadline, the parent throws one InputError naming the library and the file, and is itself
// untouched; an Error that `serve` throws reaches the caller with its code and text.
//
// The child is a fork: it starts with a copy of the parent's memory and one thread, the one
// that constructed the worker. So construct workers where no other thread holds a lock that
// `serve` needs (the readers do it when a file is opened, before any parallel work; a thread
// holding hdf5Mutex() or a stdio lock at that moment would leave the child's copy held, and the
// child would miss its deadline). The child dies when the thread that constructed the worker
// ends (PR_SET_PDEATHSIG follows that thread), so construct it on one that lives as long. The
// child never runs exit handlers (it ends by _exit or SIGKILL), so files the parent has open
// are not flushed by it; it keeps no descriptor but its sockets and the standard streams, dumps
// no core, its address space is limited to the machine's physical memory (except under
// sanitizers, which reserve more), and SIGINT from the terminal ends it, which the parent
// reports as cancelled (as it does when its subject's interrupter asks, within a second: a
// SIGTERM sent to kinvis alone).
//
// KINVIS_ISOLATION=off in the environment runs `serve` in the calling process instead, for a
// debugger; the fuzz targets call the readers directly for the same reason.
#pragma once

#include <sys/types.h>

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

namespace kinvis {

class Interrupter;

struct IsolationSubject {
  std::string library;  // who reads: "OpenVDB", "HDF5", "assimp"
  std::string where;    // the file it reads, for every message
  std::string hint;     // what to do when the library fails on it
  // What stops a wait for the child (checked every second): when null, the process's SIGINT and
  // SIGTERM (signalInterrupter), since a SIGTERM sent to kinvis alone never reaches the child.
  const Interrupter* interrupter = nullptr;
};

// The deadline for reading `bytes` of a file: a minute, and a second more per 8 MiB, so a slow
// disk never trips it but a loop in a few kilobytes ends within a minute. KINVIS_READER_SECONDS
// in the environment replaces the minute (a positive number of seconds; anything else is
// ignored).
double isolationDeadlineSeconds(std::uint64_t bytes);

class IsolatedWorker {
 public:
  // Answers one request (bytes in, bytes out). Runs in the child, on as many threads at once as
  // the worker has channels.
  using Serve = std::function<std::string(std::string_view request)>;

  // `channels` requests can be in flight at once, each on its own socket and child thread.
  IsolatedWorker(IsolationSubject subject, Serve serve, int channels = 1);
  // Kills the child (it holds nothing to save) and reaps it.
  ~IsolatedWorker();
  IsolatedWorker(const IsolatedWorker&) = delete;
  IsolatedWorker& operator=(const IsolatedWorker&) = delete;

  // Sends `request` on an idle channel (waiting for one) and waits up to `seconds` for the
  // answer, which may not exceed `maxAnswerBytes`. Throws: the Error `serve` threw (same code
  // and text); InputError when the child crashed, ran out of memory, missed the deadline or sent
  // what makes no sense (the child is then gone, and every later call throws the same);
  // CancelledError when SIGINT or SIGTERM ended it or the subject's interrupter asked.
  // Thread-safe.
  std::string call(std::string_view request, double seconds, std::uint64_t maxAnswerBytes);

  // For a caller whose answer does not decode: stops the child and throws as call() does.
  [[noreturn]] void answerMakesNoSense();

  // Whether workers fork (false with KINVIS_ISOLATION=off).
  static bool enabled();

 private:
  // Records why the child is gone (`received`: how the last answer failed), then throws.
  [[noreturn]] void died(int received, double seconds);
  [[noreturn]] void throwDeath() const;
  void reapLocked();

  IsolationSubject subject_;
  Serve serve_;       // used in this process only when isolation is off
  std::mutex mutex_;  // guards what follows
  std::condition_variable idleChanged_;
  std::vector<int> sockets_, idle_;  // this end of every channel; those not in a call
  pid_t child_ = -1;
  int status_ = 0;     // the child's wait status, once reaped
  std::string death_;  // why the child is gone, once it is
  bool cancelled_ = false;
};

}  // namespace kinvis
