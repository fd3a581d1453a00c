#include "formats/hdf5_volume.h"

#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <utility>

#include "base/check.h"
#include "base/error.h"
#include "base/progress.h"
#include "formats/hdf5_lock.h"

namespace kinvis {

bool splitHdf5Spec(const std::string& spec, std::string& file, std::string& dataset) {
  const std::size_t colon = spec.rfind(":/");
  if (colon == std::string::npos || colon == 0 || colon + 2 == spec.size()) return false;
  file = spec.substr(0, colon);
  dataset = spec.substr(colon + 1);
  return true;
}

namespace {

// Owns one HDF5 identifier and closes it, under the HDF5 lock, when it goes away.
class Hdf5Id {
 public:
  using Closer = herr_t (*)(hid_t);
  Hdf5Id(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  Hdf5Id(Hdf5Id&& other) noexcept
      : id_(std::exchange(other.id_, H5I_INVALID_HID)), closer_(other.closer_) {}
  Hdf5Id& operator=(Hdf5Id&&) = delete;
  ~Hdf5Id() {
    if (id_ < 0) return;
    Hdf5Lock lock(hdf5Mutex());
    closer_(id_);
  }
  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }

 private:
  hid_t id_;
  Closer closer_;
};

// The library prints its error stack to stderr by default; kinvis reports errors itself, as one
// line through InputError, so printing is turned off once for the process. Call under the lock.
void silenceHdf5ErrorPrinting() {
  static bool silenced = false;
  if (silenced) return;
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  silenced = true;
}

// The most specific message on HDF5's error stack (e.g. "file signature not found"), or
// `fallback` when the stack is empty. Call under the lock, right after the failing call.
std::string hdf5ErrorText(const std::string& fallback) {
  std::string text;
  H5Ewalk2(
      H5E_DEFAULT, H5E_WALK_UPWARD,
      [](unsigned n, const H5E_error2_t* error, void* data) -> herr_t {
        if (n == 0 && error->desc) *static_cast<std::string*>(data) = error->desc;
        return 0;
      },
      &text);
  H5Eclear2(H5E_DEFAULT);
  return text.empty() ? fallback : text;
}

std::optional<ScalarType> scalarType(hid_t type, std::string& problem) {
  const H5T_class_t typeClass = H5Tget_class(type);
  const std::size_t size = H5Tget_size(type);
  // HDF5's conversions trust the bit field a type states: one wider than the type's bytes made
  // H5T__bit_get_d overrun its stack buffer (found by byte flips of the fuzz corpus).
  if (typeClass == H5T_INTEGER || typeClass == H5T_FLOAT) {
    const std::size_t precision = H5Tget_precision(type);
    const int offset = H5Tget_offset(type);
    if (precision == 0 || offset < 0 || static_cast<std::size_t>(offset) + precision > 8 * size) {
      problem = "its element type is damaged: " + std::to_string(precision) + " bits at offset " +
                std::to_string(offset) + " do not fit its " + std::to_string(size) + " bytes";
      return std::nullopt;
    }
  }
  if (typeClass == H5T_INTEGER) {
    const bool isSigned = H5Tget_sign(type) == H5T_SGN_2;
    switch (size) {
      case 1:
        return isSigned ? ScalarType::kI8 : ScalarType::kU8;
      case 2:
        return isSigned ? ScalarType::kI16 : ScalarType::kU16;
      case 4:
        return isSigned ? ScalarType::kI32 : ScalarType::kU32;
      default:
        problem = std::to_string(8 * size) + "-bit integers are not supported";
        return std::nullopt;
    }
  }
  if (typeClass == H5T_FLOAT) {
    // Its sign, exponent and mantissa must lie inside that bit field too.
    std::size_t sign = 0, exponent = 0, exponentBits = 0, mantissa = 0, mantissaBits = 0;
    const std::size_t begin = static_cast<std::size_t>(H5Tget_offset(type)),
                      end = begin + H5Tget_precision(type);
    if (H5Tget_fields(type, &sign, &exponent, &exponentBits, &mantissa, &mantissaBits) < 0 ||
        sign < begin || sign >= end || exponent < begin || exponent + exponentBits > end ||
        mantissa < begin || mantissa + mantissaBits > end || exponentBits == 0) {
      problem = "its element type is damaged: its float fields do not fit its bits";
      return std::nullopt;
    }
    if (size == 4) return ScalarType::kF32;
    if (size == 8) return ScalarType::kF64;
    problem = std::to_string(8 * size) + "-bit floats are not supported";
    return std::nullopt;
  }
  problem = "its element type is not an integer or float number";
  return std::nullopt;
}

// Reads an optional attribute of 3 numbers; nullopt when the dataset does not have it.
std::optional<Vec3d> readTriple(hid_t dataset, const char* name, const std::string& where) {
  const std::string what = std::string("attribute \"") + name + "\"";
  const htri_t exists = H5Aexists(dataset, name);
  if (exists < 0) throw InputError("cannot look up " + what + ": " + hdf5ErrorText("?"), where);
  if (exists == 0) return std::nullopt;
  Hdf5Id attribute(H5Aopen(dataset, name, H5P_DEFAULT), H5Aclose);
  if (!attribute.valid())
    throw InputError("cannot open " + what + ": " + hdf5ErrorText("?"), where);
  Hdf5Id type(H5Aget_type(attribute.get()), H5Tclose);
  Hdf5Id space(H5Aget_space(attribute.get()), H5Sclose);
  if (!type.valid() || !space.valid())
    throw InputError("cannot inspect " + what + ": " + hdf5ErrorText("?"), where);
  const H5T_class_t typeClass = H5Tget_class(type.get());
  if (typeClass != H5T_INTEGER && typeClass != H5T_FLOAT)
    throw InputError(what + " does not hold numbers", where);
  const hssize_t points = H5Sget_simple_extent_npoints(space.get());
  if (points != 3)
    throw InputError(what + " holds " + std::to_string(points) + " values, not 3", where);
  double values[3];
  if (H5Aread(attribute.get(), H5T_NATIVE_DOUBLE, values) < 0)
    throw InputError("cannot read " + what + ": " + hdf5ErrorText("?"), where);
  for (double value : values)
    if (!std::isfinite(value)) throw InputError(what + " holds NaN or infinity", where);
  return Vec3d{values[0], values[1], values[2]};
}

// Datasets compressed with a filter this HDF5 build lacks (Blosc, LZ4, ... plugins) open fine
// but fail on the first read; find out now, with a message that says what to do.
void checkFiltersAvailable(hid_t dataset, const std::string& what, const std::string& path) {
  Hdf5Id properties(H5Dget_create_plist(dataset), H5Pclose);
  if (!properties.valid()) return;
  const int filters = H5Pget_nfilters(properties.get());
  for (int i = 0; i < filters; ++i) {
    unsigned flags = 0, config = 0;
    std::size_t parameterCount = 0;
    char name[256] = {};
    const H5Z_filter_t filter =
        H5Pget_filter2(properties.get(), static_cast<unsigned>(i), &flags, &parameterCount, nullptr,
                       sizeof name, name, &config);
    if (filter >= 0 && H5Zfilter_avail(filter) <= 0)
      throw InputError(what + ": it is compressed with filter " + std::to_string(filter) +
                           (name[0] ? std::string(" (") + name + ")" : std::string()) +
                           ", which this HDF5 library does not have",
                       path, "recompress it, e.g. h5repack -f GZIP=4 in.h5 out.h5");
  }
}

class Hdf5Volume final : public VolumeSource {
 public:
  Hdf5Volume(Hdf5Id file, Hdf5Id dataset, VolumeInfo info, std::string path,
             std::string datasetPath)
      : file_(std::move(file)),
        dataset_(std::move(dataset)),
        info_(std::move(info)),
        path_(std::move(path)),
        datasetPath_(std::move(datasetPath)) {}

