// The viewer's camera moves, as changes to CameraSettings (render_settings.h), so that what the
// mouse did is what a preset saves and `kinvis render --preset` shows: a trackball orbit about
// the screen's axes (no gimbal lock: the roll absorbs what azimuth and elevation cannot), a pan
// of the target, a zoom towards the point under the cursor, views along the axes. No GL.
#pragma once

#include "base/vec.h"
#include "runtime/render/particle_animation.h"
#include "runtime/render/render_settings.h"

namespace kinvis {

// What the moves need to know of the picture.
struct ViewFrame {
  Vec3f dataUp{0, 1, 0};  // Framing::up, what camera.up auto means
  int width = 1, height = 1;
};

// `camera` made explicit: the distance and target of the fitted camera it describes (a no-op
// when camera.distance is already set), so that pan and zoom can change them.
CameraSettings explicitCamera(const RenderSettings& settings, const Framing& framing);

// Turns the view as a trackball: `right` radians about the screen's up (a drag to the right
// turns the data with it) and `down` radians about the screen's right axis.
void orbitCamera(CameraSettings& camera, const ViewFrame& frame, float right, float down);
// A turntable step: `degrees` about the up axis (positive: counter-clockwise from above), and
// `upDegrees` of elevation.
void turnCamera(CameraSettings& camera, float degrees, float upDegrees = 0);
// Moves the target (and the camera with it) so the data follows a drag of (dx, dy) pixels.
void panCamera(CameraSettings& camera, const ViewFrame& frame, float dx, float dy);
// Divides the distance by `factor` (> 1 nearer), keeping the point under the cursor (x, y in
// pixels, top-left origin) where it is on screen.
void zoomCamera(CameraSettings& camera, const ViewFrame& frame, float factor, float x, float y);
// Views along the axes, as `render --camera`: 1 front, 2 back, 3 right, 4 left, 5 top,
// 6 bottom. Keeps the target and distance.
void axisView(CameraSettings& camera, int view);

// The world point on the line through pixel (x, y) at window depth `depth` (as the depth buffer
// holds it): what a click picks.
Vec3f unprojectPixel(const Camera& camera, const ViewFrame& frame, float x, float y, float depth);

}  // namespace kinvis
