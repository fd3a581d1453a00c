// Outputs written whole or not at all: every output goes to a temporary name beside its
// target and is renamed onto it only once complete, so a reader never sees half a file, a
// failure or a cancel leaves the old file as it was, and nothing is left behind (DEVELOPERS.md:
// "never remove an old output before the new one is complete").
//
// One naming of temporaries for every writer: "<stem>.partial.<pid><extension>" beside the
// target. The process id keeps two writers of the same name apart; the extension stays last
// for anyone (or any ffmpeg) that looks at it. Everything here throws OutputError naming the
// file, with the system's reason.
#pragma once

#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>

namespace kinvis {

// The temporary name of `target`.
std::filesystem::path temporaryPathFor(const std::filesystem::path& target);

// Writes all `bytes` from `data` to `fd`, through short writes and EINTR; throws OutputError
// naming `where` ("the disk is full" where it is).
void writeAll(int fd, const void* data, std::size_t bytes, const std::string& where);

// Removes the temporaries of `target` (temporaryPathFor's names, any PID) left by processes
// that no longer run: a render killed or aborted before it could clean up (issue 13).
void removeStaleTemporaries(const std::filesystem::path& target);

// An output that something else writes (a folder of frames, a movie from ffmpeg) under its
// temporary name: commit() moves it onto the target; destroyed uncommitted (an error or a
// cancel), it removes what was written. A file is fsynced before the rename, so the target
// is never renamed to a file whose bytes are not yet on disk.
class TemporaryOutput {
 public:
  explicit TemporaryOutput(std::filesystem::path target);
  ~TemporaryOutput();
  TemporaryOutput(const TemporaryOutput&) = delete;
  TemporaryOutput& operator=(const TemporaryOutput&) = delete;

  const std::filesystem::path& target() const { return target_; }
  const std::filesystem::path& temporary() const { return temporary_; }
  // Renames the temporary onto the target (replacing a file or an empty folder); throws
  // OutputError and removes the temporary when that fails.
  void commit();
  // The same for a folder whose old contents the caller has checked may go: a target folder
  // that holds files is moved aside, and removed only once the new one is in place (or put
  // back when that fails).
  void commitReplacingFolder();
  bool committed() const { return committed_; }

 private:
  void sync() const;
  std::filesystem::path target_, temporary_;
  bool committed_ = false;
};

// A file written through a descriptor under its temporary name (created when constructed):
// write() appends, commit() closes, syncs and renames it onto the target.
class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path target);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  void write(const void* data, std::size_t bytes);
  void write(std::string_view text) { write(text.data(), text.size()); }
  void commit();
  const std::filesystem::path& target() const { return output_.target(); }

 private:
  void close();
  TemporaryOutput output_;
  int fd_ = -1;
};

// `bytes` written to `target` atomically (an AtomicFile written and committed at once).
void writeFileAtomically(const std::filesystem::path& target, std::string_view bytes);

}  // namespace kinvis
