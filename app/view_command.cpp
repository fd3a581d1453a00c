// `kinvis view`: a mesh, a store or the built-in ball in a window, with every setting of
// `render` in a panel generated from the settings table, the camera under the mouse, live
// statistics, picking, screenshots and presets `render --preset` reproduces. Scripted with
// --script (runtime/view/viewer_script.h), which is how the tests drive it.
#include <imgui.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cfloat>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "app/commands.h"
#include "base/atomic_file.h"
#include "base/error.h"
#include "base/interrupt.h"
#include "formats/movie_writer.h"
#include "formats/png_image.h"
#include "formats/store.h"
#include "runtime/bricks/brick_cache.h"
#include "runtime/particles/volume_particles.h"
#include "runtime/render/gl/renderer.h"
#include "runtime/view/settings_panel.h"
#include "runtime/view/transfer_editor.h"
#include "runtime/view/view_camera.h"
#include "runtime/view/viewer_scene.h"
#include "runtime/view/viewer_script.h"
#include "runtime/view/window_context.h"

namespace kinvis::app {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double millisecondsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// The last few seconds of one statistic, for the plots.
class History {
 public:
  static constexpr std::size_t kLength = 1200;  // 40 s at 30 frames/s (the plots show the end)
  void add(float value) {
    if (values_.size() == kLength) values_.erase(values_.begin());
    values_.push_back(value);
  }
  // The last kShown values.
  void plot(const char* label, const char* overlay) const {
    constexpr std::size_t kShown = 240;
    const std::size_t first = values_.size() > kShown ? values_.size() - kShown : 0;
    ImGui::PlotLines(label, values_.data() + first, static_cast<int>(values_.size() - first), 0,
                     overlay, 0.0f, FLT_MAX, ImVec2(0, 36));
  }
  std::size_t size() const { return values_.size(); }
  float last() const { return values_.empty() ? 0.0f : values_.back(); }
  // The q-quantile (0.5 the median) of what is held; 0 when empty.
  float quantile(double q) const {
    if (values_.empty()) return 0;
    std::vector<float> sorted = values_;
    std::sort(sorted.begin(), sorted.end());
    const auto i = static_cast<std::size_t>(q * static_cast<double>(sorted.size() - 1) + 0.5);
    return sorted[std::min(i, sorted.size() - 1)];
  }

 private:
  std::vector<float> values_;
};

constexpr const char* kHelpLines[] = {
    "left drag       orbit (a trackball)",
    "right/middle drag  pan",
    "wheel           zoom towards the cursor",
    "click           pick: the fields under the cursor",
    "F               fit the data in the window",
    "R               reset the camera",
    "1-6             front, back, right, left, top, bottom",
    "space           pause / resume",
    ".               one step (paused)",
    "Z               seed the particles again",
    "P               screenshot (PNG beside the working folder)",
    "H or F1         this help",
    "Esc             quit",
};

class Viewer {
 public:
  Viewer(const ViewCommand& command, WindowContext& window, ViewerScene& scene)
      : command_(command), window_(window), scene_(scene) {
    width_ = askedWidth_ = window_.framebufferWidth();
    height_ = askedHeight_ = window_.framebufferHeight();
    camera_ = scene_.settings().camera;
    initialCamera_ = camera_;
    scene_.setView(camera_, width_, height_);
    renderer_ = std::make_unique<Renderer>(width_, height_);
    uploadSurface();
    if (scene_.isStore()) editedTransfer_ = scene_.shownTransfer();
    if (!command.scriptPath.empty()) {
      script_ = readViewerScript(command.scriptPath);
      scripted_ = true;
    }
  }

  int run() {
    while (!window_.shouldClose()) {
      // Ctrl-C (or SIGTERM) in the terminal closes the window as Esc does, reported cancelled.
      signalInterrupter().throwIfInterrupted("kinvis view");
      const auto frameStart = Clock::now();
      const WindowInput& input = window_.beginFrame();
      resizeIfNeeded();
      if (scripted_) runScript();
      if (!window_.shouldClose()) {
        handleInput(input);
        simulate();
        const auto drawStart = Clock::now();
        renderer_->draw(scene_.animation().scene());
        renderer_->present(width_, height_);
        drawMs_.add(static_cast<float>(millisecondsSince(drawStart)));
        recordFrame();
        reportFailures();
        drawInterface();
      } else {
        ImGui::EndFrame();
      }
      if (windowShotPath_.empty()) {
        window_.endFrame();
      } else {
        Image shot;
        window_.endFrame(&shot);
        savePng(windowShotPath_, shot);
        std::fprintf(stderr, "kinvis: saved %s (the window)\n", windowShotPath_.c_str());
        windowShotPath_.clear();
      }
      frameMs_.add(static_cast<float>(millisecondsSince(frameStart)));
      collectStatistics();
    }
    stopRecording();
    return 0;
  }

 private:
  ViewFrame frame() const { return {scene_.framing().up, width_, height_}; }

