#include "runtime/surface/mesh_curvature.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <utility>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "base/check.h"
#include "base/interrupt.h"

namespace kinvis {
namespace {

Vec3d toDouble(Vec3f p) {
  return {p.x, p.y, p.z};
}
Vec3f toFloat(Vec3d p) {
  return {static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z)};
}

// An orthonormal right-handed tangent frame: u × v = n.
struct Frame {
  Vec3d u, v, n;
};

// A symmetric 2×2 tensor in some frame's (u, v) basis: [[uu, uv], [uv, vv]].
struct Tensor {
  double uu = 0, uv = 0, vv = 0;
  Tensor& operator+=(const Tensor& t) {
    uu += t.uu;
    uv += t.uv;
    vv += t.vv;
    return *this;
  }
  Tensor operator*(double s) const { return {uu * s, uv * s, vv * s}; }
};

// The vertex tangent frame: u = normalise(n × a) with a the coordinate axis least aligned with
// n (ties: x before y before z), as the volume store does (formats/STORE.md), so the frame
// depends only on the normal.
Frame tangentFrame(Vec3d n) {
  if (!(dot(n, n) > 0)) return {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  const double ax = std::abs(n.x), ay = std::abs(n.y), az = std::abs(n.z);
  const Vec3d axis =
      ax <= ay && ax <= az ? Vec3d{1, 0, 0} : (ay <= az ? Vec3d{0, 1, 0} : Vec3d{0, 0, 1});
  const Vec3d u = normalize(cross(n, axis));
  return {u, cross(n, u), n};
}

// Rusinkiewicz 2004 (trimesh2's rotate_coord_sys): the tangents (u, v) of a frame with normal
// oldNormal, turned by the smallest rotation that takes oldNormal onto newNormal, so that they
// lie in the other frame's plane and a tensor can be read off in them.
std::pair<Vec3d, Vec3d> rotateIntoPlane(Vec3d u, Vec3d v, Vec3d oldNormal, Vec3d newNormal) {
  const double ndot = dot(oldNormal, newNormal);
  if (ndot <= -1) return {-u, -v};
  const Vec3d perpendicular = newNormal - oldNormal * ndot;
  const Vec3d bisector = (oldNormal + newNormal) * (1 / (1 + ndot));
  return {u - bisector * dot(u, perpendicular), v - bisector * dot(v, perpendicular)};
}

// The tensor t given in frame `from`, expressed in frame `to` (Rusinkiewicz 2004, trimesh2's
// proj_curv): rotate to's tangents into from's plane, then II(a, b) = aᵀ t b.
Tensor reproject(const Tensor& t, const Frame& from, const Frame& to) {
  const auto [ru, rv] = rotateIntoPlane(to.u, to.v, to.n, from.n);
  const double u1 = dot(ru, from.u), v1 = dot(ru, from.v);
  const double u2 = dot(rv, from.u), v2 = dot(rv, from.v);
  return {t.uu * u1 * u1 + t.uv * 2 * u1 * v1 + t.vv * v1 * v1,
          t.uu * u1 * u2 + t.uv * (u1 * v2 + u2 * v1) + t.vv * v1 * v2,
          t.uu * u2 * u2 + t.uv * 2 * u2 * v2 + t.vv * v2 * v2};
}

// What each face contributes: its second fundamental form in the frame (u, n × u) with n the
// face normal, and the mixed Voronoi area of each corner (the corner's weight).
struct FaceTensors {
  std::vector<Vec3f> u;
  std::vector<std::array<float, 3>> tensor;  // uu, uv, vv
  std::vector<std::array<float, 3>> cornerArea;
};

// Meyer et al. 2003, A_mixed: the corner's share of the Voronoi region about each vertex,
// or for an obtuse triangle, half its area to the obtuse corner and a quarter to the others.
std::array<double, 3> mixedCornerAreas(const std::array<Vec3d, 3>& p, double area) {
  std::array<double, 3> cosines{};  // unnormalised: dot of the two edges leaving each corner
  for (int c = 0; c < 3; ++c) cosines[c] = dot(p[(c + 1) % 3] - p[c], p[(c + 2) % 3] - p[c]);
  for (int c = 0; c < 3; ++c)
    if (cosines[c] < 0) {
      std::array<double, 3> shares{area / 4, area / 4, area / 4};
      shares[c] = area / 2;
      return shares;
    }
  // cot of the angle at corner c = cos/sin = cosines[c] / (2·area).
  std::array<double, 3> shares{};
  for (int c = 0; c < 3; ++c) {
    const int next = (c + 1) % 3, previous = (c + 2) % 3;
    const Vec3d toNext = p[next] - p[c], toPrevious = p[previous] - p[c];
    shares[c] =
        (dot(toPrevious, toPrevious) * cosines[next] + dot(toNext, toNext) * cosines[previous]) /
        (8 * 2 * area);
  }
  return shares;
}

// Rusinkiewicz 2004, per-face curvature: for each edge e (opposite corner c) with normal difference
// Δn between its ends, [e·u, e·v] II = [Δn·u, Δn·v]: two equations per edge, three unknowns (II_uu,
// II_uv, II_vv), solved by least squares. With A = Σ(e·u)², B = Σ(e·u)(e·v), C = Σ(e·v)² the normal
// matrix is [[A, B, 0], [B, A + C, B], [0, B, C]], of determinant (A + C)(AC − B²) > 0 for any
// non-degenerate triangle.
Tensor faceSecondFundamentalForm(const std::array<Vec3d, 3>& p, const std::array<Vec3d, 3>& normal,
                                 Vec3d u, Vec3d v) {
  double a = 0, b = 0, c = 0, r0 = 0, r1 = 0, r2 = 0;
  for (int corner = 0; corner < 3; ++corner) {
    const int from = (corner + 1) % 3, to = (corner + 2) % 3;
    const Vec3d edge = p[to] - p[from];
    const Vec3d dn = normal[to] - normal[from];
    const double eu = dot(edge, u), ev = dot(edge, v);
    const double nu = dot(dn, u), nv = dot(dn, v);
    a += eu * eu;
    b += eu * ev;
    c += ev * ev;
    r0 += eu * nu;
    r1 += ev * nu + eu * nv;
    r2 += ev * nv;
  }
  // Cramer's rule on [[a, b, 0], [b, a + c, b], [0, b, c]] x = r.
  const double m11 = a + c;
  const double det = m11 * (a * c - b * b);
  if (!(std::abs(det) > 0)) return {};
  const double x0 = (r0 * (m11 * c - b * b) - b * (r1 * c - b * r2)) / det;
  const double x1 = (a * (r1 * c - b * r2) - r0 * (b * c)) / det;
  const double x2 = (a * (m11 * r2 - b * r1) - b * (b * r2) + r0 * (b * b)) / det;
  return {x0, x1, x2};
}

template <typename Body>
void forEachRange(std::size_t count, bool threaded, const Body& body) {
  if (threaded) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count, 1024),
                      [&](const tbb::blocked_range<std::size_t>& r) { body(r.begin(), r.end()); });
  } else {
    body(std::size_t{0}, count);
  }
}

