// NIfTI-1 and NIfTI-2 (neuroimaging's volumes): `.nii` files, `.nii.gz` (the whole file
// gzip-compressed) and `.hdr` / `.img` pairs.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "formats/volume.h"

namespace kinvis {

// What a NIfTI header says, as read: the first three dimensions, how many 3-D volumes follow
// one another (the product of dim[4..7]; a time series has several), the voxels' type and
// byte order, where they start, the value map (scl_slope, scl_inter; identity when the slope
// is 0 or not finite, as nibabel reads it) and the affine from voxel indices to the scanner's
// right-anterior-superior world: the sform where sform_code > 0, else the qform where
// qform_code > 0, else none (voxel axes as world axes, pixdim the spacing: the standard's method
// 1; nibabel's fallback instead flips x and centres the origin, as Analyze did). The voxel type
// is datatype's; bitpix is not checked (nibabel and nifti1_io ignore it too).
struct NiftiHeader {
  int version = 1;  // 1 or 2
  Endian endian = Endian::kLittle;
  Index3 dims;
  std::int64_t volumes = 1;
  ScalarType type = ScalarType::kU8;
  std::uint64_t dataOffset = 0;  // bytes into dataPath (of the decompressed stream when gzip)
  std::string dataPath;          // the .nii itself, or the pair's .img
  bool gzip = false;
  double slope = 1, intercept = 0;
  enum class Affine { kNone, kQform, kSform } affine = Affine::kNone;
  std::array<Vec3d, 3> columns{};  // world step of one voxel along i, j, k
  Vec3d offset;                    // world position of voxel (0, 0, 0)
};

// Reads and checks the header of `path` (a .nii, .nii.gz, or either file of a .hdr / .img
// pair). Throws InputError naming the file and the field for anything malformed or
// unsupported (complex, RGB and 64-bit integer voxels; vectors per voxel, dim[5] > 1).
NiftiHeader readNiftiHeader(const std::string& path);

// The volume `volumeIndex` (default 0) of a NIfTI file, its axes turned onto the nearest
// axis-aligned frame of its affine with index z along superior (as nibabel's
// as_closest_canonical does: RAS+), values through the file's value map (then f32), spacing and
// origin from the affine, up axis "+z" when the file has one. `info().notes` says what a user
// should know: an oblique affine (the rotation dropped), a time series (which volume was read),
// no affine. Gzip-compressed voxels are spooled into `spoolDir`.
std::unique_ptr<VolumeSource> openNiftiVolume(const std::string& path,
                                              std::optional<std::int64_t> volumeIndex,
                                              const std::string& spoolDir);

}  // namespace kinvis
