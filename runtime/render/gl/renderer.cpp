#include "runtime/render/gl/renderer.h"

#include <epoxy/gl.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <vector>

#include "base/check.h"
#include "runtime/render/gl/graphics_error.h"
#include "runtime/render/gl/shader_program.h"

namespace kinvis {
namespace {

static_assert(sizeof(Vec3f) == 3 * sizeof(float), "Vec3f spans are uploaded as packed floats");
static_assert(sizeof(Rgba) == 4 * sizeof(float), "Rgba spans are uploaded as packed floats");

// Owners of one GL object name each, so an exception halfway through setup leaks nothing.
struct Buffer {
  GLuint id = 0;
  // Binding creates the object behind the name (and a tiny store), so it can be attached to a
  // buffer texture even in a frame that uploads nothing to it.
  Buffer() {
    glGenBuffers(1, &id);
    glBindBuffer(GL_COPY_WRITE_BUFFER, id);
    glBufferData(GL_COPY_WRITE_BUFFER, 16, nullptr, GL_STREAM_DRAW);
    glBindBuffer(GL_COPY_WRITE_BUFFER, 0);
  }
  ~Buffer() { glDeleteBuffers(1, &id); }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
};
struct VertexArray {
  GLuint id = 0;
  VertexArray() { glGenVertexArrays(1, &id); }
  ~VertexArray() { glDeleteVertexArrays(1, &id); }
  VertexArray(const VertexArray&) = delete;
  VertexArray& operator=(const VertexArray&) = delete;
};
struct Renderbuffer {
  GLuint id = 0;
  Renderbuffer() { glGenRenderbuffers(1, &id); }
  ~Renderbuffer() { glDeleteRenderbuffers(1, &id); }
  Renderbuffer(const Renderbuffer&) = delete;
  Renderbuffer& operator=(const Renderbuffer&) = delete;
};
struct Texture {
  GLuint id = 0;
  Texture() { glGenTextures(1, &id); }
  ~Texture() { glDeleteTextures(1, &id); }
  Texture(const Texture&) = delete;
  Texture& operator=(const Texture&) = delete;
};
struct Framebuffer {
  GLuint id = 0;
  Framebuffer() { glGenFramebuffers(1, &id); }
  ~Framebuffer() { glDeleteFramebuffers(1, &id); }
  Framebuffer(const Framebuffer&) = delete;
  Framebuffer& operator=(const Framebuffer&) = delete;
};

std::string glErrorName(GLenum error) {
  switch (error) {
    case GL_INVALID_ENUM:
      return "GL_INVALID_ENUM";
    case GL_INVALID_VALUE:
      return "GL_INVALID_VALUE";
    case GL_INVALID_OPERATION:
      return "GL_INVALID_OPERATION";
    case GL_INVALID_FRAMEBUFFER_OPERATION:
      return "GL_INVALID_FRAMEBUFFER_OPERATION";
    case GL_OUT_OF_MEMORY:
      return "GL_OUT_OF_MEMORY";
    default:
      return "GL error " + std::to_string(error);
  }
}

void throwOnGlError(const char* during) {
  const GLenum error = glGetError();
  if (error == GL_NO_ERROR) return;
  while (glGetError() != GL_NO_ERROR) {
  }
  if (error == GL_OUT_OF_MEMORY)
    throw GraphicsError(std::string("out of graphics memory while ") + during, {},
                        "render fewer particles or a smaller frame");
  throw GraphicsError(std::string("OpenGL reported ") + glErrorName(error) + " while " + during);
}

// Re-specifying the whole store each frame orphans the previous one: the driver may still be
// reading it for the last frame and hands out fresh memory instead of stalling.
void upload(const Buffer& buffer, const void* data, std::size_t bytes) {
  glBindBuffer(GL_ARRAY_BUFFER, buffer.id);
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(bytes), data, GL_STREAM_DRAW);
}

// Attribute `location` reads `components` tightly packed floats per vertex from `buffer`.
void floatAttribute(GLuint location, const Buffer& buffer, int components) {
  glBindBuffer(GL_ARRAY_BUFFER, buffer.id);
  glEnableVertexAttribArray(location);
  glVertexAttribPointer(location, components, GL_FLOAT, GL_FALSE, 0, nullptr);
}

// The inverse transpose of the upper 3x3 (its cofactor matrix over the determinant), which
// carries normals correctly even if the view matrix scales.
std::array<float, 9> normalMatrix(const Mat4& m) {
  const auto a = [&](int row, int column) { return m(row, column); };
  std::array<float, 9> cofactor;  // column-major
  for (int row = 0; row < 3; ++row)
    for (int column = 0; column < 3; ++column) {
      const int r0 = (row + 1) % 3, r1 = (row + 2) % 3;
      const int c0 = (column + 1) % 3, c1 = (column + 2) % 3;
      cofactor[static_cast<std::size_t>(column * 3 + row)] =
          a(r0, c0) * a(r1, c1) - a(r0, c1) * a(r1, c0);
    }
  const float determinant = a(0, 0) * cofactor[0] + a(0, 1) * cofactor[3] + a(0, 2) * cofactor[6];
  KINVIS_CHECK(determinant != 0.0f);
  for (float& value : cofactor) value /= determinant;
  return cofactor;
}

Vec3f unitOrHeadlight(Vec3f direction) {
  const Vec3f unit = normalize(direction);
  return unit == Vec3f{} ? Vec3f{0, 0, 1} : unit;
}

int sizeModeIndex(ParticleSizeMode mode) {
  switch (mode) {
    case ParticleSizeMode::kConstantPixels:
      return 0;
    case ParticleSizeMode::kPerspective:
      return 1;
    case ParticleSizeMode::kPerParticle:
      return 2;
  }
  return 0;
}

}  // namespace

struct Renderer::State {
  int width = 0, height = 0, samples = 0;

  // Surfaces and tails are drawn multisampled, then resolved, colour and depth, into the
  // single-sample target, where the discs and the volume are drawn (issue 16): a disc's edge
  // is faded in its shader, so multisampling it only multiplied the software renderer's work.
  Framebuffer multisampleTarget, resolveTarget, depthTarget;
  Renderbuffer multisampleColor, multisampleDepth, resolveColor, resolveDepth;
  Texture sceneDepth;  // the frame's depth, resolved, for the volume pass
  // FXAA: the surface and tails drawn one sample a pixel into surfaceColor (with the resolve
  // target's depth), then filtered into the resolve target.
  Framebuffer surfaceTarget;
  Texture surfaceColor;
  // The surface's pixels, colour and depth, as the last frame without tails left them after
  // its surface pass (resolved or filtered): a frame that would draw the same surface (the
  // same SurfacePass) copies them instead of drawing it again. Kept once two frames in a row
  // had the same pass, so that a moving camera pays no copy; `surfaceGeneration` changes with
  // the mesh and the targets, so neither matches an older pass.
  struct SurfacePass {
    std::array<float, 16> view, projection;
    Rgb background;
    SurfaceStyle style;
    std::uint64_t generation = 0;
    bool operator==(const SurfacePass&) const = default;
  };
  Framebuffer cachedSurfaceTarget;
  Renderbuffer cachedSurfaceColor, cachedSurfaceDepth;
  std::optional<SurfacePass> cachedSurface, lastSurface;
  std::uint64_t surfaceGeneration = 0;
  bool reusedSurface = false;

