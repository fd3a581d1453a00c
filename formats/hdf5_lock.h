// Debian's HDF5 is built without thread safety, so every HDF5 call in kinvis holds this lock.
#pragma once

#include <mutex>

namespace kinvis {
std::recursive_mutex& hdf5Mutex();
using Hdf5Lock = std::lock_guard<std::recursive_mutex>;
}  // namespace kinvis
