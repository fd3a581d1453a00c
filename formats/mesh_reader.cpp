#include "formats/mesh_reader.h"

#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/DefaultLogger.hpp>
#include <assimp/Importer.hpp>
#include <assimp/Logger.hpp>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <mutex>
#include <optional>
#include <sstream>
#include <string_view>

#include "base/check.h"
#include "base/error.h"
#include "base/isolated_worker.h"

namespace kinvis {
namespace {

namespace fs = std::filesystem;

enum class MeshFormat { kObj, kOff, kPly, kStl };

struct FormatName {
  std::string_view extension;
  MeshFormat format;
  std::string_view name;
};
constexpr FormatName kFormats[] = {
    {".obj", MeshFormat::kObj, "OBJ"},
    {".off", MeshFormat::kOff, "OFF"},
    {".ply", MeshFormat::kPly, "PLY"},
    {".stl", MeshFormat::kStl, "STL"},
};

std::string lowerCase(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

std::string supportedList() {
  std::string list;
  for (const FormatName& f : kFormats)
    list += (list.empty() ? "" : ", ") + std::string(f.extension);
  return list;
}

// assimp's messages can span lines; an InputError is one line.
std::string oneLine(std::string_view text) {
  std::string line;
  bool space = false;
  for (char c : text) {
    if (std::isspace(static_cast<unsigned char>(c))) {
      space = !line.empty();
      continue;
    }
    if (space) line += ' ';
    space = false;
    line += c;
  }
  constexpr std::size_t kMaxLength = 240;
  if (line.size() > kMaxLength) line = line.substr(0, kMaxLength) + "...";
  return line.empty() ? "no reason given" : line;
}

// The first `maxBytes` of a file, for the header checks.
std::string readPrefix(const fs::path& path, std::size_t maxBytes) {
  std::ifstream in(path, std::ios::binary);
  std::string bytes(maxBytes, '\0');
  in.read(bytes.data(), static_cast<std::streamsize>(maxBytes));
  bytes.resize(static_cast<std::size_t>(in.gcount()));
  return bytes;
}

constexpr const char* kTruncatedHint =
    "the file looks truncated or corrupt; re-export or re-download it";

[[noreturn]] void throwTooLarge(const std::string& where, std::uint64_t count, const char* what) {
  throw InputError(
      "declares " + std::to_string(count) + " " + what + ", more than the 2^31 " + "kinvis reads",
      where, "the count is corrupt, or the mesh must be split or decimated");
}

[[noreturn]] void throwTruncated(const std::string& where, const std::string& declared,
                                 std::uint64_t needed, std::uint64_t available) {
  throw InputError("truncated: the header declares " + declared + ", which need at least " +
                       std::to_string(needed) + " bytes, but only " + std::to_string(available) +
                       " follow it",
                   where, kTruncatedHint);
}

std::optional<std::uint64_t> parseCount(std::optional<std::string_view> token) {
  if (!token) return std::nullopt;
  std::uint64_t value = 0;
  const auto [end, error] = std::from_chars(token->data(), token->data() + token->size(), value);
  if (error != std::errc() || end != token->data() + token->size()) return std::nullopt;
  return value;
}

std::vector<std::string_view> splitWords(std::string_view line) {
  std::vector<std::string_view> words;
  std::size_t pos = 0;
  while (pos < line.size()) {
    while (pos < line.size() && std::isspace(static_cast<unsigned char>(line[pos]))) ++pos;
    const std::size_t begin = pos;
    while (pos < line.size() && !std::isspace(static_cast<unsigned char>(line[pos]))) ++pos;
    if (pos > begin) words.push_back(line.substr(begin, pos - begin));
  }
  return words;
}

// OFF is "[ST][C][N][4][n]OFF" (optional), the vertex, face and edge counts, one line per
// vertex, then one line per face: "n i1 ... in". Comments ('#' to the end of the line) and blank
// lines may appear anywhere. assimp's OFF reader takes every line after the counts as the next
// vertex or face, so a comment or blank line there shifts the faces and it silently drops the
// last ones (CGAL's cube_poly.off, mpi.off), an inline comment fails a vertex
// (mesh_with_colors.off), and a short face line reads missing corners as vertex 0. So the
// reader checks every line here and hands assimp only the coordinates and corners, one vertex
// or face per line, in the file's order (vertex and face numbers stay the file's).
std::string prepareOff(const std::string& where, std::string_view bytes) {
  std::vector<std::string_view> lines;
  for (std::size_t pos = 0; pos < bytes.size();) {
    std::size_t end = bytes.find('\n', pos);
    if (end == std::string_view::npos) end = bytes.size();
    std::string_view line = bytes.substr(pos, end - pos);
    pos = end + 1;
    line = line.substr(0, line.find('#'));
    const std::size_t first = line.find_first_not_of(" \t\r\f\v");
    if (first == std::string_view::npos) continue;
    line = line.substr(first, line.find_last_not_of(" \t\r\f\v") - first + 1);
    lines.push_back(line);
  }

  // The header's words, in order, possibly spread over lines.
  std::size_t lineIndex = 0, wordIndex = 0;
  std::vector<std::string_view> words =
      lines.empty() ? std::vector<std::string_view>{} : splitWords(lines[0]);
  auto nextWord = [&]() -> std::optional<std::string_view> {
    while (wordIndex >= words.size()) {
      if (++lineIndex >= lines.size()) return std::nullopt;
      words = splitWords(lines[lineIndex]);
      wordIndex = 0;
    }
    return words[wordIndex++];
  };
  // The keyword's prefixes say what follows a vertex's coordinates (texture coordinates,
  // colour, normal), whether a homogeneous w follows them and whether the dimension is given.
  // Only the coordinates (and w) are kept, so assimp never parses the rest: it fails on an RGB
  // colour without alpha unless a comment follows it.
  std::size_t dimension = 3;
  bool homogeneous = false;
  std::optional<std::string_view> word = nextWord();
  if (word && word->size() >= 3 && word->substr(word->size() - 3) == "OFF") {
    std::string_view prefix = word->substr(0, word->size() - 3);
    for (std::string_view part : {"ST", "C", "N", "4", "n"}) {
      if (prefix.substr(0, part.size()) != part) continue;
      prefix.remove_prefix(part.size());
      if (part == "4") homogeneous = true;
      if (part == "n") {
        const std::optional<std::uint64_t> given = parseCount(nextWord());
        if (!given || *given == 0 || *given > 3)
          throw InputError("nOFF with a dimension other than 1, 2 or 3", where,
                           "kinvis reads surfaces in 3-D");
        dimension = static_cast<std::size_t>(*given);
      }
    }
    if (!prefix.empty())
      throw InputError("not a valid OFF file: unknown keyword \"" + std::string(*word) + "\"",
                       where, "the keyword is [ST][C][N][4][n]OFF");
    word = nextWord();
  }
  std::string header = homogeneous ? "4" : "";
  if (dimension != 3)
    header += "nOFF\n" + std::to_string(dimension);
  else
    header += "OFF";
  header += '\n';
  const std::optional<std::uint64_t> vertices = parseCount(word);
  const std::optional<std::uint64_t> faces = parseCount(nextWord());
  if (!vertices || !faces)
    throw InputError("not a valid OFF file: the header has no vertex and face counts", where,
                     "an OFF file starts with \"OFF\" and the counts \"vertices faces edges\"");
  if (*vertices > kMaxMeshElements) throwTooLarge(where, *vertices, "vertices");
  if (*faces > kMaxMeshElements) throwTooLarge(where, *faces, "faces");
  if (*faces == 0)
    throw InputError("holds no faces (" + std::to_string(*vertices) + " vertices only)", where,
                     "kinvis needs a surface mesh, not a point cloud");
  // The edge count ends the counts' line, or stands alone on the next (a vertex has three
  // coordinates).
  std::size_t dataBegin = lineIndex + 1;
  if (wordIndex >= words.size() && dimension + (homogeneous ? 1 : 0) > 1 &&
      dataBegin < lines.size() && splitWords(lines[dataBegin]).size() == 1 &&
      parseCount(lines[dataBegin]))
    ++dataBegin;
  const std::uint64_t available = lines.size() - std::min(dataBegin, lines.size());
  if (available < *vertices + *faces)
    throw InputError("truncated: the header declares " + std::to_string(*vertices) +
                         " vertices and " + std::to_string(*faces) + " faces, but only " +
                         std::to_string(available) + " vertex and face lines follow",
                     where, kTruncatedHint);

  std::string text = header + std::to_string(*vertices) + " " + std::to_string(*faces) + " 0\n";
  // Every vertex has its coordinates (assimp would read a missing one as 0); nOFF's dimension
  // may be lower than 3.
  const std::size_t kept = dimension + (homogeneous ? 1 : 0);
  for (std::uint64_t v = 0; v < *vertices; ++v) {
    const std::vector<std::string_view> vertex = splitWords(lines[dataBegin + v]);
    if (vertex.size() < kept)
      throw InputError("vertex " + std::to_string(v) + " has " + std::to_string(vertex.size()) +
                           " of its " + std::to_string(kept) + " coordinates",
                       where, kTruncatedHint);
    for (std::size_t c = 0; c < kept; ++c) (text += vertex[c]) += c + 1 < kept ? ' ' : '\n';
  }
  for (std::uint64_t f = 0; f < *faces; ++f) {
    const std::vector<std::string_view> face = splitWords(lines[dataBegin + *vertices + f]);
    const std::optional<std::uint64_t> corners = parseCount(face[0]);
    const std::string which = "face " + std::to_string(f);
    // assimp's limit: it drops a face with more corners, logging an error.
    if (!corners || *corners == 0 || *corners > 9)
      throw InputError(
          which + " has \"" + std::string(face[0]) + "\" corners; the OFF reader takes 1 to 9",
          where, "triangulate the mesh before exporting it");
    if (face.size() < *corners + 1)
      throw InputError(which + " lists " + std::to_string(face.size() - 1) + " of its " +
                           std::to_string(*corners) + " corners",
                       where, kTruncatedHint);
    for (std::uint64_t c = 1; c <= *corners; ++c) {
      const std::optional<std::uint64_t> index = parseCount(face[c]);
      if (!index || *index >= *vertices)
        throw InputError(which + ": vertex index \"" + std::string(face[c]) +
                             "\" is out of range (" + std::to_string(*vertices) + " vertices)",
                         where, kTruncatedHint);
    }
    // Only the corners: a colour may follow them.
    for (std::uint64_t c = 0; c <= *corners; ++c) (text += face[c]) += c < *corners ? ' ' : '\n';
  }
  return text;
}

std::optional<std::uint64_t> plyTypeSize(std::string_view type) {
  if (type == "char" || type == "uchar" || type == "int8" || type == "uint8") return 1;
  if (type == "short" || type == "ushort" || type == "int16" || type == "uint16") return 2;
  if (type == "int" || type == "uint" || type == "int32" || type == "uint32" || type == "float" ||
      type == "float32")
    return 4;
  if (type == "double" || type == "float64") return 8;
  return std::nullopt;
}

// PLY: the header ends at "end_header". Every element declares its count; in a binary file an
// element takes at least the sizes of its scalar properties plus one count per list property,
// in an ascii file at least one character and a separator per property.
// "end_header" must be a line of its own: glued to the line before it (or followed by more on
// its line) assimp 5.2's PLY reader never finds the end of the header and loops forever.
// assimp 5.2 knows the elements below by name; of any other it reads the count from the start
// of the name (PLY::Element::ParseElement does not step past a name it does not know), so
// "element camera 1" has no instances to it and its data is read as the next element's, and
// "element 3333...x 4" asks for billions (a fuzzer's input allocated until it was stopped).
bool assimpKnowsPlyElement(std::string_view name) {
  return name == "vertex" || name == "face" || name == "tristrips" || name == "edge" ||
         name == "material" || name == "TextureFile";
}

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

void checkPlyHeader(const std::string& where, std::string_view prefix, std::uint64_t fileSize) {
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
  std::size_t bodyBegin = prefix.find('\n', headerEnd);
  bodyBegin = bodyBegin == std::string_view::npos ? prefix.size() : bodyBegin + 1;

  std::istringstream lines{std::string(prefix.substr(0, headerEnd))};
  std::string line;
  bool binary = false;
  std::uint64_t needed = 0;
  std::uint64_t count = 0, elementBytes = 0, elementProperties = 0;
  std::string declared;
  std::string unread;  // the first element with instances that assimp would not read
  auto closeElement = [&] {
    const std::uint64_t perElement = binary ? elementBytes : 2 * elementProperties;
    if (count > 0 && perElement > 0) needed += count * perElement - (binary ? 0 : 1);
    count = elementBytes = elementProperties = 0;
  };
  bool inElement = false, first = true;
  while (std::getline(lines, line)) {
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    const bool magic = first;
    first = false;
    // assimp 5.2 takes a header line it does not know for a property of no element and
    // corrupts its heap (found by fuzzing): only the lines the format has are read on.
    if (magic || keyword.empty() || keyword == "comment" || keyword == "obj_info") continue;
    if (keyword != "format" && keyword != "element" && keyword != "property")
      throw InputError("not a valid PLY file: an unknown header line \"" + line.substr(0, 32) +
                           (line.size() > 32 ? "...\"" : "\""),
                       where,
                       "a PLY header holds only format, comment, obj_info, element and property "
                       "lines before end_header");
    if (keyword == "property" && !inElement)
      throw InputError("not a valid PLY file: a property before any element", where,
                       kTruncatedHint);
    if (keyword == "format") {
      std::string format;
      words >> format;
      binary = format != "ascii";
    } else if (keyword == "element") {
      closeElement();
      inElement = true;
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
      count = *parsed;
      declared += (declared.empty() ? "" : ", ") + std::to_string(count) + " " + name;
    } else if (keyword == "property") {
      std::string type;
      words >> type;
      if (type == "list") words >> type;  // the count type; the entries may be none
      const std::optional<std::uint64_t> size = plyTypeSize(type);
      if (!size)
        throw InputError("not a valid PLY file: unknown property type \"" + type + "\"", where,
                         "PLY types are char, uchar, short, ushort, int, uint, float, double");
      elementBytes += *size;
      ++elementProperties;
    }
  }
  closeElement();
  const std::uint64_t available = fileSize - std::min<std::uint64_t>(bodyBegin, fileSize);
  if (available < needed) throwTruncated(where, declared, needed, available);
}

bool startsWithSolid(std::string_view bytes) {
  const std::size_t first = bytes.find_first_not_of(" \t\r\n");
  return first != std::string_view::npos && bytes.substr(first, 5) == "solid";
}

// An ascii STL must end with its "endsolid" line; assimp only warns when it is missing, and
// keeps the facets read so far.
void checkStlAsciiEnd(const std::string& where, const fs::path& path, std::uint64_t fileSize) {
  constexpr std::uint64_t kTailBytes = 1024;
  const std::uint64_t begin = fileSize > kTailBytes ? fileSize - kTailBytes : 0;
  std::ifstream in(path, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(begin));
  std::string tail(static_cast<std::size_t>(fileSize - begin), '\0');
  in.read(tail.data(), static_cast<std::streamsize>(tail.size()));
  const std::size_t last = tail.find_last_not_of(std::string_view(" \t\r\n\0", 5));
  const std::size_t lineBegin =
      last == std::string::npos ? 0 : tail.find_last_of('\n', last) + 1;  // npos + 1 == 0
  const std::string_view lastLine = std::string_view(tail).substr(lineBegin);
  if (lastLine.substr(std::min(lastLine.find_first_not_of(" \t"), lastLine.size()), 8) !=
      "endsolid")
    throw InputError("truncated: the ascii STL does not end with an \"endsolid\" line", where,
                     kTruncatedHint);
}

// STL: assimp takes a file as binary when 84 + 50 × (the triangle count at byte 80) equals its
// size, computed in 32 bits, and else as ascii when it starts with "solid". The 32-bit sum
// wraps, so a corrupt count can pass that test and make assimp read far past the buffer; the
// exact sum is checked here first.
void checkStlHeader(const std::string& where, const fs::path& path, std::string_view prefix,
                    std::uint64_t fileSize) {
  if (prefix.size() < 84) {
    if (startsWithSolid(prefix)) return checkStlAsciiEnd(where, path, fileSize);
    throw InputError("truncated: " + std::to_string(fileSize) +
                         " bytes is too short for a binary STL header (84 bytes)",
                     where, kTruncatedHint);
  }
  std::uint32_t triangles = 0;
  std::memcpy(&triangles, prefix.data() + 80, sizeof triangles);
  const std::uint64_t needed = 84 + 50 * std::uint64_t{triangles};
  const auto wrapped = static_cast<std::uint32_t>(needed);
  const bool assimpSaysBinary = wrapped == fileSize;
  if (!assimpSaysBinary && startsWithSolid(prefix)) return checkStlAsciiEnd(where, path, fileSize);
  if (triangles == 0)
    throw InputError("holds no triangles (a binary STL with a triangle count of 0)", where,
                     "re-export the mesh");
  if (needed != fileSize) {
    if (needed > fileSize)
      throwTruncated(where, std::to_string(triangles) + " triangles", needed - 84, fileSize - 84);
    throw InputError("corrupt binary STL: the header declares " + std::to_string(triangles) +
                         " triangles (" + std::to_string(needed) + " bytes) but the file has " +
                         std::to_string(fileSize) + " bytes",
                     where, kTruncatedHint);
  }
}

// Collects what assimp logs while one file is read, so nothing reaches stdout or stderr and the
// errors it logs while patching bad data can fail the read.
class CapturingLogger final : public Assimp::Logger {
 public:
  explicit CapturingLogger(std::vector<std::string>* errors)
      : Logger(Logger::NORMAL), errors_(errors) {}
  bool attachStream(Assimp::LogStream*, unsigned int) override { return false; }
  bool detachStream(Assimp::LogStream*, unsigned int) override { return false; }

 private:
  void OnDebug(const char*) override {}
  void OnVerboseDebug(const char*) override {}
  void OnInfo(const char*) override {}
  void OnWarn(const char*) override {}
  void OnError(const char* message) override { errors_->emplace_back(message); }
  std::vector<std::string>* errors_;
};

// Installs a CapturingLogger for one import. assimp's logger is a process-wide singleton, so
// imports are serialised by the caller's lock. If someone else installed a logger it is left in
// place (replacing it would delete it) and nothing is captured.
class LogCapture {
 public:
  LogCapture() {
    if (Assimp::DefaultLogger::isNullLogger()) {
      Assimp::DefaultLogger::set(new CapturingLogger(&errors_));
      installed_ = true;
    }
  }
  ~LogCapture() {
    if (installed_) Assimp::DefaultLogger::set(nullptr);  // deletes our logger
  }
  LogCapture(const LogCapture&) = delete;
  LogCapture& operator=(const LogCapture&) = delete;
  // The errors assimp reported with a DeadlyImportError are also logged; they are reported
  // through GetErrorString instead.
  const std::vector<std::string>& errors() const { return errors_; }

 private:
  std::vector<std::string> errors_;
  bool installed_ = false;
};

std::mutex& assimpMutex() {
  static std::mutex mutex;
  return mutex;
}

std::string formatVertex(const aiVector3D& v) {
  std::ostringstream out;
  out << '(' << v.x << ", " << v.y << ", " << v.z << ')';
  return out.str();
}

void checkFinite(const aiScene& scene, const std::string& where, const char* stage) {
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) {
    const aiMesh& mesh = *scene.mMeshes[m];
    for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
      const aiVector3D& p = mesh.mVertices[v];
      if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)) continue;
      std::string which = "vertex " + std::to_string(v);
      if (scene.mNumMeshes > 1) which += " of mesh " + std::to_string(m);
      throw InputError(which + " has a non-finite coordinate " + formatVertex(p) + stage, where,
                       "fix or remove the vertex");
    }
  }
}

