#include "formats/nifti.h"

#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string_view>
#include <utility>
#include <vector>

#include "base/error.h"
#include "formats/header_text.h"
#include "formats/oriented_volume.h"

namespace kinvis {
namespace {

constexpr std::size_t kNifti1Bytes = 348, kNifti2Bytes = 540;

// The header's bytes, in either byte order.
class HeaderBytes {
 public:
  HeaderBytes(std::vector<unsigned char> bytes, bool swap)
      : bytes_(std::move(bytes)), swap_(swap) {}
  template <typename T>
  T at(std::size_t offset) const {
    static_assert(std::is_arithmetic_v<T>);
    using Bits =
        std::conditional_t<sizeof(T) == 2, std::uint16_t,
                           std::conditional_t<sizeof(T) == 4, std::uint32_t, std::uint64_t>>;
    Bits bits;
    std::memcpy(&bits, bytes_.data() + offset, sizeof bits);
    if (swap_) {
      if constexpr (sizeof(T) == 2) bits = __builtin_bswap16(bits);
      if constexpr (sizeof(T) == 4) bits = __builtin_bswap32(bits);
      if constexpr (sizeof(T) == 8) bits = __builtin_bswap64(bits);
    }
    return std::bit_cast<T>(bits);
  }
  std::string_view text(std::size_t offset, std::size_t size) const {
    return {reinterpret_cast<const char*>(bytes_.data()) + offset, size};
  }

 private:
  std::vector<unsigned char> bytes_;
  bool swap_;
};

// Up to `limit` bytes from the start of `path`, through zlib (which passes a file that is not
// gzip-compressed through unchanged); `compressed` says which it was.
std::vector<unsigned char> readStart(const std::string& path, std::size_t limit, bool& compressed) {
  gzFile file = gzopen(path.c_str(), "rb");
  if (!file) throw InputError("cannot open: " + systemErrorText(errno), path);
  std::vector<unsigned char> bytes(limit);
  std::size_t got = 0;
  while (got < limit) {
    const int n = gzread(file, bytes.data() + got, static_cast<unsigned>(limit - got));
    if (n < 0) {
      int code = 0;
      const std::string message = gzerror(file, &code);
      gzclose(file);
      throw InputError("corrupt gzip data: " + message, path);
    }
    if (n == 0) break;
    got += static_cast<std::size_t>(n);
  }
  compressed = gzdirect(file) == 0;
  gzclose(file);
  bytes.resize(got);
  return bytes;
}

std::string formatReal(double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%.17g", value);
  return text;
}

// The voxel type by datatype alone: bitpix, which some old writers get wrong, is ignored, as
// nibabel and nifti1_io ignore it.
ScalarType niftiType(int datatype, const std::string& path) {
  ScalarType type;
  switch (datatype) {
    case 2:
      type = ScalarType::kU8;
      break;
    case 4:
      type = ScalarType::kI16;
      break;
    case 8:
      type = ScalarType::kI32;
      break;
    case 16:
      type = ScalarType::kF32;
      break;
    case 64:
      type = ScalarType::kF64;
      break;
    case 256:
      type = ScalarType::kI8;
      break;
    case 512:
      type = ScalarType::kU16;
      break;
    case 768:
      type = ScalarType::kU32;
      break;
    case 1024:
    case 1280:
      throw InputError(
          "datatype " + std::to_string(datatype) + ": 64-bit integer voxels are not supported",
          path, "convert the volume to 32-bit integers or float");
    case 32:
    case 1792:
    case 2048:
      throw InputError("datatype " + std::to_string(datatype) +
                           ": complex voxels are not supported; kinvis reads scalar volumes",
                       path, "save the magnitude as a real volume");
    case 128:
    case 2304:
      throw InputError("datatype " + std::to_string(datatype) +
                           ": colour (RGB) voxels are not supported; kinvis reads scalar volumes",
                       path);
    case 1:
      throw InputError("datatype 1: one-bit voxels are not supported", path,
                       "save the mask as 8-bit integers");
    default:
      throw InputError("unknown datatype " + std::to_string(datatype), path);
  }
  return type;
}

// The qform's rotation (nifti1.h: a unit quaternion with b, c, d stored, a = sqrt(1 - b² - c²
// - d²)), times the voxel sizes, the last one negated when pixdim[0] (qfac) is negative.
std::array<Vec3d, 3> qformColumns(double b, double c, double d, double qfac, Vec3d size) {
  double a = 1 - (b * b + c * c + d * d);
  if (a < 1e-7) {
    // As nifti1_io: a quaternion a little too long is renormalised, a = 0.
    const double norm = std::sqrt(b * b + c * c + d * d);
    b /= norm;
    c /= norm;
    d /= norm;
    a = 0;
  } else {
    a = std::sqrt(a);
  }
  const double r[3][3] = {
      {a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)},
      {2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b)},
      {2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b}};
  const double scale[3] = {size.x, size.y, qfac < 0 ? -size.z : size.z};
  std::array<Vec3d, 3> columns;
  for (int j = 0; j < 3; ++j)
    columns[static_cast<std::size_t>(j)] = {r[0][j] * scale[j], r[1][j] * scale[j],
                                            r[2][j] * scale[j]};
  return columns;
}

}  // namespace

