// A fingerprint of a file's content that is cheap at any size, to tell that a file changed
// since something recorded it (the input a preset was rendered from).
#pragma once

#include <filesystem>
#include <string>

namespace kinvis {

// "<size>:<crc32>": the CRC-32 of the file's first and last 4 MiB (the whole file when smaller)
// after its size in bytes. A file that changed anywhere in those parts, or changed its size,
// gets another fingerprint; one edited only in its middle may not. Throws InputError naming
// the file when it cannot be read.
std::string fileFingerprint(const std::filesystem::path& path);

}  // namespace kinvis