FaceTensors computeFaceTensors(const SurfaceMesh& mesh, bool threaded) {
  const auto positions = mesh.positions();
  const auto triangles = mesh.triangles();
  const auto vertexNormals = mesh.vertexNormals();
  const auto faceNormals = mesh.faceNormals();
  FaceTensors faces;
  faces.u.resize(mesh.faceCount());
  faces.tensor.resize(mesh.faceCount());
  faces.cornerArea.resize(mesh.faceCount());
  forEachRange(mesh.faceCount(), threaded, [&](std::size_t begin, std::size_t end) {
    for (std::size_t f = begin; f < end; ++f) {
      const auto& t = triangles[f];
      const std::array<Vec3d, 3> p{toDouble(positions[t[0]]), toDouble(positions[t[1]]),
                                   toDouble(positions[t[2]])};
      const std::array<Vec3d, 3> n{toDouble(vertexNormals[t[0]]), toDouble(vertexNormals[t[1]]),
                                   toDouble(vertexNormals[t[2]])};
      const Vec3d faceNormal = toDouble(faceNormals[f]);
      Vec3d u = p[1] - p[0];
      u = normalize(u - faceNormal * dot(u, faceNormal));
      const Vec3d v = cross(faceNormal, u);
      const Tensor ii = faceSecondFundamentalForm(p, n, u, v);
      const double area = 0.5 * length(cross(p[1] - p[0], p[2] - p[0]));
      const auto shares = mixedCornerAreas(p, area);
      faces.u[f] = toFloat(u);
      faces.tensor[f] = {static_cast<float>(ii.uu), static_cast<float>(ii.uv),
                         static_cast<float>(ii.vv)};
      faces.cornerArea[f] = {static_cast<float>(shares[0]), static_cast<float>(shares[1]),
                             static_cast<float>(shares[2])};
    }
  });
  return faces;
}

