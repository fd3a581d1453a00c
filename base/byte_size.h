// Byte sizes as people write them: "2G", "512M", "64MiB", "1048576".
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace kinvis {

// A count of bytes, a type of its own so that settings, flags and presets read and write it as
// text with a unit.
struct ByteSize {
  std::uint64_t bytes = 0;
  friend bool operator==(ByteSize, ByteSize) = default;
};

// "2G", "512M", "64MiB", "1.5G", "1048576" (K, M, G, T are powers of 1024) -> bytes; throws
// UsageError naming `what` (a flag or a setting's key) when the text is not a positive size.
std::uint64_t parseByteSize(std::string_view text, std::string_view what);
// The shortest exact text parseByteSize reads back: "1G", "384M", "1536K", or the bytes.
std::string byteSizeText(std::uint64_t bytes);

}  // namespace kinvis
