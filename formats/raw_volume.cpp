#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <vector>

#include "base/atomic_file.h"
#include "base/check.h"
#include "base/error.h"
#include "base/progress.h"
#include "formats/volume.h"

namespace kinvis {

namespace {
constexpr std::array<std::string_view, 8> kTypeNames = {"u8",  "i8",  "u16", "i16",
                                                        "u32", "i32", "f32", "f64"};
constexpr std::array<std::size_t, 8> kTypeSizes = {1, 1, 2, 2, 4, 4, 4, 8};
}  // namespace

std::size_t scalarTypeSize(ScalarType type) {
  return kTypeSizes[static_cast<int>(type)];
}
std::string_view scalarTypeName(ScalarType type) {
  return kTypeNames[static_cast<int>(type)];
}
bool isFloatType(ScalarType type) {
  return type == ScalarType::kF32 || type == ScalarType::kF64;
}

std::optional<ScalarType> parseScalarType(std::string_view name) {
  for (std::size_t i = 0; i < kTypeNames.size(); ++i)
    if (kTypeNames[i] == name) return static_cast<ScalarType>(i);
  return std::nullopt;
}

void validateGeometry(Index3 dims, Vec3d spacing, Vec3d origin, const std::string& where) {
  for (int axis = 0; axis < 3; ++axis) {
    const double h = spacing[axis];
    if (!std::isfinite(h) || h <= 0.0)
      throw InputError(std::string("spacing along ") + "xyz"[axis] + " must be positive and finite",
                       where);
    if (!std::isfinite(origin[axis])) throw InputError("origin must be finite", where);
    // The runtime places particles in float world coordinates: the whole box, and a voxel's
    // size within it, must be representable with room to spare.
    const double far = std::abs(origin[axis]) + h * static_cast<double>(dims[axis]);
    if (h < kMinSpacing || far > kMaxCoordinate) {
      char text[200];
      std::snprintf(text, sizeof text,
                    "the geometry along %c (spacing %g, origin %g) is outside what kinvis can "
                    "place: spacing at least 1e-20 and the volume within 1e20 of zero",
                    "xyz"[axis], h, origin[axis]);
      throw InputError(text, where,
                       "give the volume's real spacing and origin (--spacing, --origin)");
    }
  }
}

std::uint64_t validateVolumeInfo(const VolumeInfo& info, const std::string& where) {
  // 2^40 voxels a side is far beyond any real scan but keeps every product below 2^63.
  constexpr std::int64_t kMaxDim = std::int64_t(1) << 40;
  std::uint64_t voxels = 1;
  for (int axis = 0; axis < 3; ++axis) {
    const std::int64_t n = info.dims[axis];
    if (n < 1 || n > kMaxDim)
      throw InputError("dimension " + std::to_string(n) + " along axis " + "xyz"[axis] +
                           " is out of range [1, 2^40]",
                       where);
    if (__builtin_mul_overflow(voxels, static_cast<std::uint64_t>(n), &voxels))
      throw InputError("the product of the dimensions overflows 64 bits", where);
  }
  validateGeometry(info.dims, info.spacing, info.origin, where);
  std::uint64_t bytes = 0;
  if (__builtin_mul_overflow(voxels, scalarTypeSize(info.type), &bytes) ||
      bytes > (std::uint64_t(1) << 62))
    throw InputError("the volume's byte size overflows 64 bits", where);
  return voxels;
}

void checkBoxInside(Index3 begin, Index3 count, Index3 dims) {
  for (int axis = 0; axis < 3; ++axis) {
    KINVIS_CHECK(begin[axis] >= 0 && count[axis] >= 0);
    KINVIS_CHECK_LE(begin[axis] + count[axis], dims[axis]);
  }
}

void throwNonFiniteVoxel(float value, Index3 voxel, const std::string& where) {
  throw InputError(std::string(std::isnan(value) ? "NaN" : "infinite") + " voxel at (" +
                       std::to_string(voxel.x) + ", " + std::to_string(voxel.y) + ", " +
                       std::to_string(voxel.z) + ")",
                   where, "kinvis needs finite values; replace or mask them before preprocessing");
}

void checkFiniteBox(const float* values, Index3 begin, Index3 count, const std::string& where) {
  const std::int64_t voxels = count.volume();
  for (std::int64_t i = 0; i < voxels; ++i)
    if (!std::isfinite(values[i]))
      throwNonFiniteVoxel(
          values[i],
          {begin.x + i % count.x, begin.y + i / count.x % count.y, begin.z + i / count.x / count.y},
          where);
}

namespace {

template <typename T>
void convertVoxels(const unsigned char* src, std::size_t count, bool swap, float* out) {
  for (std::size_t i = 0; i < count; ++i) {
    T value;
    std::memcpy(&value, src + i * sizeof(T), sizeof(T));
    if (swap) {
      if constexpr (sizeof(T) == 2) {
        auto bits = std::bit_cast<std::uint16_t>(value);
        value = std::bit_cast<T>(static_cast<std::uint16_t>(__builtin_bswap16(bits)));
      } else if constexpr (sizeof(T) == 4) {
        value = std::bit_cast<T>(__builtin_bswap32(std::bit_cast<std::uint32_t>(value)));
      } else if constexpr (sizeof(T) == 8) {
        value = std::bit_cast<T>(__builtin_bswap64(std::bit_cast<std::uint64_t>(value)));
      }
    }
    out[i] = static_cast<float>(value);
  }
}

// Converts `count` voxels of `type` to float; returns the index of the first non-finite
// result, or count when all are finite.
std::size_t convert(ScalarType type, const unsigned char* src, std::size_t count, bool swap,
                    float* out) {
  switch (type) {
    case ScalarType::kU8:
      convertVoxels<std::uint8_t>(src, count, false, out);
      return count;
    case ScalarType::kI8:
      convertVoxels<std::int8_t>(src, count, false, out);
      return count;
    case ScalarType::kU16:
      convertVoxels<std::uint16_t>(src, count, swap, out);
      return count;
    case ScalarType::kI16:
      convertVoxels<std::int16_t>(src, count, swap, out);
      return count;
    case ScalarType::kU32:
      convertVoxels<std::uint32_t>(src, count, swap, out);
      return count;
    case ScalarType::kI32:
      convertVoxels<std::int32_t>(src, count, swap, out);
      return count;
    case ScalarType::kF32:
      convertVoxels<float>(src, count, swap, out);
      break;
    case ScalarType::kF64:
      convertVoxels<double>(src, count, swap, out);
      break;
  }
  for (std::size_t i = 0; i < count; ++i)
    if (!std::isfinite(out[i])) return i;
  return count;
}

constexpr bool kHostLittle = std::endian::native == std::endian::little;

class RawFileVolume final : public VolumeSource {
 public:
  // Rows read at once: up to 1 MiB without gaps, 256 KiB with them (a tile narrower than the
  // volume: its rows' gaps are read too, a few percent of a call's cost, instead of a system
  // call a row). Each reading thread keeps a buffer that large (or one row, if longer).
  static constexpr BoxRunLimits kRunLimits{kRawReadBufferBytes, std::uint64_t(256) << 10};

