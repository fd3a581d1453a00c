// A camera that moves along keyframes (issue 15): `render --camera-path FILE` and `bench
// --camera-path FILE` / `--fly-in` take one, and knowing the whole path lets a store's
// particles request the bricks of the next frames' views before they are needed.
//
// The file is JSON:
//   {"interpolation": "spline",            // or "linear"; default spline
//    "keyframes": [
//      {"frame": 0},                        // the run's own camera (framing the data)
//      {"frame": 90, "distance": 40, "target": [120, 80, 60], "azimuth": 60},
//      {"frame": 150, "elevation": 45}]}
// Each keyframe holds a frame number (increasing, fractional allowed) and any of the keys of a
// preset's "camera" section (azimuth, elevation, roll, fov, distance, target, margin, up), read
// and checked as a preset's are; a key it leaves out keeps the previous keyframe's value (the
// first keyframe's, the run's settings). So a view saved from `kinvis view` is a keyframe as it
// stands. Between keyframes the camera's angles, field of view and target are interpolated
// (Catmull-Rom through the keyframes, or linearly) and its distance in its logarithm, so a
// zoom over a factor of a thousand is as smooth at the end as at the start. Before the first
// keyframe the camera is the first's, after the last the last's.
#pragma once

#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "runtime/render/render_settings.h"

namespace kinvis {

// Whether two camera settings give the same view.
bool sameCamera(const CameraSettings& a, const CameraSettings& b);
// The camera `steps` times as far past `now` as `now` is past `before` (both with a distance:
// angles, field of view and target carried on linearly, the distance in its logarithm).
CameraSettings extrapolateCamera(const CameraSettings& before, const CameraSettings& now,
                                 double steps);

class CameraPath {
 public:
  enum class Interpolation { kLinear, kSpline };
  struct Keyframe {
    double frame = 0;
    CameraSettings camera;
  };

  // At least one keyframe, frames finite, non-negative and increasing; one up axis for all
  // (UsageError naming `where` otherwise).
  CameraPath(std::vector<Keyframe> keyframes, Interpolation interpolation,
             std::string_view where = "camera path");
  // The file's text, its keys read over `base` (UsageError naming `where` and the keyframe).
  static CameraPath fromJson(std::string_view text, const RenderSettings& base,
                             std::string_view where);
  // Reads `path` (InputError when it cannot be read or is over 16 MiB).
  static CameraPath read(const std::string& path, const RenderSettings& base);

  // Gives every keyframe that frames the data (distance 0) the distance and target `framed`
  // returns for it, so that the path can be interpolated.
  void resolve(const std::function<CameraSettings(const CameraSettings&)>& framed);
  bool resolved() const;
  // The camera at `frame` (resolved() must hold).
  CameraSettings at(double frame) const;

  const std::vector<Keyframe>& keyframes() const { return keyframes_; }
  Interpolation interpolation() const { return interpolation_; }
  double lastFrame() const { return keyframes_.back().frame; }
  // The path as its file's JSON (what fromJson reads back).
  std::string toJson() const;

 private:
  std::vector<Keyframe> keyframes_;
  Interpolation interpolation_;
};

}  // namespace kinvis
