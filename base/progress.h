// Progress reporting for long jobs: a bar with ETA on a terminal, plain lines otherwise, or
// JSON lines (one object per line on stdout) for other programs. advance() is thread-safe and
// cheap enough to call once per brick from worker threads. A Progress also carries the job's
// Interrupter (base/interrupt.h): the one object a long operation is handed to report to and
// to ask whether it should stop.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <mutex>
#include <string>

#include "base/error.h"
#include "base/interrupt.h"

namespace kinvis {

enum class ProgressStyle { kAuto, kBar, kPlain, kJson, kQuiet };

class Progress {
 public:
  // kAuto picks kBar when `out` is a terminal and kPlain otherwise. `interrupter` (null: the
  // job is never cancelled) must outlive the Progress.
  explicit Progress(ProgressStyle style = ProgressStyle::kAuto, std::FILE* out = stderr,
                    const Interrupter* interrupter = nullptr);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // Starts a named stage of `total` work units (voxels, bytes, bricks).
  void beginStage(const std::string& name, std::uint64_t total, const char* unit = "voxels");
  void advance(std::uint64_t units);
  void endStage();
  // Ends a stage that did not finish (an error or a cancel) without reporting it complete.
  void abandonStage();
  // One informational line (a JSON "message" event in JSON mode); options named {name} in it
  // are spelled as spellOptionsWith says (base/error.h).
  void note(const std::string& text);
  void spellOptionsWith(OptionSpelling spelling) { spelling_ = std::move(spelling); }
  ProgressStyle style() const { return style_; }

  // Whether the job was cancelled, and a CancelledError naming `where` when it was.
  bool cancelled() const { return interrupter_ && interrupter_->interrupted(); }
  void throwIfCancelled(const std::string& where = {}) const {
    if (interrupter_) interrupter_->throwIfInterrupted(where);
  }
  // The job's interrupter, for operations that take one alone; null when there is none.
  const Interrupter* interrupter() const { return interrupter_; }

 private:
  void report(bool final);
  using Clock = std::chrono::steady_clock;
  ProgressStyle style_;
  std::FILE* out_;
  const Interrupter* interrupter_;
  OptionSpelling spelling_;
  std::mutex mutex_;
  std::string stage_;
  const char* unit_ = "voxels";
  std::uint64_t total_ = 0;
  std::atomic<std::uint64_t> done_{0};
  std::atomic<std::int64_t> nextReportNs_{0};
  Clock::time_point stageStart_;
  double lastPlainFraction_ = -1.0;
  bool barDrawn_ = false;
};

// Human-readable quantities for messages and `kinvis info`.
std::string formatBytes(double bytes);
std::string formatDuration(double seconds);

}  // namespace kinvis
