#include "preprocess/fields.h"

#include <algorithm>
#include <cmath>

#include <nlohmann/json.hpp>

#include "base/check.h"

namespace kinvis {

std::string FieldParams::toJson() const {
  return nlohmann::json{{"smooth", smooth ? "binomial [1 2 1]/4 per axis" : "none"},
                        {"derivatives", "fourth-order central differences"},
                        {"gradient_epsilon", gradientEpsilon},
                        {"umbilic_tolerance", umbilicTolerance},
                        {"flat_tolerance", flatTolerance}}
      .dump();
}

void smoothRegion(const ScalarRegion& raw, std::span<float> smoothed) {
  const Index3 d = raw.dims;
  KINVIS_CHECK_EQ(smoothed.size(), raw.values.size());
  std::copy(raw.values.begin(), raw.values.end(), smoothed.begin());
  std::span<float> scratch = smoothed;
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

// Applies a derivative operator along one axis of `in` (a region) into `out`.
// order 1: first derivative, order 2: second derivative; divided by spacing^order.
void differentiateAxis(const std::vector<float>& in, Index3 begin, Index3 dims, int axis,
                       std::int64_t levelDim, double spacing, int order, std::vector<float>& out) {
  out.resize(in.size());
  const std::int64_t n = dims[axis];
  const std::int64_t stride = axis == 0 ? 1 : (axis == 1 ? dims.x : dims.x * dims.y);
  const std::int64_t lines = dims.volume() / n;
  const std::int64_t first = begin[axis];
  const double inverse1 = 1.0 / spacing, inverse2 = 1.0 / (spacing * spacing);
  std::vector<double> line(static_cast<std::size_t>(n));
  for (std::int64_t l = 0; l < lines; ++l) {
    std::int64_t base;
    if (axis == 0) base = l * dims.x;
    else if (axis == 1) base = (l / dims.x) * dims.x * dims.y + l % dims.x;
    else base = l;
    for (std::int64_t i = 0; i < n; ++i) line[static_cast<std::size_t>(i)] = in[static_cast<std::size_t>(base + i * stride)];
    // Region-local access, clamped to the region (edge values are never used).
    auto at = [&](std::int64_t i) {
      return line[static_cast<std::size_t>(std::clamp<std::int64_t>(i, 0, n - 1))];
    };
    for (std::int64_t i = 0; i < n; ++i) {
      const std::int64_t v = first + i;  // level coordinate
      double value = 0;
      if (levelDim < 2) {
        value = 0;
      } else if (order == 1) {
        if (v >= 2 && v <= levelDim - 3)
          value = (-at(i + 2) + 8.0 * at(i + 1) - 8.0 * at(i - 1) + at(i - 2)) / 12.0 * inverse1;
        else if (v >= 1 && v <= levelDim - 2)
          value = 0.5 * (at(i + 1) - at(i - 1)) * inverse1;
        else if (v == 0)
          value = (at(i + 1) - at(i)) * inverse1;
        else
          value = (at(i) - at(i - 1)) * inverse1;
      } else {
        if (levelDim < 3) {
          value = 0;
        } else if (v >= 2 && v <= levelDim - 3) {
          value = (-at(i + 2) + 16.0 * at(i + 1) - 30.0 * at(i) + 16.0 * at(i - 1) - at(i - 2)) /
                  12.0 * inverse2;
        } else {
          // Second-order stencil, centred one voxel inwards at the border itself.
          const std::int64_t c = std::clamp<std::int64_t>(v, 1, levelDim - 2) - v + i;
          value = (at(c + 1) - 2.0 * at(c) + at(c - 1)) * inverse2;
        }
      }
      out[static_cast<std::size_t>(base + i * stride)] = static_cast<float>(value);
    }
  }
}

}  // namespace

void computeDerivatives(const ScalarRegion& smoothed, Index3 levelDims, Vec3d spacing,
                        DerivativeRegion& out) {
  out.begin = smoothed.begin;
  out.dims = smoothed.dims;
  const std::vector<float> source(smoothed.values.begin(), smoothed.values.end());
  auto& c = out.component;
  for (int axis = 0; axis < 3; ++axis) {
    differentiateAxis(source, out.begin, out.dims, axis, levelDims[axis], spacing[axis], 1, c[axis]);
    differentiateAxis(source, out.begin, out.dims, axis, levelDims[axis], spacing[axis], 2,
                      c[3 + axis]);
  }
  differentiateAxis(c[0], out.begin, out.dims, 1, levelDims.y, spacing.y, 1, c[6]);  // hxy
  differentiateAxis(c[0], out.begin, out.dims, 2, levelDims.z, spacing.z, 1, c[7]);  // hxz
  differentiateAxis(c[1], out.begin, out.dims, 2, levelDims.z, spacing.z, 1, c[8]);  // hyz
}

void computeBrickFields(const ScalarRegion& raw, const DerivativeRegion& derivatives,
                        Index3 brick, const store::LevelGeometry& level, int brickSize,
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
  const double lengthScale = level.curvatureLength;
  const double gradientThreshold =
      params.gradientEpsilon * std::max(valueRange, 1e-30) / lengthScale;
  const auto& c = derivatives.component;
  std::size_t sample = 0;
  for (std::int64_t k = 0; k < b; ++k) {
    const std::int64_t z = std::min(brick.z * stride + k, n.z - 1);
    for (std::int64_t j = 0; j < b; ++j) {
      const std::int64_t y = std::min(brick.y * stride + j, n.y - 1);
      for (std::int64_t i = 0; i < b; ++i, ++sample) {
        const std::int64_t x = std::min(brick.x * stride + i, n.x - 1);
        const std::size_t at = derivatives.indexOf(x, y, z);
        const Vec3d g{c[0][at], c[1][at], c[2][at]};
        const double hessian[6] = {c[3][at], c[4][at], c[5][at], c[6][at], c[7][at], c[8][at]};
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