  // The scene's surface and volume into `renderer` (the window's, or a screenshot's); a
  // store's context is held on the host only while it is uploaded.
  void uploadSurface(Renderer& renderer) {
    scene_.restoreContext();
    if (scene_.mesh())
      renderer.setSurface(*scene_.mesh());
    else if (const Isosurface* surface = scene_.isosurface())
      renderer.setSurface(surface->mesh.positions, surface->normals, surface->mesh.triangles);
    else
      renderer.clearSurface();
    if (const VolumeTexture* volume = scene_.volume())
      renderer.setVolume(*volume);
    else
      renderer.clearVolume();
    scene_.contextUploaded();
  }
  void uploadSurface() {
    uploadSurface(*renderer_);
    surfaceVersion_ = scene_.surfaceVersion();
  }
  // Written under a temporary name and renamed, so a failed write leaves no partial PNG.
  static void savePng(const fs::path& path, const Image& image) {
    const fs::path temporary = path.string() + ".partial.png";
    writePng(temporary, image);
    fs::rename(temporary, path);
  }

  void resizeIfNeeded() {
    const int w = window_.framebufferWidth(), h = window_.framebufferHeight();
    if (w <= 0 || h <= 0 || (w == width_ && h == height_)) return;
    width_ = w;
    height_ = h;
    askedWidth_ = w;  // the user's drag, or what was asked, arrived
    askedHeight_ = h;
    renderer_->resize(w, h);
    scene_.setView(camera_, w, h);
  }

  // ---- what the panel, the keys, the mouse and the script all call ----

