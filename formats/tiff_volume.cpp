#include "formats/tiff_volume.h"

#include <tiffio.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <span>

#include "base/error.h"
#include "formats/header_text.h"

namespace kinvis {
namespace {

// libtiff reports through process-wide handlers: its errors are kept for the InputError the
// failing call becomes (a thread's last), its warnings (unknown tags and the like) dropped, so
// nothing but kinvis's one line reaches the terminal.
thread_local std::string lastTiffError;

void keepTiffError(const char* module, const char* format, va_list arguments) {
  char text[512];
  std::vsnprintf(text, sizeof text, format, arguments);
  lastTiffError = (module && *module ? std::string(module) + ": " : std::string()) + text;
}

void installTiffHandlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    TIFFSetErrorHandler(keepTiffError);
    TIFFSetWarningHandler(nullptr);
  });
}

struct TiffCloser {
  void operator()(TIFF* tiff) const { TIFFClose(tiff); }
};
using TiffFile = std::unique_ptr<TIFF, TiffCloser>;

TiffFile openTiff(const std::string& path) {
  installTiffHandlers();
  lastTiffError.clear();
  TIFF* tiff = TIFFOpen(path.c_str(), "rm");  // m: no memory mapping (a file may shrink)
  if (!tiff)
    throw InputError("not a TIFF file libtiff can read" +
                         (lastTiffError.empty() ? std::string() : " (" + lastTiffError + ")"),
                     path);
  return TiffFile(tiff);
}

// One slice's layout, from the tags of the directory `tiff` is at.
struct SliceFormat {
  std::uint32_t width = 0, height = 0;
  ScalarType type = ScalarType::kU8;
  bool operator==(const SliceFormat&) const = default;
};

std::string pageName(const std::string& path, int page, bool multiPage) {
  return multiPage ? path + " (page " + std::to_string(page + 1) + ")" : path;
}

SliceFormat sliceFormat(TIFF* tiff, const std::string& where) {
  SliceFormat format;
  std::uint16_t samples = 1, bits = 1, sampleFormat = SAMPLEFORMAT_UINT, photometric = 0;
  if (!TIFFGetField(tiff, TIFFTAG_IMAGEWIDTH, &format.width) ||
      !TIFFGetField(tiff, TIFFTAG_IMAGELENGTH, &format.height) || format.width == 0 ||
      format.height == 0)
    throw InputError("the slice has no width or height", where);
  TIFFGetFieldDefaulted(tiff, TIFFTAG_SAMPLESPERPIXEL, &samples);
  TIFFGetFieldDefaulted(tiff, TIFFTAG_BITSPERSAMPLE, &bits);
  TIFFGetFieldDefaulted(tiff, TIFFTAG_SAMPLEFORMAT, &sampleFormat);
  std::uint32_t depth = 1;
  if (TIFFGetField(tiff, TIFFTAG_IMAGEDEPTH, &depth) && depth > 1)
    throw InputError("a page " + std::to_string(depth) +
                         " voxels deep (SGI's ImageDepth) is not supported; kinvis reads a "
                         "slice a page",
                     where);
  if (samples != 1)
    throw InputError(std::to_string(samples) +
                         " samples per pixel (colour or channels); kinvis reads greyscale "
                         "slices, one sample a pixel",
                     where,
                     "save one channel as its own stack (Fiji: Image > Color > Split Channels)");
  if (TIFFGetField(tiff, TIFFTAG_PHOTOMETRIC, &photometric) && photometric == PHOTOMETRIC_PALETTE)
    throw InputError("a palette (indexed colour) image; kinvis reads greyscale values", where);
  const bool isFloat = sampleFormat == SAMPLEFORMAT_IEEEFP;
  const bool isSigned = sampleFormat == SAMPLEFORMAT_INT;
  if (!isFloat && !isSigned && sampleFormat != SAMPLEFORMAT_UINT)
    throw InputError("sample format " + std::to_string(sampleFormat) +
                         " (complex or undefined) is not supported",
                     where);
  if (isFloat && bits == 32)
    format.type = ScalarType::kF32;
  else if (isFloat && bits == 64)
    format.type = ScalarType::kF64;
  else if (!isFloat && bits == 8)
    format.type = isSigned ? ScalarType::kI8 : ScalarType::kU8;
  else if (!isFloat && bits == 16)
    format.type = isSigned ? ScalarType::kI16 : ScalarType::kU16;
  else if (!isFloat && bits == 32)
    format.type = isSigned ? ScalarType::kI32 : ScalarType::kU32;
  else
    throw InputError(std::to_string(bits) + "-bit " + (isFloat ? "float" : "integer") +
                         " samples are not supported (8, 16 or 32-bit integers, 32 or 64-bit "
                         "floats)",
                     where);
  return format;
}

