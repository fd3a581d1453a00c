// TIFF stacks (microscopy's volumes, Fiji's and ImageJ's files) through libtiff: a multi-page
// TIFF, each page a slice, or a folder of single-page TIFF slices.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "formats/volume.h"

namespace kinvis {

// The slices of a folder: its .tif and .tiff files in their names' natural order ("z2"
// before "z10": runs of digits compare as numbers). Empty when it has none.
std::vector<std::string> tiffSliceFiles(const std::string& folder);

// Opens a multi-page TIFF (`path` a file; page z is slice z) or a folder of single-page TIFFs
// (tiffSliceFiles). Every slice must have the first's size and voxel type: one greyscale sample
// of 8, 16 or 32-bit integers, signed or not, or 32 or 64-bit floats, stripped or tiled, any
// compression libtiff decodes. The voxel size comes from ImageJ's metadata (x and y from the
// resolution, z from its `spacing=`), else it is 1 and a note says so. Slices are decoded in
// order once, into a spool file in `spoolDir`, then read at random. `spacingGiven`: the caller
// sets the voxel size (no note when the file has none). Throws InputError naming the file (and
// page) for anything it cannot read.
std::unique_ptr<VolumeSource> openTiffVolume(const std::string& path, const std::string& spoolDir,
                                             bool spacingGiven = false);

}  // namespace kinvis
