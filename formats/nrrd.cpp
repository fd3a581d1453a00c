#include "formats/nrrd.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <string_view>
#include <vector>

#include "base/error.h"
#include "formats/header_text.h"

namespace kinvis {

namespace {

using header_text::isBlank;
using header_text::kMaxHeaderBytes;
using header_text::lowercase;
using header_text::normalizedWords;
using header_text::parseInteger;
using header_text::parseReal;
using header_text::quote;
using header_text::splitWords;
using header_text::trim;

struct ScalarTypeSpelling {
  std::string_view name;
  ScalarType type;
};
constexpr std::array<ScalarTypeSpelling, 28> kTypeSpellings = {{
    {"signed char", ScalarType::kI8},
    {"int8", ScalarType::kI8},
    {"int8_t", ScalarType::kI8},
    {"uchar", ScalarType::kU8},
    {"unsigned char", ScalarType::kU8},
    {"uint8", ScalarType::kU8},
    {"uint8_t", ScalarType::kU8},
    {"short", ScalarType::kI16},
    {"short int", ScalarType::kI16},
    {"signed short", ScalarType::kI16},
    {"signed short int", ScalarType::kI16},
    {"int16", ScalarType::kI16},
    {"int16_t", ScalarType::kI16},
    {"ushort", ScalarType::kU16},
    {"unsigned short", ScalarType::kU16},
    {"unsigned short int", ScalarType::kU16},
    {"uint16", ScalarType::kU16},
    {"uint16_t", ScalarType::kU16},
    {"int", ScalarType::kI32},
    {"signed int", ScalarType::kI32},
    {"int32", ScalarType::kI32},
    {"int32_t", ScalarType::kI32},
    {"uint", ScalarType::kU32},
    {"unsigned int", ScalarType::kU32},
    {"uint32", ScalarType::kU32},
    {"uint32_t", ScalarType::kU32},
    {"float", ScalarType::kF32},
    {"double", ScalarType::kF64},
}};
constexpr std::array<std::string_view, 12> k64BitIntegerSpellings = {
    "longlong", "long long", "long long int", "signed long long",   "signed long long int",
    "int64",    "int64_t",   "ulonglong",     "unsigned long long", "unsigned long long int",
    "uint64",   "uint64_t"};

struct Field {
  std::string value;
  int line = 0;
};

// The fields of one header, and the messages about them.
class NrrdFields {
 public:
  explicit NrrdFields(std::string path) : path_(std::move(path)) {}

  void add(std::string name, std::string value, int line) {
    const auto [at, added] = fields_.emplace(name, Field{std::move(value), line});
    if (!added)
      throw InputError("field '" + name + "' appears twice (lines " +
                           std::to_string(at->second.line) + " and " + std::to_string(line) + ")",
                       path_);
  }
  const Field* find(const std::string& name) const {
    const auto at = fields_.find(name);
    return at == fields_.end() ? nullptr : &at->second;
  }
  const Field& require(const std::string& name) const {
    if (const Field* field = find(name)) return *field;
    throw InputError("the required field '" + name + "' is missing", path_);
  }
  [[noreturn]] void fail(const std::string& name, const std::string& problem,
                         const std::string& hint = {}) const {
    const Field* field = find(name);
    throw InputError("field '" + name + "'" +
                         (field ? " (line " + std::to_string(field->line) + ")" : std::string()) +
                         ": " + problem,
                     path_, hint);
  }
  std::int64_t integer(const std::string& name) const {
    const Field& field = require(name);
    const auto value = parseInteger(field.value);
    if (!value) fail(name, "expected an integer, got " + quote(field.value));
    return *value;
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::map<std::string, Field> fields_;
};

// "(1,0,0) (0,1.5,0) none" -> {"(1,0,0)", "(0,1.5,0)", "none"}; spaces inside brackets are kept.
std::vector<std::string_view> splitVectors(std::string_view text) {
  std::vector<std::string_view> tokens;
  std::size_t pos = 0;
  while (pos < text.size()) {
    while (pos < text.size() && isBlank(text[pos])) ++pos;
    if (pos == text.size()) break;
    const std::size_t begin = pos;
    if (text[pos] == '(') {
      const std::size_t close = text.find(')', pos);
      pos = close == std::string_view::npos ? text.size() : close + 1;
    } else {
      while (pos < text.size() && !isBlank(text[pos])) ++pos;
    }
    tokens.push_back(text.substr(begin, pos - begin));
  }
  return tokens;
}

// "(x,y,z)" -> its three numbers; nullopt when malformed or not 3-D.
std::optional<Vec3d> parseVector(std::string_view token) {
  token = trim(token);
  if (token.size() < 2 || token.front() != '(' || token.back() != ')') return std::nullopt;
  token = token.substr(1, token.size() - 2);
  Vec3d vector;
  for (int axis = 0; axis < 3; ++axis) {
    const std::size_t comma = token.find(',');
    if ((axis < 2) == (comma == std::string_view::npos)) return std::nullopt;
    const auto value = parseReal(token.substr(0, comma));
    if (!value || !std::isfinite(*value)) return std::nullopt;
    vector[axis] = *value;
    token = axis < 2 ? token.substr(comma + 1) : std::string_view();
  }
  return vector;
}

// Splits the header into fields; returns the byte where attached data begins (just after the
// first empty line), or nullopt when the header ends with the file.
std::optional<std::uint64_t> parseNrrdLines(const std::string& text, NrrdFields& fields) {
  const std::string& path = fields.path();
  if (!text.starts_with("NRRD"))
    throw InputError("not a NRRD file: it does not start with \"NRRD000N\"", path);
  const std::size_t firstEnd = text.find('\n');
  const std::string_view magic =
      trim(std::string_view(text).substr(0, std::min(firstEnd, std::size_t(64))));
  if (magic.size() != 8 || !magic.starts_with("NRRD000") || magic[7] < '1' || magic[7] > '5')
    throw InputError("unsupported NRRD magic " + quote(magic) + "; expected NRRD0001 to NRRD0005",
                     path);

  std::size_t pos = firstEnd == std::string::npos ? text.size() : firstEnd + 1;
  int lineNumber = 1;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) {
      if (text.size() > kMaxHeaderBytes)
        throw InputError("the header does not end within its first 1 MiB", path,
                         "a NRRD header ends at its first empty line");
      end = text.size();  // a detached header may end with the file, without a newline
    }
    std::string_view line(text.data() + pos, end - pos);
    if (line.ends_with('\r')) line.remove_suffix(1);
    ++lineNumber;
    pos = std::min(end + 1, text.size());
    if (line.empty()) return end + 1;
    if (line.front() == '#') continue;

