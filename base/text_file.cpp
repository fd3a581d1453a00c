#include "base/text_file.h"

#include <fstream>

#include "base/byte_size.h"
#include "base/error.h"

namespace kinvis {

std::string readTextFile(const std::string& path, std::string_view what, std::uint64_t limitBytes) {
  const std::string name(what);
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw InputError("cannot open the " + name + " file", path);
  const auto size = static_cast<std::streamoff>(in.tellg());
  if (size < 0 || static_cast<std::uint64_t>(size) > limitBytes)
    throw InputError("the " + name + " file is over " + byteSizeText(limitBytes), path);
  std::string text(static_cast<std::size_t>(size), '\0');
  in.seekg(0);
  in.read(text.data(), size);
  if (!in) throw InputError("cannot read the " + name + " file", path);
  return text;
}

}  // namespace kinvis