NiftiHeader readNiftiHeader(const std::string& path) {
  NiftiHeader header;
  std::string headerPath = path;
  const std::string lower = header_text::lowercase(path);
  const bool pair = lower.ends_with(".hdr") || lower.ends_with(".img");
  if (pair) {
    const std::string stem = path.substr(0, path.size() - 4);
    const std::string extension = path.substr(path.size() - 4);
    const bool upper = extension[1] == 'H' || extension[1] == 'I';
    headerPath = stem + (upper ? ".HDR" : ".hdr");
    header.dataPath = stem + (upper ? ".IMG" : ".img");
    for (const auto& [part, role] : {std::pair{headerPath, "header"}, {header.dataPath, "image"}})
      if (!header_text::isRegularFile(part))
        throw InputError(std::string("the pair's ") + role + " file " + part + " does not exist",
                         path, "a .hdr / .img pair needs both files");
  } else {
    header.dataPath = path;
  }
  bool compressed = false;
  std::vector<unsigned char> bytes = readStart(headerPath, kNifti2Bytes, compressed);
  if (bytes.size() < kNifti1Bytes)
    throw InputError("the file has " + std::to_string(bytes.size()) +
                         " bytes, too few for a NIfTI header (348 or 540)",
                     headerPath);
  std::int32_t size;
  std::memcpy(&size, bytes.data(), sizeof size);
  const bool swap = size != 348 && size != 540;
  if (swap) size = static_cast<std::int32_t>(__builtin_bswap32(static_cast<std::uint32_t>(size)));
  if (size != 348 && size != 540)
    throw InputError(
        "not a NIfTI file: its first four bytes (sizeof_hdr) are neither 348 nor 540 "
        "in either byte order",
        headerPath);
  header.version = size == 348 ? 1 : 2;
  if (header.version == 2 && bytes.size() < kNifti2Bytes)
    throw InputError("the file ends inside its NIfTI-2 header (540 bytes)", headerPath);
  header.endian =
      (std::endian::native == std::endian::little) != swap ? Endian::kLittle : Endian::kBig;
  const HeaderBytes h(std::move(bytes), swap);
  header.gzip = compressed && !pair;
  if (compressed && pair)
    throw InputError("a compressed .hdr is not supported", headerPath, "decompress the pair first");

  // The magic: "n+1" / "n+2" in one file, "ni1" / "ni2" in a pair; NIfTI-2's is followed by
  // "\r\n\032\n", which a transfer as text would have changed.
  const std::string_view magic = h.text(header.version == 1 ? 344 : 4, 4);
  const char digit = header.version == 1 ? '1' : '2';
  const bool single = magic == std::string({'n', '+', digit, '\0'});
  const bool paired = magic == std::string({'n', 'i', digit, '\0'});
  if (!single && !paired) {
    if (header.version == 1)
      throw InputError("not a NIfTI-1 file: no \"n+1\" or \"ni1\" magic (an Analyze 7.5 header?)",
                       headerPath, "kinvis reads NIfTI; convert Analyze files with nibabel");
    throw InputError("not a NIfTI-2 file: no \"n+2\" or \"ni2\" magic", headerPath);
  }
  if (header.version == 2 && h.text(8, 4) != std::string_view("\r\n\032\n", 4))
    throw InputError(
        "the NIfTI-2 header's line-ending check bytes are damaged (was the file "
        "transferred as text?)",
        headerPath);
  if (single && pair)
    throw InputError("the header says its voxels are in the same file (\"n+" +
                         std::string(1, digit) + "\"), but it is a .hdr / .img pair",
                     headerPath);
  if (paired && !pair)
    throw InputError("the header says its voxels are in a separate .img file (\"ni" +
                         std::string(1, digit) + "\")",
                     headerPath, "open the pair's .hdr");

  // Dimensions: dim[0] of them, the first three space, the rest volumes.
  std::int64_t dim[8];
  for (int i = 0; i < 8; ++i)
    dim[i] = header.version == 1 ? h.at<std::int16_t>(40 + 2 * static_cast<std::size_t>(i))
                                 : h.at<std::int64_t>(16 + 8 * static_cast<std::size_t>(i));
  if (dim[0] < 1 || dim[0] > 7)
    throw InputError("dim[0] = " + std::to_string(dim[0]) +
                         ": the number of dimensions must be 1 "
                         "to 7",
                     headerPath);
  for (int i = 1; i <= 7; ++i) {
    if (i > dim[0]) dim[i] = 1;
    if (dim[i] < 1)
      throw InputError("dim[" + std::to_string(i) + "] = " + std::to_string(dim[i]) +
                           ": a dimension must be at least 1",
                       headerPath);
  }
  header.dims = {dim[1], dim[2], dim[3]};
  if (dim[5] > 1)
    throw InputError("dim[5] = " + std::to_string(dim[5]) + ": " + std::to_string(dim[5]) +
                         " values per voxel (a vector or multi-component volume); kinvis reads "
                         "scalar volumes",
                     headerPath, "save one component as its own volume");
  header.volumes = 1;
  for (int i = 4; i <= 7; ++i) {
    if (header.volumes > std::numeric_limits<std::int64_t>::max() / dim[i])
      throw InputError("dim[4..7] multiply past any size", headerPath);
    header.volumes *= dim[i];
  }

  const int datatype = header.version == 1 ? h.at<std::int16_t>(70) : h.at<std::int16_t>(12);
  header.type = niftiType(datatype, headerPath);

  double pixdim[8];
  for (int i = 0; i < 8; ++i)
    pixdim[i] = header.version == 1 ? h.at<float>(76 + 4 * static_cast<std::size_t>(i))
                                    : h.at<double>(104 + 8 * static_cast<std::size_t>(i));
  const double voxOffset =
      header.version == 1 ? h.at<float>(108) : static_cast<double>(h.at<std::int64_t>(168));
  const double minimum = single ? static_cast<double>(size + 4) : 0.0;  // the extension flag
  if (!(voxOffset >= minimum) || voxOffset != std::floor(voxOffset) || voxOffset > 1e18)
    throw InputError("vox_offset " + formatReal(voxOffset) +
                         (single ? " must be a whole number of bytes past the header (at least " +
                                       std::to_string(size + 4) + ")"
                                 : " must be a whole number of bytes"),
                     headerPath);
  header.dataOffset = static_cast<std::uint64_t>(voxOffset);

  const double slope = header.version == 1 ? h.at<float>(112) : h.at<double>(176);
  const double intercept = header.version == 1 ? h.at<float>(116) : h.at<double>(184);
  if (std::isfinite(slope) && slope != 0) {
    header.slope = slope;
    header.intercept = std::isfinite(intercept) ? intercept : 0;
  }

  const int qformCode = header.version == 1 ? h.at<std::int16_t>(252) : h.at<std::int32_t>(344);
  const int sformCode = header.version == 1 ? h.at<std::int16_t>(254) : h.at<std::int32_t>(348);
  const auto real = [&](std::size_t offset1, std::size_t offset2) {
    return header.version == 1 ? static_cast<double>(h.at<float>(offset1)) : h.at<double>(offset2);
  };
  if (sformCode > 0) {
    header.affine = NiftiHeader::Affine::kSform;
    for (int row = 0; row < 3; ++row) {
      const auto r = static_cast<std::size_t>(row);
      for (int column = 0; column < 3; ++column) {
        const auto c = static_cast<std::size_t>(column);
        header.columns[c][row] = real(280 + 16 * r + 4 * c, 400 + 32 * r + 8 * c);
      }
      header.offset[row] = real(280 + 16 * r + 12, 400 + 32 * r + 24);
    }
  } else if (qformCode > 0) {
    header.affine = NiftiHeader::Affine::kQform;
    // A zero or unknown voxel size taken as 1, as nifti1_io takes it.
    Vec3d voxel;
    for (int a = 0; a < 3; ++a) {
      const double step = std::abs(pixdim[a + 1]);
      voxel[a] = std::isfinite(step) && step > 0 ? step : 1.0;
    }
    header.columns = qformColumns(real(256, 352), real(260, 360), real(264, 368), pixdim[0], voxel);
    header.offset = {real(268, 376), real(272, 384), real(276, 392)};
  } else {
    for (int a = 0; a < 3; ++a) {
      // Method 1 of nifti1.h: the voxel sizes alone (a zero or unknown one taken as 1), with
      // x as stored (nibabel's fallback flips x and centres the origin, as Analyze did).
      const double s = std::abs(pixdim[a + 1]);
      header.columns[static_cast<std::size_t>(a)][a] = std::isfinite(s) && s > 0 ? s : 1.0;
    }
  }
  return header;
}

