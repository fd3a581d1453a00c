#include "runtime/render/particle_animation.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <utility>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "base/check.h"

namespace kinvis {
namespace {

constexpr float kDegrees = std::numbers::pi_v<float> / 180;

}  // namespace

Framing framingOf(std::span<const Vec3f> points, Vec3f up) {
  Framing framing;
  framing.up = up;
  const std::size_t stride = points.size() / Framing::kFramingPoints + 1;
  for (std::size_t i = 0; i < points.size(); i += stride) framing.points.push_back(points[i]);
  return framing;
}

Framing framingOf(const SurfaceMesh& mesh) {
  return framingOf(mesh.positions(), Vec3f{0, 1, 0});
}

ScalarRange curvatureRange(const VertexCurvature& curvature) {
  std::vector<float> magnitude(curvature.k1.size());
  for (std::size_t v = 0; v < magnitude.size(); ++v) magnitude[v] = std::abs(curvature.k1[v]);
  return percentileRange(magnitude);
}

ViewBasis viewBasis(const CameraSettings& c, Vec3f up) {
  const float azimuth = c.azimuthDegrees * kDegrees, elevation = c.elevationDegrees * kDegrees;
  const Vec3f right = std::abs(up.x) > 0.5f ? Vec3f{0, 1, 0} : Vec3f{1, 0, 0};
  const Vec3f front = cross(right, up);  // towards the eye at azimuth 0, elevation 0
  ViewBasis basis;
  basis.towardEye = front * (std::cos(azimuth) * std::cos(elevation)) +
                    right * (std::sin(azimuth) * std::cos(elevation)) + up * std::sin(elevation);
  // The derivative of towardEye by elevation, turned by the roll about the view direction.
  const Vec3f screenUp = front * (-std::cos(azimuth) * std::sin(elevation)) +
                         right * (-std::sin(azimuth) * std::sin(elevation)) +
                         up * std::cos(elevation);
  const Vec3f screenRight = cross(screenUp, basis.towardEye);
  const float roll = c.rollDegrees * kDegrees;
  basis.screenUp = screenUp * std::cos(roll) + screenRight * std::sin(roll);
  basis.screenRight = cross(basis.screenUp, basis.towardEye);
  return basis;
}

Camera framingCamera(const RenderSettings& settings, const Framing& framing) {
  const CameraSettings& c = settings.camera;
  const Vec3f up = upAxis(c.up, framing.up);
  const ViewBasis basis = viewBasis(c, up);
  const Vec3f towardEye = basis.towardEye;
  Camera camera;
  camera.target = {0, 0, 0};
  camera.position = towardEye;
  camera.up = up;
  // Looking straight along the up axis, or rolled: the screen's up is given explicitly.
  if (c.rollDegrees != 0 || std::abs(c.elevationDegrees) > 89.5f) camera.up = basis.screenUp;
  camera.verticalFovRadians = c.fovDegrees * kDegrees;
  const OutputSettings& out = settings.output;
  const float aspect = static_cast<float>(out.width) / static_cast<float>(out.height);
  if (c.distance <= 0) {
    camera.fitToPoints(framing.points, aspect, c.margin, c.turntableTurns);
    return camera;
  }
  // Where a viewer left it: near and far hug the points' bounding sphere as seen from there.
  camera.target = c.target;
  camera.position = c.target + towardEye * c.distance;
  Vec3f low{0, 0, 0}, high{1, 1, 1};
  if (!framing.points.empty()) {
    low = high = framing.points.front();
    for (const Vec3f& p : framing.points) {
      low = {std::min(low.x, p.x), std::min(low.y, p.y), std::min(low.z, p.z)};
      high = {std::max(high.x, p.x), std::max(high.y, p.y), std::max(high.z, p.z)};
    }
  }
  const Vec3f centre = (low + high) * 0.5f;
  const float radius = std::max(0.5f * length(high - low), 1e-6f);
  const float along = dot(centre - camera.position, -towardEye);
  camera.farPlane = std::max(along + radius * 1.05f, radius * 1e-3f);
  camera.nearPlane = std::max(along - radius * 1.05f, camera.farPlane * 1e-4f);
  return camera;
}

float autoPixelDiameter(int height) {
  return std::max(3.0f, static_cast<float>(height) / 150.0f);
}

AutoParticles autoParticleDefaults(const RenderSettings& settings, const Camera& camera,
                                   double surfaceArea, DensityPer per) {
  const OutputSettings& out = settings.output;
  AutoParticles result;
  result.pixelDiameter = autoPixelDiameter(out.height);
  const float diameter = settings.particles.pixelDiameter > 0 ? settings.particles.pixelDiameter
                                                              : result.pixelDiameter;
  const double scale = camera.pixelsPerUnitAtTarget(out.height);
  double projected = 0.25 * surfaceArea * scale * scale;
  if (per == DensityPer::kScreenArea)
    projected = std::min(projected, static_cast<double>(out.width) * out.height);
  // What one particle covers: its disc, and its tail (kAutoTailDiscs discs long, a comet's
  // narrowing from the disc's width to nothing, a trail's of the line's width), counted at half
  // weight since it fades.
  double covered = std::numbers::pi * 0.25 * static_cast<double>(diameter) * diameter;
  const double tailLength = OutputSettings::kAutoTailDiscs * static_cast<double>(diameter);
  if (settings.particles.shape == ParticleShape::kComets)
    covered += 0.5 * tailLength * 0.5 * static_cast<double>(diameter);
  else if (settings.particles.shape == ParticleShape::kTrails)
    covered += 0.5 * tailLength * static_cast<double>(settings.particles.lineWidthPixels);
  const double count = 2 * AutoParticles::kCoveredShare * projected / covered;
  result.count =
      static_cast<int>(std::clamp(std::round(std::isfinite(count) ? count : 0.0),
                                  double{AutoParticles::kFewest}, double{AutoParticles::kMost}));
  return result;
}

RenderSettings withAutoParticles(RenderSettings settings, const Framing& framing,
                                 double surfaceArea, DensityPer per) {
  if (settings.output.particles > 0 && settings.particles.pixelDiameter > 0) return settings;
  const AutoParticles automatic =
      autoParticleDefaults(settings, framingCamera(settings, framing), surfaceArea, per);
  if (settings.particles.pixelDiameter <= 0)
    settings.particles.pixelDiameter = automatic.pixelDiameter;
  if (settings.output.particles <= 0) settings.output.particles = automatic.count;
  return settings;
}

ParticleAnimation::ParticleAnimation(KineticSystem& system, const RenderSettings& settings,
                                     Framing framing, std::optional<ScalarRange> colorRange)
    : system_(&system), settings_(settings), framing_(std::move(framing)) {
  const OutputSettings& out = settings_.output;
  const std::size_t n = system_->state().position.size();
  takeStepAndColors();
  if (settings_.colorAutoRange) {
    if (colorRange)
      colorRules_.scalar.range = *colorRange;
    else
      rangePending_ = true;
  }
  colors_.assign(n, Rgba{0, 0, 0, 0});
  alpha_.assign(n, 0);
  sizes_.assign(n, 0);

  baseCamera_ = framingCamera(settings_, framing_);
  if (settings_.particles.pixelDiameter <= 0)
    settings_.particles.pixelDiameter = autoPixelDiameter(out.height);
  if (settings_.output.tailFrames <= 0) {
    // A tail of kAutoTailDiscs discs at the speed the particles cross the screen near the
    // target, a frame's history per 1/fps.
    const auto pixelsPerUnit = static_cast<float>(baseCamera_.pixelsPerUnitAtTarget(out.height));
    const float perFrame = system_->speed() * pixelsPerUnit / std::max(out.fps, 1e-3f);
    const float frames = OutputSettings::kAutoTailDiscs * settings_.particles.pixelDiameter /
                             std::max(perFrame, 1e-6f) +
                         1;
    settings_.output.tailFrames = static_cast<int>(std::clamp(std::ceil(frames), 4.0f, 64.0f));
  }
  const auto tail = static_cast<std::size_t>(std::max(settings_.output.tailFrames, 2));
  if (settings_.particles.shape != ParticleShape::kPoints) {
    history_.assign(n * tail, Vec3f{});
    tail_.assign(n * tail, Vec3f{});
    historyGeneration_.assign(n, 0);
  }
  camera_ = baseCamera_;
}

void ParticleAnimation::takeStepAndColors() {
  const OutputSettings& out = settings_.output;
  dt_ = 1.0f / (out.fps * static_cast<float>(std::max(out.stepsPerFrame, 1)));
  colorRules_ = settings_.color;
  colorRules_.contrast.surfaceColor = {settings_.surface.color[0], settings_.surface.color[1],
                                       settings_.surface.color[2]};
}

void ParticleAnimation::changeSettings(const RenderSettings& wanted) {
  const RenderSettings before = settings_;
  const ScalarRange range = colorRules_.scalar.range;
  settings_ = wanted;
  const OutputSettings& out = settings_.output;
  takeStepAndColors();
  if (settings_.colorAutoRange) {
    const bool same = before.colorAutoRange && before.colorScalar == settings_.colorScalar;
    colorRules_.scalar.range = range;
    rangePending_ = rangePending_ || !same;
  }
  baseCamera_ = framingCamera(settings_, framing_);
  if (settings_.particles.pixelDiameter <= 0)
    settings_.particles.pixelDiameter = autoPixelDiameter(out.height);
  if (settings_.output.tailFrames <= 0) settings_.output.tailFrames = before.output.tailFrames;
  const std::size_t n = colors_.size();
  const auto tail = static_cast<std::size_t>(std::max(settings_.output.tailFrames, 2));
  if (settings_.particles.shape == ParticleShape::kPoints) {
    history_.clear();
    tail_.clear();
    historyGeneration_.clear();
  } else if (history_.size() != n * tail) {
    // A new length: every trail starts again where its particle is (a generation no slot has).
    history_.assign(n * tail, Vec3f{});
    tail_.assign(n * tail, Vec3f{});
    historyGeneration_.assign(n, UINT32_MAX);
    historyHead_ = historyFilled_ = 0;
  }
  if (frame_ < 0) return;
  updateCamera();
  updateAppearance();
  if (!history_.empty() && historyFilled_ == 0) recordHistory();
}

StepView ParticleAnimation::stepView(const Camera& camera) const {
  StepView view;
  view.eye = camera.position;
  view.tanHalfFov = std::tan(0.5f * camera.verticalFovRadians);
  view.focalPixels = static_cast<float>(settings_.output.height) / (2 * view.tanHalfFov);
  view.forward = camera.viewDirection();
  view.up = normalize(cross(cross(view.forward, camera.up), view.forward));
  view.aspect =
      static_cast<float>(settings_.output.width) / static_cast<float>(settings_.output.height);
  return view;
}

CameraSettings ParticleAnimation::resolvedCamera(const CameraSettings& camera) const {
  if (camera.distance > 0) return camera;
  RenderSettings settings = settings_;
  settings.camera = camera;
  const Camera framed = framingCamera(settings, framing_);
  CameraSettings resolved = camera;
  resolved.distance = std::max(length(framed.position - framed.target), 1e-6f);
  resolved.target = framed.target;
  return resolved;
}

void ParticleAnimation::setCameraPath(CameraPath path) {
  path.resolve([&](const CameraSettings& camera) { return resolvedCamera(camera); });
  path_ = std::move(path);
  pathStart_ = frame_ + 1;
  settingsNow_.reset();
  settingsBefore_.reset();
  updateCamera();
}

std::optional<Camera> ParticleAnimation::aheadCamera() const {
  // The horizon grows with how long the motion has lasted (one frame more each frame), up to
  // kPrefetchSeconds: the start of a motion does not ask for half a second's bricks at once
  // (on the 25 GiB torus the first frames of a fly-in read 30-60 MB each without it).
  const double full = kPrefetchSeconds * settings_.output.fps;
  auto horizon = [&](double moving) { return std::min(full, moving + 1); };
  RenderSettings settings = settings_;
  if (path_) {
    const double now = std::max(frame_ - pathStart_, 0);
    if (now >= path_->lastFrame()) return std::nullopt;
    settings.camera = path_->at(now + horizon(now));
    return framingCamera(settings, framing_);
  }
  if (settings_.camera.turntableTurns != 0) {
    const float turn = settings_.camera.turntableTurns * 2 * std::numbers::pi_v<float>;
    const double now = std::max(frame_, 0);
    Camera camera = baseCamera_;
    camera.orbit(turn * static_cast<float>(now + horizon(now)) /
                 static_cast<float>(settings_.output.frames));
    return camera;
  }
  if (!settingsNow_ || !settingsBefore_ || sameCamera(*settingsNow_, *settingsBefore_))
    return std::nullopt;
  settings.camera = extrapolateCamera(resolvedCamera(*settingsBefore_),
                                      resolvedCamera(*settingsNow_), horizon(movingFrames_));
  return framingCamera(settings, framing_);
}

void ParticleAnimation::step() {
  const StepView view = stepView(camera_);
  const std::optional<Camera> ahead = aheadCamera();
  system_->expectView(ahead ? std::optional<StepView>(stepView(*ahead)) : std::nullopt);
  system_->advance(dt_, view);
  // The system moved particles between slots: move their colours and trails with them.
  const std::span<const std::uint32_t> order = system_->reordered();
  if (order.empty()) return;
  std::vector<Rgba> colors(colors_.size());
  for (std::size_t k = 0; k < order.size(); ++k) colors[k] = colors_[order[k]];
  colors_.swap(colors);
  if (history_.empty()) return;
  const std::size_t length = history_.size() / order.size();
  std::vector<Vec3f> history(history_.size());
  std::vector<std::uint32_t> generation(order.size());
  for (std::size_t k = 0; k < order.size(); ++k) {
    std::copy_n(history_.begin() + static_cast<std::ptrdiff_t>(order[k] * length), length,
                history.begin() + static_cast<std::ptrdiff_t>(k * length));
    generation[k] = historyGeneration_[order[k]];
  }
  history_.swap(history);
  historyGeneration_.swap(generation);
}

void ParticleAnimation::warmUp() {
  const auto steps = static_cast<int>(std::lround(settings_.output.warmupSeconds / dt_));
  for (int s = 0; s < steps; ++s) step();
}

void ParticleAnimation::updateCamera() {
  const OutputSettings& out = settings_.output;
  if (path_) {
    RenderSettings settings = settings_;
    settings.camera = path_->at(std::max(frame_ - pathStart_, 0));
    camera_ = framingCamera(settings, framing_);
    return;
  }
  camera_ = baseCamera_;
  if (settings_.camera.turntableTurns != 0) {
    const float turn = settings_.camera.turntableTurns * 2 * std::numbers::pi_v<float>;
    camera_.orbit(turn * static_cast<float>(frame_) / static_cast<float>(out.frames));
  }
}

void ParticleAnimation::followResize(std::span<const std::int64_t> from) {
  const std::size_t n = from.size();
  const std::size_t length = colors_.empty() ? 0 : history_.size() / colors_.size();
  std::vector<Rgba> colors(n, Rgba{0, 0, 0, 0});
  std::vector<Vec3f> history(n * length), tail(n * length);
  // A generation no slot has: recordHistory starts a new particle's trail where it is.
  std::vector<std::uint32_t> generation(length > 0 ? n : 0, UINT32_MAX);
  for (std::size_t k = 0; k < n; ++k) {
    if (from[k] < 0) continue;
    const auto old = static_cast<std::size_t>(from[k]);
    colors[k] = colors_[old];
    if (length == 0) continue;
    std::copy_n(history_.begin() + static_cast<std::ptrdiff_t>(old * length), length,
                history.begin() + static_cast<std::ptrdiff_t>(k * length));
    std::copy_n(tail_.begin() + static_cast<std::ptrdiff_t>(old * length), length,
                tail.begin() + static_cast<std::ptrdiff_t>(k * length));
    generation[k] = historyGeneration_[old];
  }
  colors_.swap(colors);
  alpha_.assign(n, 0);
  sizes_.assign(n, 0);
  if (length > 0) {
    history_.swap(history);
    tail_.swap(tail);
    historyGeneration_.swap(generation);
  }
}

void ParticleAnimation::setView(const CameraSettings& camera, int width, int height) {
  settings_.camera = camera;
  settings_.output.width = width;
  settings_.output.height = height;
  baseCamera_ = framingCamera(settings_, framing_);
  if (frame_ >= 0) updateCamera();
}

void ParticleAnimation::advanceFrame() {
  if (frame_ >= 0)
    for (int s = 0; s < std::max(settings_.output.stepsPerFrame, 1); ++s) step();
  ++frame_;
  updateCamera();
  if (!path_) {
    // The motion a viewer's camera made over the last frame, carried on for prefetching.
    settingsBefore_ = settingsNow_;
    settingsNow_ = settings_.camera;
    const bool moved = settingsBefore_ && !sameCamera(*settingsNow_, *settingsBefore_);
    movingFrames_ = moved ? movingFrames_ + 1 : 0;
  }
  updateAppearance();
  if (!history_.empty()) recordHistory();
}

std::span<const float> ParticleAnimation::colorScalar(const ParticleState& state) const {
  return settings_.colorScalar == ColorScalar::kGradient ? state.gradientMagnitude
                                                         : state.curvature;
}

void ParticleAnimation::updateAppearance() {
  const ParticleState p = system_->state();
  system_->fadeAlpha(alpha_);
  if (rangePending_) {
    // A volume's scalar is known only where the particles are: its range over them at the
    // first frame, after warm-up has brought them onto the surfaces.
    colorRules_.scalar.range = percentileRange(colorScalar(p));
    rangePending_ = false;
  }
  ColorInputs inputs;
  inputs.positions = p.position;
  inputs.normals = p.normal;
  inputs.velocities = p.velocity;
  inputs.scalar = colorScalar(p);
  inputs.ages = p.age;
  inputs.eye = camera_.position;
  inputs.viewDirection = camera_.viewDirection();
  // The particles' light is given in view space (frame_scene.h); Gooch tone wants world space.
  const Vec3f forward = camera_.viewDirection();
  const Vec3f right = normalize(cross(forward, camera_.up));
  const Vec3f up = cross(right, forward);
  const Vec3f light = settings_.particles.light.towardLight;
  inputs.toLight = normalize(right * light.x + up * light.y - forward * light.z);
  inputs.dt = dt_ * static_cast<float>(std::max(settings_.output.stepsPerFrame, 1));
  inputs.firstFrame = frame_ == 0;
  computeParticleColors(colorRules_, inputs, colors_);
  for (std::size_t i = 0; i < colors_.size(); ++i) colors_[i][3] = alpha_[i];
  if (settings_.particles.sizeMode == ParticleSizeMode::kPerParticle) {
    // §3.6, density-adaptive size: a disc's radius grows as 1/sqrt(density) so the gaps
    // between neighbours stay about the same, clamped so single particles stay small.
    const float base = settings_.particles.radiusSpacings * system_->spacing();
    for (std::size_t i = 0; i < sizes_.size(); ++i)
      sizes_[i] = base * std::clamp(1 / std::sqrt(std::max(p.density[i], 1e-3f)), 0.5f, 2.0f);
  }
}

void ParticleAnimation::recordHistory() {
  const ParticleState p = system_->state();
  const std::size_t n = p.position.size();
  const auto length = history_.size() / n;
  historyHead_ = static_cast<int>((static_cast<std::size_t>(historyHead_) + 1) % length);
  historyFilled_ = std::min<int>(historyFilled_ + 1, static_cast<int>(length));
  const auto head = static_cast<std::size_t>(historyHead_);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 4096), [&](const auto& range) {
    for (std::size_t i = range.begin(); i < range.end(); ++i) {
      Vec3f* ring = &history_[i * length];
      // A reborn particle starts a fresh tail instead of a streak across the surface.
      if (frame_ == 0 || historyGeneration_[i] != p.generation[i]) {
        std::fill(ring, ring + length, p.position[i]);
        historyGeneration_[i] = p.generation[i];
      }
      ring[head] = p.position[i];
      Vec3f* tail = &tail_[i * length];
      for (std::size_t j = 0; j < length; ++j) tail[j] = ring[(head + length - j) % length];
    }
  });
}

FrameScene ParticleAnimation::scene() const {
  KINVIS_CHECK(frame_ >= 0);
  const ParticleState p = system_->state();
  const OutputSettings& out = settings_.output;
  FrameScene scene;
  scene.view = camera_.viewMatrix();
  scene.projection =
      camera_.projectionMatrix(static_cast<float>(out.width) / static_cast<float>(out.height));
  scene.background = settings_.background;
  scene.surface = settings_.surface;
  ParticleFrame& frame = scene.particles;
  frame.positions = p.position;
  frame.normals = p.normal;
  frame.colors = colors_;
  // Settings give the perspective radius in particle spacings; the renderer wants world units.
  frame.style = ParticleStyle{static_cast<const ParticleLook&>(settings_.particles),
                              settings_.particles.radiusSpacings * system_->spacing()};
  if (settings_.particles.sizeMode == ParticleSizeMode::kPerParticle) frame.sizes = sizes_;
  if (!tail_.empty()) {
    frame.tail = tail_;
    frame.tailLength = tail_.size() / p.position.size();
  }
  return scene;
}

}  // namespace kinvis