  ShaderProgram surfaceProgram{"surface.vert.glsl", "surface.frag.glsl"};
  ShaderProgram pointProgram{"particle.vert.glsl", "particle.frag.glsl"};
  ShaderProgram tailProgram{"tail.vert.glsl", "tail.frag.glsl"};
  ShaderProgram volumeProgram{"fullscreen.vert.glsl", "volume.frag.glsl"};
  ShaderProgram fxaaProgram{"fullscreen.vert.glsl", "fxaa.frag.glsl"};

  VertexArray fullscreenArray;
  Texture volumeVoxels;
  Texture volumeNormals;
  bool hasVolume = false, volumeShaded = false;
  Vec3f volumeMin, volumeMax, volumeTextureScale, volumeTextureOffset;
  float volumeStep = 1, volumeOpacityExponent = 1, volumeSpacing = 1, volumeOpacityScale = 1,
        volumeStepsPerVoxel = 1;
  // The windows of finer levels (VolumeTexture::windows), as the shader's uniform arrays.
  Texture windowVoxels;
  Texture windowNormals;
  int windowCount = 0;
  std::vector<Vec3f> windowMin, windowMax, windowScale, windowOffset;
  std::vector<float> windowStep, windowExponent, windowBlend;
  std::vector<Vec3f> windowBlendMin, windowBlendMax, windowSpacing;
  Texture windowOccupancy;
  // The same for the whole volume, in a texture of its own.
  Texture wholeOccupancy;
  std::array<int, 3> wholeBlocks{1, 1, 1};
  Vec3f wholeSpacing;
  std::vector<std::array<int, 3>> windowBlocks;
  std::vector<int> windowBlockZ;

  VertexArray surfaceArray;
  Buffer surfacePositions, surfaceNormals, surfaceIndices;
  GLsizei surfaceIndexCount = 0;

  VertexArray pointArray, tailArray;
  Buffer particlePositions, particleNormals, particleColors, particleSizes, particleTail;
  // The tail shader reads the particle buffers through these rather than as attributes.
  Texture tailTexture, colorTexture, normalTexture, radiusTexture;

  std::vector<std::uint8_t> readback;

  void createTargets(int requestedSamples);
  void drawSurface(const FrameScene& scene, const std::array<float, 9>& normalFromWorld);
  void uploadParticles(const ParticleFrame& particles, bool withTail);
  void setParticleUniforms(const ShaderProgram& program, const FrameScene& scene,
                           const std::array<float, 9>& normalFromWorld);
  void drawPoints(const FrameScene& scene, const std::array<float, 9>& normalFromWorld);
  void drawTails(const FrameScene& scene, const std::array<float, 9>& normalFromWorld);
  void drawVolume(const FrameScene& scene);
  void filterSurface();
  void uploadOccupancy(const VolumeTexture& volume);
  void uploadWholeOccupancy(const VolumeTexture& volume);
};

void Renderer::State::createTargets(int requestedSamples) {
  GLint maxSize = 0, maxSamples = 0;
  glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE, &maxSize);
  glGetIntegerv(GL_MAX_SAMPLES, &maxSamples);
  if (width > maxSize || height > maxSize)
    throw GraphicsError("a " + std::to_string(width) + "x" + std::to_string(height) +
                            " frame exceeds the driver's largest framebuffer (" +
                            std::to_string(maxSize) + " pixels a side)",
                        {}, "render a smaller frame");
  samples = requestedSamples <= 1 ? 0 : std::min(requestedSamples, static_cast<int>(maxSamples));

  glBindRenderbuffer(GL_RENDERBUFFER, multisampleColor.id);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples, GL_RGBA8, width, height);
  glBindRenderbuffer(GL_RENDERBUFFER, multisampleDepth.id);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples, GL_DEPTH_COMPONENT24, width, height);
  glBindFramebuffer(GL_FRAMEBUFFER, multisampleTarget.id);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER,
                            multisampleColor.id);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER,
                            multisampleDepth.id);
  const GLenum drawStatus = glCheckFramebufferStatus(GL_FRAMEBUFFER);

  glBindRenderbuffer(GL_RENDERBUFFER, resolveColor.id);
  glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
  glBindFramebuffer(GL_FRAMEBUFFER, resolveTarget.id);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, resolveColor.id);
  glBindRenderbuffer(GL_RENDERBUFFER, resolveDepth.id);
  glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, width, height);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, resolveDepth.id);
  const GLenum resolveStatus = glCheckFramebufferStatus(GL_FRAMEBUFFER);

  glBindRenderbuffer(GL_RENDERBUFFER, cachedSurfaceColor.id);
  glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
  glBindFramebuffer(GL_FRAMEBUFFER, cachedSurfaceTarget.id);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER,
                            cachedSurfaceColor.id);
  glBindRenderbuffer(GL_RENDERBUFFER, cachedSurfaceDepth.id);
  glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, width, height);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER,
                            cachedSurfaceDepth.id);
  const GLenum cacheStatus = glCheckFramebufferStatus(GL_FRAMEBUFFER);
  ++surfaceGeneration;

  glBindTexture(GL_TEXTURE_2D, surfaceColor.id);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA8, width, height, 0, GL_RGBA, GL_UNSIGNED_BYTE, nullptr);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  glBindTexture(GL_TEXTURE_2D, 0);
  glBindFramebuffer(GL_FRAMEBUFFER, surfaceTarget.id);
  glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, surfaceColor.id, 0);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, resolveDepth.id);
  const GLenum surfaceStatus = glCheckFramebufferStatus(GL_FRAMEBUFFER);

  glBindTexture(GL_TEXTURE_2D, sceneDepth.id);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_DEPTH_COMPONENT24, width, height, 0, GL_DEPTH_COMPONENT,
               GL_UNSIGNED_INT, nullptr);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  glBindTexture(GL_TEXTURE_2D, 0);
  glBindFramebuffer(GL_FRAMEBUFFER, depthTarget.id);
  glFramebufferTexture2D(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_TEXTURE_2D, sceneDepth.id, 0);
  glDrawBuffer(GL_NONE);
  glReadBuffer(GL_NONE);
  const GLenum depthStatus = glCheckFramebufferStatus(GL_FRAMEBUFFER);
  throwOnGlError("creating the framebuffer");
  if (depthStatus != GL_FRAMEBUFFER_COMPLETE)
    throw GraphicsError("the driver cannot make a " + std::to_string(width) + "x" +
                        std::to_string(height) + " depth texture");
  if (surfaceStatus != GL_FRAMEBUFFER_COMPLETE)
    throw GraphicsError("the driver cannot make a " + std::to_string(width) + "x" +
                        std::to_string(height) + " RGBA8 texture target for FXAA");
  if (drawStatus != GL_FRAMEBUFFER_COMPLETE || resolveStatus != GL_FRAMEBUFFER_COMPLETE ||
      cacheStatus != GL_FRAMEBUFFER_COMPLETE)
    throw GraphicsError("the driver cannot make a " + std::to_string(width) + "x" +
                        std::to_string(height) + " RGBA8 framebuffer with " +
                        std::to_string(samples) + " samples");
}

