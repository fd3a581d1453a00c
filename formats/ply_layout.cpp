#include "formats/ply_layout.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <fstream>
#include <optional>
#include <sstream>

#include "base/error.h"
#include "formats/mesh_input_errors.h"
#include "formats/mesh_reader.h"

namespace kinvis {
namespace {

using mesh_input::kTruncatedHint;
using mesh_input::parseCount;
using mesh_input::throwTooLarge;
using mesh_input::throwTruncated;

struct TypeName {
  std::string_view name;
  ScalarType type;
};
// The names assimp 5.2 reads (PLY::Property::ParseDataType, exact tokens).
constexpr TypeName kTypeNames[] = {
    {"char", ScalarType::kI8},     {"int8", ScalarType::kI8},     {"uchar", ScalarType::kU8},
    {"uint8", ScalarType::kU8},    {"short", ScalarType::kI16},   {"int16", ScalarType::kI16},
    {"ushort", ScalarType::kU16},  {"uint16", ScalarType::kU16},  {"int", ScalarType::kI32},
    {"int32", ScalarType::kI32},   {"uint", ScalarType::kU32},    {"uint32", ScalarType::kU32},
    {"float", ScalarType::kF32},   {"float32", ScalarType::kF32}, {"double", ScalarType::kF64},
    {"float64", ScalarType::kF64}, {"double64", ScalarType::kF64}};

std::optional<ScalarType> plyType(std::string_view name) {
  for (const TypeName& t : kTypeNames)
    if (t.name == name) return t.type;
  return std::nullopt;
}

bool isSigned(ScalarType type) {
  return type == ScalarType::kI8 || type == ScalarType::kI16 || type == ScalarType::kI32;
}

bool isLineEnd(int c) {
  return c == '\r' || c == '\n' || c == '\0' || c == '\f';
}

// assimp 5.2 knows the elements below by name; of any other it reads the count from the start
// of the name (PLY::Element::ParseElement does not step past a name it does not know), so
// "element camera 1" has no instances to it and its data is read as the next element's, and
// "element 3333...x 4" asks for billions (a fuzzer's input allocated until it was stopped).
bool assimpKnowsPlyElement(std::string_view name) {
  return name == "vertex" || name == "face" || name == "tristrips" || name == "edge" ||
         name == "material" || name == "TextureFile";
}

// "end_header" must be a line of its own: glued to the line before it (or followed by more on
// its line) assimp 5.2's PLY reader never finds the end of the header and loops forever.
// The line must end, too: a file ending in "end_header" without one made assimp 5.2 read at the
// end of the file forever when a line before it began with "end_header" (CI's fuzz campaign).
// Only where prefix is the whole file is its end the file's.
std::size_t findPlyHeaderEnd(std::string_view prefix, bool wholeFile) {
  for (std::size_t at = prefix.find("\nend_header"); at != std::string_view::npos;
       at = prefix.find("\nend_header", at + 1)) {
    std::string_view rest = prefix.substr(at + 11);
    const std::size_t lineEnd = std::min(rest.find('\n'), rest.size());
    if (lineEnd == rest.size() && wholeFile) continue;
    rest = rest.substr(0, lineEnd);
    if (rest.find_first_not_of(" \t\r") == std::string_view::npos) return at + 1;
  }
  return std::string_view::npos;
}

// ---------------------------------------------------------------------------------------------
// The data, read once in blocks.

class DataReader {
 public:
  // Bytes [begin, end) of the file, then a line feed where `lineFeedAtEnd`.
  DataReader(const std::string& where, const std::filesystem::path& path, std::uint64_t begin,
             std::uint64_t end, bool lineFeedAtEnd)
      : where_(where),
        in_(path, std::ios::binary),
        offset_(begin),
        end_(end),
        lineFeedAtEnd_(lineFeedAtEnd) {
    in_.seekg(static_cast<std::streamoff>(begin));
    if (!in_) throw InputError("cannot be read past its header", where_, kTruncatedHint);
  }

  std::uint64_t offset() const { return offset_; }
  std::uint64_t remaining() const { return end_ - std::min(offset_, end_); }

