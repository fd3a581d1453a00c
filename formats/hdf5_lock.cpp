#include "formats/hdf5_lock.h"

namespace kinvis {
std::recursive_mutex& hdf5Mutex() {
  static std::recursive_mutex mutex;
  return mutex;
}
}  // namespace kinvis