  void setCamera(const CameraSettings& camera) {
    camera_ = camera;
    scene_.setView(camera_, width_, height_);
  }
  CameraSettings movableCamera() const {
    RenderSettings settings = scene_.settings();
    settings.camera = camera_;
    settings.output.width = width_;
    settings.output.height = height_;
    return explicitCamera(settings, scene_.framing());
  }
  void applySettings(RenderSettings settings, bool reseed = false) {
    // The frame is the window's: a size set in the panel, a script or a preset resizes it.
    if (settings.output.width != askedWidth_ || settings.output.height != askedHeight_) {
      askedWidth_ = settings.output.width;
      askedHeight_ = settings.output.height;
      window_.resize(askedWidth_, askedHeight_);
    }
    settings.output.width = width_;
    settings.output.height = height_;
    scene_.apply(settings, reseed);
    camera_ = scene_.settings().camera;
    if (scene_.surfaceVersion() != surfaceVersion_) uploadSurface();
    scene_.setView(camera_, width_, height_);
  }
  void setSetting(const std::string& key, const std::string& text) {
    RenderSettings settings = presetSettings();
    applySettingText(settings, key, text);
    applySettings(settings);
  }
  void orbit(float right, float down) {
    CameraSettings camera = movableCamera();
    orbitCamera(camera, frame(), right, down);
    setCamera(camera);
  }
  void pan(float dx, float dy) {
    CameraSettings camera = movableCamera();
    panCamera(camera, frame(), dx, dy);
    setCamera(camera);
  }
  void zoom(float factor, float x, float y) {
    CameraSettings camera = movableCamera();
    zoomCamera(camera, frame(), factor, x, y);
    setCamera(camera);
  }
  void fit() {
    CameraSettings camera = camera_;
    camera.distance = 0;
    setCamera(camera);
  }
  void view(int which) {
    CameraSettings camera = camera_;
    axisView(camera, which);
    setCamera(camera);
  }
  void reset() { applySettings(scene_.settings(), true); }
  void advance() {
    const auto start = Clock::now();
    scene_.advanceFrame();
    simulateMs_ = millisecondsSince(start);
    // Issue 15: the context's windows as they follow the view (the whole when it changed).
    if (scene_.surfaceVersion() != surfaceVersion_) {
      uploadSurface();
    } else if (scene_.windowsVersion() != windowsVersion_) {
      if (const Isosurface* surface = scene_.isosurface())
        renderer_->setSurface(surface->mesh.positions, surface->normals, surface->mesh.triangles);
      if (const VolumeTexture* volume = scene_.volume()) renderer_->setVolumeWindows(*volume);
      scene_.contextUploaded();
    }
    windowsVersion_ = scene_.windowsVersion();
  }
  void pick(float x, float y) {
    const double scale = window_.pixelScale();
    const auto px = static_cast<int>(x * scale), py = static_cast<int>(y * scale);
    renderer_->draw(scene_.animation().scene());
    const std::optional<float> depth = renderer_->depthAt(px, py);
    if (!depth) {
      picked_ = "nothing under the cursor";
    } else {
      const Vec3f world =
          unprojectPixel(scene_.animation().camera(), frame(), static_cast<float>(px) + 0.5f,
                         static_cast<float>(py) + 0.5f, *depth);
      picked_ = scene_.pick(world).text();
    }
    std::fprintf(stderr, "kinvis: pick %d, %d: %s\n", px, py, picked_.c_str());
  }
  fs::path nextScreenshotPath() const {
    for (int i = 1;; ++i) {
      char name[64];
      std::snprintf(name, sizeof name, "kinvis-view-%03d.png", i);
      if (!fs::exists(name)) return name;
    }
  }
  // The frame drawn offscreen at width x height: the same view, discs and lines scaled with
  // the frame's height so the picture looks as the window does.
  void screenshot(const fs::path& path, int width, int height) {
    refuseToReplace(path, "the screenshot");
    if (width <= 0 || height <= 0) {
      width = width_;
      height = height_;
    }
    Image image;
    FrameScene frameScene = scene_.animation().scene();
    if (width == width_ && height == height_) {
      renderer_->draw(frameScene);
      renderer_->readBack(image);
    } else {
      const float scale = static_cast<float>(height) / static_cast<float>(height_);
      frameScene.projection = scene_.animation().camera().projectionMatrix(
          static_cast<float>(width) / static_cast<float>(height));
      frameScene.particles.style.pixelDiameter *= scale;
      frameScene.particles.style.lineWidthPixels *= scale;
      Renderer offscreen(width, height);
      uploadSurface(offscreen);
      offscreen.render(frameScene, image);
    }
    savePng(path, image);
    status_ = "saved " + path.string() + " (" + std::to_string(width) + "x" +
              std::to_string(height) + ")";
    std::fprintf(stderr, "kinvis: %s\n", status_.c_str());
  }
  void refuseToReplace(const fs::path& path, const std::string& what) const {
    if (!command_.force && fs::exists(path))
      throw OutputError(what + " already exists", path.string(), "use --force to replace it");
  }
  // What the tests check: the particles' count and motion, and the cache.
  void report(const fs::path& path) {
    refuseToReplace(path, "the report");
    const KineticSystem& system = scene_.animation().system();
    const ParticleState state = system.state();
    std::vector<float> alpha(state.position.size());
    system.fadeAlpha(alpha);
    double speed = 0;
    for (const Vec3f& v : state.velocity) speed += length(v);
    nlohmann::ordered_json json = {
        {"frame", scene_.animation().frameIndex()},
        {"particles", state.position.size()},
        {"visible", std::count_if(alpha.begin(), alpha.end(), [](float a) { return a > 0.5f; })},
        {"spacing", system.spacing()},
        {"mean_speed",
         state.velocity.empty() ? 0.0 : speed / static_cast<double>(state.velocity.size())},
        {"coherence", localVelocityCoherence(state.position, state.velocity, 3 * system.spacing())},
        {"paused", paused_},
        {"frame_ms",
         {{"median", frameMs_.quantile(0.5)},
          {"p99", frameMs_.quantile(0.99)},
          {"max", frameMs_.quantile(1.0)},
          {"frames", frameMs_.size()}}},
        {"simulate_ms", {{"median", simulateHistory_.quantile(0.5)}}},
        {"draw_ms", {{"median", drawMs_.quantile(0.5)}}},
        {"window", {width_, height_}},
        {"renderer", window_.rendererName()},
        {"level", scene_.volumeSystem() ? scene_.volumeSystem()->level() : -1},
        {"level_samples", scene_.volumeSystem() ? scene_.volumeSystem()->lastStep().levelSamples
                                                : std::vector<std::size_t>{}},
        {"wanted_level_samples",
         scene_.volumeSystem() ? scene_.volumeSystem()->lastStep().wantedSamples : 0},
        {"transfer_ms", transferMs_}};
    if (BrickCache* cache = scene_.cache()) {
      const BrickCacheStatistics stats = cache->statistics();
      json["cache"] = {{"hits", stats.hits},
                       {"misses", stats.misses},
                       {"loads", stats.loads},
                       {"bytes_read", stats.bytesRead},
                       {"resident", stats.residentBytes}};
      json["measured_bytes_read"] = stats.bytesRead - std::min(stats.bytesRead, bytesAtReset_);
      // The share of particles where the transfer function shown is opaque (on a surface).
      const VolumeParticles& p = scene_.volumeSystem()->particles();
      std::size_t opaque = 0;
      for (std::size_t i = 0; i < p.size(); ++i)
        if (p.level[i] >= 0 && p.opacity[i] > 0) ++opaque;
      json["opaque_share"] =
          p.size() > 0 ? static_cast<double>(opaque) / static_cast<double>(p.size()) : 0.0;
    }
    writeFileAtomically(path, json.dump(2) + "\n");
  }
  // A movie (or a folder of frames) of the picture, through render's writer, one frame per
  // window frame; `frames` 0 records until stopped.
  void startRecording(const fs::path& path, int frames) {
    recording_ = openFrameSink(path, scene_.settings().output.fps, command_.force);
    recordLeft_ = frames;
    status_ = "recording " + path.string();
  }
  void stopRecording() {
    if (!recording_) return;
    std::unique_ptr<FrameSink> sink = std::move(recording_);
    sink->finish();
    status_ =
        "recorded " + std::to_string(sink->framesWritten()) + " frames to " + sink->path().string();
    std::fprintf(stderr, "kinvis: %s\n", status_.c_str());
  }
  void recordFrame() {
    if (!recording_) return;
    Image image;
    renderer_->readBack(image);
    recording_->write(image);
    if (recordLeft_ > 0 && --recordLeft_ == 0) stopRecording();
  }
  RenderSettings presetSettings() const {
    RenderSettings settings = scene_.settings();
    settings.camera = camera_;
    settings.output.width = askedWidth_;
    settings.output.height = askedHeight_;
    return settings;
  }
  // A store seen through another transfer function, from the next frame.
  void setTransfer(const TransferFunction& transfer) {
    transferPending_ = false;
    const auto start = Clock::now();
    transferApplied_ = start;
    try {
      scene_.setTransferFunction(transfer);
    } catch (...) {
      editedTransfer_ = scene_.shownTransfer();
      throw;
    }
    editedTransfer_ = scene_.shownTransfer();
    if (scene_.surfaceVersion() != surfaceVersion_) uploadSurface();
    transferMs_ = millisecondsSince(start);
  }
  void savePreset(const fs::path& path) {
    refuseToReplace(path, "the preset");
    writeFileAtomically(path, presetFileText(presetSettings(), scene_.input(), scene_.transfer()));
    status_ = "saved " + path.string();
    std::fprintf(stderr, "kinvis: %s\n", status_.c_str());
  }
  void loadPreset(const std::string& path) {
    RenderSettings settings = scene_.settings();
    applyPresetJson(settings, readPresetFile(path), path);
    const std::optional<TransferFunction> transfer = presetTransfer(path);
    if (transfer && !scene_.isStore())
      throw UsageError("the preset has a transfer function, and a mesh has no scalar to map");
    applySettings(settings, true);
    if (transfer) setTransfer(*transfer);
    status_ = "loaded " + path;
  }

