// What an animation needs of a particle system, whatever the particles flow over (a mesh's
// faces or a volume's isosurfaces): advance it, read the particles as spans, fade them.
// ParticleAnimation (runtime/particle_animation.h) works through this alone.
#pragma once

#include <cmath>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "base/vec.h"
#include "runtime/particles/particle_rules.h"

namespace kinvis {

struct StepStatistics {
  double meanDensity = 0;
  std::size_t deathsStarted = 0;  // particles that began fading out this step
  std::size_t births = 0;         // slots reborn this step
  // Wall time of the step's phases, for benchmarks: the neighbour grid (and reordering), the
  // neighbour sums, the velocity rules with the move along the surface (one pass), the
  // density lifetimes.
  double gridSeconds = 0, neighborSeconds = 0, moveSeconds = 0, lifetimeSeconds = 0;
};

// The context of a step that is not part of the rules: where the viewer is, for the front-
// facing density bias.
struct StepView {
  Vec3f eye{0, 0, 10};
  // Pixels a unit of world length spans at distance 1 from the eye (the frame's height over
  // 2 tan(fov / 2)); 0 when there is no frame (a volume's level of detail and view weighting
  // then follow no view).
  float focalPixels = 0;
  // The frustum: unit view direction and up (orthogonal to it), tan of half the vertical field
  // of view, width over height.
  Vec3f forward{0, 0, -1}, up{0, 1, 0};
  float tanHalfFov = 0.36397f, aspect = 1;
  // Whether `point` is inside the frustum widened by `margin` (a share of its half-extents).
  bool sees(Vec3f point, float margin = 0) const {
    const Vec3f d = point - eye;
    const float depth = dot(d, forward);
    if (!(depth > 0)) return false;
    const Vec3f right = cross(forward, up);
    const float h = depth * tanHalfFov * (1 + margin);
    return std::abs(dot(d, up)) <= h && std::abs(dot(d, right)) <= h * aspect;
  }
  // Where `point` falls on the screen: x right and y up, -1 … 1 across the frustum, and its
  // depth along `forward` (x and y are meaningless where depth <= 0).
  struct ScreenPoint {
    float x = 0, y = 0, depth = 0;
  };
  ScreenPoint project(Vec3f point) const {
    const Vec3f d = point - eye;
    const float depth = dot(d, forward);
    return {dot(d, cross(forward, up)) / (depth * tanHalfFov * aspect),
            dot(d, up) / (depth * tanHalfFov), depth};
  }
  // Whether the box [low, high] may reach into that widened frustum: false only when all its
  // corners lie beyond one of the frustum's side planes or behind the eye.
  bool mayContain(Vec3f low, Vec3f high, float margin = 0) const {
    const Vec3f right = cross(forward, up);
    const float t = tanHalfFov * (1 + margin), tx = t * aspect;
    bool behind = true, above = true, below = true, leftOf = true, rightOf = true;
    for (int corner = 0; corner < 8; ++corner) {
      const Vec3f q{corner & 1 ? high.x : low.x, corner & 2 ? high.y : low.y,
                    corner & 4 ? high.z : low.z};
      const Vec3f d = q - eye;
      const float depth = dot(d, forward), y = dot(d, up), x = dot(d, right);
      behind = behind && depth <= 0;
      above = above && y > depth * t;
      below = below && y < -depth * t;
      rightOf = rightOf && x > depth * tx;
      leftOf = leftOf && x < -depth * tx;
    }
    return !(behind || above || below || leftOf || rightOf);
  }
};

// The particles now, one entry per slot in every span; valid until the next step.
struct ParticleState {
  std::span<const Vec3f> position;  // world space
  std::span<const Vec3f> normal;    // unit surface normal (zero where there is none)
  std::span<const Vec3f> velocity;
  std::span<const float> age;                 // seconds since (re)birth
  std::span<const float> density;             // last measured, 1 = uniform
  std::span<const float> curvature;           // |k1|
  std::span<const float> gradientMagnitude;   // |g|; empty on meshes
  std::span<const std::uint32_t> generation;  // births of each slot so far
};

class KineticSystem {
 public:
  virtual ~KineticSystem() = default;
  // One step of dt seconds.
  virtual void advance(float dt, const StepView& view) = 0;
  virtual ParticleState state() const = 0;
  // Opacity of each particle from its birth and death fades, in [0, 1].
  virtual void fadeAlpha(std::span<float> alpha) const = 0;
  // The slot permutation of the last step, or empty (MeshParticleSystem::reordered).
  virtual std::span<const std::uint32_t> reordered() const = 0;
  virtual float spacing() const = 0;  // h, the mean particle spacing, world units
  virtual float speed() const = 0;    // the particles' constant speed, world units per second
  // New rules from the next step on (a viewer's panel); the particles stay where they are.
  virtual void setRules(const RuleSet& rules) = 0;
  // A new particle budget from the next step on (a viewer's slider): the particles with ids
  // below `count` stay where they are, new ones are born where the surface is (fading in as
  // any birth does), and the spacing follows the count. Returns, for each slot, the slot it
  // was before, or -1 for a new particle.
  virtual std::vector<std::int64_t> resize(std::size_t count) = 0;
  // Issue 15: the view expected about half a second ahead (a camera path's coming frames, or
  // a viewer's motion carried on), from the next step until another call; nullopt when the
  // camera is still. A system that streams its data fetches what that view will want early;
  // the others ignore it.
  virtual void expectView(const std::optional<StepView>& view) { (void)view; }
};

}  // namespace kinvis