// For each vertex, the (face, corner) pairs at it, packed as 3·face + corner: offsets[v] ..
// offsets[v + 1] index `corners`.
struct VertexCorners {
  std::vector<std::uint32_t> offsets;
  std::vector<std::uint32_t> corners;
};

VertexCorners vertexCorners(const SurfaceMesh& mesh) {
  KINVIS_CHECK_LE(mesh.faceCount(), std::size_t{std::numeric_limits<std::uint32_t>::max() / 3});
  const auto triangles = mesh.triangles();
  VertexCorners result;
  result.offsets.assign(mesh.vertexCount() + 1, 0);
  for (const auto& t : triangles)
    for (std::uint32_t v : t) ++result.offsets[v + 1];
  for (std::size_t v = 0; v < mesh.vertexCount(); ++v) result.offsets[v + 1] += result.offsets[v];
  result.corners.resize(3 * triangles.size());
  std::vector<std::uint32_t> fill(result.offsets.begin(), result.offsets.end() - 1);
  for (std::uint32_t f = 0; f < triangles.size(); ++f)
    for (std::uint32_t c = 0; c < 3; ++c) result.corners[fill[triangles[f][c]]++] = 3 * f + c;
  return result;
}

Frame faceFrame(const FaceTensors& faces, const SurfaceMesh& mesh, std::uint32_t f) {
  const Vec3d n = toDouble(mesh.faceNormals()[f]);
  const Vec3d u = toDouble(faces.u[f]);
  return {u, cross(n, u), n};
}

Tensor toTensor(const std::array<float, 3>& t) {
  return {t[0], t[1], t[2]};
}

}  // namespace