    const std::size_t keyValue = line.find(":=");
    std::size_t separator = line.find(": ");
    if (separator == std::string_view::npos && line.back() == ':') separator = line.size() - 1;
    if (keyValue != std::string_view::npos &&
        (separator == std::string_view::npos || keyValue < separator))
      continue;  // key/value pairs are free-form metadata
    if (separator == std::string_view::npos)
      throw InputError(
          "line " + std::to_string(lineNumber) + ": expected \"field: value\", got " + quote(line),
          path);
    std::string name = normalizedWords(line.substr(0, separator));
    if (name == "datafile") name = "data file";  // the NRRD0001 spelling
    const std::string value(trim(line.substr(separator + 1)));
    if (name == "data file" && value == "LIST")
      throw InputError("line " + std::to_string(lineNumber) +
                           ": a list of data files (\"data file: LIST\") is not supported",
                       path, "join the slices into one data file");
    fields.add(std::move(name), value, lineNumber);
  }
  return std::nullopt;
}

ScalarType nrrdType(const NrrdFields& fields) {
  const std::string name = normalizedWords(fields.require("type").value);
  for (const auto& spelling : kTypeSpellings)
    if (spelling.name == name) return spelling.type;
  if (std::find(k64BitIntegerSpellings.begin(), k64BitIntegerSpellings.end(), name) !=
      k64BitIntegerSpellings.end())
    fields.fail("type", "64-bit integer voxels (" + quote(name) + ") are not supported",
                "convert the volume to 32-bit integers or float");
  fields.fail("type", "unknown type " + quote(name));
}

// Fills info.spacing from "spacings" or "space directions", info.origin from "space origin", and
// info.upAxis from an anatomical "space".
void readGeometry(const NrrdFields& fields, int axes, VolumeInfo& info) {
  const int firstSpatial = axes - 3;
  int superiorSign = 1;
  const Field* spacings = fields.find("spacings");
  const Field* directions = fields.find("space directions");
  if (spacings && directions)
    throw InputError("both 'spacings' (line " + std::to_string(spacings->line) +
                         ") and 'space directions' (line " + std::to_string(directions->line) +
                         ") are given; a NRRD header may have only one",
                     fields.path());
  if (spacings) {
    const auto words = splitWords(spacings->value);
    if (static_cast<int>(words.size()) != axes)
      fields.fail("spacings",
                  "expected " + std::to_string(axes) + " numbers, got " + quote(spacings->value));
    for (int axis = 0; axis < 3; ++axis) {
      const std::string_view word = words[static_cast<std::size_t>(firstSpatial + axis)];
      const auto value = parseReal(word);
      if (!value) fields.fail("spacings", quote(word) + " is not a number");
      if (std::isnan(*value)) continue;  // NRRD's "unknown": keep 1
      if (!std::isfinite(*value) || *value == 0.0)
        fields.fail("spacings", "spacing " + quote(word) + " must be finite and non-zero");
      info.spacing[axis] = std::fabs(*value);
    }
  }
  if (const Field* dimension = fields.find("space dimension")) {
    const auto value = parseInteger(dimension->value);
    if (!value)
      fields.fail("space dimension", "expected an integer, got " + quote(dimension->value));
    if (*value != 3)
      fields.fail("space dimension",
                  "kinvis needs a 3-D space, not " + std::to_string(*value) + "-D");
  }
  if (directions) {
    const auto tokens = splitVectors(directions->value);
    if (static_cast<int>(tokens.size()) != axes)
      fields.fail("space directions",
                  "expected " + std::to_string(axes) + " entries, got " + quote(directions->value));
    if (axes == 4 && tokens[0] != "none")
      fields.fail("space directions", "the first of 4 axes must have direction \"none\"");
    for (int axis = 0; axis < 3; ++axis) {
      const std::string_view token = tokens[static_cast<std::size_t>(firstSpatial + axis)];
      const auto direction = parseVector(token);
      if (!direction)
        fields.fail("space directions", quote(token) + " is not a 3-D vector \"(x,y,z)\"");
      const double norm = length(*direction);
      if (!(norm > 0.0) || !std::isfinite(norm))
        fields.fail("space directions", "direction " + quote(token) + " has zero length");
      for (int other = 0; other < 3; ++other)
        if (other != axis && std::fabs((*direction)[other]) > 1e-6 * norm)
          fields.fail("space directions",
                      std::string("axis ") + "xyz"[axis] + " points along " + quote(token) +
                          "; kinvis reads only axis-aligned volumes",
                      "resample the volume onto axis-aligned directions first");
      info.spacing[axis] = norm;
      if (axis == 2) superiorSign = (*direction)[2] < 0 ? -1 : 1;
    }
  }
  // The anatomical spaces have superior as their third world axis; the axis-aligned
  // directions put index z along it, towards the head or away.
  if (const Field* space = fields.find("space")) {
    const std::string name = header_text::lowercase(space->value);
    static constexpr std::string_view kAnatomical[] = {"right-anterior-superior", "ras",
                                                       "left-anterior-superior",  "las",
                                                       "left-posterior-superior", "lps"};
    for (std::string_view anatomical : kAnatomical)
      if (name == anatomical || name == std::string(anatomical) + "-time" ||
          name == std::string(anatomical) + "t")
        info.upAxis = superiorSign < 0 ? "-z" : "+z";
  }
  if (const Field* origin = fields.find("space origin")) {
    const auto value = parseVector(origin->value);
    if (!value) fields.fail("space origin", "expected \"(x,y,z)\", got " + quote(origin->value));
    info.origin = *value;
  }
}

// Returns the byte just after the `count`-th newline at or after `from` in `path`.
std::uint64_t skipLines(const std::string& path, std::uint64_t from, std::int64_t count,
                        const NrrdFields& fields) {
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (!file) throw InputError("cannot open: " + systemErrorText(errno), path);
  std::vector<char> block(64 << 10);
  std::uint64_t at = from;
  bool seeked = std::fseek(file, static_cast<long>(from), SEEK_SET) == 0;
  while (seeked && count > 0) {
    const std::size_t got = std::fread(block.data(), 1, block.size(), file);
    if (got == 0) break;
    std::size_t i = 0;
    for (; i < got && count > 0; ++i)
      if (block[i] == '\n') --count;
    at += i;
  }
  std::fclose(file);
  if (count > 0) fields.fail("line skip", "the data file ends before the lines to skip do");
  return at;
}

std::string resolveDataFile(const NrrdFields& fields) {
  const Field& field = fields.require("data file");
  const auto words = splitWords(field.value);
  if (words.empty()) fields.fail("data file", "no file name is given");
  if (words.size() >= 4 && words[0].find('%') != std::string_view::npos)
    fields.fail("data file", "numbered lists of data files are not supported",
                "join the slices into one data file");
  const std::string resolved = header_text::besideHeader(fields.path(), field.value);
  if (!header_text::isRegularFile(resolved))
    fields.fail("data file", "the data file \"" + resolved + "\" does not exist");
  return resolved;
}

}  // namespace

