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

// Calls visit(fileVoxel, boxVoxel, voxels) for each run of the box that is contiguous in the
// file: rows merge into planes when the box spans the full width, planes into one run when it
// also spans the full height. A tile then costs a few system calls rather than one per row,
// and system calls are expensive on virtual machines.
template <typename Visit>
void forEachRun(Index3 dims, Index3 begin, Index3 count, Visit&& visit) {
  std::int64_t rowsPerRun = 1, planesPerRun = 1;
  if (count.x == dims.x) {
    rowsPerRun = count.y;
    if (count.y == dims.y) planesPerRun = count.z;
  }
  for (std::int64_t z = 0; z < count.z; z += planesPerRun)
    for (std::int64_t y = 0; y < count.y; y += rowsPerRun)
      visit(((begin.z + z) * dims.y + (begin.y + y)) * dims.x + begin.x,
            (z * count.y + y) * count.x, count.x * rowsPerRun * planesPerRun);
}

}  // namespace

void ScratchVolume::read(Index3 begin, Index3 count, float* out) {
  forEachRun(info_.dims, begin, count,
             [&](std::int64_t fileVoxel, std::int64_t boxVoxel, std::int64_t voxels) {
               auto* target = reinterpret_cast<char*>(out + boxVoxel);
               std::size_t left = static_cast<std::size_t>(voxels) * 4;
               auto at = static_cast<off_t>(fileVoxel * 4);
               while (left > 0) {
                 const ssize_t got = ::pread(fd_, target, left, at);
                 if (got <= 0) {
                   if (got < 0 && errno == EINTR) continue;
                   throw InputError("cannot read a scratch file", path_);
                 }
                 target += got, left -= static_cast<std::size_t>(got), at += got;
               }
             });
}

void ScratchVolume::write(Index3 begin, Index3 count, const float* values) {
  forEachRun(info_.dims, begin, count,
             [&](std::int64_t fileVoxel, std::int64_t boxVoxel, std::int64_t voxels) {
               const auto* source = reinterpret_cast<const char*>(values + boxVoxel);
               std::size_t left = static_cast<std::size_t>(voxels) * 4;
               auto at = static_cast<off_t>(fileVoxel * 4);
               while (left > 0) {
                 const ssize_t put = ::pwrite(fd_, source, left, at);
                 if (put <= 0) {
                   if (put < 0 && errno == EINTR) continue;
                   throw ResourceError("cannot write a scratch file: " + systemErrorText(errno),
                                       path_, "is the disk full?");
                 }
                 source += put, left -= static_cast<std::size_t>(put), at += put;
               }
             });
}

}  // namespace kinvis
