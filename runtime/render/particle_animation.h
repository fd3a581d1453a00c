// One `kinvis render` animation, without GL: a particle system (over a mesh or a volume), the
// camera path, particle colours and the history comets and trails draw, advanced frame by
// frame into a FrameScene that runtime/gl/renderer.h turns into pixels. Frame k depends only on
// the settings (seed included) and the system, never on timing or thread count.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "runtime/particles/kinetic_system.h"
#include "runtime/render/camera.h"
#include "runtime/render/camera_path.h"
#include "runtime/render/frame_scene.h"
#include "runtime/render/particle_color.h"
#include "runtime/render/render_settings.h"
#include "runtime/surface/mesh_curvature.h"
#include "runtime/surface/surface_mesh.h"

namespace kinvis {

// What the camera frames: points of the data (at most kFramingPoints, evenly taken), and which
// way is up for it.
struct Framing {
  static constexpr std::size_t kFramingPoints = 20000;
  std::vector<Vec3f> points;
  // The data's own up axis, what camera.up auto means: +y for meshes (the convention of mesh
  // formats and modelling tools), +z for volumes (the slice axis of CT and MRI).
  Vec3f up{0, 1, 0};
};
// A mesh's vertices, +y up.
Framing framingOf(const SurfaceMesh& mesh);
// A point set (e.g. a volume's particles once seeded on its opaque surfaces).
Framing framingOf(std::span<const Vec3f> points, Vec3f up);
// Where the camera looks from settings.camera's azimuth, elevation and roll about `up`: the unit
// vector towards the eye, the screen's up and right (world space).
struct ViewBasis {
  Vec3f towardEye, screenUp, screenRight;
};
ViewBasis viewBasis(const CameraSettings& camera, Vec3f up);

// The camera a render starts from: looking at the framing's points from settings.camera's
// azimuth, elevation and roll about its up axis, fitted to them over the whole turntable (or,
// with camera.distance, that far from camera.target).
Camera framingCamera(const RenderSettings& settings, const Framing& framing);

// Issue 12: defaults that look the same on any data and any frame size. A disc is the frame's
// height / 150 pixels across (4.8 at 720 lines; at least 3), and there are as many particles as
// cover kCoveredShare of the surface's area on screen with discs (and their tails, as long as
// the automatic tail: comets and trails get fewer particles): the surface's projected area
// taken as a quarter of its area (Cauchy's formula, exact on average for convex bodies) at the
// camera's distance, half of the particles facing the camera. Clamped to [kFewest, kMost].
// Where the particles keep a density per screen area (a volume's, rules.volume.viewWeight > 0),
// only the surface on screen counts: its projected area at most the frame's, so a camera
// close to a large surface does not take the most particles for what lies off screen.
struct AutoParticles {
  static constexpr double kCoveredShare = 0.15;
  static constexpr int kFewest = 200, kMost = 200000;
  int count = 0;
  float pixelDiameter = 0;
};
enum class DensityPer { kWorldArea, kScreenArea };
AutoParticles autoParticleDefaults(const RenderSettings& settings, const Camera& camera,
                                   double surfaceArea, DensityPer per = DensityPer::kWorldArea);
// The automatic disc diameter for a frame `height` pixels tall.
float autoPixelDiameter(int height);
// `settings` with output.particles and particles.pixel_size filled in where they are 0 (auto),
// for a surface of `surfaceArea` (world units²) framed by `framing`.
RenderSettings withAutoParticles(RenderSettings settings, const Framing& framing,
                                 double surfaceArea, DensityPer per = DensityPer::kWorldArea);

// The 2-98 % percentiles of |k1| over the vertices: the colour range of a mesh.
ScalarRange curvatureRange(const VertexCurvature& curvature);

class ParticleAnimation {
 public:
  // `system` must outlive the animation and be used by nothing else meanwhile. An automatic
  // disc size (particles.pixel_size 0) and tail length (output.tail_frames 0) are resolved,
  // the tail from the system's speed and the camera. With
  // settings.colorAutoRange, `colorRange` is the scalar's colour range; when it is null, the
  // percentiles of the chosen scalar over the particles at the first frame are taken.
  ParticleAnimation(KineticSystem& system, const RenderSettings& settings, Framing framing,
                    std::optional<ScalarRange> colorRange);

