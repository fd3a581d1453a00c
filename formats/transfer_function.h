// 1-D transfer functions: scalar value -> opacity (and colour, kept for rendering later).
#pragma once

#include <array>
#include <string>
#include <vector>

namespace kinvis {

// Piecewise-linear in the scalar value; clamped to the end points outside their range.
struct TransferFunction {
  struct OpacityPoint {
    double value;
    double opacity;  // in [0, 1]
  };
  struct ColorPoint {
    double value;
    std::array<double, 3> rgb;  // each in [0, 1]
  };
  std::vector<OpacityPoint> opacity;  // sorted by value, at least one point
  std::vector<ColorPoint> color;      // sorted by value, may be empty
  std::string name;
  // What of the file kinvis did not use (ParaView's midpoints and sharpness), to tell the user;
  // empty when everything was used.
  std::string ignored;

  double opacityAt(double value) const;
  // Linear between the colour points, the same way; white when there are none.
  std::array<double, 3> colorAt(double value) const;
  // The default over a data range: opacity ramps linearly from 0 at the lowest 5 % of the range
  // to 1 at the top, so background (the minimum) is transparent and the brightest structures
  // are opaque; colour is cool-to-warm.
  static TransferFunction defaultForRange(double minValue, double maxValue);
  // JSON text in kinvis's own form, stored in the store's attributes and read back by info.
  std::string toJson() const;
  static TransferFunction fromJson(const std::string& text, const std::string& where);
};

// Reads a transfer function file. Two forms are accepted:
//  - ParaView's JSON colormap preset (a list of objects, or one object, with "Points":
//    [x, opacity, midpoint, sharpness, ...] and optional "RGBPoints": [x, r, g, b, ...]); a
//    file of several presets needs the one's name, as "FILE:NAME";
//  - a plain text list of points, one "value opacity" pair per line, '#' starting a comment.
// Throws InputError naming the file and line on malformed input.
TransferFunction readTransferFunction(const std::string& path);

}  // namespace kinvis
