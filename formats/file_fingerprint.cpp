#include "formats/file_fingerprint.h"

#include <zlib.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <vector>

#include "base/error.h"

namespace kinvis {

std::string fileFingerprint(const std::filesystem::path& path) {
  constexpr std::uint64_t kPart = std::uint64_t{4} << 20;
  std::error_code error;
  const std::uint64_t size = std::filesystem::file_size(path, error);
  std::ifstream in(path, std::ios::binary);
  if (error || !in) throw InputError("cannot read", path.string());
  uLong crc = crc32(0L, Z_NULL, 0);
  const std::string sizeText = std::to_string(size);
  crc = crc32(crc, reinterpret_cast<const Bytef*>(sizeText.data()),
              static_cast<uInt>(sizeText.size()));
  std::vector<char> buffer;
  auto add = [&](std::uint64_t offset, std::uint64_t bytes) {
    buffer.resize(static_cast<std::size_t>(bytes));
    in.seekg(static_cast<std::streamoff>(offset));
    in.read(buffer.data(), static_cast<std::streamsize>(bytes));
    if (!in) throw InputError("cannot read", path.string());
    crc = crc32(crc, reinterpret_cast<const Bytef*>(buffer.data()), static_cast<uInt>(bytes));
  };
  if (size <= 2 * kPart) {
    add(0, size);
  } else {
    add(0, kPart);
    add(size - kPart, kPart);
  }
  char text[16];
  std::snprintf(text, sizeof text, "%08lx", static_cast<unsigned long>(crc));
  return sizeText + ":" + text;
}

}  // namespace kinvis
