#include "preprocess/procedural.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "base/check.h"

namespace kinvis {

std::optional<ProceduralShape> parseProceduralShape(const std::string& name) {
  if (name == "sphere") return ProceduralShape::kSphere;
  if (name == "cylinder") return ProceduralShape::kCylinder;
  if (name == "torus") return ProceduralShape::kTorus;
  if (name == "blobs") return ProceduralShape::kBlobs;
  if (name == "head") return ProceduralShape::kHead;
  return std::nullopt;
}

std::string proceduralShapeNames() {
  return "sphere, cylinder, torus, blobs, head";
}

namespace {
double peakForType(ScalarType type) {
  switch (type) {
    case ScalarType::kU8:
      return 255.0;
    case ScalarType::kI8:
      return 127.0;
    case ScalarType::kU16:
      return 65535.0;
    case ScalarType::kI16:
      return 32767.0;
    case ScalarType::kU32:
    case ScalarType::kI32:
      return 1.0e6;
    case ScalarType::kF32:
    case ScalarType::kF64:
      return 1.0;
  }
  return 1.0;
}

// Smooth value noise in [-1, 1] from a hashed integer lattice.
double latticeValue(std::int64_t x, std::int64_t y, std::int64_t z, std::uint64_t seed) {
  std::uint64_t h = seed * 0x9E3779B97F4A7C15ull;
  h ^= static_cast<std::uint64_t>(x) * 0xBF58476D1CE4E5B9ull;
  h ^= static_cast<std::uint64_t>(y) * 0x94D049BB133111EBull;
  h ^= static_cast<std::uint64_t>(z) * 0xD6E8FEB86659FD93ull;
  h ^= h >> 31;
  h *= 0x9E3779B97F4A7C15ull;
  h ^= h >> 29;
  return double(h >> 11) / double(1ull << 53) * 2.0 - 1.0;
}

double valueNoise(Vec3d p, std::uint64_t seed) {
  const double fx = std::floor(p.x), fy = std::floor(p.y), fz = std::floor(p.z);
  const auto ix = static_cast<std::int64_t>(fx), iy = static_cast<std::int64_t>(fy),
             iz = static_cast<std::int64_t>(fz);
  auto smooth = [](double t) { return t * t * (3.0 - 2.0 * t); };
  const double tx = smooth(p.x - fx), ty = smooth(p.y - fy), tz = smooth(p.z - fz);
  double result = 0;
  for (int corner = 0; corner < 8; ++corner) {
    const int cx = corner & 1, cy = (corner >> 1) & 1, cz = corner >> 2;
    const double weight = (cx ? tx : 1 - tx) * (cy ? ty : 1 - ty) * (cz ? tz : 1 - tz);
    result += weight * latticeValue(ix + cx, iy + cy, iz + cz, seed);
  }
  return result;
}
}  // namespace

ProceduralVolume::ProceduralVolume(const ProceduralParams& params) : params_(params) {
  info_.dims = params.dims;
  info_.type = params.type;
  info_.spacing = params.spacing;
  info_.origin = params.origin;
  const char* names[] = {"sphere", "cylinder", "torus", "blobs", "head"};
  info_.description = std::string("generated ") + names[static_cast<int>(params.shape)];
  peak_ = peakForType(params.type);
  Vec3d extent;
  for (int axis = 0; axis < 3; ++axis) {
    extent[axis] = double(params.dims[axis] - 1) * params.spacing[axis];
    center_[axis] = params.origin[axis] + 0.5 * extent[axis];
  }
  const double minExtent = std::min({extent.x, extent.y, extent.z});
  const double maxSpacing = std::max({params.spacing.x, params.spacing.y, params.spacing.z});
  edgeWidth_ = params.edgeWidth > 0 ? params.edgeWidth : 3.0 * maxSpacing;
  switch (params.shape) {
    case ProceduralShape::kSphere:
      radius_ = (params.radius > 0 ? params.radius : 0.35) * minExtent;
      break;
    case ProceduralShape::kCylinder:
      radius_ = (params.radius > 0 ? params.radius : 0.3) * std::min(extent.x, extent.y);
      break;
    case ProceduralShape::kTorus:
      radius_ = (params.radius > 0 ? params.radius : 0.3) * minExtent;
      minorRadius_ = (params.minorRadius > 0 ? params.minorRadius : 0.12) * minExtent;
      break;
    case ProceduralShape::kHead:
      radius_ = (params.radius > 0 ? params.radius : 0.36) * minExtent;
      break;
    case ProceduralShape::kBlobs: {
      std::mt19937_64 random(params.seed);
      std::uniform_real_distribution<double> unit(0.0, 1.0);
      for (int i = 0; i < 24; ++i) {
        Blob blob;
        for (int axis = 0; axis < 3; ++axis)
          blob.center[axis] = params.origin[axis] + (0.15 + 0.7 * unit(random)) * extent[axis];
        blob.sigma = (0.04 + 0.08 * unit(random)) * minExtent;
        blob.amplitude = 0.6 + 0.8 * unit(random);
        blobs_.push_back(blob);
      }
      break;
    }
  }
}

double ProceduralVolume::signedDistance(Vec3d p) const {
  const Vec3d q = p - center_;
  switch (params_.shape) {
    case ProceduralShape::kSphere:
      return length(q) - radius_;
    case ProceduralShape::kCylinder:
      return std::hypot(q.x, q.y) - radius_;
    case ProceduralShape::kTorus:
      return std::hypot(std::hypot(q.x, q.y) - radius_, q.z) - minorRadius_;
    case ProceduralShape::kBlobs:
    case ProceduralShape::kHead:
      break;
  }
  return 0;
}

double ProceduralVolume::blobField(Vec3d p) const {
  return blobFieldOf(p, blobs_);
}

double ProceduralVolume::blobFieldOf(Vec3d p, const std::vector<Blob>& blobs) const {
  double sum = 0;
  for (const Blob& blob : blobs) {
    const Vec3d d = p - blob.center;
    const double r2 = dot(d, d);
    const double s2 = blob.sigma * blob.sigma;
    if (r2 < 25.0 * s2) sum += blob.amplitude * std::exp(-0.5 * r2 / s2);
  }
  // Far from every blob the value is exactly background: skip the noise there.
  if (sum < 1e-4) return sum;
  const double minExtent = std::min({double(info_.dims.x - 1) * info_.spacing.x,
                                     double(info_.dims.y - 1) * info_.spacing.y,
                                     double(info_.dims.z - 1) * info_.spacing.z});
  const double frequency = 12.0 / std::max(minExtent, 1e-9);
  const double noise = 0.6 * valueNoise(p * frequency, params_.seed) +
                       0.3 * valueNoise(p * (2.7 * frequency), params_.seed + 1);
  // Noise modulates the blobs rather than the background, so empty space stays empty.
  return sum * (1.0 + 0.35 * noise);
}

double ProceduralVolume::blobValue(double field) const {
  // The background (field 0) is the common case; its value is computed once.
  static thread_local double backgroundPeak = -1, background = 0;
  if (field == 0.0) {
    if (backgroundPeak != peak_) {
      backgroundPeak = peak_;
      background = peak_ * 0.5 * (1.0 + std::tanh(-0.5 / 0.12));
    }
    return background;
  }
  return peak_ * 0.5 * (1.0 + std::tanh((field - 0.5) / 0.12));
}

namespace {

// A smooth indicator of the inside of an ellipsoid: about 1 inside, 0 outside, across an edge
// of about `edge` world units (the distance is the ellipsoid's scaled radial one, exact enough
// for a phantom).
double insideEllipsoid(Vec3d q, Vec3d radii, double edge) {
  const Vec3d scaled{q.x / radii.x, q.y / radii.y, q.z / radii.z};
  const double meanRadius = (radii.x + radii.y + radii.z) / 3;
  const double distance = (length(scaled) - 1) * meanRadius;
  return 0.5 * (1 - std::tanh(distance / edge));
}

}  // namespace

double ProceduralVolume::headValue(Vec3d p) const {
  const Vec3d q = p - center_;
  const double r = radius_, w = edgeWidth_ * 0.5;
  constexpr double kAir = -1000, kTissue = 40, kBrain = 30, kBone = 1000, kTable = 150;
  const Vec3d headRadii{0.82 * r, 0.95 * r, r};
  // Soft tissue: the head, and a nose on its face (-y), a little below the middle.
  const double head = std::max(
      insideEllipsoid(q, headRadii, w),
      insideEllipsoid(q - Vec3d{0, -0.93 * r, -0.1 * r}, Vec3d{0.12 * r, 0.16 * r, 0.22 * r}, w));
  // The skull: a shell inside the skin, thicker towards the base (-z).
  const double thickness = 0.07 * r * (1.3 - 0.5 * std::clamp(q.z / r, -1.0, 1.0));
  const Vec3d outer = headRadii * 0.9;
  const Vec3d inner{outer.x - thickness, outer.y - thickness, outer.z - thickness};
  const double skullOuter = insideEllipsoid(q, outer, w);
  const double brain = insideEllipsoid(q, inner, w);
  // The table: a slab under the back of the head (+y), along the whole scan.
  const double tableTop = headRadii.y * 1.04, tableThickness = 0.1 * r;
  const double table =
      0.5 * (std::tanh((q.y - tableTop) / w) - std::tanh((q.y - tableTop - tableThickness) / w)) *
      0.5 * (1 - std::tanh((std::abs(q.x) - 1.3 * r) / w));
  double value = kAir + (kTissue - kAir) * head;
  value += (kBone - kTissue) * (skullOuter - brain);
  value += (kBrain - kTissue) * brain;
  value += (kTable - kAir) * table * (1 - head);
  // Unsigned types store HU + 1024, as CT scanners' unsigned images do (rescale intercept
  // -1024).
  const bool isUnsigned = info_.type == ScalarType::kU8 || info_.type == ScalarType::kU16 ||
                          info_.type == ScalarType::kU32;
  return isUnsigned ? std::clamp(value + 1024, 0.0, peak_) : value;
}

double ProceduralVolume::valueAt(Vec3d world) const {
  if (params_.shape == ProceduralShape::kBlobs) return blobValue(blobField(world));
  if (params_.shape == ProceduralShape::kHead) return headValue(world);
  const double t = signedDistance(world) / edgeWidth_;
  // glibc's tanh is exactly ±1 beyond |t| = 22; most voxels of a large volume lie there, and
  // this skips the call for them with the same result.
  if (t > 22) return 0.0;
  if (t < -22) return peak_;
  return peak_ * 0.5 * (1.0 - std::tanh(t));
}

float ProceduralVolume::quantize(double value) const {
  if (isFloatType(info_.type)) return static_cast<float>(value);
  return static_cast<float>(std::round(value));
}

void ProceduralVolume::read(Index3 begin, Index3 count, float* out) {
  checkBoxInside(begin, count, info_.dims);
  std::vector<Blob> nearRow;
  for (std::int64_t z = 0; z < count.z; ++z)
    for (std::int64_t y = 0; y < count.y; ++y) {
      const double wy = info_.origin.y + double(begin.y + y) * info_.spacing.y;
      const double wz = info_.origin.z + double(begin.z + z) * info_.spacing.z;
      if (params_.shape == ProceduralShape::kBlobs) {
        // Only blobs within their 5-sigma cut-off of this row can contribute to it.
        nearRow.clear();
        for (const Blob& blob : blobs_) {
          const double dy = wy - blob.center.y, dz = wz - blob.center.z;
          if (dy * dy + dz * dz < 25.0 * blob.sigma * blob.sigma) nearRow.push_back(blob);
        }
      }
      for (std::int64_t x = 0; x < count.x; ++x) {
        const Vec3d world{info_.origin.x + double(begin.x + x) * info_.spacing.x, wy, wz};
        *out++ = quantize(params_.shape == ProceduralShape::kBlobs
                              ? blobValue(blobFieldOf(world, nearRow))
                              : valueAt(world));
      }
    }
}

AnalyticCurvature ProceduralVolume::analyticCurvature(Vec3d world) const {
  AnalyticCurvature result;
  const Vec3d q = world - center_;
  switch (params_.shape) {
    case ProceduralShape::kSphere: {
      const double r = length(q);
      result.k1 = result.k2 = 1.0 / r;
      result.normal = q / r;
      break;
    }
    case ProceduralShape::kCylinder: {
      const double rho = std::hypot(q.x, q.y);
      result.k1 = 1.0 / rho;
      result.k2 = 0.0;
      result.normal = Vec3d{q.x / rho, q.y / rho, 0};
      result.direction1 = Vec3d{-q.y / rho, q.x / rho, 0};
      break;
    }
    case ProceduralShape::kTorus: {
      // Level set: a torus of the same major radius and tube radius rho through `world`.
      const double s = std::hypot(q.x, q.y);
      const double rho = std::hypot(s - radius_, q.z);
      const double cosTheta = (s - radius_) / rho;
      const double kTube = 1.0 / rho;
      const double kRing = cosTheta / s;  // = cos(theta) / (R + rho cos(theta))
      const Vec3d radial{q.x / s, q.y / s, 0};
      result.normal = normalize(radial * (s - radius_) + Vec3d{0, 0, q.z});
      const Vec3d aroundTube = normalize(cross(Vec3d{-radial.y, radial.x, 0}, result.normal));
      const Vec3d aroundRing{-radial.y, radial.x, 0};
      if (std::abs(kTube) >= std::abs(kRing)) {
        result.k1 = kTube, result.k2 = kRing, result.direction1 = aroundTube;
      } else {
        result.k1 = kRing, result.k2 = kTube, result.direction1 = aroundRing;
      }
      break;
    }
    case ProceduralShape::kBlobs:
    case ProceduralShape::kHead:
      break;
  }
  return result;
}

}  // namespace kinvis
