// Scalar volumes on disk, seen as random-access sources of float voxels.
//
// Every input format (raw, NRRD, MetaImage, INR, OpenVDB, HDF5) ends up as a VolumeSource, so
// preprocessing reads any of them the same way: one box of voxels at a time, never the whole
// volume. Formats whose bytes cannot be read at random (gzip, standard input) are first spooled
// to a temporary raw file.
#pragma once

#include <algorithm>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "base/vec.h"

namespace kinvis {

enum class ScalarType { kU8, kI8, kU16, kI16, kU32, kI32, kF32, kF64 };
enum class Endian { kLittle, kBig };

std::size_t scalarTypeSize(ScalarType type);
// "u8", "i8", "u16", "i16", "u32", "i32", "f32", "f64".
std::string_view scalarTypeName(ScalarType type);
std::optional<ScalarType> parseScalarType(std::string_view name);
bool isFloatType(ScalarType type);

// Geometry and type of a volume. World position of voxel i is origin + spacing * i (per axis).
struct VolumeInfo {
  Index3 dims;
  ScalarType type = ScalarType::kF32;
  Vec3d spacing{1.0, 1.0, 1.0};
  Vec3d origin{0.0, 0.0, 0.0};
  std::string description;  // the file (and dataset or grid) it came from
  // Which index axis points to the patient's head (superior), "+z", "-y", ..., when the file
  // says (NRRD's anatomical "space" with its directions, MetaImage's AnatomicalOrientation);
  // empty when it does not. A render's camera stands on it (camera.up auto).
  std::string upAxis;
  // What a user should know about how the file was read (an oblique orientation dropped, one
  // volume of a series chosen), a line each; the command that opened it prints them.
  std::vector<std::string> notes;
};

// Checks dims, spacing and the byte size for overflow and absurd values; throws InputError
// naming `where`. Returns the number of voxels.
std::uint64_t validateVolumeInfo(const VolumeInfo& info, const std::string& where);
// Checks a grid's geometry (issue 13): spacing finite and at least kMinSpacing, origin finite,
// and the whole box within kMaxCoordinate of zero, so float world coordinates hold it.
inline constexpr double kMinSpacing = 1e-20, kMaxCoordinate = 1e20;
void validateGeometry(Index3 dims, Vec3d spacing, Vec3d origin, const std::string& where);

// The invariant of VolumeSource::read: the box [begin, begin + count) lies inside `dims`.
void checkBoxInside(Index3 begin, Index3 count, Index3 dims);
// The rows of the box [begin, begin + count) of a volume stored x fastest (a raw file), in
// groups that one read or write can move: a run is `rows` consecutive rows of the box whose
// starts lie `pitch` voxels apart in the file. A box as wide as the volume has no gaps between
// its rows, and its runs span up to `gapFree` bytes of the file (whole planes once a plane
// fits); a narrower box's runs also cover the gaps between its rows, up to `gapped` bytes (0:
// one row a run). Either way a run holds at least one row. On virtual machines a system call
// costs about a microsecond and copying a kilobyte from the page cache far less, so reading a
// tile's rows with their gaps, a few calls in all, is many times faster than a call a row.
struct BoxRunLimits {
  std::uint64_t gapFree = 0, gapped = 0;  // bytes
};
struct BoxRun {
  std::int64_t fileVoxel = 0;  // the first row's first voxel, counted in the file
  std::int64_t boxVoxel = 0;   // and in the box
  std::int64_t rows = 0;
  std::int64_t rowVoxels = 0;  // count.x
  std::int64_t pitch = 0;      // the volume's width
  bool gapFree() const { return rowVoxels == pitch || rows == 1; }
  // The voxels of the file from the run's first voxel to its last.
  std::int64_t spanVoxels() const { return (rows - 1) * pitch + rowVoxels; }
};
template <typename Visit>
void forEachBoxRun(Index3 dims, Index3 begin, Index3 count, std::size_t voxelBytes,
                   BoxRunLimits limits, Visit&& visit) {
  if (count.x <= 0 || count.y <= 0 || count.z <= 0) return;
  const bool fullWidth = count.x == dims.x;
  const std::uint64_t limit = (fullWidth ? limits.gapFree : limits.gapped) / voxelBytes;
  const auto width = static_cast<std::uint64_t>(dims.x);
  std::int64_t rowsPerRun = 1, planesPerRun = 1;
  if (limit >= static_cast<std::uint64_t>(count.x))
    rowsPerRun = static_cast<std::int64_t>(
        std::min<std::uint64_t>(static_cast<std::uint64_t>(count.y),
                                (limit - static_cast<std::uint64_t>(count.x)) / width + 1));
  if (fullWidth && count.y == dims.y && rowsPerRun == count.y)
    planesPerRun = static_cast<std::int64_t>(
        std::clamp<std::uint64_t>(limit / (width * static_cast<std::uint64_t>(dims.y)), 1,
                                  static_cast<std::uint64_t>(count.z)));
  BoxRun run;
  run.rowVoxels = count.x;
  run.pitch = dims.x;
  for (std::int64_t z = 0; z < count.z; z += planesPerRun)
    for (std::int64_t y = 0; y < count.y; y += rowsPerRun) {
      run.fileVoxel = ((begin.z + z) * dims.y + begin.y + y) * dims.x + begin.x;
      run.boxVoxel = (z * count.y + y) * count.x;
      run.rows = planesPerRun > 1 ? std::min(planesPerRun, count.z - z) * count.y
                                  : std::min(rowsPerRun, count.y - y);
      visit(static_cast<const BoxRun&>(run));
    }
}

// Throws the InputError every reader gives for a NaN or infinite voxel.
[[noreturn]] void throwNonFiniteVoxel(float value, Index3 voxel, const std::string& where);
// Calls throwNonFiniteVoxel for the first non-finite value of a box read at `begin`.
void checkFiniteBox(const float* values, Index3 begin, Index3 count, const std::string& where);

class VolumeSource {
 public:
  virtual ~VolumeSource() = default;
  virtual const VolumeInfo& info() const = 0;
  // Reads the box [begin, begin + count) into `out` (x fastest, then y, then z) as float.
  // The box must lie inside the volume. Throws InputError on I/O failure or NaN/Inf voxels.
  virtual void read(Index3 begin, Index3 count, float* out) = 0;
  // True when read() may be called from several threads at once.
  virtual bool threadSafe() const { return false; }
};

// How the voxels of a raw-layout volume sit in a file.
struct RawLayout {
  VolumeInfo info;
  std::string dataPath;  // file holding the voxels; "-" means standard input
  std::uint64_t offset = 0;
  Endian endian = Endian::kLittle;
  // Compressed voxels: a gzip stream (.gz files, NRRD "encoding: gzip") or a bare zlib stream
  // (MetaImage "CompressedData = True"). Then `offset` counts bytes of the decompressed stream,
  // and the compressed stream starts at byte `compressedOffset` of the file (after an attached
  // NRRD or MetaImage header; 0 for a whole gzip file).
  bool gzip = false;
  bool zlib = false;
  std::uint64_t compressedOffset = 0;
  // Require the file to end exactly where the voxels end (true for raw files, so a wrong
  // --dims or --header-bytes is caught).
  bool exactSize = false;
  // What to check when the size is wrong (e.g. the raw options); empty means the header.
  std::string sizeHint;
};

// What a raw-layout volume's reads hold per thread, at most (or one row of the file, if longer):
// memory models count it.
inline constexpr std::uint64_t kRawReadBufferBytes = std::uint64_t(1) << 20;

// Opens a raw-layout volume. Gzip data and standard input are spooled into `spoolDir`
// (a temporary file, removed when the source is destroyed).
std::unique_ptr<VolumeSource> openRawVolume(const RawLayout& layout, const std::string& spoolDir);

// A volume whose voxels (x fastest, `info.type` in the host's byte order) a decoder produces
// in order, `readSome(data, bytes)` filling up to `bytes` and returning how many (0 at the
// end): they are spooled into `spoolDir` first, then read at random like a raw file. Too few
// or too many bytes are an InputError naming `info.description`.
using VoxelStream = std::function<long(unsigned char* data, std::size_t bytes)>;
std::unique_ptr<VolumeSource> spoolVolume(const VolumeInfo& info, const VoxelStream& readSome,
                                          const std::string& spoolDir);

// A volume held in memory (tests, small coarse levels).
class MemoryVolume final : public VolumeSource {
 public:
  MemoryVolume(VolumeInfo info, std::vector<float> voxels);
  const VolumeInfo& info() const override { return info_; }
  void read(Index3 begin, Index3 count, float* out) override;
  bool threadSafe() const override { return true; }
  const std::vector<float>& voxels() const { return voxels_; }

 private:
  VolumeInfo info_;
  std::vector<float> voxels_;
};

}  // namespace kinvis
