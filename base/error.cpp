#include "base/error.h"

#include <algorithm>
#include <cstring>

namespace kinvis {
namespace {
std::string compose(const std::string& what, const std::string& where, const std::string& hint,
                    const OptionSpelling& spell) {
  std::string line = spellOptions(what, spell);
  if (!where.empty()) line = where + ": " + line;
  if (!hint.empty()) line += " (" + spellOptions(hint, spell) + ")";
  return line;
}
}  // namespace

std::string spellOptions(std::string_view text, const OptionSpelling& spell) {
  std::string result;
  std::size_t at = 0;
  while (at < text.size()) {
    const std::size_t open = text.find('{', at);
    const std::size_t close = open == text.npos ? text.npos : text.find('}', open);
    if (close == text.npos) break;
    const std::string_view option = text.substr(open + 1, close - open - 1);
    result.append(text.substr(at, open - at));
    // Only a name is an option: other braces (a JSON parser's message) stay as they are.
    const bool isName = !option.empty() && std::all_of(option.begin(), option.end(), [](char c) {
      return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' || c == '_';
    });
    if (!isName) {
      result += '{';
      at = open + 1;
      continue;
    }
    result += spell ? spell(option) : "`" + std::string(option) + "`";
    at = close + 1;
  }
  result.append(text.substr(at));
  return result;
}

std::string Error::message(const OptionSpelling& spell) const {
  return compose(problem_, where_, hint_, spell);
}

Error::Error(ExitCode code, std::string what, std::string where, std::string hint)
    : std::runtime_error(compose(what, where, hint, {})),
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
