// 1-D transfer functions: scalar value -> opacity (and colour, kept for rendering later).
#pragma once

#include <array>
#include <string>
#include <vector>

namespace kinvis {

class ValueHistogram;
struct DefaultTransfer;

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
  // The largest opacity over the values [low, high]: at an end or at a point between.
  double maxOpacityOver(double low, double high) const;
  // Where the opacity is not zero, as closed intervals [low, high] in increasing order, apart
  // and not touching (the closures of its parts, merged; ends may be infinite). [a, b] meets one
  // of them whenever maxOpacityOver(a, b) > 0, and only then, but where it only touches an end
  // or is a single value where the opacity falls to zero between non-zero stretches.
  std::vector<std::array<double, 2>> nonZeroIntervals() const;
  // Linear between the colour points, the same way; white when there are none.
  std::array<double, 3> colorAt(double value) const;
  // The default over a data range: opacity ramps linearly from 0 at the lowest 5 % of the range
  // to 1 at the top, so background (the minimum) is transparent and the brightest structures
  // are opaque; colour is cool-to-warm.
  static TransferFunction defaultForRange(double minValue, double maxValue);
  // The default for data with this histogram (what preprocess uses without --tf): opacity
  // rises from 0 at Otsu's threshold, the value that best separates the histogram's classes,
  // to 1 a quarter of the way to the 99.5th percentile, so the brightest class is opaque and
  // background transparent. Where the values above the first threshold split again around a
  // peak of their own (a CT's air, then soft tissue and bone), the upper threshold is taken,
  // so that the bone is seen rather than the skin. Colours run cool to warm over the opaque
  // values.
  static DefaultTransfer defaultForHistogram(const ValueHistogram& histogram);
  // JSON text in kinvis's own form, stored in the store's attributes and read back by info.
  std::string toJson() const;
  static TransferFunction fromJson(const std::string& text, const std::string& where);
};

struct DefaultTransfer {
  TransferFunction function;
  double threshold = 0;    // opacity 0 here and below
  double opaqueShare = 0;  // of the values, the share above the threshold
  int classes = 2;         // Otsu's classes the choice was made among
  // One line for the user: "opaque above 412 (full at 530), 6.1 % of voxels: Otsu's threshold
  // of the top of three classes".
  std::string explanation;
};

// Reads a transfer function file. Two forms are accepted:
//  - ParaView's JSON colormap preset (a list of objects, or one object, with "Points":
//    [x, opacity, midpoint, sharpness, ...] and optional "RGBPoints": [x, r, g, b, ...]); a
//    file of several presets needs the one's name, as "FILE:NAME";
//  - a plain text list of points, one "value opacity" pair per line, '#' starting a comment.
// Throws InputError naming the file and line on malformed input.
TransferFunction readTransferFunction(const std::string& path);

}  // namespace kinvis
