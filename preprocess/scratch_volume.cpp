#include "preprocess/scratch_volume.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <vector>

#include "base/check.h"
#include "base/error.h"

namespace kinvis {

ScratchVolume::ScratchVolume(const std::string& path, VolumeInfo info, bool reuse)
    : path_(path), info_(std::move(info)) {
  const auto bytes = static_cast<off_t>(info_.dims.volume() * 4);
  fd_ = ::open(path.c_str(), O_RDWR | O_CLOEXEC | (reuse ? 0 : (O_CREAT | O_TRUNC)), 0644);
  if (fd_ < 0)
    throw OutputError("cannot open a scratch file: " + systemErrorText(errno), path,
                      reuse ? "run again without {resume}" : "check the folder is writable");
  struct stat status = {};
  ::fstat(fd_, &status);
  if (reuse && status.st_size != bytes) {
    ::close(fd_);
    throw InputError("the scratch file of an interrupted run has the wrong size", path,
                     "run again without {resume}");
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

namespace {

// Reads without gaps go straight into the box, whole planes at once where the box spans them;
// reads with gaps go through a buffer of at most 256 KiB. Writes cannot cover gaps (other tiles
// write there), so a narrower box is written a row at a time.
constexpr std::uint64_t kUnlimited = ~std::uint64_t{0};
constexpr BoxRunLimits kReadLimits{kUnlimited, std::uint64_t(256) << 10};
constexpr BoxRunLimits kWriteLimits{kUnlimited, 0};

}  // namespace

void ScratchVolume::readBytes(char* target, std::size_t bytes, std::uint64_t offset) const {
  while (bytes > 0) {
    const ssize_t got = ::pread(fd_, target, bytes, static_cast<off_t>(offset));
    if (got <= 0) {
      if (got < 0 && errno == EINTR) continue;
      throw InputError("cannot read a scratch file", path_);
    }
    target += got, bytes -= static_cast<std::size_t>(got),
        offset += static_cast<std::uint64_t>(got);
  }
}

void ScratchVolume::read(Index3 begin, Index3 count, float* out) {
  thread_local std::vector<float> buffer;
  forEachBoxRun(info_.dims, begin, count, sizeof(float), kReadLimits, [&](const BoxRun& run) {
    const auto at = static_cast<std::uint64_t>(run.fileVoxel) * sizeof(float);
    if (run.gapFree()) {
      readBytes(reinterpret_cast<char*>(out + run.boxVoxel),
                static_cast<std::size_t>(run.rows * run.rowVoxels) * sizeof(float), at);
      return;
    }
    buffer.resize(static_cast<std::size_t>(run.spanVoxels()));
    readBytes(reinterpret_cast<char*>(buffer.data()), buffer.size() * sizeof(float), at);
    for (std::int64_t row = 0; row < run.rows; ++row)
      std::copy_n(buffer.data() + row * run.pitch, run.rowVoxels,
                  out + run.boxVoxel + row * run.rowVoxels);
  });
}

void ScratchVolume::write(Index3 begin, Index3 count, const float* values) {
  forEachBoxRun(info_.dims, begin, count, sizeof(float), kWriteLimits, [&](const BoxRun& run) {
    const auto* source = reinterpret_cast<const char*>(values + run.boxVoxel);
    std::size_t left = static_cast<std::size_t>(run.rows * run.rowVoxels) * sizeof(float);
    auto at = static_cast<off_t>(run.fileVoxel * static_cast<std::int64_t>(sizeof(float)));
    while (left > 0) {
      const ssize_t put = ::pwrite(fd_, source, left, at);
      if (put <= 0) {
        if (put < 0 && errno == EINTR) continue;
        throw ResourceError("cannot write a scratch file: " + systemErrorText(errno), path_,
                            "is the disk full?");
      }
      source += put, left -= static_cast<std::size_t>(put), at += put;
    }
  });
}

}  // namespace kinvis
