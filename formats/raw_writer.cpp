#include "formats/raw_writer.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <optional>
#include <vector>

#include <tbb/parallel_for.h>

#include "base/atomic_file.h"
#include "base/error.h"
#include "base/interrupt.h"

namespace kinvis {
namespace {

template <typename T>
void storeAs(const float* values, std::size_t count, unsigned char* out) {
  for (std::size_t i = 0; i < count; ++i) {
    T stored;
    if constexpr (std::is_floating_point_v<T>) {
      stored = static_cast<T>(values[i]);
    } else {
      const double clamped =
          std::clamp<double>(std::nearbyint(values[i]), double(std::numeric_limits<T>::lowest()),
                             double(std::numeric_limits<T>::max()));
      stored = static_cast<T>(clamped);
    }
    std::memcpy(out + i * sizeof(T), &stored, sizeof(T));
  }
}

void convert(ScalarType type, const float* values, std::size_t count, unsigned char* out) {
  switch (type) {
    case ScalarType::kU8:
      storeAs<std::uint8_t>(values, count, out);
      break;
    case ScalarType::kI8:
      storeAs<std::int8_t>(values, count, out);
      break;
    case ScalarType::kU16:
      storeAs<std::uint16_t>(values, count, out);
      break;
    case ScalarType::kI16:
      storeAs<std::int16_t>(values, count, out);
      break;
    case ScalarType::kU32:
      storeAs<std::uint32_t>(values, count, out);
      break;
    case ScalarType::kI32:
      storeAs<std::int32_t>(values, count, out);
      break;
    case ScalarType::kF32:
      storeAs<float>(values, count, out);
      break;
    case ScalarType::kF64:
      storeAs<double>(values, count, out);
      break;
  }
}

}  // namespace

void writeRawVolume(VolumeSource& source, const std::string& path, bool force,
                    std::uint64_t bufferBytes, Progress& progress) {
  const VolumeInfo& info = source.info();
  validateVolumeInfo(info, info.description);
  const bool toStdout = path == "-";
  std::optional<AtomicFile> file;
  if (!toStdout) {
    if (std::filesystem::exists(path) && !force)
      throw OutputError("the file already exists", path, "pass {force} to replace it");
    file.emplace(path);
  }
  const std::size_t typeSize = scalarTypeSize(info.type);
  const std::int64_t rowVoxels = info.dims.x;
  // One slab of whole rows, computed in parallel by rows, then written in order.
  const std::uint64_t perRow = static_cast<std::uint64_t>(rowVoxels) * (4 + typeSize);
  const std::int64_t rowsPerSlab = std::max<std::int64_t>(
      1, std::min<std::int64_t>(
             static_cast<std::int64_t>(bufferBytes / std::max<std::uint64_t>(perRow, 1)),
             info.dims.y * info.dims.z));
  const std::int64_t totalRows = info.dims.y * info.dims.z;
  std::vector<float> values(static_cast<std::size_t>(rowsPerSlab * rowVoxels));
  std::vector<unsigned char> bytes(values.size() * typeSize);
  progress.beginStage("generate", static_cast<std::uint64_t>(info.dims.volume()));
  // An error or a cancel unwinds through `file`, which removes the temporary.
  for (std::int64_t firstRow = 0; firstRow < totalRows; firstRow += rowsPerSlab) {
    progress.throwIfCancelled(path);
    const std::int64_t rows = std::min(rowsPerSlab, totalRows - firstRow);
    auto fill = [&](std::int64_t r) {
      const std::int64_t row = firstRow + r;
      float* out = values.data() + r * rowVoxels;
      source.read({0, row % info.dims.y, row / info.dims.y}, {rowVoxels, 1, 1}, out);
      convert(info.type, out, static_cast<std::size_t>(rowVoxels),
              bytes.data() + static_cast<std::size_t>(r * rowVoxels) * typeSize);
    };
    if (source.threadSafe())
      tbb::parallel_for(std::int64_t(0), rows, fill);
    else
      for (std::int64_t r = 0; r < rows; ++r) fill(r);
    const std::size_t slabBytes = static_cast<std::size_t>(rows * rowVoxels) * typeSize;
    if (file)
      file->write(bytes.data(), slabBytes);
    else
      writeAll(STDOUT_FILENO, bytes.data(), slabBytes, "<stdout>");
    progress.advance(static_cast<std::uint64_t>(rows * rowVoxels));
  }
  progress.endStage();
  if (file) file->commit();
}

}  // namespace kinvis
