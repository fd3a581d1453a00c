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
// `serve` needs (the readers do it when a file is opened, before any parallel work). The child
// never runs exit handlers (it ends by _exit or SIGKILL), so files the parent has open are not
// flushed or closed by it; it dies with the parent (PR_SET_PDEATHSIG), dumps no core, its
// address space is limited to the machine's physical memory (except under sanitizers, which
// reserve more), and SIGINT from the terminal ends it, which the parent reports as cancelled.
//
// KINVIS_ISOLATION=off in the environment runs `serve` in the calling process instead, for a
// debugger; the fuzz targets call the readers directly for the same reason.
#pragma once

#include <sys/types.h>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

namespace kinvis {

struct IsolationSubject {
  std::string library;  // who reads: "OpenVDB", "HDF5", "assimp"
  std::string where;    // the file it reads, for every message
  std::string hint;     // what to do when the library fails on it
};

// The deadline for reading `bytes` of a file: a minute, and a second more per 8 MiB, so a slow
// disk never trips it but a loop in a few kilobytes ends within a minute. KINVIS_READER_SECONDS
// in the environment replaces the minute (a positive number of seconds; anything else is
// ignored).
double isolationDeadlineSeconds(std::uint64_t bytes);

class IsolatedWorker {
 public:
  // Answers one request (bytes in, bytes out). Runs in the child.
  using Serve = std::function<std::string(std::string_view request)>;

  IsolatedWorker(IsolationSubject subject, Serve serve);
  // Kills the child (it holds nothing to save) and reaps it.
  ~IsolatedWorker();
  IsolatedWorker(const IsolatedWorker&) = delete;
  IsolatedWorker& operator=(const IsolatedWorker&) = delete;

  // Sends `request` and waits up to `seconds` for the answer. Throws: the Error `serve` threw
  // (same code and text); InputError when the child crashed, ran out of memory or missed the
  // deadline (the child is then gone, and every later call throws the same); CancelledError when
  // SIGINT or SIGTERM ended it. Not thread-safe: callers serialise.
  std::string call(std::string_view request, double seconds);

  // Whether workers fork (false with KINVIS_ISOLATION=off).
  static bool enabled();

 private:
  [[noreturn]] void failed(const std::string& problem);
  void reap();

  IsolationSubject subject_;
  Serve serve_;  // used in this process only when isolation is off
  pid_t child_ = -1;
  int socket_ = -1;
  std::string death_;  // why the child is gone, once it is
  bool cancelled_ = false;
};

}  // namespace kinvis