// A band's bytes kinvis will hold to decode a slice (a row, or a row of tiles) at most: a file
// of a few bytes may declare pages of any size, and none is allocated before its rows decode.
constexpr std::size_t kMaxBandBytes = std::size_t(256) << 20;

// The slice `tiff` is at, decoded a band of rows at a time (one row of a stripped slice, through
// libtiff's scanlines, which decode each strip as they go; a row of tiles of a tiled one).
class SliceBands {
 public:
  SliceBands(TIFF* tiff, const SliceFormat& format, std::string where)
      : tiff_(tiff), format_(format), where_(std::move(where)) {
    const std::size_t voxelBytes = scalarTypeSize(format.type);
    rowBytes_ = std::size_t{format.width} * voxelBytes;
    tiled_ = TIFFIsTiled(tiff) != 0;
    if (tiled_) {
      TIFFGetField(tiff, TIFFTAG_TILEWIDTH, &tileWidth_);
      TIFFGetField(tiff, TIFFTAG_TILELENGTH, &tileHeight_);
      if (tileWidth_ == 0 || tileHeight_ == 0) fail("a tiled slice without a tile size");
      bandRows_ = std::min(tileHeight_, format.height);
    }
    const double bandBytes = static_cast<double>(rowBytes_) * bandRows_;
    if (bandBytes > static_cast<double>(kMaxBandBytes) ||
        (tiled_ && static_cast<double>(tileWidth_) * tileHeight_ * static_cast<double>(voxelBytes) >
                       static_cast<double>(kMaxBandBytes)))
      fail(("a row" + std::string(tiled_ ? " of tiles" : "") + " of " +
            std::to_string(static_cast<std::uint64_t>(bandBytes)) +
            " bytes, more than kinvis decodes at once (256 MiB)")
               .c_str());
    band_.resize(rowBytes_ * bandRows_);
    if (tiled_)
      tile_.resize(std::max<std::size_t>(static_cast<std::size_t>(TIFFTileSize(tiff)),
                                         std::size_t{tileWidth_} * tileHeight_ * voxelBytes));
  }

  // The next band's bytes (rows top to bottom); empty once the slice has been read.
  std::span<const unsigned char> next() {
    if (y_ >= format_.height) return {};
    lastTiffError.clear();
    const std::uint32_t rows = std::min(bandRows_, format_.height - y_);
    if (!tiled_) {
      if (TIFFReadScanline(tiff_, band_.data(), y_, 0) < 0) fail("a row cannot be decoded");
    } else {
      const std::size_t voxelBytes = scalarTypeSize(format_.type);
      for (std::uint32_t x = 0; x < format_.width; x += tileWidth_) {
        if (TIFFReadTile(tiff_, tile_.data(), x, y_, 0, 0) < 0) fail("a tile cannot be decoded");
        const std::size_t bytes = std::min(tileWidth_, format_.width - x) * voxelBytes;
        for (std::uint32_t r = 0; r < rows; ++r)
          std::memcpy(band_.data() + r * rowBytes_ + x * voxelBytes,
                      tile_.data() + std::size_t{r} * tileWidth_ * voxelBytes, bytes);
      }
    }
    y_ += rows;
    return {band_.data(), rows * rowBytes_};
  }

 private:
  [[noreturn]] void fail(const char* what) const {
    throw InputError(
        std::string(what) + (lastTiffError.empty() ? std::string() : ": " + lastTiffError), where_);
  }

