#include "base/error.h"

#include <cstring>

namespace kinvis {
namespace {
std::string compose(const std::string& what, const std::string& where, const std::string& hint) {
  std::string line = where.empty() ? what : where + ": " + what;
  if (!hint.empty()) line += " (" + hint + ")";
  return line;
}
}  // namespace

Error::Error(ExitCode code, std::string what, std::string where, std::string hint)
    : std::runtime_error(compose(what, where, hint)),
      code_(code),
      problem_(std::move(what)),
      where_(std::move(where)),
      hint_(std::move(hint)) {}

std::string systemErrorText(int errnum) {
  char buffer[256];
  // GNU strerror_r returns a pointer that may or may not be into the buffer.
  return std::string(strerror_r(errnum, buffer, sizeof buffer));
}

}  // namespace kinvis