  const VolumeInfo& info() const override { return info_; }
  // Safe from any thread: every HDF5 call holds the process-wide HDF5 lock, so concurrent
  // reads are serialised rather than parallel.
  bool threadSafe() const override { return true; }

  void read(Index3 begin, Index3 count, float* out) override {
    checkBoxInside(begin, count, info_.dims);
    if (count.volume() == 0) return;
    {
      Hdf5Lock lock(hdf5Mutex());
      // HDF5 orders dimensions slowest first: z, y, x.
      const hsize_t start[3] = {static_cast<hsize_t>(begin.z), static_cast<hsize_t>(begin.y),
                                static_cast<hsize_t>(begin.x)};
      const hsize_t size[3] = {static_cast<hsize_t>(count.z), static_cast<hsize_t>(count.y),
                               static_cast<hsize_t>(count.x)};
      Hdf5Id fileSpace(H5Dget_space(dataset_.get()), H5Sclose);
      Hdf5Id memorySpace(H5Screate_simple(3, size, nullptr), H5Sclose);
      if (!fileSpace.valid() || !memorySpace.valid() ||
          H5Sselect_hyperslab(fileSpace.get(), H5S_SELECT_SET, start, nullptr, size, nullptr) < 0 ||
          H5Dread(dataset_.get(), H5T_NATIVE_FLOAT, memorySpace.get(), fileSpace.get(), H5P_DEFAULT,
                  out) < 0)
        throw InputError(
            "cannot read HDF5 dataset " + datasetPath_ + ": " + hdf5ErrorText("read failed"),
            path_);
    }
    checkFiniteBox(out, begin, count, info_.description);
  }