VertexCurvature vertexPrincipalCurvatures(const SurfaceMesh& mesh,
                                          const CurvatureOptions& options) {
  KINVIS_CHECK_LE(0, options.smoothingIterations);
  KINVIS_CHECK(options.flatTolerance >= 0);
  const std::size_t vertexCount = mesh.vertexCount();
  const auto vertexNormals = mesh.vertexNormals();
  const auto triangles = mesh.triangles();
  const FaceTensors faces = computeFaceTensors(mesh, options.threaded);
  const VertexCorners incidence = vertexCorners(mesh);
  if (options.interrupter) options.interrupter->throwIfInterrupted("curvature estimation");

  // Rusinkiewicz 2004: the area-weighted mean of the faces' tensors in the vertex frame.
  std::vector<std::array<float, 3>> tensors(vertexCount);
  std::vector<float> vertexArea(vertexCount, 0.0f);
  forEachRange(vertexCount, options.threaded, [&](std::size_t begin, std::size_t end) {
    for (std::size_t v = begin; v < end; ++v) {
      const Frame frame = tangentFrame(toDouble(vertexNormals[v]));
      Tensor sum;
      double weight = 0;
      for (std::uint32_t i = incidence.offsets[v]; i < incidence.offsets[v + 1]; ++i) {
        const std::uint32_t f = incidence.corners[i] / 3, c = incidence.corners[i] % 3;
        const double w = faces.cornerArea[f][c];
        sum += reproject(toTensor(faces.tensor[f]), faceFrame(faces, mesh, f), frame) * w;
        weight += w;
      }
      const Tensor mean = weight > 0 ? sum * (1 / weight) : Tensor{};
      tensors[v] = {static_cast<float>(mean.uu), static_cast<float>(mean.uv),
                    static_cast<float>(mean.vv)};
      vertexArea[v] = static_cast<float>(weight);
    }
  });
  if (options.interrupter) options.interrupter->throwIfInterrupted("curvature estimation");

  // Smoothing the tensor rather than the directions keeps it linear and sign-free: a direction
  // and its negative are the same tensor.
  std::vector<std::array<float, 3>> smoothed(vertexCount);
  for (int pass = 0; pass < options.smoothingIterations; ++pass) {
    forEachRange(vertexCount, options.threaded, [&](std::size_t begin, std::size_t end) {
      std::vector<std::uint32_t> ring;
      for (std::size_t v = begin; v < end; ++v) {
        ring.clear();
        for (std::uint32_t i = incidence.offsets[v]; i < incidence.offsets[v + 1]; ++i) {
          const std::uint32_t f = incidence.corners[i] / 3, c = incidence.corners[i] % 3;
          ring.push_back(triangles[f][(c + 1) % 3]);
          ring.push_back(triangles[f][(c + 2) % 3]);
        }
        std::sort(ring.begin(), ring.end());
        ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
        const Frame frame = tangentFrame(toDouble(vertexNormals[v]));
        Tensor sum;
        double weight = 0;
        for (std::uint32_t w : ring) {
          sum += reproject(toTensor(tensors[w]), tangentFrame(toDouble(vertexNormals[w])), frame) *
                 vertexArea[w];
          weight += vertexArea[w];
        }
        Tensor result = toTensor(tensors[v]);
        if (weight > 0) {
          result += sum * (1 / weight);
          result = result * 0.5;
        }
        smoothed[v] = {static_cast<float>(result.uu), static_cast<float>(result.uv),
                       static_cast<float>(result.vv)};
      }
    });
    tensors.swap(smoothed);
    if (options.interrupter) options.interrupter->throwIfInterrupted("curvature smoothing");
  }

  VertexCurvature out;
  out.k1.resize(vertexCount);
  out.k2.resize(vertexCount);
  out.direction1.resize(vertexCount);
  out.direction2.resize(vertexCount);
  out.anisotropy.resize(vertexCount);
  const double flat =
      mesh.meanEdgeLength() > 0 ? options.flatTolerance / mesh.meanEdgeLength() : 0.0;
  forEachRange(vertexCount, options.threaded, [&](std::size_t begin, std::size_t end) {
    for (std::size_t v = begin; v < end; ++v) {
      const Frame frame = tangentFrame(toDouble(vertexNormals[v]));
      const auto [a, b, c] = tensors[v];
      // Closed form for [[a, b], [b, c]]: mean ± sqrt(((a − c)/2)² + b²); the larger one's
      // eigenvector is at angle atan2(b, (a − c)/2)/2 from u.
      const double mean = 0.5 * (double{a} + c);
      const double halfDifference = 0.5 * (double{a} - c);
      const double radius = std::hypot(halfDifference, double{b});
      const double larger = mean + radius, smaller = mean - radius;
      const double angle = 0.5 * std::atan2(double{b}, halfDifference);
      const Vec3d largerDirection = frame.u * std::cos(angle) + frame.v * std::sin(angle);
      const bool largerFirst = std::abs(larger) >= std::abs(smaller);
      const double k1 = largerFirst ? larger : smaller;
      const double k2 = largerFirst ? smaller : larger;
      // The smaller eigenvalue's eigenvector is n × largerDirection.
      const Vec3d direction1 = largerFirst ? largerDirection : cross(frame.n, largerDirection);
      out.k1[v] = static_cast<float>(k1);
      out.k2[v] = static_cast<float>(k2);
      out.direction1[v] = toFloat(direction1);
      out.direction2[v] = toFloat(cross(frame.n, direction1));
      const double total = std::abs(k1) + std::abs(k2) + flat;
      out.anisotropy[v] = total > 0 ? static_cast<float>((std::abs(k1) - std::abs(k2)) / total) : 0;
    }
  });
  return out;
}