  // Simulates output.warmupSeconds before the first frame.
  void warmUp();
  // Simulates one frame's steps and updates colours, history and camera.
  void advanceFrame();

  // A viewer's camera and window size from now on (the particles' colours, history and state
  // stay); a render never calls this.
  void setView(const CameraSettings& camera, int width, int height);
  // A viewer's change of settings in place: colours, shapes, sizes, lighting, the surface, the
  // frame rate, the camera and tails, from the next frame (the colours at once). The particles'
  // colour range is kept unless the scalar coloured by or the automatic range changed (then
  // taken from the particles), and their trails unless the shape or the tail length did.
  // Automatic disc sizes and tails (0) are resolved as the constructor does.
  void changeSettings(const RenderSettings& settings);
  // The system's slots changed (KineticSystem::resize): `from` as it returned. Colours and
  // trails follow the particles that stayed; new ones start theirs.
  void followResize(std::span<const std::int64_t> from);
  // Issue 15: the camera follows `path` from the next frame on, the k-th frame after this call
  // at the path's frame k (its
  // keyframes that frame the data resolved against this animation's framing). A system that
  // streams is told each step where the path's camera will be kPrefetchSeconds later (a
  // horizon that grows a frame a frame from the motion's start up to that); without a path,
  // where the camera's motion over the last frame carries it by then.
  void setCameraPath(CameraPath path);
  const std::optional<CameraPath>& cameraPath() const { return path_; }
  static constexpr double kPrefetchSeconds = 0.5;
  // settings.camera with the distance and target the framing gives where camera.distance is 0.
  CameraSettings resolvedCamera(const CameraSettings& camera) const;
  // The framing the camera fits (camera.distance 0) and a viewer's fit and views start from.
  const Framing& framing() const { return framing_; }

  // The current frame; its spans stay valid until the next advanceFrame().
  FrameScene scene() const;
  const Camera& camera() const { return camera_; }
  // The settings given, with output.tail_frames resolved when it was automatic (0).
  const RenderSettings& settings() const { return settings_; }
  int frameIndex() const { return frame_; }
  const KineticSystem& system() const { return *system_; }
  // Seconds of simulation per step.
  float stepSeconds() const { return dt_; }

 private:
  void step();
  // dt_ and colorRules_ (the surface colour filled in, not the range) from settings_.
  void takeStepAndColors();
  void updateCamera();
  // What a step sees from `camera` at the settings' frame size.
  StepView stepView(const Camera& camera) const;
  // The camera kPrefetchSeconds ahead, or nullopt when it is still.
  std::optional<Camera> aheadCamera() const;
  void updateAppearance();
  void recordHistory();
  std::span<const float> colorScalar(const ParticleState& state) const;

  KineticSystem* system_;
  RenderSettings settings_;
  Framing framing_;
  ColorRules colorRules_;  // settings_.color with the surface colour and the scalar range filled in
  bool rangePending_ = false;  // colorRules_.scalar.range still to be taken from the particles
  Camera camera_;
  Camera baseCamera_;
  std::optional<CameraPath> path_;
  int pathStart_ = 0;  // the animation's frame at the path's frame 0
  // Without a path: the camera's settings at this frame and at the one before.
  std::optional<CameraSettings> settingsNow_, settingsBefore_;
  // Frames in a row over which the viewer's camera has moved (0: still), for the horizon.
  int movingFrames_ = 0;
  float dt_ = 1.0f / 60;
  int frame_ = -1;  // no frame simulated yet
  std::vector<Rgba> colors_;
  std::vector<float> alpha_, sizes_;
  std::vector<Vec3f> history_;  // ring: history_[i * T + slot]
  std::vector<Vec3f> tail_;     // tail_[i * T + j], j frames ago
  std::vector<std::uint32_t> historyGeneration_;
  int historyHead_ = 0, historyFilled_ = 0;
};

}  // namespace kinvis
