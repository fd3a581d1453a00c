#include "runtime/surface/surface_walk.h"

#include <algorithm>
#include <cmath>

#include "base/check.h"
#include "base/target_clones.h"

namespace kinvis {
namespace {

// A crossing lands this far inside the new face so that rounding cannot put it back outside.
constexpr float kInset = 1e-6f;

// Where barycentrics b of a face end after a move d in its plane, if the face went on past
// its edges (g0, g1, g2: the face's three barycentric gradients).
Vec3f barycentricAfter(Vec3f g0, Vec3f g1, Vec3f g2, Vec3f b, Vec3f d) {
  return b + Vec3f{dot(g0, d), dot(g1, d), dot(g2, d)};
}

// Negative weights to zero, then weights summing to one (the centroid when none is left).
// Written with a select per component: GCC's vectoriser takes a select of whole Vec3f values
// for control flow, and walkWithinFaces must vectorise.
void renormalize(Vec3f& b) {
  const float x = std::max(b.x, 0.0f), y = std::max(b.y, 0.0f), z = std::max(b.z, 0.0f);
  const float sum = x + y + z;
  const bool positive = sum > 0;
  const float divisor = positive ? sum : 1.0f, third = 1.0f / 3;
  b.x = positive ? x / divisor : third;
  b.y = positive ? y / divisor : third;
  b.z = positive ? z / divisor : third;
}

// walkEach's branch-free part: the moves that end in their own face, exactly as walk() does
// them; the others are marked pending and left unchanged. The face data come gathered per
// point, so that the loop vectorises.
KINVIS_CLONE_FOR_AVX512 void walkWithinFaces(
    std::size_t count, const Vec3f* __restrict normals, const Vec3f* __restrict gradient0,
    const Vec3f* __restrict gradient1, const Vec3f* __restrict gradient2,
    Vec3f* __restrict barycentric, const Vec3f* __restrict displacement, Vec3f* __restrict carried,
    std::uint8_t* __restrict pending) {
  for (std::size_t i = 0; i < count; ++i) {
    const Vec3f n = loadComponents(normals[i]);
    const Vec3f moved = loadComponents(displacement[i]);
    const Vec3f d = moved - n * dot(n, moved);
    const Vec3f b = loadComponents(barycentric[i]);
    const Vec3f end = barycentricAfter(loadComponents(gradient0[i]), loadComponents(gradient1[i]),
                                       loadComponents(gradient2[i]), b, d);
    // dot(d, d) > 0 exactly when length(d) > 0.
    const bool stays = (dot(d, d) > 0) & (end.x >= 0) & (end.y >= 0) & (end.z >= 0);
    Vec3f r = end;
    renormalize(r);
    barycentric[i].x = stays ? r.x : b.x;
    barycentric[i].y = stays ? r.y : b.y;
    barycentric[i].z = stays ? r.z : b.z;
    const Vec3f v = loadComponents(carried[i]);
    const Vec3f inPlane = v - n * dot(n, v);
    carried[i].x = stays ? inPlane.x : v.x;
    carried[i].y = stays ? inPlane.y : v.y;
    carried[i].z = stays ? inPlane.z : v.z;
    pending[i] = static_cast<std::uint8_t>(!stays);
  }
}

}  // namespace

void SurfaceWalker::walkEach(std::span<std::uint32_t> face, std::span<Vec3f> barycentric,
                             std::span<const Vec3f> displacement, std::span<Vec3f> carried,
                             BatchScratch& scratch) const {
  const std::size_t count = face.size();
  KINVIS_CHECK(barycentric.size() == count && displacement.size() == count &&
               carried.size() == count);
  for (auto* v : {&scratch.normal, &scratch.gradient0, &scratch.gradient1, &scratch.gradient2})
    v->resize(count);
  scratch.pending.resize(count);
  const auto faceNormals = mesh_->faceNormals();
  for (std::size_t i = 0; i < count; ++i) {
    const std::uint32_t f = face[i];
    storeComponents(scratch.normal[i], loadComponents(faceNormals[f]));
    storeComponents(scratch.gradient0[i], loadComponents(gradients_[3 * f]));
    storeComponents(scratch.gradient1[i], loadComponents(gradients_[3 * f + 1]));
    storeComponents(scratch.gradient2[i], loadComponents(gradients_[3 * f + 2]));
  }
  walkWithinFaces(count, scratch.normal.data(), scratch.gradient0.data(), scratch.gradient1.data(),
                  scratch.gradient2.data(), barycentric.data(), displacement.data(), carried.data(),
                  scratch.pending.data());
  for (std::size_t i = 0; i < count; ++i) {
    if (!scratch.pending[i]) continue;
    SurfacePoint point{face[i], barycentric[i]};
    walk(point, displacement[i], carried.subspan(i, 1));
    face[i] = point.face;
    barycentric[i] = point.barycentric;
  }
}

bool validBarycentric(Vec3f b, float tolerance) {
  for (int i = 0; i < 3; ++i)
    if (!(b[i] >= -tolerance && b[i] <= 1 + tolerance)) return false;
  return std::abs(b.x + b.y + b.z - 1) <= tolerance;
}

SurfaceWalker::SurfaceWalker(const SurfaceMesh& mesh) : mesh_(&mesh) {
  gradients_.resize(mesh.faceCount() * 3);
  for (std::uint32_t f = 0; f < mesh.faceCount(); ++f) {
    const Vec3f n = mesh.faceNormals()[f];
    const float twiceArea = 2 * mesh.faceAreas()[f];
    for (int i = 0; i < 3; ++i) {
      // grad b_i = (n x e_i) / (2A), e_i the edge opposite corner i, oriented counter-clockwise.
      const Vec3f edge = mesh.corner(f, (i + 2) % 3) - mesh.corner(f, (i + 1) % 3);
      gradients_[3 * f + i] = cross(n, edge) / twiceArea;
    }
  }
}

float SurfaceWalker::walk(SurfacePoint& point, Vec3f displacement, std::span<Vec3f> carried) const {
  const SurfaceMesh& mesh = *mesh_;
  Vec3f d = projectToFace(point.face, displacement);
  float remaining = length(d);
  const float total = remaining;
  if (!(remaining > 0)) return 0;
  for (Vec3f& v : carried) v = projectToFace(point.face, v);
  {
    // Most moves end in the face they start in (a step is a fraction of a face): that case
    // is decided without branching on the three barycentric rates, whose signs a branch
    // predictor cannot guess. The end point is the one the loop below would reach, up to
    // rounding (which can also move a point that ends on an edge to one side or the other).
    const Vec3f* g = &gradients_[3 * point.face];
    const Vec3f end = barycentricAfter(g[0], g[1], g[2], point.barycentric, d);
    if ((end.x >= 0) & (end.y >= 0) & (end.z >= 0)) {
      point.barycentric = end;
      renormalize(point.barycentric);
      return total;
    }
  }
  Vec3f direction = d / remaining;

  for (int crossing = 0; crossing <= kMaxCrossings; ++crossing) {
    const std::uint32_t f = point.face;
    const Vec3f* g = &gradients_[3 * f];
    const Vec3f rate{dot(g[0], direction), dot(g[1], direction), dot(g[2], direction)};
    // Distance along `direction` until each decreasing barycentric reaches zero; the first
    // to reach it is the exit. With rate < 0, -b/rate < D is -b > D·rate: one division only,
    // for the corner chosen.
    float exitDistance = remaining;
    int exitCorner = -1;
    for (int i = 0; i < 3; ++i) {
      if (rate[i] < 0 && -point.barycentric[i] > exitDistance * rate[i]) {
        exitDistance = std::max(-point.barycentric[i] / rate[i], 0.0f);
        exitCorner = i;
      }
    }
    point.barycentric = point.barycentric + rate * exitDistance;
    remaining -= exitDistance;
    if (exitCorner < 0) {
      renormalize(point.barycentric);
      return total;
    }
    // The path leaves through the edge opposite exitCorner: edge index (exitCorner + 1) % 3,
    // from corner e to corner (e + 1) % 3.
    const int e = (exitCorner + 1) % 3;
    point.barycentric[exitCorner] = 0;
    renormalize(point.barycentric);
    const auto& corners = mesh.triangles()[f];
    const std::uint32_t a = corners[e], b = corners[(e + 1) % 3];
    const Vec3f edgeDirection = normalize(mesh.positions()[b] - mesh.positions()[a]);
    const Vec3f n = mesh.faceNormals()[f];
    // In-plane normal of the edge pointing out of f.
    const Vec3f outOfF = cross(edgeDirection, n);
    const std::int32_t next = mesh.neighbor(f, e);
    if (next == kNoFace) {
      // Open boundary: mirror the direction (and carried vectors) about the edge.
      auto reflect = [&](Vec3f v) { return v - outOfF * (2 * dot(v, outOfF)); };
      direction = reflect(direction);
      for (Vec3f& v : carried) v = reflect(v);
      point.barycentric[exitCorner] = kInset;
      renormalize(point.barycentric);
      continue;
    }
    const auto nextFace = static_cast<std::uint32_t>(next);
    const Vec3f nextNormal = mesh.faceNormals()[nextFace];
    // The same edge seen from the neighbour, pointing into it: unfolding keeps the component
    // along the edge and turns the out-of-f component into the into-next component.
    Vec3f intoNext = cross(nextNormal, edgeDirection);
    const Vec3f nextCentroid =
        (mesh.corner(nextFace, 0) + mesh.corner(nextFace, 1) + mesh.corner(nextFace, 2)) / 3.0f;
    if (dot(intoNext, nextCentroid - mesh.positions()[a]) < 0) intoNext = -intoNext;
    auto unfold = [&](Vec3f v) {
      const float along = dot(v, edgeDirection);
      const float across = dot(v, outOfF);
      return edgeDirection * along + intoNext * across;
    };
    direction = normalize(unfold(direction));
    for (Vec3f& v : carried) v = unfold(v);

    // Position on the shared edge, as barycentrics of the neighbour.
    const float s = point.barycentric[(e + 1) % 3];  // weight of corner b on the edge
    const auto& nextCorners = mesh.triangles()[nextFace];
    Vec3f nb{0, 0, 0};
    int third = -1;
    for (int c = 0; c < 3; ++c) {
      if (nextCorners[c] == a)
        nb[c] = 1 - s;
      else if (nextCorners[c] == b)
        nb[c] = s;
      else
        third = c;
    }
    KINVIS_DCHECK(third >= 0);
    nb[third] = kInset;
    renormalize(nb);
    point.face = nextFace;
    point.barycentric = nb;
    if (!(remaining > 0)) return total;
  }
  renormalize(point.barycentric);
  return total - remaining;
}

}  // namespace kinvis
