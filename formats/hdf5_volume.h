// 3-D HDF5 datasets as volume sources.
#pragma once

#include <memory>
#include <string>

#include "formats/volume.h"

namespace kinvis {

// Splits a command-line spec "file.h5:/path/to/dataset" at the last ':' followed by '/'.
// Returns false (and leaves the outputs alone) when the spec has no such ':' or either part
// is empty.
bool splitHdf5Spec(const std::string& spec, std::string& file, std::string& dataset);

// Opens the dataset `datasetPath` of the HDF5 file at `path`. The dataset must be 3-D, stored
// in C order (z, y, x with x fastest, as h5py and most tools write), of an 8/16/32-bit integer
// or a 32/64-bit float type. Optional attributes on the dataset give the geometry:
//  - "spacing": 3 numbers in x, y, z order;
//  - "element_size_um": 3 numbers in z, y, x order, as ilastik and Fiji write it (used when
//    "spacing" is absent);
//  - "origin": 3 numbers in x, y, z order.
// Voxels are read on demand with hyperslab selections, so memory use does not grow with the
// dataset. Throws InputError naming the file and dataset on any failure. Reads in this process:
// openVolume (formats/open_volume.h) calls it in a reader process, as HDF5 trusts what a file
// states (tests/fuzz/README.md).
std::unique_ptr<VolumeSource> openHdf5Volume(const std::string& path,
                                             const std::string& datasetPath);

}  // namespace kinvis
