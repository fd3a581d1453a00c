// A triangle mesh prepared for particles that live on it (Lum et al. 2002, §3.1: "constraining
// the particles to lie on the mesh"): vertices welded, degenerate and duplicate faces dropped,
// faces oriented consistently where the surface allows, per-face normals and edge adjacency so
// a particle can cross from a face into its neighbour.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "base/vec.h"
#include "formats/mesh.h"

namespace kinvis {

// What SurfaceMesh::build changed or found; `kinvis render` prints it when it is not all zero.
struct MeshRepairReport {
  std::size_t weldedVertices = 0;    // vertices merged into an identical earlier one
  std::size_t unusedVertices = 0;    // vertices no face uses (kept, harmless)
  std::size_t degenerateFaces = 0;   // faces with a repeated corner or zero area, dropped
  std::size_t duplicateFaces = 0;    // faces with the same three corners as another, dropped
  std::size_t nonManifoldEdges = 0;  // edges shared by more than two faces: treated as boundary
  std::size_t boundaryEdges = 0;     // open edges (particles reflect there)
  std::size_t flippedFaces = 0;      // faces reversed to agree with their neighbours
  std::size_t components = 0;        // connected pieces of surface
  bool empty() const {
    return weldedVertices + degenerateFaces + duplicateFaces + nonManifoldEdges + flippedFaces == 0;
  }
  std::string summary() const;
};

inline constexpr std::int32_t kNoFace = -1;

class SurfaceMesh {
 public:
  // Throws InputError when the mesh has no usable face or a non-finite coordinate.
  static SurfaceMesh build(TriangleMesh mesh, MeshRepairReport* report = nullptr);

  std::size_t vertexCount() const { return positions_.size(); }
  std::size_t faceCount() const { return triangles_.size(); }
  std::span<const Vec3f> positions() const { return positions_; }
  std::span<const std::array<std::uint32_t, 3>> triangles() const { return triangles_; }
  std::span<const Vec3f> faceNormals() const { return faceNormals_; }
  std::span<const float> faceAreas() const { return faceAreas_; }
  // Angle-weighted vertex normals, unit length.
  std::span<const Vec3f> vertexNormals() const { return vertexNormals_; }

  // Edge e of face f runs from corner e to corner (e + 1) % 3. neighbor() is the face across it
  // (kNoFace on a boundary); neighborEdge() is the same edge's index in that face.
  std::int32_t neighbor(std::uint32_t face, int edge) const { return neighbors_[face][edge]; }
  int neighborEdge(std::uint32_t face, int edge) const { return neighborEdges_[face][edge]; }

  Vec3f corner(std::uint32_t face, int corner) const {
    return positions_[triangles_[face][corner]];
  }
  // The point with barycentric coordinates (b0, b1, b2) of a face. Inline, and reading through
  // components: it runs for every particle every step.
  Vec3f pointAt(std::uint32_t face, Vec3f b) const {
    const auto& t = triangles_[face];
    return loadComponents(positions_[t[0]]) * b.x + loadComponents(positions_[t[1]]) * b.y +
           loadComponents(positions_[t[2]]) * b.z;
  }

  float totalArea() const { return totalArea_; }
  float meanEdgeLength() const { return meanEdgeLength_; }
  Vec3f boundsMin() const { return boundsMin_; }
  Vec3f boundsMax() const { return boundsMax_; }

 private:
  std::vector<Vec3f> positions_;
  std::vector<std::array<std::uint32_t, 3>> triangles_;
  std::vector<Vec3f> faceNormals_;
  std::vector<float> faceAreas_;
  std::vector<Vec3f> vertexNormals_;
  std::vector<std::array<std::int32_t, 3>> neighbors_;
  std::vector<std::array<std::int8_t, 3>> neighborEdges_;
  float totalArea_ = 0;
  float meanEdgeLength_ = 0;
  Vec3f boundsMin_, boundsMax_;
};

}  // namespace kinvis
