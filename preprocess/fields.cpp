#include "preprocess/fields.h"

#include <algorithm>
#include <cmath>

#include <nlohmann/json.hpp>

#include "base/check.h"

namespace kinvis {

std::string FieldParams::toJson() const {
  return nlohmann::json{{"smooth", smooth ? "binomial [1 2 1]/4 per axis" : "none"},
                        {"derivatives", "central differences"},
                        {"gradient_epsilon", gradientEpsilon},
                        {"umbilic_tolerance", umbilicTolerance},
                        {"flat_tolerance", flatTolerance}}
      .dump();
}

void smoothRegion(const ScalarRegion& raw, std::span<float> smoothed) {
  const Index3 d = raw.dims;
  KINVIS_CHECK_EQ(smoothed.size(), raw.values.size());
  std::vector<float> scratch(raw.values.begin(), raw.values.end());
  std::vector<float> line;
  // Separable passes: x, then y, then z; each reads `scratch` and writes back into it.
  for (int axis = 0; axis < 3; ++axis) {
    const std::int64_t n = d[axis];
    const std::int64_t stride = axis == 0 ? 1 : (axis == 1 ? d.x : d.x * d.y);
    line.resize(static_cast<std::size_t>(n));
    const std::int64_t lines = d.volume() / n;
    for (std::int64_t l = 0; l < lines; ++l) {
      std::int64_t base;
      if (axis == 0) {
        base = l * d.x;
      } else if (axis == 1) {
        base = (l / d.x) * d.x * d.y + l % d.x;
      } else {
        base = l;
      }
      for (std::int64_t i = 0; i < n; ++i) line[static_cast<std::size_t>(i)] = scratch[static_cast<std::size_t>(base + i * stride)];
      for (std::int64_t i = 0; i < n; ++i) {
        const float left = line[static_cast<std::size_t>(std::max<std::int64_t>(i - 1, 0))];
        const float right = line[static_cast<std::size_t>(std::min<std::int64_t>(i + 1, n - 1))];
        scratch[static_cast<std::size_t>(base + i * stride)] =
            0.25f * left + 0.5f * line[static_cast<std::size_t>(i)] + 0.25f * right;
      }
    }
  }
  std::copy(scratch.begin(), scratch.end(), smoothed.begin());
}

CurvatureSample isosurfaceCurvature(Vec3d g, const double h[6], double lengthScale,
                                    double gradientThreshold, const FieldParams& params) {
  // h = {xx, yy, zz, xy, xz, yz}
  CurvatureSample result;
  const double magnitude = length(g);
  if (!(magnitude > gradientThreshold)) return result;
  const Vec3d n = g * (-1.0 / magnitude);
  // A tangent basis (u, v): u is perpendicular to n and to the axis least aligned with it.
  const Vec3d a = std::abs(n.x) <= std::abs(n.y) && std::abs(n.x) <= std::abs(n.z)
                      ? Vec3d{1, 0, 0}
                      : (std::abs(n.y) <= std::abs(n.z) ? Vec3d{0, 1, 0} : Vec3d{0, 0, 1});
  const Vec3d u = normalize(cross(n, a));
  const Vec3d v = cross(n, u);
  auto hessianTimes = [&](Vec3d w) {
    return Vec3d{h[0] * w.x + h[3] * w.y + h[4] * w.z, h[3] * w.x + h[1] * w.y + h[5] * w.z,
                 h[4] * w.x + h[5] * w.y + h[2] * w.z};
  };
  const Vec3d hu = hessianTimes(u), hv = hessianTimes(v);
  const double scale = -1.0 / magnitude;
  const double g11 = scale * dot(u, hu), g12 = scale * dot(u, hv), g22 = scale * dot(v, hv);
  const double mean = 0.5 * (g11 + g22);
  const double half = std::sqrt(0.25 * (g11 - g22) * (g11 - g22) + g12 * g12);
  const double plus = mean + half, minus = mean - half;
  // "First" is the larger magnitude, everywhere in kinvis.
  const bool plusFirst = std::abs(plus) >= std::abs(minus);
  const double k1 = plusFirst ? plus : minus, k2 = plusFirst ? minus : plus;
  result.k1 = static_cast<float>(k1);
  result.k2 = static_cast<float>(k2);
  const double spread = std::abs(k1 - k2);
  if (spread <= params.umbilicTolerance * (std::abs(k1) + std::abs(k2)) ||
      std::abs(k1) * lengthScale < params.flatTolerance)
    return result;
  // Eigenvector of [[g11, g12], [g12, g22]] for k1: the better conditioned of two forms.
  double ex = g12, ey = k1 - g11;
  const double fx = k1 - g22, fy = g12;
  if (fx * fx + fy * fy > ex * ex + ey * ey) ex = fx, ey = fy;
  const Vec3d direction = normalize(u * ex + v * ey);
  result.direction1 = Vec3f{static_cast<float>(direction.x), static_cast<float>(direction.y),
                            static_cast<float>(direction.z)};
  return result;
}

namespace {
// Indices and divisor of a first difference along one axis: central inside, one-sided at
// the level's border.
struct Difference {
  std::int64_t low, high;
  double inverseDenominator;
};
Difference firstDifference(std::int64_t v, std::int64_t n, double spacing) {
  if (n < 2) return {v, v, 0.0};
  if (v == 0) return {0, 1, 1.0 / spacing};
  if (v == n - 1) return {n - 2, n - 1, 1.0 / spacing};
  return {v - 1, v + 1, 0.5 / spacing};
}
// Centre of a second difference: the voxel itself, moved one voxel inwards at the border.
std::int64_t secondDifferenceCentre(std::int64_t v, std::int64_t n) {
  return n < 3 ? -1 : std::clamp<std::int64_t>(v, 1, n - 2);
}
}  // namespace

void computeBrickFields(const ScalarRegion& raw, const ScalarRegion& smoothed, Index3 brick,
                        const store::LevelGeometry& level, int brickSize,
                        const TransferFunction& transfer, double valueRange,
                        const FieldParams& params, store::BrickFields& out) {
  const std::int64_t b = brickSize, stride = brickSize - 1;
  const std::size_t count = static_cast<std::size_t>(b * b * b);
  out.scalar.resize(count);
  out.gradient.resize(count);
  out.k1.resize(count);
  out.k2.resize(count);
  out.direction.resize(count);
  out.opacity.resize(count);
  const Index3 n = level.dims;
  const Vec3d h = level.spacing;
  const double lengthScale = level.curvatureLength;
  const double gradientThreshold =
      params.gradientEpsilon * std::max(valueRange, 1e-30) / lengthScale;
  std::size_t sample = 0;
  for (std::int64_t k = 0; k < b; ++k) {
    const std::int64_t z = std::min(brick.z * stride + k, n.z - 1);
    const Difference dz = firstDifference(z, n.z, h.z);
    const std::int64_t cz = secondDifferenceCentre(z, n.z);
    for (std::int64_t j = 0; j < b; ++j) {
      const std::int64_t y = std::min(brick.y * stride + j, n.y - 1);
      const Difference dy = firstDifference(y, n.y, h.y);
      const std::int64_t cy = secondDifferenceCentre(y, n.y);
      for (std::int64_t i = 0; i < b; ++i, ++sample) {
        const std::int64_t x = std::min(brick.x * stride + i, n.x - 1);
        const Difference dx = firstDifference(x, n.x, h.x);
        const std::int64_t cx = secondDifferenceCentre(x, n.x);
        const ScalarRegion& s = smoothed;
        const Vec3d g{(s.at(dx.high, y, z) - s.at(dx.low, y, z)) * dx.inverseDenominator,
                      (s.at(x, dy.high, z) - s.at(x, dy.low, z)) * dy.inverseDenominator,
                      (s.at(x, y, dz.high) - s.at(x, y, dz.low)) * dz.inverseDenominator};
        double hessian[6] = {0, 0, 0, 0, 0, 0};
        if (cx >= 0)
          hessian[0] = (double(s.at(cx + 1, y, z)) - 2.0 * s.at(cx, y, z) + s.at(cx - 1, y, z)) /
                       (h.x * h.x);
        if (cy >= 0)
          hessian[1] = (double(s.at(x, cy + 1, z)) - 2.0 * s.at(x, cy, z) + s.at(x, cy - 1, z)) /
                       (h.y * h.y);
        if (cz >= 0)
          hessian[2] = (double(s.at(x, y, cz + 1)) - 2.0 * s.at(x, y, cz) + s.at(x, y, cz - 1)) /
                       (h.z * h.z);
        hessian[3] = (double(s.at(dx.high, dy.high, z)) - s.at(dx.high, dy.low, z) -
                      s.at(dx.low, dy.high, z) + s.at(dx.low, dy.low, z)) *
                     dx.inverseDenominator * dy.inverseDenominator;
        hessian[4] = (double(s.at(dx.high, y, dz.high)) - s.at(dx.high, y, dz.low) -
                      s.at(dx.low, y, dz.high) + s.at(dx.low, y, dz.low)) *
                     dx.inverseDenominator * dz.inverseDenominator;
        hessian[5] = (double(s.at(x, dy.high, dz.high)) - s.at(x, dy.high, dz.low) -
                      s.at(x, dy.low, dz.high) + s.at(x, dy.low, dz.low)) *
                     dy.inverseDenominator * dz.inverseDenominator;
        const CurvatureSample curvature =
            isosurfaceCurvature(g, hessian, lengthScale, gradientThreshold, params);
        const float value = raw.at(x, y, z);
        out.scalar[sample] = value;
        out.gradient[sample] = Vec3f{static_cast<float>(g.x), static_cast<float>(g.y),
                                     static_cast<float>(g.z)};
        out.k1[sample] = curvature.k1;
        out.k2[sample] = curvature.k2;
        out.direction[sample] = curvature.direction1;
        out.opacity[sample] = static_cast<float>(transfer.opacityAt(value));
      }
    }
  }
}

}  // namespace kinvis