void Renderer::State::drawSurface(const FrameScene& scene,
                                  const std::array<float, 9>& normalFromWorld) {
  const SurfaceStyle& style = scene.surface;
  const ShaderProgram& program = surfaceProgram;
  glUseProgram(program.id());
  glUniformMatrix4fv(program.uniform("viewFromWorld"), 1, GL_FALSE, scene.view.m.data());
  glUniformMatrix3fv(program.uniform("viewNormalFromWorld"), 1, GL_FALSE, normalFromWorld.data());
  glUniformMatrix4fv(program.uniform("clipFromView"), 1, GL_FALSE, scene.projection.m.data());
  glUniform3fv(program.uniform("surfaceColor"), 1, style.color.data());
  glUniform4f(program.uniform("phongTerms"), style.lighting.ambient, style.lighting.diffuse,
              style.lighting.specular, style.lighting.shininess);
  const Vec3f light = unitOrHeadlight(style.light.towardLight);
  glUniform3f(program.uniform("towardLight"), light.x, light.y, light.z);
  glUniform3fv(program.uniform("lightColor"), 1, style.light.color.data());

  glDisable(GL_BLEND);
  glDepthMask(GL_TRUE);
  glDepthFunc(GL_LESS);
  // Pushes the surface slightly back so particles lying exactly on it win the depth test; the
  // slope term covers faces seen at a grazing angle.
  glEnable(GL_POLYGON_OFFSET_FILL);
  glPolygonOffset(1.0f, 2.0f);
  glBindVertexArray(surfaceArray.id);
  glDrawElements(GL_TRIANGLES, surfaceIndexCount, GL_UNSIGNED_INT, nullptr);
  glDisable(GL_POLYGON_OFFSET_FILL);
}

void Renderer::State::uploadParticles(const ParticleFrame& particles, bool withTail) {
  const std::size_t count = particles.positions.size();
  upload(particlePositions, particles.positions.data(), count * sizeof(Vec3f));
  upload(particleColors, particles.colors.data(), count * sizeof(Rgba));
  if (!particles.normals.empty())
    upload(particleNormals, particles.normals.data(), count * sizeof(Vec3f));
  if (particles.style.sizeMode == ParticleSizeMode::kPerParticle)
    upload(particleSizes, particles.sizes.data(), count * sizeof(float));
  if (withTail) upload(particleTail, particles.tail.data(), particles.tail.size() * sizeof(Vec3f));
  throwOnGlError("uploading particles");
}

void Renderer::State::setParticleUniforms(const ShaderProgram& program, const FrameScene& scene,
                                          const std::array<float, 9>& normalFromWorld) {
  const ParticleStyle& style = scene.particles.style;
  glUseProgram(program.id());
  glUniformMatrix4fv(program.uniform("viewFromWorld"), 1, GL_FALSE, scene.view.m.data());
  glUniformMatrix3fv(program.uniform("viewNormalFromWorld"), 1, GL_FALSE, normalFromWorld.data());
  glUniformMatrix4fv(program.uniform("clipFromView"), 1, GL_FALSE, scene.projection.m.data());
  glUniform1f(program.uniform("viewportHeight"), static_cast<float>(height));
  glUniform2f(program.uniform("viewportSize"), static_cast<float>(width),
              static_cast<float>(height));
  glUniform1i(program.uniform("sizeMode"), sizeModeIndex(style.sizeMode));
  glUniform1f(program.uniform("pixelDiameter"), style.pixelDiameter);
  glUniform1f(program.uniform("worldRadius"), style.worldRadius);
  glUniform1f(program.uniform("depthOffsetRadii"), style.depthOffsetRadii);
  glUniform4f(program.uniform("phongTerms"), style.lighting.ambient, style.lighting.diffuse,
              style.lighting.specular, style.lighting.shininess);
  const Vec3f light = unitOrHeadlight(style.light.towardLight);
  glUniform3f(program.uniform("towardLight"), light.x, light.y, light.z);
  glUniform3fv(program.uniform("lightColor"), 1, style.light.color.data());
}

// The per-particle attributes of particle.vert.glsl after the position.
void bindParticleAttributes(const ParticleFrame& particles, const Buffer& normals,
                            const Buffer& colors, const Buffer& sizes) {
  const GLuint normalLocation = 1, colorLocation = 2, radiusLocation = 3;
  if (particles.normals.empty()) {
    // A zero normal tells the shader to leave the colour unlit.
    glDisableVertexAttribArray(normalLocation);
    glVertexAttrib3f(normalLocation, 0.0f, 0.0f, 0.0f);
  } else {
    floatAttribute(normalLocation, normals, 3);
  }
  floatAttribute(colorLocation, colors, 4);
  if (particles.style.sizeMode == ParticleSizeMode::kPerParticle) {
    floatAttribute(radiusLocation, sizes, 1);
  } else {
    glDisableVertexAttribArray(radiusLocation);
    glVertexAttrib1f(radiusLocation, 0.0f);
  }
}

void Renderer::State::drawPoints(const FrameScene& scene,
                                 const std::array<float, 9>& normalFromWorld) {
  const ParticleFrame& particles = scene.particles;
  setParticleUniforms(pointProgram, scene, normalFromWorld);
  glBindVertexArray(pointArray.id);
  floatAttribute(0, particlePositions, 3);
  bindParticleAttributes(particles, particleNormals, particleColors, particleSizes);
  glEnable(GL_PROGRAM_POINT_SIZE);
  glDrawArrays(GL_POINTS, 0, static_cast<GLsizei>(particles.positions.size()));
}

