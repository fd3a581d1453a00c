// OpenVDB grids as volume sources. OpenVDB itself is confined to vdb_volume.cpp, so nothing
// that includes this header needs OpenVDB's headers or its compile flags.
#pragma once

#include <memory>
#include <string>

#include "formats/volume.h"

namespace kinvis {

// Opens the scalar grid `gridName` of the .vdb file at `path`, or, when `gridName` is empty,
// the file's first scalar (float or double) grid in name order. The volume is the grid's
// active-voxel bounding box; voxels outside the active set read as the grid's stored value there
// (the background away from any data). Spacing and origin come from the grid's transform, which
// must be an axis-aligned scale and translation.
//
// The whole grid is loaded into memory (it is sparse, so this is the size of its active data,
// not of the bounding box); the memory bound for VDB input is therefore the grid's size.
// Throws InputError naming the file on an unreadable file, a missing or non-scalar grid (the
// message lists the grids there are), an empty grid or an unsupported transform.
// Reads in this process: openVolume (formats/open_volume.h) calls it in a reader process, as
// OpenVDB trusts the sizes a file states (tests/fuzz/README.md).
std::unique_ptr<VolumeSource> openVdbVolume(const std::string& path, const std::string& gridName);

}  // namespace kinvis
