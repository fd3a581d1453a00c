#include "formats/header_text.h"

#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "base/error.h"

namespace kinvis::header_text {

namespace {

// from_chars over the whole of the trimmed text, after one optional '+' (which from_chars
// itself rejects).
template <typename Number>
std::optional<Number> parseWhole(std::string_view text) {
  text = trim(text);
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  Number value{};
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || error != std::errc() || end != text.data() + text.size()) return std::nullopt;
  return value;
}

template <typename Map>
std::string mapCharacters(std::string_view text, Map map) {
  std::string out(text);
  for (char& c : out) c = static_cast<char>(map(static_cast<unsigned char>(c)));
  return out;
}

}  // namespace

bool isBlank(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v';
}

std::string_view trim(std::string_view text) {
  while (!text.empty() && isBlank(text.front())) text.remove_prefix(1);
  while (!text.empty() && isBlank(text.back())) text.remove_suffix(1);
  return text;
}

std::string lowercase(std::string_view text) {
  return mapCharacters(text, [](unsigned char c) { return std::tolower(c); });
}

std::string uppercase(std::string_view text) {
  return mapCharacters(text, [](unsigned char c) { return std::toupper(c); });
}

std::vector<std::string_view> splitWords(std::string_view text) {
  std::vector<std::string_view> words;
  std::size_t pos = 0;
  while (pos < text.size()) {
    while (pos < text.size() && isBlank(text[pos])) ++pos;
    const std::size_t begin = pos;
    while (pos < text.size() && !isBlank(text[pos])) ++pos;
    if (pos > begin) words.push_back(text.substr(begin, pos - begin));
  }
  return words;
}

std::string normalizedWords(std::string_view text) {
  std::string out;
  for (std::string_view word : splitWords(text)) {
    if (!out.empty()) out += ' ';
    out += lowercase(word);
  }
  return out;
}

std::string quote(std::string_view text) {
  constexpr std::size_t kShown = 60;
  std::string out = "\"";
  for (char c : text.substr(0, kShown))
    out += std::isprint(static_cast<unsigned char>(c)) ? c : '?';
  if (text.size() > kShown) out += "...";
  return out + "\"";
}

std::optional<std::int64_t> parseInteger(std::string_view text) {
  return parseWhole<std::int64_t>(text);
}

std::optional<double> parseReal(std::string_view text) {
  return parseWhole<double>(text);
}

std::optional<double> parseFiniteReal(std::string_view text) {
  const auto value = parseReal(text);
  if (!value || !std::isfinite(*value)) return std::nullopt;
  return value;
}

std::string readFilePrefix(const std::string& path, std::size_t limit) {
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (!file) throw InputError("cannot open: " + systemErrorText(errno), path);
  std::string bytes(limit, '\0');
  const std::size_t got = std::fread(bytes.data(), 1, limit, file);
  const bool failed = std::ferror(file) != 0;
  std::fclose(file);
  if (failed) throw InputError("cannot read the header", path);
  bytes.resize(got);
  return bytes;
}

std::string besideHeader(const std::string& headerPath, std::string_view name) {
  const std::filesystem::path named(name);
  return (named.is_absolute() ? named : std::filesystem::path(headerPath).parent_path() / named)
      .string();
}

bool isRegularFile(const std::string& path) {
  std::error_code error;
  return std::filesystem::is_regular_file(path, error);
}

std::uint64_t trailingDataOffset(const std::string& dataPath, std::uint64_t dataStart,
                                 std::uint64_t dataBytes) {
  std::error_code error;
  const std::uintmax_t fileBytes = std::filesystem::file_size(dataPath, error);
  if (error) throw InputError("cannot get the size: " + error.message(), dataPath);
  if (fileBytes < dataStart + dataBytes)
    throw InputError("the data file has " + std::to_string(fileBytes) + " bytes, fewer than the " +
                         std::to_string(dataBytes) + " bytes of voxels the header describes",
                     dataPath);
  return fileBytes - dataBytes;
}

}  // namespace kinvis::header_text
