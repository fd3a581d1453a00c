#include "formats/metaimage.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <map>
#include <optional>
#include <string_view>
#include <vector>

#include "base/error.h"
#include "formats/header_text.h"

namespace kinvis {

namespace {

using header_text::kMaxHeaderBytes;
using header_text::lowercase;
using header_text::parseInteger;
using header_text::quote;
using header_text::splitWords;
using header_text::trim;

bool isKeyName(std::string_view key) {
  if (key.empty()) return false;
  for (char c : key)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_') return false;
  return true;
}

struct ElementTypeName {
  std::string_view name;
  ScalarType type;
};
constexpr std::array<ElementTypeName, 8> kElementTypes = {{
    {"MET_UCHAR", ScalarType::kU8},
    {"MET_CHAR", ScalarType::kI8},
    {"MET_USHORT", ScalarType::kU16},
    {"MET_SHORT", ScalarType::kI16},
    {"MET_UINT", ScalarType::kU32},
    {"MET_INT", ScalarType::kI32},
    {"MET_FLOAT", ScalarType::kF32},
    {"MET_DOUBLE", ScalarType::kF64},
}};

struct Entry {
  std::string key;  // as spelled in the file
  std::string value;
  int line = 0;
};

// The keys of one header (looked up without regard to case), and the messages about them.
class MetaKeys {
 public:
  explicit MetaKeys(std::string path) : path_(std::move(path)) {}