// What the file holds before any post-processing: checked for sizes, dangling indices and
// points or lines only, so the post-processing steps see sane data.
void checkImportedScene(const aiScene& scene, const std::string& where) {
  std::uint64_t vertices = 0, polygons = 0, points = 0, lines = 0;
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) {
    const aiMesh& mesh = *scene.mMeshes[m];
    vertices += mesh.mNumVertices;
    if (mesh.mNumVertices > 0 && mesh.mVertices == nullptr)
      throw InputError("mesh " + std::to_string(m) + " has no vertex positions", where,
                       kTruncatedHint);
    for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
      const aiFace& face = mesh.mFaces[f];
      if (face.mNumIndices >= 3)
        ++polygons;
      else if (face.mNumIndices == 2)
        ++lines;
      else if (face.mNumIndices == 1)
        ++points;
      for (unsigned i = 0; i < face.mNumIndices; ++i)
        if (face.mIndices[i] >= mesh.mNumVertices)
          throw InputError("face " + std::to_string(f) + ": vertex index " +
                               std::to_string(face.mIndices[i]) + " is out of range (" +
                               std::to_string(mesh.mNumVertices) + " vertices)",
                           where, kTruncatedHint);
    }
  }
  if (vertices > kMaxMeshElements) throwTooLarge(where, vertices, "vertices");
  if (polygons > kMaxMeshElements) throwTooLarge(where, polygons, "faces");
  if (polygons == 0) {
    auto counted = [](std::uint64_t n, const char* one, const char* many) {
      return std::to_string(n) + " " + (n == 1 ? one : many);
    };
    std::string found =
        vertices == 0 ? "no geometry at all" : counted(vertices, "vertex", "vertices");
    if (points > 0) found += ", " + counted(points, "point", "points");
    if (lines > 0) found += ", " + counted(lines, "line", "lines");
    throw InputError("holds no triangles (" + found + ")", where,
                     "kinvis needs a surface mesh, not a point cloud or a line set");
  }
  checkFinite(scene, where, "");
}