  // ---- the script ----

  void runScript() {
    // wait N: N frames simulated (one after each iteration), then the next action.
    if (waitFrames_ > 0 && --waitFrames_ > 0) return;
    while (next_ < script_.size() && waitFrames_ == 0 && !window_.shouldClose()) {
      const ScriptAction& action = script_[next_++];
      try {
        runAction(action);
      } catch (const Error& error) {
        throw Error(error.code(), error.problem(),
                    command_.scriptPath + ":" + std::to_string(action.line) +
                        (error.where().empty() ? "" : ": " + error.where()),
                    error.hint());
      }
    }
    // A script that ends without quit leaves the window to the user.
  }

  void runAction(const ScriptAction& a) {
    const auto number = [&](std::size_t i, float fallback) {
      return i < a.numbers.size() ? a.numbers[i] : fallback;
    };
    constexpr float kDegrees = 3.14159265358979f / 180.0f;
    switch (a.kind) {
      case ScriptAction::kSet:
        setSetting(a.words[0], a.words[1]);
        break;
      case ScriptAction::kBudget:
        setSetting("output.particles", a.words[0]);
        break;
      case ScriptAction::kOrbit: {
        CameraSettings camera = camera_;
        turnCamera(camera, a.numbers[0], number(1, 0));
        setCamera(camera);
        break;
      }
      case ScriptAction::kTrackball:
        orbit(a.numbers[0] * kTrackballRadiansPerPixel, a.numbers[1] * kTrackballRadiansPerPixel);
        break;
      case ScriptAction::kPan:
        pan(a.numbers[0], a.numbers[1]);
        break;
      case ScriptAction::kZoom:
        zoom(a.numbers[0], number(1, 0.5f * static_cast<float>(width_)),
             number(2, 0.5f * static_cast<float>(height_)));
        break;
      case ScriptAction::kView:
        view(static_cast<int>(a.numbers[0]));
        break;
      case ScriptAction::kFit:
        fit();
        break;
      case ScriptAction::kResetCamera:
        setCamera(initialCamera_);
        break;
      case ScriptAction::kReset:
        reset();
        break;
      case ScriptAction::kPause:
        paused_ = true;
        break;
      case ScriptAction::kResume:
        paused_ = false;
        break;
      case ScriptAction::kStep:
        for (int i = 0; i < static_cast<int>(a.numbers[0]); ++i) advance();
        break;
      case ScriptAction::kWait:
        waitFrames_ = static_cast<int>(a.numbers[0]);
        break;
      case ScriptAction::kPick:
        pick(a.numbers[0], a.numbers[1]);
        break;
      case ScriptAction::kScreenshot:
        screenshot(a.words[0], a.width, a.height);
        break;
      case ScriptAction::kWindowShot:
        refuseToReplace(a.words[0], "the window shot");
        windowShotPath_ = a.words[0];
        break;
      case ScriptAction::kReport:
        report(a.words[0]);
        break;
      case ScriptAction::kResetStatistics:
        frameMs_ = drawMs_ = simulateHistory_ = hitHistory_ = readHistory_ = History();
        if (BrickCache* cache = scene_.cache()) bytesAtReset_ = cache->statistics().bytesRead;
        break;
      case ScriptAction::kRecord:
        startRecording(a.words[0], static_cast<int>(a.numbers[0]));
        waitFrames_ = static_cast<int>(a.numbers[0]);
        break;
      case ScriptAction::kTransfer: {
        TransferFunction transfer = scene_.shownTransfer();
        transfer.opacity = a.opacity;
        setTransfer(transfer);
        break;
      }
      case ScriptAction::kColormap: {
        const ViewerScene::Histogram& histogram = scene_.histogram();
        setTransfer(
            withColormap(scene_.shownTransfer(), a.words[0], histogram.low, histogram.high));
        break;
      }
      case ScriptAction::kTransferFile:
        setTransfer(readTransferFunction(a.words[0]));
        break;
      case ScriptAction::kSavePreset:
        savePreset(a.words[0]);
        break;
      case ScriptAction::kLoadPreset:
        loadPreset(a.words[0]);
        break;
      case ScriptAction::kQuit:
        window_.requestClose();
        break;
    }
    (void)kDegrees;
  }