  // Takes ownership of `fd`.
  RawFileVolume(RawLayout layout, int fd, std::string where)
      : layout_(std::move(layout)), fd_(fd), where_(std::move(where)) {
    swap_ = (layout_.endian == Endian::kLittle) != kHostLittle;
  }
  ~RawFileVolume() override { ::close(fd_); }
  const VolumeInfo& info() const override { return layout_.info; }
  bool threadSafe() const override { return true; }

  void read(Index3 begin, Index3 count, float* out) override {
    const Index3 dims = layout_.info.dims;
    checkBoxInside(begin, count, dims);
    const std::size_t typeSize = scalarTypeSize(layout_.info.type);
    thread_local std::vector<unsigned char> buffer;
    forEachBoxRun(dims, begin, count, typeSize, kRunLimits, [&](const BoxRun& run) {
      buffer.resize(static_cast<std::size_t>(run.spanVoxels()) * typeSize);
      readExactly(buffer.data(), buffer.size(),
                  layout_.offset + static_cast<std::uint64_t>(run.fileVoxel) * typeSize);
      // A run without gaps converts at once; one with gaps, row by row, skipping them.
      const bool whole = run.gapFree();
      const std::int64_t pieces = whole ? 1 : run.rows;
      const std::int64_t voxels = whole ? run.rows * run.rowVoxels : run.rowVoxels;
      for (std::int64_t piece = 0; piece < pieces; ++piece) {
        const std::int64_t fileVoxel = run.fileVoxel + piece * run.pitch;
        float* target = out + run.boxVoxel + piece * run.rowVoxels;
        const std::size_t bad =
            convert(layout_.info.type,
                    buffer.data() + static_cast<std::size_t>(piece * run.pitch) * typeSize,
                    static_cast<std::size_t>(voxels), swap_, target);
        if (bad != static_cast<std::size_t>(voxels)) {
          const std::uint64_t at = static_cast<std::uint64_t>(fileVoxel) + bad;
          const auto nx = static_cast<std::uint64_t>(dims.x),
                     ny = static_cast<std::uint64_t>(dims.y);
          throwNonFiniteVoxel(
              target[bad],
              {static_cast<std::int64_t>(at % nx), static_cast<std::int64_t>(at / nx % ny),
               static_cast<std::int64_t>(at / nx / ny)},
              where_);
        }
      }
    });
  }

