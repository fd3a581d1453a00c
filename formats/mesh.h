// A triangle mesh as read from a file or generated in code: positions and corner indices,
// nothing derived. runtime/surface_mesh.h turns it into the adjacency particles walk on.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "base/vec.h"

namespace kinvis {

struct TriangleMesh {
  std::vector<Vec3f> positions;
  // Corner indices into positions, counter-clockwise seen from outside where the file says so.
  std::vector<std::array<std::uint32_t, 3>> triangles;
};

}  // namespace kinvis