  // ---- the mouse and the keys ----

  static constexpr float kTrackballRadiansPerPixel = 0.01f;

  void handleInput(const WindowInput& in) {
    if (!in.panelWantsKeyboard) {
      for (ViewKey key : in.keys) {
        switch (key) {
          case ViewKey::kF:
            fit();
            break;
          case ViewKey::kR:
            setCamera(initialCamera_);
            break;
          case ViewKey::kH:
          case ViewKey::kF1:
            showHelp_ = !showHelp_;
            break;
          case ViewKey::k1:
            view(1);
            break;
          case ViewKey::k2:
            view(2);
            break;
          case ViewKey::k3:
            view(3);
            break;
          case ViewKey::k4:
            view(4);
            break;
          case ViewKey::k5:
            view(5);
            break;
          case ViewKey::k6:
            view(6);
            break;
          case ViewKey::kSpace:
            paused_ = !paused_;
            break;
          case ViewKey::kPeriod:
            stepOnce_ = true;
            break;
          case ViewKey::kZ:
            guarded([&] { reset(); });
            break;
          case ViewKey::kP:
            guarded([&] { screenshot(nextScreenshotPath(), shotWidth_, shotHeight_); });
            break;
          case ViewKey::kEscape:
            window_.requestClose();
            break;
        }
      }
    }
    if (in.panelWantsMouse) return;
    if (in.left && (in.dragX != 0 || in.dragY != 0))
      orbit(static_cast<float>(in.dragX) * kTrackballRadiansPerPixel,
            static_cast<float>(in.dragY) * kTrackballRadiansPerPixel);
    if ((in.right || in.middle) && (in.dragX != 0 || in.dragY != 0)) {
      const double scale = window_.pixelScale();
      pan(static_cast<float>(in.dragX * scale), static_cast<float>(in.dragY * scale));
    }
    if (in.scroll != 0) {
      const double scale = window_.pixelScale();
      zoom(std::pow(1.15f, static_cast<float>(in.scroll)), static_cast<float>(in.mouseX * scale),
           static_cast<float>(in.mouseY * scale));
    }
    if (in.leftClicked) pick(static_cast<float>(in.mouseX), static_cast<float>(in.mouseY));
  }

  // An action from the interface whose failure is a message in the window, not the end.
  template <typename Action>
  void guarded(Action&& action) {
    try {
      action();
    } catch (const Error& error) {
      status_ = error.message(commandLineFlag);
      std::fprintf(stderr, "kinvis: %s\n", status_.c_str());
    }
  }

  void simulate() {
    simulateMs_ = 0;
    if (paused_) {
      if (std::exchange(stepOnce_, false)) advance();
      return;
    }
    // `speed` animation frames per window frame, as `render` makes them.
    accumulated_ += speed_;
    double total = 0;
    while (accumulated_ >= 1) {
      accumulated_ -= 1;
      advance();
      total += simulateMs_;
    }
    simulateMs_ = total;
  }

  void reportFailures() {
    for (const std::string& failure : scene_.takeFailures()) {
      std::fprintf(stderr, "kinvis: %s\n", failure.c_str());
      status_ = failure;
    }
  }