TriangleMesh mergeTriangles(const aiScene& scene, const std::string& where) {
  std::uint64_t vertices = 0, triangles = 0;
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) {
    const aiMesh& mesh = *scene.mMeshes[m];
    if (!(mesh.mPrimitiveTypes & aiPrimitiveType_TRIANGLE)) continue;
    vertices += mesh.mNumVertices;
    triangles += mesh.mNumFaces;
  }
  if (vertices > kMaxMeshElements) throwTooLarge(where, vertices, "vertices");
  if (triangles > kMaxMeshElements) throwTooLarge(where, triangles, "triangles");
  TriangleMesh out;
  out.positions.reserve(vertices);
  out.triangles.reserve(triangles);
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) {
    const aiMesh& mesh = *scene.mMeshes[m];
    if (!(mesh.mPrimitiveTypes & aiPrimitiveType_TRIANGLE)) continue;
    const auto base = static_cast<std::uint32_t>(out.positions.size());
    for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
      const aiVector3D& p = mesh.mVertices[v];
      out.positions.push_back({p.x, p.y, p.z});
    }
    for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
      const aiFace& face = mesh.mFaces[f];
      if (face.mNumIndices != 3) continue;  // SortByPType keeps meshes pure; be safe anyway
      out.triangles.push_back(
          {base + face.mIndices[0], base + face.mIndices[1], base + face.mIndices[2]});
    }
  }
  if (out.triangles.empty())
    throw InputError("holds no triangles after triangulation", where,
                     "kinvis needs a surface mesh, not a point cloud or a line set");
  return out;
}

}  // namespace

