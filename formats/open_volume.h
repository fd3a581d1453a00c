// Picks the reader for an input volume by its name and the command line's raw options.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "formats/volume.h"

namespace kinvis {

struct RawOptions {
  std::optional<Index3> dims;
  std::optional<ScalarType> type;
  Endian endian = Endian::kLittle;
  std::uint64_t headerBytes = 0;
};

struct VolumeRequest {
  // A file, "-" for standard input, or "file.h5:/path/to/dataset".
  std::string input;
  RawOptions raw;
  std::string gridName;                     // OpenVDB grid
  std::optional<std::int64_t> volumeIndex;  // NIfTI: which volume of a series (default 0)
  // Override the file's geometry (and give it to raw input).
  std::optional<Vec3d> spacing, origin;
  std::string spoolDir;  // for gzip data and standard input
};

// Formats: raw (with --dims and --type; also from standard input), NRRD (.nrrd, .nhdr),
// MetaImage (.mhd, .mha), INR (.inr, .inr.gz), NIfTI (.nii, .nii.gz, .hdr / .img), TIFF stacks
// (.tif, .tiff, or a folder of slices), OpenVDB (.vdb), HDF5 (file.h5:/dataset).
// Throws InputError for an unknown format or a bad file, UsageError for missing raw options.
// OpenVDB and HDF5 read in a child process (formats/isolated_volume.h), so a file that crashes
// them or makes them loop is an InputError too; the other readers are kinvis's own.
std::unique_ptr<VolumeSource> openVolume(const VolumeRequest& request);

// The list of accepted formats, for --help and error messages.
const char* supportedVolumeFormats();
// Whether `path` names a volume kinvis reads, by its extension or a file.h5:/dataset form.
bool looksLikeVolumeFile(const std::string& path);

}  // namespace kinvis
