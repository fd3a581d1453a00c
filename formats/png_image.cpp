#include "formats/png_image.h"

#include <fcntl.h>
#include <png.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>
#include <vector>

#include "base/atomic_file.h"
#include "base/check.h"
#include "base/error.h"

namespace kinvis {
namespace {

// libpng's simplified API reports errors through png_image::message instead of longjmp, which
// would skip C++ destructors; png_image_free releases what a failed call left behind.
struct PngImageGuard {
  png_image image;
  PngImageGuard() {
    std::memset(&image, 0, sizeof image);
    image.version = PNG_IMAGE_VERSION;
  }
  ~PngImageGuard() { png_image_free(&image); }
  PngImageGuard(const PngImageGuard&) = delete;
  PngImageGuard& operator=(const PngImageGuard&) = delete;
};

std::vector<unsigned char> readWholeFile(const std::filesystem::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    const int error = errno;
    throw InputError(
        error == ENOENT ? std::string("no such file") : "cannot open: " + systemErrorText(error),
        path.string());
  }
  std::vector<unsigned char> bytes;
  unsigned char buffer[1 << 16];
  for (;;) {
    const ssize_t got = ::read(fd, buffer, sizeof buffer);
    if (got < 0) {
      if (errno == EINTR) continue;
      const int error = errno;
      ::close(fd);
      throw InputError("cannot read: " + systemErrorText(error), path.string());
    }
    if (got == 0) break;
    bytes.insert(bytes.end(), buffer, buffer + got);
  }
  ::close(fd);
  return bytes;
}

}  // namespace

void writePng(const std::filesystem::path& path, const Image& image) {
  KINVIS_CHECK(image.width > 0 && image.height > 0);
  KINVIS_CHECK_EQ(image.rgba.size(), static_cast<std::size_t>(image.width) *
                                         static_cast<std::size_t>(image.height) * 4);
  PngImageGuard png;
  png.image.width = static_cast<png_uint_32>(image.width);
  png.image.height = static_cast<png_uint_32>(image.height);
  png.image.format = PNG_FORMAT_RGBA;
  const png_int_32 rowStride = image.width * 4;
  // Encode to memory first (a size query, then the bytes) so all file errors come from write(2),
  // with errno, rather than from inside libpng.
  png_alloc_size_t encodedBytes = 0;
  if (!png_image_write_to_memory(&png.image, nullptr, &encodedBytes, 0, image.rgba.data(),
                                 rowStride, nullptr))
    throw OutputError(std::string("cannot encode PNG: ") + png.image.message, path.string());
  std::vector<unsigned char> encoded(encodedBytes);
  if (!png_image_write_to_memory(&png.image, encoded.data(), &encodedBytes, 0, image.rgba.data(),
                                 rowStride, nullptr))
    throw OutputError(std::string("cannot encode PNG: ") + png.image.message, path.string());

  writeFileAtomically(path, {reinterpret_cast<const char*>(encoded.data()), encodedBytes});
}

Image readPng(const std::filesystem::path& path) {
  const std::vector<unsigned char> bytes = readWholeFile(path);
  static constexpr unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (bytes.size() < sizeof kSignature || std::memcmp(bytes.data(), kSignature, 8) != 0)
    throw InputError("not a PNG file (no PNG signature)", path.string());

  PngImageGuard png;
  if (!png_image_begin_read_from_memory(&png.image, bytes.data(), bytes.size()))
    throw InputError(std::string("malformed PNG: ") + png.image.message, path.string());
  png.image.format = PNG_FORMAT_RGBA;
  // 16384 x 16384 RGBA is 1 GiB: far beyond any frame kinvis writes, so a larger header is a
  // damaged or hostile file rather than a picture to allocate for.
  if (png.image.width > 16384 || png.image.height > 16384)
    throw InputError("PNG too large: " + std::to_string(png.image.width) + "x" +
                         std::to_string(png.image.height),
                     path.string(), "kinvis reads PNGs up to 16384 pixels on a side");
  Image image(static_cast<int>(png.image.width), static_cast<int>(png.image.height));
  if (!png_image_finish_read(&png.image, nullptr, image.rgba.data(), image.width * 4, nullptr))
    throw InputError(std::string("malformed or truncated PNG: ") + png.image.message,
                     path.string());
  return image;
}

}  // namespace kinvis
