#include "formats/open_volume.h"

#include <algorithm>
#include <cctype>
#include <filesystem>

#include "base/error.h"
#include "formats/hdf5_volume.h"
#include "formats/inr.h"
#include "formats/isolated_volume.h"
#include "formats/metaimage.h"
#include "formats/nifti.h"
#include "formats/nrrd.h"
#include "formats/tiff_volume.h"
#include "formats/vdb_volume.h"

namespace kinvis {

const char* supportedVolumeFormats() {
  return "raw ({dims}, {type}), NRRD (.nrrd, .nhdr), MetaImage (.mhd, .mha), INR (.inr, "
         ".inr.gz), NIfTI (.nii, .nii.gz, .hdr / .img), TIFF stacks (.tif, .tiff, a folder of "
         "slices), OpenVDB (.vdb), HDF5 (file.h5:/dataset)";
}

namespace {

bool endsWith(const std::string& text, const std::string& suffix) {
  return text.size() >= suffix.size() &&
         std::equal(suffix.rbegin(), suffix.rend(), text.rbegin(),
                    [](char a, char b) { return std::tolower(a) == std::tolower(b); });
}

// Wraps a source to override its spacing and origin.
class GeometryOverride final : public VolumeSource {
 public:
  GeometryOverride(std::unique_ptr<VolumeSource> inner, std::optional<Vec3d> spacing,
                   std::optional<Vec3d> origin)
      : inner_(std::move(inner)), info_(inner_->info()) {
    if (spacing) info_.spacing = *spacing;
    if (origin) info_.origin = *origin;
    validateVolumeInfo(info_, info_.description);
  }
  const VolumeInfo& info() const override { return info_; }
  void read(Index3 begin, Index3 count, float* out) override { inner_->read(begin, count, out); }
  bool threadSafe() const override { return inner_->threadSafe(); }

 private:
  std::unique_ptr<VolumeSource> inner_;
  VolumeInfo info_;
};

std::uint64_t fileBytes(const std::string& path) {
  std::error_code error;
  const std::uintmax_t bytes = std::filesystem::file_size(path, error);
  return error ? 0 : static_cast<std::uint64_t>(bytes);
}

// HDF5 and OpenVDB read in a child process (formats/isolated_volume.h): they trust what a file
// says, and crash or run away on some damaged files.
std::unique_ptr<VolumeSource> openHdf5Isolated(const std::string& file,
                                               const std::string& dataset) {
  return openIsolatedVolume({"HDF5", file, "check the file with h5dump, or write it again"},
                            fileBytes(file),
                            [file, dataset] { return openHdf5Volume(file, dataset); });
}

std::unique_ptr<VolumeSource> openVdbIsolated(const std::string& file, const std::string& grid) {
  return openIsolatedVolume({"OpenVDB", file, "check the file with vdb_print, or write it again"},
                            fileBytes(file), [file, grid] { return openVdbVolume(file, grid); });
}

std::unique_ptr<VolumeSource> openRaw(const VolumeRequest& request) {
  if (!request.raw.dims || !request.raw.type)
    throw UsageError("raw input needs {dims} X Y Z and {type}",
                     "for example {dims} 256 256 128 {type} u16");
  RawLayout layout;
  layout.info.dims = *request.raw.dims;
  layout.info.type = *request.raw.type;
  layout.info.spacing = request.spacing.value_or(Vec3d{1, 1, 1});
  layout.info.origin = request.origin.value_or(Vec3d{0, 0, 0});
  layout.info.description = request.input == "-" ? "<stdin>" : request.input;
  layout.dataPath = request.input;
  layout.offset = request.raw.headerBytes;
  layout.endian = request.raw.endian;
  layout.exactSize = true;
  layout.sizeHint = "check {dims}, {type} and {header_bytes}";
  return openRawVolume(layout, request.spoolDir);
}

}  // namespace

bool looksLikeVolumeFile(const std::string& path) {
  for (const char* extension :
       {".nrrd", ".nhdr", ".mhd", ".mha", ".inr", ".inr.gz", ".nii", ".nii.gz", ".hdr", ".tif",
        ".tiff", ".vdb", ".h5", ".hdf5", ".he5", ".raw"})
    if (endsWith(path, extension)) return true;
  std::string file, dataset;
  return splitHdf5Spec(path, file, dataset);
}

std::unique_ptr<VolumeSource> openVolume(const VolumeRequest& request) {
  const std::string& input = request.input;
  if (input.empty()) throw UsageError("no input volume given");
  // A file whose header describes it must not be read as raw because of a raw option.
  const bool described = input != "-" && looksLikeVolumeFile(input) && !endsWith(input, ".raw");
  if (described && (request.raw.dims || request.raw.type || request.raw.headerBytes > 0))
    throw UsageError(input +
                         " describes its own dimensions and type: {dims}, {type} and "
                         "{header_bytes} are for raw input only",
                     "leave them out");
  const bool nifti = endsWith(input, ".nii") || endsWith(input, ".nii.gz") ||
                     endsWith(input, ".hdr") || endsWith(input, ".img");
  if (request.volumeIndex && (!nifti || request.raw.dims))
    throw UsageError("{volume_index} chooses a volume of a NIfTI series; " + input +
                     " is not a NIfTI file");
  if (input == "-" || request.raw.dims) return openRaw(request);
  if (request.raw.type && !described)
    throw UsageError("raw input needs {dims} X Y Z and {type}",
                     "for example {dims} 256 256 128 {type} u16");

  std::string file, dataset;
  if (splitHdf5Spec(input, file, dataset))
    return std::make_unique<GeometryOverride>(openHdf5Isolated(file, dataset), request.spacing,
                                              request.origin);
  if (!std::filesystem::exists(input)) throw InputError("no such file", input);
  if (nifti)
    return std::make_unique<GeometryOverride>(
        openNiftiVolume(input, request.volumeIndex, request.spoolDir), request.spacing,
        request.origin);
  if (endsWith(input, ".tif") || endsWith(input, ".tiff") || std::filesystem::is_directory(input))
    return std::make_unique<GeometryOverride>(
        openTiffVolume(input, request.spoolDir, request.spacing.has_value()), request.spacing,
        request.origin);

  std::optional<RawLayout> layout;
  if (endsWith(input, ".nrrd") || endsWith(input, ".nhdr"))
    layout = readNrrdHeader(input);
  else if (endsWith(input, ".mhd") || endsWith(input, ".mha"))
    layout = readMetaImageHeader(input);
  else if (endsWith(input, ".inr") || endsWith(input, ".inr.gz"))
    layout = readInrHeader(input);
  if (layout) {
    if (request.spacing) layout->info.spacing = *request.spacing;
    if (request.origin) layout->info.origin = *request.origin;
    return openRawVolume(*layout, request.spoolDir);
  }
  if (endsWith(input, ".vdb"))
    return std::make_unique<GeometryOverride>(openVdbIsolated(input, request.gridName),
                                              request.spacing, request.origin);
  if (endsWith(input, ".h5") || endsWith(input, ".hdf5") || endsWith(input, ".he5"))
    throw UsageError("an HDF5 input needs the dataset's path: " + input + ":/path/to/dataset");
  throw InputError("unknown volume format", input,
                   std::string("kinvis reads ") + supportedVolumeFormats());
}

}  // namespace kinvis
