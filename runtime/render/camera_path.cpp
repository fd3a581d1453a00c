#include "runtime/render/camera_path.h"

#include <algorithm>
#include <array>
#include <cmath>

#include <nlohmann/json.hpp>

#include "base/check.h"
#include "base/error.h"
#include "base/text_file.h"

namespace kinvis {
namespace {

// The interpolated quantities of a keyframe's camera, in the order below.
constexpr std::size_t kValues = 8;
using Values = std::array<double, kValues>;

Values valuesOf(const CameraSettings& c) {
  return {c.azimuthDegrees,
          c.elevationDegrees,
          c.rollDegrees,
          c.fovDegrees,
          std::log(static_cast<double>(c.distance)),
          c.target[0],
          c.target[1],
          c.target[2]};
}

CameraSettings cameraOf(const Values& v, CameraSettings c) {
  c.azimuthDegrees = static_cast<float>(v[0]);
  // A spline may overshoot a little past a keyframe at the settings' limits.
  c.elevationDegrees = static_cast<float>(std::clamp(v[1], -90.0, 90.0));
  c.rollDegrees = static_cast<float>(v[2]);
  c.fovDegrees = static_cast<float>(std::clamp(v[3], 5.0, 150.0));
  c.distance = static_cast<float>(std::exp(v[4]));
  c.target = {static_cast<float>(v[5]), static_cast<float>(v[6]), static_cast<float>(v[7])};
  return c;
}

}  // namespace

bool sameCamera(const CameraSettings& a, const CameraSettings& b) {
  return a.up == b.up && a.azimuthDegrees == b.azimuthDegrees &&
         a.elevationDegrees == b.elevationDegrees && a.fovDegrees == b.fovDegrees &&
         a.margin == b.margin && a.turntableTurns == b.turntableTurns &&
         a.rollDegrees == b.rollDegrees && a.distance == b.distance && a.target == b.target;
}

CameraSettings extrapolateCamera(const CameraSettings& before, const CameraSettings& now,
                                 double steps) {
  KINVIS_CHECK(before.distance > 0 && now.distance > 0);
  const Values v0 = valuesOf(before), v1 = valuesOf(now);
  Values v{};
  for (std::size_t i = 0; i < kValues; ++i) v[i] = v1[i] + steps * (v1[i] - v0[i]);
  return cameraOf(v, now);
}

CameraPath::CameraPath(std::vector<Keyframe> keyframes, Interpolation interpolation,
                       std::string_view where)
    : keyframes_(std::move(keyframes)), interpolation_(interpolation) {
  const std::string place(where);
  if (keyframes_.empty()) throw UsageError(place + ": a camera path needs at least one keyframe");
  for (std::size_t k = 0; k < keyframes_.size(); ++k) {
    const double frame = keyframes_[k].frame;
    if (!std::isfinite(frame) || frame < 0 || frame > 1e7)
      throw UsageError(place + ": keyframe " + std::to_string(k + 1) +
                       ": the frame must be a number from 0 to 10000000");
    if (k > 0 && !(frame > keyframes_[k - 1].frame))
      throw UsageError(place + ": keyframe " + std::to_string(k + 1) +
                       ": frames must increase from keyframe to keyframe");
    if (keyframes_[k].camera.up != keyframes_.front().camera.up)
      throw UsageError(place + ": keyframe " + std::to_string(k + 1) +
                       ": camera.up differs from the first keyframe's (one up axis per path)");
    if (keyframes_[k].camera.turntableTurns != 0)
      throw UsageError(place + ": keyframe " + std::to_string(k + 1) +
                       ": a camera path cannot turn a turntable too (set camera.turntable 0)");
  }
}

CameraPath CameraPath::fromJson(std::string_view text, const RenderSettings& base,
                                std::string_view where) {
  const std::string place(where);
  nlohmann::json root;
  try {
    root = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    throw UsageError(place + ": not valid JSON (" + std::string(e.what()) + ")");
  }
  if (!root.is_object()) throw UsageError(place + ": a camera path must be a JSON object");
  Interpolation interpolation = Interpolation::kSpline;
  for (const auto& [key, value] : root.items()) {
    if (key == "keyframes" || key == "kinvis") continue;
    if (key != "interpolation")
      throw UsageError(place + ": unknown key \"" + key + "\"",
                       "a camera path has \"interpolation\" and \"keyframes\"");
    if (value == "linear")
      interpolation = Interpolation::kLinear;
    else if (value == "spline")
      interpolation = Interpolation::kSpline;
    else
      throw UsageError(place + ": interpolation must be \"linear\" or \"spline\"");
  }
  if (!root.contains("keyframes") || !root["keyframes"].is_array())
    throw UsageError(place + ": \"keyframes\" must be an array of keyframe objects");
  std::vector<Keyframe> keyframes;
  RenderSettings settings = base;
  std::size_t k = 0;
  for (nlohmann::json key : root["keyframes"]) {
    const std::string name = place + ": keyframe " + std::to_string(++k);
    if (!key.is_object() || !key.contains("frame") || !key["frame"].is_number())
      throw UsageError(name + ": a keyframe is an object with a number \"frame\"");
    const double frame = key["frame"].get<double>();
    key.erase("frame");
    applyPresetJson(settings, nlohmann::json{{"camera", key}}.dump(), name);
    try {
      validateSettings(settings);
    } catch (const UsageError& error) {
      throw UsageError(name + ": " + error.problem(), error.hint());
    }
    keyframes.push_back({frame, settings.camera});
  }
  return CameraPath(std::move(keyframes), interpolation, where);
}

CameraPath CameraPath::read(const std::string& path, const RenderSettings& base) {
  return fromJson(readTextFile(path, "camera path"), base, path);
}

void CameraPath::resolve(const std::function<CameraSettings(const CameraSettings&)>& framed) {
  for (Keyframe& key : keyframes_)
    if (!(key.camera.distance > 0)) {
      const CameraSettings resolved = framed(key.camera);
      KINVIS_CHECK(resolved.distance > 0);
      key.camera.distance = resolved.distance;
      key.camera.target = resolved.target;
    }
}

bool CameraPath::resolved() const {
  return std::all_of(keyframes_.begin(), keyframes_.end(),
                     [](const Keyframe& key) { return key.camera.distance > 0; });
}

CameraSettings CameraPath::at(double frame) const {
  KINVIS_CHECK(resolved());
  const std::vector<Keyframe>& keys = keyframes_;
  if (keys.size() == 1 || frame <= keys.front().frame) return keys.front().camera;
  if (frame >= keys.back().frame) return keys.back().camera;
  const auto next = std::upper_bound(keys.begin(), keys.end(), frame,
                                     [](double f, const Keyframe& key) { return f < key.frame; });
  const std::size_t k1 = static_cast<std::size_t>(next - keys.begin()), k0 = k1 - 1;
  const double t0 = keys[k0].frame, t1 = keys[k1].frame, span = t1 - t0;
  const double u = (frame - t0) / span;
  const Values p0 = valuesOf(keys[k0].camera), p1 = valuesOf(keys[k1].camera);
  Values v{};
  if (interpolation_ == Interpolation::kLinear) {
    for (std::size_t i = 0; i < kValues; ++i) v[i] = p0[i] + u * (p1[i] - p0[i]);
    return cameraOf(v, keys[k0].camera);
  }
  // Catmull-Rom for keyframes at uneven frames: the tangent at a keyframe is the slope between
  // its neighbours (one-sided at the ends), in value per frame; cubic Hermite between.
  auto tangent = [&](std::size_t k, std::size_t i) {
    const std::size_t before = k > 0 ? k - 1 : k, after = k + 1 < keys.size() ? k + 1 : k;
    return (valuesOf(keys[after].camera)[i] - valuesOf(keys[before].camera)[i]) /
           (keys[after].frame - keys[before].frame);
  };
  const double u2 = u * u, u3 = u2 * u;
  const double h00 = 2 * u3 - 3 * u2 + 1, h10 = u3 - 2 * u2 + u, h01 = -2 * u3 + 3 * u2,
               h11 = u3 - u2;
  for (std::size_t i = 0; i < kValues; ++i)
    v[i] = h00 * p0[i] + h10 * span * tangent(k0, i) + h01 * p1[i] + h11 * span * tangent(k1, i);
  return cameraOf(v, keys[k0].camera);
}

std::string CameraPath::toJson() const {
  nlohmann::ordered_json root;
  root["interpolation"] = interpolation_ == Interpolation::kLinear ? "linear" : "spline";
  root["keyframes"] = nlohmann::ordered_json::array();
  for (const Keyframe& key : keyframes_) {
    RenderSettings settings;
    settings.camera = key.camera;
    const nlohmann::ordered_json preset = nlohmann::ordered_json::parse(presetJson(settings));
    nlohmann::ordered_json entry = {{"frame", key.frame}};
    for (const auto& [name, value] : preset["camera"].items()) entry[name] = value;
    root["keyframes"].push_back(entry);
  }
  return root.dump(2) + "\n";
}

}  // namespace kinvis