std::vector<std::string> supportedMeshExtensions() {
  std::vector<std::string> extensions;
  for (const FormatName& f : kFormats) extensions.emplace_back(f.extension);
  return extensions;
}

TriangleMesh readMeshInProcess(const fs::path& path) {
  const std::string where = path.string();
  std::error_code error;
  const fs::file_status status = fs::status(path, error);
  if (error && error != std::errc::no_such_file_or_directory)
    throw InputError("cannot be read: " + error.message(), where, "check the path's permissions");
  if (!fs::exists(status)) throw InputError("no such mesh file", where, "check the path");
  if (fs::is_directory(status))
    throw InputError("is a directory, not a mesh file", where, "give the mesh file itself");
  // A pipe or device could block the reads below forever.
  if (!fs::is_regular_file(status))
    throw InputError("is not a regular file", where, "give a mesh file on disk");

  const std::string extension = lowerCase(path.extension().string());
  const auto format = std::find_if(std::begin(kFormats), std::end(kFormats),
                                   [&](const FormatName& f) { return f.extension == extension; });
  if (format == std::end(kFormats))
    throw InputError(extension.empty() ? "has no extension, so its mesh format is unknown"
                                       : "unsupported mesh format \"" + extension + "\"",
                     where, "supported: " + supportedList());

  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) {
      const int errnum = errno;
      throw InputError("cannot be read: " + systemErrorText(errnum), where,
                       "check the file's permissions");
    }
  }
  const std::uint64_t fileSize = fs::file_size(path, error);
  if (error) throw InputError("cannot be read: " + error.message(), where);
  if (fileSize == 0) throw InputError("the file is empty (0 bytes)", where, "re-export the mesh");

  constexpr std::size_t kHeaderBytes = 64 * 1024;
  std::string offText;
  switch (format->format) {
    case MeshFormat::kOff:
      offText = prepareOff(where, readPrefix(path, fileSize));
      break;
    case MeshFormat::kPly:
      checkPlyHeader(where, readPrefix(path, kHeaderBytes), fileSize);
      break;
    case MeshFormat::kStl:
      checkStlHeader(where, path, readPrefix(path, kHeaderBytes), fileSize);
      break;
    case MeshFormat::kObj:
      break;  // no declared counts; assimp's parser grows its arrays as it reads
  }

  const std::string parseProblem = "cannot be parsed as " + std::string(format->name) + ": ";
  const char* parseHint = "the file may be truncated or corrupt; re-export it";
  std::lock_guard lock(assimpMutex());
  const LogCapture log;
  Assimp::Importer importer;
  // Points and lines are no surface for particles: SortByPType drops them entirely.
  importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE,
                              aiPrimitiveType_POINT | aiPrimitiveType_LINE);
  // No post-processing yet: the file's own data is checked first (checkImportedScene), so that
  // an error names a vertex as the file numbers it.
  const aiScene* scene =
      offText.empty() ? importer.ReadFile(path.string(), 0)
                      : importer.ReadFileFromMemory(offText.data(), offText.size(), 0, "off");
  if (scene == nullptr)
    throw InputError(parseProblem + oneLine(importer.GetErrorString()), where, parseHint);
  if (!log.errors().empty())
    throw InputError(parseProblem + oneLine(log.errors().front()), where, parseHint);
  checkImportedScene(*scene, where);

  // Triangulate polygons, weld the corners that STL and OBJ repeat, bake node transforms into
  // the vertices (one merged mesh), and keep only triangles. Nothing else: no generated
  // normals, no degenerate-face removal; SurfaceMesh::build repairs and reports that.
  // JoinIdenticalVertices compares every vertex attribute, so the attributes a TriangleMesh
  // does not keep are removed first: STL's per-facet normals would keep each facet's corners
  // apart. (assimp 5.2 also joins positions less than about 1e-5 apart, absolute; see
  // mesh_reader.h.)
  importer.SetPropertyInteger(AI_CONFIG_PP_RVC_FLAGS,
                              aiComponent_NORMALS | aiComponent_TANGENTS_AND_BITANGENTS |
                                  aiComponent_COLORS | aiComponent_TEXCOORDS |
                                  aiComponent_BONEWEIGHTS);
  scene = importer.ApplyPostProcessing(aiProcess_ValidateDataStructure | aiProcess_RemoveComponent |
                                       aiProcess_Triangulate | aiProcess_JoinIdenticalVertices |
                                       aiProcess_PreTransformVertices | aiProcess_SortByPType);
  if (scene == nullptr)
    throw InputError(parseProblem + oneLine(importer.GetErrorString()), where, parseHint);
  if (!log.errors().empty())
    throw InputError(parseProblem + oneLine(log.errors().front()), where, parseHint);
  checkFinite(*scene, where, " after applying the file's node transforms");
  return mergeTriangles(*scene, where);
}