std::unique_ptr<VolumeSource> openNiftiVolume(const std::string& path,
                                              std::optional<std::int64_t> volumeIndex,
                                              const std::string& spoolDir) {
  const NiftiHeader header = readNiftiHeader(path);
  const std::int64_t index = volumeIndex.value_or(0);
  if (index < 0 || index >= header.volumes)
    throw UsageError(path + " has " + std::to_string(header.volumes) + " volume" +
                     (header.volumes == 1 ? "" : "s") + "; there is no volume " +
                     std::to_string(index));

  RawLayout layout;
  layout.info.dims = header.dims;
  layout.info.type = header.type;
  layout.info.description = path;
  const std::uint64_t voxels = validateVolumeInfo(layout.info, path);
  const std::uint64_t volumeBytes = voxels * scalarTypeSize(header.type);
  if (static_cast<std::uint64_t>(index) >
      (std::numeric_limits<std::uint64_t>::max() / 2 - header.dataOffset) / volumeBytes)
    throw InputError("the volumes' size overflows", path);
  layout.dataPath = header.dataPath;
  layout.offset = header.dataOffset + static_cast<std::uint64_t>(index) * volumeBytes;
  layout.endian = header.endian;
  layout.gzip = header.gzip;
  // A file of one volume ends with it; after a series' chosen volume come the others.
  layout.exactSize = header.volumes == 1 && !header.gzip;
  std::unique_ptr<VolumeSource> file = openRawVolume(layout, spoolDir);

  const NearestFrame frame = nearestAxisFrame(header.columns, header.offset, header.dims, path);
  VolumeInfo info;
  info.dims = frame.dims;
  info.spacing = frame.spacing;
  info.origin = frame.origin;
  info.description = path;
  const bool mapped = header.slope != 1 || header.intercept != 0;
  info.type = mapped ? ScalarType::kF32 : header.type;
  if (header.affine == NiftiHeader::Affine::kNone) {
    info.notes.push_back(
        "the file has no orientation (qform_code and sform_code are 0): its voxel "
        "axes are taken as the world's, pixdim as the spacing");
  } else {
    info.upAxis = "+z";
    if (frame.obliqueDegrees > 0.5) {
      char degrees[32];
      std::snprintf(degrees, sizeof degrees, "%.1f", frame.obliqueDegrees);
      info.notes.push_back(
          std::string("the ") + (header.affine == NiftiHeader::Affine::kSform ? "sform" : "qform") +
          " is oblique (up to " + degrees + "° from the scanner's axes, " + axisCodes(frame.frame) +
          " nearest): the volume is shown in the nearest axis-aligned frame");
    }
  }
  if (header.volumes > 1)
    info.notes.push_back("a series of " + std::to_string(header.volumes) + " volumes: volume " +
                         std::to_string(index) + " is read ({volume_index} chooses another)");
  return orientVolume(std::move(file), frame.frame, header.slope, header.intercept,
                      std::move(info));
}

}  // namespace kinvis
