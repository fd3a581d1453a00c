#include "preprocess/fields.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>

#include <nlohmann/json.hpp>

#include "base/check.h"
#include "base/target_clones.h"

namespace kinvis {

std::string FieldParams::toJson() const {
  return nlohmann::json{
      {"smooth", smooth ? "binomial [1 2 1]/4 per axis" : "none"},
      {"derivatives", "fourth-order central differences"},
      {"gradient_epsilon", gradientEpsilon},
      {"umbilic_tolerance", umbilicTolerance},
      {"flat_tolerance", flatTolerance},
      {"derived_fields", derivedEverywhere ? "everywhere" : "near visible values"}}
      .dump();
}

namespace {

using Taps = std::array<float, 5>;  // weights of offsets -2 .. +2 along one axis

// Taps whose neighbours fall outside the region are dropped (the output is zero there); such
// outputs lie within the halo that callers never read.
bool tapsInside(const Taps& taps, std::int64_t p, std::int64_t n) {
  for (int t = 0; t < 5; ++t)
    if (taps[static_cast<std::size_t>(t)] != 0.0f && (p + t - 2 < 0 || p + t - 2 >= n))
      return false;
  return true;
}

// Elements [begin, end) of a region, per axis, in the region's own coordinates.
struct RegionBox {
  Index3 begin, end;
};

RegionBox wholeRegion(Index3 dims) {
  return {{0, 0, 0}, dims};
}

// out = sum_t taps(p)[t] * in[p + t - 2] along `axis`, for the elements of `outputs`; the rest
// of `out` is left as it was. Each output is the same expression whichever box is asked for.
// The loops run along contiguous x, so they vectorise; cloned for AVX2 like curvatureOfRow
// (below), which doubles their width without changing a result.
template <typename TapsFor>
KINVIS_CLONE_FOR_AVX2 void applyAxisStencil(std::span<const float> in, std::span<float> out,
                                            Index3 dims, int axis, const RegionBox& outputs,
                                            TapsFor&& tapsFor) {
  const std::int64_t n = dims[axis];
  std::vector<Taps> taps(static_cast<std::size_t>(n));
  std::vector<char> valid(static_cast<std::size_t>(n));
  for (std::int64_t p = 0; p < n; ++p) {
    taps[static_cast<std::size_t>(p)] = tapsFor(p);
    valid[static_cast<std::size_t>(p)] = tapsInside(taps[static_cast<std::size_t>(p)], p, n);
  }
  const float* source = in.data();
  float* target = out.data();
  if (axis == 0) {
    // Struct-of-arrays weights so the interior loop vectorises across x.
    std::array<std::vector<float>, 5> w;
    for (int t = 0; t < 5; ++t) {
      w[static_cast<std::size_t>(t)].resize(static_cast<std::size_t>(n));
      for (std::int64_t p = 0; p < n; ++p)
        w[static_cast<std::size_t>(t)][static_cast<std::size_t>(p)] =
            valid[static_cast<std::size_t>(p)]
                ? taps[static_cast<std::size_t>(p)][static_cast<std::size_t>(t)]
                : 0.0f;
    }
    const float *w0 = w[0].data(), *w1 = w[1].data(), *w2 = w[2].data(), *w3 = w[3].data(),
                *w4 = w[4].data();
    const std::int64_t first = outputs.begin.x, last = outputs.end.x;
    for (std::int64_t z = outputs.begin.z; z < outputs.end.z; ++z)
      for (std::int64_t y = outputs.begin.y; y < outputs.end.y; ++y) {
        const std::int64_t row = z * dims.y + y;
        const float* a = source + row * n;
        float* o = target + row * n;
        for (std::int64_t p = first; p < last; ++p) {
          if (p >= 2 && p + 2 < n) {
            const std::int64_t end = std::min(last, n - 2);
            for (std::int64_t q = p; q < end; ++q)
              o[q] = w0[q] * a[q - 2] + w1[q] * a[q - 1] + w2[q] * a[q] + w3[q] * a[q + 1] +
                     w4[q] * a[q + 2];
            p = end - 1;
            continue;
          }
          float sum = 0.0f;
          for (int t = 0; t < 5; ++t) {
            const std::int64_t q = p + t - 2;
            if (q >= 0 && q < n)
              sum += w[static_cast<std::size_t>(t)][static_cast<std::size_t>(p)] * a[q];
          }
          o[p] = sum;
        }
      }
    return;
  }
  const std::int64_t stride = axis == 1 ? dims.x : dims.x * dims.y;
  const std::int64_t firstX = outputs.begin.x, lastX = outputs.end.x;
  for (std::int64_t z = outputs.begin.z; z < outputs.end.z; ++z)
    for (std::int64_t y = outputs.begin.y; y < outputs.end.y; ++y) {
      const std::int64_t p = axis == 1 ? y : z;
      const std::int64_t base = (z * dims.y + y) * dims.x;
      float* result = target + base;
      if (!valid[static_cast<std::size_t>(p)]) {
        std::fill(result + firstX, result + lastX, 0.0f);
        continue;
      }
      const Taps& k = taps[static_cast<std::size_t>(p)];
      // Offsets that leave the region carry zero weight; point them at the centre row.
      const float* rowAt[5];
      for (int t = 0; t < 5; ++t) {
        const std::int64_t q = p + t - 2;
        rowAt[t] = (q >= 0 && q < n) ? source + base + (t - 2) * stride : source + base;
      }
      const float *r0 = rowAt[0], *r1 = rowAt[1], *r2 = rowAt[2], *r3 = rowAt[3], *r4 = rowAt[4];
      for (std::int64_t x = firstX; x < lastX; ++x)
        result[x] = k[0] * r0[x] + k[1] * r1[x] + k[2] * r2[x] + k[3] * r3[x] + k[4] * r4[x];
    }
}

// Fourth-order first and second differences inside the level, lower order near its border
// (see computeDerivatives in fields.h), as taps at offsets -2..2, divided by h or h^2.
Taps firstDerivativeTaps(std::int64_t v, std::int64_t levelDim, float h) {
  if (levelDim < 2) return {0, 0, 0, 0, 0};
  if (v >= 2 && v <= levelDim - 3)
    return {1 / (12 * h), -8 / (12 * h), 0, 8 / (12 * h), -1 / (12 * h)};
  if (v >= 1 && v <= levelDim - 2) return {0, -0.5f / h, 0, 0.5f / h, 0};
  if (v == 0) return {0, 0, -1 / h, 1 / h, 0};
  return {0, -1 / h, 1 / h, 0, 0};
}

Taps secondDerivativeTaps(std::int64_t v, std::int64_t levelDim, float h) {
  const float h2 = h * h;
  if (levelDim < 3) return {0, 0, 0, 0, 0};
  if (v >= 2 && v <= levelDim - 3)
    return {-1 / (12 * h2), 16 / (12 * h2), -30 / (12 * h2), 16 / (12 * h2), -1 / (12 * h2)};
  if (v >= 1 && v <= levelDim - 2) return {0, 1 / h2, -2 / h2, 1 / h2, 0};
  if (v == 0) return {0, 0, 1 / h2, -2 / h2, 1 / h2};  // centred one voxel inwards
  return {1 / h2, -2 / h2, 1 / h2, 0, 0};
}

}  // namespace

void smoothRegion(const ScalarRegion& raw, std::span<float> smoothed) {
  KINVIS_CHECK_EQ(smoothed.size(), raw.values.size());
  thread_local std::vector<float> scratchBuffer;
  scratchBuffer.resize(raw.values.size());
  std::span<float> scratch(scratchBuffer.data(), raw.values.size());
  std::span<const float> source = raw.values;
  // x into smoothed, y into scratch, z back into smoothed: three separable passes.
  for (int axis = 0; axis < 3; ++axis) {
    const std::int64_t n = raw.dims[axis];
    std::span<float> target = axis == 1 ? scratch : smoothed;
    applyAxisStencil(source, target, raw.dims, axis, wholeRegion(raw.dims),
                     [n](std::int64_t p) -> Taps {
                       if (n == 1) return {0, 0, 1, 0, 0};
                       if (p == 0) return {0, 0, 0.75f, 0.25f, 0};  // replicate the edge voxel
                       if (p == n - 1) return {0, 0.25f, 0.75f, 0, 0};
                       return {0, 0.25f, 0.5f, 0.25f, 0};
                     });
    source = target;
  }
}

CurvatureSample isosurfaceCurvature(Vec3f g, const float h[6], float lengthScale,
                                    float gradientThreshold, const FieldParams& params) {
  // h = {xx, yy, zz, xy, xz, yz}
  CurvatureSample result;
  const float magnitude = length(g);
  if (!(magnitude > gradientThreshold)) return result;
  const Vec3f n = g * (-1.0f / magnitude);
  // A tangent basis (u, v): u is perpendicular to n and to the axis least aligned with it.
  const Vec3f a = std::abs(n.x) <= std::abs(n.y) && std::abs(n.x) <= std::abs(n.z)
                      ? Vec3f{1, 0, 0}
                      : (std::abs(n.y) <= std::abs(n.z) ? Vec3f{0, 1, 0} : Vec3f{0, 0, 1});
  const Vec3f u = normalize(cross(n, a));
  const Vec3f v = cross(n, u);
  auto hessianTimes = [&](Vec3f w) {
    return Vec3f{h[0] * w.x + h[3] * w.y + h[4] * w.z, h[3] * w.x + h[1] * w.y + h[5] * w.z,
                 h[4] * w.x + h[5] * w.y + h[2] * w.z};
  };
  const Vec3f hu = hessianTimes(u), hv = hessianTimes(v);
  const float scale = -1.0f / magnitude;
  const float g11 = scale * dot(u, hu), g12 = scale * dot(u, hv), g22 = scale * dot(v, hv);
  const float mean = 0.5f * (g11 + g22);
  const float half = std::sqrt(0.25f * (g11 - g22) * (g11 - g22) + g12 * g12);
  const float plus = mean + half, minus = mean - half;
  // "First" is the larger magnitude, everywhere in kinvis.
  const bool plusFirst = std::abs(plus) >= std::abs(minus);
  const float k1 = plusFirst ? plus : minus, k2 = plusFirst ? minus : plus;
  result.k1 = k1;
  result.k2 = k2;
  const float spread = std::abs(k1 - k2);
  if (spread <= params.umbilicTolerance * (std::abs(k1) + std::abs(k2)) ||
      std::abs(k1) * lengthScale < params.flatTolerance)
    return result;
  // Eigenvector of [[g11, g12], [g12, g22]] for k1: the better conditioned of two forms.
  float ex = g12, ey = k1 - g11;
  const float fx = k1 - g22, fy = g12;
  if (fx * fx + fy * fy > ex * ex + ey * ey) ex = fx, ey = fy;
  result.direction1 = normalize(u * ex + v * ey);
  return result;
}

VoxelBox brickVoxels(Index3 brick, int brickSize, Index3 levelDims) {
  VoxelBox box;
  for (int axis = 0; axis < 3; ++axis) {
    box.begin[axis] = brick[axis] * (brickSize - 1);
    box.end[axis] = std::min(box.begin[axis] + brickSize, levelDims[axis]);
  }
  return box;
}

void computeDerivatives(const ScalarRegion& smoothed, Index3 levelDims, Vec3d spacing,
                        const VoxelBox& needed, DerivativeRegion& out) {
  out.begin = smoothed.begin;
  out.dims = smoothed.dims;
  auto& c = out.component;
  for (auto& component : c) component.resize(smoothed.values.size());
  // The needed voxels in region coordinates; gx is also read two voxels beyond them along y
  // and z (by hxy and hxz), and gy two beyond along z (by hyz).
  RegionBox inner;
  for (int axis = 0; axis < 3; ++axis) {
    inner.begin[axis] = needed.begin[axis] - out.begin[axis];
    inner.end[axis] = needed.end[axis] - out.begin[axis];
    KINVIS_CHECK(inner.begin[axis] >= 0 && inner.begin[axis] < inner.end[axis] &&
                 inner.end[axis] <= out.dims[axis]);
  }
  auto widened = [&](std::initializer_list<int> axes) {
    RegionBox box = inner;
    for (const int axis : axes) {
      box.begin[axis] = std::max<std::int64_t>(0, box.begin[axis] - 2);
      box.end[axis] = std::min(out.dims[axis], box.end[axis] + 2);
    }
    return box;
  };
  const RegionBox firstOutputs[3] = {widened({1, 2}), widened({2}), inner};
  for (int axis = 0; axis < 3; ++axis) {
    const std::int64_t first = smoothed.begin[axis], n = levelDims[axis];
    const auto h = static_cast<float>(spacing[axis]);
    applyAxisStencil(smoothed.values, c[static_cast<std::size_t>(axis)], out.dims, axis,
                     firstOutputs[axis],
                     [=](std::int64_t p) { return firstDerivativeTaps(first + p, n, h); });
    applyAxisStencil(smoothed.values, c[static_cast<std::size_t>(3 + axis)], out.dims, axis, inner,
                     [=](std::int64_t p) { return secondDerivativeTaps(first + p, n, h); });
  }
  // Mixed second derivatives: a first derivative of a first derivative.
  auto mixed = [&](std::size_t from, int axis, std::size_t into) {
    const std::int64_t first = out.begin[axis], n = levelDims[axis];
    const auto h = static_cast<float>(spacing[axis]);
    applyAxisStencil(c[from], c[into], out.dims, axis, inner,
                     [=](std::int64_t p) { return firstDerivativeTaps(first + p, n, h); });
  };
  mixed(0, 1, 6);  // hxy
  mixed(0, 2, 7);  // hxz
  mixed(1, 2, 8);  // hyz
}

OpacityLookup::OpacityLookup(const TransferFunction& transfer, ScalarType storedType,
                             double floatMargin)
    : transfer_(&transfer) {
  // Widened by the margin for float types (with float32's rounding of the decoded value) and
  // rounded outwards to floats, so that a value in an interval is never outside it.
  const bool floating = storedType == ScalarType::kF32;
  auto toFloat = [](double value, float towards) {
    const float rounded = std::abs(value) > double(std::numeric_limits<float>::max())
                              ? (value > 0 ? INFINITY : -INFINITY)
                              : static_cast<float>(value);
    return std::nextafter(rounded, towards);
  };
  for (auto [low, high] : transfer.nonZeroIntervals()) {
    if (floating) {
      low -= floatMargin + std::ldexp(std::abs(low), -21);
      high += floatMargin + std::ldexp(std::abs(high), -21);
    }
    nonZero_.push_back({toFloat(low, -INFINITY), toFloat(high, INFINITY)});
  }
  double lowest = 0, highest = 0;
  switch (storedType) {
    case ScalarType::kU8:
      lowest = 0, highest = 255;
      break;
    case ScalarType::kI8:
      lowest = -128, highest = 127;
      break;
    case ScalarType::kU16:
      lowest = 0, highest = 65535;
      break;
    case ScalarType::kI16:
      lowest = -32768, highest = 32767;
      break;
    default:
      return;  // float: evaluate the function
  }
  lowest_ = static_cast<float>(lowest);
  highest_ = static_cast<float>(highest);
  table_.resize(static_cast<std::size_t>(highest - lowest + 1));
  visibleBefore_.assign(table_.size() + 1, 0);
  for (std::size_t i = 0; i < table_.size(); ++i) {
    table_[i] = store::quantizeOpacity(static_cast<float>(transfer.opacityAt(lowest + double(i))));
    visibleBefore_[i + 1] = visibleBefore_[i] + (table_[i] != 0 ? 1 : 0);
  }
}

namespace {

// isosurfaceCurvature for a row of samples, written without branches over struct-of-arrays
// inputs so that the compiler vectorises it. Same results as the scalar function (tested).
struct CurvatureRow {
  static constexpr int kMax = 256;
  // The inputs, `count` samples each: a row of the derivative arrays, read where it lies, or
  // its copy in `gathered` when the row runs past the level's end.
  const float* g[3];
  const float* h[6];
  float gathered[9][kMax];
  float k1[kMax], k2[kMax], d[3][kMax];
};

// Cloned for AVX2 (8 lanes) and the x86-64 baseline (SSE2, 4 lanes), picked at load time. No
// FMA: contraction would make results depend on the CPU.
KINVIS_CLONE_FOR_AVX2 void curvatureOfRow(CurvatureRow& row, int count, float lengthScale,
                                          float gradientThreshold, float umbilicTolerance,
                                          float flatTolerance) {
  // Bitwise & and | instead of && and ||, and selects between computed values, keep the loop
  // free of branches so it vectorises. The inputs never overlap the outputs, which the
  // compiler cannot prove through the pointers; ivdep says so.
#pragma GCC ivdep
  for (int i = 0; i < count; ++i) {
    const float gx = row.g[0][i], gy = row.g[1][i], gz = row.g[2][i];
    const float magnitude = std::sqrt(gx * gx + gy * gy + gz * gz);
    const bool valid = magnitude > gradientThreshold;
    const float inverse = valid ? 1.0f / std::max(magnitude, 1e-30f) : 0.0f;
    const float nx = -gx * inverse, ny = -gy * inverse, nz = -gz * inverse;
    const float ax = std::abs(nx), ay = std::abs(ny), az = std::abs(nz);
    const bool useX = (ax <= ay) & (ax <= az);
    const bool useY = (!useX) & (ay <= az);
    // u = n x (the axis least aligned with n), normalised; v = n x u.
    float ux = useX ? 0.0f : (useY ? -nz : ny);
    float uy = useX ? nz : (useY ? 0.0f : -nx);
    float uz = useX ? -ny : (useY ? nx : 0.0f);
    const float uInverse = 1.0f / std::sqrt(std::max(ux * ux + uy * uy + uz * uz, 1e-30f));
    ux *= uInverse, uy *= uInverse, uz *= uInverse;
    const float vx = ny * uz - nz * uy, vy = nz * ux - nx * uz, vz = nx * uy - ny * ux;
    const float hxx = row.h[0][i], hyy = row.h[1][i], hzz = row.h[2][i], hxy = row.h[3][i],
                hxz = row.h[4][i], hyz = row.h[5][i];
    const float hux = hxx * ux + hxy * uy + hxz * uz, huy = hxy * ux + hyy * uy + hyz * uz,
                huz = hxz * ux + hyz * uy + hzz * uz;
    const float hvx = hxx * vx + hxy * vy + hxz * vz, hvy = hxy * vx + hyy * vy + hyz * vz,
                hvz = hxz * vx + hyz * vy + hzz * vz;
    const float scale = -inverse;
    const float g11 = scale * (ux * hux + uy * huy + uz * huz);
    const float g12 = scale * (ux * hvx + uy * hvy + uz * hvz);
    const float g22 = scale * (vx * hvx + vy * hvy + vz * hvz);
    const float mean = 0.5f * (g11 + g22);
    const float half = std::sqrt(0.25f * (g11 - g22) * (g11 - g22) + g12 * g12);
    const float plus = mean + half, minus = mean - half;
    const bool plusFirst = std::abs(plus) >= std::abs(minus);
    const float k1 = plusFirst ? plus : minus, k2 = plusFirst ? minus : plus;
    const bool undefined = (!valid) |
                           (std::abs(k1 - k2) <= umbilicTolerance * (std::abs(k1) + std::abs(k2))) |
                           (std::abs(k1) * lengthScale < flatTolerance);
    const float ex0 = g12, ey0 = k1 - g11;
    const float fx = k1 - g22, fy = g12;
    const bool useF = fx * fx + fy * fy > ex0 * ex0 + ey0 * ey0;
    const float ex = useF ? fx : ex0, ey = useF ? fy : ey0;
    const float dx = ux * ex + vx * ey, dy = uy * ex + vy * ey, dz = uz * ex + vz * ey;
    const float length2 = dx * dx + dy * dy + dz * dz;
    const bool zero = undefined | !(length2 > 0.0f);
    const float dInverse = zero ? 0.0f : 1.0f / std::sqrt(std::max(length2, 1e-30f));
    row.k1[i] = valid ? k1 : 0.0f;
    row.k2[i] = valid ? k2 : 0.0f;
    row.d[0][i] = dx * dInverse;
    row.d[1][i] = dy * dInverse;
    row.d[2][i] = dz * dInverse;
  }
}

}  // namespace

void OpacityLookup::toUnitRange(std::span<const float> values, float* out) const {
  if (table_.empty()) {
    for (std::size_t i = 0; i < values.size(); ++i) out[i] = (*this)(values[i]) * (1.0f / 255.0f);
    return;
  }
  // The table indices first, in a loop that vectorises, then the lookups, which do not.
  thread_local std::vector<std::int32_t> indices;
  indices.resize(values.size());
  const float lowest = lowest_, highest = highest_;
  const auto offset = static_cast<std::int32_t>(lowest_);
  for (std::size_t i = 0; i < values.size(); ++i)
    indices[i] = store::roundHalfAwayFromZero(std::clamp(values[i], lowest, highest)) - offset;
  for (std::size_t i = 0; i < values.size(); ++i)
    out[i] = table_[static_cast<std::size_t>(indices[i])] * (1.0f / 255.0f);
}

namespace {

// The smallest and largest of each element's three neighbours along one axis (`step` apart in
// the arrays; elements within `step` of either end keep their own): one pass of a separable
// 3 x 3 x 3 minimum and maximum.
void neighbourRange(std::vector<float>& low, std::vector<float>& high, std::vector<float>& lowOut,
                    std::vector<float>& highOut, std::size_t step) {
  lowOut = low;
  highOut = high;
  for (std::size_t i = step; i + step < low.size(); ++i) {
    lowOut[i] = std::min({low[i - step], low[i], low[i + step]});
    highOut[i] = std::max({high[i - step], high[i], high[i + step]});
  }
  low.swap(lowOut);
  high.swap(highOut);
}

// Zeroes the derived fields of the samples no visible cell reads (computeBrickFields).
void clearUnreadDerivedFields(const ScalarRegion& raw, Index3 brick,
                              const store::LevelGeometry& level, int brickSize,
                              const OpacityLookup& opacity, store::BrickFields& out) {
  // The brick's samples with a ring of one more around them, each the level voxel it is
  // (clamped to the level, as replicated samples are), valued as stored.
  const std::int64_t b = brickSize, e = b + 2, stride = brickSize - 1;
  const Index3 n = level.dims;
  thread_local std::vector<float> low, high, lowOut, highOut;
  low.resize(static_cast<std::size_t>(e * e * e));
  float everyLow = std::numeric_limits<float>::max(), everyHigh = -everyLow;
  std::size_t at = 0;
  for (std::int64_t k = 0; k < e; ++k) {
    const std::int64_t z = std::clamp(brick.z * stride + k - 1, std::int64_t{0}, n.z - 1);
    for (std::int64_t j = 0; j < e; ++j) {
      const std::int64_t y = std::clamp(brick.y * stride + j - 1, std::int64_t{0}, n.y - 1);
      for (std::int64_t i = 0; i < e; ++i, ++at) {
        const std::int64_t x = std::clamp(brick.x * stride + i - 1, std::int64_t{0}, n.x - 1);
        const float value = opacity.asStored(raw.at(x, y, z));
        low[at] = value;
        everyLow = std::min(everyLow, value);
        everyHigh = std::max(everyHigh, value);
      }
    }
  }
  // Nothing to clear when every value is inside one interval where the opacity is not zero.
  if (opacity.nonZeroAroundAll(everyLow, everyHigh)) return;
  high = low;
  const auto line = static_cast<std::size_t>(e);
  neighbourRange(low, high, lowOut, highOut, 1);
  neighbourRange(low, high, lowOut, highOut, line);
  neighbourRange(low, high, lowOut, highOut, line * line);
  // A sample beyond the level's end replicates its last voxel, so it takes that voxel's range.
  const Index3 last{n.x - 1 - brick.x * stride, n.y - 1 - brick.y * stride,
                    n.z - 1 - brick.z * stride};
  std::size_t sample = 0;
  for (std::int64_t k = 0; k < b; ++k)
    for (std::int64_t j = 0; j < b; ++j)
      for (std::int64_t i = 0; i < b; ++i, ++sample) {
        const auto v =
            static_cast<std::size_t>(((std::min(k, last.z) + 1) * e + std::min(j, last.y) + 1) * e +
                                     std::min(i, last.x) + 1);
        if (opacity.nonZeroSomewhereIn(low[v], high[v])) continue;
        out.gradient[sample] = Vec3f{};
        out.k1[sample] = out.k2[sample] = 0;
        out.direction[sample] = Vec3f{};
      }
}

}  // namespace

void computeBrickFields(const ScalarRegion& raw, const DerivativeRegion& derivatives, Index3 brick,
                        const store::LevelGeometry& level, int brickSize,
                        const OpacityLookup& opacity, double valueRange, const FieldParams& params,
                        store::BrickFields& out) {
  const std::int64_t b = brickSize, stride = brickSize - 1;
  KINVIS_CHECK_LE(b, CurvatureRow::kMax);
  const std::size_t count = static_cast<std::size_t>(b * b * b);
  out.scalar.resize(count);
  out.gradient.resize(count);
  out.k1.resize(count);
  out.k2.resize(count);
  out.direction.resize(count);
  out.opacity.resize(count);
  const Index3 n = level.dims;
  const auto lengthScale = static_cast<float>(level.curvatureLength);
  const auto gradientThreshold = static_cast<float>(
      params.gradientEpsilon * std::max(valueRange, 1e-30) / level.curvatureLength);
  const auto& c = derivatives.component;
  thread_local CurvatureRow row;
  // Sample i of a row is voxel x0 + i, clamped to the level: the first `inside` samples are a
  // contiguous run of each array and the rest (in the last brick along x only) repeat the
  // level's last voxel.
  const std::int64_t x0 = brick.x * stride;
  const std::int64_t inside = std::min(b, n.x - x0);
  const bool clamped = inside < b;
  auto copyRow = [&](const float* rowAtFirstX, std::int64_t firstX, float* target) {
    std::copy_n(rowAtFirstX + (x0 - firstX), inside, target);
    if (inside < b) std::fill(target + inside, target + b, rowAtFirstX[n.x - 1 - firstX]);
  };
  std::size_t sample = 0;
  for (std::int64_t k = 0; k < b; ++k) {
    const std::int64_t z = std::min(brick.z * stride + k, n.z - 1);
    for (std::int64_t j = 0; j < b; ++j, sample += static_cast<std::size_t>(b)) {
      const std::int64_t y = std::min(brick.y * stride + j, n.y - 1);
      const std::size_t rowStart = derivatives.indexOf(derivatives.begin.x, y, z);
      const float* inputs[9];
      for (std::size_t a = 0; a < 9; ++a) {
        inputs[a] = &c[a][rowStart + static_cast<std::size_t>(x0 - derivatives.begin.x)];
        if (clamped) {
          copyRow(&c[a][rowStart], derivatives.begin.x, row.gathered[a]);
          inputs[a] = row.gathered[a];
        }
      }
      std::copy_n(inputs, 3, row.g);
      std::copy_n(inputs + 3, 6, row.h);
      curvatureOfRow(row, static_cast<int>(b), lengthScale, gradientThreshold,
                     static_cast<float>(params.umbilicTolerance),
                     static_cast<float>(params.flatTolerance));
      float* scalar = &out.scalar[sample];
      copyRow(&raw.values[static_cast<std::size_t>(
                  ((z - raw.begin.z) * raw.dims.y + (y - raw.begin.y)) * raw.dims.x)],
              raw.begin.x, scalar);
      opacity.toUnitRange({scalar, static_cast<std::size_t>(b)}, &out.opacity[sample]);
      for (std::int64_t i = 0; i < b; ++i) {
        const std::size_t s = sample + static_cast<std::size_t>(i);
        out.gradient[s] = Vec3f{row.g[0][i], row.g[1][i], row.g[2][i]};
        out.k1[s] = row.k1[i];
        out.k2[s] = row.k2[i];
        out.direction[s] = Vec3f{row.d[0][i], row.d[1][i], row.d[2][i]};
      }
    }
  }
  if (!params.derivedEverywhere)
    clearUnreadDerivedFields(raw, brick, level, brickSize, opacity, out);
}

}  // namespace kinvis