  int peek() {
    if (position_ == size_ && !fill()) return -1;
    return static_cast<unsigned char>(block_[position_]);
  }
  int get() {
    const int c = peek();
    if (c >= 0) ++position_, ++offset_;
    return c;
  }
  // The caller has checked that `bytes` remain.
  void read(char* out, std::size_t bytes) {
    while (bytes > 0) {
      if (position_ == size_ && !fill()) return;
      const std::size_t taken = std::min(bytes, size_ - position_);
      std::memcpy(out, block_.data() + position_, taken);
      position_ += taken, offset_ += taken, out += taken, bytes -= taken;
    }
  }
  void skip(std::uint64_t bytes) {
    if (bytes <= size_ - position_) {
      position_ += bytes, offset_ += bytes;
      return;
    }
    offset_ += bytes;
    position_ = size_ = 0;
    in_.clear();
    in_.seekg(static_cast<std::streamoff>(offset_));
  }

 private:
  bool fill() {
    position_ = size_ = 0;
    if (offset_ < end_) {
      const std::uint64_t wanted = std::min<std::uint64_t>(block_.size(), end_ - offset_);
      in_.read(block_.data(), static_cast<std::streamsize>(wanted));
      size_ = static_cast<std::size_t>(in_.gcount());
      if (size_ != wanted)
        throw InputError("cannot be read: it ended at byte " + std::to_string(offset_ + size_) +
                             " while it was being read",
                         where_, "check the file is not being written or truncated meanwhile");
      return true;
    }
    if (offset_ == end_ && lineFeedAtEnd_) {
      block_[0] = '\n';
      size_ = 1;
      return true;
    }
    return false;
  }

  const std::string& where_;
  std::ifstream in_;
  std::vector<char> block_ = std::vector<char>(std::size_t{1} << 20);
  std::size_t position_ = 0, size_ = 0;
  std::uint64_t offset_, end_;
  bool lineFeedAtEnd_;
};

std::string instanceName(const PlyElement& element, std::uint64_t index) {
  return element.name + " " + std::to_string(index);
}

[[noreturn]] void throwCorrupt(const std::string& where, const std::string& what) {
  throw InputError("corrupt PLY data: " + what, where, kTruncatedHint);
}

[[noreturn]] void throwDataEnds(const std::string& where, const PlyElement& element,
                                std::uint64_t index) {
  throw InputError("truncated: the PLY data ends before " + instanceName(element, index) +
                       " of the " + std::to_string(element.count) + " its header declares",
                   where, kTruncatedHint);
}

// ---------------------------------------------------------------------------------------------
// Ascii: assimp reads one line per instance and the values on it as below.

// assimp 5.2's IOStreamBuffer::getNextLine: a line end where the line would begin is passed
// over through the next line feed (so "\r\n", and one empty line, are skipped); the line runs
// to the next '\r', '\n', '\0' or '\f', which ends it.
// Where that line end is not a line feed ("\r\r\n", '\0', '\f'), assimp looks for the line
// feed without minding the end of its 1 MiB buffer, so such a line is refused.
class AsciiLines {
 public:
  AsciiLines(const std::string& where, DataReader& reader, std::uint64_t firstLineNumber)
      : where_(where), reader_(reader), lineFeeds_(firstLineNumber - 1) {}

  bool next(std::string& line) {
    line.clear();
    int c = reader_.peek();
    if (c < 0) return false;
    if (c != '\n' && isLineEnd(c))
      throwCorrupt(where_, "line " + std::to_string(lineFeeds_ + 1) + " holds a line end (" +
                               (c == '\r'   ? "\\r\\r"
                                : c == '\f' ? "\\f"
                                            : "\\0") +
                               ") the PLY reader (assimp 5.2) may read past its buffer for; "
                               "convert the file's line ends to \\n or \\r\\n");
    if (isLineEnd(c)) {
      do c = get();
      while (c >= 0 && c != '\n');
      if (reader_.peek() < 0) return false;
    }
    number_ = lineFeeds_ + 1;
    while ((c = get()) >= 0 && !isLineEnd(c)) line += static_cast<char>(c);
    return true;
  }
  std::uint64_t number() const { return number_; }

 private:
  int get() {
    const int c = reader_.get();
    if (c == '\n') ++lineFeeds_;
    return c;
  }
  const std::string& where_;
  DataReader& reader_;
  std::uint64_t lineFeeds_;
  std::uint64_t number_ = 0;
};

// A line and the place in it where assimp would read next.
struct LineCursor {
  std::string_view text;
  std::size_t position = 0;

