// What one frame shows, in plain data the simulation side fills without any GL: the camera's
// matrices, the light, how the surface looks and the particles as struct-of-arrays spans
// (STYLE.md practice 2). runtime/gl/renderer.h turns it into pixels.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "base/vec.h"
#include "runtime/render/camera.h"

namespace kinvis {

// Display values 0..1, written to the image as they are (no gamma curve is applied).
using Rgb = std::array<float, 3>;
using Rgba = std::array<float, 4>;  // alpha 1 is opaque

// A light at infinity. `towardLight` is given in VIEW space (the camera looks down -z), pointing
// from the lit point towards the light, so the light stays put on screen while a turntable
// orbits the camera; {0, 0, 1} is a headlight.
struct DirectionalLight {
  Vec3f towardLight{0.35f, 0.5f, 0.8f};
  Rgb color{1, 1, 1};
  bool operator==(const DirectionalLight&) const = default;
};

// Phong terms, each a weight on the light's colour: ambient + diffuse * max(n.l, 0) +
// specular * max(r.v, 0)^shininess. Lighting is two-sided: a normal facing away from the camera
// is flipped, so open meshes and inconsistently oriented faces light the same from both sides.
struct PhongTerms {
  float ambient = 0.15f;
  float diffuse = 0.75f;
  float specular = 0.25f;
  float shininess = 32.0f;
  bool operator==(const PhongTerms&) const = default;
};

// How the edges of the surface and of the tails are smoothed (a disc fades its own edge). On
// the software renderer (llvmpipe, 2 cores) a 1280x720 frame of a mesh and 1000 particles
// takes 27 ms multisampled, 21 with FXAA and 10 with neither (benchmarks/README.md): FXAA's
// edges are visibly more stepped than four samples', so multisampling stays the default.
enum class Antialiasing {
  kMultisample,  // the renderer's samples a pixel (4)
  kFxaa,         // one sample a pixel, then FXAA (shaders/fxaa.frag.glsl) over the image
  kOff,
};

struct SurfaceStyle {
  // When false nothing of the surface is drawn, not even into the depth buffer: particles on
  // the far side then show through.
  bool visible = true;
  Antialiasing antialiasing = Antialiasing::kMultisample;
  Rgb color{0.72f, 0.72f, 0.70f};
  PhongTerms lighting;
  DirectionalLight light;
  bool operator==(const SurfaceStyle&) const = default;
};

// Heads are GL points: a disc is at most the driver's largest point size (255 pixels on
// llvmpipe), and one whose centre leaves the frame may vanish whole rather than be cut.
enum class ParticleShape {
  kPoints,  // round lit sprites: screen-aligned discs with a soft edge
  kComets,  // a disc with a tail through the last tailLength positions, narrowing and fading to 0
  kTrails,  // a line of constant width through the last tailLength positions
};

// Lum et al. 2002, §3.6: constant size, perspective size, or size varied with local density.
enum class ParticleSizeMode {
  kConstantPixels,  // every disc pixelDiameter pixels across
  kPerspective,     // every disc worldRadius in world units, so nearer ones look larger
  kPerParticle,     // disc i has world radius sizes[i] (e.g. density-adaptive splat sizes)
};

// How particles look, whatever the units of their size: what a setting gives
// (runtime/render/render_settings.h) and the renderer draws alike.
struct ParticleLook {
  ParticleShape shape = ParticleShape::kPoints;
  ParticleSizeMode sizeMode = ParticleSizeMode::kConstantPixels;
  float pixelDiameter = 5.0f;    // kConstantPixels
  float lineWidthPixels = 1.5f;  // kTrails
  // Lum et al. 2002, §3.5: particles are lit with their own terms and light, never the
  // surface's, so they do not blend into it in dark regions; hence the high ambient default.
  PhongTerms lighting{0.45f, 0.55f, 0.3f, 16.0f};
  DirectionalLight light{{0.0f, 0.0f, 1.0f}, {1, 1, 1}};
  // Particles lie on the surface, so each disc's depth is taken this many of its radii nearer
  // the camera than its centre: enough that a disc on a surface tilted up to ~55 degrees from
  // the screen is not cut by it, little enough that particles behind a thin edge stay hidden.
  float depthOffsetRadii = 1.5f;
};

// What the renderer draws: the look, with the perspective radius in world units.
struct ParticleStyle : ParticleLook {
  float worldRadius = 0.01f;  // kPerspective
};

// One frame's particles as parallel spans, all of positions.size() elements except tail. They
// are drawn after the surface, depth-tested against it but not writing depth, and blended in
// array order (they are small and rarely overlap, §3.6).
struct ParticleFrame {
  std::span<const Vec3f> positions;  // world space
  // Unit surface normal at each particle, for its lighting. Empty, or a zero normal, leaves
  // the colour unlit (as given).
  std::span<const Vec3f> normals;
  std::span<const Rgba> colors;  // alpha carries the birth and death fade
  std::span<const float> sizes;  // world radii; read only with ParticleSizeMode::kPerParticle
  // Comets and trails: tail[i * tailLength + j] is particle i's position j frames ago (j = 0 is
  // the newest, normally positions[i]); tails need tailLength >= 2, else comets are plain
  // points and trails draw nothing. A particle younger than tailLength frames repeats its
  // birth position; zero-length segments draw nothing.
  std::span<const Vec3f> tail;
  std::size_t tailLength = 0;
  ParticleStyle style;
};

// The voxels direct volume rendering marches through: RGBA8 (colour and opacity), x fastest;
// voxel (i, j, k) lies at origin + spacing * (i, j, k).
struct VolumeTexture {
  Index3 dims;
  Vec3f origin, spacing;
  std::vector<std::array<std::uint8_t, 4>> voxels;
  // Empty, or per voxel the unit normal as bytes (n + 1) × 127.5 and the shading weight
  // (the gradient's strength, 255 on a boundary) in the fourth byte: each sample is then lit
  // with the surface's Phong terms and light, blended with its unlit colour by that weight,
  // as DVR weights shading by |g| so that homogeneous material, whose normals mean nothing,
  // stays as the transfer function colours it.
  std::vector<std::array<std::uint8_t, 4>> normals;
  // The opacity of a voxel spacing's length of a voxel of stored opacity a is a; a march step
  // of length s takes 1 - (1 - a)^(scale * s / spacing).
  float opacityScale = 1;
  // The length that spacing is: 0, this texture's smallest voxel spacing; a store's context
  // gives its level 0's, so that a surface looks as opaque whichever level draws it.
  float opacitySpacing = 0;
  // March steps per voxel spacing.
  float stepsPerVoxel = 1;

