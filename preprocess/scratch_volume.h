// A float32 raw file that holds a coarse level while it is being built from the finer one.
// It is named after the partial store so --resume finds it again, and written at random
// (pwrite) from several threads at once.
#pragma once

#include <cstdint>
#include <string>

#include "formats/volume.h"

namespace kinvis {

class ScratchVolume final : public VolumeSource {
 public:
  // Creates (or with `reuse`, reopens) a file of info.dims float voxels.
  ScratchVolume(const std::string& path, VolumeInfo info, bool reuse);
  ~ScratchVolume() override;
  ScratchVolume(const ScratchVolume&) = delete;
  ScratchVolume& operator=(const ScratchVolume&) = delete;
  const VolumeInfo& info() const override { return info_; }
  void read(Index3 begin, Index3 count, float* out) override;
  bool threadSafe() const override { return true; }
  void write(Index3 begin, Index3 count, const float* values);
  const std::string& path() const { return path_; }
  // Removes the file.
  void discard();

 private:
  void readBytes(char* target, std::size_t bytes, std::uint64_t offset) const;
  std::string path_;
  VolumeInfo info_;
  int fd_ = -1;
};

}  // namespace kinvis