  void collectStatistics() {
    simulateHistory_.add(static_cast<float>(simulateMs_));
    const auto now = Clock::now();
    if (BrickCache* cache = scene_.cache()) {
      const BrickCacheStatistics stats = cache->statistics();
      const double seconds = std::chrono::duration<double>(now - lastStatistics_).count();
      if (seconds > 0 && lastBytesRead_ <= stats.bytesRead)
        readHistory_.add(static_cast<float>(static_cast<double>(stats.bytesRead - lastBytesRead_) /
                                            (1 << 20) / seconds));
      lastBytesRead_ = stats.bytesRead;
      const std::uint64_t hits = stats.hits - std::min(stats.hits, lastHits_);
      const std::uint64_t misses = stats.misses - std::min(stats.misses, lastMisses_);
      lastHits_ = stats.hits;
      lastMisses_ = stats.misses;
      hitHistory_.add(static_cast<float>(100.0 * hitRate(hits, misses)));
      residentMiB_ = static_cast<double>(stats.residentBytes) / (1 << 20);
      budgetMiB_ = static_cast<double>(cache->budgetBytes()) / (1 << 20);
    }
    lastStatistics_ = now;
  }

  // ---- the interface ----

  void drawInterface() {
    drawPanel();
    drawStatistics();
    if (showHelp_) drawHelp();
  }

  void drawPanel() {
    ImGui::SetNextWindowPos(ImVec2(8, 8), ImGuiCond_FirstUseEver);
    ImGui::SetNextWindowSize(ImVec2(430, static_cast<float>(height_) * 0.85f),
                             ImGuiCond_FirstUseEver);
    ImGui::Begin("kinvis");
    ImGui::TextWrapped("%s: %s", scene_.input().empty() ? "built-in ball" : scene_.input().c_str(),
                       scene_.description().c_str());
    if (ImGui::Button(paused_ ? "Resume" : "Pause")) paused_ = !paused_;
    ImGui::SameLine();
    if (ImGui::Button("Step")) stepOnce_ = paused_ = true;
    ImGui::SameLine();
    if (ImGui::Button("Reset")) guarded([&] { reset(); });
    ImGui::SameLine();
    if (ImGui::Button("Fit")) fit();
    // The budget, as output.particles: reached over a second, particles born or retired.
    int budget = scene_.settings().output.particles;
    if (ImGui::SliderInt("particles", &budget, 100, 2000000, "%d", ImGuiSliderFlags_Logarithmic))
      budgetEdit_ = budget;
    if (ImGui::IsItemHovered())
      ImGui::SetTooltip("the particle budget (output.particles); drag, or ctrl+click to type");
    if (budgetEdit_ && !ImGui::IsItemActive()) {
      const int wanted = std::exchange(budgetEdit_, 0);
      guarded([&] { setSetting("output.particles", std::to_string(wanted)); });
    }
    ImGui::SliderFloat("speed", &speed_, 0.1f, 4.0f, "%.2fx", ImGuiSliderFlags_Logarithmic);
    if (ImGui::IsItemHovered())
      ImGui::SetTooltip("animation frames per window frame (1: as render makes them)");
    ImGui::InputInt2("screenshot size", shotSize_.data());
    shotWidth_ = std::clamp(shotSize_[0], 16, 16384);
    shotHeight_ = std::clamp(shotSize_[1], 16, 16384);
    if (ImGui::Button("Screenshot (P)"))
      guarded([&] { screenshot(nextScreenshotPath(), shotWidth_, shotHeight_); });
    ImGui::SameLine();
    ImGui::SetNextItemWidth(150);
    ImGui::InputText("##preset", presetPath_, sizeof presetPath_);
    if (ImGui::IsItemHovered()) ImGui::SetTooltip("the preset file to save or load");
    ImGui::SameLine();
    if (ImGui::Button("Save")) guarded([&] { savePreset(presetPath_); });
    ImGui::SameLine();
    if (ImGui::Button("Load")) guarded([&] { loadPreset(presetPath_); });
    if (!recording_) {
      if (ImGui::Button("Record")) guarded([&] { startRecording(recordPath_, 0); });
    } else if (ImGui::Button("Stop")) {
      guarded([&] { stopRecording(); });
    }
    ImGui::SameLine();
    ImGui::SetNextItemWidth(150);
    ImGui::InputText("##movie", recordPath_, sizeof recordPath_);
    if (ImGui::IsItemHovered())
      ImGui::SetTooltip("a .mp4 or .webm movie (ffmpeg), or a folder of PNG frames");
    if (!status_.empty()) ImGui::TextWrapped("%s", status_.c_str());
    if (!picked_.empty()) ImGui::TextWrapped("pick: %s", picked_.c_str());
    if (scene_.isStore() &&
        ImGui::CollapsingHeader("Transfer function", ImGuiTreeNodeFlags_DefaultOpen))
      drawTransferEditor();
    ImGui::Separator();
    RenderSettings edited = presetSettings();
    ImGui::PushItemWidth(-190);  // room for the names
    const std::vector<std::string> changed = drawSettingsPanel(edited);
    ImGui::PopItemWidth();
    if (!changed.empty()) guarded([&] { applySettings(edited); });
    ImGui::End();
  }

