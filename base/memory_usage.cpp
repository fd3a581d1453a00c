#include "base/memory_usage.h"

#include <sys/resource.h>

namespace kinvis {

std::uint64_t peakRssBytes() {
  struct rusage usage = {};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<std::uint64_t>(usage.ru_maxrss) * 1024;
}

}  // namespace kinvis