  char at(std::size_t i) const { return i < text.size() ? text[i] : '\n'; }
  bool digitAt(std::size_t i) const { return at(i) >= '0' && at(i) <= '9'; }
  // SkipSpaces: false at the end of the line.
  bool skipSpaces() {
    while (at(position) == ' ' || at(position) == '\t') ++position;
    return position < text.size();
  }
  enum class Read { kNumber, kNoNumber, kTooLarge };
  // strtoul10, or strtol10 where `signedType`, as assimp converts it to unsigned int; kNoNumber
  // where no digit follows the sign (assimp reads 0), kTooLarge where the digits exceed 32 bits
  // (assimp wraps them).
  Read integer(bool signedType, std::uint32_t* value, bool* negative) {
    *negative = false;
    if (signedType && (at(position) == '-' || at(position) == '+'))
      *negative = text[position++] == '-';
    if (!digitAt(position)) return Read::kNoNumber;
    std::uint64_t digits = 0;
    bool wraps = false;
    while (digitAt(position)) {
      digits = digits * 10 + static_cast<std::uint64_t>(text[position++] - '0');
      wraps = wraps || digits > 0xffffffffu;
      digits &= 0xffffffffu;
    }
    *value = static_cast<std::uint32_t>(digits);
    if (*negative) *value = 0u - *value;
    return wraps ? Read::kTooLarge : Read::kNumber;
  }
  // strtoul10_64: false where it throws (no digit) or overflows (it then reads nothing).
  bool digits64() {
    if (!digitAt(position)) return false;
    std::uint64_t value = 0;
    for (std::size_t i = position; digitAt(i); ++i) {
      const std::uint64_t next = value * 10 + static_cast<std::uint64_t>(text[i] - '0');
      if (next < value) return false;
      value = next;
    }
    while (digitAt(position)) ++position;
    return true;
  }
  bool wordAt(std::string_view word) const {
    for (std::size_t i = 0; i < word.size(); ++i)
      if (std::tolower(static_cast<unsigned char>(at(position + i))) != word[i]) return false;
    return true;
  }
  // fast_atoreal_move (a comma may stand for the decimal point): false where it throws.
  bool real() {
    if (at(position) == '-' || at(position) == '+') ++position;
    if (wordAt("nan")) return position += 3, true;
    if (wordAt("inf")) {
      position += 3;
      if (wordAt("inity")) position += 5;
      return true;
    }
    const auto point = [&](std::size_t i) { return at(i) == '.' || at(i) == ','; };
    if (!digitAt(position) && !(point(position) && digitAt(position + 1))) return false;
    if (!point(position) && !digits64()) return false;
    if (point(position) && digitAt(position + 1)) {
      ++position;
      while (digitAt(position)) ++position;  // past the 15 it reads
    } else if (at(position) == '.') {
      ++position;
    }
    if (at(position) == 'e' || at(position) == 'E') {
      ++position;
      if (at(position) == '-' || at(position) == '+') ++position;
      if (!digits64()) return false;
    }
    return true;
  }
  // One value of `type`.
  Read value(ScalarType type) {
    if (isFloatType(type)) return real() ? Read::kNumber : Read::kNoNumber;
    std::uint32_t ignored;
    bool negative;
    return integer(isSigned(type), &ignored, &negative);
  }
};

void checkAsciiInstance(const std::string& where, const PlyElement& element, std::uint64_t index,
                        std::uint64_t lineNumber, std::string_view line) {
  const std::string instance =
      instanceName(element, index) + " (line " + std::to_string(lineNumber) + ")";
  LineCursor cursor{line};
  // Throws for a value that did not read as a number of its type.
  const auto check = [&](LineCursor::Read read, const PlyProperty& property, std::size_t begin) {
    if (read == LineCursor::Read::kNumber) return;
    std::size_t end = begin;
    while (end < line.size() && end - begin < 24 && line[end] != ' ' && line[end] != '\t') ++end;
    std::string shown;
    for (const char c : line.substr(begin, end - begin))
      shown += std::isprint(static_cast<unsigned char>(c)) ? std::string(1, c) : std::string("?");
    throwCorrupt(
        where, instance + " holds \"" + shown + "\" where its \"" + property.name +
                   (read == LineCursor::Read::kTooLarge ? "\" should be a number of at most 32 bits"
                                                        : "\" should be a number"));
  };
  for (const PlyProperty& property : element.properties) {
    // assimp would read on past the end of the line, into the bytes of a longer line before it.
    if (!cursor.skipSpaces())
      throwCorrupt(where, instance + " ends before its \"" + property.name + "\"");
    const std::size_t begin = cursor.position;
    if (!property.list) {
      check(cursor.value(property.type), property, begin);
      continue;
    }
    std::uint32_t count = 0;
    bool negative;
    check(cursor.integer(isSigned(property.countType), &count, &negative), property, begin);
    if (negative && count != 0)
      throwCorrupt(where, instance + " has a negative count (-" + std::to_string(0u - count) +
                              ") for its list \"" + property.name + "\"");
    // assimp allocates the whole list before it reads an entry.
    for (std::uint32_t entry = 0; entry < count; ++entry) {
      if (!cursor.skipSpaces())
        throwCorrupt(where, instance + " declares " + std::to_string(count) + " entries in \"" +
                                property.name + "\", but its line ends after " +
                                std::to_string(entry));
      const std::size_t entryBegin = cursor.position;
      check(cursor.value(property.type), property, entryBegin);
    }
  }
}

void checkAscii(const std::string& where, const PlyLayout& layout, DataReader& reader,
                std::uint64_t firstLineNumber) {
  AsciiLines lines(where, reader, firstLineNumber);
  std::string line;
  for (const PlyElement& element : layout.elements) {
    if (!element.readByAssimp) continue;  // assimp reads none of its instances
    const bool read = !element.properties.empty();
    for (std::uint64_t index = 0; index < element.count; ++index) {
      if (!lines.next(line)) throwDataEnds(where, element, index);
      if (read) checkAsciiInstance(where, element, index, lines.number(), line);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Binary: every element's instances in turn, each property's bytes in the file's byte order.

std::int64_t binaryInteger(DataReader& reader, ScalarType type, bool bigEndian) {
  unsigned char bytes[8] = {};
  const std::size_t size = scalarTypeSize(type);
  reader.read(reinterpret_cast<char*>(bytes), size);
  std::uint64_t value = 0;
  for (std::size_t i = 0; i < size; ++i)
    value |= std::uint64_t{bytes[bigEndian ? size - 1 - i : i]} << (8 * i);
  if (isSigned(type) && (value >> (8 * size - 1)) != 0)
    return static_cast<std::int64_t>(value) - (std::int64_t{1} << (8 * size));
  return static_cast<std::int64_t>(value);
}

void checkBinary(const std::string& where, const PlyLayout& layout, DataReader& reader) {
  const bool bigEndian = layout.encoding == PlyEncoding::kBinaryBigEndian;
  for (const PlyElement& element : layout.elements) {
    if (!element.readByAssimp) continue;  // assimp reads none of its instances
    const bool hasList = std::any_of(element.properties.begin(), element.properties.end(),
                                     [](const PlyProperty& p) { return p.list; });
    if (!hasList) {
      std::uint64_t instanceBytes = 0;
      for (const PlyProperty& p : element.properties) instanceBytes += scalarTypeSize(p.type);
      const std::uint64_t bytes = instanceBytes * element.count;
      if (reader.remaining() < bytes)
        throwDataEnds(where, element,
                      reader.remaining() / std::max<std::uint64_t>(instanceBytes, 1));
      reader.skip(bytes);
      continue;
    }
    for (std::uint64_t index = 0; index < element.count; ++index) {
      const std::uint64_t instanceBegin = reader.offset();
      for (const PlyProperty& property : element.properties) {
        const ScalarType first = property.list ? property.countType : property.type;
        if (reader.remaining() < scalarTypeSize(first)) throwDataEnds(where, element, index);
        if (!property.list) {
          reader.skip(scalarTypeSize(first));
          continue;
        }
        const std::int64_t count = binaryInteger(reader, first, bigEndian);
        const std::string instance =
            instanceName(element, index) + " (at byte " + std::to_string(instanceBegin) + ")";
        if (count < 0)
          throwCorrupt(where, instance + " has a negative count (" + std::to_string(count) +
                                  ") for its list \"" + property.name + "\"");
        const std::uint64_t bytes =
            static_cast<std::uint64_t>(count) * scalarTypeSize(property.type);
        if (reader.remaining() < bytes)
          throwCorrupt(where, instance + " declares " + std::to_string(count) + " entries in \"" +
                                  property.name + "\" (" + std::to_string(bytes) +
                                  " bytes), but only " + std::to_string(reader.remaining()) +
                                  " bytes follow");
        reader.skip(bytes);
      }
    }
  }
}

}  // namespace

PlyLayout checkPlyHeader(const std::string& where, const std::filesystem::path& path,
                         std::uint64_t fileSize) {
  constexpr std::size_t kHeaderBytes = 64 * 1024;
  std::string prefixBytes(static_cast<std::size_t>(std::min<std::uint64_t>(kHeaderBytes, fileSize)),
                          '\0');
  char last = '\n';
  {
    std::ifstream in(path, std::ios::binary);
    in.read(prefixBytes.data(), static_cast<std::streamsize>(prefixBytes.size()));
    prefixBytes.resize(static_cast<std::size_t>(in.gcount()));
    in.clear();
    in.seekg(static_cast<std::streamoff>(fileSize - 1));
    in.get(last);
  }
  const std::string_view prefix = prefixBytes;
  const std::size_t headerEnd = findPlyHeaderEnd(prefix, prefix.size() == fileSize);
  if (prefix.substr(0, 3) != "ply" || (prefix.size() > 3 && prefix[3] != '\n' && prefix[3] != '\r'))
    throw InputError("not a PLY file: it does not start with the line \"ply\"", where,
                     "check the file is a PLY mesh, or give it its real extension");
  if (headerEnd == std::string_view::npos)
    throw InputError(
        std::string("not a valid PLY file: no \"end_header\" line") +
            (prefix.find("end_header") != std::string_view::npos ? " of its own" : "") +
            " in its first " + std::to_string(prefix.size()) + " bytes",
        where, kTruncatedHint);
  PlyLayout layout;
  layout.fileSize = fileSize;
  layout.headerEnd = headerEnd;
  layout.endsWithLineFeed = last == '\n';
  const std::size_t lineFeed = prefix.find('\n', headerEnd);
  if (lineFeed == std::string_view::npos)
    throw InputError("not a PLY file kinvis reads: its header runs past the first " +
                         std::to_string(prefix.size()) + " bytes",
                     where, "a PLY header of more than 64 KiB is not supported");
  layout.dataBegin = lineFeed + 1;
  std::size_t lineEnd = headerEnd + 10;
  while (lineEnd < prefix.size() && !isLineEnd(prefix[lineEnd])) ++lineEnd;
  layout.linesBegin = std::min<std::uint64_t>(lineEnd + 1, layout.dataBegin);
  layout.linesBeginNumber =
      1 + static_cast<std::uint64_t>(
              std::count(prefix.begin(),
                         prefix.begin() + static_cast<std::ptrdiff_t>(std::min<std::uint64_t>(
                                              layout.linesBegin, prefix.size())),
                         '\n'));

  std::istringstream lines{std::string(prefix.substr(0, headerEnd))};
  std::string line;
  std::string declared;
  std::string unread;  // the first element with instances that assimp would not read
  bool first = true;
  bool commentInElement = false;
  while (std::getline(lines, line)) {
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    const bool magic = first;
    first = false;
    // assimp 5.2 takes a header line it does not know for a property of no element and
    // corrupts its heap (found by fuzzing): only the lines the format has are read on.
    if (magic || keyword.empty()) continue;
    if (keyword == "comment" || keyword == "obj_info") {
      commentInElement = !layout.elements.empty();
      continue;
    }
    if (keyword != "format" && keyword != "element" && keyword != "property")
      throw InputError("not a valid PLY file: an unknown header line \"" + line.substr(0, 32) +
                           (line.size() > 32 ? "...\"" : "\""),
                       where,
                       "a PLY header holds only format, comment, obj_info, element and property "
                       "lines before end_header");
    if (keyword == "property" && layout.elements.empty())
      throw InputError("not a valid PLY file: a property before any element", where,
                       kTruncatedHint);
    // assimp 5.2 ends an element's properties at a comment line: it would drop those after it.
    if (keyword == "property" && commentInElement)
      throw InputError(
          "cannot read this PLY file: a comment line among the properties of "
          "element \"" +
              layout.elements.back().name +
              "\", after which the PLY reader (assimp 5.2) drops them",
          where, "move the comment above the element's line");
    if (keyword == "element") commentInElement = false;
    if (keyword == "format") {
      std::string format;
      words >> format;
      if (format == "ascii")
        layout.encoding = PlyEncoding::kAscii;
      else if (format == "binary_little_endian")
        layout.encoding = PlyEncoding::kBinaryLittleEndian;
      else if (format == "binary_big_endian")
        layout.encoding = PlyEncoding::kBinaryBigEndian;
      else
        throw InputError("not a valid PLY file: an unknown format \"" + format.substr(0, 32) + "\"",
                         where, "PLY's formats are ascii, binary_little_endian, binary_big_endian");
    } else if (keyword == "element") {
      std::string name, countText;
      words >> name >> countText;
      const std::optional<std::uint64_t> parsed = parseCount(countText);
      if (!parsed)
        throw InputError("not a valid PLY file: element \"" + name + "\" has no count", where,
                         kTruncatedHint);
      if (*parsed > kMaxMeshElements) throwTooLarge(where, *parsed, ("\"" + name + "\"").c_str());
      if (!name.empty() && std::isdigit(static_cast<unsigned char>(name[0])))
        throw InputError("not a valid PLY file: an element's name starts with a digit (\"" +
                             name.substr(0, 24) + (name.size() > 24 ? "...\")" : "\")"),
                         where, kTruncatedHint);
      const bool known = assimpKnowsPlyElement(name);
      // assimp 5.2 reads a second vertex (or face, ...) element into the arrays it sized for
      // the first and corrupts its heap (found by fuzzing).
      if (known && std::any_of(layout.elements.begin(), layout.elements.end(),
                               [&](const PlyElement& e) { return e.name == name; }))
        throw InputError("not a valid PLY file: it declares the element \"" + name + "\" twice",
                         where, kTruncatedHint);
      if (known && *parsed > 0 && !unread.empty())
        throw InputError("cannot read this PLY file: its element \"" + unread +
                             "\" comes before \"" + name +
                             "\", and the PLY reader (assimp 5.2) skips the data of elements "
                             "it does not know, so it would read \"" +
                             unread + "\" as \"" + name + "\"",
                         where,
                         "write the vertex and face elements first (re-export the mesh), or "
                         "remove the \"" +
                             unread + "\" element");
      if (!known && *parsed > 0 && unread.empty()) unread = name;
      layout.elements.push_back({name, *parsed, {}, known});
      declared += (declared.empty() ? "" : ", ") + std::to_string(*parsed) + " " + name;
    } else if (keyword == "property") {
      PlyProperty property;
      std::string type;
      words >> type;
      if (type == "list") {
        property.list = true;
        words >> type;
        const std::optional<ScalarType> countType = plyType(type);
        if (countType && isFloatType(*countType))
          throw InputError("not a valid PLY file: a list counted by a \"" + type + "\"", where,
                           "a list's count is of an integer type (uchar, ushort, uint, ...)");
        if (countType) property.countType = *countType;
        if (countType) words >> type;
      }
      const std::optional<ScalarType> valueType = plyType(type);
      if (!valueType)
        throw InputError("not a valid PLY file: unknown property type \"" + type + "\"", where,
                         "PLY types are char, uchar, short, ushort, int, uint, float, double");
      property.type = *valueType;
      words >> property.name;
      layout.elements.back().properties.push_back(property);
    }
  }

  // In a binary file an element takes at least the sizes of its scalar properties plus one
  // count per list property, in an ascii file at least one character and a separator per
  // property.
  const bool binary = layout.encoding != PlyEncoding::kAscii;
  std::uint64_t needed = 0;
  for (const PlyElement& element : layout.elements) {
    std::uint64_t bytes = 0;
    for (const PlyProperty& p : element.properties)
      bytes += binary ? scalarTypeSize(p.list ? p.countType : p.type) : 2;
    if (element.count > 0 && bytes > 0) needed += element.count * bytes - (binary ? 0 : 1);
  }
  const std::uint64_t available = fileSize - std::min<std::uint64_t>(layout.dataBegin, fileSize);
  if (available < needed) throwTruncated(where, declared, needed, available);
  return layout;
}

void checkPlyData(const std::string& where, const std::filesystem::path& path,
                  const PlyLayout& layout) {
  if (layout.encoding != PlyEncoding::kAscii) {
    DataReader reader(where, path, layout.dataBegin, layout.fileSize, false);
    return checkBinary(where, layout, reader);
  }
  DataReader reader(where, path, layout.linesBegin, layout.fileSize, !layout.endsWithLineFeed);
  checkAscii(where, layout, reader, layout.linesBeginNumber);
}

}  // namespace kinvis
