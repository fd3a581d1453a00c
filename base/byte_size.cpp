#include "base/byte_size.h"

#include <cctype>
#include <exception>

#include "base/error.h"

namespace kinvis {

std::uint64_t parseByteSize(std::string_view text, std::string_view what) {
  const std::string name(what), given(text);
  std::size_t end = 0;
  double value = 0;
  try {
    value = std::stod(given, &end);
  } catch (const std::exception&) {
    throw UsageError(name + ": not a byte size: '" + given + "'", "for example 512M or 2G");
  }
  std::string unit = given.substr(end);
  for (char& c : unit) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  double scale = 1;
  if (unit == "" || unit == "B")
    scale = 1;
  else if (unit == "K" || unit == "KB" || unit == "KIB")
    scale = 1024.0;
  else if (unit == "M" || unit == "MB" || unit == "MIB")
    scale = 1024.0 * 1024;
  else if (unit == "G" || unit == "GB" || unit == "GIB")
    scale = 1024.0 * 1024 * 1024;
  else if (unit == "T" || unit == "TB" || unit == "TIB")
    scale = 1024.0 * 1024 * 1024 * 1024;
  else
    throw UsageError(name + ": unknown size unit in '" + given + "'", "use K, M, G or T");
  if (!(value > 0) || value * scale > 1e18)
    throw UsageError(name + ": byte size out of range: '" + given + "'");
  return static_cast<std::uint64_t>(value * scale);
}

std::string byteSizeText(std::uint64_t bytes) {
  const char* units[] = {"T", "G", "M", "K"};
  for (int i = 0; i < 4; ++i) {
    const std::uint64_t unit = std::uint64_t{1} << (10 * (4 - i));
    if (bytes > 0 && bytes % unit == 0) return std::to_string(bytes / unit) + units[i];
  }
  return std::to_string(bytes);
}

}  // namespace kinvis
