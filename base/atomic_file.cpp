#include "base/atomic_file.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <string>
#include <system_error>

#include "base/error.h"

namespace kinvis {
namespace fs = std::filesystem;

fs::path temporaryPathFor(const fs::path& target) {
  // "frames/" names the folder "frames".
  const fs::path named = target.has_filename() ? target : target.parent_path();
  return named.parent_path() / (named.stem().string() + ".partial." + std::to_string(::getpid()) +
                                named.extension().string());
}

void writeAll(int fd, const void* data, std::size_t bytes, const std::string& where) {
  const auto* next = static_cast<const unsigned char*>(data);
  while (bytes > 0) {
    const ssize_t put = ::write(fd, next, bytes);
    if (put < 0) {
      if (errno == EINTR) continue;
      const int error = errno;
      throw OutputError("cannot write: " + systemErrorText(error), where,
                        error == ENOSPC ? "the disk is full" : "");
    }
    next += put;
    bytes -= static_cast<std::size_t>(put);
  }
}

void removeStaleTemporaries(const fs::path& target) {
  const fs::path named = target.has_filename() ? target : target.parent_path();
  const std::string prefix = named.stem().string() + ".partial.";
  const std::string extension = named.extension().string();
  const fs::path folder = named.parent_path().empty() ? fs::path(".") : named.parent_path();
  std::error_code error;
  for (fs::directory_iterator it(folder, error), end; !error && it != end; it.increment(error)) {
    const std::string name = it->path().filename().string();
    if (!name.starts_with(prefix) || !name.ends_with(extension)) continue;
    const std::string digits =
        name.substr(prefix.size(), name.size() - prefix.size() - extension.size());
    if (digits.empty() || digits.size() > 9 ||
        digits.find_first_not_of("0123456789") != std::string::npos)
      continue;
    const auto pid = static_cast<pid_t>(std::stol(digits));
    // Only a process that is gone leaves a temporary that is stale; a running one's (another
    // render to the same output) is left alone.
    if (pid == ::getpid() || (::kill(pid, 0) != 0 && errno == ESRCH)) {
      std::error_code ignored;
      fs::remove_all(it->path(), ignored);
    }
  }
}

TemporaryOutput::TemporaryOutput(fs::path target)
    : target_(std::move(target)), temporary_(temporaryPathFor(target_)) {
  // A temporary of this very process from before (a failed attempt), or of a process that
  // was killed or aborted before it could remove its own, is stale.
  removeStaleTemporaries(target_);
}

TemporaryOutput::~TemporaryOutput() {
  if (committed_) return;
  std::error_code ignored;
  fs::remove_all(temporary_, ignored);
}

void TemporaryOutput::commit() {
  sync();
  std::error_code error;
  fs::rename(temporary_, target_, error);
  if (error) {
    std::error_code ignored;
    fs::remove_all(temporary_, ignored);
    throw OutputError("cannot rename into place: " + error.message(), target_.string());
  }
  committed_ = true;
}

void TemporaryOutput::commitReplacingFolder() {
  std::error_code error;
  const fs::path named = target_.has_filename() ? target_ : target_.parent_path();
  if (!fs::is_directory(named, error) || fs::is_empty(named, error)) return commit();
  // A folder cannot be renamed over one that holds files: the old one is moved aside first,
  // and removed only once the new one is in place (put back if that fails).
  sync();
  const fs::path aside =
      named.parent_path() / (named.filename().string() + ".replaced." + std::to_string(::getpid()));
  fs::remove_all(aside, error);
  fs::rename(named, aside, error);
  if (error) {
    std::error_code ignored;
    fs::remove_all(temporary_, ignored);
    throw OutputError("cannot move the old folder aside: " + error.message(), target_.string());
  }
  fs::rename(temporary_, named, error);
  if (error) {
    std::error_code ignored;
    fs::rename(aside, named, ignored);
    fs::remove_all(temporary_, ignored);
    throw OutputError("cannot rename into place: " + error.message(), target_.string());
  }
  committed_ = true;
  fs::remove_all(aside, error);
}

void TemporaryOutput::sync() const {
  // A file's bytes reach the disk before its new name does; a folder's files were each
  // written whole already.
  std::error_code error;
  if (!fs::is_regular_file(temporary_, error)) return;
  const int fd = ::open(temporary_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0 || ::fsync(fd) != 0) {
    const int code = errno;
    if (fd >= 0) ::close(fd);
    throw OutputError("cannot sync to disk: " + systemErrorText(code), temporary_.string());
  }
  ::close(fd);
}

AtomicFile::AtomicFile(fs::path target) : output_(std::move(target)) {
  fd_ = ::open(output_.temporary().c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0)
    throw OutputError("cannot create: " + systemErrorText(errno), output_.temporary().string());
}

AtomicFile::~AtomicFile() {
  if (fd_ >= 0) ::close(fd_);
}

void AtomicFile::write(const void* data, std::size_t bytes) {
  writeAll(fd_, data, bytes, output_.temporary().string());
}

void AtomicFile::close() {
  const int fd = fd_;
  fd_ = -1;
  // close() reports the errors of writes the kernel deferred (a full disk on NFS, quotas).
  if (::close(fd) != 0) {
    const int error = errno;
    throw OutputError("cannot write: " + systemErrorText(error), output_.temporary().string(),
                      error == ENOSPC ? "the disk is full" : "");
  }
}

void AtomicFile::commit() {
  close();
  output_.commit();
}

void writeFileAtomically(const fs::path& target, std::string_view bytes) {
  AtomicFile file(target);
  file.write(bytes);
  file.commit();
}

}  // namespace kinvis
