// Draws a FrameScene (runtime/frame_scene.h) offscreen and reads the picture back: the surface
// with two-sided Phong shading, then the particles as lit soft discs, comets or trails,
// depth-tested against the surface and blended by their alpha. The surface and the tails are
// anti-aliased as the frame's SurfaceStyle::antialiasing says: multisampled and resolved (the
// default), drawn one sample a pixel and smoothed by FXAA, or neither; the discs, which
// fade their own edges, and the volume are drawn after that, one sample a pixel (issue 16: on
// the software renderer that made a frame of 100 000 discs four times cheaper).
// Needs a current OpenGL 3.3+ core context (HeadlessContext, or a window's) for its whole life.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "base/vec.h"
#include "formats/image.h"
#include "runtime/render/frame_scene.h"
#include "runtime/surface/surface_mesh.h"

namespace kinvis {

class Renderer {
 public:
  // A width x height target with `msaaSamples` samples per pixel for the surface and tails
  // (clamped to what the driver allows; 0 or 1 means no multisampling). Throws GraphicsError when
  // the framebuffer cannot be made, e.g. a size beyond GL_MAX_RENDERBUFFER_SIZE.
  Renderer(int width, int height, int msaaSamples = 4);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  int width() const;
  int height() const;
  int samples() const;  // what the framebuffer got, after clamping
  // What a frame asking for `requested` gets: kMultisample without samples is kOff.
  Antialiasing antialiasing(Antialiasing requested) const;

  // Uploads the mesh once; frames then draw it without copying. Replaces any earlier surface.
  void setSurface(const SurfaceMesh& mesh);
  void setSurface(std::span<const Vec3f> positions, std::span<const Vec3f> vertexNormals,
                  std::span<const std::array<std::uint32_t, 3>> triangles);
  void clearSurface();

  // Uploads the voxels as a 3D texture; frames then ray-march them over the surface and the
  // particles (composited by depth). Throws GraphicsError when they exceed the driver's 3D
  // texture size or memory.
  void setVolume(const VolumeTexture& volume);
  // The volume's windows alone (its whole level as uploaded before), as they follow the view.
  void setVolumeWindows(const VolumeTexture& volume);
  void clearVolume();

  // Renders one frame into `image` (resized to width x height; RGBA8, top row first, alpha 255).
  // The particle spans are uploaded afresh each call (orphaning the previous buffers, so the
  // driver need not wait for the last frame), which keeps 1M particles a frame workable.
  // Throws GraphicsError when the driver runs out of memory.
  void render(const FrameScene& scene, Image& image);
  Image render(const FrameScene& scene);

  // The two halves of render(), for a window: draw() renders the frame into the renderer's own
  // target; present() then copies it to the current context's default framebuffer (a window),
  // scaled to windowWidth x windowHeight, and readBack() into an image. Throw as render().
  void draw(const FrameScene& scene);
  void present(int windowWidth, int windowHeight);
  void readBack(Image& image);
  // The window depth in [0, 1) of the last drawn frame at pixel (x, y), top row 0; nullopt
  // where only the background was drawn or outside the frame (picking).
  std::optional<float> depthAt(int x, int y);
  // A new target size, keeping the surface, the volume and the sample count.
  void resize(int width, int height);
  // Whether the last frame copied the surface's pixels kept from an earlier one instead of
  // drawing it: a frame without tails whose camera, background, surface style, mesh and size
  // are those of the frame before it (a still view) draws the surface once and then reuses it.
  // The frames are the same, byte for byte.
  bool reusedSurface() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace kinvis