 private:
  Hdf5Id file_;
  Hdf5Id dataset_;
  VolumeInfo info_;
  std::string path_, datasetPath_;
};

}  // namespace

// Issue 13: HDF5 reads the parts of a dataset that were never written as its fill value, so a
// 2 KB file can declare a 100000^3 dataset and preprocessing would scan all of it (an ETA of
// 14449 hours). A contiguous dataset must have its storage; a chunked one past 1 GiB must have
// at least 1 % of its chunks written. What was declared and what is there is said either way.
namespace {

void checkDataWritten(hid_t dataset, std::uint64_t declaredBytes, const std::string& what,
                      const std::string& path) {
  Hdf5Id creation(H5Dget_create_plist(dataset), H5Pclose);
  if (!creation.valid()) return;
  const H5D_layout_t layout = H5Pget_layout(creation.get());
  const std::string declared = "it declares " + formatBytes(static_cast<double>(declaredBytes));
  const char* hint = "the file's data was never written, or the dataset's sizes are damaged";
  if (layout == H5D_CONTIGUOUS) {
    haddr_t address = H5Dget_offset(dataset);
    if (declaredBytes > 0 && address == HADDR_UNDEF)
      throw InputError(what + ": " + declared + " of voxels but none were ever written", path,
                       hint);
    return;
  }
  if (layout != H5D_CHUNKED || declaredBytes < (std::uint64_t{1} << 30)) return;
  Hdf5Id space(H5Dget_space(dataset), H5Sclose);
  hsize_t written = 0;
  if (!space.valid() || H5Dget_num_chunks(dataset, space.get(), &written) < 0) return;
  hsize_t chunk[3] = {}, dims[3] = {};
  if (H5Pget_chunk(creation.get(), 3, chunk) != 3) return;
  H5Sget_simple_extent_dims(space.get(), dims, nullptr);
  long double total = 1;
  for (int axis = 0; axis < 3; ++axis)
    total *= static_cast<long double>((dims[axis] + chunk[axis] - 1) /
                                      std::max<hsize_t>(chunk[axis], 1));
  if (static_cast<long double>(written) * 100 >= total) return;
  char share[64];
  std::snprintf(share, sizeof share, "%.3Lg", static_cast<long double>(written) / total * 100);
  throw InputError(what + ": " + declared + " of voxels but only " + std::to_string(written) +
                       " of its " + std::to_string(static_cast<unsigned long long>(total)) +
                       " chunks (" + share +
                       " %) were ever written; preprocessing would scan all the rest as fill value",
                   path, hint);
}

}  // namespace

std::unique_ptr<VolumeSource> openHdf5Volume(const std::string& path,
                                             const std::string& datasetPath) {
  const std::string what = "cannot open HDF5 dataset " + datasetPath;
  std::error_code ignored;
  if (!std::filesystem::is_regular_file(path, ignored))
    throw InputError(
        what + ": " +
            (std::filesystem::exists(path, ignored) ? "not a regular file" : "no such file"),
        path);

  Hdf5Lock lock(hdf5Mutex());
  silenceHdf5ErrorPrinting();
  Hdf5Id file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.valid())
    throw InputError(what + ": " + hdf5ErrorText("cannot open the file"), path,
                     "is it an HDF5 file?");
  Hdf5Id dataset(H5Dopen2(file.get(), datasetPath.c_str(), H5P_DEFAULT), H5Dclose);
  if (!dataset.valid())
    throw InputError(what + ": " + hdf5ErrorText("no such dataset"), path,
                     "list the datasets with: h5ls -r " + path);

  Hdf5Id space(H5Dget_space(dataset.get()), H5Sclose);
  Hdf5Id type(H5Dget_type(dataset.get()), H5Tclose);
  if (!space.valid() || !type.valid())
    throw InputError(what + ": " + hdf5ErrorText("cannot inspect it"), path);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank != 3)
    throw InputError(what + ": it has " + std::to_string(rank) + " dimensions, not 3", path,
                     "kinvis reads 3-D scalar datasets in (z, y, x) order; extract one channel "
                     "or time step first");
  hsize_t dims[3] = {};
  H5Sget_simple_extent_dims(space.get(), dims, nullptr);

  VolumeInfo info;
  info.description = path + ":" + datasetPath;
  info.dims = {static_cast<std::int64_t>(dims[2]), static_cast<std::int64_t>(dims[1]),
               static_cast<std::int64_t>(dims[0])};
  std::string typeProblem;
  const auto scalar = scalarType(type.get(), typeProblem);
  if (!scalar)
    throw InputError(what + ": " + typeProblem, path,
                     "convert it to 8/16/32-bit integers or 32/64-bit floats");
  info.type = *scalar;

  if (const auto spacing = readTriple(dataset.get(), "spacing", info.description)) {
    info.spacing = *spacing;
  } else if (const auto size = readTriple(dataset.get(), "element_size_um", info.description)) {
    // ilastik and Fiji write element_size_um in the dataset's own (z, y, x) order.
    info.spacing = {size->z, size->y, size->x};
  }
  if (const auto origin = readTriple(dataset.get(), "origin", info.description))
    info.origin = *origin;
  checkFiltersAvailable(dataset.get(), what, path);
  const std::uint64_t voxels = validateVolumeInfo(info, info.description);
  checkDataWritten(dataset.get(), voxels * scalarTypeSize(info.type), what, path);
  return std::make_unique<Hdf5Volume>(std::move(file), std::move(dataset), std::move(info), path,
                                      datasetPath);
}

}  // namespace kinvis