// Binds `buffer` as a buffer texture on texture unit `unit` and points `sampler` at it.
void bindBufferTexture(const ShaderProgram& program, const char* sampler, GLuint unit,
                       const Texture& texture, const Buffer& buffer, GLenum format) {
  glActiveTexture(GL_TEXTURE0 + unit);
  glBindTexture(GL_TEXTURE_BUFFER, texture.id);
  glTexBuffer(GL_TEXTURE_BUFFER, format, buffer.id);
  glUniform1i(program.uniform(sampler), static_cast<GLint>(unit));
}

void Renderer::State::drawTails(const FrameScene& scene,
                                const std::array<float, 9>& normalFromWorld) {
  const ParticleFrame& particles = scene.particles;
  const ShaderProgram& program = tailProgram;
  setParticleUniforms(program, scene, normalFromWorld);
  const bool comets = particles.style.shape == ParticleShape::kComets;
  glUniform1i(program.uniform("tailLength"), static_cast<GLint>(particles.tailLength));
  glUniform1i(program.uniform("hasNormals"), particles.normals.empty() ? 0 : 1);
  glUniform1f(program.uniform("lineWidthPixels"), particles.style.lineWidthPixels);
  glUniform1f(program.uniform("taper"), comets ? 1.0f : 0.0f);
  bindBufferTexture(program, "tailPositions", 0, tailTexture, particleTail, GL_R32F);
  bindBufferTexture(program, "particleColors", 1, colorTexture, particleColors, GL_RGBA32F);
  bindBufferTexture(program, "particleNormals", 2, normalTexture, particleNormals, GL_R32F);
  bindBufferTexture(program, "particleRadii", 3, radiusTexture, particleSizes, GL_R32F);
  // No attributes; core profile still wants a vertex array bound.
  glBindVertexArray(tailArray.id);
  const std::size_t vertices = particles.positions.size() * (particles.tailLength - 1) * 6;
  glDrawArrays(GL_TRIANGLES, 0, static_cast<GLsizei>(vertices));
  glActiveTexture(GL_TEXTURE0);
}

void Renderer::State::drawVolume(const FrameScene& scene) {
  // The depth of what is drawn so far, as a texture the march reads.
  glBindFramebuffer(GL_READ_FRAMEBUFFER, resolveTarget.id);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, depthTarget.id);
  glBlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL_DEPTH_BUFFER_BIT, GL_NEAREST);
  glBindFramebuffer(GL_FRAMEBUFFER, resolveTarget.id);

  const ShaderProgram& program = volumeProgram;
  glUseProgram(program.id());
  const Mat4& p = scene.projection;
  const Mat4& v = scene.view;
  glUniform2f(program.uniform("viewportSize"), static_cast<float>(width),
              static_cast<float>(height));
  glUniform2f(program.uniform("viewRayScale"), 1 / p(0, 0), 1 / p(1, 1));
  glUniform2f(program.uniform("depthFromNdc"), p(2, 2), p(2, 3));
  // The view matrix is a rotation and a translation: its inverse rotation is the transpose
  // and the eye is -Rᵀt.
  std::array<float, 9> rotation;  // column-major worldFromView = Rᵀ
  for (int row = 0; row < 3; ++row)
    for (int column = 0; column < 3; ++column)
      rotation[static_cast<std::size_t>(column * 3 + row)] = v(column, row);
  Vec3f eye;
  for (int a = 0; a < 3; ++a) eye[a] = -(v(0, a) * v(0, 3) + v(1, a) * v(1, 3) + v(2, a) * v(2, 3));
  glUniformMatrix3fv(program.uniform("worldFromViewRotation"), 1, GL_FALSE, rotation.data());
  glUniform3f(program.uniform("eye"), eye.x, eye.y, eye.z);
  glUniform3f(program.uniform("boxMin"), volumeMin.x, volumeMin.y, volumeMin.z);
  glUniform3f(program.uniform("boxMax"), volumeMax.x, volumeMax.y, volumeMax.z);
  glUniform3f(program.uniform("textureScale"), volumeTextureScale.x, volumeTextureScale.y,
              volumeTextureScale.z);
  glUniform3f(program.uniform("textureOffset"), volumeTextureOffset.x, volumeTextureOffset.y,
              volumeTextureOffset.z);
  glUniform1f(program.uniform("stepLength"), volumeStep);
  glUniform1f(program.uniform("opacityExponent"), volumeOpacityExponent);
  glUniform3f(program.uniform("wholeSpacing"), wholeSpacing.x, wholeSpacing.y, wholeSpacing.z);
  glUniform3i(program.uniform("wholeBlocks"), wholeBlocks[0], wholeBlocks[1], wholeBlocks[2]);
  glUniform1i(program.uniform("windowCount"), windowCount);
  if (windowCount > 0) {
    glUniform3fv(program.uniform("windowMin"), windowCount, &windowMin[0].x);
    glUniform3fv(program.uniform("windowMax"), windowCount, &windowMax[0].x);
    glUniform3fv(program.uniform("windowScale"), windowCount, &windowScale[0].x);
    glUniform3fv(program.uniform("windowOffset"), windowCount, &windowOffset[0].x);
    glUniform1fv(program.uniform("windowStep"), windowCount, windowStep.data());
    glUniform1fv(program.uniform("windowExponent"), windowCount, windowExponent.data());
    glUniform3fv(program.uniform("windowBlendMin"), windowCount, &windowBlendMin[0].x);
    glUniform3fv(program.uniform("windowBlendMax"), windowCount, &windowBlendMax[0].x);
    glUniform1fv(program.uniform("windowBlend"), windowCount, windowBlend.data());
    glUniform3fv(program.uniform("windowSpacing"), windowCount, &windowSpacing[0].x);
    glUniform3iv(program.uniform("windowBlocks"), windowCount, windowBlocks[0].data());
    glUniform1iv(program.uniform("windowBlockZ"), windowCount, windowBlockZ.data());
  }
  // Lit with the surface's terms and light (the context stands for the surface).
  const SurfaceStyle& style = scene.surface;
  glUniform1i(program.uniform("shaded"), volumeShaded ? 1 : 0);
  glUniform4f(program.uniform("phongTerms"), style.lighting.ambient, style.lighting.diffuse,
              style.lighting.specular, style.lighting.shininess);
  const Vec3f light = unitOrHeadlight(style.light.towardLight);
  glUniform3f(program.uniform("towardLightView"), light.x, light.y, light.z);
  glUniform3fv(program.uniform("lightColor"), 1, style.light.color.data());
  // The textures, a unit each in this order (sceneDepth the one 2D texture).
  const std::pair<const char*, GLuint> textures[] = {
      {"voxels", volumeVoxels.id},          {"sceneDepth", sceneDepth.id},
      {"normals", volumeNormals.id},        {"windowVoxels", windowVoxels.id},
      {"windowNormals", windowNormals.id},  {"windowOccupancy", windowOccupancy.id},
      {"wholeOccupancy", wholeOccupancy.id}};
  for (GLint unit = 0; const auto& [name, id] : textures) {
    glActiveTexture(static_cast<GLenum>(GL_TEXTURE0 + unit));
    glBindTexture(unit == 1 ? GL_TEXTURE_2D : GL_TEXTURE_3D, id);
    glUniform1i(program.uniform(name), unit++);
  }

  glDisable(GL_DEPTH_TEST);
  glEnable(GL_BLEND);
  glBlendFunc(GL_ONE, GL_ONE_MINUS_SRC_ALPHA);  // premultiplied, over the frame
  glBindVertexArray(fullscreenArray.id);
  glDrawArrays(GL_TRIANGLES, 0, 3);
  glDisable(GL_BLEND);
  glEnable(GL_DEPTH_TEST);
  for (GLint unit = static_cast<GLint>(std::size(textures)) - 1; unit >= 0; --unit) {
    glActiveTexture(static_cast<GLenum>(GL_TEXTURE0 + unit));
    glBindTexture(unit == 1 ? GL_TEXTURE_2D : GL_TEXTURE_3D, 0);
  }
}

