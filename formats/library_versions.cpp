#include "formats/library_versions.h"

#include <blosc.h>
#include <hdf5.h>
#include <openvdb/version.h>
#include <tbb/version.h>
#include <zlib.h>

#include <nlohmann/json.hpp>

namespace kinvis {
std::string libraryVersions() {
  unsigned major = 0, minor = 0, release = 0;
  H5get_libversion(&major, &minor, &release);
  return std::string("OpenVDB ") + OPENVDB_LIBRARY_VERSION_STRING + ", HDF5 " +
         std::to_string(major) + "." + std::to_string(minor) + "." + std::to_string(release) +
         ", Blosc " + blosc_get_version_string() + ", TBB " + TBB_runtime_version() + ", zlib " +
         zlibVersion() + ", nlohmann-json " + std::to_string(NLOHMANN_JSON_VERSION_MAJOR) + "." +
         std::to_string(NLOHMANN_JSON_VERSION_MINOR) + "." +
         std::to_string(NLOHMANN_JSON_VERSION_PATCH);
}
}  // namespace kinvis
