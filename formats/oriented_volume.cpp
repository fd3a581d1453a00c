#include "formats/oriented_volume.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "base/check.h"
#include "base/error.h"

namespace kinvis {

NearestFrame nearestAxisFrame(const std::array<Vec3d, 3>& columns, Vec3d offset, Index3 fileDims,
                              const std::string& where) {
  std::array<double, 3> norms{};
  for (int a = 0; a < 3; ++a) {
    const Vec3d& c = columns[static_cast<std::size_t>(a)];
    norms[static_cast<std::size_t>(a)] = length(c);
    if (!std::isfinite(c.x) || !std::isfinite(c.y) || !std::isfinite(c.z) ||
        !(norms[static_cast<std::size_t>(a)] > 0))
      throw InputError(std::string("the voxel axis ") + "ijk"[a] +
                           " has no direction in the world (its affine column is zero or not "
                           "finite)",
                       where);
  }
  if (!std::isfinite(offset.x) || !std::isfinite(offset.y) || !std::isfinite(offset.z))
    throw InputError("the affine's offset is not finite", where);
  // The largest |component| of the unit columns first, then the largest left among the other
  // rows and columns, and the last pair.
  NearestFrame result;
  std::array<bool, 3> fileTaken{}, worldTaken{};
  for (int round = 0; round < 3; ++round) {
    double best = -1;
    int bestFile = -1, bestWorld = -1;
    for (int a = 0; a < 3; ++a)
      for (int w = 0; w < 3; ++w) {
        if (fileTaken[static_cast<std::size_t>(a)] || worldTaken[static_cast<std::size_t>(w)])
          continue;
        const double share =
            std::abs(columns[static_cast<std::size_t>(a)][w]) / norms[static_cast<std::size_t>(a)];
        if (share > best) {
          best = share;
          bestFile = a;
          bestWorld = w;
        }
      }
    fileTaken[static_cast<std::size_t>(bestFile)] = true;
    worldTaken[static_cast<std::size_t>(bestWorld)] = true;
    const auto w = static_cast<std::size_t>(bestWorld);
    result.frame.axis[w] = bestFile;
    result.frame.flip[w] = columns[static_cast<std::size_t>(bestFile)][bestWorld] < 0;
    // Two columns along one direction leave the last with no share of its world axis.
    if (!(best > 1e-6))
      throw InputError("the affine is singular: two voxel axes run along the same direction",
                       where);
    result.obliqueDegrees =
        std::max(result.obliqueDegrees, std::acos(std::min(best, 1.0)) * 180 / std::numbers::pi);
  }
  Vec3d corner = offset;  // the file voxel that becomes index 0
  for (int w = 0; w < 3; ++w) {
    const auto wi = static_cast<std::size_t>(w);
    const int a = result.frame.axis[wi];
    result.dims[w] = fileDims[a];
    result.spacing[w] = norms[static_cast<std::size_t>(a)];
    if (result.frame.flip[wi])
      corner = corner + columns[static_cast<std::size_t>(a)] * static_cast<double>(fileDims[a] - 1);
  }
  result.origin = corner;
  return result;
}

std::string axisCodes(const AxisFrame& frame) {
  static constexpr char kTowards[3][2] = {{'R', 'L'}, {'A', 'P'}, {'S', 'I'}};
  std::string codes(3, '?');
  for (int w = 0; w < 3; ++w) {
    const auto wi = static_cast<std::size_t>(w);
    codes[static_cast<std::size_t>(frame.axis[wi])] = kTowards[w][frame.flip[wi] ? 1 : 0];
  }
  return codes;
}

namespace {

class OrientedVolume final : public VolumeSource {
 public:
  OrientedVolume(std::unique_ptr<VolumeSource> file, const AxisFrame& frame, double scale,
                 double shift, VolumeInfo info)
      : file_(std::move(file)),
        frame_(frame),
        scale_(scale),
        shift_(shift),
        info_(std::move(info)) {
    const Index3 fileDims = file_->info().dims;
    for (int w = 0; w < 3; ++w)
      KINVIS_CHECK_EQ(info_.dims[w], fileDims[frame_.axis[static_cast<std::size_t>(w)]]);
  }
  const VolumeInfo& info() const override { return info_; }
  bool threadSafe() const override { return file_->threadSafe(); }

