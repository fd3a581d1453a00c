// NRRD headers (Teem's "nearly raw raster data", http://teem.sourceforge.net/nrrd/format.html):
// `.nrrd` files with the voxels attached after the header, and `.nhdr` headers whose
// `data file:` names the voxel file.
#pragma once

#include <string>

#include "formats/volume.h"

namespace kinvis {

// Reads the header of a 3-D scalar NRRD (NRRD0001 to NRRD0005) and says where its voxels are.
//
// Supported: every standard `type:` spelling of 8-, 16- and 32-bit integers, float and double;
// `dimension: 3`, or 4 with a leading axis of size 1; `encoding: raw` and `gzip`/`gz`;
// `endian:`; `spacings:` or `space directions:`; `space origin:`; `byte skip:` (-1 = the voxels
// end the file, raw only); `line skip:`; `data file:` (one file, relative to the header's
// folder). Comments and `key:=value` lines are ignored, and so are fields kinvis has no use for
// (kinds, centers, units, ...).
//
// Space directions must be axis-aligned: the direction of axis i must lie along world axis i
// (components below 1e-6 of its length elsewhere are taken as rounding). The lengths become the
// spacings; a negative direction (a flipped axis, as in LPS/RAS conversions) is read unflipped,
// since kinvis volumes have positive spacings. Rotated or permuted directions throw, because
// silently dropping them would misplace the volume. A spacing of `nan` means unknown and reads
// as 1.
//
// Throws InputError naming the file and the field for anything malformed or unsupported,
// without reading more than 1 MiB of header.
RawLayout readNrrdHeader(const std::string& path);

}  // namespace kinvis
