// A small text file read whole (presets, camera paths): InputError naming the file when it
// cannot be opened or read, or is larger than a limit, so a wrong path never means reading
// gigabytes.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace kinvis {

// The bytes of `path`; `what` names the file in errors ("preset", "camera path").
std::string readTextFile(const std::string& path, std::string_view what,
                         std::uint64_t limitBytes = std::uint64_t{1} << 24);

}  // namespace kinvis
