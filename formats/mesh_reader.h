// Triangle meshes from OBJ, PLY (ascii and binary), OFF and STL (ascii and binary) files, read
// through assimp (the only file that includes it is mesh_reader.cpp).
//
// The reader keeps what the file says: assimp only triangulates polygons, joins identical
// vertices (STL repeats every corner per facet), applies the node transforms of formats that
// have them and merges every mesh of the scene into one. It generates no normals and fixes no
// topology; SurfaceMesh::build (runtime/surface_mesh.h) does the documented repair and reports
// it. Points and lines in the file are dropped: particles need faces. Normals, colours and
// texture coordinates are dropped too, so corners are joined by position alone. Note that
// assimp 5.2's join treats positions less than about 1e-5 apart (absolute, in file units) as
// identical, so a mesh modelled at a scale where distinct vertices are that close must be
// scaled up before export.
//
// Before assimp sees a file, the reader checks the counts its header declares (PLY, binary
// STL) against the file's size and that an ascii STL ends with "endsolid", so a truncated or
// corrupt file is an InputError rather than a huge allocation, a read past the end or a
// silently shortened mesh. A PLY file's data is read once more before assimp reads it, to
// check that every list holds the entries its count declares, every line the values of its
// element, and that every instance is there (formats/ply_layout.h); assimp then reads it as
// checked, past two bugs of its own (mesh_reader.cpp, PlyAsChecked). OFF files are checked line by
// line and handed to assimp as plain coordinates and corners, since its OFF reader mis-reads the
// comments and blank lines the format allows (it reads faces of at most 9 corners; a larger one is
// refused). While assimp reads, its log is captured, never printed, and an error it logs while
// patching the data (e.g. an STL facet with four vertices) fails the read.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "formats/mesh.h"

namespace kinvis {

// The most vertices or triangles a mesh may have (2^31): indices stay valid as int32 face ids.
inline constexpr std::uint64_t kMaxMeshElements = std::uint64_t{1} << 31;

// Reads the mesh in `path`, chosen by its extension (case-insensitive). Throws InputError,
// naming the file, when it is missing or unreadable, empty, of an unsupported format,
// malformed or truncated, holds no triangle (a point cloud), more than kMaxMeshElements
// vertices or triangles, or a NaN or infinite coordinate (naming the vertex).
//
// assimp reads in a child process (base/isolated_worker.h), so a file that crashes it, makes it
// allocate without bound or loop costs an InputError, not the process; the read must end within
// a minute and a second per MiB of file. Safe to call from several threads.
TriangleMesh readMesh(const std::filesystem::path& path);

// The same in this process, with nothing to stop assimp (the fuzz targets, a debugger). Calls
// from several threads are serialised, since assimp's logger is global.
TriangleMesh readMeshInProcess(const std::filesystem::path& path);

// The extensions readMesh accepts, lower case with the dot: ".obj", ".off", ".ply", ".stl".
std::vector<std::string> supportedMeshExtensions();

}  // namespace kinvis
