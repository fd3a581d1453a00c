// An 8-bit RGBA picture in memory: what the renderer reads back and what PNG files and movie
// frames hold. Rows run top to bottom, pixels left to right, four bytes (r, g, b, a) each.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace kinvis {

struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgba;  // width * height * 4 bytes, top row first

  Image() = default;
  Image(int imageWidth, int imageHeight)
      : width(imageWidth),
        height(imageHeight),
        rgba(static_cast<std::size_t>(imageWidth) * static_cast<std::size_t>(imageHeight) * 4) {}

  std::size_t byteOffset(int x, int y) const {
    return (static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
            static_cast<std::size_t>(x)) *
           4;
  }
  std::array<std::uint8_t, 4> pixel(int x, int y) const {
    const std::size_t at = byteOffset(x, y);
    return {rgba[at], rgba[at + 1], rgba[at + 2], rgba[at + 3]};
  }
  void setPixel(int x, int y, std::array<std::uint8_t, 4> value) {
    const std::size_t at = byteOffset(x, y);
    for (std::size_t c = 0; c < 4; ++c) rgba[at + c] = value[c];
  }
};

}  // namespace kinvis