  void read(Index3 begin, Index3 count, float* out) override {
    checkBoxInside(begin, count, info_.dims);
    if (count.x <= 0 || count.y <= 0 || count.z <= 0) return;
    // Slabs of the box across the world axis the file's z runs along, as thick as the buffer
    // holds: each slab is whole planes of the file, so its reads are contiguous runs whatever
    // the permutation (slabs across world z read a thin range of every file row when world z
    // is the file's x: 3.4 times slower on a 384³ volume).
    int c = 0;
    while (frame_.axis[static_cast<std::size_t>(c)] != 2) ++c;
    const std::int64_t across = count.volume() / count[c];
    const std::int64_t thickness = std::clamp<std::int64_t>(
        static_cast<std::int64_t>(kOrientBufferBytes / sizeof(float)) / across, 1, count[c]);
    const bool mapped = scale_ != 1 || shift_ != 0;
    std::vector<float> buffer;  // per read: one volume may wrap another
    for (std::int64_t from0 = 0; from0 < count[c]; from0 += thickness) {
      Index3 part = count, offset{0, 0, 0};  // the slab, and where it starts in the box
      part[c] = std::min(thickness, count[c] - from0);
      offset[c] = from0;
      // The same slab in the file's axes.
      Index3 fileBegin, fileCount;
      for (int w = 0; w < 3; ++w) {
        const int a = frame_.axis[static_cast<std::size_t>(w)];
        const std::int64_t first = begin[w] + offset[w];
        fileCount[a] = part[w];
        fileBegin[a] =
            frame_.flip[static_cast<std::size_t>(w)] ? info_.dims[w] - (first + part[w]) : first;
      }
      buffer.resize(static_cast<std::size_t>(part.volume()));
      file_->read(fileBegin, fileCount, buffer.data());
      // Where a step along each world axis goes in the buffer, and where index 0 is.
      const std::int64_t fileStride[3] = {1, fileCount.x, fileCount.x * fileCount.y};
      std::int64_t step[3], start = 0;
      for (int w = 0; w < 3; ++w) {
        const auto wi = static_cast<std::size_t>(w);
        const std::int64_t stride = fileStride[frame_.axis[wi]];
        step[w] = frame_.flip[wi] ? -stride : stride;
        if (frame_.flip[wi]) start += (part[w] - 1) * stride;
      }
      for (std::int64_t z = 0; z < part.z; ++z)
        for (std::int64_t y = 0; y < part.y; ++y) {
          const float* from = buffer.data() + start + z * step[2] + y * step[1];
          float* row = out + ((offset.z + z) * count.y + offset.y + y) * count.x + offset.x;
          if (!mapped) {
            for (std::int64_t x = 0; x < part.x; ++x) row[x] = from[x * step[0]];
            continue;
          }
          for (std::int64_t x = 0; x < part.x; ++x) {
            row[x] = static_cast<float>(scale_ * static_cast<double>(from[x * step[0]]) + shift_);
            if (!std::isfinite(row[x]))
              throwNonFiniteVoxel(
                  row[x], {begin.x + offset.x + x, begin.y + offset.y + y, begin.z + offset.z + z},
                  info_.description);
          }
        }
    }
  }

 private:
  std::unique_ptr<VolumeSource> file_;
  AxisFrame frame_;
  double scale_, shift_;
  VolumeInfo info_;
};

// A source with another description of itself (its geometry), read as it is.
class RedescribedVolume final : public VolumeSource {
 public:
  RedescribedVolume(std::unique_ptr<VolumeSource> file, VolumeInfo info)
      : file_(std::move(file)), info_(std::move(info)) {}
  const VolumeInfo& info() const override { return info_; }
  bool threadSafe() const override { return file_->threadSafe(); }
  void read(Index3 begin, Index3 count, float* out) override { file_->read(begin, count, out); }

 private:
  std::unique_ptr<VolumeSource> file_;
  VolumeInfo info_;
};

}  // namespace

std::unique_ptr<VolumeSource> orientVolume(std::unique_ptr<VolumeSource> file,
                                           const AxisFrame& frame, double scale, double shift,
                                           VolumeInfo info) {
  validateVolumeInfo(info, info.description);
  if (frame.identity() && scale == 1 && shift == 0)
    return std::make_unique<RedescribedVolume>(std::move(file), std::move(info));
  return std::make_unique<OrientedVolume>(std::move(file), frame, scale, shift, std::move(info));
}

}  // namespace kinvis