  TIFF* tiff_;
  SliceFormat format_;
  std::string where_;
  std::size_t rowBytes_ = 0;
  bool tiled_ = false;
  std::uint32_t tileWidth_ = 0, tileHeight_ = 0, bandRows_ = 1, y_ = 0;
  std::vector<unsigned char> band_, tile_;
};

// ImageJ's description ("ImageJ=1.53t\nimages=40\nslices=40\nunit=micron\nspacing=2.5\n..."):
// its keys, empty when the file has none.
std::map<std::string, std::string> imageJKeys(TIFF* tiff) {
  std::map<std::string, std::string> keys;
  const char* description = nullptr;
  if (!TIFFGetField(tiff, TIFFTAG_IMAGEDESCRIPTION, &description) || !description ||
      std::strncmp(description, "ImageJ=", 7) != 0)
    return keys;
  std::string_view text(description);
  while (!text.empty()) {
    const std::size_t end = std::min(text.find('\n'), text.size());
    const std::string_view line = text.substr(0, end);
    const std::size_t equals = line.find('=');
    if (equals != std::string_view::npos)
      keys[std::string(header_text::trim(line.substr(0, equals)))] =
          std::string(header_text::trim(line.substr(equals + 1)));
    text.remove_prefix(std::min(end + 1, text.size()));
  }
  return keys;
}

// Natural order: runs of digits compare by value, the rest by character.
bool naturalLess(const std::string& a, const std::string& b) {
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit(static_cast<unsigned char>(a[i])) &&
        std::isdigit(static_cast<unsigned char>(b[j]))) {
      std::size_t ei = i, ej = j;
      while (ei < a.size() && std::isdigit(static_cast<unsigned char>(a[ei]))) ++ei;
      while (ej < b.size() && std::isdigit(static_cast<unsigned char>(b[ej]))) ++ej;
      std::string_view da(a.data() + i, ei - i), db(b.data() + j, ej - j);
      while (da.size() > 1 && da.front() == '0') da.remove_prefix(1);
      while (db.size() > 1 && db.front() == '0') db.remove_prefix(1);
      if (da.size() != db.size()) return da.size() < db.size();
      if (da != db) return da < db;
      i = ei;
      j = ej;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j || (a.size() - i == b.size() - j && a < b);
}

}  // namespace

std::vector<std::string> tiffSliceFiles(const std::string& folder) {
  std::vector<std::string> files;
  std::error_code error;
  for (const auto& entry : std::filesystem::directory_iterator(folder, error)) {
    const std::string name = header_text::lowercase(entry.path().filename().string());
    if (entry.is_regular_file(error) && !name.starts_with(".") &&
        (name.ends_with(".tif") || name.ends_with(".tiff")))
      files.push_back(entry.path().string());
  }
  std::sort(files.begin(), files.end(), naturalLess);
  return files;
}

