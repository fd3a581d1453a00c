// Text helpers shared by the readers of text-headed volume formats (NRRD, MetaImage, INR):
// trimming and splitting header lines, strict number parsing, quoting bytes for messages,
// reading a file's first bytes, and finding the data a header points at.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace kinvis::header_text {

// Far beyond any real header, small enough that a binary file given by mistake fails fast.
inline constexpr std::size_t kMaxHeaderBytes = std::size_t(1) << 20;

// Space, tab, CR, LF, FF or VT: the C locale's isspace without the locale.
bool isBlank(char c);
// `text` without blanks at either end.
std::string_view trim(std::string_view text);
std::string lowercase(std::string_view text);
std::string uppercase(std::string_view text);
// The blank-separated words of `text`, as views into it.
std::vector<std::string_view> splitWords(std::string_view text);
// The words joined by single spaces, lowercase: "unsigned   Short" -> "unsigned short".
std::string normalizedWords(std::string_view text);

// For messages: in double quotes, non-printable bytes shown as '?', cut after 60 bytes (then
// "...") so that a binary file cannot flood the terminal.
std::string quote(std::string_view text);

// The whole of `text` (blanks around it and one leading '+' allowed) as a number; nullopt when
// anything else is left over or the value does not fit.
std::optional<std::int64_t> parseInteger(std::string_view text);
// As parseInteger, for reals; "nan" and "inf" are accepted, callers decide what they mean.
std::optional<double> parseReal(std::string_view text);
// As parseReal, but nullopt for NaN and infinities.
std::optional<double> parseFiniteReal(std::string_view text);

// Up to `limit` bytes from the start of `path`; fewer if the file is shorter.
// Throws InputError when it cannot be opened or read.
std::string readFilePrefix(const std::string& path, std::size_t limit);

// The path of a detached data file named `name` in the header at `headerPath`: `name` itself
// when absolute, else relative to the header's folder.
std::string besideHeader(const std::string& headerPath, std::string_view name);
// Whether `path` is a regular file (following links); false on any error.
bool isRegularFile(const std::string& path);

// Where `dataBytes` of voxels begin when they end the file `dataPath` (NRRD "byte skip: -1",
// MetaImage "HeaderSize = -1"). Throws InputError when the file, after `dataStart`, is too
// short to hold them.
std::uint64_t trailingDataOffset(const std::string& dataPath, std::uint64_t dataStart,
                                 std::uint64_t dataBytes);

}  // namespace kinvis::header_text
