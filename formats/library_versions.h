#pragma once

#include <string>

namespace kinvis {
// "OpenVDB 10.0.1, HDF5 1.10.8, Blosc 1.21.3, TBB 2021.8.0, zlib 1.2.13, ..." for --version.
std::string libraryVersions();
}  // namespace kinvis
