// A file's voxel axes turned onto the world's: the nearest axis-aligned frame of an affine
// (NIfTI's qform and sform, DICOM's orientation) and a volume read through it, its values
// optionally mapped linearly (NIfTI's scl_slope and scl_inter, DICOM's rescale).
#pragma once

#include <array>
#include <memory>
#include <string>

#include "formats/volume.h"

namespace kinvis {

// Which file axis runs along each world axis: world axis w is the file's axis `axis[w]`,
// reversed where `flip[w]` (the file counts it down the world axis).
struct AxisFrame {
  std::array<int, 3> axis{0, 1, 2};
  std::array<bool, 3> flip{false, false, false};
  bool identity() const {
    return axis == std::array<int, 3>{0, 1, 2} && !flip[0] && !flip[1] && !flip[2];
  }
};

// What an affine from voxel indices to world coordinates (world = columns · index + offset)
// comes to in its nearest axis-aligned frame: each file axis assigned to the world axis it runs
// most nearly along (the largest component of all first, then the largest left; nibabel's
// io_orientation takes the file axes in order after removing shear, which chooses otherwise
// only for axes over about 30° oblique),
// the spacing the columns' lengths, the origin the world position of the corner voxel that
// becomes index 0. Exact for an affine without rotation; for an oblique one, the rotation to
// the nearest frame is dropped and `obliqueDegrees` says how large it was at most.
struct NearestFrame {
  AxisFrame frame;
  Index3 dims;  // along the world axes
  Vec3d spacing, origin;
  double obliqueDegrees = 0;
};
// `columns[a]` is the world step of one voxel along file axis a. Throws InputError naming
// `where` when a column is zero or not finite, or two run along the same direction.
NearestFrame nearestAxisFrame(const std::array<Vec3d, 3>& columns, Vec3d offset, Index3 fileDims,
                              const std::string& where);

// The file axes' world directions in the anatomical letters of a right-anterior-superior
// world, e.g. "LAS" for a file whose x index runs towards the left (FreeSurfer's and nibabel's
// axis codes).
std::string axisCodes(const AxisFrame& frame);

// Reads `file` through `frame`, voxel v becoming scale · v + shift (in double, then float;
// a voxel that leaves float's range is an InputError). `info` describes the result (dims
// along the world axes, its geometry and type). Returns `file` itself when the frame is the
// identity and the map is too, with `info` in place of its own. Each read holds a buffer of at
// most kOrientBufferBytes (or one plane of the box, if larger) while it runs.
inline constexpr std::uint64_t kOrientBufferBytes = std::uint64_t(1) << 20;
std::unique_ptr<VolumeSource> orientVolume(std::unique_ptr<VolumeSource> file,
                                           const AxisFrame& frame, double scale, double shift,
                                           VolumeInfo info);

}  // namespace kinvis