// The image drawn into surfaceColor, through FXAA into the bound resolve target; depth as it is.
void Renderer::State::filterSurface() {
  const ShaderProgram& program = fxaaProgram;
  glUseProgram(program.id());
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, surfaceColor.id);
  glUniform1i(program.uniform("colour"), 0);
  glUniform2f(program.uniform("texelSize"), 1.0f / static_cast<float>(width),
              1.0f / static_cast<float>(height));
  glDisable(GL_DEPTH_TEST);
  glDisable(GL_BLEND);
  glDepthMask(GL_FALSE);
  glBindVertexArray(fullscreenArray.id);
  glDrawArrays(GL_TRIANGLES, 0, 3);
  glDepthMask(GL_TRUE);
  glEnable(GL_DEPTH_TEST);
  glBindTexture(GL_TEXTURE_2D, 0);
}

Renderer::Renderer(int width, int height, int msaaSamples) : state_(std::make_unique<State>()) {
  KINVIS_CHECK(width > 0 && height > 0);
  state_->width = width;
  state_->height = height;
  state_->createTargets(msaaSamples);
  throwOnGlError("setting up the renderer");
}

Renderer::~Renderer() = default;

int Renderer::width() const {
  return state_->width;
}
int Renderer::height() const {
  return state_->height;
}
int Renderer::samples() const {
  return state_->samples;
}
bool Renderer::reusedSurface() const {
  return state_->reusedSurface;
}

Antialiasing Renderer::antialiasing(Antialiasing requested) const {
  if (requested == Antialiasing::kMultisample && state_->samples == 0) return Antialiasing::kOff;
  return requested;
}

void Renderer::setSurface(const SurfaceMesh& mesh) {
  setSurface(mesh.positions(), mesh.vertexNormals(), mesh.triangles());
}

void Renderer::setSurface(std::span<const Vec3f> positions, std::span<const Vec3f> vertexNormals,
                          std::span<const std::array<std::uint32_t, 3>> triangles) {
  KINVIS_CHECK_EQ(positions.size(), vertexNormals.size());
  State& s = *state_;
  glBindVertexArray(s.surfaceArray.id);
  upload(s.surfacePositions, positions.data(), positions.size_bytes());
  floatAttribute(0, s.surfacePositions, 3);
  upload(s.surfaceNormals, vertexNormals.data(), vertexNormals.size_bytes());
  floatAttribute(1, s.surfaceNormals, 3);
  // The element buffer binding is part of the vertex array's state.
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, s.surfaceIndices.id);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, static_cast<GLsizeiptr>(triangles.size_bytes()),
               triangles.data(), GL_STATIC_DRAW);
  glBindVertexArray(0);
  s.surfaceIndexCount = static_cast<GLsizei>(triangles.size() * 3);
  ++s.surfaceGeneration;
  throwOnGlError("uploading the surface mesh");
}

void Renderer::clearSurface() {
  state_->surfaceIndexCount = 0;
  ++state_->surfaceGeneration;
}