FaceCurvatureSample sampleCurvature(const SurfaceMesh& mesh, const VertexCurvature& curvature,
                                    std::uint32_t face, Vec3f barycentric) {
  KINVIS_DCHECK(face < mesh.faceCount());
  KINVIS_DCHECK(curvature.size() == mesh.vertexCount());
  const auto& t = mesh.triangles()[face];
  const Vec3f normal = mesh.faceNormals()[face];
  const Vec3f u = normalize(mesh.corner(face, 1) - mesh.corner(face, 0));
  const Vec3f v = cross(normal, u);
  FaceCurvatureSample sample;
  // A line field is blended in doubled-angle form: each corner's direction at angle α in the
  // face's (u, v) basis becomes (cos 2α, sin 2α), which d and −d share. Unlike flipping the
  // corners to agree with one of them, this does not depend on which corner is the reference
  // and stays continuous when the corners disagree by close to 90°.
  double cos2 = 0, sin2 = 0;
  int heaviest = 0;
  for (int c = 0; c < 3; ++c) {
    const float w = barycentric[c];
    if (w > barycentric[heaviest]) heaviest = c;
    sample.k1 += w * curvature.k1[t[c]];
    sample.k2 += w * curvature.k2[t[c]];
    sample.anisotropy += w * curvature.anisotropy[t[c]];
    const Vec3f d = curvature.direction1[t[c]];
    const double du = dot(d, u), dv = dot(d, v);
    const double squared = du * du + dv * dv;
    if (!(squared > 0)) continue;  // direction along the face normal: no say in the plane
    cos2 += w * (du * du - dv * dv) / squared;
    sin2 += w * (2 * du * dv) / squared;
  }
  float ca, sa;
  const double magnitude = std::sqrt(cos2 * cos2 + sin2 * sin2);
  if (magnitude > 1e-6) {
    // Half the doubled angle 2α = atan2(sin2, cos2) by the half-angle formulas, without trig
    // (this runs for every particle every step): α in (-90°, 90°], so cos α >= 0 and sin α
    // has the sign of sin 2α.
    const double c = cos2 / magnitude;
    ca = static_cast<float>(std::sqrt(std::max(0.0, 0.5 * (1 + c))));
    sa = static_cast<float>(std::copysign(std::sqrt(std::max(0.0, 0.5 * (1 - c))), sin2));
  } else {
    // The corners cancel out (e.g. two at 90° with equal weights): use the nearest corner's.
    // atan of the ratio, not atan2: d and −d give the same angle.
    const Vec3f d = curvature.direction1[t[heaviest]];
    const float du = dot(d, u), dv = dot(d, v);
    const double angle = du != 0 ? std::atan(static_cast<double>(dv) / du) : 0.5 * std::numbers::pi;
    ca = static_cast<float>(std::cos(angle));
    sa = static_cast<float>(std::sin(angle));
  }
  sample.direction1 = normalize(u * ca + v * sa);
  sample.direction2 = cross(normal, sample.direction1);
  return sample;
}

}  // namespace kinvis
