// The motion rules of Lum et al. 2002, §3, as parameter structs and small functions over
// spans of a struct-of-arrays particle set. Every function touches only the particles in the
// spans it is given, so the caller chooses the threading (the simulation runs them on TBB
// chunks). Velocities are world-space vectors tangent to the particle's face.
//
// Units. Lengths are relative so that a preset means the same on any mesh and at any particle
// count: speed is in bounding-box diagonals per second, radii in mean particle spacings
// h = sqrt(surface area / particle count). Mixing weights (s, k) are fractions per reference
// step of 1/60 s and are converted for the actual step (stepWeight), so a result does not
// depend on the frame rate.
#pragma once

#include <cstdint>
#include <span>

#include "base/vec.h"

namespace kinvis {

inline constexpr float kReferenceStep = 1.0f / 60.0f;

// A weight w per reference step, applied over dt: 1 - (1 - w)^(dt / reference step).
float stepWeight(float weightPerReferenceStep, float dt);

// §3.1: constant speed. The surface constraint itself is structural on meshes (particles live
// on faces, see surface_walk.h); speed and the neighbourhood size are common to all rules.
struct MotionParams {
  float speed = 0.06f;          // bounding-box diagonals per second
  float neighborRadius = 2.5f;  // mean particle spacings h
};

// §4's baseline, "the random motion of the particles": the heading turns by a random angle.
struct RandomRule {
  bool enabled = false;
  float wander = 3.0f;  // heading diffusion, radians per sqrt(second)
};

// §3.2: v' = v(1 - s·cm) + vc·s·cm, vc the first principal direction with its sign chosen to
// agree with v. cm is the direction's confidence, (|k1| - |k2|) / (|k1| + |k2|) in [0, 1]: 1 on
// a cylinder, 0 at umbilics and flat points where the direction is undefined (the paper's
// §6 limitation), so particles there keep their heading.
struct CurvatureRule {
  bool enabled = true;
  float s = 0.25f;  // scale factor per reference step, in [0, 1]
};

// §3.3 flocking: v' = (1 - k)v + k·vf, vf the neighbours' velocities averaged with weights
// (1 - d/R)², projected into the particle's tangent plane.
struct FlockRule {
  bool enabled = false;
  float k = 0.15f;  // per reference step, in [0, 1]
};

// §3.3 preferred direction ("water"): v' = (1 - k)v + k·d, d projected onto the surface.
struct PreferredDirectionRule {
  bool enabled = false;
  float k = 0.1f;             // per reference step, in [0, 1]
  Vec3f direction{0, -1, 0};  // world space; normalised when used
};

// §3.4 magnetic repulsion: F = Σ (p - pj)/|p - pj| · (h/|p - pj|)² over neighbours within the
// radius, |F| clamped to maxForce, then P += c·F·h·dt along the surface.
struct RepulsionRule {
  bool enabled = true;
  float c = 4.0f;         // mean particle spacings per second at unit force
  float maxForce = 6.0f;  // clamp on |F| (dimensionless)
};

// §3.4 density lifetimes: density is a kernel sum (1 - d²/R²)² normalised so that a uniform
// distribution reads 1. Particles reporting more than deathFactor × the mean and older than
// minAge fade out and are reborn, as many as died, where density is below the mean.
struct DensityRule {
  bool enabled = true;
  float deathFactor = 2.0f;    // × mean density ("about twice", §3.4)
  float minAge = 0.5f;         // seconds; Treue et al.: ≥ 125 ms for structure from motion
  float fadeTime = 0.15f;      // seconds of fade-in at birth and fade-out at death (≥ 120 ms)
  float curvatureBias = 0.0f;  // density reported lower at high curvature: ÷ (1 + b·|k1|/median)
  float frontBias = 0.0f;      // density reported lower where the surface faces the viewer
  int candidates = 8;          // rebirth positions tried; the sparsest is kept
};

// §3.1 for volumes (issue 4): how particles keep to the surfaces of interest inside a scalar
// volume, where no mesh holds them. Only VolumeParticleSystem reads these.
struct VolumeRule {
  // The velocity's component along the gradient is removed with weight min(|g| / strong, 1)
  // (applyGradientConstraint); strong is this multiple of the median |g| at the particles when
  // they were seeded, so the setting means the same for any data's units.
  float strongGradient = 0.5f;
  // The pull back to the isosurface each particle was born on (surfacePull): the share of the
  // distance closed per reference step, in [0, 1].
  float pull = 0.2f;
  // Density reported higher in transparent regions (issue 4), so particles gather where the
  // data is opaque: the density is divided by max(1 - b + b·opacity, 0.05).
  float opacityBias = 1.0f;
  // Bricks are requested where the particles will be this many seconds ahead along their
  // motion, besides where they are.
  float lookAheadSeconds = 0.5f;
  // The finest level the particles sample; -1 picks the finest whose opaque bricks fit half
  // the cache budget (VolumeParticleSystem::autoLevel) for seeding, and lets the view choose
  // finer levels where the camera is near (lodPixelError).
  int level = -1;
  // Issue 15, level of detail from the view: a particle samples the coarsest level whose voxel
  // projects to at most this many pixels where it is (never finer than `level` when that is
  // given, 0 otherwise), as far as the cache budget holds the bricks: nearest the camera first,
  // the rest a level coarser in turn. 0 turns it off (one level everywhere).
  float lodPixelError = 1.0f;
  // Issue 15, particles where they are seen: the density the density rule compares is per
  // screen area, the density times ((its distance / the particles' mean distance)²) raised to
  // this weight, so far particles die first and rebirths prefer near places; a particle out of
  // view (the frustum widened by a tenth) past its minimum age fades out and is reborn in view
  // (a rebirth tries up to 16 places a candidate there), unless the last rebirths found no
  // place in view. 0: density per world area and no view, as on meshes.
  float viewWeight = 1.0f;
  // Issue 15, surfaces facing the camera: under a view, a particle on a back face (a surface
  // the view's rays leave rather than enter, behind the front of a solid, seen only through
  // the gaps between the front's particles) reports its density 1 / this times as high, so it
  // dies first and rebirths go elsewhere: at a tenth, a ball's far hemisphere keeps about a
  // third of the share it has without (VolumeParticlesTest.BackFacesLose…). The weight comes
  // in over facings from -0.2 to 0 (the cosine between the surface's normal and the way to
  // the eye), so silhouettes keep their particles. Which side of an isosurface is the front
  // is learnt from the particles the view sees in front. 1: no preference.
  float backFaceWeight = 0.1f;
};

struct RuleSet {
  MotionParams motion;
  RandomRule random;
  CurvatureRule curvature;
  FlockRule flock;
  PreferredDirectionRule preferred;
  RepulsionRule repulsion;
  DensityRule density;
  VolumeRule volume;
};

// Turns each heading within its tangent plane by a random angle 2·atan(angle·u/2), u bell-shaped
// with unit variance (so about angle·u for small steps), from a counter-based generator keyed
// by particle id and step.
void applyRandomMotion(std::span<Vec3f> velocity, std::span<const Vec3f> normal,
                       std::span<const std::uint32_t> ids, float angle, std::uint64_t seed,
                       std::uint64_t step);

// §3.2. direction: unit principal directions in the tangent plane (any sign); confidence in
// [0, 1]; weight = stepWeight(s, dt). vc is scaled to `speed`, the particles' constant speed,
// before mixing.
void applyCurvatureFollowing(std::span<Vec3f> velocity, std::span<const Vec3f> direction,
                             std::span<const float> confidence, float weight, float speed);

// §3.3. flockVelocity: the neighbours' weighted mean velocity (zero when alone). It may stick
// out of the tangent plane (neighbours move in their own planes): the blend is linear, as is
// every rule after it, so renormalizeSpeed's projection at the end takes the normal part off
// exactly as projecting vf first would.
void applyFlocking(std::span<Vec3f> velocity, std::span<const Vec3f> flockVelocity, float weight);

// §3.3. d is projected onto each tangent plane and scaled by `speed`, the particles' constant
// speed: the pull is speed·|d_tangent|, weaker where the surface faces along d.
void applyPreferredDirection(std::span<Vec3f> velocity, std::span<const Vec3f> normal,
                             Vec3f direction, float weight, float speed);

// §3.1: "after every iteration, velocities are normalized to have constant magnitude". A
// velocity that the rules cancelled to zero keeps its previous heading.
void renormalizeSpeed(std::span<Vec3f> velocity, std::span<const Vec3f> previous,
                      std::span<const Vec3f> normal, float speed);

// §3.1 for volumes: a particle keeps to the surfaces of interest by losing its velocity's
// component along the scalar gradient g, in proportion to the gradient's magnitude:
// v' = v - w (ĝ·v) ĝ with ĝ = g / |g| and w = min(|g| / strongGradient, 1). Where the
// gradient is strong the motion is tangent to the isosurface; where it vanishes (no surface)
// the particle moves freely. Speed is renormalised afterwards by the caller.
void applyGradientConstraint(std::span<Vec3f> velocity, std::span<const Vec3f> gradient,
                             float strongGradient);

// The gentle pull back to the surface a particle started on, so that it does not drift off
// it over long runs: a damped Newton step towards the isosurface `target` of the scalar,
// displacement = -strength (s - target) g / |g|² (zero where |g|² < minGradient²). With
// strength 1 a linear field is reached in one step.
Vec3f surfacePull(float scalar, Vec3f gradient, float target, float strength, float minGradient);

}  // namespace kinvis
