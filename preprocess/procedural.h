// Procedural test volumes of any size, evaluated voxel by voxel so they never need memory.
//
// Each shape is a smooth indicator of a solid: value = peak * (1 - tanh(d / w)) / 2 where d is
// the signed distance to the shape's surface (negative inside) and w the edge width. Its level
// sets are offset surfaces of the shape, so the curvature of the isosurface through any voxel is
// known exactly (see analyticCurvature); tests compare preprocessing against it. "blobs" is a
// seeded sum of Gaussians plus value noise, for realistic, irregular data. "head" is a CT-like
// phantom in Hounsfield units, z-up as a scanner's slices are: air (-1000), a head of soft
// tissue (40) with a nose towards -y, a skull of bone (1000, thickest at the base) around a
// brain (30), lying on a table (150) on its +y side, so that a transfer function has three
// materials to tell apart and the table and skin to hide (unsigned types hold HU + 1024, as
// scanners' unsigned images do).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "base/vec.h"
#include "formats/volume.h"

namespace kinvis {

enum class ProceduralShape { kSphere, kCylinder, kTorus, kBlobs, kHead };
std::optional<ProceduralShape> parseProceduralShape(const std::string& name);
std::string proceduralShapeNames();  // "sphere, cylinder, torus, blobs, head"

struct ProceduralParams {
  ProceduralShape shape = ProceduralShape::kSphere;
  Index3 dims{64, 64, 64};
  ScalarType type = ScalarType::kU16;
  Vec3d spacing{1, 1, 1};
  Vec3d origin{0, 0, 0};
  std::uint64_t seed = 1;
  // Sizes as fractions of the smallest world extent; 0 picks the shape's default
  // (sphere radius 0.35, cylinder radius 0.3, torus radii 0.3 and 0.12).
  double radius = 0;
  double minorRadius = 0;
  // Edge width w in world units; 0 picks 1.5 x the largest spacing.
  double edgeWidth = 0;
};

// Principal curvatures of the isosurface through a point, for the analytic shapes.
struct AnalyticCurvature {
  double k1 = 0, k2 = 0;  // k1 has the larger magnitude
  Vec3d direction1;       // unit first principal direction; zero where undefined (umbilic)
  Vec3d normal;           // outward unit normal of the level set
};

class ProceduralVolume final : public VolumeSource {
 public:
  explicit ProceduralVolume(const ProceduralParams& params);
  const VolumeInfo& info() const override { return info_; }
  void read(Index3 begin, Index3 count, float* out) override;
  bool threadSafe() const override { return true; }

  // The voxel value at a world position, before quantisation to the volume's type.
  double valueAt(Vec3d world) const;
  // Exact curvature of the level set through `world`, for sphere, cylinder and torus.
  AnalyticCurvature analyticCurvature(Vec3d world) const;
  // Peak value (the solid's interior) for the volume's type.
  double peakValue() const { return peak_; }
  Vec3d center() const { return center_; }
  double radius() const { return radius_; }
  double minorRadius() const { return minorRadius_; }

 private:
  double signedDistance(Vec3d world) const;
  double blobField(Vec3d world) const;
  double blobValue(double field) const;
  double headValue(Vec3d world) const;
  float quantize(double value) const;

  ProceduralParams params_;
  VolumeInfo info_;
  double peak_ = 1.0, radius_ = 0, minorRadius_ = 0, edgeWidth_ = 1;
  Vec3d center_;
  struct Blob {
    Vec3d center;
    double sigma, amplitude;
  };
  std::vector<Blob> blobs_;
  double blobFieldOf(Vec3d world, const std::vector<Blob>& blobs) const;
};

}  // namespace kinvis