namespace {

// Uploads `texels` (dims, RGBA8) into `texture`, trilinear, clamped at the edges; without
// texels, one that lights nothing ({128, 128, 128, 0}: no normal, no weight).
void uploadVolumeTexture(const Texture& texture, Index3 dims,
                         const std::vector<std::array<std::uint8_t, 4>>& texels) {
  static constexpr std::array<std::uint8_t, 4> kNoNormal{128, 128, 128, 0};
  const bool single = texels.empty();
  glBindTexture(GL_TEXTURE_3D, texture.id);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTexImage3D(GL_TEXTURE_3D, 0, GL_RGBA8, single ? 1 : static_cast<GLsizei>(dims.x),
               single ? 1 : static_cast<GLsizei>(dims.y), single ? 1 : static_cast<GLsizei>(dims.z),
               0, GL_RGBA, GL_UNSIGNED_BYTE, single ? kNoNormal.data() : texels.front().data());
  glTexParameteri(GL_TEXTURE_3D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_3D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  for (GLenum wrap : {GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R})
    glTexParameteri(GL_TEXTURE_3D, wrap, GL_CLAMP_TO_EDGE);
  glBindTexture(GL_TEXTURE_3D, 0);
}

void checkTextureSize(Index3 dims, const char* what) {
  GLint maxSize = 0;
  glGetIntegerv(GL_MAX_3D_TEXTURE_SIZE, &maxSize);
  if (dims.x > maxSize || dims.y > maxSize || dims.z > maxSize)
    throw GraphicsError("a " + std::to_string(dims.x) + "x" + std::to_string(dims.y) + "x" +
                            std::to_string(dims.z) + " " + what +
                            " exceeds the driver's largest 3D texture (" + std::to_string(maxSize) +
                            " voxels a side)",
                        {}, "lower context.budget so a coarser level is used");
}

}  // namespace

// Cells a side of the blocks whose largest opacity lets the march skip empty space in windows
// (the shader's kBlockVoxels).
constexpr std::int64_t kOccupancyBlock = 8;

// Within this many of a window's voxels of its faces, its samples fade into the next coarser
// level's (the shader's windowBlend).
constexpr float kWindowBlendVoxels = 4;

void Renderer::setVolume(const VolumeTexture& volume) {
  State& s = *state_;
  KINVIS_CHECK(volume.dims.x >= 2 && volume.dims.y >= 2 && volume.dims.z >= 2);
  KINVIS_CHECK_EQ(volume.voxels.size(),
                  static_cast<std::size_t>(volume.dims.x * volume.dims.y * volume.dims.z));
  checkTextureSize(volume.dims, "volume");
  KINVIS_CHECK(volume.normals.empty() || volume.normals.size() == volume.voxels.size());
  uploadVolumeTexture(s.volumeVoxels, volume.dims, volume.voxels);
  uploadVolumeTexture(s.volumeNormals, volume.dims, volume.normals);
  throwOnGlError("uploading the volume");
  s.volumeShaded = !volume.normals.empty();
  float smallest = volume.spacing.x;
  for (int a = 0; a < 3; ++a) {
    const float extent = volume.spacing[a] * static_cast<float>(volume.dims[a] - 1);
    s.volumeMin[a] = volume.origin[a];
    s.volumeMax[a] = volume.origin[a] + extent;
    // Voxel i's centre is at texture coordinate (i + 0.5) / dims.
    const auto dims = static_cast<float>(volume.dims[a]);
    s.volumeTextureScale[a] = 1 / (volume.spacing[a] * dims);
    s.volumeTextureOffset[a] = 0.5f / dims - volume.origin[a] * s.volumeTextureScale[a];
    smallest = std::min(smallest, volume.spacing[a]);
  }
  s.volumeSpacing = volume.opacitySpacing > 0 ? volume.opacitySpacing : smallest;
  s.volumeOpacityScale = volume.opacityScale;
  s.volumeStepsPerVoxel = std::max(volume.stepsPerVoxel, 0.01f);
  s.volumeStep = smallest / s.volumeStepsPerVoxel;
  s.volumeOpacityExponent = volume.opacityScale * s.volumeStep / s.volumeSpacing;
  s.uploadWholeOccupancy(volume);
  s.hasVolume = true;
  setVolumeWindows(volume);
}

void Renderer::setVolumeWindows(const VolumeTexture& volume) {
  State& s = *state_;
  const std::size_t count = volume.windows.size();
  KINVIS_CHECK(count <= static_cast<std::size_t>(VolumeTexture::kMaxWindows));
  s.windowCount = 0;
  s.windowMin.assign(count, {});
  s.windowMax.assign(count, {});
  s.windowScale.assign(count, {});
  s.windowOffset.assign(count, {});
  s.windowStep.assign(count, 0);
  s.windowExponent.assign(count, 0);
  s.windowBlend.assign(count, 0);
  s.windowBlendMin.assign(count, {});
  s.windowBlendMax.assign(count, {});
  s.windowSpacing.assign(count, {});
  s.windowBlocks.assign(count, {});
  s.windowBlockZ.assign(count, 0);
  if (count == 0) return;
  KINVIS_CHECK_EQ(volume.windowVoxels.size(), static_cast<std::size_t>(volume.windowDims.volume()));
  KINVIS_CHECK(volume.windowNormals.empty() ||
               volume.windowNormals.size() == volume.windowVoxels.size());
  checkTextureSize(volume.windowDims, "set of context windows");
  uploadVolumeTexture(s.windowVoxels, volume.windowDims, volume.windowVoxels);
  uploadVolumeTexture(s.windowNormals, volume.windowDims, volume.windowNormals);
  throwOnGlError("uploading the volume's windows");
  for (std::size_t w = 0; w < count; ++w) {
    const VolumeTexture::Window& window = volume.windows[w];
    KINVIS_CHECK(window.dims.x >= 2 && window.dims.y >= 2 && window.dims.z >= 2);
    KINVIS_CHECK(window.dims.x <= volume.windowDims.x && window.dims.y <= volume.windowDims.y &&
                 window.zOffset + window.dims.z <= volume.windowDims.z);
    float smallest = window.spacing.x;
    for (int a = 0; a < 3; ++a) {
      s.windowMin[w][a] = window.origin[a];
      s.windowMax[w][a] =
          window.origin[a] + window.spacing[a] * static_cast<float>(window.dims[a] - 1);
      // Texel i (of the window, zOffset + i along z) at texture coordinate (i + 0.5) / dims.
      const auto dims = static_cast<float>(volume.windowDims[a]);
      const float first = a == 2 ? static_cast<float>(window.zOffset) : 0.0f;
      s.windowScale[w][a] = 1 / (window.spacing[a] * dims);
      s.windowOffset[w][a] = (first + 0.5f) / dims - window.origin[a] * s.windowScale[w][a];
      smallest = std::min(smallest, window.spacing[a]);
      // A face on the volume's own face has nothing coarser beyond it to blend into.
      constexpr float kFar = 1e30f;
      const float slack = 0.5f * window.spacing[a];
      s.windowBlendMin[w][a] =
          s.windowMin[w][a] <= s.volumeMin[a] + slack ? -kFar : s.windowMin[w][a];
      s.windowBlendMax[w][a] =
          s.windowMax[w][a] >= s.volumeMax[a] - slack ? kFar : s.windowMax[w][a];
    }
    s.windowBlend[w] = kWindowBlendVoxels * smallest;
    s.windowSpacing[w] = window.spacing;
    s.windowStep[w] = smallest / s.volumeStepsPerVoxel;
    // Opacity per length as the whole's: the exponent for this step's length.
    s.windowExponent[w] = s.volumeOpacityScale * s.windowStep[w] / s.volumeSpacing;
  }
  s.uploadOccupancy(volume);
  s.windowCount = static_cast<int>(count);
}

namespace {

// Blocks of kOccupancyBlock cells over `dims` voxels (at least one along an axis).
std::array<int, 3> occupancyBlocks(Index3 dims) {
  std::array<int, 3> blocks;
  for (int a = 0; a < 3; ++a)
    blocks[static_cast<std::size_t>(a)] = static_cast<int>(
        std::max<std::int64_t>(1, (dims[a] - 1 + kOccupancyBlock - 1) / kOccupancyBlock));
  return blocks;
}

// Per block of `blocks`, the largest opacity of the voxels at its cells' corners, into
// `cellAt(bx, by, bz)`: a sample between voxel centres i·B and (i + 1)·B interpolates only
// those, so it is transparent wherever its block's value is 0.
template <typename AlphaAt, typename CellAt>
void markOccupancy(Index3 dims, const std::array<int, 3>& blocks, AlphaAt&& alphaAt,
                   CellAt&& cellAt) {
  for (std::int64_t z = 0; z < dims.z; ++z)
    for (std::int64_t y = 0; y < dims.y; ++y)
      for (std::int64_t x = 0; x < dims.x; ++x) {
        const std::uint8_t alpha = alphaAt(x, y, z);
        if (alpha == 0) continue;
        // The blocks whose cells this voxel is a corner of: one, or two along an axis where
        // it lies on a boundary between blocks.
        std::array<std::int64_t, 3> first, last;
        const std::int64_t at[3] = {x, y, z};
        for (int a = 0; a < 3; ++a) {
          const auto ua = static_cast<std::size_t>(a);
          last[ua] = std::min<std::int64_t>(at[a] / kOccupancyBlock, blocks[ua] - 1);
          first[ua] =
              at[a] % kOccupancyBlock == 0 && at[a] > 0 ? at[a] / kOccupancyBlock - 1 : last[ua];
        }
        for (std::int64_t bz = first[2]; bz <= last[2]; ++bz)
          for (std::int64_t by = first[1]; by <= last[1]; ++by)
            for (std::int64_t bx = first[0]; bx <= last[0]; ++bx) {
              std::uint8_t& cell = cellAt(bx, by, bz);
              cell = std::max(cell, alpha);
            }
      }
}

void uploadOccupancyTexture(const Texture& texture, std::int64_t x, std::int64_t y, std::int64_t z,
                            const std::vector<std::uint8_t>& occupancy) {
  glBindTexture(GL_TEXTURE_3D, texture.id);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTexImage3D(GL_TEXTURE_3D, 0, GL_R8, static_cast<GLsizei>(x), static_cast<GLsizei>(y),
               static_cast<GLsizei>(z), 0, GL_RED, GL_UNSIGNED_BYTE, occupancy.data());
  glTexParameteri(GL_TEXTURE_3D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTexParameteri(GL_TEXTURE_3D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  glBindTexture(GL_TEXTURE_3D, 0);
}

}  // namespace

void Renderer::State::uploadOccupancy(const VolumeTexture& volume) {
  // The windows' blocks, stacked along z as the windows are.
  const std::size_t count = volume.windows.size();
  std::array<std::int64_t, 3> stacked{0, 0, 0};
  for (std::size_t w = 0; w < count; ++w) {
    windowBlocks[w] = occupancyBlocks(volume.windows[w].dims);
    windowBlockZ[w] = static_cast<int>(stacked[2]);
    stacked[0] = std::max<std::int64_t>(stacked[0], windowBlocks[w][0]);
    stacked[1] = std::max<std::int64_t>(stacked[1], windowBlocks[w][1]);
    stacked[2] += windowBlocks[w][2];
  }
  std::vector<std::uint8_t> occupancy(
      static_cast<std::size_t>(stacked[0] * stacked[1] * stacked[2]), 0);
  const Index3 d = volume.windowDims;
  for (std::size_t w = 0; w < count; ++w) {
    const VolumeTexture::Window& window = volume.windows[w];
    markOccupancy(
        window.dims, windowBlocks[w],
        [&](std::int64_t x, std::int64_t y, std::int64_t z) {
          return volume.windowVoxels[static_cast<std::size_t>(
              x + d.x * (y + d.y * (window.zOffset + z)))][3];
        },
        [&](std::int64_t bx, std::int64_t by, std::int64_t bz) -> std::uint8_t& {
          return occupancy[static_cast<std::size_t>(
              bx + stacked[0] * (by + stacked[1] * (bz + windowBlockZ[w])))];
        });
  }
  uploadOccupancyTexture(windowOccupancy, stacked[0], stacked[1], stacked[2], occupancy);
  throwOnGlError("uploading the volume's windows");
}

void Renderer::State::uploadWholeOccupancy(const VolumeTexture& volume) {
  wholeBlocks = occupancyBlocks(volume.dims);
  wholeSpacing = volume.spacing;
  const std::array<std::int64_t, 3> b{wholeBlocks[0], wholeBlocks[1], wholeBlocks[2]};
  std::vector<std::uint8_t> occupancy(static_cast<std::size_t>(b[0] * b[1] * b[2]), 0);
  const Index3 d = volume.dims;
  markOccupancy(
      d, wholeBlocks,
      [&](std::int64_t x, std::int64_t y, std::int64_t z) {
        return volume.voxels[static_cast<std::size_t>(x + d.x * (y + d.y * z))][3];
      },
      [&](std::int64_t bx, std::int64_t by, std::int64_t bz) -> std::uint8_t& {
        return occupancy[static_cast<std::size_t>(bx + b[0] * (by + b[1] * bz))];
      });
  uploadOccupancyTexture(wholeOccupancy, b[0], b[1], b[2], occupancy);
}

void Renderer::clearVolume() {
  state_->hasVolume = false;
  state_->windowCount = 0;
}

void Renderer::resize(int width, int height) {
  KINVIS_CHECK(width > 0 && height > 0);
  State& s = *state_;
  if (width == s.width && height == s.height) return;
  const int samples = s.samples;
  s.width = width;
  s.height = height;
  s.createTargets(samples);
  throwOnGlError("resizing the renderer");
}

void Renderer::draw(const FrameScene& scene) {
  State& s = *state_;
  const ParticleFrame& particles = scene.particles;
  const std::size_t count = particles.positions.size();
  KINVIS_CHECK_EQ(particles.colors.size(), count);
  KINVIS_CHECK(particles.normals.empty() || particles.normals.size() == count);
  if (particles.style.sizeMode == ParticleSizeMode::kPerParticle)
    KINVIS_CHECK_EQ(particles.sizes.size(), count);
  const bool drawTails =
      particles.style.shape != ParticleShape::kPoints && count > 0 && particles.tailLength >= 2;
  if (drawTails) {
    KINVIS_CHECK_EQ(particles.tail.size(), count * particles.tailLength);
    // gl_VertexID is an int: six vertices for each of the tailLength - 1 segments.
    if (count * (particles.tailLength - 1) * 6 > static_cast<std::size_t>(INT32_MAX))
      throw GraphicsError("too many tail segments for one draw call (" + std::to_string(count) +
                              " particles x " + std::to_string(particles.tailLength) +
                              " positions)",
                          {}, "shorten the tails or draw fewer particles");
    GLint maxTexels = 0;
    glGetIntegerv(GL_MAX_TEXTURE_BUFFER_SIZE, &maxTexels);
    if (particles.tail.size() * 3 > static_cast<std::size_t>(maxTexels))
      throw GraphicsError("the tails' " + std::to_string(particles.tail.size()) +
                              " positions exceed the driver's buffer texture limit",
                          {}, "shorten the tails or draw fewer particles");
  }
  const std::array<float, 9> normalFromWorld = normalMatrix(scene.view);

  // The surface and the tails, whose edges need smoothing, multisampled or through FXAA; then
  // the discs, which fade their own edges, and the volume in one sample a pixel.
  const bool drawSurface = scene.surface.visible && s.surfaceIndexCount > 0;
  // Without tails the surface pass draws the surface alone, which a still camera sees again:
  // then its kept pixels are copied and nothing is multisampled or filtered.
  std::optional<State::SurfacePass> pass;
  if (drawSurface && !drawTails)
    pass = State::SurfacePass{scene.view.m, scene.projection.m, scene.background, scene.surface,
                              s.surfaceGeneration};
  const bool reuseSurface = pass && pass == s.cachedSurface;
  s.reusedSurface = reuseSurface;
  const Antialiasing antialiasing = this->antialiasing(scene.surface.antialiasing);
  const bool smoothed = !reuseSurface && (drawSurface || drawTails);
  const bool multisampled = smoothed && antialiasing == Antialiasing::kMultisample;
  const bool filtered = smoothed && antialiasing == Antialiasing::kFxaa;
  auto copyTarget = [&](const Framebuffer& from, const Framebuffer& to) {
    glBindFramebuffer(GL_READ_FRAMEBUFFER, from.id);
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, to.id);
    glBlitFramebuffer(0, 0, s.width, s.height, 0, 0, s.width, s.height,
                      GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT, GL_NEAREST);
  };
  glBindFramebuffer(GL_FRAMEBUFFER, multisampled ? s.multisampleTarget.id
                                    : filtered   ? s.surfaceTarget.id
                                                 : s.resolveTarget.id);
  glViewport(0, 0, s.width, s.height);
  glEnable(GL_DEPTH_TEST);
  glDisable(GL_CULL_FACE);  // two-sided: the back of an open mesh is drawn and lit too
  if (reuseSurface) {
    copyTarget(s.cachedSurfaceTarget, s.resolveTarget);
    glBindFramebuffer(GL_FRAMEBUFFER, s.resolveTarget.id);
    // The state the surface pass leaves.
    glDisable(GL_BLEND);
    glDepthMask(GL_TRUE);
    glDepthFunc(GL_LESS);
  } else {
    glClearColor(scene.background[0], scene.background[1], scene.background[2], 1.0f);
    glDepthMask(GL_TRUE);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    if (drawSurface) s.drawSurface(scene, normalFromWorld);
  }

  // Particles test against the surface but do not write depth: their soft edges then blend
  // over one another instead of cutting square holes in particles drawn later.
  auto blendParticles = [] {
    glEnable(GL_BLEND);
    glBlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
    glDepthMask(GL_FALSE);
    glDepthFunc(GL_LEQUAL);
  };
  auto stopBlending = [] {
    glDepthMask(GL_TRUE);
    glDisable(GL_BLEND);
  };
  if (count > 0) s.uploadParticles(particles, drawTails);
  if (drawTails) {
    blendParticles();
    s.drawTails(scene, normalFromWorld);
    stopBlending();
  }
  if (multisampled) {
    copyTarget(s.multisampleTarget, s.resolveTarget);
    glBindFramebuffer(GL_FRAMEBUFFER, s.resolveTarget.id);
  }
  if (filtered) {
    glBindFramebuffer(GL_FRAMEBUFFER, s.resolveTarget.id);
    s.filterSurface();
  }
  if (pass && !reuseSurface && pass == s.lastSurface) {
    copyTarget(s.resolveTarget, s.cachedSurfaceTarget);
    glBindFramebuffer(GL_FRAMEBUFFER, s.resolveTarget.id);
    s.cachedSurface = pass;
  }
  s.lastSurface = pass;
  if (count > 0 && particles.style.shape != ParticleShape::kTrails) {
    blendParticles();
    s.drawPoints(scene, normalFromWorld);
    stopBlending();
  }
  if (s.hasVolume) {
    // The heads' depth, so the march stops at them: a depth-only pass of the discs.
    if (count > 0 && particles.style.shape != ParticleShape::kTrails) {
      glColorMask(GL_FALSE, GL_FALSE, GL_FALSE, GL_FALSE);
      glDepthFunc(GL_LEQUAL);
      s.drawPoints(scene, normalFromWorld);
      glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
    }
    s.drawVolume(scene);
  }
  glBindVertexArray(0);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  throwOnGlError("rendering a frame");
}

void Renderer::present(int windowWidth, int windowHeight) {
  State& s = *state_;
  glBindFramebuffer(GL_READ_FRAMEBUFFER, s.resolveTarget.id);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
  glBlitFramebuffer(0, 0, s.width, s.height, 0, 0, windowWidth, windowHeight, GL_COLOR_BUFFER_BIT,
                    GL_LINEAR);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  throwOnGlError("showing a frame");
}

std::optional<float> Renderer::depthAt(int x, int y) {
  State& s = *state_;
  if (x < 0 || y < 0 || x >= s.width || y >= s.height) return std::nullopt;
  glBindFramebuffer(GL_READ_FRAMEBUFFER, s.resolveTarget.id);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, s.depthTarget.id);
  glBlitFramebuffer(0, 0, s.width, s.height, 0, 0, s.width, s.height, GL_DEPTH_BUFFER_BIT,
                    GL_NEAREST);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, s.depthTarget.id);
  float depth = 1;
  glReadPixels(x, s.height - 1 - y, 1, 1, GL_DEPTH_COMPONENT, GL_FLOAT, &depth);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  throwOnGlError("reading the depth under the cursor");
  if (depth >= 1.0f) return std::nullopt;
  return depth;
}

