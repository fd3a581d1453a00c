#include "preprocess/scratch_volume.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>

#include "base/check.h"
#include "base/error.h"

namespace kinvis {

ScratchVolume::ScratchVolume(const std::string& path, VolumeInfo info, bool reuse)
    : path_(path), info_(std::move(info)) {
  const auto bytes = static_cast<off_t>(info_.dims.volume() * 4);
  fd_ = ::open(path.c_str(), O_RDWR | O_CLOEXEC | (reuse ? 0 : (O_CREAT | O_TRUNC)), 0644);
  if (fd_ < 0)
    throw OutputError("cannot open a scratch file: " + systemErrorText(errno), path,
                      reuse ? "run again without --resume" : "check the folder is writable");
  struct stat status = {};
  ::fstat(fd_, &status);
  if (reuse && status.st_size != bytes) {
    ::close(fd_);
    throw InputError("the scratch file of an interrupted run has the wrong size", path,
                     "run again without --resume");
  }
  if (!reuse && ::ftruncate(fd_, bytes) != 0) {
    ::close(fd_);
    throw ResourceError("cannot size a scratch file: " + systemErrorText(errno), path);
  }
  info_.type = ScalarType::kF32;
}

ScratchVolume::~ScratchVolume() {
  if (fd_ >= 0) ::close(fd_);
}

void ScratchVolume::discard() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  ::unlink(path_.c_str());
}

void ScratchVolume::read(Index3 begin, Index3 count, float* out) {
  for (std::int64_t z = 0; z < count.z; ++z)
    for (std::int64_t y = 0; y < count.y; ++y) {
      const auto offset = static_cast<off_t>(
          (((begin.z + z) * info_.dims.y + (begin.y + y)) * info_.dims.x + begin.x) * 4);
      auto* target = reinterpret_cast<char*>(out + (z * count.y + y) * count.x);
      std::size_t left = static_cast<std::size_t>(count.x) * 4;
      off_t at = offset;
      while (left > 0) {
        const ssize_t got = ::pread(fd_, target, left, at);
        if (got <= 0) {
          if (got < 0 && errno == EINTR) continue;
          throw InputError("cannot read a scratch file", path_);
        }
        target += got, left -= static_cast<std::size_t>(got), at += got;
      }
    }
}

void ScratchVolume::write(Index3 begin, Index3 count, const float* values) {
  for (std::int64_t z = 0; z < count.z; ++z)
    for (std::int64_t y = 0; y < count.y; ++y) {
      const auto offset = static_cast<off_t>(
          (((begin.z + z) * info_.dims.y + (begin.y + y)) * info_.dims.x + begin.x) * 4);
      const auto* source = reinterpret_cast<const char*>(values + (z * count.y + y) * count.x);
      std::size_t left = static_cast<std::size_t>(count.x) * 4;
      off_t at = offset;
      while (left > 0) {
        const ssize_t put = ::pwrite(fd_, source, left, at);
        if (put <= 0) {
          if (put < 0 && errno == EINTR) continue;
          throw ResourceError("cannot write a scratch file: " + systemErrorText(errno), path_,
                              "is the disk full?");
        }
        source += put, left -= static_cast<std::size_t>(put), at += put;
      }
    }
}

}  // namespace kinvis