namespace {

// assimp parses ascii at tens of MB/s and then joins vertices, so a mesh gets eight times the
// volumes' deadline: a minute and a second per MiB.
constexpr std::uint64_t kMeshDeadlineScale = 8;

std::string encodeMesh(const TriangleMesh& mesh) {
  const std::uint64_t counts[2] = {mesh.positions.size(), mesh.triangles.size()};
  const std::size_t positionBytes = mesh.positions.size() * sizeof(Vec3f),
                    triangleBytes = mesh.triangles.size() * sizeof(mesh.triangles[0]);
  std::string bytes(sizeof counts + positionBytes + triangleBytes, '\0');
  std::memcpy(bytes.data(), counts, sizeof counts);
  std::memcpy(bytes.data() + sizeof counts, mesh.positions.data(), positionBytes);
  std::memcpy(bytes.data() + sizeof counts + positionBytes, mesh.triangles.data(), triangleBytes);
  return bytes;
}

// Empty when the bytes are not what encodeMesh writes (a child whose memory assimp corrupted).
std::optional<TriangleMesh> decodeMesh(const std::string& bytes) {
  std::uint64_t counts[2];
  if (bytes.size() < sizeof counts) return std::nullopt;
  std::memcpy(counts, bytes.data(), sizeof counts);
  if (counts[0] > kMaxMeshElements || counts[1] > kMaxMeshElements ||
      bytes.size() != sizeof counts + counts[0] * sizeof(Vec3f) +
                          counts[1] * sizeof(std::array<std::uint32_t, 3>))
    return std::nullopt;
  TriangleMesh mesh;
  mesh.positions.resize(counts[0]);
  mesh.triangles.resize(counts[1]);
  const std::size_t positionBytes = mesh.positions.size() * sizeof(Vec3f),
                    triangleBytes = mesh.triangles.size() * sizeof(mesh.triangles[0]);
  std::memcpy(mesh.positions.data(), bytes.data() + sizeof counts, positionBytes);
  std::memcpy(mesh.triangles.data(), bytes.data() + sizeof counts + positionBytes, triangleBytes);
  for (const auto& triangle : mesh.triangles)
    for (const std::uint32_t corner : triangle)
      if (corner >= counts[0]) return std::nullopt;
  return mesh;
}

}  // namespace

TriangleMesh readMesh(const fs::path& path) {
  if (!IsolatedWorker::enabled()) return readMeshInProcess(path);
  std::error_code error;
  const std::uintmax_t size = fs::file_size(path, error);
  IsolatedWorker worker({"assimp", path.string(), "the file may be corrupt; re-export it"},
                        [path](std::string_view) { return encodeMesh(readMeshInProcess(path)); });
  // The largest mesh readMeshInProcess returns: kMaxMeshElements vertices and triangles.
  constexpr std::uint64_t kMaxAnswer =
      2 * sizeof(std::uint64_t) +
      kMaxMeshElements * (sizeof(Vec3f) + sizeof(std::array<std::uint32_t, 3>));
  std::optional<TriangleMesh> mesh = decodeMesh(
      worker.call({}, isolationDeadlineSeconds(error ? 0 : size * kMeshDeadlineScale), kMaxAnswer));
  if (!mesh) worker.answerMakesNoSense();
  return std::move(*mesh);
}

}  // namespace kinvis
