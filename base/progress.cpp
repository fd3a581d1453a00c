#include "base/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>

#include <nlohmann/json.hpp>

namespace kinvis {

std::string formatBytes(double bytes) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB", "PiB"};
  int unit = 0;
  while (std::abs(bytes) >= 1024.0 && unit < 5) {
    bytes /= 1024.0;
    ++unit;
  }
  char text[32];
  std::snprintf(text, sizeof text, unit == 0 ? "%.0f %s" : "%.2f %s", bytes, units[unit]);
  return text;
}

std::string formatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--:--";
  const auto total = static_cast<long long>(seconds + 0.5);
  char text[32];
  if (total >= 3600)
    std::snprintf(text, sizeof text, "%lld:%02lld:%02lld", total / 3600, total / 60 % 60,
                  total % 60);
  else
    std::snprintf(text, sizeof text, "%02lld:%02lld", total / 60, total % 60);
  return text;
}

Progress::Progress(ProgressStyle style, std::FILE* out, const Interrupter* interrupter)
    : style_(style), out_(out), interrupter_(interrupter) {
  if (style_ == ProgressStyle::kAuto)
    style_ = isatty(fileno(out_)) ? ProgressStyle::kBar : ProgressStyle::kPlain;
  if (style_ == ProgressStyle::kJson) out_ = stdout;
}

Progress::~Progress() {
  abandonStage();
}

void Progress::abandonStage() {
  std::lock_guard lock(mutex_);
  if (barDrawn_) std::fputc('\n', out_);
  barDrawn_ = false;
  stage_.clear();
}

void Progress::beginStage(const std::string& name, std::uint64_t total, const char* unit) {
  std::lock_guard lock(mutex_);
  stage_ = name;
  unit_ = unit;
  total_ = total;
  done_ = 0;
  stageStart_ = Clock::now();
  nextReportNs_ = 0;
  lastPlainFraction_ = -1.0;
}

void Progress::advance(std::uint64_t units) {
  done_.fetch_add(units, std::memory_order_relaxed);
  const auto now = Clock::now().time_since_epoch().count();
  auto next = nextReportNs_.load(std::memory_order_relaxed);
  if (now < next) return;
  // One thread wins the right to print; the others return at once.
  const std::int64_t interval = style_ == ProgressStyle::kBar ? 100'000'000 : 1'000'000'000;
  if (!nextReportNs_.compare_exchange_strong(next, now + interval)) return;
  std::unique_lock lock(mutex_, std::try_to_lock);
  if (lock.owns_lock()) report(false);
}

void Progress::endStage() {
  std::lock_guard lock(mutex_);
  if (stage_.empty()) return;
  done_ = std::max<std::uint64_t>(done_, total_);
  report(true);
  stage_.clear();
}

void Progress::note(const std::string& message) {
  std::lock_guard lock(mutex_);
  if (style_ == ProgressStyle::kQuiet) return;
  const std::string text = spellOptions(message, spelling_);
  if (style_ == ProgressStyle::kJson) {
    std::fprintf(out_, "%s\n", nlohmann::json{{"event", "message"}, {"text", text}}.dump().c_str());
  } else {
    if (barDrawn_) std::fputc('\n', out_);
    barDrawn_ = false;
    std::fprintf(out_, "%s\n", text.c_str());
  }
  std::fflush(out_);
}

void Progress::report(bool final) {
  if (style_ == ProgressStyle::kQuiet || stage_.empty()) return;
  const double elapsed = std::chrono::duration<double>(Clock::now() - stageStart_).count();
  const std::uint64_t done = std::min<std::uint64_t>(done_.load(), total_);
  const double fraction = total_ ? double(done) / double(total_) : 1.0;
  const double eta = fraction > 0 ? elapsed * (1.0 - fraction) / fraction : NAN;
  const double rate = elapsed > 0 ? double(done) / elapsed : 0.0;
  switch (style_) {
    case ProgressStyle::kJson: {
      nlohmann::json event = {{"event", final ? "stage_done" : "progress"},
                              {"stage", stage_},
                              {"done", done},
                              {"total", total_},
                              {"unit", unit_},
                              {"elapsed_s", elapsed},
                              {"rate_per_s", rate}};
      if (!final && std::isfinite(eta)) event["eta_s"] = eta;
      std::fprintf(out_, "%s\n", event.dump().c_str());
      break;
    }
    case ProgressStyle::kBar: {
      constexpr int kWidth = 30;
      const int filled = static_cast<int>(fraction * kWidth);
      std::string bar(filled, '#');
      bar.resize(kWidth, '-');
      std::fprintf(out_, "\r%-10s [%s] %5.1f%%  %s  ETA %s   ", stage_.c_str(), bar.c_str(),
                   fraction * 100.0, formatDuration(elapsed).c_str(),
                   final ? "00:00" : formatDuration(eta).c_str());
      barDrawn_ = true;
      if (final) {
        std::fputc('\n', out_);
        barDrawn_ = false;
      }
      break;
    }
    case ProgressStyle::kPlain: {
      // A line at most every 10 % (and at the end), so logs stay short.
      if (!final && fraction - lastPlainFraction_ < 0.1) return;
      if (final && lastPlainFraction_ >= 1.0) return;
      lastPlainFraction_ = fraction;
      std::fprintf(out_, "%s: %.0f%% (%s elapsed, ETA %s)\n", stage_.c_str(), fraction * 100.0,
                   formatDuration(elapsed).c_str(), final ? "00:00" : formatDuration(eta).c_str());
      break;
    }
    default:
      break;
  }
  std::fflush(out_);
}

}  // namespace kinvis