  void add(std::string_view key, std::string_view value, int line) {
    const auto [at, added] =
        entries_.emplace(lowercase(key), Entry{std::string(key), std::string(value), line});
    if (!added)
      throw InputError("key '" + std::string(key) + "' appears twice (lines " +
                           std::to_string(at->second.line) + " and " + std::to_string(line) + ")",
                       path_);
  }
  // The first of `keys` that the header holds.
  const Entry* find(std::initializer_list<std::string_view> keys) const {
    for (std::string_view key : keys) {
      const auto at = entries_.find(lowercase(key));
      if (at != entries_.end()) return &at->second;
    }
    return nullptr;
  }
  const Entry& require(std::string_view key) const {
    if (const Entry* entry = find({key})) return *entry;
    throw InputError("the required key '" + std::string(key) + "' is missing", path_);
  }
  [[noreturn]] void fail(const Entry& entry, const std::string& problem,
                         const std::string& hint = {}) const {
    throw InputError(
        "key '" + entry.key + "' (line " + std::to_string(entry.line) + "): " + problem, path_,
        hint);
  }
  std::int64_t integer(const Entry& entry) const {
    const auto value = parseInteger(entry.value);
    if (!value) fail(entry, "expected an integer, got " + quote(entry.value));
    return *value;
  }
  bool boolean(const Entry& entry) const {
    const std::string value = lowercase(entry.value);
    if (value == "true" || value == "1") return true;
    if (value == "false" || value == "0") return false;
    fail(entry, "expected True or False, got " + quote(entry.value));
  }
  // Exactly `count` finite numbers.
  std::vector<double> reals(const Entry& entry, std::size_t count) const {
    const auto words = splitWords(entry.value);
    if (words.size() != count)
      fail(entry, "expected " + std::to_string(count) + " numbers, got " + quote(entry.value));
    std::vector<double> values;
    for (std::string_view word : words) {
      // MetaImage has no "unknown" spacing, so NaN and infinities are errors.
      const auto value = header_text::parseFiniteReal(word);
      if (!value) fail(entry, quote(word) + " is not a finite number");
      values.push_back(*value);
    }
    return values;
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::map<std::string, Entry> entries_;
};

// Reads "Key = Value" lines up to and including ElementDataFile; returns the byte just after
// that line, where LOCAL data begins.
std::uint64_t parseMetaLines(const std::string& text, MetaKeys& keys) {
  const std::string& path = keys.path();
  std::size_t pos = 0;
  int lineNumber = 0;
  for (;;) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) {
      if (text.size() > kMaxHeaderBytes)
        throw InputError("the header does not end within its first 1 MiB", path,
                         "a MetaImage header ends at its ElementDataFile line");
      if (pos >= text.size())
        throw InputError("the header ends without an ElementDataFile line", path);
      end = text.size();
    }
    std::string_view line(text.data() + pos, end - pos);
    ++lineNumber;
    pos = end + 1;
    if (trim(line).empty()) continue;
    const std::size_t equals = line.find('=');
    const std::string_view key = trim(line.substr(0, equals));
    if (equals == std::string_view::npos || !isKeyName(key))
      throw InputError(
          "line " + std::to_string(lineNumber) + ": expected \"Key = Value\", got " + quote(line),
          path, "is this a MetaImage header?");
    keys.add(key, trim(line.substr(equals + 1)), lineNumber);
    if (lowercase(key) == "elementdatafile") return std::min(pos, text.size());
  }
}

ScalarType elementType(const MetaKeys& keys) {
  const Entry& entry = keys.require("ElementType");
  const std::string name(trim(entry.value));
  for (const auto& known : kElementTypes)
    if (known.name == name) return known.type;
  if (name == "MET_LONG_LONG" || name == "MET_ULONG_LONG")
    keys.fail(entry, "64-bit integer voxels (" + name + ") are not supported",
              "convert the volume to 32-bit integers or float");
  keys.fail(entry, "element type " + quote(name) + " is not supported",
            "kinvis reads MET_UCHAR, MET_CHAR, MET_USHORT, MET_SHORT, MET_UINT, MET_INT, "
            "MET_FLOAT and MET_DOUBLE");
}

// A rotation cannot be represented by spacing and origin, so only diagonal matrices pass.
void checkAxisAligned(const MetaKeys& keys) {
  const Entry* entry = keys.find({"TransformMatrix", "Rotation", "Orientation"});
  if (!entry) return;
  const std::vector<double> matrix = keys.reals(*entry, 9);
  for (int row = 0; row < 3; ++row) {
    const Vec3d axis{matrix[3 * row], matrix[3 * row + 1], matrix[3 * row + 2]};
    const double norm = length(axis);
    for (int column = 0; column < 3; ++column)
      if (!(norm > 0.0) || (column != row && std::fabs(axis[column]) > 1e-6 * norm))
        keys.fail(*entry, "the volume is rotated; kinvis reads only axis-aligned volumes",
                  "resample the volume onto axis-aligned directions first");
  }
}

std::string resolveDataFile(const MetaKeys& keys, const Entry& entry) {
  const auto words = splitWords(entry.value);
  if (words.empty()) keys.fail(entry, "no file name is given");
  if (lowercase(entry.value) == "list" ||
      (words.size() >= 3 && words[0].find('%') != std::string_view::npos))
    keys.fail(entry, "lists of data files are not supported", "join the slices into one data file");
  const std::string resolved = header_text::besideHeader(keys.path(), entry.value);
  if (!header_text::isRegularFile(resolved))
    keys.fail(entry, "the data file \"" + resolved + "\" does not exist");
  return resolved;
}

}  // namespace

// AnatomicalOrientation, in ITK's convention: each letter names the side an axis runs from
// ("RAI": x from right, y from anterior, z from inferior, so +z is superior).
std::string upAxisOf(const MetaKeys& keys) {
  const Entry* entry = keys.find({"AnatomicalOrientation"});
  if (!entry) return {};
  const auto words = splitWords(entry->value);
  if (words.empty() || words[0].size() != 3) return {};
  for (int axis = 0; axis < 3; ++axis) {
    const char letter = static_cast<char>(
        std::toupper(static_cast<unsigned char>(words[0][static_cast<std::size_t>(axis)])));
    if (letter == 'I') return std::string("+") + "xyz"[axis];
    if (letter == 'S') return std::string("-") + "xyz"[axis];
  }
  return {};
}

