#include "formats/mesh_reader.h"

#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/DefaultLogger.hpp>
#include <assimp/IOStream.hpp>
#include <assimp/IOSystem.hpp>
#include <assimp/Importer.hpp>
#include <assimp/Logger.hpp>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>
#include <mutex>
#include <optional>
#include <string_view>

#include "base/check.h"
#include "base/error.h"
#include "base/isolated_worker.h"
#include "formats/mesh_input_errors.h"
#include "formats/ply_layout.h"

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

using mesh_input::kTruncatedHint;
using mesh_input::parseCount;
using mesh_input::throwTooLarge;
using mesh_input::throwTruncated;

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

// A PLY file as assimp should read it, the bytes checkPlyData checked (formats/ply_layout.h).
// assimp 5.2's binary reader takes the data to begin where its read of the "end_header" line
// stopped, one past the first '\r' or '\n', dropping one more byte where that is a line feed
// (for "\r\n"): so after "end_header\n" it drops the first data byte whenever that is 0x0A, one
// binary file in 256, and reads every value shifted by a byte. Here the header's last line is
// "end_header\r\n" whatever the file's is, followed by the data from its first byte. Its ascii
// reader reads a last line without a line end on into what an earlier, longer line left in its
// buffer ("3 0 1 2" after "3 100 101 102" became corners 0 1 201): an ascii file gets a line
// feed at its end where it has none.
class PlyAsChecked final : public Assimp::IOSystem {
 public:
  PlyAsChecked(const fs::path& path, const PlyLayout& layout) : path_(path.string()) {
    if (layout.encoding != PlyEncoding::kAscii) {
      std::ifstream in(path, std::ios::binary);
      head_.resize(static_cast<std::size_t>(layout.headerEnd));
      in.read(head_.data(), static_cast<std::streamsize>(head_.size()));
      head_ += "end_header\r\n";
      from_ = layout.dataBegin;
    } else if (!layout.endsWithLineFeed) {
      tail_ = "\n";
    }
    size_ = head_.size() + (layout.fileSize - from_) + tail_.size();
  }

  bool Exists(const char* file) const override { return path_ == file; }
  char getOsSeparator() const override { return '/'; }
  Assimp::IOStream* Open(const char* file, const char* mode) override {
    if (path_ != file || std::string_view(mode).find_first_of("wa+") != std::string_view::npos)
      return nullptr;
    auto stream = std::make_unique<Stream>(*this);
    return stream->in.is_open() ? stream.release() : nullptr;
  }
  void Close(Assimp::IOStream* file) override { delete file; }

 private:
  struct Stream final : Assimp::IOStream {
    explicit Stream(const PlyAsChecked& owner) : file(owner), in(owner.path_, std::ios::binary) {}
    std::size_t Read(void* buffer, std::size_t size, std::size_t count) override {
      if (size == 0 || count == 0) return 0;
      std::size_t bytes = std::min(size * count, file.size_ - position);
      const std::size_t total = bytes;
      char* out = static_cast<char*>(buffer);
      const std::size_t headSize = file.head_.size(), fileEnd = file.size_ - file.tail_.size();
      if (position < headSize && bytes > 0) {
        const std::size_t n = std::min(bytes, headSize - position);
        std::memcpy(out, file.head_.data() + position, n);
        position += n, out += n, bytes -= n;
      }
      if (position < fileEnd && bytes > 0) {
        const std::size_t n = std::min(bytes, fileEnd - position);
        in.clear();
        in.seekg(static_cast<std::streamoff>(file.from_ + (position - headSize)));
        in.read(out, static_cast<std::streamsize>(n));
        const auto got = static_cast<std::size_t>(in.gcount());
        position += got;
        if (got < n) return (total - bytes + got) / size;
        out += n, bytes -= n;
      }
      if (bytes > 0) {
        std::memcpy(out, file.tail_.data() + (position - fileEnd), bytes);
        position += bytes;
      }
      return total / size;
    }
    std::size_t Write(const void*, std::size_t, std::size_t) override { return 0; }
    aiReturn Seek(std::size_t offset, aiOrigin origin) override {
      const std::size_t base = origin == aiOrigin_SET   ? 0
                               : origin == aiOrigin_CUR ? position
                                                        : file.size_;
      if (offset > file.size_ - base) return aiReturn_FAILURE;
      position = base + offset;
      return aiReturn_SUCCESS;
    }
    std::size_t Tell() const override { return position; }
    std::size_t FileSize() const override { return file.size_; }
    void Flush() override {}

    const PlyAsChecked& file;
    std::ifstream in;
    std::size_t position = 0;
  };

  std::string path_;
  std::string head_, tail_;  // before and after the file's bytes from from_ on
  std::uint64_t from_ = 0;
  std::size_t size_ = 0;
};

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
  std::optional<PlyLayout> ply;
  switch (format->format) {
    case MeshFormat::kOff:
      offText = prepareOff(where, readPrefix(path, fileSize));
      break;
    case MeshFormat::kPly:
      ply = checkPlyHeader(where, path, fileSize);
      checkPlyData(where, path, *ply);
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
  if (ply) importer.SetIOHandler(new PlyAsChecked(path, *ply));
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
