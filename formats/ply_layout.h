// What a PLY file declares, and the checks that its data holds what assimp 5.2's PLY reader
// will read from it, made before assimp reads it (mesh_reader.cpp). assimp trusts the file:
// it allocates a list of as many entries as the list's count says (300000000 entries for the
// count of a four-value line), reads on past the end of a short line into the bytes of an
// earlier one, re-reads the last line when the data ends early, and pads what it cannot read
// with zeros. These checks follow its reading (the lines it takes, the characters each number
// takes) so that every list's count is backed by the entries it counts, every line holds the
// values of its element and every instance is there; a file that fails one is an InputError
// naming the element, the instance and the line (ascii) or byte offset (binary).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "formats/volume.h"

namespace kinvis {

struct PlyProperty {
  std::string name;
  bool list = false;
  ScalarType countType = ScalarType::kU8;  // a list's
  ScalarType type = ScalarType::kF32;      // a scalar's, or a list entry's
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
  // assimp reads the instances of the elements it knows by name (vertex, face, tristrips,
  // edge, material, TextureFile) and none of any other's: it reads their count from the start
  // of the name (0), so the data checks pass them by.
  bool readByAssimp = false;
};

enum class PlyEncoding : std::uint8_t { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct PlyLayout {
  PlyEncoding encoding = PlyEncoding::kAscii;
  std::vector<PlyElement> elements;
  std::uint64_t fileSize = 0;
  std::uint64_t headerEnd = 0;   // where the "end_header" line begins
  bool endsWithLineFeed = true;  // the file's last byte is '\n'
  // Binary data begins past the line feed that ends the "end_header" line.
  std::uint64_t dataBegin = 0;
  // assimp reads ascii data line by line from just past the character ('\r' or '\n') that
  // ended the "end_header" line, whose number in the file (from 1, counting line feeds) the
  // next is.
  std::uint64_t linesBegin = 0;
  std::uint64_t linesBeginNumber = 1;
};

// Checks the header of the PLY file at `path` (its first 64 KiB; the file has `fileSize`
// bytes) and that the file is long enough for the data it declares; returns what it declares.
// Throws InputError naming `where`.
PlyLayout checkPlyHeader(const std::string& where, const std::filesystem::path& path,
                         std::uint64_t fileSize);

// Reads the data once and checks it as described at the top, an ascii file as though it ended
// in a line feed and a binary one from `dataBegin`: what mesh_reader.cpp hands assimp (see
// there). Throws InputError naming `where`.
void checkPlyData(const std::string& where, const std::filesystem::path& path,
                  const PlyLayout& layout);

}  // namespace kinvis