  // Edits apply at once when a point is let go (or a colormap or file chosen), and about four
  // times a second while one is dragged: each application recolours the volume.
  void drawTransferEditor() {
    const ViewerScene::Histogram* histogram = nullptr;
    guarded([&] { histogram = &scene_.histogram(); });
    if (!histogram) return;
    if (transferEditor_.draw(editedTransfer_, histogram->counts, histogram->low, histogram->high,
                             histogram->level))
      transferPending_ = true;
    if (ImGui::Button("Store's own")) {
      editedTransfer_ = scene_.ownTransfer();
      transferPending_ = true;
    }
    if (ImGui::IsItemHovered())
      ImGui::SetTooltip("the transfer function the store was preprocessed with");
    bool withoutFields = false;
    guarded([&] { withoutFields = scene_.showsWithoutDerivedFields(); });
    if (withoutFields)
      ImGui::TextWrapped(
          "No particles where this shows what the store's own function hides: the store keeps "
          "gradient, curvature and direction only near what its own shows (preprocess with "
          "--derived-fields everywhere to explore).");
    constexpr double kDragApplyMs = 250;
    if (transferPending_ &&
        (!transferEditor_.dragging() || millisecondsSince(transferApplied_) > kDragApplyMs)) {
      const TransferFunction wanted = editedTransfer_;
      guarded([&] { setTransfer(wanted); });
      // While a drag goes on, the point dragged stays where the mouse put it.
      if (transferEditor_.dragging()) editedTransfer_ = wanted;
    }
  }

  void drawStatistics() {
    const float width = 300;
    ImGui::SetNextWindowPos(ImVec2(static_cast<float>(width_) - width - 8, 8), ImGuiCond_Always);
    ImGui::SetNextWindowSize(ImVec2(width, 0), ImGuiCond_Always);
    ImGui::SetNextWindowBgAlpha(0.6f);
    ImGui::Begin("statistics", nullptr,
                 ImGuiWindowFlags_NoDecoration | ImGuiWindowFlags_NoMove |
                     ImGuiWindowFlags_NoFocusOnAppearing | ImGuiWindowFlags_NoNav);
    const float frame = frameMs_.last();
    ImGui::Text("%.1f frames/s, %.1f ms a frame", frame > 0 ? 1000.0 / frame : 0.0,
                static_cast<double>(frame));
    char overlay[64];
    std::snprintf(overlay, sizeof overlay, "frame %.1f ms", static_cast<double>(frame));
    frameMs_.plot("##frame", overlay);
    std::snprintf(overlay, sizeof overlay, "simulate %.1f ms",
                  static_cast<double>(simulateHistory_.last()));
    simulateHistory_.plot("##simulate", overlay);
    std::snprintf(overlay, sizeof overlay, "draw %.1f ms", static_cast<double>(drawMs_.last()));
    drawMs_.plot("##draw", overlay);
    ImGui::Text("%zu particles%s", scene_.animation().system().state().position.size(),
                paused_ ? " (paused)" : "");
    if (const VolumeParticleSystem* system = scene_.volumeSystem()) {
      ImGui::Text("resident %.0f of %.0f MiB", residentMiB_, budgetMiB_);
      // The levels sampled (issue 15: chosen from the view within the budget).
      const VolumeStepStatistics& step = system->lastStep();
      std::size_t sampled = 0;
      for (std::size_t count : step.levelSamples) sampled += count;
      std::string levels = "levels";
      for (std::size_t l = 0; l < step.levelSamples.size() && sampled > 0; ++l) {
        if (step.levelSamples[l] == 0) continue;
        char part[32];
        std::snprintf(
            part, sizeof part, " %zu: %.0f%%", l,
            100.0 * static_cast<double>(step.levelSamples[l]) / static_cast<double>(sampled));
        levels += part;
      }
      ImGui::TextUnformatted(levels.c_str());
      if (sampled > 0 && ImGui::IsItemHovered())
        ImGui::SetTooltip(
            "particles sampling each level; %.1f %% at the level the view wants "
            "(--lod-pixel-error), seeded on level %d",
            100.0 * static_cast<double>(step.wantedSamples) / static_cast<double>(sampled),
            system->level());
      std::snprintf(overlay, sizeof overlay, "cache hits %.1f %%",
                    static_cast<double>(hitHistory_.last()));
      hitHistory_.plot("##hits", overlay);
      std::snprintf(overlay, sizeof overlay, "read %.1f MiB/s",
                    static_cast<double>(readHistory_.last()));
      readHistory_.plot("##read", overlay);
    }
    ImGui::TextDisabled("H: help");
    ImGui::End();
  }

  void drawHelp() {
    ImGui::SetNextWindowPos(
        ImVec2(static_cast<float>(width_) * 0.5f, static_cast<float>(height_) * 0.5f),
        ImGuiCond_Always, ImVec2(0.5f, 0.5f));
    ImGui::Begin("keys and mouse", &showHelp_,
                 ImGuiWindowFlags_AlwaysAutoResize | ImGuiWindowFlags_NoCollapse);
    for (const char* line : kHelpLines) ImGui::TextUnformatted(line);
    ImGui::End();
  }