RawLayout readNrrdHeader(const std::string& path) {
  const std::string text = header_text::readFilePrefix(path, kMaxHeaderBytes + 1);
  NrrdFields fields(path);
  const std::optional<std::uint64_t> attachedStart = parseNrrdLines(text, fields);

  RawLayout layout;
  VolumeInfo& info = layout.info;
  info.description = path;

  const std::int64_t axes = fields.integer("dimension");
  if (axes != 3 && axes != 4)
    fields.fail("dimension",
                "kinvis reads 3-D volumes (or 4-D ones whose first axis has size 1), "
                "not " +
                    std::to_string(axes) + "-D",
                axes > 4 ? "slice a 3-D volume out first, e.g. with unu slice" : "");
  const Field& sizes = fields.require("sizes");
  const auto sizeWords = splitWords(sizes.value);
  if (static_cast<std::int64_t>(sizeWords.size()) != axes)
    fields.fail("sizes", "expected " + std::to_string(axes) + " sizes, got " + quote(sizes.value));
  std::vector<std::int64_t> sizeValues;
  for (std::string_view word : sizeWords) {
    const auto value = parseInteger(word);
    if (!value || *value < 1) fields.fail("sizes", quote(word) + " is not a positive integer");
    sizeValues.push_back(*value);
  }
  if (axes == 4 && sizeValues[0] != 1)
    fields.fail("sizes",
                "the first of 4 axes has size " + std::to_string(sizeValues[0]) +
                    "; kinvis reads 3-D scalar volumes, so it must be 1",
                "slice one out first, e.g. unu slice -i FILE -a 0 -p 0 -o slice.nrrd");
  const auto firstSpatial = static_cast<std::size_t>(axes - 3);
  info.dims = {sizeValues[firstSpatial], sizeValues[firstSpatial + 1],
               sizeValues[firstSpatial + 2]};
  info.type = nrrdType(fields);

  const std::string encoding = lowercase(trim(fields.require("encoding").value));
  if (encoding == "gzip" || encoding == "gz") {
    layout.gzip = true;
  } else if (encoding != "raw") {
    fields.fail(
        "encoding",
        "encoding " + quote(encoding) + " is not supported; kinvis reads raw and gzip NRRD data",
        "convert it, e.g. with \"unu save -e gzip\"");
  }

  if (const Field* endian = fields.find("endian")) {
    const std::string value = lowercase(trim(endian->value));
    if (value == "big") {
      layout.endian = Endian::kBig;
    } else if (value != "little") {
      fields.fail("endian", "expected \"little\" or \"big\", got " + quote(endian->value));
    }
  } else if (scalarTypeSize(info.type) > 1) {
    throw InputError("the field 'endian' is missing; it is required for multi-byte types", path);
  }

  readGeometry(fields, static_cast<int>(axes), info);
  const std::uint64_t dataBytes = validateVolumeInfo(info, path) * scalarTypeSize(info.type);

  std::int64_t byteSkip = 0, lineSkip = 0;
  if (fields.find("byte skip")) {
    byteSkip = fields.integer("byte skip");
    if (byteSkip < -1) fields.fail("byte skip", "must be -1 or more");
  }
  if (fields.find("line skip")) {
    lineSkip = fields.integer("line skip");
    if (lineSkip < 0) fields.fail("line skip", "must not be negative");
  }

  std::uint64_t dataStart = 0;
  if (fields.find("data file")) {
    layout.dataPath = resolveDataFile(fields);
  } else if (attachedStart) {
    layout.dataPath = path;
    dataStart = *attachedStart;
  } else {
    throw InputError(
        "the header has no 'data file' field and no empty line after which "
        "attached data would begin",
        path);
  }
  if (lineSkip > 0) dataStart = skipLines(layout.dataPath, dataStart, lineSkip, fields);

  if (layout.gzip) {
    // Teem applies the byte skip to the decompressed stream.
    if (byteSkip < 0)
      fields.fail("byte skip", "-1 (data at the end) is valid only with raw encoding");
    layout.compressedOffset = dataStart;
    layout.offset = static_cast<std::uint64_t>(byteSkip);
  } else if (byteSkip == -1) {
    layout.offset = header_text::trailingDataOffset(layout.dataPath, dataStart, dataBytes);
  } else {
    layout.offset = dataStart + static_cast<std::uint64_t>(byteSkip);
  }
  // Issue 13: attached data, and any gzip stream, must hold exactly what the header describes
  // (as INR's must); a detached raw file may hold more after the volume.
  layout.exactSize = layout.dataPath == path || layout.gzip;
  return layout;
}

}  // namespace kinvis