void Renderer::readBack(Image& image) {
  State& s = *state_;
  glBindFramebuffer(GL_READ_FRAMEBUFFER, s.resolveTarget.id);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  const std::size_t rowBytes = static_cast<std::size_t>(s.width) * 4;
  s.readback.resize(rowBytes * static_cast<std::size_t>(s.height));
  glReadPixels(0, 0, s.width, s.height, GL_RGBA, GL_UNSIGNED_BYTE, s.readback.data());
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  throwOnGlError("reading a frame back");

  // GL's rows run bottom up, images' top down.
  image.width = s.width;
  image.height = s.height;
  image.rgba.resize(s.readback.size());
  for (int y = 0; y < s.height; ++y)
    std::memcpy(image.rgba.data() + static_cast<std::size_t>(y) * rowBytes,
                s.readback.data() + static_cast<std::size_t>(s.height - 1 - y) * rowBytes,
                rowBytes);
  // The background is opaque, so this only removes rounding in blended alpha.
  for (std::size_t i = 3; i < image.rgba.size(); i += 4) image.rgba[i] = 255;
}

void Renderer::render(const FrameScene& scene, Image& image) {
  draw(scene);
  readBack(image);
}

Image Renderer::render(const FrameScene& scene) {
  Image image;
  render(scene, image);
  return image;
}

}  // namespace kinvis