 private:
  void readExactly(unsigned char* data, std::size_t bytes, std::uint64_t offset) const {
    while (bytes > 0) {
      const ssize_t got = ::pread(fd_, data, bytes, static_cast<off_t>(offset));
      if (got < 0) {
        if (errno == EINTR) continue;
        throw InputError(
            "read failed at byte " + std::to_string(offset) + ": " + systemErrorText(errno),
            where_);
      }
      if (got == 0) throw InputError("file is truncated at byte " + std::to_string(offset), where_);
      data += got;
      bytes -= static_cast<std::size_t>(got);
      offset += static_cast<std::uint64_t>(got);
    }
  }

  RawLayout layout_;
  int fd_;
  std::string where_;
  bool swap_ = false;
};

// A temporary file that disappears with its descriptor: it is unlinked as soon as it is made,
// so nothing is left behind even when the process is killed.
int makeSpoolFile(const std::string& spoolDir) {
  std::string pattern = (spoolDir.empty() ? std::string(".") : spoolDir) + "/.kinvis-spool-XXXXXX";
  std::vector<char> name(pattern.begin(), pattern.end());
  name.push_back('\0');
  const int fd = ::mkstemp(name.data());
  if (fd < 0)
    throw OutputError("cannot create a spool file: " + systemErrorText(errno), spoolDir,
                      "pass a writable {temp_dir}");
  ::unlink(name.data());
  return fd;
}

// A spool that cannot be written is a shortage of scratch space, not a bad output.
void writeSpool(int fd, const unsigned char* data, std::size_t bytes, const std::string& where) {
  try {
    writeAll(fd, data, bytes, where);
  } catch (const OutputError& error) {
    throw ResourceError("spool file: " + error.problem(), where, error.hint());
  }
}

// Copies exactly `bytes` bytes from a stream (stdin or gzip) into a spool file.
template <typename ReadFn>
int spool(ReadFn&& readSome, std::uint64_t bytes, bool exactSize, const std::string& where,
          const std::string& spoolDir, const std::string& hint) {
  // A gzip stream a few kilobytes long can declare terabytes: say what the spool would need
  // before writing any of it, instead of filling the disk first.
  const std::string folder = spoolDir.empty() ? std::string(".") : spoolDir;
  std::error_code spaceError;
  const std::filesystem::space_info space = std::filesystem::space(folder, spaceError);
  if (!spaceError && space.available < bytes)
    throw ResourceError("its voxels (" + formatBytes(static_cast<double>(bytes)) +
                            ") must be spooled to " + folder + ", which has only " +
                            formatBytes(static_cast<double>(space.available)) + " free",
                        where,
                        "free space there or pass another {temp_dir}; if the volume should be "
                        "smaller, its header's sizes are wrong");
  const int fd = makeSpoolFile(spoolDir);
  std::vector<unsigned char> block(std::size_t(4) << 20);
  std::uint64_t copied = 0;
  try {
    while (copied < bytes) {
      const std::size_t want =
          static_cast<std::size_t>(std::min<std::uint64_t>(block.size(), bytes - copied));
      const long got = readSome(block.data(), want);
      if (got <= 0)
        throw InputError("data is truncated: got " + std::to_string(copied) + " of " +
                             std::to_string(bytes) + " bytes",
                         where, hint);
      writeSpool(fd, block.data(), static_cast<std::size_t>(got), where);
      copied += static_cast<std::uint64_t>(got);
    }
    if (exactSize && readSome(block.data(), 1) > 0)
      throw InputError("there is more data than the dimensions describe (" + std::to_string(bytes) +
                           " bytes expected)",
                       where, hint);
  } catch (...) {
    ::close(fd);
    throw;
  }
  return fd;
}

// Opens the file holding a compressed stream, positioned at the byte where the stream begins.
int openCompressedStream(const RawLayout& layout, const std::string& where) {
  const int fd = ::open(layout.dataPath.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw InputError("cannot open: " + systemErrorText(errno), where);
  if (::lseek(fd, static_cast<off_t>(layout.compressedOffset), SEEK_SET) < 0) {
    const int error = errno;
    ::close(fd);
    throw InputError("cannot seek to the compressed data: " + systemErrorText(error), where);
  }
  return fd;
}

// Decompresses a zlib stream (MetaImage's CompressedData) read from a file descriptor, which it
// owns. gzread cannot do this: it reads only gzip and uncompressed files. The automatic header
// detection (MAX_WBITS + 32) also accepts gzip, which some writers produce instead.
class InflateStream {
 public:
  InflateStream(int fd, std::string where) : fd_(fd), where_(std::move(where)) {
    if (inflateInit2(&stream_, MAX_WBITS + 32) != Z_OK) {
      ::close(fd_);
      throw ResourceError("cannot start zlib decompression", where_);
    }
  }
  ~InflateStream() {
    inflateEnd(&stream_);
    ::close(fd_);
  }
  InflateStream(const InflateStream&) = delete;
  InflateStream& operator=(const InflateStream&) = delete;

  // Returns the number of bytes decompressed into `data` (at most n); 0 at the stream's end.
  long readSome(unsigned char* data, std::size_t n) {
    stream_.next_out = data;
    stream_.avail_out = static_cast<uInt>(std::min<std::size_t>(n, std::size_t(1) << 30));
    const uInt wanted = stream_.avail_out;
    while (stream_.avail_out > 0 && !finished_) {
      if (stream_.avail_in == 0) {
        const ssize_t got = ::read(fd_, input_.data(), input_.size());
        if (got < 0) {
          if (errno == EINTR) continue;
          throw InputError("read failed: " + systemErrorText(errno), where_);
        }
        if (got == 0) break;  // the file ends inside the stream; spool() reports the truncation
        stream_.next_in = input_.data();
        stream_.avail_in = static_cast<uInt>(got);
      }
      const int status = inflate(&stream_, Z_NO_FLUSH);
      if (status == Z_STREAM_END) {
        finished_ = true;
      } else if (status != Z_OK && status != Z_BUF_ERROR) {
        throw InputError(
            std::string("corrupt zlib data: ") + (stream_.msg ? stream_.msg : "inflate failed"),
            where_);
      }
    }
    return static_cast<long>(wanted - stream_.avail_out);
  }

  // Discards the first `bytes` decompressed bytes.
  void skip(std::uint64_t bytes) {
    std::vector<unsigned char> discard(64 << 10);
    while (bytes > 0) {
      const auto want = static_cast<std::size_t>(std::min<std::uint64_t>(bytes, discard.size()));
      const long got = readSome(discard.data(), want);
      if (got <= 0) throw InputError("compressed data ends inside the header", where_);
      bytes -= static_cast<std::uint64_t>(got);
    }
  }

 private:
  int fd_;
  std::string where_;
  z_stream stream_ = {};
  std::array<unsigned char, 256 << 10> input_;
  bool finished_ = false;
};

}  // namespace

std::unique_ptr<VolumeSource> openRawVolume(const RawLayout& layout, const std::string& spoolDir) {
  // Standard input, pipes and FIFOs (e.g. `<(zcat v.raw.gz)`) cannot be read at random: they
  // are spooled like standard input.
  struct stat inputStatus = {};
  const bool fromStdin =
      layout.dataPath == "-" || (::stat(layout.dataPath.c_str(), &inputStatus) == 0 &&
                                 !S_ISREG(inputStatus.st_mode) && !S_ISDIR(inputStatus.st_mode));
  const std::string where = layout.dataPath == "-" ? std::string("<stdin>") : layout.dataPath;
  const std::uint64_t voxels = validateVolumeInfo(layout.info, where);
  const std::uint64_t bytes = voxels * scalarTypeSize(layout.info.type);
  const std::string sizeHint =
      layout.sizeHint.empty() ? std::string("the file or its header is damaged") : layout.sizeHint;

  RawLayout spooled = layout;
  if (fromStdin && !layout.gzip && !layout.zlib) {
    const int inputFd = layout.dataPath == "-"
                            ? STDIN_FILENO
                            : ::open(layout.dataPath.c_str(), O_RDONLY | O_CLOEXEC);
    if (inputFd < 0) throw InputError("cannot open: " + systemErrorText(errno), where);
    struct CloseInput {
      int fd;
      ~CloseInput() {
        if (fd != STDIN_FILENO) ::close(fd);
      }
    } closeInput{inputFd};
    auto skip = layout.offset;
    std::vector<unsigned char> header(4096);
    while (skip > 0) {
      const auto want = static_cast<std::size_t>(std::min<std::uint64_t>(skip, header.size()));
      const ssize_t got = ::read(inputFd, header.data(), want);
      if (got <= 0) throw InputError("the input ended inside the header", where);
      skip -= static_cast<std::uint64_t>(got);
    }
    const int fd = spool(
        [inputFd](unsigned char* data, std::size_t n) -> long {
          for (;;) {
            const ssize_t got = ::read(inputFd, data, n);
            if (got < 0 && errno == EINTR) continue;
            return got;
          }
        },
        bytes, layout.exactSize, where, spoolDir, sizeHint);
    spooled.offset = 0;
    return std::make_unique<RawFileVolume>(spooled, fd, where);
  }

  KINVIS_CHECK(!(layout.gzip && layout.zlib));
  if (layout.zlib) {
    auto stream = std::make_unique<InflateStream>(openCompressedStream(layout, where), where);
    stream->skip(layout.offset);
    const int fd =
        spool([&](unsigned char* data, std::size_t n) { return stream->readSome(data, n); }, bytes,
              layout.exactSize, where, spoolDir, sizeHint);
    spooled.offset = 0;
    spooled.zlib = false;
    spooled.compressedOffset = 0;
    return std::make_unique<RawFileVolume>(spooled, fd, where);
  }

  if (layout.gzip) {
    const int compressedFd = openCompressedStream(layout, where);
    gzFile file = gzdopen(compressedFd, "rb");
    if (!file) {
      ::close(compressedFd);
      throw ResourceError("cannot start gzip decompression", where);
    }
    int fd = -1;
    try {
      if (layout.offset > 0 && gzseek(file, static_cast<z_off_t>(layout.offset), SEEK_SET) < 0)
        throw InputError("gzip data ends inside the header", where);
      fd = spool(
          [&](unsigned char* data, std::size_t n) -> long {
            const int got = gzread(file, data, static_cast<unsigned>(n));
            if (got < 0) {
              int code = 0;
              throw InputError(std::string("corrupt gzip data: ") + gzerror(file, &code), where);
            }
            return got;
          },
          bytes, layout.exactSize, where, spoolDir, sizeHint);
    } catch (...) {
      gzclose(file);
      throw;
    }
    gzclose(file);
    spooled.offset = 0;
    spooled.gzip = false;
    spooled.compressedOffset = 0;
    return std::make_unique<RawFileVolume>(spooled, fd, where);
  }

  const int fd = ::open(layout.dataPath.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw InputError("cannot open: " + systemErrorText(errno), where);
  struct stat status = {};
  if (::fstat(fd, &status) != 0 || !S_ISREG(status.st_mode)) {
    ::close(fd);
    throw InputError("not a regular file", where);
  }
  const auto fileBytes = static_cast<std::uint64_t>(status.st_size);
  const std::uint64_t needed = layout.offset + bytes;
  if (fileBytes < needed) {
    ::close(fd);
    throw InputError("file is truncated: it has " + std::to_string(fileBytes) +
                         " bytes but the header and dimensions need " + std::to_string(needed),
                     where, sizeHint);
  }
  if (layout.exactSize && fileBytes != needed) {
    ::close(fd);
    throw InputError("file size " + std::to_string(fileBytes) +
                         " bytes does not match the dimensions (" + std::to_string(needed) +
                         " bytes expected)",
                     where, sizeHint);
  }
  return std::make_unique<RawFileVolume>(layout, fd, where);
}

std::unique_ptr<VolumeSource> spoolVolume(const VolumeInfo& info, const VoxelStream& readSome,
                                          const std::string& spoolDir) {
  const std::string& where = info.description;
  const std::uint64_t voxels = validateVolumeInfo(info, where);
  RawLayout layout;
  layout.info = info;
  layout.dataPath = where;
  layout.endian = kHostLittle ? Endian::kLittle : Endian::kBig;
  layout.exactSize = true;
  const int fd = spool(readSome, voxels * scalarTypeSize(info.type), true, where, spoolDir,
                       "the file is damaged");
  return std::make_unique<RawFileVolume>(layout, fd, where);
}

MemoryVolume::MemoryVolume(VolumeInfo info, std::vector<float> voxels)
    : info_(std::move(info)), voxels_(std::move(voxels)) {
  KINVIS_CHECK_EQ(static_cast<std::int64_t>(voxels_.size()), info_.dims.volume());
}

void MemoryVolume::read(Index3 begin, Index3 count, float* out) {
  checkBoxInside(begin, count, info_.dims);
  for (std::int64_t z = 0; z < count.z; ++z)
    for (std::int64_t y = 0; y < count.y; ++y) {
      const float* row =
          voxels_.data() + ((begin.z + z) * info_.dims.y + (begin.y + y)) * info_.dims.x + begin.x;
      std::memcpy(out, row, static_cast<std::size_t>(count.x) * sizeof(float));
      out += count.x;
    }
}

}  // namespace kinvis