RawLayout readMetaImageHeader(const std::string& path) {
  const std::string text = header_text::readFilePrefix(path, kMaxHeaderBytes + 1);
  MetaKeys keys(path);
  const std::uint64_t headerEnd = parseMetaLines(text, keys);

  RawLayout layout;
  VolumeInfo& info = layout.info;
  info.description = path;
  info.upAxis = upAxisOf(keys);

  if (const Entry* objectType = keys.find({"ObjectType"});
      objectType && lowercase(objectType->value) != "image")
    keys.fail(*objectType, "object type " + quote(objectType->value) +
                               " is not an image; kinvis reads ObjectType = Image");
  const Entry& ndims = keys.require("NDims");
  if (keys.integer(ndims) != 3)
    keys.fail(ndims, "kinvis reads 3-D volumes, not " + ndims.value + "-D ones");
  const Entry& dimSize = keys.require("DimSize");
  const auto sizeWords = splitWords(dimSize.value);
  if (sizeWords.size() != 3) keys.fail(dimSize, "expected 3 sizes, got " + quote(dimSize.value));
  for (int axis = 0; axis < 3; ++axis) {
    const auto value = parseInteger(sizeWords[static_cast<std::size_t>(axis)]);
    if (!value || *value < 1)
      keys.fail(dimSize,
                quote(sizeWords[static_cast<std::size_t>(axis)]) + " is not a positive integer");
    info.dims[axis] = *value;
  }
  info.type = elementType(keys);
  if (const Entry* channels = keys.find({"ElementNumberOfChannels"});
      channels && keys.integer(*channels) != 1)
    keys.fail(*channels, "kinvis reads scalar volumes (1 channel), not " + quote(channels->value));
  if (const Entry* binary = keys.find({"BinaryData"}); binary && !keys.boolean(*binary))
    keys.fail(*binary, "ASCII voxel data is not supported", "save the volume as binary data");

  if (const Entry* spacing = keys.find({"ElementSpacing", "ElementSize"})) {
    const std::vector<double> values = keys.reals(*spacing, 3);
    for (int axis = 0; axis < 3; ++axis) {
      if (!(values[static_cast<std::size_t>(axis)] > 0.0))
        keys.fail(*spacing, "spacings must be positive, got " + quote(spacing->value));
      info.spacing[axis] = values[static_cast<std::size_t>(axis)];
    }
  }
  if (const Entry* origin = keys.find({"Offset", "Origin", "Position"})) {
    const std::vector<double> values = keys.reals(*origin, 3);
    info.origin = {values[0], values[1], values[2]};
  }
  checkAxisAligned(keys);
  if (const Entry* msb = keys.find({"BinaryDataByteOrderMSB", "ElementByteOrderMSB"}))
    layout.endian = keys.boolean(*msb) ? Endian::kBig : Endian::kLittle;
  const Entry* compressed = keys.find({"CompressedData"});
  layout.zlib = compressed && keys.boolean(*compressed);

  const std::uint64_t dataBytes = validateVolumeInfo(info, path) * scalarTypeSize(info.type);

  const Entry& dataFile = keys.require("ElementDataFile");
  std::uint64_t dataStart = 0;
  if (lowercase(trim(dataFile.value)) == "local") {
    layout.dataPath = path;
    dataStart = headerEnd;
  } else {
    layout.dataPath = resolveDataFile(keys, dataFile);
  }

  std::int64_t headerSize = 0;
  const Entry* headerSizeEntry = keys.find({"HeaderSize"});
  if (headerSizeEntry) {
    headerSize = keys.integer(*headerSizeEntry);
    if (headerSize < -1) keys.fail(*headerSizeEntry, "must be -1 or more");
  }
  if (headerSize == -1) {
    if (layout.zlib)
      keys.fail(*headerSizeEntry, "-1 (data at the end) is valid only for uncompressed data");
    layout.offset = header_text::trailingDataOffset(layout.dataPath, dataStart, dataBytes);
  } else if (layout.zlib) {
    layout.compressedOffset = dataStart + static_cast<std::uint64_t>(headerSize);
  } else {
    layout.offset = dataStart + static_cast<std::uint64_t>(headerSize);
  }
  // Issue 13: LOCAL data, and any zlib stream, must hold exactly what the header describes
  // (as INR's must); a separate raw file may hold more after the volume.
  layout.exactSize = layout.dataPath == path || layout.zlib;
  return layout;
}

}  // namespace kinvis