  const ViewCommand& command_;
  WindowContext& window_;
  ViewerScene& scene_;
  std::unique_ptr<Renderer> renderer_;
  int width_ = 0, height_ = 0, surfaceVersion_ = 0, windowsVersion_ = 0;
  int askedWidth_ = 0, askedHeight_ = 0;  // the window size last asked for (or given)
  CameraSettings camera_, initialCamera_;
  bool paused_ = false, stepOnce_ = false, showHelp_ = false;
  float speed_ = 1;
  double accumulated_ = 0, simulateMs_ = 0;
  std::vector<ScriptAction> script_;
  std::size_t next_ = 0;
  int waitFrames_ = 0;
  bool scripted_ = false;
  std::array<int, 2> shotSize_{3840, 2160};
  int shotWidth_ = 3840, shotHeight_ = 2160;
  char presetPath_[512] = "view.preset.json";
  char recordPath_[512] = "view.mp4";
  int budgetEdit_ = 0;  // a budget dragged to, applied when the slider is let go
  std::unique_ptr<FrameSink> recording_;
  int recordLeft_ = 0;
  std::string status_, picked_, windowShotPath_;
  History frameMs_, drawMs_, simulateHistory_, hitHistory_, readHistory_;
  Clock::time_point lastStatistics_ = Clock::now();
  std::uint64_t lastBytesRead_ = 0, lastHits_ = 0, lastMisses_ = 0, bytesAtReset_ = 0;
  double residentMiB_ = 0, budgetMiB_ = 0;
  // Stores: the function the editor shows (the scene's, plus edits not applied yet).
  TransferFunction editedTransfer_;
  TransferEditor transferEditor_;
  bool transferPending_ = false;
  Clock::time_point transferApplied_ = Clock::now();
  double transferMs_ = 0;  // the last function's application, uploads included
};

// A message in the window (a file that failed to load) until the user closes it.
void showUntilClosed(WindowContext& window, const std::string& message) {
  std::fprintf(stderr, "kinvis: %s\n", message.c_str());
  while (!window.shouldClose() && !signalInterrupter().interrupted()) {
    window.beginFrame();
    window.clear({0.08f, 0.09f, 0.11f});
    const ImVec2 size(static_cast<float>(window.framebufferWidth()) * 0.6f, 0);
    ImGui::SetNextWindowPos(ImVec2(static_cast<float>(window.framebufferWidth()) * 0.2f,
                                   static_cast<float>(window.framebufferHeight()) * 0.3f));
    ImGui::SetNextWindowSize(size);
    ImGui::Begin("kinvis could not open the input", nullptr,
                 ImGuiWindowFlags_NoCollapse | ImGuiWindowFlags_NoMove);
    ImGui::TextWrapped("%s", message.c_str());
    if (ImGui::Button("Close")) window.requestClose();
    ImGui::End();
    window.endFrame();
  }
}

}  // namespace

int runView(const ViewCommand& command) {
  CommandProgress progress(command.progressStyle);
  RenderSettings settings = resolveSettings({}, command.preset, command.settings);
  RenderCommand asRender;
  asRender.input = command.input;
  asRender.preset = command.preset;
  asRender.transferFunctionPath = command.transferFunctionPath;
  RunSource source = runSource(asRender, progress);
  if (!source.input.empty() && !fs::exists(source.input))
    throw InputError("no such file", source.input, "check the path");
  if (!source.input.empty() && !kinvis::store::hasStoreSignature(source.input) &&
      looksLikeVolumeFile(source.input))
    throw InputError("is a volume: view shows meshes and stores", source.input,
                     "preprocess it into a store first, e.g. kinvis preprocess " + source.input +
                         " -o volume.kvs, then view the store");
  // The window first: without a display there is nothing to load for.
  WindowContext window("kinvis view " + source.input, settings.output.width,
                       settings.output.height);
  settings.output.width = window.framebufferWidth();
  settings.output.height = window.framebufferHeight();
  progress.note("loading " +
                (source.input.empty() ? std::string("the built-in ball") : source.input));
  std::unique_ptr<ViewerScene> loaded;
  try {
    loaded = std::make_unique<ViewerScene>(source.input, settings, source.transfer,
                                           command.reproducible, progress.interrupter());
  } catch (const Error& error) {
    // Interactively, the message is shown in the window too, until it is closed.
    if (command.scriptPath.empty() && error.code() != ExitCode::kCancelled) {
      showUntilClosed(window, error.message(commandLineFlag));  // and on stderr, once
      return static_cast<int>(error.code());
    }
    throw;
  }
  ViewerScene& scene = *loaded;
  if (scene.transfer() && !scene.transfer()->ignored.empty())
    progress.note("note: " + command.transferFunctionPath +
                  ": not used: " + scene.transfer()->ignored);
  Viewer viewer(command, window, scene);
  return viewer.run();
}

}  // namespace kinvis::app
