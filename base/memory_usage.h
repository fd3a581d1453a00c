// What this process holds in memory, for reports and benchmarks.
#pragma once

#include <cstdint>

namespace kinvis {

// Peak resident set size of this process so far (getrusage), in bytes.
std::uint64_t peakRssBytes();

}  // namespace kinvis
