// One `kinvis render` animation of a mesh, without GL: the particle system, the camera path,
// particle colours and the history comets and trails draw, advanced frame by frame into a
// FrameScene that runtime/gl/renderer.h turns into pixels. Frame k depends only on the
// settings (seed included), never on timing or thread count.
#pragma once

#include <cstdint>
#include <vector>

#include "runtime/camera.h"
#include "runtime/frame_scene.h"
#include "runtime/mesh_curvature.h"
#include "runtime/mesh_particles.h"
#include "runtime/render_settings.h"
#include "runtime/surface_mesh.h"

namespace kinvis {

class MeshAnimation {
 public:
  // mesh and curvature must outlive the animation.
  MeshAnimation(const SurfaceMesh& mesh, const VertexCurvature& curvature,
                const RenderSettings& settings);

  // Simulates output.warmupSeconds before the first frame.
  void warmUp();
  // Simulates one frame's steps and updates colours, history and camera.
  void advanceFrame();

  // The current frame; its spans stay valid until the next advanceFrame().
  FrameScene scene() const;
  const Camera& camera() const { return camera_; }
  int frameIndex() const { return frame_; }
  const MeshParticleSystem& system() const { return system_; }
  // Seconds of simulation per step.
  float stepSeconds() const { return dt_; }

 private:
  void step();
  void updateCamera();
  void updateAppearance();
  void recordHistory();

  const SurfaceMesh* mesh_;
  RenderSettings settings_;
  ColorRules colorRules_;  // settings_.color with the surface colour and the scalar range filled in
  MeshParticleSystem system_;
  Camera camera_;
  Camera baseCamera_;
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