  // Issue 15: windows of finer levels around where the view looks (finest first), stacked
  // along z in one texture of windowDims: window w's voxel (i, j, k) is texel
  // (i, j, zOffset + k), at origin + spacing * (i, j, k). A march sample within a window's
  // voxels (the finest that holds it) is taken from it, and the march there steps by its
  // spacing / stepsPerVoxel; opacity per length stays the whole volume's.
  static constexpr int kMaxWindows = 6;
  struct Window {
    Index3 dims;
    std::int64_t zOffset = 0;
    Vec3f origin, spacing;
  };
  std::vector<Window> windows;
  Index3 windowDims;
  std::vector<std::array<std::uint8_t, 4>> windowVoxels;
  std::vector<std::array<std::uint8_t, 4>> windowNormals;  // empty, or as normals
};

struct FrameScene {
  Mat4 view = Mat4::identity();  // world -> view
  // view -> clip: a perspective projection (Camera::projectionMatrix); the particles' sizes
  // and depth offsets are worked out along rays through the eye.
  Mat4 projection = Mat4::identity();
  Rgb background{0.08f, 0.09f, 0.11f};
  SurfaceStyle surface;
  ParticleFrame particles;
};

// A scene that owns its particle arrays: a copy of one whose spans point into a simulation's,
// so that the simulation can go on to the next frame while this one is drawn (issue 16).
class FrameSnapshot {
 public:
  FrameSnapshot() = default;
  // Not copied: a copy's spans would point into this one's arrays.
  FrameSnapshot(const FrameSnapshot&) = delete;
  FrameSnapshot& operator=(const FrameSnapshot&) = delete;
  // Copies `scene`, its arrays into this snapshot's own (reusing their memory).
  void take(const FrameScene& scene) {
    scene_ = scene;
    ParticleFrame& p = scene_.particles;
    p.positions = copy(p.positions, positions_);
    p.normals = copy(p.normals, normals_);
    p.colors = copy(p.colors, colors_);
    p.sizes = copy(p.sizes, sizes_);
    p.tail = copy(p.tail, tail_);
  }
  const FrameScene& scene() const { return scene_; }

 private:
  template <typename T>
  static std::span<const T> copy(std::span<const T> from, std::vector<T>& to) {
    to.assign(from.begin(), from.end());
    return to;
  }
  FrameScene scene_;
  std::vector<Vec3f> positions_, normals_, tail_;
  std::vector<Rgba> colors_;
  std::vector<float> sizes_;
};

}  // namespace kinvis