std::unique_ptr<VolumeSource> openTiffVolume(const std::string& path, const std::string& spoolDir,
                                             bool spacingGiven) {
  const bool folder = std::filesystem::is_directory(path);
  const std::vector<std::string> files = folder ? tiffSliceFiles(path) : std::vector{path};
  if (files.empty()) throw InputError("the folder holds no .tif or .tiff slices", path);

  // First the tags of every slice (cheap): the volume's size and type before any is decoded.
  VolumeInfo info;
  info.description = path;
  SliceFormat first;
  std::map<std::string, std::string> imageJ;
  double resolution[2] = {0, 0};
  std::int64_t slices = 0;
  for (const std::string& file : files) {
    const TiffFile tiff = openTiff(file);
    int page = 0;
    do {
      const std::string where = pageName(file, page, !folder);
      if (folder && page > 0)
        throw InputError("a slice file of a folder has several pages", file,
                         "give the multi-page file itself, not its folder");
      const SliceFormat format = sliceFormat(tiff.get(), where);
      if (slices == 0) {
        first = format;
        imageJ = imageJKeys(tiff.get());
        float x = 0, y = 0;
        if (TIFFGetField(tiff.get(), TIFFTAG_XRESOLUTION, &x)) resolution[0] = x;
        if (TIFFGetField(tiff.get(), TIFFTAG_YRESOLUTION, &y)) resolution[1] = y;
      } else if (!(format == first)) {
        throw InputError("the slice is " + std::to_string(format.width) + " × " +
                             std::to_string(format.height) + " " +
                             std::string(scalarTypeName(format.type)) + ", the first " +
                             std::to_string(first.width) + " × " + std::to_string(first.height) +
                             " " + std::string(scalarTypeName(first.type)),
                         where, "every slice of a stack must have the same size and type");
      }
      ++slices;
      ++page;
      lastTiffError.clear();
    } while (TIFFReadDirectory(tiff.get()));
    // The chain of pages ends where a damaged one cannot be read: never a stack cut short.
    if (!lastTiffError.empty())
      throw InputError(
          "page " + std::to_string(page + 1) + " cannot be read (" + lastTiffError + ")", file);
  }
  // ImageJ writes a stack over 4 GB as one page directory with the other slices' bytes after
  // it, which libtiff does not see as pages: never read such a file as one slice.
  if (const auto it = imageJ.find("images"); it != imageJ.end() && !folder) {
    const auto images = header_text::parseInteger(it->second);
    if (images && *images != slices)
      throw InputError("ImageJ's metadata says " + it->second + " images, the file has " +
                           std::to_string(slices) + " page" + (slices == 1 ? "" : "s") +
                           " (ImageJ stores a stack over 4 GB so, which kinvis does not read)",
                       path, "save the stack as BigTIFF, or as a folder of slices");
  }
  info.dims = {first.width, first.height, slices};
  info.type = first.type;
  for (const char* key : {"channels", "frames"})
    if (const auto it = imageJ.find(key); it != imageJ.end() && it->second != "1")
      throw InputError(std::string("an ImageJ hyperstack of ") + it->second + " " + key +
                           "; kinvis reads one scalar volume",
                       path, "save one channel and one time point as its own stack");
  if (!imageJ.empty()) {
    // ImageJ keeps x and y as pixels per unit, z as the spacing itself.
    for (int a = 0; a < 2; ++a)
      if (resolution[a] > 0 && std::isfinite(1 / resolution[a]))
        info.spacing[a] = 1 / resolution[a];
    if (const auto it = imageJ.find("spacing"); it != imageJ.end()) {
      const auto z = header_text::parseFiniteReal(it->second);
      if (!z || !(*z > 0))
        throw InputError(
            "ImageJ's spacing " + header_text::quote(it->second) + " is not a positive number",
            path);
      info.spacing.z = *z;
    }
  } else if (!spacingGiven) {
    info.notes.push_back(
        "the file gives no voxel size (ImageJ's metadata): 1 × 1 × 1 is used "
        "({spacing} sets it)");
  }
  validateVolumeInfo(info, path);

  // Then every slice decoded in order into the spool, a band of rows at a time.
  std::size_t fileIndex = 0, at = 0;  // `at`: bytes of `band` already handed on
  int page = 0;
  TiffFile tiff;
  std::optional<SliceBands> slice;
  std::span<const unsigned char> band;
  const VoxelStream next = [&](unsigned char* data, std::size_t bytes) -> long {
    while (at == band.size()) {
      if (slice) band = slice->next();
      at = 0;
      if (!band.empty()) break;
      // The next slice: the next page of the file, or the next file of the folder.
      if (tiff && !folder && TIFFReadDirectory(tiff.get())) {
        ++page;
      } else {
        if (tiff && folder) ++fileIndex;
        if (fileIndex >= files.size() || (tiff && !folder)) return 0;
        tiff = openTiff(files[fileIndex]);
        page = 0;
      }
      const std::string where = pageName(files[fileIndex], page, !folder);
      if (!(sliceFormat(tiff.get(), where) == first))
        throw InputError("the slice changed while it was read", where);
      slice.emplace(tiff.get(), first, where);
    }
    const std::size_t n = std::min(bytes, band.size() - at);
    std::memcpy(data, band.data() + at, n);
    at += n;
    return static_cast<long>(n);
  };
  return spoolVolume(info, next, spoolDir);
}

}  // namespace kinvis
