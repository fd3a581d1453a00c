// The viewer's transfer-function editor (issue 14): a store's opacity curve drawn over a
// histogram of its values (ViewerScene::histogram, one coarse level, log counts), with control
// points to drag, add (a click on empty space) and remove (a right click), the colour strip
// under it, a colormap to choose (viridis, cool-warm, grayscale, or the colours of a ParaView
// JSON preset or a kinvis point list loaded from a file). The viewer applies what it returns
// through ViewerScene::setTransferFunction; the functions below without ImGui are what the
// script's `tf` and `colormap` actions call too.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "formats/transfer_function.h"

namespace kinvis {

// The colormaps the editor offers, by name.
std::span<const std::string_view> transferColormaps();
// `function` with its colour points replaced by `colormap`'s (one of transferColormaps()) over
// its opacity points' value range (or [low, high] when they span none), 33 points. Throws
// UsageError naming the maps for another name.
TransferFunction withColormap(TransferFunction function, std::string_view colormap, double low,
                              double high);
// Opacity points from words "VALUE:OPACITY" (the script's `tf`), sorted by value as written;
// InputError naming `where` and the word for a malformed one, an opacity outside [0, 1] or
// values out of order.
std::vector<TransferFunction::OpacityPoint> parseOpacityPoints(std::span<const std::string> words,
                                                               std::string_view where);

class TransferEditor {
 public:
  // Draws the editor into the current ImGui window over `counts` (bins over [low, high]) and
  // edits `function`; returns whether it changed this frame. `level` says which level the
  // histogram is of. A file that fails to load is left in status().
  bool draw(TransferFunction& function, std::span<const std::uint64_t> counts, double low,
            double high, int level);
  // Whether a point is being dragged (the viewer applies a drag a few times a second and when
  // it is let go).
  bool dragging() const { return dragging_ >= 0; }
  const std::string& status() const { return status_; }

 private:
  int dragging_ = -1;
  int colormap_ = 0;  // into the combo: 0 the function's own colours, then transferColormaps()
  char path_[512] = "";
  std::string status_;
};

}  // namespace kinvis
