#include "runtime/surface/surface_mesh.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <queue>
#include <sstream>
#include <unordered_map>

#include "base/check.h"
#include "base/error.h"

namespace kinvis {
namespace {

using Triangle = std::array<std::uint32_t, 3>;

struct PositionKey {
  std::uint32_t x, y, z;
  friend bool operator==(PositionKey, PositionKey) = default;
};
struct PositionKeyHash {
  std::size_t operator()(PositionKey k) const {
    std::uint64_t h = k.x * 0x9E3779B97F4A7C15ull;
    h ^= (k.y + 0x7F4A7C15ull + (h << 6) + (h >> 2)) * 0xBF58476D1CE4E5B9ull;
    h ^= (k.z + 0x94D049BBull + (h << 6) + (h >> 2)) * 0x94D049BB133111EBull;
    return static_cast<std::size_t>(h ^ (h >> 31));
  }
};

// -0 and +0 weld together; everything else welds only when bit-identical.
PositionKey keyOf(Vec3f p) {
  auto bits = [](float v) { return std::bit_cast<std::uint32_t>(v == 0.0f ? 0.0f : v); };
  return {bits(p.x), bits(p.y), bits(p.z)};
}

// One directed edge of one face, sorted by its undirected key to find faces that share it.
struct EdgeUse {
  std::uint64_t key;
  std::uint32_t face;
  std::int8_t edge;
};

std::uint64_t edgeKey(std::uint32_t a, std::uint32_t b) {
  if (a > b) std::swap(a, b);
  return (std::uint64_t{a} << 32) | b;
}

struct Adjacency {
  std::vector<std::array<std::int32_t, 3>> neighbors;
  std::vector<std::array<std::int8_t, 3>> neighborEdges;
  std::size_t nonManifoldEdges = 0, boundaryEdges = 0;
};

Adjacency buildAdjacency(const std::vector<Triangle>& triangles) {
  std::vector<EdgeUse> uses;
  uses.reserve(triangles.size() * 3);
  for (std::uint32_t f = 0; f < triangles.size(); ++f)
    for (std::int8_t e = 0; e < 3; ++e)
      uses.push_back({edgeKey(triangles[f][e], triangles[f][(e + 1) % 3]), f, e});
  std::sort(uses.begin(), uses.end(), [](const EdgeUse& a, const EdgeUse& b) {
    return a.key != b.key ? a.key < b.key : a.face < b.face;
  });
  Adjacency adjacency;
  adjacency.neighbors.assign(triangles.size(), {kNoFace, kNoFace, kNoFace});
  adjacency.neighborEdges.assign(triangles.size(), {-1, -1, -1});
  for (std::size_t begin = 0; begin < uses.size();) {
    std::size_t end = begin + 1;
    while (end < uses.size() && uses[end].key == uses[begin].key) ++end;
    if (end - begin == 2) {
      const EdgeUse& a = uses[begin];
      const EdgeUse& b = uses[begin + 1];
      adjacency.neighbors[a.face][a.edge] = static_cast<std::int32_t>(b.face);
      adjacency.neighborEdges[a.face][a.edge] = b.edge;
      adjacency.neighbors[b.face][b.edge] = static_cast<std::int32_t>(a.face);
      adjacency.neighborEdges[b.face][b.edge] = a.edge;
    } else if (end - begin == 1) {
      ++adjacency.boundaryEdges;
    } else {
      // More than two faces on one edge: no single "other side" to walk into, so every face
      // treats it as a boundary.
      ++adjacency.nonManifoldEdges;
    }
    begin = end;
  }
  return adjacency;
}

// Twice the signed volume contribution of a face (divergence theorem), for outward orientation.
double signedVolume(const std::vector<Vec3f>& p, const Triangle& t) {
  const Vec3d a{p[t[0]].x, p[t[0]].y, p[t[0]].z};
  const Vec3d b{p[t[1]].x, p[t[1]].y, p[t[1]].z};
  const Vec3d c{p[t[2]].x, p[t[2]].y, p[t[2]].z};
  return dot(a, cross(b, c));
}

// Flips faces so that neighbours traverse their shared edge in opposite directions, and closed
// components so that their normals point outwards. Returns the number of faces flipped and the
// number of connected components.
std::pair<std::size_t, std::size_t> orientFaces(const std::vector<Vec3f>& positions,
                                                std::vector<Triangle>& triangles,
                                                const Adjacency& adjacency) {
  const std::size_t n = triangles.size();
  std::vector<std::int8_t> flip(n, -1);
  std::size_t flipped = 0, components = 0;
  std::vector<std::uint32_t> component;
  for (std::uint32_t root = 0; root < n; ++root) {
    if (flip[root] >= 0) continue;
    ++components;
    component.clear();
    flip[root] = 0;
    std::queue<std::uint32_t> queue;
    queue.push(root);
    bool closed = true;
    while (!queue.empty()) {
      const std::uint32_t f = queue.front();
      queue.pop();
      component.push_back(f);
      for (int e = 0; e < 3; ++e) {
        const std::int32_t g = adjacency.neighbors[f][e];
        if (g == kNoFace) {
          closed = false;
          continue;
        }
        const int ge = adjacency.neighborEdges[f][e];
        // Same direction on the shared edge means opposite orientations.
        const bool same = triangles[f][e] == triangles[g][ge];
        const auto wanted = static_cast<std::int8_t>(flip[f] ^ (same ? 1 : 0));
        if (flip[g] < 0) {
          flip[g] = wanted;
          queue.push(static_cast<std::uint32_t>(g));
        }
        // A conflict means a non-orientable surface (a Moebius strip); it keeps the first choice.
      }
    }
    double volume = 0;
    for (std::uint32_t f : component) {
      const double v = signedVolume(positions, triangles[f]);
      volume += flip[f] ? -v : v;
    }
    const bool insideOut = closed && volume < 0;
    for (std::uint32_t f : component) {
      if (insideOut) flip[f] = static_cast<std::int8_t>(flip[f] ^ 1);
      if (flip[f]) {
        std::swap(triangles[f][1], triangles[f][2]);
        ++flipped;
      }
    }
  }
  return {flipped, components};
}

}  // namespace

std::string MeshRepairReport::summary() const {
  std::ostringstream out;
  const char* separator = "";
  auto item = [&](std::size_t count, const char* what) {
    if (count == 0) return;
    out << separator << count << ' ' << what;
    separator = ", ";
  };
  item(weldedVertices, "duplicate vertices welded");
  item(degenerateFaces, "degenerate faces dropped");
  item(duplicateFaces, "duplicate faces dropped");
  item(nonManifoldEdges, "non-manifold edges treated as boundary");
  item(flippedFaces, "faces re-oriented");
  return out.str();
}

SurfaceMesh SurfaceMesh::build(TriangleMesh mesh, MeshRepairReport* reportOut) {
  MeshRepairReport report;
  const std::size_t inputVertices = mesh.positions.size();
  for (std::size_t v = 0; v < inputVertices; ++v) {
    const Vec3f p = mesh.positions[v];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      throw InputError("mesh vertex " + std::to_string(v) + " has a non-finite coordinate", {},
                       "fix or remove the vertex");
  }
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    for (std::uint32_t corner : mesh.triangles[f])
      if (corner >= inputVertices)
        throw InputError("mesh face " + std::to_string(f) + " refers to vertex " +
                         std::to_string(corner) + " of " + std::to_string(inputVertices));

  // Weld bit-identical positions (STL and some OBJ exporters repeat them per face).
  std::unordered_map<PositionKey, std::uint32_t, PositionKeyHash> firstIndex;
  firstIndex.reserve(inputVertices);
  std::vector<std::uint32_t> remap(inputVertices);
  std::vector<Vec3f> positions;
  positions.reserve(inputVertices);
  for (std::size_t v = 0; v < inputVertices; ++v) {
    auto [it, inserted] = firstIndex.try_emplace(keyOf(mesh.positions[v]),
                                                 static_cast<std::uint32_t>(positions.size()));
    if (inserted)
      positions.push_back(mesh.positions[v]);
    else
      ++report.weldedVertices;
    remap[v] = it->second;
  }

  Vec3f lo{std::numeric_limits<float>::max(), std::numeric_limits<float>::max(),
           std::numeric_limits<float>::max()};
  Vec3f hi = -lo;
  for (const Vec3f& p : positions)
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], p[a]);
      hi[a] = std::max(hi[a], p[a]);
    }
  const double diagonal = positions.empty() ? 0.0 : length(hi - lo);
  const double minArea = 1e-14 * diagonal * diagonal;

  std::vector<Triangle> triangles;
  triangles.reserve(mesh.triangles.size());
  std::vector<std::array<std::uint32_t, 3>> sortedCorners;
  for (const Triangle& input : mesh.triangles) {
    const Triangle t{remap[input[0]], remap[input[1]], remap[input[2]]};
    const Vec3f& a = positions[t[0]];
    const double area = 0.5 * length(cross(positions[t[1]] - a, positions[t[2]] - a));
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || !(area > minArea)) {
      ++report.degenerateFaces;
      continue;
    }
    triangles.push_back(t);
  }
  {
    // Duplicate faces (same corners in any order) would give a particle two identical faces.
    std::vector<std::pair<Triangle, std::uint32_t>> keyed;
    keyed.reserve(triangles.size());
    for (std::uint32_t f = 0; f < triangles.size(); ++f) {
      Triangle key = triangles[f];
      std::sort(key.begin(), key.end());
      keyed.push_back({key, f});
    }
    std::sort(keyed.begin(), keyed.end());
    std::vector<bool> keep(triangles.size(), true);
    for (std::size_t i = 1; i < keyed.size(); ++i)
      if (keyed[i].first == keyed[i - 1].first) {
        keep[keyed[i].second] = false;
        ++report.duplicateFaces;
      }
    std::size_t out = 0;
    for (std::size_t f = 0; f < triangles.size(); ++f)
      if (keep[f]) triangles[out++] = triangles[f];
    triangles.resize(out);
  }
  if (triangles.empty())
    throw InputError("the mesh has no usable triangle (" + std::to_string(mesh.triangles.size()) +
                         " faces read, all degenerate or none)",
                     {}, "check that the file holds a surface mesh");

  Adjacency adjacency = buildAdjacency(triangles);
  std::tie(report.flippedFaces, report.components) = orientFaces(positions, triangles, adjacency);
  if (report.flippedFaces > 0) adjacency = buildAdjacency(triangles);
  report.nonManifoldEdges = adjacency.nonManifoldEdges;
  report.boundaryEdges = adjacency.boundaryEdges;

  SurfaceMesh surface;
  surface.faceNormals_.resize(triangles.size());
  surface.faceAreas_.resize(triangles.size());
  surface.vertexNormals_.assign(positions.size(), Vec3f{});
  std::vector<bool> used(positions.size(), false);
  double totalArea = 0, edgeSum = 0;
  for (std::size_t f = 0; f < triangles.size(); ++f) {
    const Triangle& t = triangles[f];
    const Vec3f n = cross(positions[t[1]] - positions[t[0]], positions[t[2]] - positions[t[0]]);
    surface.faceAreas_[f] = 0.5f * length(n);
    surface.faceNormals_[f] = normalize(n);
    totalArea += surface.faceAreas_[f];
    for (int c = 0; c < 3; ++c) {
      used[t[c]] = true;
      const Vec3f toNext = positions[t[(c + 1) % 3]] - positions[t[c]];
      const Vec3f toPrevious = positions[t[(c + 2) % 3]] - positions[t[c]];
      edgeSum += length(toNext);
      const float cosine = dot(normalize(toNext), normalize(toPrevious));
      const float angle = std::acos(std::clamp(cosine, -1.0f, 1.0f));
      surface.vertexNormals_[t[c]] = surface.vertexNormals_[t[c]] + surface.faceNormals_[f] * angle;
    }
  }
  // The bounds of the surface itself: a stray vertex no face uses must not change the
  // particles' speed or the camera's framing.
  lo = Vec3f{std::numeric_limits<float>::max(), std::numeric_limits<float>::max(),
             std::numeric_limits<float>::max()};
  hi = -lo;
  for (std::size_t v = 0; v < positions.size(); ++v) {
    surface.vertexNormals_[v] = normalize(surface.vertexNormals_[v]);
    if (!used[v]) {
      ++report.unusedVertices;
      continue;
    }
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], positions[v][a]);
      hi[a] = std::max(hi[a], positions[v][a]);
    }
  }
  surface.totalArea_ = static_cast<float>(totalArea);
  surface.meanEdgeLength_ = static_cast<float>(edgeSum / (3.0 * triangles.size()));
  surface.boundsMin_ = lo;
  surface.boundsMax_ = hi;
  surface.positions_ = std::move(positions);
  surface.triangles_ = std::move(triangles);
  surface.neighbors_ = std::move(adjacency.neighbors);
  surface.neighborEdges_ = std::move(adjacency.neighborEdges);
  if (reportOut) *reportOut = report;
  return surface;
}

}  // namespace kinvis
