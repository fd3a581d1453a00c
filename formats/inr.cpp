#include "formats/inr.h"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <map>
#include <optional>
#include <string_view>
#include <vector>

#include "base/error.h"
#include "formats/header_text.h"

namespace kinvis {

namespace {

// Real INR headers are 256 bytes; kMaxHeaderBytes keeps a binary file given by mistake from
// being read to its end.
constexpr std::size_t kHeaderBlock = 256;
constexpr std::string_view kMagic = "#INRIMAGE-4#{";
constexpr std::string_view kEndMarker = "\n##}\n";

using header_text::kMaxHeaderBytes;
using header_text::lowercase;
using header_text::normalizedWords;
using header_text::parseInteger;
using header_text::quote;
using header_text::trim;
using header_text::uppercase;

struct Entry {
  std::string value;
  int line = 0;
};

class InrKeys {
 public:
  explicit InrKeys(std::string path) : path_(std::move(path)) {}

  void add(std::string key, std::string_view value, int line) {
    const auto [at, added] = entries_.emplace(key, Entry{std::string(value), line});
    if (!added)
      throw InputError("key '" + key + "' appears twice (lines " + std::to_string(at->second.line) +
                           " and " + std::to_string(line) + ")",
                       path_);
  }
  const Entry* find(const std::string& key) const {
    const auto at = entries_.find(key);
    return at == entries_.end() ? nullptr : &at->second;
  }
  const Entry& require(const std::string& key) const {
    if (const Entry* entry = find(key)) return *entry;
    throw InputError("the required key '" + key + "' is missing", path_);
  }
  [[noreturn]] void fail(const std::string& key, const std::string& problem,
                         const std::string& hint = {}) const {
    const Entry* entry = find(key);
    throw InputError("key '" + key + "'" +
                         (entry ? " (line " + std::to_string(entry->line) + ")" : std::string()) +
                         ": " + problem,
                     path_, hint);
  }
  // A size: a positive integer, `fallback` when the key is absent.
  std::int64_t size(const std::string& key, std::optional<std::int64_t> fallback) const {
    const Entry* entry = fallback ? find(key) : &require(key);
    if (!entry) return *fallback;
    const auto value = parseInteger(entry->value);
    if (!value || *value < 1) fail(key, "expected a positive integer, got " + quote(entry->value));
    return *value;
  }
  double real(const std::string& key, double fallback) const {
    const Entry* entry = find(key);
    if (!entry) return fallback;
    const auto value = header_text::parseFiniteReal(entry->value);
    if (!value) fail(key, "expected a finite number, got " + quote(entry->value));
    return *value;
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::map<std::string, Entry> entries_;
};

struct GzipHeader {
  std::string text;         // from the magic up to and including the end marker
  std::uint64_t bytes = 0;  // the header's padded length: where the voxels begin
  bool compressed = false;
};

// Reads the header through zlib, which passes uncompressed files through unchanged.
GzipHeader readHeaderBlocks(const std::string& path) {
  gzFile file = gzopen(path.c_str(), "rb");
  if (!file) throw InputError("cannot open: " + systemErrorText(errno), path);
  GzipHeader header;
  std::string text;
  std::size_t markerAt = std::string::npos;
  bool ended = false;
  std::array<char, kHeaderBlock> block;
  while (markerAt == std::string::npos && !ended && text.size() < kMaxHeaderBytes) {
    const int got = gzread(file, block.data(), static_cast<unsigned>(block.size()));
    if (got < 0) {
      int code = 0;
      const std::string message = gzerror(file, &code);
      gzclose(file);
      throw InputError("corrupt gzip data: " + message, path);
    }
    ended = got < static_cast<int>(block.size());
    text.append(block.data(), static_cast<std::size_t>(got));
    if (!text.starts_with(kMagic.substr(0, std::min(text.size(), kMagic.size()))) ||
        (ended && text.size() < kMagic.size())) {
      gzclose(file);
      throw InputError("not an INRIMAGE-4 file: it does not start with \"#INRIMAGE-4#{\"", path);
    }
    // Search again from where the marker could start, so one straddling two blocks is found.
    const std::size_t from = text.size() > static_cast<std::size_t>(got) + kEndMarker.size()
                                 ? text.size() - static_cast<std::size_t>(got) - kEndMarker.size()
                                 : 0;
    markerAt = text.find(kEndMarker, from);
  }
  header.compressed = gzdirect(file) == 0;
  gzclose(file);
  if (markerAt == std::string::npos) {
    if (ended) throw InputError("the header ends without its \"##}\" end marker", path);
    throw InputError("the header does not end within its first 1 MiB", path,
                     "an INRIMAGE-4 header ends with a \"##}\" line");
  }
  const std::size_t markerEnd = markerAt + kEndMarker.size();
  header.text = text.substr(0, markerEnd);
  header.bytes = (markerEnd + kHeaderBlock - 1) / kHeaderBlock * kHeaderBlock;
  return header;
}

// KEY=VALUE lines between the magic and the end marker; "#" lines are comments.
void parseInrLines(std::string_view text, InrKeys& keys) {
  std::size_t pos = text.find('\n') + 1;  // after the magic
  int lineNumber = 1;
  const std::size_t end = text.size() - kEndMarker.size() + 1;  // the marker's "##}" line
  while (pos < end) {
    std::size_t lineEnd = text.find('\n', pos);
    if (lineEnd == std::string_view::npos || lineEnd > end) lineEnd = end;
    const std::string_view line = trim(text.substr(pos, lineEnd - pos));
    ++lineNumber;
    pos = lineEnd + 1;
    if (line.empty() || line.front() == '#') continue;
    const std::size_t equals = line.find('=');
    if (equals == std::string_view::npos || equals == 0)
      throw InputError(
          "line " + std::to_string(lineNumber) + ": expected \"KEY=VALUE\", got " + quote(line),
          keys.path());
    keys.add(uppercase(trim(line.substr(0, equals))), trim(line.substr(equals + 1)), lineNumber);
  }
}

ScalarType inrType(const InrKeys& keys) {
  const std::string type = normalizedWords(keys.require("TYPE").value);
  const Entry& pixsize = keys.require("PIXSIZE");
  const std::string bitsText = normalizedWords(pixsize.value);
  const std::string_view number = std::string_view(bitsText).substr(0, bitsText.find(' '));
  const auto bits = parseInteger(number);
  if (!bits || (bitsText.size() > number.size() && bitsText.substr(number.size()) != " bits"))
    keys.fail("PIXSIZE", "expected \"8 bits\", \"16 bits\", \"32 bits\" or \"64 bits\", got " +
                             quote(pixsize.value));
  if (type == "float") {
    if (*bits == 32) return ScalarType::kF32;
    if (*bits == 64) return ScalarType::kF64;
    keys.fail("PIXSIZE", "float voxels must have 32 or 64 bits, not " + std::to_string(*bits));
  }
  if (type == "unsigned fixed" || type == "signed fixed") {
    const bool isSigned = type == "signed fixed";
    switch (*bits) {
      case 8:
        return isSigned ? ScalarType::kI8 : ScalarType::kU8;
      case 16:
        return isSigned ? ScalarType::kI16 : ScalarType::kU16;
      case 32:
        return isSigned ? ScalarType::kI32 : ScalarType::kU32;
      case 64:
        keys.fail("PIXSIZE", "64-bit integer voxels are not supported",
                  "convert the volume to 32-bit integers or float");
      default:
        keys.fail("PIXSIZE",
                  "integer voxels must have 8, 16 or 32 bits, not " + std::to_string(*bits));
    }
  }
  keys.fail("TYPE", "unknown voxel type " + quote(type),
            "expected \"unsigned fixed\", \"signed fixed\" or \"float\"");
}

Endian inrEndian(const InrKeys& keys) {
  const Entry* cpu = keys.find("CPU");
  if (!cpu) return Endian::kLittle;
  const std::string name = lowercase(cpu->value);
  if (name == "decm" || name == "alpha" || name == "pc") return Endian::kLittle;
  if (name == "sun" || name == "sgi") return Endian::kBig;
  keys.fail("CPU", "unknown CPU " + quote(cpu->value),
            "expected decm, alpha or pc (little endian) or sun or sgi (big endian)");
}

}  // namespace

RawLayout readInrHeader(const std::string& path) {
  const GzipHeader header = readHeaderBlocks(path);
  InrKeys keys(path);
  parseInrLines(header.text, keys);

  RawLayout layout;
  VolumeInfo& info = layout.info;
  info.description = path;
  info.dims = {keys.size("XDIM", std::nullopt), keys.size("YDIM", std::nullopt),
               keys.size("ZDIM", 1)};
  if (const std::int64_t channels = keys.size("VDIM", 1); channels != 1)
    keys.fail("VDIM", "kinvis reads scalar volumes (VDIM=1), not " + std::to_string(channels) +
                          " values per voxel");
  info.type = inrType(keys);
  const std::array<std::string, 3> spacingKeys = {"VX", "VY", "VZ"};
  const std::array<std::string, 3> originKeys = {"TX", "TY", "TZ"};
  for (int axis = 0; axis < 3; ++axis) {
    const auto index = static_cast<std::size_t>(axis);
    info.spacing[axis] = keys.real(spacingKeys[index], 1.0);
    if (!(info.spacing[axis] > 0.0)) keys.fail(spacingKeys[index], "the spacing must be positive");
    info.origin[axis] = keys.real(originKeys[index], 0.0);
  }
  layout.endian = inrEndian(keys);
  validateVolumeInfo(info, path);

  layout.dataPath = path;
  layout.offset = header.bytes;
  layout.gzip = header.compressed;
  layout.exactSize = true;
  return layout;
}

}  // namespace kinvis
